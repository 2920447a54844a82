"""Study design (issue 20): the MSD∞ error model, and the design approximation against real NUTS fits.

1. `calibrate`: exact OU traces (τ = 4 dt) of several durations T are analysed with
   `analysis.fit_axis`; the relative scatter of the MSD∞ estimates is fitted by a·√(τ/T)
   (and by a free power law, to show the exponent is ½). Prints a, writes
   out/design_error_model.png. `design.MSD_REL_SE_PREFACTOR` holds the result.
2. `validate`: at the boundary set `DESIGNS`, cohorts are simulated (`design.simulate`) and
   fitted with `jaxcilia.fit` (msd_error="se"); per parameter the predicted posterior sd
   (`jc.design`) is compared with the realised one (the mean over cohorts), the verdicts
   with the realised contractions, and the predicted 90 % coverage with the realised one;
   three sd rules (`sd_rules`, docs/science.md §9.1). `--drawn` compares `design.drawn_design`
   too; `--cohorts-grid` instead puts the grid of the very cohorts fitted beside each fit.
   Writes out/design_validation.csv (and _drawn.csv, out/design_cohorts.csv) and the figures.
3. `sequential`: simulated campaigns from a pilot cohort, following `next_measurement`'s rule
   against `Design()`'s uniform plan; the ratio of cilia needed for a target precision.
4. `map`: contraction against k_T × cilia per group at the paper's values, detection limits
   and the recommended design under a budget; out/design_contraction_map.png, out/design_limits.csv.

Usage: python benchmarks/design.py validate [--cohorts 2] [--chains 4] [--warmup 2000] [--samples 1000] [--designs I ...]
                                           [--retry-warmup 4000] [--seeds S ...] [--drawn | --cohorts-grid]
       (resumes from out/design_validation_cache.json; --cohorts 0 reports what is cached)
       python benchmarks/design.py calibrate [--axes 200] | map | sequential [--campaigns 10]
"""

import argparse
import hashlib
import json
import math
import pathlib
import time

import matplotlib

matplotlib.use("Agg")
import arviz as az  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

import jaxcilia as jc  # noqa: E402
from jaxcilia import units  # noqa: E402
from jaxcilia.analysis import FitOptions, fit_axis  # noqa: E402
from jaxcilia.inference import design as D  # noqa: E402
from jaxcilia.inference.diagnostics import IDENTIFIED, WEAK, verdict  # noqa: E402
from jaxcilia.inference.sampler import ModelKey  # noqa: E402

OUT = pathlib.Path(__file__).resolve().parent / "out"


def _one(k_T, n, theta_bb, g_over_ez):
    return D.Design(groups={"untreated": {"theta_bb_um4_per_pN": theta_bb, "G_over_Ez": g_over_ez}}, n_per_group=n,
                    k_T_pN_per_um=k_T)


DESIGNS = {
    "issue 27 (k_T 1, 100, θ_bb 1e-3)": _one(1.0, 100, 1e-3, 4.28e-6),
    "paper untreated (k_T 15.5, 25)": _one(15.5, 25, 5.89e-6, 4.28e-6),
    "soft trap (k_T 1, 25)": _one(1.0, 25, 5.89e-6, 4.28e-6),
    "soft, large (k_T 0.5, 200, θ_bb 1e-4)": _one(0.5, 200, 1e-4, 4.28e-6),
    "soft, large (k_T 1, 200, θ_bb 1e-3)": _one(1.0, 200, 1e-3, 4.28e-6),
    "stiff trap (k_T 50, 100)": _one(50.0, 100, 5.89e-6, 4.28e-6),
    "small cohort (k_T 2, 10)": _one(2.0, 10, 5.89e-6, 4.28e-6),
    "taxol-like G/E_z (k_T 15.5, 25, G 4e-7)": _one(15.5, 25, 5.89e-6, 4.0e-7),
    "taxol-like, soft (k_T 1, 100, G 4e-7)": _one(1.0, 100, 5.89e-6, 4.0e-7),
}
"""The boundary validation set (issue 27): θ_bb and G/E_z each identified, weak and not
identified, small and large cohorts, soft and stiff traps; one group each (the fits stay short)."""


