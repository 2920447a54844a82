"""Laplace / expected Fisher information of a planned study (docs/science.md §9).

The cohort model (`model.cohort_model`, run with `msd_error="se"` and the design's per-cilium
errors) is traced by numpyro at the true values on its unconstrained scale; JAX autodiff gives

- the Hessian of the log density of every site outside the cilium plate (the priors of the
  standardised parameters z, of µ_L and τ_L, with their Jacobians): the prior precision P₀;
- per cilium i, the expected information of its two observations, JᵢᵀJᵢ/s² for the locations
  of log MSD∞ and of the measured length (the expectation over the data of the Hessian of a
  normal log density with fixed scale; exact), and the Hessian of its log-length population
  density;
- its true log length as a nuisance, eliminated by the Schur complement: cilium i adds
  Iᵢ = aᵢ − bᵢbᵢᵀ/dᵢ to the marginal information of the shared parameters (errors in
  variables: a noisy length costs information through dᵢ).

Because the cilia are independent given the shared parameters, the expected information of n
cilia of a group is n·E_L[Iᵢ(L)]: the expectation over the length distribution is done by
Gauss quadrature (`study.QUAD_NODES` nodes), which is why `n_per_group` is a continuous weight
and designs of any size share one compiled function. µ_L, τ_L are set to their pseudo-true
values (the mean and sd of log L under the design's distribution). S = (P₀ + I)⁻¹ is the Laplace
posterior covariance (`method="laplace"`, column `laplace_sd_log`).
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
from numpyro import handlers
from numpyro.distributions import biject_to

from ...params import Cilium
from .. import population
from ..model import PRIORS, ModelSettings, cohort_model
from ..noise import FractionFromSE
from ..sampler import LENGTH_SITE
from .error_model import msd_rel_sigma, relaxation_time_s
from .study import Design, quadrature

OBSERVED = ("length_obs_um", "msd_inf_um2")


def _site_terms(flat_g, latent, unravel, data, key):
    """Log densities and observation locations of the cohort model at unconstrained values.

    Returns (log density of the non-cilium sites with Jacobians, per-cilium log density of the
    latent log length (N,), {observed site: (loc (N,), scale (N,))}).
    """
    model = functools.partial(cohort_model, settings=key[0], n_groups=key[1])
    z = {**unravel(flat_g), LENGTH_SITE: latent}
    seeded = handlers.seed(model, 0)
    shapes = handlers.trace(seeded).get_trace(**data)
    constrained, log_jac = {}, 0.0
    for name, value in z.items():
        t = biject_to(shapes[name]["fn"].support)
        constrained[name] = t(value)
        log_jac = log_jac + jnp.sum(t.log_abs_det_jacobian(value, constrained[name]))
    trace = handlers.trace(handlers.substitute(seeded, data=constrained)).get_trace(**data)
    glob = log_jac
    for name, site in trace.items():
        if site["type"] == "sample" and name not in OBSERVED and name != LENGTH_SITE:
            glob = glob + jnp.sum(site["fn"].log_prob(site["value"]))
    pop = trace[LENGTH_SITE]["fn"].log_prob(trace[LENGTH_SITE]["value"])
    obs = {}
    for name in OBSERVED:
        fn = trace[name]["fn"]
        fn = getattr(fn, "base_dist", fn)
        obs[name] = (jnp.broadcast_to(fn.loc, pop.shape), jnp.broadcast_to(fn.scale, pop.shape))
    return glob, pop, obs


def _ravel(sites: dict):
    """Flatten {site: value} in insertion order; returns (vector, inverse)."""
    names = list(sites)
    sizes = [int(np.size(sites[n])) for n in names]
    shapes = [jnp.shape(sites[n]) for n in names]
    flat = jnp.concatenate([jnp.reshape(sites[n], -1) for n in names])

    def unravel(v):
        parts = jnp.split(v, np.cumsum(sizes)[:-1])
        return {n: jnp.reshape(part, shape) for n, part, shape in zip(names, parts, shapes)}

    return flat, unravel


def _truth_sites(variant, k_T, log_truth, n_groups, length_mu, length_sd):
    """Unconstrained values of the model's shared sites at the truth, k_T first (`study.labels`)."""
    prior = PRIORS["k_T_pN_per_um"]
    sites = {"z_k_T_pN_per_um": (jnp.log(k_T) - prior.loc) / prior.sigma_log}
    for j, p in enumerate(variant.parameters):
        sites[f"z_{p}"] = (log_truth[:, j] - PRIORS[p].loc) / PRIORS[p].sigma_log
    sites["length_mu_log"] = length_mu
    sites["length_sd_log"] = jnp.log(length_sd)
    return sites


