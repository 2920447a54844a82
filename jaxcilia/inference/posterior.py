"""The posterior of one model variant: NUTS on `model.cohort_model`, assembled into ArviZ
InferenceData (prior, predictive and pointwise log-likelihood groups, named dims), the
log-likelihood with each cilium's latent length integrated out (for PSIS-LOO), and the PSIS-LOO
comparison of variants.
"""

import dataclasses
import functools
import warnings

import arviz as az
import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
from numpyro import handlers

from .. import params as P
from .. import sharding
from .._cache import exported_jit
from . import lengths as LQ
from . import model as M
from .cohort import Cohort
from .model import ModelSettings
from .sampler import (
    LENGTH_SITE, ModelKey, bound_model, constrain, initial_points, posterior_predictive, prior_predictive, run_nuts,
    sampled_lengths,
)


@dataclasses.dataclass(frozen=True)
class SamplerSettings:
    """NUTS settings: `chains` ≥ 1 (≥ 4 recommended; split over the devices, `sampler.run_nuts`),
    `warmup`/`samples` per chain, `seed`, `target_accept` (NUTS step-size target; 0.99 removes
    the rare divergences at the flat corners of the θ_bb–G/E_z posterior on the bundled
    cohort), `progress_bar`."""

    chains: int = 4
    warmup: int = 1000
    samples: int = 1000
    seed: int = 0
    target_accept: float = 0.99
    progress_bar: bool = True


def _model_inputs(cohort: Cohort, settings: ModelSettings, calibration: pd.DataFrame | None = None) -> dict:
    kw = dict(length_obs_um=jnp.asarray(cohort.length_um), group_index=jnp.asarray(cohort.group_index),
              **settings.noise.inputs(cohort))
    if settings.session_effect or settings.calibrated:
        kw["session_index"] = jnp.asarray(cohort.session_index)
    if settings.calibrated:
        k, se = calibration["k_T_pN_per_um"].to_numpy(float), calibration["k_T_se_pN_per_um"].to_numpy(float)
        kw["k_T_cal_log"], kw["k_T_cal_sd_log"] = jnp.asarray(np.log(k)), jnp.asarray(se / k)
    return kw


_CONSTANT_DIMS = {"group_index": ["cilium"], "msd_inf_se_um2": ["cilium"], "session_index": ["cilium"],
                  "k_T_cal_pN_per_um": ["session"], "k_T_cal_se_pN_per_um": ["session"]}
"""ArviZ dims of the constant data `sample_posterior` stores."""


def summary_var_names(posterior) -> list[str]:
    """The posterior variables a summary shows: the physical parameters, their log10 sites, the
    learnt noise and random-effect scales; not the internal `z_*`/`log_*` sites nor the
    per-cilium latent lengths and their population (`length_*`)."""
    return [str(v) for v in posterior.data_vars if not str(v).startswith(("z_", "log_", "length_"))]


