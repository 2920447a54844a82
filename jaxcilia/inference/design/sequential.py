"""Sequential design: which cilium to trap next, given the posterior of a fit so far (docs/science.md §9.3).

The fit's posterior of the shared parameters (standardised: z of log k_T and of each group's
parameters, µ_L and log τ_L per group; `study.labels` order) is summarised by the precision H of
its draws. A candidate cilium c — a treatment group, a length, a trap stiffness and a recording
time — adds the expected information I_c of one cilium at the fit's posterior medians
(`laplace.expansion` with one quadrature node standing for one cilium; its true length a
nuisance as in the design). On a trap of another stiffness k' the trap is a new parameter with
the calibrated prior sd `k_T_calibration_sd_log`, eliminated by a Schur complement, so such a
cilium informs the group parameters only. The expected gain on the named targets t is

    gain(c) = ½ Σ_t log( [H⁻¹]_tt / [(H + I_c)⁻¹]_tt )   (nats; the Gaussian update),

ranked per hour of lab time (finding and trapping `overhead_s` plus the recording). Stop rule:
when the best candidate would shrink no target's posterior sd by more than `stop_below`
(default 1 %), further cilia change the answer by less than that.
"""

import dataclasses
import functools
import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from ...errors import InputError
from ...params import Cilium
from .. import population
from ..model import PRIORS
from .error_model import msd_rel_sigma, relaxation_time_s
from .laplace import inputs
from .study import Design, labels
from .table import _expected

LENGTH_BINS = 6
"""Candidate lengths per group: the centres of equal bins of the fit's measured length range."""
STOP_BELOW = 0.01
"""Stop when the best next cilium shrinks no target's posterior sd by more than this fraction."""


def _median(fit, name, group=None):
    da = fit.idata.posterior[name]
    return float((da.sel(group=group) if group is not None else da).median())


def fitted_design(fit) -> Design:
    """The fit's own study as a `Design` at its posterior medians (its counts, length range, σ_L, MSD∞ error)."""
    variant = fit.variant
    groups = {g: {p: _median(fit, p, g) for p in variant.parameters} for g in fit.cohort.groups}
    counts = {g: float(np.sum(fit.cohort.group_index == i)) for i, g in enumerate(fit.cohort.groups)}
    L = fit.cohort.length_um
    return Design(groups=groups, n_per_group=counts, k_T_pN_per_um=_median(fit, "k_T_pN_per_um"),
                  length_um=(float(L.min()), float(L.max())), length_sigma_um=fit.settings.length_sigma_um,
                  msd_sigma_log=fit.typical_msd_sigma_log(), variant=variant.name, reference=fit.reference)


def posterior_precision(fit, design: Design) -> np.ndarray:
    """Precision of the fit's posterior draws of the standardised shared parameters (`study.labels`
    order, then µ_L and log τ_L per group, the order of `laplace.expansion`)."""
    post = fit.idata.posterior
    cols = []
    for group, p in labels(design):
        x = post[p] if group == "all" else post[p].sel(group=group)
        cols.append((np.log(x.values.reshape(-1)) - PRIORS[p].loc) / PRIORS[p].sigma_log)
    for site, f in (("length_mu_log", lambda v: v), ("length_sd_log", np.log)):
        for group in design.group_names:
            da = post[site]
            da = da.sel(group=group) if "group" in da.dims else da.isel({da.dims[-1]: list(fit.cohort.groups).index(group)})
            cols.append(f(da.values.reshape(-1)))
    return np.linalg.inv(np.cov(np.stack(cols)))


@dataclasses.dataclass(frozen=True)
class Candidate:
    """One next cilium: its group, length (µm), trap stiffness (pN/µm) and recording time (s; None: σ_extra only)."""

    group: str
    length_um: float
    k_T_pN_per_um: float
    duration_s: float | None


def candidates(design: Design, k_T_pN_per_um=None, durations_s=(None,), bins: int = LENGTH_BINS) -> list[Candidate]:
    """Every group × `bins` length-bin centres of the design's range × trap stiffness × duration."""
    lo, hi = design.length_um
    edges = np.linspace(lo, hi, bins + 1)
    ks = (design.k_T_pN_per_um,) if k_T_pN_per_um is None else tuple(k_T_pN_per_um)
    return [Candidate(g, float(L), float(k), T) for g, L, k, T in
            itertools.product(design.group_names, 0.5 * (edges[1:] + edges[:-1]), ks, durations_s)]


