"""What a fit of a planned study would report: the design table (docs/science.md §9, docs/contract.md §5.3)."""

import dataclasses
import functools
import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
from scipy import stats

from ...errors import InputError
from ...params import Cilium
from .. import population
from ..model import PRIORS
from ..quantities import STIFFNESS, ratio_name
from . import grid as _grid
from . import laplace
from . import verdict as _verdict
from .checks import validate
from .simulate import draw_cohort
from .study import Design, labels as _labels

LEVEL = 0.9
"""Interval level of coverage and detection (the summary's q05–q95)."""
_Z = float(stats.norm.ppf(0.5 + LEVEL / 2))
K_CIL = STIFFNESS[0]
"""The headline contrast's quantity: the cilium's tip stiffness k_cil at the reference length (pN/µm)."""
METHODS = ("grid", "laplace")


@functools.partial(jax.jit, static_argnames=("variant_name", "length_sigma_um", "grid"))
def _expected(x: dict, base: Cilium, *, variant_name: str, length_sigma_um: float, grid: bool = True) -> dict:
    """Expected posterior moments of one design: the Laplace covariance S, the data information I (and with `grid`
    the grid posteriors' moments per simulated cohort, `grid.moments`)."""
    e = laplace.expansion(x, base, variant_name=variant_name, length_sigma_um=length_sigma_um)
    out = dict(S=e["S"], I=e["I"])
    return {**out, **_grid.moments(e)} if grid else out


@functools.partial(jax.jit, static_argnames=("variant_name", "length_sigma_um", "grid"))
def _expected_many(x: dict, base: Cilium, *, variant_name: str, length_sigma_um: float, grid: bool = True) -> dict:
    """`_expected` of stacked designs (leading axis of every leaf of `x`): one executable per
    structure and number of designs, reused by later calls of the same shapes."""
    return jax.vmap(lambda xi: _expected(xi, base, variant_name=variant_name, length_sigma_um=length_sigma_um,
                                         grid=grid))(x)


@functools.partial(jax.jit, static_argnames=("variant_name", "length_sigma_um"))
def _cohorts_expected(x: dict, noise, base: Cilium, *, variant_name: str, length_sigma_um: float) -> dict:
    """`_expected` of given cohorts (leading axis of `noise` (R, 2, N) and of x's lengths and sigma):
    each cohort's nodes are its own cilia, its noise its own draws (`grid.moments`' cohort_noise)."""
    def one(lengths, sigma, eps):
        e = laplace.expansion(dict(x, lengths=lengths, sigma=sigma), base, variant_name=variant_name,
                              length_sigma_um=length_sigma_um)
        m = _grid.moments(e, eps[None])
        return dict(S=e["S"], I=e["I"], **m)
    return jax.vmap(one)(x["lengths"], x["sigma"], noise)


def _cohort_moments(design: Design, draws: list[dict], base: Cilium) -> dict:
    """Stacked `_cohorts_expected` moments of given cohorts of a design whose groups have equal counts."""
    validate(design, base)
    groups, counts = design.group_names, design.counts()
    if np.any(counts != counts[0]):
        raise InputError("design of given cohorts: every group needs the same n_per_group")
    x = laplace.inputs(design, base)
    log_nodes = jnp.log(x["lengths"])
    mu = jnp.sum(x["weights"] * log_nodes, axis=1)  # the population's pseudo-true values, as `expansion`'s default
    sd = jnp.sqrt(jnp.sum(x["weights"] * (log_nodes - mu[:, None]) ** 2, axis=1))
    n = len(draws[0][groups[0]]["length_um"])
    stack = lambda key: jnp.stack([jnp.stack([jnp.asarray(c[g][key]) for g in groups]) for c in draws])  # (R, G, n)
    x = dict(x, weights=jnp.full((len(groups), n), 1.0 / n), length_mu=mu, length_sd=sd, lengths=stack("length_um"),
             sigma=stack("sigma"))
    noise = jnp.stack([stack("eps_length").reshape(len(draws), -1), stack("eps_msd").reshape(len(draws), -1)], axis=1)
    return jax.tree.map(np.asarray, _cohorts_expected(x, noise, base, variant_name=design.variant,
                                                      length_sigma_um=float(design.length_sigma_um)))