def ou_axes(n_axes, n_samples, tau_samples, seed):
    """Exact-discretisation OU axes with unit variance and relaxation time `tau_samples`."""
    from scipy import signal

    rng = np.random.default_rng(seed)
    c = math.exp(-1.0 / tau_samples)
    noise = rng.standard_normal((n_axes, n_samples)) * math.sqrt(1 - c * c)
    noise[:, 0] = rng.standard_normal(n_axes)
    return signal.lfilter([1.0], [1.0, -c], noise, axis=-1)


def relative_scatter(ratio, n_axes=200, tau_samples=4.0, seed=0):
    """Relative sd of fit_axis MSD∞ over `n_axes` OU axes of duration T = ratio·τ (truth 2)."""
    x = ou_axes(n_axes, int(ratio * tau_samples), tau_samples, seed) * 0.01
    est = np.array([fit_axis(a, 1.0, FitOptions(n_boot=2, n_subsets=2)).msd_inf_um2 for a in x]) / (2 * 1e-4)
    return float(np.std(est, ddof=1)), float(np.mean(est))


def calibrate(n_axes: int):
    """Fit a in σ_rec = a·√(τ/T) to the scatter of fit_axis on OU axes; writes out/design_error_model.png."""
    ratios = np.array([1e3, 3e3, 1e4, 3e4])
    rows = []
    for tau in (4.0, 16.0):
        for r in ratios:
            sd, mean = relative_scatter(r, n_axes, tau, seed=int(r + tau))
            rows.append(dict(tau_samples=tau, T_over_tau=r, rel_sd=sd, mean=mean))
            print(f"  τ = {tau:g} dt, T/τ = {r:g}: relative sd {sd:.4f}, mean/truth {mean:.4f}", flush=True)
    t = pd.DataFrame(rows)
    a = float(np.exp(np.mean(np.log(t.rel_sd) + 0.5 * np.log(t.T_over_tau))))
    slope, icept = np.polyfit(np.log(t.T_over_tau), np.log(t.rel_sd), 1)
    print(f"error model: σ_rec = a·√(τ/T), a = {a:.3f} (design.MSD_REL_SE_PREFACTOR = {D.MSD_REL_SE_PREFACTOR}); "
          f"free power law exponent {slope:.3f}; sample-variance theory √2 = {math.sqrt(2):.3f}")
    fig, ax = plt.subplots(figsize=(4.5, 3.2))
    for tau, g in t.groupby("tau_samples"):
        ax.loglog(g.T_over_tau, g.rel_sd, "o", label=f"fit_axis on OU, τ = {tau:g} dt")
    x = np.geomspace(ratios[0], ratios[-1])
    ax.loglog(x, a / np.sqrt(x), "k-", label=f"a·√(τ/T), a = {a:.2f}")
    ax.set_xlabel("T/τ"), ax.set_ylabel("relative sd of MSD∞"), ax.legend(fontsize=7)
    fig.tight_layout(), fig.savefig(OUT / "design_error_model.png", dpi=110), plt.close(fig)
    return a


CACHE = OUT / "design_validation_cache.json"
"""Every prediction and fit of `validate`: a fit keyed by design, cohort and sampler settings
(realised quantities only, so that it survives a change of the prediction), a prediction by
design and a hash of the design package's source (a changed predictor predicts again). A rerun
resumes where the last one stopped (delete the file after changing the NUTS model)."""
PREDICTOR = hashlib.sha1(b"".join(p.read_bytes() for p in sorted(pathlib.Path(D.__file__).parent.glob("*.py")))).hexdigest()[:10]
"""Hash of `jaxcilia/inference/design/*.py`: the prediction cache's key."""


def _load_cache() -> dict:
    return json.loads(CACHE.read_text()) if CACHE.exists() else {}


def _save_cache(cache: dict):
    tmp = CACHE.with_suffix(".tmp")
    tmp.write_text(json.dumps(cache, indent=1))
    tmp.replace(CACHE)


