"""The DPD integrator in jax-md's init/apply style (Groot & Warren 1997, modified velocity-Verlet).

One step of length dt with a = F/m (Groot & Warren 1997, eq 11):

    r(t+dt) = r + dt v + ½dt² a(t)
    ṽ       = v + λ dt a(t)
    a(t+dt) = F(r(t+dt), ṽ)/m
    v(t+dt) = v + ½dt (a(t) + a(t+dt))

λ = ½ is plain velocity-Verlet. Particles with zero inverse mass are a fixed layer (a frozen
wall): they never move and act with zero velocity. A `RigidSphere`'s beads are driven by the
body (`_rigid`) and follow its own thermostat.
"""

import functools
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

with jax.numpy_dtype_promotion("standard"):
    from jax_md import partition, space

from . import _rigid
from ._bonded import term_virial
from ._pair import PairTable, dpd_pair_forces
from ._pairlist import PairList, pair_forces
from ._rng import step_key


class DPDSystem(eqx.Module):
    """Everything static about a DPD run.

    Arguments:
        table: per-type `PairTable` (a_ij, γ_ij, k_BT, r_c).
        box: side of the cubic periodic box, length.
        species: (N,) int particle types.
        inv_mass: (N,) inverse masses; 0 marks a fixed particle (and a rigid body's beads).
        dt: time step.
        lam: the λ of the modified velocity-Verlet (Groot–Warren: 0.5–0.65).
        bonded: tuple of energy terms from `_bonded` (bonds, angles, dihedrals, tethers, walls).
        body: an optional `RigidSphere`.
        dtype: float dtype of positions, velocities and forces (sums are always float64).
        external: an optional body force, a Module called as `external(R, t) -> (N, 3)` force
            added to every step's F (t = step·dt, the time of the force evaluation), e.g.
            `ConstantForce` or `CosineForce`. It is not an energy term and is not in the virial
            (LAMMPS's `fix addforce` default: the virial Σ r_i ⊗ f_i of a body force in a
            periodic box depends on the origin); it makes the system non-momentum-conserving.
    """

    table: PairTable
    box: float = eqx.field(static=True)
    species: Int[Array, " N"]
    inv_mass: Float[Array, " N"]
    dt: float = eqx.field(static=True)
    lam: float = eqx.field(static=True, default=0.5)
    bonded: tuple = ()
    body: _rigid.RigidSphere | None = None
    dtype: type = eqx.field(static=True, default=jnp.float64)
    external: eqx.Module | None = None

    def __check_init__(self):
        n = self.species.shape[0]
        if self.inv_mass.shape != (n,):
            raise ValueError(f"DPDSystem.inv_mass: shape {self.inv_mass.shape}, expected ({n},)")
        if not self.dt > 0 or not self.box > 2 * float(self.table.r_cut):
            raise ValueError("DPDSystem: dt > 0 and box > 2·r_cut are required")
        inv_mass = np.asarray(self.inv_mass)
        if self.body is not None and np.any(inv_mass[np.asarray(self.body.members)] != 0):
            raise ValueError("DPDSystem: a rigid body's beads must have inv_mass 0")

    @property
    def n(self) -> int:
        return self.species.shape[0]

    @property
    def volume(self) -> float:
        return self.box**3

    @property
    def momentum_conserving(self) -> bool:
        """True when nothing but pair forces and bonds act (no fixed beads, body, tethers, walls,
        external force)."""
        no_fixed = bool(np.all(np.asarray(self.inv_mass) > 0))
        return (all(t.internal for t in self.bonded) and self.body is None and no_fixed
                and self.external is None)

    @property
    def dof(self) -> int:
        """Kinetic degrees of freedom of the mobile particles (3 fewer when momentum is conserved)."""
        n_mobile = int(np.sum(np.asarray(self.inv_mass) > 0))
        return 3 * n_mobile - (3 if self.momentum_conserving else 0)

    def space(self):
        """`jax_md.space.periodic` (displacement, shift) for this box."""
        return tuple(map(standard_promotion, space.periodic(self.box)))


def standard_promotion(fn):
    """Run a jax-md function under standard dtype promotion (it mixes float32 literals in).

    Its neighbour-list code also scatters int64 into int32 buffers, which JAX flags with a
    FutureWarning that is jax-md's to fix; that one warning is silenced here.
    """

    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        with jax.numpy_dtype_promotion("standard"), warnings.catch_warnings():
            warnings.filterwarnings("ignore", "scatter inputs have incompatible types", FutureWarning)
            return fn(*args, **kwargs)

    return wrapped


def neighbor_list_fns(system, skin, capacity):
    """`jax_md.partition` dense neighbour-list (allocate, update) with a Verlet skin."""
    disp, _ = system.space()
    fns = partition.neighbor_list(disp, system.box, float(system.table.r_cut), dr_threshold=skin,
                                  capacity_multiplier=capacity, format=partition.Dense)
    return standard_promotion(fns.allocate), standard_promotion(fns.update)


class DPDState(eqx.Module):
    """Dynamic state: positions, velocities, forces at the current step, and what they imply.

    `stress` is the virial tensor W = Σ r ⊗ F (3, 3, float64) of the current force evaluation:
    pair (C + D + R) + bonded (`_bonded.term_virial`: bonds, angles, ..., tethers, walls) + the
    rigid body's (`_rigid.body_virial`); `virial` = trace W. `energy` is the conservative pair +
    bonded energy; `seed` fixes the pair and body noise of every step through a counter-based hash.
    """

    position: Float[Array, "N 3"]
    velocity: Float[Array, "N 3"]
    force: Float[Array, "N 3"]
    virial: Float[Array, ""]
    stress: Float[Array, "3 3"]
    energy: Float[Array, ""]
    step: Int[Array, ""]
    seed: Int[Array, ""]
    body: _rigid.BodyState | None


