"""Study design: what a planned cohort can identify, before anyone traps a cilium.

A planned study (`Design`) — groups with their cilia counts and assumed true values, a length
distribution, the trap stiffness, the recording duration and sample rate, the length
measurement error, the model variant — is mapped to what a `jc.fit` of its data would report:
per free parameter the expected posterior sd of its log, the contraction 1 − var_post/var_prior
and the fit report's own verdict (`diagnostics.verdict`), and per group contrast the
probability that its 90 % interval excludes a ratio of 1.

**Laplace / expected Fisher information.** The cohort model (`model.cohort_model`, run with
`msd_error="se"` and the design's per-cilium errors) is traced by numpyro at the true values
on its unconstrained scale; JAX autodiff gives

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
Gauss quadrature (`QUAD_NODES` nodes: Legendre for a uniform range, Hermite for a log-normal),
which is why `n_per_group` is a continuous weight and designs of any size share one compiled
function, vmapped over many designs (`evaluate_many`). µ_L, τ_L are set to their pseudo-true
values (the mean and sd of log L under the design's distribution). S = (P₀ + I)⁻¹ is the Laplace
posterior covariance (`method="laplace"`, column `laplace_sd_log`).

**Grid posteriors over simulated cohorts (default, `method="grid"`).** The Laplace Gaussian is
overconfident where a likelihood flattens — a small G/E_z makes k_cil vanish beside k_T, and
the posterior grows a tail into the prior. So per group its own parameters are put on a grid
(trapezoid weights; axes over ±8 Laplace sds joined with the prior's ±4.5 sds), the other
parameters follow their Laplace conditional means, log k_T and the latent log lengths are
re-optimised by guarded Newton steps at each point, and the log density is the expected one
plus the data noise of `COHORTS` simulated cohorts (a quadrature node standing for w cilia
carries noise of sd s/√w). Posterior sd, contraction, 90 % coverage of the truth and the
detection probability of a contrast (its groups' grid posteriors combined as Gaussians) are
averaged over those cohorts. `benchmarks/design.py` checks them against real NUTS fits.

**MSD∞ error versus recording time.** The relative error of one cilium's MSD∞ is
σᵢ² = σ_extra² + (a·√(τᵢ/T))², T the recording duration, τᵢ = γ₀Lᵢ/k_eff(Lᵢ) the tip's
relaxation time (eq 7's drag γ = γ₀L; γ₀ from `Cilium`), a = `MSD_REL_SE_PREFACTOR`, fitted by
`benchmarks/design.py --calibrate` to the scatter of `analysis.fit_axis` estimates on exact OU
traces (`tests/test_design.py` checks it on fresh traces); σ_extra (default 0.1, the fits'
default) is every error beyond the recording's statistics (drift, calibration, biology). A
recording shorter than the analysis' fit window needs (`analysis.fit.fit_window`: 2·20 blocks
of the largest lag, 10 τ or 8 samples) is refused.
"""

import dataclasses
import functools
import math
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
from numpyro import handlers
from numpyro.distributions import biject_to
from scipy import stats

from .. import _x64  # noqa: F401
from ..analysis.fit import MIN_BLOCKS
from ..errors import InputError
from ..models import hydro
from ..params import Cilium
from ..traces import positive_number as cohort_positive
from . import diagnostics, population
from .model import LENGTH_PRIORS, PRIORS, ModelSettings, cohort_model
from .noise import FractionFromSE
from .sampler import LENGTH_SITE
from .synthetic import PAPER_K_T_PN_PER_UM, PAPER_VALUES

MSD_REL_SE_PREFACTOR = 1.61
"""a in σ_rec = a·√(τ/T): fitted to the scatter of fit_axis on 200 OU axes at each of T/τ = 1e3,
3e3, 1e4, 3e4 and τ = 4, 16 samples (benchmarks/design.py --calibrate: a = 1.605 ± 1.4 %; a free
power law gives the exponent −0.485; the sample variance's theory is √2)."""
QUAD_NODES = 16
"""Gauss quadrature nodes of the length distribution per group."""
LEVEL = 0.9
"""Interval level of coverage and detection (the summary's q05–q95)."""
_Z = float(stats.norm.ppf(0.5 + LEVEL / 2))
OBSERVED = ("length_obs_um", "msd_inf_um2")
COHORTS = 16
"""Simulated cohorts (data noise drawn per quadrature node) over which the posterior is averaged."""
NEWTON_STEPS = 3
"""Newton steps re-optimising log k_T and the latent log lengths at each grid point of a group's parameters."""
MAX_NEWTON_STEP = 0.2
"""Largest Newton step (standardised units of k_T, 0.3 in log k_T; log length)."""
GRID_POINTS = 31
GRID_HALF_WIDTH = 4.5
"""Per group, the posterior of its own parameters is evaluated on a product grid whose axes
join `GRID_POINTS` nodes over ±min(4.5, 8 Laplace sds) and `GRID_POINTS` − 1 over the prior's
±4.5 sds (standardised units), so that both a sharp peak and a flat tail into the prior (a
saturating parameter) are resolved; trapezoid weights."""
FIT_WINDOW_TAU = 10.0
"""The analysis fits lags up to 10 τ (`analysis.fit.FitOptions.window_tau`)."""


