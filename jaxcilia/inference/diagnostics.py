"""Diagnostics that gate a posterior: convergence, identification and predictive checks.

Convergence (Vehtari et al. 2021; Betancourt 2016): rank-normalised split R̂ < 1.01, bulk and
tail ESS ≥ 100 per chain, no divergent transitions, E-BFMI ≥ 0.3 in every chain. Any failure
makes the fit NOT CONVERGED (CLI exit 3).

Identification: the contraction c = 1 − var_post/var_prior of each log parameter (prior
variance from prior draws), the share of the posterior precision that comes from the data.
≥ 0.9 "identified by the data", 0.1–0.9 "weakly identified", < 0.1 "not identified: the
posterior is the prior" — unless the prior itself already pins the parameter down: a prior
whose own contraction against the default prior of `model.PRIORS`, 1 − var_prior/var_default,
is ≥ 0.9 (a calibrated k_T, 3.41 ± 0.04 pN/µm, against the default σ_log 1.5) makes a
c < 0.9 "known from the prior" ("known from the prior (calibration)" for the calibrated k_T):
the data add little because little is left to learn, and no design is needed for it
(`needs_design`). The words live here only (`VERDICTS`). Why 0.9: in the Gaussian limit the prior pulls the posterior median by √(1 − c) posterior
sds per prior sd between the truth and the prior median — at most 0.32 sd (under 2 points of
90 % coverage lost) for a truth within one prior sd when c ≥ 0.9, but 0.71 sd (8 points) at
c = 0.5.
The recovery runs of `benchmarks/calibration.py` measure this (200 cohorts at the paper's
values): untreated G/E_z (c ≈ 0.64) is shrunk to 0.56× its true value and its 90 % intervals
cover 85 % of the time, while the intervals of everything a fit calls identified cover 93 %.

Predictive checks: the fraction of observations inside the central 90 % prior and posterior
predictive intervals (a sensible prior covers nearly all data; a well-calibrated posterior
about 90 %). A posterior coverage outside the central `COVERAGE_BAND` of Binomial(n, 0.9)/n
is flagged: the likelihood's errors do not match the data's scatter (coverage near 1: errors
too large, e.g. a fixed 10 % where the traces measured 0.5 %; far below 0.9: too small).
"""

import dataclasses

import arviz as az
import numpy as np
import pandas as pd
from scipy import stats

from . import _rank
from .model import PRIORS

R_HAT_MAX = 1.01
ESS_PER_CHAIN_MIN = 100
BFMI_MIN = 0.3
IDENTIFIED = 0.9
WEAK = 0.1
PREDICTIVE_LEVEL = 0.9
COVERAGE_BAND = 0.95


@dataclasses.dataclass(frozen=True)
class Check:
    """One gate: `value` compared with `threshold`; `passed` and a sentence for the report."""

    name: str
    value: float
    threshold: float
    passed: bool
    text: str


def _sampled(idata) -> list[str]:
    """The float posterior variables, less those that are an increasing function of another kept
    one (`X` = exp(`log_X`), `log10_X` = log10 `X`): rank R̂ and bulk and tail ESS are the same
    for both, and with per-cilium sites (`length_true_um`) they are most of the cost."""
    names = {str(v) for v in idata.posterior.data_vars if idata.posterior[v].dtype.kind == "f"}
    return [v for v in map(str, idata.posterior.data_vars) if v in names and f"log_{v}" not in names
            and not (v.startswith("log10_") and v.removeprefix("log10_") in names)]


def convergence_checks(idata) -> list[Check]:
    """R̂, bulk/tail ESS, divergences and E-BFMI of every posterior variable (R̂ and ESS of all
    elements of a variable at once, `_rank`: ArviZ's numbers, without its per-element loop)."""
    names = _sampled(idata)
    n_chains = idata.posterior.sizes["chain"]
    draws = {v: idata.posterior[v].transpose("chain", "draw", ...).values for v in names}
    flat = {v: x.reshape(*x.shape[:2], -1) for v, x in draws.items()}

    def worst(statistic, fn):
        values = {v: float(fn(s)) for v in names if np.all(np.isfinite(s := statistic(flat[v])))}
        if not values:  # no variable has a finite statistic (chains that never moved): the gate fails
            return "every variable", float("nan")
        key = (max if fn is np.max else min)(values, key=values.get)
        return key, values[key]

    rv, r = worst(_rank.rank_rhat, np.max)
    bv, b = worst(_rank.ess_bulk, np.min)
    tv, t = worst(_rank.ess_tail, np.min)
    divergences = int(idata.sample_stats["diverging"].values.sum())
    bfmi = float(np.min(az.bfmi(idata)))
    ess_min = ESS_PER_CHAIN_MIN * n_chains
    return [
        Check("r_hat", r, R_HAT_MAX, r < R_HAT_MAX, f"max rank R̂ = {r:.4f} ({rv}); needs < {R_HAT_MAX}"),
        Check("ess_bulk", b, ess_min, b >= ess_min, f"min bulk ESS = {b:.0f} ({bv}); needs ≥ {ess_min}"),
        Check("ess_tail", t, ess_min, t >= ess_min, f"min tail ESS = {t:.0f} ({tv}); needs ≥ {ess_min}"),
        Check("divergences", divergences, 0, divergences == 0, f"{divergences} divergent transitions; needs 0"),
        Check("e_bfmi", bfmi, BFMI_MIN, bfmi >= BFMI_MIN, f"min E-BFMI = {bfmi:.2f}; needs ≥ {BFMI_MIN}"),
    ]


