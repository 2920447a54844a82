"""Run management: neighbour-list policy, chunked jitted loops, checkpoints, logs, progress.

Neighbour lists are dense (N, M) index arrays with a Verlet skin: they hold every pair within
r_c + skin of the positions they were built at, and stay valid until some particle has moved
skin/2. Two rebuild policies, both rebuilding only when that happens:

- "host": the jitted loop (`lax.while_loop`) stops *before* the first step whose predicted
  positions would break the list; the list is rebuilt outside jit with a periodic k-d tree
  (scipy) around those predicted positions, and the loop resumes. Fast on CPU, where
  `jax_md.partition`'s cell-list rebuild costs ~20 force evaluations.
- "device": `jax_md.partition.neighbor_list(..., dr_threshold=skin)` updates inside the loop
  (`lax.cond` on the same skin/2 test). Fast on GPU.

Overflow (a particle with more neighbours than the list's width) is detected outside the
jitted loop: "host" widens the list before resuming; "device" reallocates a wider list and
reruns the chunk from its start.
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
from . import _observables, _rigid
from ._integrator import DPDState, DPDSystem, dpd, neighbor_list_fns, predict_positions
from ._traj import TrajectoryWriter

_THERMO_KEYS = ("temperature", "pressure", "energy", "body_temperature")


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
    """Drives a `DPDSystem` from a `DPDState`: `run`, `save`, `load`, thermodynamic log.

    Arguments:
        system: the `DPDSystem`.
        state: a `DPDState` from `dpd(system)[0]` (or `Simulation.start`).
        skin: Verlet skin, length (list cut-off r_c + skin).
        policy: "host", "device" or "auto" (host on CPU, device otherwise).
        capacity: width margin of the neighbour list over the fullest row.
    """

    def __init__(self, system: DPDSystem, state: DPDState, skin=0.3, policy="auto", capacity=1.1,
                 _neighbors=None):
        if policy == "auto":
            policy = "host" if jax.default_backend() == "cpu" else "device"
        if policy not in ("host", "device"):
            raise InputError(f"policy: expected 'host', 'device' or 'auto', got {policy!r}")
        self.system, self.state = system, state
        self.skin, self.policy, self.capacity = float(skin), policy, float(capacity)
        self.rebuilds = 0
        self.log: list[dict] = []
        self._init_fn, self._apply_fn = dpd(system)
        self._disp, _ = system.space()
        self._cutoff = float(system.table.r_cut) + self.skin
        if policy == "device":
            self._allocate, self._update = neighbor_list_fns(system, self.skin, capacity)
        self._neighbors = _neighbors
        self._compiled = {}
        self._predict = jax.jit(lambda s: predict_positions(system, s))
        self._momentum = jax.jit(lambda s: jnp.linalg.norm(_observables.momentum(system, s)))

    @classmethod
    def start(cls, system: DPDSystem, key, positions, velocity=None, body_centre=None, **kw):
        """Build the first neighbour list, initialise the state and return a `Simulation`."""
        probe = cls(system, None, **kw)
        R = jnp.asarray(positions, system.dtype)
        probe._neighbors = probe._build(R)
        probe.state = jax.jit(probe._init_fn)(key, R, probe._idx(), velocity, body_centre)
        probe._neighbors = probe._build(probe._predict(probe.state))
        return probe

    def _idx(self):
        return self._neighbors["idx"] if self.policy == "host" else self._neighbors.idx

    def _build(self, R, width=None):
        if self.policy == "host":
            old = None if self._neighbors is None else self._neighbors["idx"].shape[1]
            idx, _ = host_neighbor_idx(R, self.system.box, self._cutoff, width or old, self.capacity)
            return {"idx": idx, "reference": jnp.asarray(R)}
        return self._allocate(R, extra_capacity=width or 0)

    def _thermo_zero(self):
        keys = _THERMO_KEYS if self.system.body is not None else _THERMO_KEYS[:3]
        return {k: jnp.zeros((), jnp.float64) for k in keys}

    def _accumulate(self, sums, state):
        obs = _observables.thermo(self.system, state)
        return {k: sums[k] + obs[k] for k in sums}

    def _segment_host(self):
        if "host" not in self._compiled:
            half2 = (0.5 * self.skin) ** 2
            disp = jax.vmap(self._disp)

            def segment(state, idx, ref, n_max, sums):
                def ok(carry):
                    s, k, _ = carry
                    d = disp(predict_positions(self.system, s), ref.astype(s.position.dtype))
                    return (k < n_max) & (jnp.max(jnp.sum(d * d, axis=1)) < half2)

                def body(carry):
                    s, k, acc = carry
                    s = self._apply_fn(s, idx)
                    return s, k + 1, self._accumulate(acc, s)

                return jax.lax.while_loop(ok, body, (state, jnp.zeros((), jnp.int64), sums))

            self._compiled["host"] = jax.jit(segment)
        return self._compiled["host"]

    def _chunk_device(self):
        if "device" not in self._compiled:
            def chunk(state, nbrs, n, sums):
                def body(_, carry):
                    s, nb, acc = carry
                    nb = self._update(predict_positions(self.system, s), nb)
                    s = self._apply_fn(s, nb.idx)
                    return s, nb, self._accumulate(acc, s)

                return jax.lax.fori_loop(0, n, body, (state, nbrs, sums))

            self._compiled["device"] = jax.jit(chunk)
        return self._compiled["device"]

    def _advance(self, n):
        """Advance exactly n steps; return the per-step thermo sums."""
        sums = self._thermo_zero()
        if self.policy == "host":
            done = 0
            seg = self._segment_host()
            while done < n:
                nb = self._neighbors
                self.state, k, sums = seg(self.state, nb["idx"], nb["reference"],
                                          jnp.asarray(n - done, jnp.int64), sums)
                done += int(k)
                if done < n:
                    self._neighbors = self._build(self._predict(self.state))
                    self.rebuilds += 1
            return sums
        chunk = self._chunk_device()
        start, start_sums = self.state, sums
        while True:
            state, nbrs, sums = chunk(start, self._neighbors, jnp.asarray(n), start_sums)
            if not bool(nbrs.did_buffer_overflow):
                self.state, self._neighbors = state, nbrs
                return sums
            self._neighbors = self._build(self._predict(start),
                                          width=max(1, self._neighbors.max_occupancy // 4))
            self.rebuilds += 1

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
            means of temperature, pressure, energy (and body_temperature), momentum norm, and
            rebuilds (host: list rebuilds; device: overflow reallocations) in the block.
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
                rebuilds = self.rebuilds
                sums = self._advance(thermo_every)
                step = int(self.state.step)
                row = {"step": step, "time": step * self.system.dt}
                row.update({k: float(sums[k]) / thermo_every for k in _THERMO_KEYS if k in sums})
                row["momentum"] = float(self._momentum(self.state))
                row["rebuilds"] = self.rebuilds - rebuilds
                rows.append(row)
                if w is not None and step % trajectory_every == 0:
                    w.write(self.state.position, self.state.velocity, step, row["time"])
                bar.update(thermo_every)
        self.log.extend(rows)
        return rows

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
        if self.policy == "host":
            arrays["nbr.idx"] = np.asarray(self._neighbors["idx"])
            arrays["nbr.reference"] = np.asarray(self._neighbors["reference"])
        else:
            nb = self._neighbors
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
    def load(cls, path, system: DPDSystem, capacity=1.1):
        """Resume from a checkpoint written by `save` for the same `system`."""
        try:
            z = dict(np.load(path, allow_pickle=False))
        except (OSError, ValueError) as e:
            raise InputError(f"{path}: not a DPD checkpoint ({e})") from e
        if "state.position" not in z or z["state.position"].shape != (system.n, 3):
            raise InputError(f"{path}: checkpoint does not match a system of {system.n} particles")
        state = _unflat_state({k[6:]: v for k, v in z.items() if k.startswith("state.")}, system)
        sim = cls(system, state, skin=float(z["meta.skin"]), policy=str(z["meta.policy"]),
                  capacity=capacity)
        idx = jnp.asarray(z["nbr.idx"])
        ref = jnp.asarray(z["nbr.reference"])
        if sim.policy == "host":
            sim._neighbors = {"idx": idx, "reference": ref}
        else:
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