@dataclasses.dataclass(frozen=True)
class Design:
    """A planned study.

    Fields:
        groups: {group: {parameter: assumed true value}} for the variant's per-group
            parameters; the first group is the reference unless `reference` names another.
        n_per_group: cilia per group (one number, or {group: number}).
        k_T_pN_per_um: trap stiffness, pN/µm.
        length_um: (low, high) of a uniform length distribution, µm, or (median, sd of log)
            when `length_distribution` is "lognormal".
        length_distribution: "uniform" or "lognormal".
        length_sigma_um: length measurement error σ_L, µm.
        msd_sigma_log: relative MSD∞ error beyond the recording statistics.
        duration_s: recording time per cilium, s (None: σ_extra only).
        sample_rate_hz: samples per second (checks the analysis' fit window).
        variant: model variant (`population.VARIANTS`).
        reference: the contrasts' reference group (None: the first group).
        k_T_calibration_sd_log: sd of log k_T from an independent trap calibration, or None.
    """

    groups: Mapping[str, Mapping[str, float]] = dataclasses.field(default_factory=lambda: dict(PAPER_VALUES))
    n_per_group: float | Mapping[str, float] = 25
    k_T_pN_per_um: float = PAPER_K_T_PN_PER_UM
    length_um: tuple[float, float] = (2.0, 10.0)
    length_distribution: str = "uniform"
    length_sigma_um: float = 0.3
    msd_sigma_log: float = 0.1
    duration_s: float | None = None
    sample_rate_hz: float = 1e4
    variant: str = population.DEFAULT_VARIANT
    reference: str | None = None
    k_T_calibration_sd_log: float | None = None

    @property
    def group_names(self) -> tuple[str, ...]:
        ref = self.reference_group
        return (ref, *[g for g in self.groups if g != ref])

    @property
    def reference_group(self) -> str:
        return self.reference if self.reference is not None else next(iter(self.groups))

    def counts(self) -> np.ndarray:
        n = self.n_per_group
        return np.array([float(n[g]) if isinstance(n, Mapping) else float(n) for g in self.group_names])


def _positive(field: str, value) -> float:
    return cohort_positive("design", f"field {field}", value)


def validate(design: Design, base: Cilium | None = None) -> Design:
    """Check every field; `InputError` naming the first bad one. Returns the design."""
    if design.variant not in population.VARIANTS:
        raise InputError(f"design field variant: {design.variant!r} is not one of {', '.join(population.VARIANTS)}")
    variant = population.get_variant(design.variant)
    if not design.groups:
        raise InputError("design field groups: at least one group is needed")
    if design.reference is not None and design.reference not in design.groups:
        raise InputError(f"design field reference: {design.reference!r} is not a group ({', '.join(design.groups)})")
    for g, values in design.groups.items():
        for p in variant.parameters:
            if p not in values:
                raise InputError(f"design field groups[{g}]: no true value of {p} (the {variant.name} model needs it)")
            _positive(f"groups[{g}][{p}]", values[p])
    if isinstance(design.n_per_group, Mapping):
        missing = [g for g in design.groups if g not in design.n_per_group]
        if missing:
            raise InputError(f"design field n_per_group: no count for group {missing[0]!r}")
    for g, n in zip(design.group_names, design.counts()):
        if not n >= 1:
            raise InputError(f"design field n_per_group[{g}]: needs at least 1 cilium, got {n:g}")
    for field in ("k_T_pN_per_um", "length_sigma_um", "sample_rate_hz"):
        _positive(field, getattr(design, field))
    if not (math.isfinite(design.msd_sigma_log) and design.msd_sigma_log >= 0):
        raise InputError(f"design field msd_sigma_log: must be ≥ 0, got {design.msd_sigma_log!r}")
    if design.duration_s is None and not design.msd_sigma_log > 0:
        raise InputError("design field msd_sigma_log: 0 needs a duration_s (some MSD∞ error is needed)")
    if design.length_distribution not in ("uniform", "lognormal"):
        raise InputError(f"design field length_distribution: {design.length_distribution!r} is not uniform or lognormal")
    if len(design.length_um) != 2:
        raise InputError(f"design field length_um: two numbers, got {design.length_um!r}")
    a, b = (_positive("length_um", x) for x in design.length_um)
    if design.length_distribution == "uniform" and not a < b:
        raise InputError(f"design field length_um: low {a:g} must be below high {b:g} µm")
    if design.k_T_calibration_sd_log is not None:
        _positive("k_T_calibration_sd_log", design.k_T_calibration_sd_log)
    if design.duration_s is not None:
        _positive("duration_s", design.duration_s)
        need = minimum_duration_s(design, base)
        if design.duration_s < need:
            raise InputError(f"design field duration_s: {design.duration_s:g} s is shorter than the {need:.3g} s "
                             "the analysis' fit window needs for the slowest cilium")
    return design


