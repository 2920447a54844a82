"""Ready-made systems: the Groot–Warren reference fluid."""

import jax.numpy as jnp
import numpy as np

from ._integrator import DPDSystem
from ._pair import PairTable


def groot_warren_fluid(box, density=3.0, a=25.0, gamma=4.5, kT=1.0, dt=0.04, lam=0.5,
                       dtype=jnp.float64, seed=0, external=None):
    """One-type DPD fluid in a cubic box (Groot & Warren 1997 reference: ρ = 3, a = 25, γ = 4.5).

    Returns `(system, positions)`, positions uniform at random (the soft potential needs no
    lattice start), N = round(density·box³), unit masses. `external` is the body force of
    `DPDSystem.external` (e.g. `CosineForce(A, box)` for periodic-shear NEMD), or None.
    """
    n = int(round(density * box**3))
    positions = np.random.default_rng(seed).uniform(0.0, box, size=(n, 3))
    system = DPDSystem(PairTable(a, gamma, kT), box=float(box), species=jnp.zeros(n, jnp.int32),
                       inv_mass=jnp.ones(n), dt=dt, lam=lam, dtype=dtype, external=external)
    return system, jnp.asarray(positions, dtype)
