"""Running a built cilium: tip samples, MSD∞ with block errors, checkpoints, trace files.

`TipRun` drives either solvent with the same interface: implicit solvent with the jitted
`langevin_step` (`lax.scan` over samples), DPD water with the engine's `Simulation`
(Verlet-skin neighbour lists). Each sample is the tip centroid's displacement from the trap
centre (the mean rest position of the tip beads) and the basal body's kinetic temperature.
"""

import functools
import io
import math

import jax
import jax.numpy as jnp
import numpy as np

from .. import _progress
from .._io import atomic_file, refuse_existing
from ..dpd import Simulation
from ..dpd._rigid import body_kinetic_temperature
from ..errors import InputError
from ..traces import write_trace
from ..units import K_B_PN_UM_PER_K, ZERO_CELSIUS_K
from ._builder import CGCilium
from ._langevin import init_state, langevin_step


def tip_displacement(model: CGCilium, position):
    """Tip centroid minus trap centre (minimum image), r_c, (3,)."""
    d = jnp.mean(position[model.tip], axis=0) - jnp.mean(model.positions[model.tip], axis=0)
    box = model.system.box
    return d - box * jnp.round(d / box)


def _observe(model, state):
    """Tip displacement and the body's kinetic k_BT (0 without a body, NaN when overdamped: no inertia)."""
    if model.system.body is None:
        temp = jnp.zeros((), jnp.float64)
    elif model.dynamics == "overdamped":
        temp = jnp.full((), jnp.nan)
    else:
        temp = body_kinetic_temperature(model.system.body, state.body)
    return tip_displacement(model, state.position), temp


def observe_body(model: CGCilium, state):
    """Tip, body k_BT, body centre (3,) r_c and rotation vector (3,) rad (small-angle axial vector)."""
    tip, temp = _observe(model, state)
    q = state.body.rotation
    phi = 0.5 * jnp.stack([q[2, 1] - q[1, 2], q[0, 2] - q[2, 0], q[1, 0] - q[0, 1]])
    return tip, temp, state.body.position, phi


def sample_implicit(model: CGCilium, state, n_samples: int, every: int, observe=_observe):
    """`n_samples` samples `every` steps apart: (state, *observe(model, state) stacked).

    The default observation gives (state, tips (n, 3) r_c, body k_BT (n,)); `observe_body` adds
    the body's centre and rotation vector.
    """

    def one(s, _):
        s = jax.lax.fori_loop(0, every, lambda _, t: langevin_step(model, t), s)
        return s, observe(model, s)

    state, samples = jax.lax.scan(one, state, None, length=n_samples)
    return (state, *samples)


@functools.partial(jax.jit, static_argnums=(2, 3))
def _sample_jit(model, state, n_samples, every):
    return sample_implicit(model, state, n_samples, every)