def length_nodes(design: Design) -> tuple[np.ndarray, np.ndarray]:
    """Quadrature lengths (µm) and weights (summing to 1) of the design's length distribution."""
    nodes, weights = _quadrature(design)
    return np.asarray(nodes), np.asarray(weights)


def _drag_per_length(base: Cilium, length_um):
    g = base.drag_per_length_pN_s_per_um2
    if g is not None:
        return g
    return hydro.rft_drag_per_length(base.fluid.viscosity_pN_s_per_um2, length_um, base.geometry.radius_um)


def relaxation_time_s(variant: population.Variant, base: Cilium, length_um, k_T_pN_per_um, params):
    """τ = γ₀L/k_eff, s: the tip's relaxation time (eq 7's drag γ = γ₀L, k_eff = k_T + k_cil)."""
    k_eff = k_T_pN_per_um + variant.k_cilium(base, length_um, params)
    return _drag_per_length(base, length_um) * length_um / k_eff


def msd_rel_sigma(tau_s, duration_s, extra_sigma_log):
    """Relative MSD∞ error σ = √(σ_extra² + a²·τ/T) (module docstring)."""
    rec = 0.0 if duration_s is None else MSD_REL_SE_PREFACTOR**2 * tau_s / duration_s
    return jnp.sqrt(extra_sigma_log**2 + rec)


def minimum_duration_s(design: Design, base: Cilium | None = None) -> float:
    """The shortest recording the analysis can fit for every cilium of the design, s."""
    base = Cilium() if base is None else base
    variant = population.get_variant(design.variant)
    lengths, _ = length_nodes(design)
    lengths = np.concatenate([lengths, np.asarray(design.length_um if design.length_distribution == "uniform" else [])])
    dt = 1.0 / design.sample_rate_hz
    worst = 0.0
    for g in design.group_names:
        params = {p: design.groups[g][p] for p in variant.parameters}
        tau = np.asarray(relaxation_time_s(variant, base, lengths, design.k_T_pN_per_um, params))
        lag_max = np.maximum(np.ceil(FIT_WINDOW_TAU * tau / dt), 8)
        worst = max(worst, float(np.max(2 * MIN_BLOCKS * lag_max * dt)))
    return worst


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


def _newton(grad, curvature):
    """A guarded Newton step towards a maximum: −grad/curvature, clipped to ±`MAX_NEWTON_STEP`."""
    step = jnp.clip(-grad / jnp.minimum(curvature, -1e-12), -MAX_NEWTON_STEP, MAX_NEWTON_STEP)
    return jnp.where(jnp.isfinite(step), step, 0.0)


def _trapezoid_weights(x):
    """Trapezoid-rule weights of the sorted nodes x."""
    gaps = jnp.diff(x)
    return 0.5 * (jnp.concatenate([gaps, jnp.zeros(1)]) + jnp.concatenate([jnp.zeros(1), gaps]))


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
    """Unconstrained values of the model's shared sites at the truth, k_T first (`_labels`)."""
    prior = PRIORS["k_T_pN_per_um"]
    sites = {"z_k_T_pN_per_um": (jnp.log(k_T) - prior.loc) / prior.sigma_log}
    for j, p in enumerate(variant.parameters):
        sites[f"z_{p}"] = (log_truth[:, j] - PRIORS[p].loc) / PRIORS[p].sigma_log
    sites["length_mu_log"] = length_mu
    sites["length_sd_log"] = jnp.log(length_sd)
    return sites