def _ranges(t: pd.DataFrame) -> pd.DataFrame:
    """A design table's parameter rows with one cohort's contraction range, from its sd range."""
    t = t[~t.parameter.str.startswith("ratio_vs_")]
    return t.assign(contraction_q05=1 - (t.posterior_sd_log_q95 / t.prior_sd_log) ** 2,
                    contraction_q95=1 - (t.posterior_sd_log_q05 / t.prior_sd_log) ** 2)


def predictions(names, cache: dict) -> dict:
    """The grid design tables of the named designs (one vmapped call for those not cached), with
    the 5–95 % range of a single cohort's sd (the table's `posterior_sd_log_q05`–`_q95`) and
    contraction over the grid's simulated cohorts."""
    todo = [n for n in names if f"pred|{n}|{PREDICTOR}" not in cache]
    if todo:
        for n, t in zip(todo, D.evaluate_many([DESIGNS[n] for n in todo])):
            cache[f"pred|{n}|{PREDICTOR}"] = _ranges(t).to_dict("records")
    return {n: pd.DataFrame(cache[f"pred|{n}|{PREDICTOR}"]).set_index(["group", "parameter"]) for n in names}


def drawn_predictions(names, cache: dict) -> dict:
    """`predictions` by `design.drawn_design` (cohorts drawn from each design with their lengths,
    seed 0), the ranges over those cohorts; each design cached as soon as it is done."""
    for n in names:
        key = f"drawn|{n}|{PREDICTOR}"
        if key not in cache:
            t0 = time.perf_counter()
            cache[key] = _ranges(D.drawn_design(DESIGNS[n])).to_dict("records")
            _save_cache(cache)
            print(f"  drawn-cohort prediction of {n}: {time.perf_counter() - t0:.0f} s", flush=True)
    return {n: pd.DataFrame(cache[f"drawn|{n}|{PREDICTOR}"]).set_index(["group", "parameter"]) for n in names}


def _fit_rows(name: str, seed: int, chains: int, warmup: int, samples: int, dense_mass: bool) -> list[dict]:
    """Fit one simulated cohort of design `name`; one row per free parameter (what NUTS realised)."""
    df = D.simulate(DESIGNS[name], np.random.default_rng(seed + 100))
    t1 = time.perf_counter()
    assert ModelKey.dense_mass == dense_mass, "one mass-matrix kind per process (`main` sets it)"
    f = jc.fit(df, chains=chains, warmup=warmup, samples=samples, compare=False, progress_bar=False, seed=seed,
               msd_error="se")
    s = f.summary().set_index(["group", "parameter"])
    checks = {c.name: c.value for c in f.checks}
    n_prior = f.idata.prior.sizes["chain"] * f.idata.prior.sizes["draw"]
    rows = []
    for r in f.contraction().itertuples():
        q = s.loc[(r.group, r.parameter)]
        ess = float(az.ess(np.log(f.idata.posterior[r.parameter].sel(group=r.group) if r.group != "all"
                                  else f.idata.posterior[r.parameter]), method="bulk").to_array().min())
        rows.append(dict(design=name, seed=seed, group=r.group, parameter=r.parameter,
                         realised_sd_log=r.posterior_sd_log, realised_contraction=r.contraction,
                         contraction_mcse=(1 - r.contraction) * math.sqrt(2 / ess + 2 / n_prior),
                         realised_verdict=verdict(r.contraction), q05=float(q.q05), q95=float(q.q95),
                         converged=f.converged, divergences=int(checks["divergences"]), r_hat=checks["r_hat"],
                         ess_bulk=checks["ess_bulk"], sampler=_sampler_key(chains, warmup, samples, dense_mass),
                         fit_s=time.perf_counter() - t1))
    print(f"  {name} cohort {seed}: {time.perf_counter() - t1:.0f} s, converged {f.converged} "
          f"({checks['divergences']:.0f} divergent, R̂ {checks['r_hat']:.4f}; {time.strftime('%H:%M:%S')})", flush=True)
    return rows


def _sampler_key(chains: int, warmup: int, samples: int, dense_mass: bool = False) -> str:
    return f"{chains}x({warmup}+{samples})" + (" dense" if dense_mass else "")


