"""Run management: neighbour-list policy, compiled loops, checkpoints, logs, trajectories, progress.

Neighbour lists hold every pair within r_c + skin of the positions they were built at, and stay
valid until some particle has moved skin/2. Two policies, both rebuilding inside the compiled
loop (`lax.while_loop` over steps, `lax.cond` on the skin/2 test), with no host round trip:

- "cells" (default): the compact half list of `_pairlist` over cell-ordered particles (each
  pair once, ±F scattered).
- "jax-md": `jax_md.partition.neighbor_list` (dense format, each pair twice), for comparison.

Overflow (more pairs, or more candidates, than the list's capacity) stops the loop; the list is
reallocated outside jit with a margin and the steps since the last log row are run again from
their start, so no step ever uses a truncated list and the trajectory is the same as with a
list that was large enough from the start.
"""

import dataclasses
import io
import math

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree
from tqdm import tqdm

from .._io import atomic_file, refuse_existing
from ..errors import InputError
from . import _observables, _pairlist, _rigid
from ._integrator import DPDState, DPDSystem, dpd, neighbor_list_fns, predict_positions
from ._traj import TrajectoryWriter

_POLICIES = ("cells", "jax-md")
_PAIRLIST_FIELDS = ("perm", "inv", "i", "j", "n_pairs", "reference", "need_candidates", "need_pairs",
                    "overflow")
_FRAME_KEYS = ("step", "time", "position", "velocity")
_build_list = jax.jit(_pairlist.build, static_argnums=(0, 1))


def host_neighbor_idx(positions, box, cutoff, width=None, capacity=1.1):
    """Dense (N, M) neighbour indices of all pairs within `cutoff`, padded with N, rows sorted.

    M is `width` if every row fits, else ⌈capacity·max count⌉. Returns (idx, M).
    """
    R = np.mod(np.asarray(positions, dtype=np.float64), box)
    n = R.shape[0]
    pairs = cKDTree(R, boxsize=box).query_pairs(cutoff, output_type="ndarray")
    i = np.concatenate([pairs[:, 0], pairs[:, 1]])
    j = np.concatenate([pairs[:, 1], pairs[:, 0]])
    order = np.argsort(i.astype(np.int64) * n + j)
    i, j = i[order], j[order]
    counts = np.bincount(i, minlength=n)
    need = int(counts.max(initial=0))
    if width is None or need > width:
        width = max(1, math.ceil(capacity * need))
    col = np.arange(i.size) - (np.cumsum(counts) - counts)[i]
    idx = np.full((n, width), n, dtype=np.int32)
    idx[i, col] = j
    return jnp.asarray(idx), width