def cohort_tables(design: Design, draws: list[dict], base: Cilium | None = None) -> list[pd.DataFrame]:
    """The design table of each given cohort of the design (`simulate.draw_cohort`; groups of equal
    counts): the grid posterior of exactly that cohort — its own true lengths as nodes of weight 1
    and its own noise — rather than the average over `grid.COHORTS` cohorts of the expected data; it
    separates the grid's approximation from the cohort-to-cohort scatter (docs/science.md §9.1)."""
    base = Cilium() if base is None else base
    many = _cohort_moments(design, draws, base)
    return [_frame(design, _pick(many, i), base) for i in range(len(draws))]


def drawn_design(design: Design, cohorts: int = _grid.COHORTS, seed: int = 0, base: Cilium | None = None) -> pd.DataFrame:
    """The design table averaged over `cohorts` cohorts drawn from the design's generative story
    (`simulate.draw_cohort`, generator seeded by `seed`): each its own cilia's lengths and noise,
    each its own grid posterior (`cohort_tables`); `design`'s simulated cohorts keep the lengths at
    the quadrature nodes, which misses the scatter of a small cohort's lengths (docs/science.md
    §9.1). The Laplace columns are the design's. Slower: one grid per cohort, compiled per size."""
    base = Cilium() if base is None else base
    rng = np.random.default_rng(seed)
    many = _cohort_moments(design, [draw_cohort(design, rng, base) for _ in range(cohorts)], base)
    expected = jax.tree.map(np.asarray, _expected(laplace.inputs(design, base), base, variant_name=design.variant,
                                                  length_sigma_um=float(design.length_sigma_um), grid=False))
    moments = dict(expected, **{k: [v[:, 0] for v in many[k]] for k in ("grid_mean", "grid_cov", "grid_cdf")})
    return _frame(design, moments, base)


def _blocks(design: Design, moments: dict, S: np.ndarray):
    """Per block of the labelled parameters (k_T, then each group's parameters): its indices, and
    per simulated cohort the posterior mean shift (R, P), covariance (R, P, P) in standardised
    units and the CDF of the truth under each marginal (R, P); with the Laplace method only, one
    Gaussian centred on the truth (S's block, CDF ½)."""
    G = len(design.group_names)
    P_g = len(population.get_variant(design.variant).parameters)
    K = [[0]] + [[1 + j * G + g for j in range(P_g)] for g in range(G)]
    if "grid_mean" not in moments:
        return [(k, np.zeros((1, len(k))), S[np.ix_(k, k)][None], np.full((1, len(k)), 0.5)) for k in K]
    return list(zip(K, moments["grid_mean"], moments["grid_cov"], moments["grid_cdf"]))


def _marginals(design: Design, moments: dict, S: np.ndarray):
    """Per simulated cohort and labelled parameter: posterior mean shift, variance (standardised
    units) and whether the central 90 % interval covers the truth."""
    blocks = _blocks(design, moments, S)
    n, R = 1 + sum(len(k) for k, *_ in blocks[1:]), blocks[0][1].shape[0]
    mean, var, covered = np.zeros((R, n)), np.zeros((R, n)), np.zeros((R, n), bool)
    for K, m, c, cdf in blocks:
        for a, k in enumerate(K):
            mean[:, k], var[:, k] = m[:, a], c[:, a, a]
            covered[:, k] = (cdf[:, a] > (1 - LEVEL) / 2) & (cdf[:, a] < (1 + LEVEL) / 2)
    return mean, var, covered


@functools.partial(jax.jit, static_argnames=("variant_name",))
def _log_k_cil_gradient(log_params: dict, base: Cilium, length_um, *, variant_name: str) -> dict:
    """∂ log k_cil(L) / ∂ log x of the variant's tip stiffness at `length_um` (µm) for each
    per-group parameter x (0 for those k_cil does not depend on, θ_bb or msd_bb)."""
    variant = population.get_variant(variant_name)
    return jax.grad(lambda lp: jnp.log(variant.k_cilium(base, length_um, jax.tree.map(jnp.exp, lp))))(log_params)