def _with_predictions(rows: list[dict], preds: dict) -> list[dict]:
    """Each fit row joined with its design's prediction (and whether its 90 % interval covers the truth)."""
    out = []
    for r in rows:
        p = preds[r["design"]].loc[(r["group"], r["parameter"])]
        out.append(dict(r, predicted_sd_log=p.posterior_sd_log, laplace_sd_log=p.laplace_sd_log,
                        predicted_contraction=p.contraction, contraction_q05=p.contraction_q05,
                        contraction_q95=p.contraction_q95, sd_q05=p.posterior_sd_log_q05, sd_q95=p.posterior_sd_log_q95,
                        predicted_verdict=p.verdict,
                        predicted_coverage=p.coverage_90, covered=bool(r["q05"] <= p.truth <= r["q95"])))
    return out


def validate(names, cohorts: int, warmup: int, samples: int, chains: int, retry_warmup: int = 0,
             dense_mass: bool = False, retry_dense: bool = False, seeds=None, drawn: bool = False):
    """Predictions and NUTS fits of `cohorts` cohorts per named design (or the cohorts `seeds`),
    each cached in `CACHE` as soon as it is done (a rerun fits only what is missing); returns every
    cached fit of the named designs with these sampler settings (`--cohorts 0`: report those
    only). With `retry_warmup` (and `retry_dense`: a dense mass matrix), a cohort whose fit fails
    the gates is fitted again with that warmup, and that fit replaces it (`retried`). Returns the
    table joined with `predictions`, and with `drawn` also one joined with `drawn_predictions`
    (else None); written to out/design_validation.csv and out/design_validation_drawn.csv."""
    cache = _load_cache()
    t0 = time.perf_counter()
    preds = predictions(names, cache)
    _save_cache(cache)
    print(f"predictions of {len(names)} designs: {time.perf_counter() - t0:.0f} s", flush=True)
    sampler = _sampler_key(chains, warmup, samples, dense_mass)
    for name in names:
        for seed in (range(cohorts) if seeds is None else seeds):
            key = f"fit|{name}|{seed}|{sampler}"
            if key not in cache:
                cache[key] = _fit_rows(name, seed, chains, warmup, samples, dense_mass)
                _save_cache(cache)
    rows = [r for k, v in cache.items() for r in v if k.startswith("fit|") and k.split("|")[1] in names
            and k.split("|")[3] == sampler and (seeds is None or int(k.split("|")[2]) in seeds)]
    if retry_warmup:  # what the report advises a user whose fit failed the gates: more warmup, same cohort
        again_key = _sampler_key(chains, retry_warmup, samples, retry_dense)
        failed = sorted({(r["design"], r["seed"]) for r in rows if not r["converged"]})
        for name, seed in failed:
            key = f"fit|{name}|{seed}|{again_key}"
            if key not in cache:
                cache[key] = _fit_rows(name, seed, chains, retry_warmup, samples, retry_dense)
                _save_cache(cache)
        rows = [dict(r, retried=False) for r in rows if (r["design"], r["seed"]) not in failed] + [
            dict(r, retried=True) for name, seed in failed for r in cache[f"fit|{name}|{seed}|{again_key}"]]
    t = pd.DataFrame(_with_predictions(rows, preds))
    t.to_csv(OUT / "design_validation.csv", index=False)
    if drawn:
        u = pd.DataFrame(_with_predictions(rows, drawn_predictions(names, cache)))
        u.to_csv(OUT / "design_validation_drawn.csv", index=False)
        return t, u
    return t, None


