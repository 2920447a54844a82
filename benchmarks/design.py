"""Study design (issue 20): the MSD∞ error model, and the design approximation against real NUTS fits.

1. `--calibrate`: exact OU traces (τ = 4 dt) of several durations T are analysed with
   `analysis.fit_axis`; the relative scatter of the MSD∞ estimates is fitted by a·√(τ/T)
   (and by a free power law, to show the exponent is ½). Prints a, writes
   out/design_error_model.png. `design.MSD_REL_SE_PREFACTOR` holds the result.
2. Validation (default): at a few designs, cohorts are simulated (`design.simulate`) and
   fitted with `jaxcilia.fit` (msd_error="se"); per parameter the predicted posterior sd
   (`jc.design`) is compared with the realised one (the mean over cohorts), the verdicts
   with the realised contractions, and the predicted 90 % coverage with the realised one.
   Writes out/design_validation.csv and out/design_validation.png.
3. `--map`: contraction against k_T × cilia per group at the paper's values, detection limits
   and the recommended design under a budget; out/design_contraction_map.png, out/design_limits.csv.

Usage: python benchmarks/design.py [--cohorts 3] [--chains 2] [--warmup 300] [--samples 300] [--calibrate] [--map]
"""

import argparse
import math
import pathlib
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

import jaxcilia as jc  # noqa: E402
from jaxcilia import units  # noqa: E402
from jaxcilia.analysis import FitOptions, fit_axis  # noqa: E402
from jaxcilia.inference import design as D  # noqa: E402
from jaxcilia.inference.diagnostics import IDENTIFIED_WORDS, verdict  # noqa: E402

OUT = pathlib.Path(__file__).resolve().parent / "out"
DESIGNS = {
    "paper (k_T 15.5, 25/group)": D.Design(),
    "soft trap (k_T 2, 25/group)": D.Design(k_T_pN_per_um=2.0),
    "soft trap, 10/group": D.Design(k_T_pN_per_um=2.0, n_per_group=10),
}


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


def validate(cohorts: int, warmup: int, samples: int, chains: int) -> pd.DataFrame:
    rows = []
    for name, d in DESIGNS.items():
        pred = D.design(d).set_index(["group", "parameter"])
        for seed in range(cohorts):
            df = D.simulate(d, np.random.default_rng(seed + 100))
            f = jc.fit(df, chains=chains, warmup=warmup, samples=samples, compare=False, progress_bar=False, seed=seed, msd_error="se")
            s = f.summary().set_index(["group", "parameter"])
            for r in f.contraction().itertuples():
                p = pred.loc[(r.group, r.parameter)]
                q = s.loc[(r.group, r.parameter)]
                rows.append(dict(design=name, seed=seed, group=r.group, parameter=r.parameter, predicted_sd_log=p.posterior_sd_log,
                                 laplace_sd_log=p.laplace_sd_log, realised_sd_log=r.posterior_sd_log, predicted_contraction=p.contraction,
                                 realised_contraction=r.contraction, predicted_verdict=p.verdict, realised_verdict=r.verdict,
                                 predicted_coverage=p.coverage_90, covered=bool(q.q05 <= p.truth <= q.q95), converged=f.converged))
            print(f"  {name} cohort {seed}: {time.strftime('%H:%M:%S')}", flush=True)
    return pd.DataFrame(rows)


def report_validation(t: pd.DataFrame):
    g = t.groupby(["design", "group", "parameter"], sort=False)
    agg = g.agg(predicted_sd_log=("predicted_sd_log", "first"), laplace_sd_log=("laplace_sd_log", "first"),
                realised_sd_log=("realised_sd_log", "mean"), predicted_verdict=("predicted_verdict", "first"),
                realised_contraction=("realised_contraction", "mean"), predicted_coverage=("predicted_coverage", "first"),
                realised_coverage=("covered", "mean"))
    agg["sd_ratio"] = agg.predicted_sd_log / agg.realised_sd_log
    print(agg.to_string(float_format=lambda x: f"{x:.3g}"))
    ident = agg[agg.predicted_verdict == IDENTIFIED_WORDS]
    within = float(np.mean(np.abs(ident.sd_ratio - 1) <= 0.25)) if len(ident) else float("nan")
    agree = float(np.mean(t.predicted_verdict.str.split(":").str[0] == t.realised_contraction.map(verdict).str.split(":").str[0]))
    print(f"\nidentified parameters with predicted sd within 25 % of realised: {within:.2f} of {len(ident)}"
          f"\nverdicts agreeing with the realised contraction: {agree:.2f} of {len(t)} fits×parameters"
          f"\nrealised 90 % coverage {t.covered.mean():.2f}, predicted {t.predicted_coverage.mean():.2f}"
          f"\nconverged fits: {t.groupby(['design', 'seed']).converged.first().mean():.2f}")
    fig, ax = plt.subplots(figsize=(4.2, 4))
    for verdict_, sub in agg.groupby("predicted_verdict"):
        ax.loglog(sub.realised_sd_log, sub.predicted_sd_log, "o", label=verdict_.split(":")[0])
    lim = [0.01, 4]
    ax.plot(lim, lim, "k-", lw=0.8), ax.fill_between(lim, [0.75 * v for v in lim], [1.25 * v for v in lim], color="0.85")
    ax.set_xlabel("realised posterior sd (log), NUTS"), ax.set_ylabel("predicted (jc.design)"), ax.legend(fontsize=7)
    fig.tight_layout(), fig.savefig(OUT / "design_validation.png", dpi=110), plt.close(fig)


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


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cohorts", type=int, default=3)
    ap.add_argument("--chains", type=int, default=2)
    ap.add_argument("--warmup", type=int, default=300)
    ap.add_argument("--samples", type=int, default=300)
    ap.add_argument("--calibrate", action="store_true")
    ap.add_argument("--calibrate-axes", type=int, default=200)
    ap.add_argument("--map", action="store_true")
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    if args.calibrate:
        calibrate(args.calibrate_axes)
    if args.map:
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
    if args.cohorts:
        t = validate(args.cohorts, args.warmup, args.samples, args.chains)
        t.to_csv(OUT / "design_validation.csv", index=False)
        report_validation(t)


if __name__ == "__main__":
    main()