def inputs(design: Design, base: Cilium, k_T=None, spread=None, duration_s=None, n=None) -> dict:
    """The arrays of `expansion` for `design`; k_T, the length distribution's two numbers, the
    duration and the counts may be given as (traced) overrides."""
    variant = population.get_variant(design.variant)
    k_T = design.k_T_pN_per_um if k_T is None else k_T
    duration_s = design.duration_s if duration_s is None else duration_s
    nodes, weights = quadrature(design, spread)
    groups = design.group_names
    log_truth = np.log([[design.groups[g][p] for p in variant.parameters] for g in groups])
    sigma = []
    for g in groups:
        params = {p: design.groups[g][p] for p in variant.parameters}
        tau = relaxation_time_s(variant, base, nodes, k_T, params)
        sigma.append(jnp.broadcast_to(msd_rel_sigma(tau, duration_s, design.msd_sigma_log), nodes.shape))
    G = len(groups)
    return dict(k_T=jnp.asarray(k_T, dtype=float), log_truth=jnp.asarray(log_truth),
                n=jnp.asarray(design.counts() if n is None else n, dtype=float),
                lengths=jnp.tile(nodes, (G, 1)), weights=jnp.tile(weights, (G, 1)), sigma=jnp.stack(sigma),
                calib_precision=jnp.asarray(design.calibration_precision))


def expansion(x: dict, base: Cilium, *, variant_name: str, length_sigma_um: float) -> dict:
    """The Laplace expansion of one design's posterior at the truth (arrays in `x`, module docstring).

    x: k_T (), log_truth (G, P), n (G,), lengths (G, M) µm, weights (G, M) summing to 1 per
    group, sigma (G, M) relative MSD∞ errors, calib_precision () on log k_T; optionally
    length_mu, length_sd (G,): the length population's log mean and sd (default: the nodes').
    Returns S (posterior covariance), I (data information, calibration included), g (prior
    log-density gradient), in the flattened order of `_truth_sites` (`study.labels` first), and
    what `grid.moments` needs: the truth `flat`, the latent log lengths, the log-density and
    location functions, the Schur pieces B, d, the per-node precisions `prec` and weights `w`,
    the calibration precision `calib`.
    """
    variant = population.get_variant(variant_name)
    G, M = x["lengths"].shape
    log_L = jnp.log(x["lengths"])
    mu = x["length_mu"] if "length_mu" in x else jnp.sum(x["weights"] * log_L, axis=1)
    sd = x["length_sd"] if "length_sd" in x else jnp.sqrt(jnp.sum(x["weights"] * (log_L - mu[:, None]) ** 2, axis=1))
    flat, unravel = _ravel(_truth_sites(variant, x["k_T"], x["log_truth"], G, mu, sd))
    latent = log_L.reshape(-1)
    data = dict(length_obs_um=x["lengths"].reshape(-1), group_index=jnp.repeat(jnp.arange(G), M),
                msd_obs_um2=jnp.full(G * M, 1e-3), msd_rel_se=x["sigma"].reshape(-1), base=base)
    key = (ModelSettings(population.get_variant(variant_name), FractionFromSE(), length_sigma_um), G)
    w = (x["n"][:, None] * x["weights"]).reshape(-1)
    terms = lambda fg, l: _site_terms(fg, l, unravel, data, key)

    glob = lambda fg: terms(fg, latent)[0]
    prior_grad = jax.grad(glob)(flat)
    prior_prec = -jax.hessian(glob)(flat)
    pop_w = lambda fg, l: jnp.sum(w * terms(fg, l)[1])
    h_pop_gg = -jax.hessian(pop_w)(flat, latent)
    h_pop_gl = -jax.jacfwd(jax.grad(pop_w, argnums=1), argnums=0)(flat, latent)  # (N, P)
    ones = jnp.ones_like(latent)
    h_pop_ll = -jax.jvp(lambda l: jax.grad(pop_w, argnums=1)(flat, l), (latent,), (ones,))[1]  # diagonal

    locs = lambda fg, l: jnp.stack([terms(fg, l)[2][n][0] for n in OBSERVED])  # (2, N)
    scales = jnp.stack([terms(flat, latent)[2][n][1] for n in OBSERVED])
    J_g = jax.jacfwd(locs)(flat, latent)  # (2, N, P)
    j_l = jax.jvp(lambda l: locs(flat, l), (latent,), (ones,))[1]  # (2, N): each loc has one latent
    prec = w[None, :] / scales**2  # (2, N)
    A = h_pop_gg + jnp.einsum("kn,knp,knq->pq", prec, J_g, J_g)
    B = h_pop_gl + jnp.einsum("kn,knp,kn->np", prec, J_g, j_l)
    d = h_pop_ll + jnp.sum(prec * j_l**2, axis=0)
    info = A - jnp.einsum("np,nq,n->pq", B, B, 1.0 / jnp.where(d > 0, d, 1.0))  # a node of no cilia adds nothing
    calib = jnp.zeros_like(flat).at[0].set(x["calib_precision"] * PRIORS["k_T_pN_per_um"].sigma_log ** 2)
    info = info + jnp.diag(calib)
    S = jnp.linalg.inv(prior_prec + info)
    return dict(S=S, I=info, g=prior_grad, flat=flat, latent=latent, terms=terms, locs=locs, scales=scales, B=B, d=d,
                prec=prec, w=w, calib=calib, G=G, variant=variant)