def cohorts(names, seeds, sampler: str) -> pd.DataFrame:
    """The design's grid posterior of exactly the cohorts NUTS fitted (`table.cohort_tables`: their
    own lengths and noise, `simulate.draw_cohort` with `_fit_rows`' seed) beside each cached fit with
    these sampler settings: the grid's approximation error, apart from the cohort-to-cohort
    scatter that the design's prediction averages over. Writes out/design_cohorts.csv."""
    cache, rows = _load_cache(), []
    for name in names:
        d, t0 = DESIGNS[name], time.perf_counter()
        tables = D.cohort_tables(d, [D.draw_cohort(d, np.random.default_rng(s + 100)) for s in seeds])
        print(f"  {name}: grid of {len(seeds)} cohorts in {time.perf_counter() - t0:.0f} s", flush=True)
        for seed, t in zip(seeds, tables):
            fit = {r["parameter"]: r for r in cache.get(f"fit|{name}|{seed}|{sampler}", [])}
            for r in t.itertuples():
                f = fit.get(r.parameter, {})
                rows.append(dict(design=name, seed=seed, parameter=r.parameter, cohort_grid_sd_log=r.posterior_sd_log,
                                 realised_sd_log=f.get("realised_sd_log", np.nan),
                                 realised_contraction=f.get("realised_contraction", np.nan),
                                 converged=f.get("converged", False)))
    t = pd.DataFrame(rows).assign(ratio=lambda x: x.cohort_grid_sd_log / x.realised_sd_log)
    t.to_csv(OUT / "design_cohorts.csv", index=False)
    with pd.option_context("display.width", 200):
        print(t.to_string(float_format=lambda x: f"{x:.4g}"))
    return t


def _word(v: str) -> str:
    return v.split(":")[0]


def report_validation(t: pd.DataFrame, figure=OUT / "design_validation.png"):
    """Per design × parameter predicted against realised, and the agreement rates of issue 27 (converged fits only)."""
    fits = t.groupby(["design", "seed"]).first()
    print(f"converged fits: {int(fits.converged.sum())} of {len(fits)}"
          + (f" ({int(fits.retried.sum())} refitted with more warmup, {int((fits.retried & fits.converged).sum())} of them "
             "converged)" if "retried" in fits else ""))
    if not t.converged.all():
        print("-- every fit:")
        _agreement(t, figure)
        print("-- converged fits only:")
        t = t[t.converged]
    return _agreement(t, figure)


MARKS = (WEAK, IDENTIFIED)


def agrees(t: pd.DataFrame) -> tuple[pd.Series, pd.Series]:
    """(agree, at_boundary) per fit × parameter row (docs/science.md §9.1, "Validating a verdict").

    The predicted verdict is a statement about the expected contraction; a fit's realised
    contraction is one draw from its cohort-to-cohort distribution (the grid's simulated cohorts'
    5–95 % range `contraction_q05`–`contraction_q95`) plus the Monte Carlo error of the NUTS and
    prior-draw variances (`contraction_mcse`). The words agree, or — where that range, widened by
    2 MC se, holds a verdict mark between the predicted and the realised contraction, so that
    either word is a likely outcome of sampling (`at_boundary`) — the realised contraction lies in
    the widened range: a wrong prediction fails this as it fails the words."""
    same = t.predicted_verdict.map(_word) == t.realised_verdict.map(_word)
    lo, hi = t.contraction_q05 - 2 * t.contraction_mcse, t.contraction_q95 + 2 * t.contraction_mcse
    c_pred, c_real = t.predicted_contraction, t.realised_contraction
    between = np.zeros(len(t), bool)
    for mark in MARKS:
        between |= ((np.minimum(c_pred, c_real) < mark) & (mark <= np.maximum(c_pred, c_real))
                    & (lo < mark) & (mark <= hi)).to_numpy()
    boundary = ~same & between
    inside = (lo <= c_real) & (c_real <= hi)
    return same | (boundary & inside), boundary


