"""Counter-based pair noise: one uniform number per unordered pair (i, j) and step.

The DPD random force needs θ_ij = θ_ji (Groot & Warren 1997, eq 3) so that total momentum is
conserved. Hashing (seed, step, min(i, j), max(i, j)) gives that symmetry by construction,
needs no random state and no scatter, and makes a run reproducible from its seed alone.
The mixer is the "lowbias32" integer finaliser (C. Wellons, 2018), applied once per input word.
"""

import jax.numpy as jnp

_SQRT3 = 1.7320508075688772


def _mix(x):
    """lowbias32 finaliser: a bijection on uint32 with full avalanche."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def step_key(seed, step):
    """A uint32 word for one step of one run: mixes the run seed and the step counter."""
    s = jnp.asarray(seed).astype(jnp.uint32)
    t = jnp.asarray(step).astype(jnp.uint32)
    return _mix(_mix(s) ^ (t * jnp.uint32(0x9E3779B9)))


def pair_uniform(key, i, j, dtype=jnp.float64):
    """Uniform numbers in (0, 1), symmetric in (i, j); `key` from `step_key`.

    24 random bits per number; centred on the bin midpoints so the mean is exactly 1/2.
    """
    lo = jnp.minimum(i, j).astype(jnp.uint32)
    hi = jnp.maximum(i, j).astype(jnp.uint32)
    h = _mix(_mix(key ^ lo) + hi * jnp.uint32(0x9E3779B9))
    return ((h >> 8).astype(jnp.int32).astype(dtype) + 0.5) * (2.0**-24)


def pair_noise(key, i, j, dtype=jnp.float64):
    """Zero-mean, unit-variance noise θ_ij = θ_ji: √3·(2u − 1) with u uniform (Groot & Warren 1997)."""
    u = pair_uniform(key, i, j, dtype)
    return _SQRT3 * (2.0 * u - 1.0)