def sample_posterior(cohort: Cohort, settings: ModelSettings, sampler: SamplerSettings, base: P.Cilium,
                     calibration: pd.DataFrame | None = None):
    """NUTS on `cohort_model` → ArviZ InferenceData with prior, predictive and log-likelihood groups.

    Every step runs a function of `sampler.py` (or `integrated_log_likelihood`) compiled once per
    model structure, with the cohort's arrays as arguments: a second fit of a same-shaped cohort
    in the same process compiles nothing, and one in a new process traces nothing (each is an
    `_cache.exported_jit`, kept beside the compilation cache). The chains start uniform in (−2, 2) on the
    unconstrained scale, their latent lengths (if sampled) at the measured ones, and are split over the
    processes of a multi-process run (`sharding.map_processes`) and, within a process, over as
    many devices as divide their number (`sharding.divisor_mesh`). With integrated lengths
    (`ModelSettings.lengths`) the posterior's `log_length_true_um` and `length_true_um` are
    drawn afterwards, one per draw, from their exact conditional (`conditional_lengths`).
    """
    key = ModelKey(settings, len(cohort.groups), len(cohort.sessions))
    inputs = {**_model_inputs(cohort, settings, calibration), "base": cohort.physics(base)}
    observed = jnp.asarray(cohort.msd_inf_um2)
    data = {**inputs, "msd_obs_um2": observed}
    k_init, k_run, k_prior, k_post = jax.random.split(jax.random.PRNGKey(sampler.seed), 4)
    chains, n = sampler.chains, sampler.samples
    with jax.numpy_dtype_promotion("standard"):  # numpyro's NUTS divides float by int sums
        z0 = initial_points(k_init, data, key=key, chains=chains)
        # dispatched before NUTS: it runs while the sampler's programs load (JAX's dispatch is asynchronous)
        prior = prior_predictive(k_prior, inputs, key=key, num_samples=chains * n)
        keys = jax.random.split(k_run, chains)
        # the chains are split over the processes of a multi-process run and gathered (`sharding`);
        # each process's share is picked on the host (an eager gather would compile)
        run = sharding.map_processes(
            lambda i: run_nuts(np.asarray(keys)[i], jax.tree.map(lambda z: np.asarray(z)[i], z0), data, key=key,
                               warmup=sampler.warmup,
                               samples=n, target_accept=sampler.target_accept,
                               progress_bar=sampler.progress_bar and sharding.is_writer(),
                               label=f"{settings.variant.name} ({chains} chains)"), chains)
    flat_z = {k: v.reshape(chains * n, *v.shape[2:]) for k, v in run["z"].items()}
    flat = constrain(flat_z, data, key=key)
    if settings.lengths == "integrate":  # each true length drawn from its conditional, per draw
        log_length = conditional_lengths(jax.random.fold_in(k_post, 1), {k: flat[k] for k in flat_z}, data,
                                         key=key)
        flat = {**flat, LENGTH_SITE: log_length, "length_true_um": jnp.exp(log_length)}
    posterior = {k: np.asarray(v).reshape(chains, n, *v.shape[1:]) for k, v in flat.items()}
    post = posterior_predictive(k_post, flat, inputs, key=key)
    loglik = integrated_log_likelihood({k: flat[k] for k in flat_z}, data, key=key)
    stats = {
        "lp": -np.asarray(run["potential_energy"]), "energy": np.asarray(run["energy"]),
        "diverging": np.asarray(run["diverging"]), "n_steps": np.asarray(run["num_steps"]),
        "acceptance_rate": np.asarray(run["accept_prob"]),
    }
    by_chain = lambda d: {k: np.asarray(v).reshape(chains, n, *np.shape(v)[1:]) for k, v in d.items()}
    prior_np = {k: np.asarray(v)[None] for k, v in prior.items()}
    coords = {"group": list(cohort.groups), "cilium": list(cohort.cilium_ids), "session": list(cohort.sessions)}
    constant = {"length_obs_um": cohort.length_um, "group_index": cohort.group_index}
    if cohort.msd_inf_se_um2 is not None:
        constant["msd_inf_se_um2"] = cohort.msd_inf_se_um2
    if cohort.session_index is not None:
        constant["session_index"] = cohort.session_index
    if calibration is not None:
        constant["k_T_cal_pN_per_um"] = calibration["k_T_pN_per_um"].to_numpy(float)
        constant["k_T_cal_se_pN_per_um"] = calibration["k_T_se_pN_per_um"].to_numpy(float)
    dims = {**M.SITE_DIMS, **_CONSTANT_DIMS, **settings.variant.dims()}
    idata = az.from_dict(
        posterior=posterior,
        sample_stats=stats,
        log_likelihood=by_chain(loglik),
        posterior_predictive=by_chain(post),
        prior={k: v for k, v in prior_np.items() if k != "msd_inf_um2"},
        prior_predictive={"msd_inf_um2": prior_np["msd_inf_um2"]},
        observed_data={"msd_inf_um2": cohort.msd_inf_um2},
        constant_data=constant,
        coords={k: v for k, v in coords.items() if v},
        dims={k: v for k, v in dims.items() if v != ["session"] or cohort.sessions},
    )
    treatment = ("cilium", [cohort.groups[i] for i in cohort.group_index])
    for name in idata.groups():
        if "cilium" in idata[name].dims:
            setattr(idata, name, idata[name].assign_coords(treatment=treatment))
    idata.posterior.attrs["summary_var_names"] = " ".join(summary_var_names(idata.posterior))
    return idata


def integrated_log_likelihood(latent: dict, data: dict, *, key: ModelKey) -> dict:
    """Pointwise log p(MSD∞_i | θ, L_obs,i) with cilium i's true length integrated out, per draw.

    PSIS-LOO on the likelihood conditional on the per-cilium latent length is unreliable —
    leaving cilium i out leaves its length latent with nothing but its measurement, so the
    importance weights are heavy-tailed (Pareto k > 0.7). Instead each draw's

        log ∫ p(MSD∞_i | L) p(L_obs,i | L) p(log L | µ_L, τ_L) d log L − log ∫ p(L_obs,i | L) p(log L | µ_L, τ_L) d log L

    is computed by the adaptive Gauss–Hermite rule of the integrated-lengths model (`lengths`:
    Laplace centre and scale per draw and cilium, `lengths.GH_NODES` nodes; docs/science.md
    §8.2), whose log integrand is the model's own log-length population, length measurement and
    plateau densities, read from its trace (`_length_terms`). All draws and cilia are one
    elementwise problem; the draws are split over as many devices as divide their number
    (`sharding.divisor_mesh`; each draw's integral is its own).

    Arguments:
        latent: posterior draws of the model's latent sample sites, leading axis = draws.
        data: the model's keyword data, `msd_obs_um2` included.
        key: the model's structure (σ_L from its settings).

    Returns:
        {"msd_inf_um2": (draws, N)} log-likelihoods.
    """
    return {"msd_inf_um2": _integrate(latent, data, key=key)}