class TipRun:
    """A run of one `CGCilium` that yields tip samples (either solvent).

    Arguments:
        model: the built cilium.
        key: PRNG key for the initial velocities and the noise seed.
        skin: Verlet skin of the DPD-water neighbour list, r_c.
    """

    def __init__(self, model: CGCilium, key, skin=0.3, _state=None):
        self.model = model
        if model.solvent == "implicit":
            self.state = init_state(model, key) if _state is None else _state
            self.sim = None
        else:
            self.sim = (Simulation.start(model.system, key, model.positions, skin=skin)
                        if _state is None else _state)

    @property
    def step(self) -> int:
        return int((self.state if self.sim is None else self.sim.state).step)

    def sample(self, n_samples: int, every: int, chunk: int = 1000, progress=False):
        """Advance `n_samples × every` steps; return (tips (n, 3) r_c, body k_BT (n,))."""
        tips, temps = [], []
        with _progress.bar(n_samples, "dpd", unit="sample", enabled=progress) as bar:
            done = 0
            while done < n_samples:
                n = min(chunk, n_samples - done)
                if self.sim is None:
                    self.state, t, b = _sample_jit(self.model, self.state, n, every)
                else:
                    t, b = self._sample_water(n, every)
                tips.append(np.asarray(t))
                temps.append(np.asarray(b))
                done += n
                bar.update(n)
        return np.concatenate(tips), np.concatenate(temps)

    def _sample_water(self, n, every):
        tips, temps = [], []
        for _ in range(n):
            self.sim.run(every, thermo_every=every)
            t, b = _observe(self.model, self.sim.state)
            tips.append(t)
            temps.append(b)
        return jnp.stack(tips), jnp.stack(temps)

    def save(self, path, tips, force=False):
        """Checkpoint the state and the tip samples so far (one .npz, written atomically)."""
        refuse_existing(path, force)
        arrays = {"tips": np.asarray(tips), "solvent": np.asarray(self.model.solvent)}
        if self.sim is None:
            for k, leaf in enumerate(jax.tree.leaves(self.state)):
                arrays[f"leaf.{k}"] = np.asarray(jax.random.key_data(leaf) if _is_key(leaf) else leaf)
        else:
            buf = _SimBuffer()
            self.sim.save(buf.path, force=True)
            arrays.update({f"sim.{k}": v for k, v in buf.read().items()})
        data = io.BytesIO()
        np.savez(data, **arrays)
        with atomic_file(path, "wb") as fh:
            fh.write(data.getvalue())

    @classmethod
    def load(cls, path, model: CGCilium, key):
        """Resume from `save`: returns (run, tips so far)."""
        try:
            z = dict(np.load(path, allow_pickle=False))
        except (OSError, ValueError) as e:
            raise InputError(f"{path}: not a DPD cilium checkpoint ({e})") from e
        if str(z.get("solvent", "")) != model.solvent:
            raise InputError(f"{path}: field solvent: checkpoint is {z.get('solvent')!r}, run is {model.solvent!r}")
        if model.solvent == "implicit":
            template = init_state(model, key)
            leaves, treedef = jax.tree.flatten(template)
            if len([k for k in z if k.startswith("leaf.")]) != len(leaves):
                raise InputError(f"{path}: checkpoint does not match this model")
            new = []
            for k, leaf in enumerate(leaves):
                value = z[f"leaf.{k}"]
                if getattr(leaf, "shape", None) != value.shape:
                    raise InputError(f"{path}: checkpoint does not match this model (leaf {k})")
                new.append(jnp.asarray(value, leaf.dtype))
            return cls(model, key, _state=jax.tree.unflatten(treedef, new)), z["tips"]
        buf = _SimBuffer()
        buf.write({k[4:]: v for k, v in z.items() if k.startswith("sim.")})
        return cls(model, key, _state=Simulation.load(buf.path, model.system)), z["tips"]


def _is_key(leaf):
    return jnp.issubdtype(getattr(leaf, "dtype", np.float64), jax.dtypes.prng_key)


class _SimBuffer:
    """A temporary .npz file for the engine's `Simulation.save`/`load`, inside a checkpoint."""

    def __init__(self):
        import tempfile

        self._dir = tempfile.TemporaryDirectory()
        self.path = f"{self._dir.name}/sim.npz"

    def read(self):
        with np.load(self.path, allow_pickle=False) as z:
            return dict(z)

    def write(self, arrays):
        np.savez(self.path, **arrays)


def msd_inf_blocks(tips, n_blocks=10):
    """Per-axis tip MSD∞ = 2⟨δx²⟩ (x and y pooled, mean removed) with its standard error.

    The error is the spread of the `n_blocks` contiguous, independent blocks' estimates
    (the paper's independent-subset method), sd/√n_blocks.

    Arguments:
        tips: (n, ≥2) tip displacements (any length unit; the result is in its square).

    Returns:
        (msd_inf, se).
    """
    xy = np.asarray(tips)[:, :2]
    xy = xy - xy.mean(axis=0)
    n = (len(xy) // n_blocks) * n_blocks
    per_block = 2.0 * np.mean(xy[:n].reshape(n_blocks, -1, 2) ** 2, axis=(1, 2))
    return float(2.0 * np.mean(xy**2)), float(np.std(per_block, ddof=1) / math.sqrt(n_blocks))


def sample_rate_hz(model: CGCilium, every: int) -> float:
    """Physical sampling rate of tips taken `every` steps apart, Hz."""
    return float(1.0 / model.units.time_s_of(every * model.dt))


def write_tip_trace(path, model: CGCilium, tips, every: int, cilium_id="dpd", force=False):
    """Write the tip's x, y (µm) as a trace file that `jaxcilia analyze` reads."""
    xy_um = np.asarray(model.units.length_um_of(jnp.asarray(tips)[:, :2]))
    meta = {"sample_rate_hz": sample_rate_hz(model, every), "cilium_id": cilium_id,
            "treatment": "simulated_dpd", "length_um": float(model.length_um),
            "temperature_c": float(model.units.energy_pN_um / K_B_PN_UM_PER_K - ZERO_CELSIUS_K)}
    return write_trace(path, xy_um=xy_um, metadata=meta, force=force)