@functools.partial(jax.jit, static_argnames=("variant_name", "length_sigma_um", "grid"))
def _expected(x: dict, base: Cilium, *, variant_name: str, length_sigma_um: float, grid: bool = True) -> dict:
    """Expected posterior moments of the shared parameters for one design (arrays in `x`).

    x: k_T (), log_truth (G, P), n (G,), lengths (G, M) µm, weights (G, M) summing to 1 per
    group, sigma (G, M) relative MSD∞ errors, calib_precision () on log k_T.
    Returns S (posterior covariance), I (data information), g (prior log-density gradient),
    in the flattened order of `_truth_sites`.
    """
    variant = population.get_variant(variant_name)
    G, M = x["lengths"].shape
    log_L = jnp.log(x["lengths"])
    mu = jnp.sum(x["weights"] * log_L, axis=1)
    sd = jnp.sqrt(jnp.sum(x["weights"] * (log_L - mu[:, None]) ** 2, axis=1))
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
    info = A - jnp.einsum("np,nq,n->pq", B, B, 1.0 / d)
    calib = jnp.zeros_like(flat).at[0].set(x["calib_precision"] * PRIORS["k_T_pN_per_um"].sigma_log ** 2)
    info = info + jnp.diag(calib)
    S = jnp.linalg.inv(prior_prec + info)
    if not grid:
        return dict(S=S)
    loc0 = locs(flat, latent)

    def expected_log_joint(fg, l):
        glob_, pop, obs = terms(fg, l)
        loc = jnp.stack([obs[n][0] for n in OBSERVED])
        return glob_ + jnp.sum(w * pop) - 0.5 * jnp.sum(prec * (loc - loc0) ** 2) - 0.5 * calib[0] * (fg[0] - flat[0]) ** 2

    base_value = expected_log_joint(flat, latent)
    P_g = len(variant.parameters)

    eps = jax.random.normal(jax.random.PRNGKey(0), (COHORTS, *loc0.shape))
    noise = eps * jnp.sqrt(w)[None, None, :] / scales[None]  # a node standing for w cilia carries noise of sd s/√w

    e0 = jnp.zeros_like(flat).at[0].set(1.0)

    def grid_moments(K, refine_k_T=True):
        """Per simulated cohort, the mean, covariance and the truth's marginal CDF of the
        posterior on a grid over the coordinates K, the other parameters and the latent lengths
        following their conditional means (Laplace)."""
        SK = S[jnp.ix_(K, K)]
        V = S[:, K] @ jnp.linalg.inv(SK)  # (P, |K|): response of every parameter to a move of K
        half = jnp.minimum(GRID_HALF_WIDTH, 8.0 * jnp.sqrt(jnp.diag(SK)))
        wide = jnp.linspace(-GRID_HALF_WIDTH, GRID_HALF_WIDTH, GRID_POINTS - 1)
        axes = [jnp.sort(jnp.concatenate([h * jnp.linspace(-1.0, 1.0, GRID_POINTS), wide])) for h in half]
        weights = [_trapezoid_weights(a) for a in axes]
        t = jnp.stack([a.reshape(-1) for a in jnp.meshgrid(*axes, indexing="ij")], axis=1)  # (Q, |K|)
        area = functools.reduce(jnp.multiply, jnp.meshgrid(*weights, indexing="ij")).reshape(-1)

        def value(tk):
            dg = V @ tk
            fg, l = flat + dg, latent - (B @ dg) / d
            for _ in range(NEWTON_STEPS if refine_k_T else 0):  # k_T and the latent lengths re-optimised:
                h = lambda u: expected_log_joint(fg + u * e0, l)  # their linear response fails where k_cil → 0
                g1, g2 = jax.grad(h)(0.0), jax.grad(jax.grad(h))(0.0)
                fg = fg + e0 * _newton(g1, g2)
                gl = lambda x: jax.grad(expected_log_joint, argnums=1)(fg, x)
                l = l + _newton(gl(l), jax.jvp(gl, (l,), (jnp.ones_like(l),))[1])  # diagonal in the lengths
            return expected_log_joint(fg, l), jnp.sum(noise * (locs(fg, l) - loc0)[None], axis=(1, 2))

        f, r = jax.lax.map(value, t, batch_size=GRID_POINTS)
        f = f[None, :] + r.T - base_value  # (COHORTS, Q)
        p = jnp.exp(f - jnp.max(f, axis=1, keepdims=True)) * area[None, :]
        p = p / jnp.sum(p, axis=1, keepdims=True)
        m = p @ t
        dev = t[None] - m[:, None]
        cov = jnp.einsum("rq,rqi,rqj->rij", p, dev, dev)
        below = jnp.where(t < 0, 1.0, jnp.where(t == 0, 0.5, 0.0))  # (Q, |K|): the truth sits at t = 0
        return m, cov, p @ below

    out = [grid_moments(jnp.array([0]), refine_k_T=False)]
    out += [grid_moments(jnp.array([1 + j * G + g for j in range(P_g)])) for g in range(G)]
    means, covs, cdfs = (list(x) for x in zip(*out))
    return dict(S=S, I=info, g=prior_grad, theta=flat, grid_mean=means, grid_cov=covs, grid_cdf=cdfs)


def _quadrature(design: Design, spread=None) -> tuple[jax.Array, jax.Array]:
    """`length_nodes` with the distribution's two numbers taken from `spread` (traceable) when given."""
    a, b = (design.length_um if spread is None else spread)
    if design.length_distribution == "uniform":
        x, w = np.polynomial.legendre.leggauss(QUAD_NODES)
        return a + (b - a) * (x + 1) / 2, jnp.asarray(w / 2)
    x, w = np.polynomial.hermite_e.hermegauss(QUAD_NODES)
    return a * jnp.exp(b * x), jnp.asarray(w / w.sum())