IDENTIFIED_WORDS = "identified by the data"
PRIOR_WORDS = "known from the prior"
CALIBRATION_WORDS = "known from the prior (calibration)"
WEAK_WORDS = "weakly identified"
NOT_IDENTIFIED_WORDS = "not identified: the posterior is the prior"
VERDICTS = (IDENTIFIED_WORDS, PRIOR_WORDS, CALIBRATION_WORDS, WEAK_WORDS, NOT_IDENTIFIED_WORDS)
"""Every verdict of `verdict`, best first (the report, `design` and its advice use these words)."""


def verdict(contraction: float, prior_contraction: float = float("nan"), calibrated: bool = False) -> str:
    """Plain words for a contraction value, given the prior's own contraction against the
    default prior (NaN: not known; `calibrated`: the prior is the bead calibration's); module docstring."""
    if contraction >= IDENTIFIED:
        return IDENTIFIED_WORDS
    if prior_contraction >= IDENTIFIED:
        return CALIBRATION_WORDS if calibrated else PRIOR_WORDS
    if contraction >= WEAK:
        return WEAK_WORDS
    return NOT_IDENTIFIED_WORDS


def needs_design(words: str) -> bool:
    """Whether a parameter with this verdict is one a better design could identify (weakly or
    not identified; never one the data or the prior already know)."""
    return words in (WEAK_WORDS, NOT_IDENTIFIED_WORDS)


def _per_group(idata, name: str):
    """(group label, posterior, prior) of log(name): per group where it has one, else once ("all");
    k_T of a calibrated fit per session instead ("session:<label>", its `k_T_session_pN_per_um`:
    the shared row is then a mean over the cilia of the sessions' k_T, and its prior no prior of
    any trap)."""
    if name == "k_T_pN_per_um" and "k_T_session_pN_per_um" in idata.posterior:
        name = "k_T_session_pN_per_um"
    post, prior = np.log(idata.posterior[name]), np.log(idata.prior[name])
    dim = next((d for d in ("group", "session") if d in post.dims), None)
    if dim is None:
        return [("all", post, prior)]
    label = "{}" if dim == "group" else "session:{}"
    return [(label.format(v), post.sel({dim: v}), prior.sel({dim: v})) for v in post.coords[dim].values]


def contraction_table(idata, names: list[str]) -> pd.DataFrame:
    """Prior-vs-posterior contraction of log(name) for each `name`, per group where it has one (a
    calibrated k_T per session instead, `_per_group`); `prior_contraction` = 1 − var_prior/var_default
    against the default prior (`model.PRIORS`; NaN for a name without one) and the `verdict`. A
    calibrated fit (the calibration in `constant_data`) marks k_T's prior as the calibration's."""
    calibrated = "constant_data" in idata.groups() and "k_T_cal_pN_per_um" in idata.constant_data
    rows = []
    for name in names:
        sd_default = PRIORS[name].sigma_log if name in PRIORS else float("nan")
        for g, p, q in _per_group(idata, name):
            sd_post, sd_prior = float(p.std()), float(q.std())
            c = 1.0 - sd_post**2 / sd_prior**2
            c_prior = 1.0 - sd_prior**2 / sd_default**2
            rows.append(
                dict(group=g, parameter=name, prior_sd_log=sd_prior,
                     posterior_sd_log=sd_post, contraction=c, prior_contraction=c_prior,
                     verdict=verdict(c, c_prior, calibrated and name == "k_T_pN_per_um"))
            )
    return pd.DataFrame(rows)


def _coverage(draws: np.ndarray, observed: np.ndarray) -> np.ndarray:
    lo, hi = np.quantile(draws, [(1 - PREDICTIVE_LEVEL) / 2, (1 + PREDICTIVE_LEVEL) / 2], axis=0)
    return (observed >= lo) & (observed <= hi)


def predictive_checks(idata, obs_name: str = "msd_inf_um2") -> pd.DataFrame:
    """Per group (then per session `session:<label>` where the fit has a k_T per session, then `all`), the
    fraction of observations inside the 90 % prior / posterior predictive intervals."""
    observed = idata.observed_data[obs_name].values
    group_index = idata.constant_data["group_index"].values
    groups = idata.posterior.coords["group"].values
    flat = lambda da: da.values.reshape(-1, observed.size)
    prior = _coverage(flat(idata.prior_predictive[obs_name]), observed)
    post = _coverage(flat(idata.posterior_predictive[obs_name]), observed)
    rows = [(g, group_index == i) for i, g in enumerate(groups)]
    if "session_index" in idata.constant_data and "session" in idata.posterior.coords:
        session_index = idata.constant_data["session_index"].values
        rows += [(f"session:{s}", session_index == j) for j, s in enumerate(idata.posterior.coords["session"].values)]
    rows.append(("all", np.ones(observed.size, bool)))
    return pd.DataFrame([_coverage_row(g, prior[m], post[m]) for g, m in rows])


def coverage_band(n: int) -> tuple[float, float]:
    """The central `COVERAGE_BAND` of the coverage of n observations by a calibrated 90 % interval."""
    tail = (1 - COVERAGE_BAND) / 2
    lo, hi = stats.binom.ppf([tail, 1 - tail], n, PREDICTIVE_LEVEL)
    return float(lo / n), float(hi / n)


def _coverage_row(group, prior, post) -> dict:
    """Coverage of one group; `coverage_flag` is "too high", "too low" or "" (module docstring)."""
    n, cover = int(prior.size), float(post.mean())
    lo, hi = coverage_band(n)
    flag = "too high" if cover > hi else "too low" if cover < lo else ""
    return dict(group=group, n=n, prior_coverage=float(prior.mean()), posterior_coverage=cover,
                coverage_band_low=lo, coverage_band_high=hi, coverage_flag=flag)
