"""A rigid sphere of beads with its own Langevin thermostat (the basal body, docs/science.md §5.2).

The beads move as one body: position X (centre of mass, unwrapped), rotation matrix Q,
velocity V and space-frame angular velocity ω. Bead k sits at X + Q b_k. The body feels the
sum of the forces on its beads, F = Σ f_k, and their torque τ = Σ (Q b_k) × f_k; central pair
forces between its own beads cancel in both. Its own thermostat (friction Γ_t, Γ_r at k_BT_b)
is integrated with the BAOAB splitting (exact Ornstein–Uhlenbeck "O" step), so the body's
kinetic temperature is its own k_BT_b, whatever the bath's.
Rotation uses the isotropic part I = ⅔ Σ m_k |b_k|² of the inertia tensor (exact for a
spherically symmetric bead layout; `sphere_of_beads` layouts are isotropic to O(1/n)).

`DrivenSphere` is the same body with prescribed kinematics instead: unrotated, its centre at
anchor + (u_x, u_y, 0), each u an Ornstein–Uhlenbeck process advanced exactly every step (an
imposed basal-body displacement, `jaxcilia.models.basal_drive`); the forces on it do no work.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int


class RigidSphere(eqx.Module):
    """Static description of the body.

    Arguments:
        members: (K,) particle indices of the beads.
        offsets: (K, 3) body-frame bead positions b_k relative to the centre of mass, length.
        bead_mass: mass of one bead.
        kT: the body's own thermostat temperature k_BT_b, energy.
        friction: translational friction Γ_t, mass/time.
        rot_friction: rotational friction Γ_r, mass·length²/time.
    """

    members: Int[Array, " K"]
    offsets: Float[Array, "K 3"]
    bead_mass: Float[Array, ""]
    kT: Float[Array, ""]
    friction: Float[Array, ""]
    rot_friction: Float[Array, ""]

    @property
    def mass(self):
        return self.bead_mass * self.offsets.shape[0]

    @property
    def inertia(self):
        return (2.0 / 3.0) * self.bead_mass * jnp.sum(self.offsets * self.offsets)


class DrivenSphere(RigidSphere):
    """A `RigidSphere` whose centre is moved laterally by an imposed OU process (module docstring).

    Arguments (besides `RigidSphere`'s; its kT and frictions are unused):
        anchor: (3,) rest position of the centre, length.
        var_u: ⟨u²⟩ per lateral axis, length².
        tau_u: correlation time τ_bb of u, time.
    """

    anchor: Float[Array, "3"]
    var_u: Float[Array, ""]
    tau_u: Float[Array, ""]


class BodyState(eqx.Module):
    """Dynamic state of the body: X (3,), Q (3, 3), V (3,), ω (3,)."""

    position: Float[Array, "3"]
    rotation: Float[Array, "3 3"]
    velocity: Float[Array, "3"]
    omega: Float[Array, "3"]


def sphere_of_beads(n, radius):
    """n bead offsets on a sphere of `radius` (Fibonacci lattice), centred on their mean."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (1.0 + 5**0.5) * k
    s = np.sqrt(1.0 - z * z)
    b = radius * np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)
    return jnp.asarray(b - b.mean(axis=0), dtype=jnp.float64)


def rodrigues(phi):
    """Rotation matrix exp([φ]×) for a rotation vector φ (3,)."""
    theta2 = jnp.sum(phi * phi)
    theta = jnp.sqrt(theta2)
    small = theta2 < 1e-12
    safe = jnp.where(small, 1.0, theta)
    a = jnp.where(small, 1.0 - theta2 / 6.0, jnp.sin(safe) / safe)
    b = jnp.where(small, 0.5 - theta2 / 24.0, (1.0 - jnp.cos(safe)) / (safe * safe))
    k = jnp.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]],
                  dtype=phi.dtype)
    return jnp.eye(3, dtype=phi.dtype) + a * k + b * (k @ k)


def body_init(body: RigidSphere, key, centre, dtype):
    """Body centred at `centre` (3,), unrotated, with V and ω drawn at its own k_BT_b."""
    kv, kw = jax.random.split(key)
    m, inertia = body.mass.astype(dtype), body.inertia.astype(dtype)
    kT = body.kT.astype(dtype)
    return BodyState(
        position=jnp.asarray(centre, dtype=dtype),
        rotation=jnp.eye(3, dtype=dtype),
        velocity=jax.random.normal(kv, (3,), dtype) * jnp.sqrt(kT / m),
        omega=jax.random.normal(kw, (3,), dtype) * jnp.sqrt(kT / inertia),
    )