class Simulation:
    """Drives a `DPDSystem` from a `DPDState`: `run`, `record`, `save`, `load`, thermodynamic log.

    Arguments:
        system: the `DPDSystem`.
        state: a `DPDState` from `dpd(system)[0]` (or `Simulation.start`).
        skin: Verlet skin, length (list cut-off r_c + skin).
        policy: "cells" (default; "auto" means the same) or "jax-md".
        capacity: margin of a (re)allocated list over what it must hold; the list shrinks back
            when the system needs markedly less (after equilibration, say).
    """

    def __init__(self, system: DPDSystem, state: DPDState, skin=0.3, policy="cells", capacity=1.05,
                 _neighbors=None):
        policy = "cells" if policy == "auto" else policy
        if policy not in _POLICIES:
            raise InputError(f"policy: expected one of {', '.join(_POLICIES)}, got {policy!r}")
        if not skin > 0:
            raise InputError(f"skin: must be > 0, got {skin}")
        self.system, self.state = system, state
        self.skin, self.policy, self.capacity = float(skin), policy, float(capacity)
        self.rebuilds = 0
        self.log: list[dict] = []
        self._init_fn, self._apply_fn = dpd(system)
        cutoff = float(system.table.r_cut) + self.skin
        self._grid = _pairlist.Grid.make(system.box, cutoff)
        self._cap = _pairlist.estimate_capacity(self._grid, system.n, capacity)
        if policy == "jax-md":
            self._allocate, self._update = neighbor_list_fns(system, self.skin, max(capacity, 1.25))
        self._neighbors = _neighbors
        self._thermo_keys = None
        self._compiled = {}
        self._observers = {}
        self._predict = jax.jit(lambda s: predict_positions(system, s))
        self._momentum = jax.jit(lambda s: jnp.linalg.norm(_observables.momentum(system, s)))

    @classmethod
    def start(cls, system: DPDSystem, key, positions, velocity=None, body_centre=None, **kw):
        """Build the first neighbour list, initialise the state and return a `Simulation`."""
        sim = cls(system, None, **kw)
        R = jnp.asarray(positions, system.dtype)
        sim._neighbors = sim._build(R)
        sim.state = jax.jit(sim._init_fn)(key, R, sim._idx(), velocity, body_centre)
        sim._neighbors = sim._build(sim._predict(sim.state))
        sim._refit()
        return sim

    def _idx(self):
        return self._neighbors if self.policy == "cells" else self._neighbors.idx

    def _build(self, R):
        """A list valid at R, grown until it does not overflow."""
        if self.policy == "jax-md":
            return self._allocate(R)
        while True:
            nl = _build_list(self._grid, self._cap, R)
            if not bool(nl.overflow):
                return nl
            self._grow(nl)

    def _grow(self, nl):
        self._cap = self._cap.grown(int(nl.need_candidates), int(nl.need_pairs), self.capacity)

    def _refit(self):
        """Shrink the list to what the system needs now, when that is markedly cheaper."""
        nl = self._neighbors
        if self.policy == "cells" and self._cap.oversized(int(nl.need_candidates), int(nl.need_pairs),
                                                          self.capacity):
            self._cap = _pairlist.Capacity.fitted(int(nl.need_candidates), int(nl.need_pairs),
                                                  self.capacity)
            self._neighbors = self._build(nl.reference)

    def _accumulate(self, sums, state):
        obs = _observables.thermo(self.system, state)
        return {k: sums[k] + obs[k] for k in sums}

    def _thermo_zero(self):
        if self._thermo_keys is None:  # thermo's own column order, for the log
            self._thermo_keys = list(_observables.thermo(self.system, self.state))
        return {k: jnp.zeros((), jnp.float64) for k in self._thermo_keys}

    def _segment(self, observe=None, length=0):
        """The compiled loop: up to n steps, rebuilding when needed; stops early on overflow.

        With `observe` (state → dict of arrays), its value after step k of the segment is
        written to row k of a buffer of `length` rows (the every-step series of `record`).
        """
        key = (self.policy, self._cap, observe, length)
        if key not in self._compiled:
            system, grid, cap, skin = self.system, self._grid, self._cap, self.skin
            update = self._update if self.policy == "jax-md" else None

            def refresh(s, nl):
                R = predict_positions(system, s)
                if update is not None:
                    new = update(R, nl)
                    return new, new.did_buffer_overflow.astype(bool), jnp.zeros((), jnp.int64)
                stale = _pairlist.moved_too_far(nl, R, system.box, skin)
                new = jax.lax.cond(stale, lambda: _pairlist.build(grid, cap, R), lambda: nl)
                return new, new.overflow, stale.astype(jnp.int64)

            def segment(state, nl, n, sums, buf):
                def go(c):
                    return (c[2] < n) & ~c[5]

                def body(c):
                    s, nb, k, acc, rebuilt, _, buf = c
                    nb, overflow, fresh = refresh(s, nb)
                    s = self._apply_fn(s, nb if update is None else nb.idx)
                    if observe is not None:
                        buf = jax.tree.map(lambda b, v: b.at[k].set(v), buf, observe(s))
                    return s, nb, k + 1, self._accumulate(acc, s), rebuilt + fresh, overflow, buf

                zero = jnp.zeros((), jnp.int64)
                s, nb, k, acc, rebuilt, overflow, buf = jax.lax.while_loop(
                    go, body, (state, nl, zero, sums, zero, jnp.zeros((), bool), buf))
                return s, nb, acc, rebuilt, overflow, buf

            self._compiled[key] = jax.jit(segment)
        return self._compiled[key]

    def _advance(self, n, observe=None):
        """Advance exactly n steps; return the per-step thermo sums (and `observe`'s every-step
        series, (n, ...) per key, when given)."""
        start, start_nl = self.state, self._neighbors
        buf = ()
        if observe is not None:
            shapes = jax.eval_shape(observe, self.state)
            buf = {k: jnp.zeros((n, *v.shape), v.dtype) for k, v in shapes.items()}
        while True:
            state, nl, sums, rebuilt, overflow, series = self._segment(observe, n if buf else 0)(
                start, start_nl, jnp.asarray(n, jnp.int64), self._thermo_zero(), buf)
            if not bool(overflow):
                self.state, self._neighbors = state, nl
                self.rebuilds += int(rebuilt)
                self._refit()
                return (sums, series) if observe is not None else sums
            if self.policy == "jax-md":
                start_nl = self._allocate(start_nl.reference_position,
                                          extra_capacity=max(1, start_nl.max_occupancy // 4))
            else:
                self._grow(nl)
                start_nl = self._build(start_nl.reference)

    def _block(self, n, observe=None, series=None):
        """Advance n steps; return their log row (block means); `observe`'s series go to `series`."""
        rebuilds = self.rebuilds
        sums = self._advance(n, observe)
        if observe is not None:
            sums, values = sums
            series.append({k: np.asarray(v) for k, v in values.items()})
        step = int(self.state.step)
        row = {"step": step, "time": step * self.system.dt}
        row.update({k: float(sums[k]) / n for k in self._thermo_keys})
        row["momentum"] = float(self._momentum(self.state))
        row["rebuilds"] = self.rebuilds - rebuilds
        return row

    def run(self, n_steps, thermo_every=100, trajectory=None, trajectory_every=None,
            type_names=None, force=False, progress=False):
        """Advance `n_steps`, logging block means of the thermo columns every `thermo_every` steps.

        Arguments:
            n_steps: steps to run (a multiple of `thermo_every`).
            thermo_every: steps per log row; each row holds means over its block of steps.
            trajectory: optional extended-XYZ path (written atomically; refused if it exists
                unless `force`).
            trajectory_every: steps between frames (a multiple of `thermo_every`).
            progress: show a tqdm progress bar.

        Returns:
            The new log rows (also appended to `self.log`): dicts with step, time, the block
            means of every column of `thermo` (temperature, pressure, energy, ...), momentum
            norm, and rebuilds ("cells": list rebuilds in the block; "jax-md": 0).
        """
        if n_steps % thermo_every:
            raise InputError(f"n_steps={n_steps}: must be a multiple of thermo_every={thermo_every}")
        trajectory_every = trajectory_every or thermo_every
        if trajectory is not None and trajectory_every % thermo_every:
            raise InputError("trajectory_every: must be a multiple of thermo_every")
        writer = (TrajectoryWriter(trajectory, self.system.box, self.system.species, type_names, force)
                  if trajectory is not None else None)
        rows = []
        with (writer or _Null()) as w, tqdm(total=n_steps, disable=not progress, unit="step") as bar:
            for _ in range(n_steps // thermo_every):
                row = self._block(thermo_every)
                step = row["step"]
                rows.append(row)
                if w is not None and step % trajectory_every == 0:
                    w.write(self.state.position, self.state.velocity, step, row["time"])
                bar.update(thermo_every)
        self.log.extend(rows)
        return rows

    def _observer(self, keep):
        """state → {name: value} for `keep`: names of `thermo` columns and/or a dict of
        `f(system, state)` callables (one jitted function per `keep`, so compiled once)."""
        if isinstance(keep, dict):
            items = tuple(keep.items())
        else:
            columns = self._thermo_zero()
            unknown = [k for k in keep if k not in columns]
            if unknown:
                raise InputError(f"keep: {', '.join(map(repr, unknown))} not among the thermo columns "
                                 f"({', '.join(columns)}); pass a dict of f(system, state) for others")
            items = tuple((k, None) for k in keep)
        clash = [k for k, _ in items if k in _FRAME_KEYS]
        if clash:
            raise InputError(f"keep: {clash[0]!r} is a frame key of record; name it otherwise")
        if items not in self._observers:
            system = self.system

            def observe(state):
                obs = _observables.thermo(system, state) if any(f is None for _, f in items) else {}
                return {k: obs[k] if f is None else jnp.asarray(f(system, state)) for k, f in items}

            self._observers[items] = observe
        return self._observers[items]

    def record(self, n_frames, every, keep=(), progress=False):
        """Advance `n_frames × every` steps, keeping positions and velocities in memory.

        Returns a dict of NumPy arrays: step (F,), time (F,), position (F, N, 3) and velocity
        (F, N, 3), one frame after every `every` steps (no file round trip). The log gets one
        row per frame, as `run(every, thermo_every=every)` would.

        `keep` names every-step observables, recorded inside the compiled loop after each of the
        F·every steps (the series Green–Kubo needs): names of `thermo` columns ("pxy", ...), or a
        dict {name: f(system, state) → array}. Each comes back as `out[name]`, (F·every, ...),
        row k after step `out["step"][0] − every + 1 + k`.
        """
        n = self.system.n
        frames = {"step": np.zeros(n_frames, np.int64), "time": np.zeros(n_frames),
                  "position": np.zeros((n_frames, n, 3)), "velocity": np.zeros((n_frames, n, 3))}
        observe = self._observer(keep) if len(keep) else None
        series = []
        for f in tqdm(range(n_frames), disable=not progress, unit="frame"):
            if observe is None:
                self.run(every, thermo_every=every)
            else:
                self.log.append(self._block(every, observe, series))
            frames["step"][f] = int(self.state.step)
            frames["time"][f] = frames["step"][f] * self.system.dt
            frames["position"][f] = np.asarray(self.state.position)
            frames["velocity"][f] = np.asarray(self.state.velocity)
        for name in (observe(self.state) if observe is not None else ()):
            frames[name] = np.concatenate([s[name] for s in series]) if series else np.zeros(0)
        return frames

    def write_log(self, path, force=False):
        """Write the thermodynamic log as CSV (atomically)."""
        refuse_existing(path, force)
        cols = list(self.log[0]) if self.log else ["step"]
        with atomic_file(path) as fh:
            fh.write(",".join(cols) + "\n")
            for row in self.log:
                fh.write(",".join(repr(row[c]) for c in cols) + "\n")

    def save(self, path, force=False):
        """Checkpoint state + neighbour list to an .npz, so `load` resumes bit-identically."""
        refuse_existing(path, force)
        arrays = {f"state.{k}": np.asarray(v) for k, v in _flat_state(self.state).items()}
        nb = self._neighbors
        if self.policy == "cells":
            arrays.update({f"nbr.{k}": np.asarray(getattr(nb, k)) for k in _PAIRLIST_FIELDS})
            arrays["meta.capacity"] = np.asarray([self._cap.candidates, self._cap.pairs])
        else:
            arrays["nbr.idx"] = np.asarray(nb.idx)
            arrays["nbr.reference"] = np.asarray(nb.reference_position)
            arrays["nbr.cell_capacity"] = np.asarray(-1 if nb.cell_list_capacity is None
                                                     else nb.cell_list_capacity)
        arrays["meta.skin"] = np.asarray(self.skin)
        arrays["meta.policy"] = np.asarray(self.policy)
        arrays["meta.rebuilds"] = np.asarray(self.rebuilds)
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        with atomic_file(path, "wb") as fh:
            fh.write(buf.getvalue())

    @classmethod
    def load(cls, path, system: DPDSystem, capacity=1.05):
        """Resume from a checkpoint written by `save` for the same `system`."""
        try:
            z = dict(np.load(path, allow_pickle=False))
        except (OSError, ValueError) as e:
            raise InputError(f"{path}: not a DPD checkpoint ({e})") from e
        if "state.position" not in z or z["state.position"].shape != (system.n, 3):
            raise InputError(f"{path}: checkpoint does not match a system of {system.n} particles")
        state = _unflat_state({k[6:]: v for k, v in z.items() if k.startswith("state.")}, system)
        policy = str(z.get("meta.policy", ""))
        if policy not in _POLICIES:
            raise InputError(f"{path}: written by an older jaxcilia DPD engine (neighbour policy "
                             f"{policy!r}); restart the run from its positions")
        sim = cls(system, state, skin=float(z["meta.skin"]), policy=policy, capacity=capacity)
        if sim.policy == "cells":
            if any(f"nbr.{k}" not in z for k in _PAIRLIST_FIELDS):
                raise InputError(f"{path}: not a DPD checkpoint (no pair list)")
            sim._neighbors = _pairlist.PairList(*(jnp.asarray(z[f"nbr.{k}"]) for k in _PAIRLIST_FIELDS))
            sim._cap = _pairlist.Capacity(*(int(c) for c in z["meta.capacity"]))
        else:
            ref = jnp.asarray(z["nbr.reference"])
            idx = jnp.asarray(z["nbr.idx"])
            nb = sim._allocate(ref)
            cap = int(z["nbr.cell_capacity"])
            sim._neighbors = dataclasses.replace(
                nb, idx=idx, reference_position=ref, max_occupancy=idx.shape[1],
                cell_list_capacity=None if cap < 0 else cap)
        sim.rebuilds = int(z["meta.rebuilds"])
        return sim


class _Null:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


def _flat_state(state: DPDState):
    out = {k: getattr(state, k) for k in ("position", "velocity", "force", "virial", "stress",
                                         "energy", "step", "seed")}
    if state.body is not None:
        out.update({f"body.{k}": getattr(state.body, k)
                    for k in ("position", "rotation", "velocity", "omega")})
    return out


def _unflat_state(d, system: DPDSystem):
    """The state of a checkpoint; one written before `stress` existed loads with a NaN stress.

    The stress only reports the last force evaluation (the dynamics never read it), so the
    resumed run is unchanged and the first step it takes fills it in.
    """
    body = None
    if system.body is not None:
        body = _rigid.BodyState(*(jnp.asarray(d[f"body.{k}"])
                                  for k in ("position", "rotation", "velocity", "omega")))
    fields = {k: jnp.asarray(d[k]) for k in ("position", "velocity", "force", "virial", "energy",
                                             "step", "seed")}
    stress = jnp.asarray(d["stress"]) if "stress" in d else jnp.full((3, 3), jnp.nan)
    return DPDState(**fields, stress=stress, body=body)