def _inputs(design: Design, base: Cilium, k_T=None, spread=None, duration_s=None, n=None) -> dict:
    """The arrays of `_expected` for `design`; k_T, the length distribution's two numbers, the
    duration and the counts may be given as (traced) overrides."""
    variant = population.get_variant(design.variant)
    k_T = design.k_T_pN_per_um if k_T is None else k_T
    duration_s = design.duration_s if duration_s is None else duration_s
    nodes, weights = _quadrature(design, spread)
    groups = design.group_names
    log_truth = np.log([[design.groups[g][p] for p in variant.parameters] for g in groups])
    sigma = []
    for g in groups:
        params = {p: design.groups[g][p] for p in variant.parameters}
        tau = relaxation_time_s(variant, base, nodes, k_T, params)
        sigma.append(jnp.broadcast_to(msd_rel_sigma(tau, duration_s, design.msd_sigma_log), nodes.shape))
    sd = design.k_T_calibration_sd_log
    G = len(groups)
    return dict(k_T=jnp.asarray(k_T, dtype=float), log_truth=jnp.asarray(log_truth),
                n=jnp.asarray(design.counts() if n is None else n, dtype=float),
                lengths=jnp.tile(nodes, (G, 1)), weights=jnp.tile(weights, (G, 1)), sigma=jnp.stack(sigma),
                calib_precision=jnp.asarray(0.0 if sd is None else 1.0 / sd**2))


def _labels(design: Design) -> list[tuple[str, str]]:
    """(group, parameter) of each standardised parameter, in the order of `_truth_sites`."""
    variant = population.get_variant(design.variant)
    return [("all", "k_T_pN_per_um"), *[(g, p) for p in variant.parameters for g in design.group_names]]


def _marginals(design: Design, moments: dict):
    """Per simulated cohort and labelled parameter: posterior mean shift, variance (standardised
    units) and whether the central 90 % interval covers the truth."""
    G = len(design.group_names)
    P_g = len(population.get_variant(design.variant).parameters)
    n = 1 + P_g * G
    R = moments["grid_mean"][0].shape[0]
    mean, var, covered = np.zeros((R, n)), np.zeros((R, n)), np.zeros((R, n), bool)
    blocks = [[0]] + [[1 + j * G + g for j in range(P_g)] for g in range(G)]
    for K, m, c, cdf in zip(blocks, moments["grid_mean"], moments["grid_cov"], moments["grid_cdf"]):
        for a, k in enumerate(K):
            mean[:, k], var[:, k] = m[:, a], c[:, a, a]
            covered[:, k] = (cdf[:, a] > (1 - LEVEL) / 2) & (cdf[:, a] < (1 + LEVEL) / 2)
    return mean, var, covered


def _frame(design: Design, moments: dict) -> pd.DataFrame:
    """The design table from the moments of `_expected` (one design, NumPy arrays)."""
    S = np.asarray(moments["S"])
    if "grid_mean" in moments:
        mean, var, covered = _marginals(design, moments)
    else:  # Laplace only: one Gaussian posterior centred on the truth, coverage not predicted
        n = len(_labels(design))
        mean, var, covered = np.zeros((1, n)), np.diag(S)[None, :n], np.full((1, n), np.nan)
    labels = _labels(design)
    index = {lab: i for i, lab in enumerate(labels)}
    rows = []
    for i, (group, p) in enumerate(labels):
        sig = PRIORS[p].sigma_log
        truth = design.k_T_pN_per_um if group == "all" else design.groups[group][p]
        c = 1.0 - float(var[:, i].mean())
        rows.append(dict(group=group, parameter=p, truth=truth, prior_sd_log=sig,
                         posterior_sd_log=sig * math.sqrt(var[:, i].mean()), laplace_sd_log=sig * math.sqrt(S[i, i]),
                         contraction=c, verdict=diagnostics.verdict(c), bias_log=sig * float(mean[:, i].mean()),
                         coverage_90=float(covered[:, i].mean()), p_detect=np.nan))
    ref = design.reference_group
    variant = population.get_variant(design.variant)
    for p in variant.parameters:
        sig = PRIORS[p].sigma_log
        for group in design.group_names[1:]:
            a, b = index[(group, p)], index[(ref, p)]
            sd = sig * np.sqrt(np.maximum(var[:, a] + var[:, b] - 2 * S[a, b], 1e-300))
            effect = math.log(design.groups[group][p] / design.groups[ref][p])
            m = effect + sig * (mean[:, a] - mean[:, b])
            sd_mean = float(np.sqrt(np.mean(sd**2)))
            rows.append(dict(group=group, parameter=f"ratio_vs_{ref}:{p}", truth=math.exp(effect),
                             prior_sd_log=math.sqrt(2) * sig, posterior_sd_log=sd_mean,
                             laplace_sd_log=sig * math.sqrt(S[a, a] + S[b, b] - 2 * S[a, b]),
                             contraction=1 - sd_mean**2 / (2 * sig**2), verdict="",
                             bias_log=sig * float(np.mean(mean[:, a] - mean[:, b])),
                             coverage_90=float(np.mean(np.abs(m - effect) < _Z * sd)) if "grid_mean" in moments else np.nan,
                             p_detect=float(np.mean(np.abs(m) > _Z * sd)) if "grid_mean" in moments
                             else float(stats.norm.sf(_Z - effect / sd[0]) + stats.norm.cdf(-_Z - effect / sd[0]))))
    return pd.DataFrame(rows)


