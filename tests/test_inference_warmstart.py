"""The warm start of NUTS (`inference.warmstart`): the Hessian's diagonal with one product for the
whole per-cilium length block equals the full Hessian's diagonal, and the moved start is no worse."""

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree
from numpyro.infer.util import potential_energy

from jaxcilia import params as P
from jaxcilia.inference import noise as N
from jaxcilia.inference import posterior, sampler, synthetic, warmstart
from jaxcilia.inference.cohort import read_cohort
from jaxcilia.inference.model import ModelSettings


def _potential(n_per_group: int = 4):
    table = synthetic.simulate_cohort(np.random.default_rng(3), n_per_group=n_per_group)
    cohort = read_cohort(table, "untreated")
    settings = ModelSettings(noise=N.SEPlusExtra())
    key = sampler.ModelKey(settings, len(cohort.groups), 0)
    data = {**posterior._model_inputs(cohort, settings), "base": cohort.physics(P.Cilium()),
            "msd_obs_um2": jnp.asarray(cohort.msd_inf_um2)}
    with jax.numpy_dtype_promotion("standard"):
        z = jax.tree.map(lambda v: v[0], sampler.initial_points(jax.random.PRNGKey(0), data, key=key, chains=1))
    return (lambda z: potential_energy(sampler.bound_model(key), (), data, z)), z


def test_hessian_diagonal_with_one_product_for_the_lengths_equals_the_full_hessians():
    potential, z = _potential()
    x, unravel = ravel_pytree(z)
    f = lambda x: potential(unravel(x))
    with jax.numpy_dtype_promotion("standard"):
        x = x + 0.1 * jax.random.normal(jax.random.PRNGKey(1), x.shape)  # off the start, lengths included
        full = jax.jit(lambda x: jnp.diag(jax.hessian(f)(x)))(x)
        mine = jax.jit(lambda x: warmstart.hessian_diagonal(f, x, unravel, sampler.LENGTH_SITE))(x)
    assert np.ptp(np.asarray(full)) > 1.0  # the coordinates differ: the check is not of a constant
    np.testing.assert_allclose(mine, full, rtol=1e-9, atol=1e-9)


def test_warm_start_lowers_the_potential_and_bounds_the_inverse_mass():
    potential, z = _potential()
    with jax.numpy_dtype_promotion("standard"):
        moved, inverse_mass = jax.jit(lambda z: warmstart.warm_start(potential, z, sampler.LENGTH_SITE))(z)
        before, after = float(potential(z)), float(potential(moved))
        grad = ravel_pytree(jax.grad(potential)(moved))[0]
    assert after < before - 1.0
    assert float(jnp.max(jnp.abs(grad))) < 1e-3 * float(jnp.max(jnp.abs(ravel_pytree(jax.grad(potential)(z))[0])))
    assert inverse_mass.shape == ravel_pytree(z)[0].shape
    assert np.all((np.asarray(inverse_mass) > 0) & (np.asarray(inverse_mass) <= warmstart.MAX_INVERSE_MASS))
