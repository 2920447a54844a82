"""Integrated lengths (`inference.lengths`, docs/science.md §8.2): the model's marginal against
the sampled-lengths model integrated by a fine trapezoid rule, for every variant and model
option; the conditional length draws against the fine-grid CDF."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpyro import handlers
from numpyro.infer import Predictive
from numpyro.infer.util import log_density

from jaxcilia.inference import lengths as LQ
from jaxcilia.inference import model as M
from jaxcilia.inference import population
from jaxcilia.inference import posterior as PO
from jaxcilia.inference.noise import FixedFraction, FractionFromSE, LearntFraction, SEPlusExtra
from jaxcilia.inference.sampler import LENGTH_SITE, ModelKey
from jaxcilia.params import Cilium

N = 8
GROUP = jnp.array([0, 0, 0, 0, 1, 1, 1, 1])
SESSION = jnp.array([0, 1, 0, 1, 0, 1, 0, 1])
FINE = np.linspace(-2.0, 2.0, 40001)
"""The reference grid in log L − log L_obs (spacing 1e-4, a hundredth of the narrowest integrand)."""
CASES = [(v, SEPlusExtra(), {}) for v in population.VARIANTS] + [
    ("shell-bb", FixedFraction(0.1), {}), ("shell-bb", LearntFraction(), {}), ("classical", FractionFromSE(), {}),
    ("shell-bb", SEPlusExtra(), dict(pooling=True, session_effect=True)),
    ("shell-drive", SEPlusExtra(), dict(calibrated=True)),
]


def _point(variant, noise, options, seed):
    """A cohort of N cilia simulated by the sampled-lengths model at a parameter point drawn near
    the prior medians (latent z ~ N(0, 0.5²)): (model data, the point's latent values but the
    lengths, the structure)."""
    rng = np.random.default_rng(seed)
    settings = M.ModelSettings(population.get_variant(variant), noise, lengths="sample", **options)
    sessions = 2 if options else 0
    length_obs = jnp.asarray(rng.uniform(2.0, 10.0, N))
    data = dict(length_obs_um=length_obs, group_index=GROUP, base=Cilium(), msd_se_um2=jnp.full(N, 5e-5),
                msd_extra_scale_um2=jnp.asarray(2e-4), msd_rel_se=jnp.full(N, 0.1))
    if sessions:
        data["session_index"] = SESSION
    if options.get("calibrated"):
        data.update(k_T_cal_log=jnp.log(jnp.array([8.0, 12.0])), k_T_cal_sd_log=jnp.array([0.05, 0.1]))
    model = functools.partial(M.cohort_model, settings=settings, n_groups=2, n_sessions=sessions)
    trace = handlers.trace(handlers.seed(model, 0)).get_trace(**data)
    point = {}
    for name, site in trace.items():
        if site["type"] == "sample" and not site["is_observed"] and name not in ("msd_inf_um2", "length_obs_um"):
            shape = np.shape(site["value"])
            point[name] = jnp.asarray(0.5 * rng.standard_normal(shape) if name.startswith("z_") else site["value"])
    point["length_mu_log"] = jnp.log(jnp.array([4.0, 6.0])) + 0.1 * jnp.asarray(rng.standard_normal(2))
    point["length_sd_log"] = jnp.asarray(rng.uniform(0.2, 0.5, 2))
    point[LENGTH_SITE] = jnp.log(length_obs) + 0.3 / length_obs * jnp.asarray(rng.standard_normal(N))
    if "z_msd_extra_sd" in point:
        point["z_msd_extra_sd"] = jnp.abs(point["z_msd_extra_sd"])
    if "session_sd_log_k_T" in point:
        point["session_sd_log_k_T"] = jnp.asarray(0.1)
    if "tau_log_G_over_Ez" in point:
        point = {**point, **{k: jnp.asarray(0.5) for k in point if k.startswith("tau_log_")}}
    sim = Predictive(model, posterior_samples=jax.tree.map(lambda v: v[None], point), return_sites=["msd_inf_um2"])
    data["msd_obs_um2"] = sim(jax.random.PRNGKey(seed), **data)["msd_inf_um2"][0]
    return data, {k: v for k, v in point.items() if k != LENGTH_SITE}, ModelKey(settings, 2, sessions)


def _fine_log_integral(key, point, data):
    """Per cilium, log ∫ of the sampled-lengths model's three length terms on the `FINE` grid
    (trapezoid), and the model's log density without them."""
    terms = lambda t: sum(PO._length_terms(key, {**point, LENGTH_SITE: t}, data))
    t0 = jnp.log(data["length_obs_um"])
    values = jax.lax.map(lambda g: terms(t0 + g), jnp.asarray(FINE), batch_size=2000)
    peak = jnp.max(values, axis=0)
    weights = jnp.exp(values - peak[None])
    h = FINE[1] - FINE[0]
    integral = peak + jnp.log(h * (jnp.sum(weights, axis=0) - 0.5 * (weights[0] + weights[-1])))
    model = functools.partial(M.cohort_model, settings=key.settings, n_groups=key.n_groups, n_sessions=key.n_sessions)
    whole, _ = log_density(model, (), data, {**point, LENGTH_SITE: t0})
    return integral, whole - jnp.sum(terms(t0))