@functools.partial(jax.jit, static_argnames=("variant_name", "length_sigma_um"))
def _information_many(x: dict, base: Cilium, *, variant_name: str, length_sigma_um: float):
    """The data information of each stacked design of `x` (one compiled, vmapped call)."""
    return jax.vmap(lambda xi: _expected(xi, base, variant_name=variant_name, length_sigma_um=length_sigma_um,
                                         grid=False)["I"])(x)


def candidate_information(design: Design, cands: list[Candidate], base: Cilium | None = None) -> np.ndarray:
    """(C, P, P) expected information of one cilium of each candidate about the shared
    parameters at the design's true values (module docstring; P as `laplace.expansion`). A
    cilium chosen by its length is no random draw of the length population: it adds nothing
    about µ_L, τ_L (their rows are zero; a single node's Hessian there is indefinite, only its
    average over the population is not)."""
    base = Cilium() if base is None else base
    variant = population.get_variant(design.variant)
    names = design.group_names
    x0 = inputs(design, base)
    nodes, w = (np.asarray(a) for a in (x0["lengths"][0], x0["weights"][0]))
    mu = float(np.sum(w * np.log(nodes)))
    sd = float(np.sqrt(np.sum(w * (np.log(nodes) - mu) ** 2)))
    sigma = np.zeros(len(cands))
    for name in names:  # each group's candidates at once
        at = [i for i, c in enumerate(cands) if c.group == name]
        params = {p: design.groups[name][p] for p in variant.parameters}
        L = np.array([cands[i].length_um for i in at])
        tau = np.asarray(relaxation_time_s(variant, base, L, np.array([cands[i].k_T_pN_per_um for i in at]), params))
        for j, i in enumerate(at):
            sigma[i] = float(msd_rel_sigma(tau[j], cands[i].duration_s, design.msd_sigma_log))
    G, C = len(names), len(cands)
    x = dict(x0, k_T=jnp.array([c.k_T_pN_per_um for c in cands], dtype=float),
             log_truth=jnp.broadcast_to(x0["log_truth"], (C, *x0["log_truth"].shape)),
             n=jnp.asarray(np.eye(G)[[names.index(c.group) for c in cands]]),
             lengths=jnp.asarray(np.broadcast_to(np.array([c.length_um for c in cands])[:, None, None], (C, G, 1))),
             weights=jnp.ones((C, G, 1)), sigma=jnp.asarray(np.broadcast_to(sigma[:, None, None], (C, G, 1))),
             calib_precision=jnp.zeros(C), length_mu=jnp.full((C, G), mu), length_sd=jnp.full((C, G), sd))
    info = np.array(_information_many(x, base, variant_name=design.variant, length_sigma_um=float(design.length_sigma_um)))
    P = len(labels(design))
    info[:, P:, :] = info[:, :, P:] = 0.0  # a cilium chosen by its length is no random draw of the length population
    other = np.array([not math.isclose(c.k_T_pN_per_um, design.k_T_pN_per_um, rel_tol=1e-9) for c in cands])
    if other.any():  # another trap: its k_T is a new, calibrated parameter, eliminated
        sd_cal = design.k_T_calibration_sd_log
        if sd_cal is None:
            raise InputError("design field k_T_calibration_sd_log: a candidate on another trap stiffness needs the "
                             "calibration's sd of log k_T")
        i00 = info[other, 0, 0] + PRIORS["k_T_pN_per_um"].sigma_log ** 2 / sd_cal**2
        cross = info[other, :, 0]
        info[other] = info[other] - np.einsum("cp,cq->cpq", cross, cross) / i00[:, None, None]
        info[other, 0, :] = 0.0
        info[other, :, 0] = 0.0
    return info