def sd_rules(t: pd.DataFrame) -> pd.DataFrame:
    """Per design × parameter whose mean realised contraction exceeds 0.2 (docs/science.md §9.1,
    "Predicted against realised sd"), over all its fits: the predicted sd (√ of the mean variance
    over the grid's simulated cohorts) against the rms of the realised sds (the same mean, over
    real cohorts), within 25 % (`within_rms`); how many fits fall inside one cohort's predicted
    5–95 % range `sd_q05`–`sd_q95` (`inside`) and how many are within 25 % of the prediction (`within`)."""
    g = t.groupby(["design", "parameter"], sort=False)
    out = g.agg(fits=("seed", "size"), predicted=("predicted_sd_log", "first"), q05=("sd_q05", "first"),
                q95=("sd_q95", "first"), realised_min=("realised_sd_log", "min"), realised_max=("realised_sd_log", "max"),
                realised_rms=("realised_sd_log", lambda v: float(np.sqrt(np.mean(v**2)))),
                contraction=("realised_contraction", "mean"))
    out["inside"] = g.apply(lambda x: int(((x.sd_q05 <= x.realised_sd_log) & (x.realised_sd_log <= x.sd_q95)).sum()),
                            include_groups=False)
    out["within"] = g.apply(lambda x: int((np.abs(x.predicted_sd_log / x.realised_sd_log - 1) <= 0.25).sum()),
                            include_groups=False)
    out = out[out.contraction > 0.2].copy()
    out["ratio_rms"] = out.predicted / out.realised_rms
    out["within_rms"] = np.abs(out.ratio_rms - 1) <= 0.25
    return out


def _agreement(t: pd.DataFrame, figure) -> pd.DataFrame:
    g = t.groupby(["design", "group", "parameter"], sort=False)
    agg = g.agg(fits=("seed", "size"), predicted_sd_log=("predicted_sd_log", "first"), laplace_sd_log=("laplace_sd_log", "first"),
                realised_sd_log=("realised_sd_log", "mean"), predicted_contraction=("predicted_contraction", "first"),
                realised_contraction=("realised_contraction", "mean"), predicted_coverage=("predicted_coverage", "first"),
                realised_coverage=("covered", "mean"), predicted_verdict=("predicted_verdict", lambda v: _word(v.iloc[0])),
                realised_verdict=("realised_verdict", lambda v: "/".join(sorted(set(map(_word, v))))),
                converged=("converged", "sum"))
    agg["sd_ratio"] = agg.predicted_sd_log / agg.realised_sd_log
    rules = sd_rules(t)
    with pd.option_context("display.width", 250, "display.max_columns", 20):
        print(rules.to_string(float_format=lambda x: f"{x:.3g}"))
    with pd.option_context("display.width", 250, "display.max_columns", 20):
        print(agg.to_string(float_format=lambda x: f"{x:.3g}"))
    strict = t.predicted_verdict.map(_word) == t.realised_verdict.map(_word)
    agree, boundary = agrees(t)
    data = t[t.realised_contraction > 0.2]
    within = np.abs(data.predicted_sd_log / data.realised_sd_log - 1) <= 0.25
    p = t.predicted_coverage.to_numpy()
    expected, sd = p.sum(), math.sqrt(np.sum(p * (1 - p)))
    weak = t.realised_contraction < IDENTIFIED
    print(f"\nverdict words agree with NUTS's (realised contraction's): {strict.mean():.2f} of {len(t)} fit × parameter "
          f"pairs; weak or not identified by NUTS: {strict[weak].mean():.2f} of {int(weak.sum())}"
          f"\nagree, at the boundary by the sampling range (`agrees`; {int(boundary.sum())} pairs at a mark): "
          f"{agree.mean():.2f} of {len(t)} (target ≥ 0.90); weak or not identified by NUTS: {agree[weak].mean():.2f}"
          f"\npredicted sd within 25 % of realised where realised contraction > 0.2 (issue 27's rule, each fit): "
          f"{within.mean():.2f} of {len(data)} ({int(within.sum())})"
          f"\n  the same for the rms of each design's realised sds (where their mean contraction > 0.2): "
          f"{rules.within_rms.mean():.2f} of {len(rules)} ({int(rules.within_rms.sum())})"
          f"\n  realised sd inside one cohort's predicted 5–95 % range: {int(rules.inside.sum())} of {int(rules.fits.sum())} fits "
          f"({rules.inside.sum() / rules.fits.sum():.2f}; 0.90 if the range were right)"
          f"\ncoverage: {int(t.covered.sum())} of {len(t)} realised intervals cover the truth; predicted {expected:.1f} ± "
          f"{sd:.1f} (95 % band {expected - 1.96 * sd:.1f}–{expected + 1.96 * sd:.1f})")
    for r, ok in zip(t[~strict].itertuples(), agree[~strict]):
        print(f"  {'boundary, inside its range' if ok else 'disagree'}: {r.design} seed {r.seed} {r.parameter}: predicted "
              f"{_word(r.predicted_verdict)} (c {r.predicted_contraction:.2f}, one cohort {r.contraction_q05:.2f}–"
              f"{r.contraction_q95:.2f}), NUTS c {r.realised_contraction:.2f} ± {r.contraction_mcse:.2f}")
    fig, ax = plt.subplots(figsize=(4.2, 4))
    for verdict_, sub in agg.groupby("predicted_verdict"):
        ax.loglog(sub.realised_sd_log, sub.predicted_sd_log, "o", label=verdict_)
    lim = [0.01, 4]
    ax.plot(lim, lim, "k-", lw=0.8), ax.fill_between(lim, [0.75 * v for v in lim], [1.25 * v for v in lim], color="0.85")
    ax.set_xlabel("realised posterior sd (log), NUTS"), ax.set_ylabel("predicted (jc.design)"), ax.legend(fontsize=7)
    fig.tight_layout(), fig.savefig(figure, dpi=110), plt.close(fig)
    return agg


