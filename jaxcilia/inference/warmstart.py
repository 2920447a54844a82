"""Where a NUTS chain starts its warmup, and with which metric (docs/science.md §8.2, "Warm start").

Each chain's own random start (`sampler.initial_points`) is moved to the nearest mode of the
potential (the negative log joint on the unconstrained scale) by `OPT_STEPS` L-BFGS steps
(optax), and the diagonal of the potential's Hessian H there gives the initial inverse mass
matrix 1/max(Hᵢᵢ, 1): the precision each coordinate has with the others held, never wider than
the unit scale of the standardised priors (z ~ N(0, 1); a flat or concave direction gets 1).
Warmup then adapts step size and mass matrix as before (numpyro's windows), so the chain is an
exact NUTS chain of the same posterior after warmup: only where warmup begins changes.

Why: from a random start with the identity metric, the 10,000 per-cilium log lengths (sd
≈ σ_L/L ≈ 0.05) and the globals the whole cohort pins (sd ≈ 0.005 in z) force tiny steps for
most of a short warmup, and the one mass-matrix window of a 100-iteration warmup is estimated
from chains still travelling (2 × (100 + 100): 383 and 767 leapfrog steps per iteration after
warmup from a random start at 1,000 and 10,000 cilia, 95 and 191 from the warm start;
`benchmarks/cohort_scale.py`).

The Hessian's diagonal costs one Hessian-vector product per coordinate of every site but the
per-cilium log lengths (`LENGTH_SITE`), and one for all of those: each length enters only its
own measurement, plateau and population terms, so their block of H is diagonal and H·1 on that
block is its diagonal (tested against the full Hessian).
"""

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.flatten_util import ravel_pytree

OPT_STEPS = 200
"""L-BFGS iterations from each chain's start (each one gradient and its line search's)."""
MAX_INVERSE_MASS = 1.0
"""The initial inverse mass never exceeds the standardised priors' variance."""


def _minimise(f, x0):
    """`OPT_STEPS` L-BFGS steps on f from x0; x0 itself where the run ends non-finite or higher."""
    opt = optax.lbfgs()
    value_and_grad = optax.value_and_grad_from_state(f)

    def step(carry, _):
        x, state = carry
        value, grad = value_and_grad(x, state=state)
        updates, state = opt.update(grad, state, x, value=value, grad=grad, value_fn=f)
        return (optax.apply_updates(x, updates), state), None

    x = jax.lax.scan(step, (x0, opt.init(x0)), None, length=OPT_STEPS)[0][0]
    better = jnp.all(jnp.isfinite(x)) & (f(x) <= f(x0))
    return jnp.where(better, x, x0)


def hessian_diagonal(f, x, unravel, length_site: str) -> jnp.ndarray:
    """The diagonal of f's Hessian at the flat point x (module docstring: one product per
    coordinate outside `length_site`, one for all of `length_site`, whose block is diagonal)."""
    shapes = unravel(x)
    in_block = np.concatenate([np.full(int(np.prod(np.shape(shapes[k]))), k == length_site) for k in sorted(shapes)])
    hvp = lambda v: jax.jvp(jax.grad(f), (x,), (v,))[1]
    others = np.nonzero(~in_block)[0]
    basis = jnp.zeros((len(others), x.shape[0]), x.dtype).at[np.arange(len(others)), others].set(1.0)
    diag = jnp.zeros_like(x).at[others].set(jax.vmap(hvp)(basis)[np.arange(len(others)), others])
    if in_block.any():
        diag = jnp.where(in_block, hvp(jnp.asarray(in_block, x.dtype)), diag)
    return diag


def warm_start(potential, z: dict, length_site: str) -> tuple[dict, jnp.ndarray]:
    """(the chain's start moved to its nearest mode, the initial diagonal inverse mass matrix
    in `ravel_pytree` order) for the potential `potential`(z) from the start `z` (module docstring)."""
    x0, unravel = ravel_pytree(z)
    f = lambda x: potential(unravel(x))
    x = _minimise(f, x0)
    inverse_mass = 1.0 / jnp.maximum(hessian_diagonal(f, x, unravel, length_site), 1.0 / MAX_INVERSE_MASS)
    return unravel(x), jnp.where(jnp.isfinite(inverse_mass), inverse_mass, MAX_INVERSE_MASS)