METHODS = ("grid", "laplace")


def design(design: Design | None = None, *, base: Cilium | None = None, method: str = "grid", **fields) -> pd.DataFrame:
    """The expected outcome of fitting a planned study (module docstring).

    Arguments:
        design: a `Design` (default: the paper's study), or its fields as keywords.
        base: the `Cilium` tree with the fixed physics.
        method: "grid" (default: per-group grid posteriors over simulated cohorts, validated
            against NUTS) or "laplace" (the Gaussian at the truth only: fast, overconfident
            where a parameter's likelihood flattens; no coverage, p_detect assumes a
            data-dominated posterior).

    Returns:
        one row per free parameter (`group`, `parameter`, `truth`, `prior_sd_log`,
        `posterior_sd_log`, `contraction`, `verdict`, `bias_log`, `coverage_90`) and per
        contrast `ratio_vs_<ref>:<parameter>` (with `p_detect`, the probability that its 90 %
        interval excludes 1).

    Raises:
        InputError: a bad design field (named).
    """
    d = dataclasses.replace(design or Design(), **fields) if fields else (design or Design())
    base = Cilium() if base is None else base
    validate(d, base)
    if method not in METHODS:
        raise InputError(f"design method {method!r}: choose one of {', '.join(METHODS)}")
    moments = _expected(_inputs(d, base), base, variant_name=d.variant, length_sigma_um=float(d.length_sigma_um),
                        grid=method == "grid")
    return _frame(d, jax.tree.map(np.asarray, moments))


def _moments_many(designs: list[Design], base: Cilium, grid: bool = True) -> dict:
    """Stacked `_expected` moments of designs of one structure, one vmapped call."""
    first = designs[0]
    if any((d.variant, tuple(d.group_names), d.length_sigma_um, d.length_distribution)
           != (first.variant, tuple(first.group_names), first.length_sigma_um, first.length_distribution) for d in designs):
        raise InputError("designs evaluated together must share variant, groups, length_sigma_um and length_distribution")
    x = jax.tree.map(lambda *a: jnp.stack(a), *[_inputs(d, base) for d in designs])
    run = jax.vmap(lambda xi: _expected(xi, base, variant_name=first.variant, length_sigma_um=float(first.length_sigma_um),
                                        grid=grid))
    return jax.tree.map(np.asarray, run(x))


def evaluate_many(designs: list[Design], base: Cilium | None = None, method: str = "grid") -> list[pd.DataFrame]:
    """`design` of many designs of one structure (variant, groups, σ_L), vmapped in one call."""
    base = Cilium() if base is None else base
    for d in designs:
        validate(d, base)
    if method not in METHODS:
        raise InputError(f"design method {method!r}: choose one of {', '.join(METHODS)}")
    many = _moments_many(designs, base, grid=method == "grid")
    return [_frame(d, _pick(many, i)) for i, d in enumerate(designs)]


def _pick(many: dict, i: int) -> dict:
    """Design i of stacked moments."""
    return jax.tree.map(lambda v: v[i], many)


def simulate(design: Design, rng: np.random.Generator, base: Cilium | None = None) -> pd.DataFrame:
    """A cohort table (docs/contract.md §3) drawn from the design's generative story, SYNTHETIC.

    True lengths from the design's distribution; measured length L + N(0, σ_L) (at least
    0.5 µm); MSD∞ from eq 7 times exp(N(0, σᵢ)) with σᵢ of the error model;
    `msd_inf_se_um2` = σᵢ·MSD∞, what `analyze` would write (fit with `msd_error="se"`).
    """
    base = Cilium() if base is None else base
    validate(design, base)
    variant = population.get_variant(design.variant)
    frames = []
    for g, n in zip(design.group_names, design.counts()):
        n = int(round(n))
        a, b = design.length_um
        length = rng.uniform(a, b, n) if design.length_distribution == "uniform" else a * np.exp(b * rng.standard_normal(n))
        params = {p: design.groups[g][p] for p in variant.parameters}
        mean = np.asarray(population.msd_inf(variant, base, length, design.k_T_pN_per_um, params))
        tau = relaxation_time_s(variant, base, length, design.k_T_pN_per_um, params)
        sigma = np.asarray(msd_rel_sigma(tau, design.duration_s, design.msd_sigma_log)) * np.ones(n)
        observed = mean * np.exp(sigma * rng.standard_normal(n))
        frames.append(pd.DataFrame({
            "cilium_id": [f"{g}_{i:03d}" for i in range(n)], "treatment": g,
            "length_um": np.maximum(length + design.length_sigma_um * rng.standard_normal(n), 0.5),
            "msd_inf_um2": observed, "msd_inf_se_um2": sigma * observed,
        }))
    return pd.concat(frames, ignore_index=True)


