"""Implicit solvent: Langevin beads integrated with BAOAB (Leimkuhler & Matthews 2013).

Every mobile bead i has friction ζ_i and feels the engine's bonded forces (no pair forces:
there is no water). One step of length dt:

    B: v += ½dt F/m    A: x += ½dt v    O: v = c v + √((1 − c²) k_BT/m) ξ,  c = e^{−ζ dt/m}
    A: x += ½dt v      F = F(x)          B: v += ½dt F/m

Forces are −∇ of the engine's bonded terms in open space (`jax_md.space.free`). The basal body goes through the engine's own BAOAB for a `RigidSphere` in the same step, at its
own temperature. BAOAB samples the configurational distribution of a harmonic system exactly
at any stable dt, so the static checks (tip variance) carry no step-size bias to leading order.
The step is a pure function of `(model, state)`, so it vmaps over stacked models (the sweep).

**Overdamped** (`CGConfig(dynamics="overdamped")`, Brownian dynamics, the physical limit of a
µm filament at Re ≪ 1; docs/science.md §5.5): no masses, every mobile bead and the body's six
rigid coordinates obey ζ ẋ = F + √(2ζk_BT) ξ, stepped by the Leimkuhler–Matthews scheme
(the high-friction limit of BAOAB; Leimkuhler & Matthews 2013, Appl Math Res Express 2013:34)

    x_{n+1} = x_n + dt F(x_n)/ζ + √(k_BT dt/(2ζ)) (ξ_n + ξ_{n+1}),

which samples a harmonic configuration exactly at any stable dt (λ dt < 2, λ the rate of
a mode) and relaxes mode λ at −ln(1 − λdt)/dt = λ(1 + λdt/2 + …). ξ_n is redrawn from the
counter-based key of step n, so the state carries nothing extra. The body rotates by
exp([dt τ/Γ_r + noise]×) (its own k_BT_bb); velocities are zero (there is no kinetic
temperature); a `DrivenSphere` takes its prescribed step as in BAOAB.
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


def bonded_forces(model: CGCilium, R, step=None):
    """(−∇U, U) of the bonded terms in open space, plus `system.external(R, step·dt)` if any."""
    energy, grad = jax.value_and_grad(lambda x: bonded_energy(model, x))(R)
    external = model.system.external
    if external is None or step is None:
        return -grad, energy
    return -grad + external(R, step.astype(jnp.float64) * model.dt).astype(R.dtype), energy


def _no_pairs(n):
    """A dense neighbour list with no entries (the implicit solvent has no pair forces)."""
    return jnp.full((n, 1), n, dtype=jnp.int32)


def _body_key(seed, step):
    return jax.random.fold_in(jax.random.key(seed.astype(jnp.uint32)), step)


def _noise_key(seed, step):
    return jax.random.fold_in(_body_key(seed, step), 1)


def _place_body(model, R, V, bs):
    body = model.system.body
    R = R.at[body.members].set(bs.position[None, :] + _rigid.bead_arms(body, bs))
    return R, V.at[body.members].set(_rigid.bead_velocities(body, bs))


def init_state(model: CGCilium, key) -> DPDState:
    """Maxwell velocities at the bath k_BT, the body placed, forces evaluated (engine `dpd` init)."""
    init_fn, _ = dpd(model.system)
    return init_fn(key, model.positions, _no_pairs(model.n))


def langevin_step(model: CGCilium, state: DPDState) -> DPDState:
    """One step of the implicit-solvent model: BAOAB, or Brownian dynamics for an overdamped
    model (module docstring)."""
    if model.dynamics == "overdamped":
        return _brownian_step(model, state)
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
        bs = _rigid.body_first_half(system.body, state.body, state.force, dt, _body_key(state.seed, step))
        x, v = _place_body(model, x, v, bs)
    F, energy = bonded_forces(model, x, step)
    v = v + 0.5 * dt * F * inv_m
    if system.body is not None:
        bs = _rigid.body_second_half(system.body, bs, F, dt)
        v = v.at[system.body.members].set(_rigid.bead_velocities(system.body, bs))
    return DPDState(position=x, velocity=v, force=F, virial=jnp.zeros_like(state.virial),
                    stress=jnp.zeros_like(state.stress), energy=energy, step=step, seed=state.seed,
                    body=bs)


def _body_brownian(model: CGCilium, bs, force, seed, step):
    """The body's overdamped step: centre and rotation vector as beads of friction Γ_t, Γ_r at k_BT_bb."""
    body, dt = model.system.body, model.dt
    if isinstance(body, _rigid.DrivenSphere):
        return _rigid.body_first_half(body, bs, force, dt, _body_key(seed, step))
    F, tau = _rigid.force_torque(body, bs, force)
    xi = (jax.random.normal(_body_key(seed, step), (2, 3), F.dtype)
          + jax.random.normal(_body_key(seed, step - 1), (2, 3), F.dtype))
    x = bs.position + dt * F / body.friction + jnp.sqrt(body.kT * dt / (2.0 * body.friction)) * xi[0]
    phi = dt * tau / body.rot_friction + jnp.sqrt(body.kT * dt / (2.0 * body.rot_friction)) * xi[1]
    zero = jnp.zeros(3, F.dtype)
    return _rigid.BodyState(x, _rigid.rodrigues(phi) @ bs.rotation, zero, zero)


def _brownian_step(model: CGCilium, state: DPDState) -> DPDState:
    """One Leimkuhler–Matthews Brownian-dynamics step (module docstring)."""
    system, dt = model.system, model.dt
    step = state.step + 1
    mobile = (system.inv_mass > 0)[:, None]
    zeta = jnp.where(mobile, model.friction[:, None], 1.0)
    shape, dtype = state.position.shape, state.position.dtype
    xi = (jax.random.normal(_noise_key(state.seed, step), shape, dtype)
          + jax.random.normal(_noise_key(state.seed, state.step), shape, dtype))
    move = dt * state.force / zeta + jnp.sqrt(system.table.kT * dt / (2.0 * zeta)) * xi
    x = state.position + jnp.where(mobile, move, 0.0)
    v = jnp.zeros_like(state.velocity)
    bs = None
    if system.body is not None:
        bs = _body_brownian(model, state.body, state.force, state.seed, step)
        x, v = _place_body(model, x, v, bs)
        v = jnp.zeros_like(v)
    F, energy = bonded_forces(model, x, step)
    return DPDState(position=x, velocity=v, force=F, virial=jnp.zeros_like(state.virial),
                    stress=jnp.zeros_like(state.stress), energy=energy, step=step, seed=state.seed, body=bs)