def force_fn(system: DPDSystem):
    """`force(R, V, step, seed, idx, body_state=None) -> (F, stress, energy)`.

    F is the pair + bonded + external force; `stress` the (3, 3) float64 virial tensor of the
    pair and bonded forces plus the rigid body's correction (`DPDState`), which needs the body's
    state at R (`body_state`, required when the system has a body). The external force is in F
    only, not in the stress. `idx` is a `PairList` (the compact half list) or a dense
    (N, M) neighbour array.
    """
    disp, _ = system.space()
    table = system.table.astype(system.dtype)
    box = jnp.asarray(system.box, system.dtype)

    def bonded_energy(R):
        return sum((t(R, disp) for t in system.bonded), jnp.zeros((), R.dtype))

    def force(R, V, step, seed, idx, body_state=None):
        pair_pass = pair_forces if isinstance(idx, PairList) else dpd_pair_forces
        pair = pair_pass(table, box, R, V, system.species, idx, step_key(seed, step), system.dt)
        F = pair.force
        energy, stress = pair.energy, pair.stress
        if system.bonded:
            e_b, g = jax.value_and_grad(bonded_energy)(R)
            F = F - g
            energy = energy + e_b.astype(energy.dtype)
            w_b = sum(term_virial(t, R, disp) for t in system.bonded)
            stress = stress + w_b.astype(stress.dtype)
        if system.body is not None:
            if body_state is None:
                raise ValueError("force_fn: a system with a rigid body needs its body_state")
            stress = stress + _rigid.body_virial(system.body, body_state, F)
        if system.external is not None:
            F = F + system.external(R, step.astype(jnp.float64) * system.dt).astype(F.dtype)
        return F, stress, energy

    return force


def _body_key(seed, step):
    return jax.random.fold_in(jax.random.key(seed.astype(jnp.uint32)), step)


def predict_positions(system: DPDSystem, state: DPDState):
    """r(t+dt) of the mobile particles (what a neighbour list must cover next)."""
    _, shift = system.space()
    dt = system.dt
    a = state.force * system.inv_mass.astype(system.dtype)[:, None]
    return shift(state.position, dt * state.velocity + 0.5 * dt * dt * a)


def _place_body(system, R, V, bs):
    body = system.body
    R = R.at[body.members].set(jnp.mod(bs.position[None, :] + _rigid.bead_arms(body, bs), system.box))
    return R, V.at[body.members].set(_rigid.bead_velocities(body, bs))


def dpd(system: DPDSystem):
    """Return `(init_fn, apply_fn)` for `system`.

    `init_fn(key, R, idx, velocity=None, body_centre=None) -> DPDState` draws Maxwell velocities
    at k_BT (total momentum removed) unless given, places the body, and evaluates the forces.
    `apply_fn(state, idx) -> DPDState` advances one step; `idx` is a dense (N, M) neighbour
    index array valid for `predict_positions(system, state)`.
    """
    force = force_fn(system)
    dtype = system.dtype
    inv_m = system.inv_mass.astype(dtype)
    dt, lam = system.dt, system.lam

    def init_fn(key, R, idx, velocity=None, body_centre=None):
        kv, kb, ks = jax.random.split(key, 3)
        R = jnp.asarray(R, dtype)
        mobile = (inv_m > 0)[:, None]
        if velocity is None:
            m = jnp.where(inv_m > 0, 1.0 / jnp.where(inv_m > 0, inv_m, 1.0), 0.0)
            kT = system.table.kT.astype(dtype)
            v = jax.random.normal(kv, R.shape, dtype) * jnp.sqrt(kT * inv_m)[:, None]
            p = jnp.sum(m[:, None] * v, axis=0) / jnp.sum(m)
            velocity = jnp.where(mobile, v - p[None, :], 0.0)
        V = jnp.asarray(velocity, dtype)
        bs = None
        if system.body is not None:
            centre = jnp.mean(R[system.body.members], axis=0) if body_centre is None else body_centre
            bs = _rigid.body_init(system.body, kb, centre, dtype)
            R, V = _place_body(system, R, V, bs)
        seed = jax.random.randint(ks, (), 0, 2**31 - 1, dtype=jnp.int64)
        step = jnp.zeros((), jnp.int64)
        F, w, e = force(R, V, step, seed, idx, bs)
        return _state(R, V, F, w, e, step, seed, bs)

    def apply_fn(state: DPDState, idx) -> DPDState:
        a = state.force * inv_m[:, None]
        R = predict_positions(system, state)
        V_pred = state.velocity + lam * dt * a
        step = state.step + 1
        bs = None
        if system.body is not None:
            bs = _rigid.body_first_half(system.body, state.body, state.force, dt,
                                        _body_key(state.seed, step))
            R, V_pred = _place_body(system, R, V_pred, bs)
        F, w, e = force(R, V_pred, step, state.seed, idx, bs)
        V = state.velocity + 0.5 * dt * (a + F * inv_m[:, None])
        if system.body is not None:
            bs = _rigid.body_second_half(system.body, bs, F, dt)
            V = V.at[system.body.members].set(_rigid.bead_velocities(system.body, bs))
        return _state(R, V, F, w, e, step, state.seed, bs)

    return init_fn, apply_fn


def _state(R, V, F, stress, energy, step, seed, bs):
    """A `DPDState`; its scalar virial is the trace of the stress."""
    return DPDState(position=R, velocity=V, force=F, virial=jnp.trace(stress), stress=stress,
                    energy=energy, step=step, seed=seed, body=bs)