def bead_arms(body: RigidSphere, bs: BodyState):
    """Space-frame arms Q b_k (K, 3)."""
    return body.offsets.astype(bs.rotation.dtype) @ bs.rotation.T


def bead_velocities(body: RigidSphere, bs: BodyState):
    """Bead velocities V + ω × Q b_k (K, 3)."""
    return bs.velocity[None, :] + jnp.cross(bs.omega, bead_arms(body, bs))


def force_torque(body: RigidSphere, bs: BodyState, force):
    """Total force and torque on the body from the per-particle forces (N, 3)."""
    f = force[body.members]
    return jnp.sum(f, axis=0), jnp.sum(jnp.cross(bead_arms(body, bs), f), axis=0)


def body_virial(body: RigidSphere, bs: BodyState, force):
    """The body's virial correction −Σ_k (Q b_k) ⊗ f_k (3, 3, float64), f_k the force on bead k.

    Molecular (centre-of-mass) convention for a rigid body (Allen & Tildesley 2017, Computer
    Simulation of Liquids, §2.4): the forces on the beads act at the centre X, so with the atomic
    Σ r_k ⊗ f_k already in the pair and bonded virials, the arm part is taken off. This removes
    the body's internal pair forces exactly (they are balanced by the rigid constraint), and the
    body's kinetic part is M V ⊗ V (`_observables.kinetic_tensor`). The body's own thermostat
    forces are a bath, left out like a fix langevin's in LAMMPS.
    """
    arms = bead_arms(body, bs).astype(jnp.float64)
    return -arms.T @ force[body.members].astype(jnp.float64)


def _driven_step(body: DrivenSphere, bs: BodyState, dt, key):
    """u(t + dt) = a u(t) + √((1 − a²)⟨u²⟩) ξ, a = e^{−dt/τ}, exact; V = Δx/dt, no rotation."""
    dtype = bs.position.dtype
    a = jnp.exp(-dt / body.tau_u.astype(dtype))
    anchor = body.anchor.astype(dtype)
    u = (bs.position - anchor)[:2]
    u = a * u + jnp.sqrt((1.0 - a * a) * body.var_u.astype(dtype)) * jax.random.normal(key, (2,), dtype)
    x = anchor.at[:2].add(u)
    return BodyState(x, jnp.eye(3, dtype=dtype), (x - bs.position) / dt, jnp.zeros(3, dtype))


def body_first_half(body: RigidSphere, bs: BodyState, force, dt, key):
    """B-A-O-A of BAOAB: half kick with the old force, drift, exact OU step, drift.

    A `DrivenSphere` takes its prescribed step instead (`_driven_step`).
    """
    if isinstance(body, DrivenSphere):
        return _driven_step(body, bs, dt, key)
    dtype = bs.position.dtype
    m, inertia = body.mass.astype(dtype), body.inertia.astype(dtype)
    kT = body.kT.astype(dtype)
    F, tau = force_torque(body, bs, force)
    v = bs.velocity + 0.5 * dt * F / m
    w = bs.omega + 0.5 * dt * tau / inertia
    x = bs.position + 0.5 * dt * v
    q = rodrigues(0.5 * dt * w) @ bs.rotation
    c_t = jnp.exp(-body.friction.astype(dtype) * dt / m)
    c_r = jnp.exp(-body.rot_friction.astype(dtype) * dt / inertia)
    xi = jax.random.normal(key, (2, 3), dtype)
    v = c_t * v + jnp.sqrt((1.0 - c_t * c_t) * kT / m) * xi[0]
    w = c_r * w + jnp.sqrt((1.0 - c_r * c_r) * kT / inertia) * xi[1]
    x = x + 0.5 * dt * v
    q = rodrigues(0.5 * dt * w) @ q
    return BodyState(x, q, v, w)


def body_second_half(body: RigidSphere, bs: BodyState, force, dt):
    """Final B of BAOAB: half kick with the new force (none for a `DrivenSphere`)."""
    if isinstance(body, DrivenSphere):
        return bs
    dtype = bs.position.dtype
    F, tau = force_torque(body, bs, force)
    v = bs.velocity + 0.5 * dt * F / body.mass.astype(dtype)
    w = bs.omega + 0.5 * dt * tau / body.inertia.astype(dtype)
    return BodyState(bs.position, bs.rotation, v, w)


def body_kinetic_temperature(body: RigidSphere, bs: BodyState):
    """(M V² + I ω²)/6 for the body's six degrees of freedom, energy."""
    dtype = bs.position.dtype
    ke2 = body.mass.astype(dtype) * jnp.sum(bs.velocity**2)
    ke2 = ke2 + body.inertia.astype(dtype) * jnp.sum(bs.omega**2)
    return ke2 / 6.0