K_T_GRID_PN_PER_UM = tuple(np.geomspace(0.5, 50.0, 11))
N_GRID = (5, 10, 20, 35, 50, 100, 150, 200)
DETECT_POWER = 0.8
"""A contrast is detected when its 90 % interval excludes 1 with this probability."""


def contraction_map(design: Design, k_T_grid=K_T_GRID_PN_PER_UM, n_grid=N_GRID, base: Cilium | None = None,
                    method: str = "grid") -> pd.DataFrame:
    """Expected contraction of every free parameter over trap stiffness × cilia per group.

    Returns a long table: k_T_pN_per_um, n_per_group, group, parameter, contraction, verdict.
    """
    base = Cilium() if base is None else base
    validate(design, base)
    grid = [(k, n) for k in k_T_grid for n in n_grid]
    designs = [dataclasses.replace(design, k_T_pN_per_um=float(k), n_per_group=float(n)) for k, n in grid]
    many = _moments_many(designs, base, grid=method == "grid")
    frames = [_frame(d, _pick(many, i)).assign(k_T_pN_per_um=float(k), n_per_group=int(n))
              for i, (d, (k, n)) in enumerate(zip(designs, grid))]
    table = pd.concat(frames, ignore_index=True)
    return table[~table.parameter.str.startswith("ratio_vs_")][
        ["k_T_pN_per_um", "n_per_group", "group", "parameter", "contraction", "verdict"]].reset_index(drop=True)


def _first_crossing(values, scores, threshold):
    """The smallest value at which `scores` (ordered with `values`) reaches `threshold`, log-interpolated; NaN if never."""
    above = np.flatnonzero(np.asarray(scores) >= threshold)
    if not above.size:
        return float("nan")
    i = above[0]
    if i == 0:
        return float(values[0])
    x0, x1, y0, y1 = np.log(values[i - 1]), np.log(values[i]), scores[i - 1], scores[i]
    return float(np.exp(x0 + (threshold - y0) * (x1 - x0) / (y1 - y0)))


def detection_limits(design: Design, k_T_grid=(1.0, 3.0, 10.0, 30.0), n_grid=(10, 25, 50, 100, 200), group: str | None = None,
                     base: Cilium | None = None, method: str = "laplace") -> pd.DataFrame:
    """Smallest activity a design identifies, and smallest stiffness effect it detects, per k_T × cilia per group.

    Activity (the variant's `active` parameter, e.g. θ_bb; columns `<name>_weak`,
    `<name>_identified`): the reference group's value at which its expected contraction first reaches the weak
    (0.1) and the identified (0.9) thresholds, scanning 1e-9–1e-2 (its units). Stiffness effect
    (the variant's `stiffness` parameter, e.g. G/E_z; column `<name>_fold_detected_<group>`): the
    smallest fold change of `group`'s value below the reference's (default: the second group)
    whose 90 % interval excludes 1 with probability `DETECT_POWER` while the treated G/E_z is
    at least weakly identified (a tiny G/E_z makes k_cil vanish, and an "effect" as wide as
    the prior is not a detection), scanning 1.05–1000-fold.
    NaN where nothing in the scan reaches the mark. `method` as in `design` (default "laplace":
    the scans are ~60 designs per cell; the Laplace limits are optimistic where a likelihood
    flattens, i.e. lower bounds).
    """
    base = Cilium() if base is None else base
    validate(design, base)
    variant = population.get_variant(design.variant)
    ref = design.reference_group
    group = group or (design.group_names[1] if len(design.group_names) > 1 else None)
    thetas = np.geomspace(1e-9, 1e-2, 29)
    folds = np.geomspace(1.05, 1000.0, 40)
    labels = _labels(design)
    rows = []
    for k in k_T_grid:
        for n in n_grid:
            d = dataclasses.replace(design, k_T_pN_per_um=float(k), n_per_group=float(n))
            row = dict(k_T_pN_per_um=float(k), n_per_group=int(n))
            active, stiff = variant.active, variant.stiffness
            if active is not None:
                j = labels.index((ref, active))
                scan = [dataclasses.replace(d, groups={**d.groups, ref: {**d.groups[ref], active: float(t)}})
                        for t in thetas]
                many = _moments_many(scan, base, grid=method == "grid")
                c = [_frame(s, _pick(many, i)).contraction.iloc[j] for i, s in enumerate(scan)]
                row[f"{active}_weak"] = _first_crossing(thetas, c, diagnostics.WEAK)
                row[f"{active}_identified"] = _first_crossing(thetas, c, diagnostics.IDENTIFIED)
            if group is not None:
                g_ref = d.groups[ref][stiff]
                scan = [dataclasses.replace(d, groups={**d.groups, group: {**d.groups[group], stiff: g_ref / f}})
                        for f in folds]
                many = _moments_many(scan, base, grid=method == "grid")
                frames = [_frame(s, _pick(many, i)).set_index(["group", "parameter"]) for i, s in enumerate(scan)]
                power = [f.loc[(group, f"ratio_vs_{ref}:{stiff}"), "p_detect"]
                         if f.loc[(group, stiff), "contraction"] >= diagnostics.WEAK else 0.0 for f in frames]
                row[f"{stiff}_fold_detected_{group}"] = _first_crossing(folds, np.asarray(power), DETECT_POWER)
            rows.append(row)
    return pd.DataFrame(rows)