@pytest.mark.parametrize("variant,noise,options", CASES, ids=lambda c: getattr(c, "name", None) or repr(c))
def test_marginal_is_the_sampled_model_integrated(variant, noise, options):
    """log p(data, θ) of the integrated model = the sampled model's with each length integrated
    by a fine trapezoid rule, to 1e-8 per cilium, at two points per case."""
    for seed in range(2):
        data, point, key = _point(variant, noise, options, seed)
        integral, rest = _fine_log_integral(key, point, data)
        integrated = dataclasses.replace(key.settings, lengths="integrate")
        model = functools.partial(M.cohort_model, settings=integrated, n_groups=2, n_sessions=key.n_sessions)
        got, trace = log_density(model, (), data, point)
        assert LENGTH_SITE not in trace
        assert float(got) == pytest.approx(float(rest + jnp.sum(integral)), abs=1e-8 * N)


@pytest.mark.parametrize("variant,noise,options", [CASES[3], CASES[-2]], ids=["shell-bb", "pooled-sessions"])
def test_conditional_length_draws_follow_the_fine_grid_cdf(variant, noise, options):
    """4000 draws of each cilium's log length given θ (`posterior.conditional_lengths`) against
    the CDF of the sampled model's length terms on the fine grid: Kolmogorov–Smirnov distance
    below its 1 % critical value 1.63/√4000."""
    data, point, key = _point(variant, noise, options, 5)
    n = 4000
    latent = jax.tree.map(lambda v: jnp.broadcast_to(v, (n, *jnp.shape(v))), point)
    with jax.numpy_dtype_promotion("standard"):
        draws = np.asarray(PO.conditional_lengths(jax.random.PRNGKey(0), latent, data, key=key))
    terms = lambda t: sum(PO._length_terms(key, {**point, LENGTH_SITE: t}, data))
    t0 = jnp.log(data["length_obs_um"])
    values = np.asarray(jax.lax.map(lambda g: terms(t0 + g), jnp.asarray(FINE), batch_size=2000))
    density = np.exp(values - values.max(axis=0))
    cdf = np.cumsum(density, axis=0) / density.sum(axis=0)
    for i in range(N):
        grid = np.asarray(t0[i]) + FINE
        x = np.sort(draws[:, i])
        distance = np.max(np.abs(np.arange(1, n + 1) / n - np.interp(x, grid, cdf[:, i])))
        assert distance < 1.63 / np.sqrt(n), (i, distance)


def test_small_cohort_posterior_is_the_same_either_way():
    """A 16-cilium, two-group cohort fitted with lengths integrated and sampled: the posterior
    means of log k_T, each group's log G/E_z, µ_L and two cilia's true lengths agree within
    4 Monte Carlo standard errors (arviz `mcse`)."""
    import arviz as az

    from jaxcilia.inference import fitting, synthetic

    groups = {k: v for k, v in list(synthetic.PAPER_VALUES.items())[:2]}
    table = synthetic.simulate_cohort(np.random.default_rng(3), groups, n_per_group=8, variant="shell")
    fits = {mode: fitting.fit(table, "shell", chains=2, warmup=400, samples=600, seed=1, progress_bar=False,
                              lengths=mode) for mode in ("integrate", "sample")}
    checked = {"log_k_T_pN_per_um": None, "log_G_over_Ez": None, "length_mu_log": None, "log_length_true_um": [0, 9]}
    for name, index in checked.items():
        a, b = (f.idata.posterior[name] for f in fits.values())
        if index is not None:
            a, b = a.isel(cilium=index), b.isel(cilium=index)
        diff = (a.mean(("chain", "draw")) - b.mean(("chain", "draw"))).values
        se = np.sqrt(az.mcse(a.to_dataset(), method="mean")[name].values ** 2
                     + az.mcse(b.to_dataset(), method="mean")[name].values ** 2)
        assert np.all(np.abs(diff) < 4 * se), (name, diff, se)


