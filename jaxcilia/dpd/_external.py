"""Body forces for `DPDSystem.external`: Modules called as `f(R, t) -> (N, 3)` force.

They are added to every step's force, not derived from an energy (so they may be
non-conservative, time-dependent, or a shear drive). Particles with zero inverse mass feel them
but do not move; a rigid body's beads pass them on to the body.
"""

import math

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float


class ConstantForce(eqx.Module):
    """The same force (3,) on every particle: gravity, or a pressure drop for Poiseuille flow."""

    force: Float[Array, "3"] = eqx.field(converter=lambda f: jnp.asarray(f, jnp.float64))

    def __call__(self, R, t):
        return jnp.broadcast_to(self.force.astype(R.dtype), R.shape)


class CosineForce(eqx.Module):
    """Periodic-shear drive f_x = A cos(2π z/L) per particle (Hess 2002, J Chem Phys 116:209).

    Its steady flow is v_x(z) = v₀ cos(2π z/L) with η = n A L²/(4π² v₀), n the number density
    (`cosine_shear_viscosity`).

    Arguments:
        amplitude: A, force per particle.
        box: L, side of the cubic box, length.
    """

    amplitude: Float[Array, ""] = eqx.field(converter=lambda a: jnp.asarray(a, jnp.float64))
    box: float = eqx.field(static=True)

    def __call__(self, R, t):
        fx = self.amplitude.astype(R.dtype) * jnp.cos((2.0 * math.pi / self.box) * R[:, 2])
        return jnp.stack([fx, jnp.zeros_like(fx), jnp.zeros_like(fx)], axis=1)