def contraction_figure(table: pd.DataFrame, path):
    params = list(dict.fromkeys(zip(table.group, table.parameter)))
    fig, axes = plt.subplots(1, len(params), figsize=(2.3 * len(params), 2.6), squeeze=False, sharey=True)
    for ax, (g, p) in zip(axes[0], params):
        sub = table[(table.group == g) & (table.parameter == p)].pivot(index="n_per_group", columns="k_T_pN_per_um", values="contraction")
        mesh = ax.pcolormesh(sub.columns, sub.index, sub.values, vmin=0, vmax=1, cmap="viridis", shading="nearest")
        ax.contour(sub.columns, sub.index, sub.values, levels=[0.1, 0.9], colors=["w", "r"], linewidths=1)
        ax.set_xscale("log"), ax.set_yscale("log"), ax.set_title(f"{p}\n({g})", fontsize=7), ax.set_xlabel("k_T (pN/µm)", fontsize=7)
    axes[0][0].set_ylabel("cilia per group")
    fig.colorbar(mesh, ax=axes[0].tolist(), shrink=0.8, label="contraction")
    fig.savefig(path, dpi=110), plt.close(fig)


SEQUENTIAL = D.Design(groups={"untreated": {"theta_bb_um4_per_pN": 5.89e-6, "G_over_Ez": 4.28e-6},
                               "taxol": {"theta_bb_um4_per_pN": 1.88e-5, "G_over_Ez": 4.04e-7}}, n_per_group=5, k_T_pN_per_um=2.0)
"""The campaign of `sequential`: the paper's untreated and Taxol groups on a soft trap, a pilot of 5 cilia per group."""