def recommend(design: Design, budget_s: float, *, overhead_s: float = 300.0, targets: list[tuple[str, str]] | None = None,
              n_grid=(5, 10, 15, 20, 30, 40, 60, 80, 100, 150, 200), k_T_bounds=(0.5, 50.0), length_bounds_um=(1.0, 15.0),
              steps: int = 150, base: Cilium | None = None) -> tuple[Design, pd.DataFrame]:
    """The design that best identifies `targets` within a total time budget (optax Adam + integer grid).

    Every cilium costs `overhead_s` (finding and trapping it) plus its recording; for each
    cilia-per-group count n on `n_grid` the recording time is what the budget leaves,
    T = budget/(groups·n) − overhead (counts whose T falls below the analysis' minimum are
    skipped), and Adam optimises log k_T and the uniform length range within their bounds
    (sigmoid-mapped) to minimise Σ log var of the targets' Laplace posteriors (default: every
    per-group parameter). The best (n, k_T, range) is re-evaluated with `design`.

    Returns (the recommended `Design`, the table of every n tried with its optimum and score).
    """
    import optax

    base = Cilium() if base is None else base
    validate(design, base)
    labels = _labels(design)
    targets = targets or [lab for lab in labels if lab[0] != "all"]
    idx = jnp.array([labels.index(t) for t in targets])
    G = len(design.group_names)
    (k_lo, k_hi), (l_lo, l_hi) = np.log(k_T_bounds), length_bounds_um

    def settings(u):
        k = jnp.exp(k_lo + (k_hi - k_lo) * jax.nn.sigmoid(u[0]))
        lo = l_lo + (l_hi - l_lo) * jax.nn.sigmoid(u[1])
        hi = lo + (l_hi - lo) * jax.nn.sigmoid(u[2])
        return k, lo, hi

    def loss(u, n, T):
        k, lo, hi = settings(u)
        x = _inputs(design, base, k_T=k, spread=(lo, hi), duration_s=T, n=jnp.full(G, n))
        S = _expected(x, base, variant_name=design.variant, length_sigma_um=float(design.length_sigma_um), grid=False)["S"]
        return jnp.sum(jnp.log(jnp.diag(S)[idx]))

    opt = optax.adam(0.1)

    @jax.jit
    def optimise(n, T):
        def step(carry, _):
            u, state = carry
            value, grad = jax.value_and_grad(loss)(u, n, T)
            updates, state = opt.update(grad, state)
            return (optax.apply_updates(u, updates), state), value

        u0 = jnp.zeros(3)
        (u, _), _ = jax.lax.scan(step, (u0, opt.init(u0)), None, length=steps)
        return u, loss(u, n, T)

    rows = []
    for n in n_grid:
        T = budget_s / (G * n) - overhead_s
        if T <= 0:
            continue
        u, score = optimise(float(n), float(T))
        k, lo, hi = (float(v) for v in settings(u))
        trial = dataclasses.replace(design, n_per_group=n, k_T_pN_per_um=k, length_um=(lo, hi), duration_s=T,
                                    length_distribution="uniform")
        if T < minimum_duration_s(trial, base):
            continue
        rows.append(dict(n_per_group=n, duration_s=T, k_T_pN_per_um=k, length_low_um=lo, length_high_um=hi, score=float(score)))
    if not rows:
        raise InputError(f"budget_s: {budget_s:g} s leaves no cilium of any count on the grid a recording after the "
                         f"{overhead_s:g} s overhead")
    table = pd.DataFrame(rows)
    best = table.loc[table.score.idxmin()]
    chosen = dataclasses.replace(design, n_per_group=int(best.n_per_group), k_T_pN_per_um=float(best.k_T_pN_per_um),
                                 length_um=(float(best.length_low_um), float(best.length_high_um)),
                                 duration_s=float(best.duration_s), length_distribution="uniform")
    return chosen, table
