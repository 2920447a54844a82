"""The numpyro model: its log density against an independent scipy evaluation, and its prior
predictive against the forward model plus the stated noise."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpyro.infer import Predictive
from numpyro.infer.util import log_density
from scipy import stats

from jaxcilia.inference import model as M
from jaxcilia.inference import population
from jaxcilia.inference.noise import FixedFraction, LearntFraction
from jaxcilia.params import Cilium

L_OBS = jnp.array([2.5, 4.0, 7.0, 9.5])
GROUP = jnp.array([0, 0, 1, 1])
MSD = jnp.array([5.0e-4, 5.3e-4, 5.5e-4, 5.4e-4])


def test_log_density_matches_scipy():
    settings = M.ModelSettings(variant=population.get_variant("shell-bb"), noise=FixedFraction(0.1), length_sigma_um=0.3)
    z = {"z_k_T_pN_per_um": jnp.asarray(0.3), "z_G_over_Ez": jnp.array([0.1, -0.4]),
         "z_theta_bb_um4_per_pN": jnp.array([-0.2, 0.5]),
         "length_mu_log": jnp.array([1.2, 1.9]), "length_sd_log": jnp.array([0.3, 0.6]),
         "log_length_true_um": jnp.log(jnp.array([2.7, 3.8, 7.1, 9.0]))}
    model = functools.partial(M.cohort_model, settings=settings, base=Cilium(), n_groups=2)
    got, _ = log_density(model, (L_OBS, GROUP), {"msd_obs_um2": MSD}, z)
    prior = {n: M.PRIORS[n] for n in ("k_T_pN_per_um", "G_over_Ez", "theta_bb_um4_per_pN")}
    k_T = prior["k_T_pN_per_um"].median * np.exp(prior["k_T_pN_per_um"].sigma_log * 0.3)
    g = prior["G_over_Ez"].median * np.exp(prior["G_over_Ez"].sigma_log * np.asarray(z["z_G_over_Ez"]))
    th = prior["theta_bb_um4_per_pN"].median * np.exp(prior["theta_bb_um4_per_pN"].sigma_log * np.asarray(z["z_theta_bb_um4_per_pN"]))
    length = np.exp(np.asarray(z["log_length_true_um"]))
    mu, sd = np.asarray(z["length_mu_log"]), np.asarray(z["length_sd_log"])
    mean = np.asarray(population.msd_inf(population.get_variant("shell-bb"), Cilium(), jnp.asarray(length), k_T,
                                         {"G_over_Ez": jnp.asarray(g[np.asarray(GROUP)]),
                                          "theta_bb_um4_per_pN": jnp.asarray(th[np.asarray(GROUP)])}))
    expected = (
        sum(stats.norm.logpdf(np.asarray(v)).sum() for k, v in z.items() if k.startswith("z_"))
        + stats.norm.logpdf(mu, np.log(5.0), 0.75).sum() + stats.halfnorm.logpdf(sd, scale=0.5).sum()
        + stats.norm.logpdf(np.log(length), mu[np.asarray(GROUP)], sd[np.asarray(GROUP)]).sum()
        + stats.norm.logpdf(np.asarray(L_OBS), length, 0.3).sum()
        + stats.lognorm.logpdf(np.asarray(MSD), s=0.1, scale=mean).sum()
    )
    assert float(got) == pytest.approx(expected, rel=1e-10)


@pytest.mark.parametrize("variant", ["classical", "shell-bb"])
def test_prior_predictive_noise_is_the_stated_lognormal(variant):
    """log(MSD_obs / MSD∞(L_true; θ)) over 4000 prior draws: mean 0 ± 4 se, sd 0.1 within 4 se."""
    settings = M.ModelSettings(variant=population.get_variant(variant), noise=FixedFraction(0.1))
    model = functools.partial(M.cohort_model, settings=settings, base=Cilium(), n_groups=2)
    draws = Predictive(model, num_samples=4000)(jax.random.PRNGKey(0), L_OBS, GROUP)
    v = population.get_variant(variant)
    params = {n: draws[n][:, GROUP] for n in v.parameters}
    mean = population.msd_inf(v, Cilium(), draws["length_true_um"], draws["k_T_pN_per_um"][:, None], params)
    r = np.log(np.asarray(draws["msd_inf_um2"]) / np.asarray(mean)).ravel()
    n = r.size
    assert abs(r.mean()) < 4 * 0.1 / np.sqrt(n)
    assert r.std() == pytest.approx(0.1, abs=4 * 0.1 / np.sqrt(2 * n))
    # true lengths come from each group's log-normal population (the prior ignores L_obs)
    index = np.asarray(GROUP)
    dl = (np.log(np.asarray(draws["length_true_um"])) - np.asarray(draws["length_mu_log"])[:, index]) / np.asarray(
        draws["length_sd_log"])[:, index]
    assert dl.std() == pytest.approx(1.0, abs=4 / np.sqrt(2 * dl.size))


def test_session_effect_and_learned_sigma_sites():
    settings = M.ModelSettings(noise=LearntFraction(), session_effect=True, pooling=True)
    model = functools.partial(M.cohort_model, settings=settings, base=Cilium(), n_groups=2, n_sessions=2)
    draws = Predictive(model, num_samples=200)(jax.random.PRNGKey(1), L_OBS, GROUP, session_index=jnp.array([0, 1, 0, 1]))
    for site in ("msd_sigma_log", "session_sd_log_k_T", "z_session", "tau_log_G_over_Ez", "G_over_Ez"):
        assert site in draws
    assert draws["G_over_Ez"].shape == (200, 2)
    assert np.all(np.asarray(draws["msd_sigma_log"]) > 0)