def _target_index(design: Design, targets) -> list[int]:
    labs = labels(design)
    out = []
    for t in targets:
        t = tuple(t)
        if t[0] in ("", "all", None):
            t = ("all", t[1])
        if t not in labs:
            known = ", ".join(f"{g}:{p}" for g, p in labs)
            raise InputError(f"target {t[0]}:{t[1]} is not a free parameter of the fit (have {known})", where="design")
        out.append(labs.index(t))
    return out


def gains(H: np.ndarray, info: np.ndarray, idx: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """(gain in nats (C,), posterior sd of each target after (C, T), standardised units) of adding
    each candidate's information to the precision H."""
    before = np.diag(np.linalg.inv(H))[idx]
    after = np.stack([np.diag(np.linalg.inv(H + I))[idx] for I in info])
    return 0.5 * np.sum(np.log(before / after), axis=1), np.sqrt(after)


def next_measurement(fit, targets, *, k_T_pN_per_um=None, durations_s=(None,), overhead_s: float = 300.0,
                     stop_below: float = STOP_BELOW, k_T_calibration_sd_log: float | None = None,
                     base: Cilium | None = None) -> tuple[pd.DataFrame, dict]:
    """Which next cilium most increases the expected information on `targets` (module docstring).

    Arguments:
        fit: a `Fit` (or one loaded with `jc.report.load`).
        targets: [(group, parameter)], e.g. [("taxol", "G_over_Ez")]; ("all", "k_T_pN_per_um").
        k_T_pN_per_um: candidate trap stiffnesses, pN/µm (default: the fit's).
        durations_s: candidate recording times, s (None: the fit's typical MSD∞ error only).
        overhead_s: lab time to find and trap a cilium, s.
        stop_below: the stop rule's fraction.
        k_T_calibration_sd_log: sd of log k_T of a new trap's calibration (needed with other stiffnesses).

    Returns:
        (one row per candidate sorted by gain per hour: group, length_um, k_T_pN_per_um,
        duration_s, gain_nats, gain_per_hour, and per target `sd_log_after:<group>:<parameter>`
        and `sd_change:<group>:<parameter>` (the relative shrinkage of its posterior sd),
        {"stop": bool, "message": str, "sd_log_now": {target: sd}}).
    """
    d = dataclasses.replace(fitted_design(fit), k_T_calibration_sd_log=k_T_calibration_sd_log)
    idx = _target_index(d, targets)
    H = posterior_precision(fit, d)
    cands = candidates(d, k_T_pN_per_um, durations_s)
    gain, sd_after = gains(H, candidate_information(d, cands, base if base is not None else fit.base), idx)
    sig = np.array([PRIORS[labels(d)[i][1]].sigma_log for i in idx])
    now = np.sqrt(np.diag(np.linalg.inv(H))[idx])
    rows = []
    for c, g, s in zip(cands, gain, sd_after):
        hours = (overhead_s + (c.duration_s or 0.0)) / 3600.0
        row = dict(group=c.group, length_um=c.length_um, k_T_pN_per_um=c.k_T_pN_per_um, duration_s=c.duration_s,
                   gain_nats=g, gain_per_hour=g / hours)
        for (grp, p), si, s_now, sg in zip((labels(d)[i] for i in idx), s, now, sig):
            row[f"sd_log_after:{grp}:{p}"] = sg * si
            row[f"sd_change:{grp}:{p}"] = 1.0 - si / s_now
        rows.append(row)
    table = pd.DataFrame(rows).sort_values("gain_per_hour", ascending=False, ignore_index=True)
    best_change = float(table.filter(like="sd_change:").max(axis=None))
    stop = best_change < stop_below
    best = table.iloc[0]
    message = (f"stop: a further cilium changes the targets' posterior sd by at most {best_change:.1%} "
               f"(< {stop_below:.0%})" if stop else
               f"next: a {best.group} cilium of {best.length_um:.3g} µm at k_T {best.k_T_pN_per_um:.3g} pN/µm"
               + ("" if best.duration_s is None or pd.isna(best.duration_s) else f", {best.duration_s:.3g} s")
               + f" (expected gain {best.gain_nats:.3g} nats; target sd shrinks by up to {best_change:.1%})")
    now_map = {f"{labels(d)[i][0]}:{labels(d)[i][1]}": float(sg * s) for i, s, sg in zip(idx, now, sig)}
    return table, dict(stop=stop, message=message, sd_log_now=now_map)


def campaign(design: Design, targets, goal_sd_log: float, pilot_per_group: int, rng: np.random.Generator, *,
             max_cilia: int = 2000, refresh: int = 5, base: Cilium | None = None) -> dict:
    """Cilia to reach `goal_sd_log` on every target: sequential against uniform (docs/science.md §9.3).

    A simulated campaign with the Laplace posterior (stated as such): the pilot (`pilot_per_group`
    cilia per group at uniform random lengths) gives the precision P₀ + Σ I; the sequential arm
    picks, every cilium, the candidate of largest gain evaluated at an estimate drawn from the
    current Laplace posterior around the truth (redrawn every `refresh` cilia: it learns as the
    lab does), while its precision grows by the information at the truth; the uniform arm adds
    cilia to the groups in turn at uniform random lengths (`Design()`'s plan). Neither arm's cilia
    inform the length population (`candidate_information`).
    Returns {"sequential": n, "uniform": n} (cilia after the pilot; `max_cilia` if never reached).
    """
    base = Cilium() if base is None else base
    idx = _target_index(design, targets)
    sig = np.array([PRIORS[labels(design)[i][1]].sigma_log for i in idx])
    lo, hi = design.length_um
    names = design.group_names

    def info_at(d, cands):
        return candidate_information(d, cands, base)

    def at_lengths(d, group_lengths):
        cands = [Candidate(g, float(L), d.k_T_pN_per_um, d.duration_s) for g, L in group_lengths]
        return info_at(d, cands)

    e0 = _expected(inputs(design, base), base, variant_name=design.variant, length_sigma_um=float(design.length_sigma_um),
                   grid=False)
    prior = np.linalg.inv(np.asarray(e0["S"])) - np.asarray(e0["I"])
    pilot = [(g, L) for g in names for L in rng.uniform(lo, hi, pilot_per_group)]
    H_pilot = prior + at_lengths(design, pilot).sum(axis=0)
    reached = lambda H: bool(np.all(sig * np.sqrt(np.diag(np.linalg.inv(H))[idx]) <= goal_sd_log))

    H, n = H_pilot.copy(), 0
    while not reached(H) and n < max_cilia:  # the uniform arm, evaluated a round of groups × `refresh` at a time
        chunk = at_lengths(design, [(g, L) for _ in range(refresh) for g in names for L in rng.uniform(lo, hi, 1)])
        for I in chunk:
            if reached(H) or n >= max_cilia:
                break
            H, n = H + I, n + 1
    uniform = n

    cands = candidates(design)
    truth_info = info_at(design, cands)
    H, n = H_pilot.copy(), 0
    flat_truth = _flat_truth(design)
    while not reached(H) and n < max_cilia:
        if n % refresh == 0:
            draw = rng.multivariate_normal(np.zeros(len(H)), np.linalg.inv(H))
            est = _design_at(design, flat_truth + draw[:len(flat_truth)])
            est_info = info_at(est, [dataclasses.replace(c, k_T_pN_per_um=est.k_T_pN_per_um) for c in cands])
        j = int(np.argmax(gains(H, est_info, idx)[0]))
        H = H + truth_info[j]
        n += 1
    return dict(sequential=n, uniform=uniform)


def _flat_truth(design: Design) -> np.ndarray:
    """The standardised shared parameters of the design's truth (`study.labels` order)."""
    return np.array([(math.log(design.k_T_pN_per_um if g == "all" else design.groups[g][p]) - PRIORS[p].loc)
                     / PRIORS[p].sigma_log for g, p in labels(design)])


def _design_at(design: Design, flat: np.ndarray) -> Design:
    """The design with its true values moved to the standardised values `flat` (length hyper-parameters ignored)."""
    vals = {lab: float(np.exp(PRIORS[lab[1]].loc + PRIORS[lab[1]].sigma_log * z)) for lab, z in zip(labels(design), flat)}
    groups = {g: {p: vals[(g, p)] for p in design.groups[g]} for g in design.groups}
    return dataclasses.replace(design, groups=groups, k_T_pN_per_um=vals[("all", "k_T_pN_per_um")])