def _contrast(design: Design, moments: dict, S: np.ndarray, weights: dict, truth_log: float) -> dict:
    """Predicted posterior of a linear contrast Σ_g w_g·z_g of the groups' standardised parameters
    (weights: {group: (P_g,) vector}, the log-scale contrast to first order): its sd, bias,
    coverage and P(detect) over the simulated cohorts (the cross-group covariance from S, as the
    grid posteriors are per group), and the prior and Laplace sds of the same contrast."""
    blocks = dict(zip(design.group_names, _blocks(design, moments, S)[1:]))
    w = np.zeros(S.shape[0])
    shift, var = 0.0, 0.0
    for g, wg in weights.items():
        K, m, c, _ = blocks[g]
        w[K] = wg
        shift, var = shift + m @ wg, var + np.einsum("i,rij,j->r", wg, c, wg)
    for g, h in itertools.combinations(weights, 2):  # cross terms between groups: Laplace
        var = var + 2 * weights[g] @ S[np.ix_(blocks[g][0], blocks[h][0])] @ weights[h]
    sd = np.sqrt(np.maximum(var, 1e-300))
    m = truth_log + shift
    sd_mean = float(np.sqrt(np.mean(sd**2)))
    prior_sd = float(np.sqrt(w @ w))
    grid = "grid_mean" in moments
    lo, hi = np.quantile(sd, [0.05, 0.95])
    return dict(truth=math.exp(truth_log), prior_sd_log=prior_sd, posterior_sd_log=sd_mean, posterior_sd_log_q05=lo,
                posterior_sd_log_q95=hi, laplace_sd_log=float(np.sqrt(w @ S @ w)),
                contraction=1 - sd_mean**2 / prior_sd**2, verdict="",
                bias_log=float(np.mean(shift)),
                coverage_90=float(np.mean(np.abs(m - truth_log) < _Z * sd)) if grid else np.nan,
                p_detect=float(np.mean(np.abs(m) > _Z * sd)) if grid
                else float(stats.norm.sf(_Z - truth_log / sd[0]) + stats.norm.cdf(-_Z - truth_log / sd[0])),
                verdict_note="")