def test_the_search_for_one_centre_leaves_every_other_centre_as_it_is_alone():
    """`lengths.laplace`'s search is per element: in a batch where one log integrand peaks 2.5
    log-units below its start (beyond what the capped Newton steps reach) the search finds that
    peak, and every other element's centre and scale are bit for bit those it gets alone (so the
    numbers do not depend on how draws and cilia are batched or split over devices)."""
    peaks, widths = jnp.array([0.0, 0.1, -2.5, 0.2]), jnp.array([0.3, 0.2, 0.05, 0.4])
    f = lambda t, p=peaks, w=widths: -jnp.cosh((t - p) / w)  # noqa: E731 — mode p, curvature −1/w² there
    centre, scale = LQ.laplace(f, jnp.zeros(4), jnp.ones(4))
    np.testing.assert_allclose(centre, peaks, rtol=0, atol=1e-6)
    np.testing.assert_allclose(scale, widths, rtol=1e-6)
    for i in (0, 1, 3):
        alone = LQ.laplace(functools.partial(f, p=peaks[i:i + 1], w=widths[i:i + 1]), jnp.zeros(1), jnp.ones(1))
        assert (float(centre[i]), float(scale[i])) == (float(alone[0][0]), float(alone[1][0]))


def test_the_loo_integral_in_blocks_equals_each_draw_alone():
    """`posterior.integrated_log_likelihood` over more draw × cilium elements than one block
    (`BLOCK_ELEMENTS`: several blocks, the last padded) gives each draw the values it gets in a
    call of its own (its accuracy: `test_inference_fit`, against scipy's quadrature)."""
    data, point, key = _point("shell-bb", SEPlusExtra(), {}, 3)
    draws = 2 * (PO.BLOCK_ELEMENTS // N) + 7  # odd: on one device, three blocks, the last padded
    rng = np.random.default_rng(5)
    latent = {k: jnp.broadcast_to(v, (draws, *np.shape(v))) + (0.05 * rng.standard_normal((draws, *np.shape(v)))
                                                              if k.startswith("z_") else 0.0)
              for k, v in point.items()}
    ll = np.asarray(PO.integrated_log_likelihood(latent, data, key=key)["msd_inf_um2"])
    for i in (0, draws // 2, draws - 1):
        one = {k: v[i:i + 1] for k, v in latent.items()}
        alone = np.asarray(PO.integrated_log_likelihood(one, data, key=key)["msd_inf_um2"])[0]
        np.testing.assert_allclose(ll[i], alone, rtol=1e-12, atol=0)


@pytest.mark.parametrize("variant,noise,options", CASES, ids=lambda c: getattr(c, "name", None) or repr(c))
def test_the_loo_integral_is_the_fine_rule_for_every_variant_and_likelihood(variant, noise, options):
    """`posterior.integrated_log_likelihood` = log ∫ (population × measurement × plateau) − log ∫
    (population × measurement), both by the fine trapezoid rule, to 2e-6 per cilium, for every
    variant, likelihood and model option (calibrated and per-session trap stiffness included)."""
    data, point, key = _point(variant, noise, options, 4)
    latent = {k: jnp.asarray(v)[None] for k, v in point.items()}
    got = np.asarray(PO.integrated_log_likelihood(latent, data, key=key)["msd_inf_um2"])[0]
    t0 = jnp.log(data["length_obs_um"])
    values = jax.lax.map(lambda g: jnp.stack(PO._length_terms(key, {**point, LENGTH_SITE: t0 + g}, data)),
                         jnp.asarray(FINE), batch_size=2000)  # (nodes, 3, N)
    log_fine = lambda v: jax.scipy.special.logsumexp(v, axis=0, b=np.where(  # noqa: E731 — trapezoid weights
        np.isin(np.arange(FINE.size), [0, FINE.size - 1]), 0.5, 1.0)[:, None])
    want = np.asarray(log_fine(values.sum(axis=1)) - log_fine(values[:, :2].sum(axis=1)))
    np.testing.assert_allclose(got, want, rtol=0, atol=2e-6)