def sequential(campaigns: int, goal_sd_log: float, pilot: int):
    """Cilia after the pilot to reach `goal_sd_log` on Taxol's G/E_z: `next_measurement`'s rule against `Design()`'s
    uniform plan, over simulated campaigns (Laplace posterior updates, `design.sequential.campaign`)."""
    from jaxcilia.inference.design.sequential import campaign

    rows = []
    for seed in range(campaigns):
        t0 = time.perf_counter()
        r = campaign(SEQUENTIAL, [("taxol", "G_over_Ez")], goal_sd_log, pilot, np.random.default_rng(seed))
        rows.append(dict(seed=seed, **r, ratio=r["uniform"] / r["sequential"]))
        print(f"  campaign {seed}: sequential {r['sequential']}, uniform {r['uniform']} cilia "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
    t = pd.DataFrame(rows)
    t.to_csv(OUT / "design_sequential.csv", index=False)
    print(f"target sd(log G/E_z, taxol) ≤ {goal_sd_log:g} after a pilot of {pilot}/group: sequential needs "
          f"{t.sequential.mean():.0f} ± {t.sequential.std():.0f} cilia, uniform {t.uniform.mean():.0f} ± {t.uniform.std():.0f}; "
          f"ratio uniform/sequential {t.uniform.sum() / t.sequential.sum():.2f} (per campaign {t.ratio.min():.2f}–{t.ratio.max():.2f}, "
          f"{campaigns} campaigns)")
    return t


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    v = sub.add_parser("validate", help="the boundary set against converged NUTS fits")
    v.add_argument("--cohorts", type=int, default=2)
    v.add_argument("--chains", type=int, default=4)
    v.add_argument("--warmup", type=int, default=2000)
    v.add_argument("--samples", type=int, default=1000)
    v.add_argument("--designs", type=int, nargs="*", help="indices into DESIGNS (default: all)")
    v.add_argument("--retry-warmup", type=int, default=0, help="refit a cohort that fails the gates with this warmup")
    v.add_argument("--seeds", type=int, nargs="*", help="these cohorts only (default: range(--cohorts))")
    v.add_argument("--dense-mass", action="store_true",
                   help="NUTS adapts a dense mass matrix (the fits and any retry of this process)")
    v.add_argument("--table", type=pathlib.Path, help="report a saved validation CSV instead of fitting")
    v.add_argument("--drawn", action="store_true", help="also compare the predictions of design.drawn_design")
    v.add_argument("--cohorts-grid", action="store_true",
                   help="instead: the grid posterior of the very cohorts fitted (--seeds), beside each fit")
    c = sub.add_parser("calibrate", help="the MSD∞ error model on exact OU traces")
    c.add_argument("--axes", type=int, default=200)
    sub.add_parser("map", help="contraction map, detection limits, recommended design")
    q = sub.add_parser("sequential", help="next_measurement's campaigns against the uniform design")
    q.add_argument("--campaigns", type=int, default=10)
    q.add_argument("--goal-sd-log", type=float, default=0.3)
    q.add_argument("--pilot", type=int, default=5)
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    if args.command == "calibrate":
        calibrate(args.axes)
    elif args.command == "map":
        t0 = time.perf_counter()
        table = D.contraction_map(D.Design())
        print(f"contraction map: {table.k_T_pN_per_um.nunique()} × {table.n_per_group.nunique()} designs in {time.perf_counter() - t0:.1f} s")
        contraction_figure(table, OUT / "design_contraction_map.png")
        limits = D.detection_limits(D.Design())
        limits.to_csv(OUT / "design_limits.csv", index=False)
        print(limits.to_string(float_format=lambda x: f"{x:.3g}"))
        best, tried = D.recommend(D.Design(), budget_s=3 * 25 * 330.0)
        print(tried.to_string(float_format=lambda x: f"{x:.3g}"))
        print(f"recommended: {best.n_per_group}/group, k_T {best.k_T_pN_per_um:.3g} pN/µm, lengths {best.length_um[0]:.3g}–"
              f"{best.length_um[1]:.3g} µm, {best.duration_s:.3g} s each")
    elif args.command == "sequential":
        sequential(args.campaigns, args.goal_sd_log, args.pilot)
    elif args.command == "validate":
        if args.table is not None:
            report_validation(pd.read_csv(args.table))
            return
        names = [list(DESIGNS)[i] for i in args.designs] if args.designs else list(DESIGNS)
        if args.cohorts_grid:
            cohorts(names, args.seeds or list(range(args.cohorts)),
                    _sampler_key(args.chains, args.warmup, args.samples, args.dense_mass))
            return
        ModelKey.dense_mass = args.dense_mass  # a class attribute the compiled kernels read: set once, before any fit
        t, u = validate(names, args.cohorts, args.warmup, args.samples, args.chains, args.retry_warmup,
                        args.dense_mass, args.dense_mass, args.seeds, args.drawn)
        if not t.empty:
            print("== predicted by `design` (cohorts at the quadrature nodes)")
            report_validation(t)
        if u is not None and not u.empty:
            print("\n== predicted by `drawn_design` (cohorts drawn with their lengths)")
            report_validation(u, OUT / "design_validation_drawn.png")


if __name__ == "__main__":
    main()