BLOCK_ELEMENTS = 2**18
"""The LOO integral works on blocks of at most this many draw × cilium elements (2 MB an array).
Measured at 10,000 cilia and 1,000 prior draws, peak RSS: 1.5 GB in blocks, 4.8 GB as one
block, 2.1 GB for the 128-node grid the rule replaced."""


@functools.partial(exported_jit, static_argnames=("key",))
def _integrate(latent: dict, data: dict, *, key: ModelKey):
    """`integrated_log_likelihood` (one compiled program): each device's draws in blocks of
    `BLOCK_ELEMENTS` draw × cilium elements, one block after another (the last block padded
    with copies of its first draw; each element's integral is its own, `lengths.laplace`)."""

    def block(latent, data):
        group = data["group_index"]
        terms = lambda t: jax.vmap(lambda p, t: _length_terms(key, {**p, LENGTH_SITE: t}, data))(latent, t)
        joint, weights = (lambda t: sum(terms(t))), (lambda t: sum(terms(t)[:2]))
        mu, tau = latent["length_mu_log"][:, group], latent["length_sd_log"][:, group]
        obs = jnp.broadcast_to(data["length_obs_um"], mu.shape)
        t0, precision0 = LQ.start(mu, tau, obs, key.settings.length_sigma_um)
        return (LQ.log_integral(joint, *LQ.laplace(joint, t0, precision0))
                - LQ.log_integral(weights, *LQ.laplace(weights, t0, precision0)))

    def local(latent, data):
        draws, n = jax.tree.leaves(latent)[0].shape[0], data["length_obs_um"].shape[0]
        size = max(1, min(draws, BLOCK_ELEMENTS // n))
        blocks = -(-draws // size)
        padded = jax.tree.map(lambda v: jnp.concatenate([v, jnp.broadcast_to(v[:1], (blocks * size - draws, *v.shape[1:]))])
                              .reshape(blocks, size, *v.shape[1:]), latent)
        return jax.lax.map(lambda b: block(b, data), padded).reshape(blocks * size, n)[:draws]

    mesh = sharding.divisor_mesh(jax.tree.leaves(latent)[0].shape[0])
    return sharding.map_batch(local, latent, mesh=mesh, shared=(data,))


def _length_terms(key: ModelKey, point: dict, data: dict) -> tuple:
    """Per cilium, the log densities of the log-length population, the length measurement and
    the plateau at the latent values `point` (its log lengths included), read from the trace of
    the sampled-lengths model (`sampler.sampled_lengths`)."""
    model = bound_model(sampled_lengths(key))
    trace = handlers.trace(handlers.substitute(model, data=point)).get_trace(**data)
    return tuple(trace[n]["fn"].log_prob(trace[n]["value"]) for n in (LENGTH_SITE, "length_obs_um", "msd_inf_um2"))


@functools.partial(exported_jit, static_argnames=("key",))
def conditional_lengths(rng, latent: dict, data: dict, *, key: ModelKey):
    """(draws, N) log true lengths (log µm), one per posterior draw in `latent` (constrained
    values of the model's latent sites, leading axis = draws), each from its exact conditional
    p(log L_i | draw, L_obs,i, MSD∞_obs,i) ∝ the product of `_length_terms` (`lengths.draw`).
    The draws are split over the devices (`sharding.divisor_mesh`) and run one after another."""
    n_draws, n = jax.tree.leaves(latent)[0].shape[0], data["length_obs_um"].shape[0]
    uniform = jax.random.uniform(rng, (n_draws, n), dtype=float)
    group = data["group_index"]

    def one(args, data):
        point, v = args
        f = lambda t: sum(_length_terms(key, {**point, LENGTH_SITE: t}, data))
        mu, tau = point["length_mu_log"][group], point["length_sd_log"][group]
        centre, scale = LQ.laplace(f, *LQ.start(mu, tau, data["length_obs_um"], key.settings.length_sigma_um))
        return LQ.draw(f, centre, scale, v)

    local = lambda latent, uniform, data: jax.lax.map(lambda a: one(a, data), (latent, uniform))
    return sharding.map_batch(local, latent, uniform, mesh=sharding.divisor_mesh(n_draws), shared=(data,))


def compare_variants(idatas: dict) -> pd.DataFrame:
    """PSIS-LOO comparison (`arviz.compare`, stacking weights) of fitted variants, best first."""
    with warnings.catch_warnings():  # high Pareto k is reported in the table, not warned about
        warnings.simplefilter("ignore", UserWarning)
        table = az.compare(idatas, ic="loo")
        worst_k = {name: float(np.max(az.loo(d, pointwise=True).pareto_k.values)) for name, d in idatas.items()}
    table["max_pareto_k"] = [worst_k[n] for n in table.index]
    return table