def _frame(design: Design, moments: dict, base: Cilium) -> pd.DataFrame:
    """The design table from the moments of `_expected` (one design, NumPy arrays)."""
    S = np.asarray(moments["S"])
    mean, var, covered = _marginals(design, moments, S)
    if "grid_mean" not in moments:  # Laplace only: coverage not predicted
        covered = np.full(covered.shape, np.nan)
    labels = _labels(design)
    band = _verdict.coverage_band(mean.shape[0], LEVEL)
    rows = []
    for i, (group, p) in enumerate(labels):
        sig = PRIORS[p].sigma_log
        truth = design.k_T_pN_per_um if group == "all" else design.groups[group][p]
        v = float(var[:, i].mean())
        c, coverage = 1.0 - v, float(covered[:, i].mean())
        informative = 1.0 / (1.0 + design.calibration_precision * sig**2) if p == "k_T_pN_per_um" else 1.0
        text, note = _verdict.verdict(c, coverage=coverage, sd_ratio=math.sqrt(v / S[i, i]) if "grid_mean" in moments
                                      else math.nan, prior_contraction=1.0 - informative,
                                      data_contraction=1.0 - v / informative, band=band)
        lo, hi = sig * np.sqrt(np.quantile(var[:, i], [0.05, 0.95]))
        rows.append(dict(group=group, parameter=p, truth=truth, prior_sd_log=sig, posterior_sd_log=sig * math.sqrt(v),
                         posterior_sd_log_q05=lo, posterior_sd_log_q95=hi, laplace_sd_log=sig * math.sqrt(S[i, i]),
                         contraction=c, verdict=text, bias_log=sig * float(mean[:, i].mean()),
                         coverage_90=coverage, p_detect=np.nan, verdict_note=note))
    ref = design.reference_group
    variant = population.get_variant(design.variant)
    sig = np.array([PRIORS[p].sigma_log for p in variant.parameters])
    for j, p in enumerate(variant.parameters):
        for group in design.group_names[1:]:
            e = np.eye(len(sig))[j] * sig
            rows.append(dict(group=group, parameter=f"ratio_vs_{ref}:{ratio_name(p)}", **_contrast(
                design, moments, S, {group: e, ref: -e}, math.log(design.groups[group][p] / design.groups[ref][p]))))
    L = design.reference_length_um
    log_k = {g: float(np.log(variant.k_cilium(base, L, design.groups[g]))) for g in design.group_names}
    for group in design.group_names[1:]:
        w = {g: s * sig * np.array([float(v) for v in _log_k_cil_gradient(
            {p: jnp.log(design.groups[g][p]) for p in variant.parameters}, base, L,
            variant_name=variant.name).values()]) for g, s in ((group, 1.0), (ref, -1.0))}
        rows.append(dict(group=group, parameter=f"ratio_vs_{ref}:{ratio_name(K_CIL)}", **_contrast(
            design, moments, S, w, log_k[group] - log_k[ref])))
    return pd.DataFrame(rows)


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
        `posterior_sd_log` (√ of the mean variance over the simulated cohorts),
        `posterior_sd_log_q05`/`_q95` (the 5–95 % range of one cohort's sd: a pre-data sd is a
        distribution over cohorts), `contraction`, `verdict`, `bias_log`, `coverage_90`) and per
        contrast `ratio_vs_<ref>:<ratio name>` (named as in `summary.csv`, `quantities.ratio_name`; with `p_detect`, the probability that its 90 %
        interval excludes 1).

    Raises:
        InputError: a bad design field (named).
    """
    d = dataclasses.replace(design or Design(), **fields) if fields else (design or Design())
    base = Cilium() if base is None else base
    validate(d, base)
    if method not in METHODS:
        raise InputError(f"design method {method!r}: choose one of {', '.join(METHODS)}")
    moments = _expected(laplace.inputs(d, base), base, variant_name=d.variant, length_sigma_um=float(d.length_sigma_um),
                        grid=method == "grid")
    return _frame(d, jax.tree.map(np.asarray, moments), base)


def _moments_many(designs: list[Design], base: Cilium, grid: bool = True) -> dict:
    """Stacked `_expected` moments of designs of one structure, one vmapped call."""
    first = designs[0]
    if any((d.variant, tuple(d.group_names), d.length_sigma_um, d.length_distribution)
           != (first.variant, tuple(first.group_names), first.length_sigma_um, first.length_distribution) for d in designs):
        raise InputError("designs evaluated together must share variant, groups, length_sigma_um and length_distribution")
    x = jax.tree.map(lambda *a: jnp.stack(a), *[laplace.inputs(d, base) for d in designs])
    return jax.tree.map(np.asarray, _expected_many(x, base, variant_name=first.variant,
                                                   length_sigma_um=float(first.length_sigma_um), grid=grid))


def evaluate_many(designs: list[Design], base: Cilium | None = None, method: str = "grid") -> list[pd.DataFrame]:
    """`design` of many designs of one structure (variant, groups, σ_L), vmapped in one call."""
    base = Cilium() if base is None else base
    for d in designs:
        validate(d, base)
    if method not in METHODS:
        raise InputError(f"design method {method!r}: choose one of {', '.join(METHODS)}")
    many = _moments_many(designs, base, grid=method == "grid")
    return [_frame(d, _pick(many, i), base) for i, d in enumerate(designs)]


def _pick(many: dict, i: int) -> dict:
    """Design i of stacked moments."""
    return jax.tree.map(lambda v: v[i], many)


K_T_GRID_PN_PER_UM = tuple(np.geomspace(0.5, 50.0, 11))
N_GRID = (5, 10, 20, 35, 50, 100, 150, 200)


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
    frames = [_frame(d, _pick(many, i), base).assign(k_T_pN_per_um=float(k), n_per_group=int(n))
              for i, (d, (k, n)) in enumerate(zip(designs, grid))]
    table = pd.concat(frames, ignore_index=True)
    return table[~table.parameter.str.startswith("ratio_vs_")][
        ["k_T_pN_per_um", "n_per_group", "group", "parameter", "contraction", "verdict"]].reset_index(drop=True)




def sweep(design: Design, n_per_group, base: Cilium | None = None, method: str = "grid") -> pd.DataFrame:
    """The design table at each cilia-per-group count of `n_per_group` (one vmapped call), with
    an `n_per_group` column first."""
    designs = [dataclasses.replace(design, n_per_group=float(n)) for n in n_per_group]
    tables = evaluate_many(designs, base, method)
    return pd.concat([t.assign(n_per_group=float(n)) for n, t in zip(n_per_group, tables)], ignore_index=True)[
        ["n_per_group", *tables[0].columns]]
