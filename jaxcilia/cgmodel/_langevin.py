"""Implicit solvent: Langevin beads integrated with BAOAB (Leimkuhler & Matthews 2013).

Every mobile bead i has friction ζ_i and feels the engine's bonded forces (no pair forces:
there is no water). One step of length dt:

    B: v += ½dt F/m    A: x += ½dt v    O: v = c v + √((1 − c²) k_BT/m) ξ,  c = e^{−ζ dt/m}
    A: x += ½dt v      F = F(x)          B: v += ½dt F/m

Forces are −∇ of the engine's bonded terms in open space (`jax_md.space.free`). The basal body goes through the engine's own BAOAB for a `RigidSphere` in the same step, at its
own temperature. BAOAB samples the configurational distribution of a harmonic system exactly
at any stable dt, so the static checks (tip variance) carry no step-size bias to leading order.
The step is a pure function of `(model, state)`, so it vmaps over stacked models (the sweep).
"""

import jax
import jax.numpy as jnp

with jax.numpy_dtype_promotion("standard"):
    from jax_md import space

from ..dpd import DPDState, dpd
from ..dpd import _rigid
from ._builder import CGCilium

_FREE_DISPLACEMENT, _ = space.free()


def bonded_energy(model: CGCilium, R):
    """U of the bonded terms in open space (the implicit-solvent box is never wrapped), k_BT."""
    return sum(t(R, _FREE_DISPLACEMENT) for t in model.system.bonded)


def bonded_forces(model: CGCilium, R):
    """(−∇U, U) of the bonded terms in open space."""
    energy, grad = jax.value_and_grad(lambda x: bonded_energy(model, x))(R)
    return -grad, energy


def _no_pairs(n):
    """A dense neighbour list with no entries (the implicit solvent has no pair forces)."""
    return jnp.full((n, 1), n, dtype=jnp.int32)


def _noise_key(seed, step):
    return jax.random.fold_in(jax.random.fold_in(jax.random.key(seed.astype(jnp.uint32)), step), 1)


def _place_body(model, R, V, bs):
    body = model.system.body
    R = R.at[body.members].set(bs.position[None, :] + _rigid.bead_arms(body, bs))
    return R, V.at[body.members].set(_rigid.bead_velocities(body, bs))


def init_state(model: CGCilium, key) -> DPDState:
    """Maxwell velocities at the bath k_BT, the body placed, forces evaluated (engine `dpd` init)."""
    init_fn, _ = dpd(model.system)
    return init_fn(key, model.positions, _no_pairs(model.n))


def langevin_step(model: CGCilium, state: DPDState) -> DPDState:
    """One BAOAB step of the implicit-solvent model (module docstring)."""
    system = model.system
    dt = model.dt
    inv_m = system.inv_mass[:, None]
    kT = system.table.kT
    step = state.step + 1
    v = state.velocity + 0.5 * dt * state.force * inv_m
    x = state.position + 0.5 * dt * v
    c = jnp.exp(-model.friction * system.inv_mass * dt)[:, None]
    xi = jax.random.normal(_noise_key(state.seed, step), x.shape, x.dtype)
    v = c * v + jnp.sqrt((1.0 - c * c) * kT * inv_m) * xi
    x = x + 0.5 * dt * v
    bs = None
    if system.body is not None:
        key = jax.random.fold_in(jax.random.key(state.seed.astype(jnp.uint32)), step)
        bs = _rigid.body_first_half(system.body, state.body, state.force, dt, key)
        x, v = _place_body(model, x, v, bs)
    F, energy = bonded_forces(model, x)
    v = v + 0.5 * dt * F * inv_m
    if system.body is not None:
        bs = _rigid.body_second_half(system.body, bs, F, dt)
        v = v.at[system.body.members].set(_rigid.bead_velocities(system.body, bs))
    return DPDState(position=x, velocity=v, force=F, virial=jnp.zeros_like(state.virial),
                    stress=jnp.zeros_like(state.stress), energy=energy, step=step, seed=state.seed,
                    body=bs)
