"""Calibration of the population posterior (issue 5 item 7): parameter recovery and SBC.

1. Recovery: cohorts simulated at the paper's values (docs/science.md §6; 3 groups × 25 cilia,
   L ~ U(2, 10) µm, σ_L = 0.3 µm, 10 % MSD∞ error) are fitted with `jaxcilia.fit`; we count
   how often each central 90 % interval covers the truth, per parameter.
2. Simulation-based calibration (Talts et al. 2018): N prior draws of every parameter of the
   `shell-bb` model, data simulated from the model itself, the posterior sampled by NUTS, and
   the rank of the truth among L thinned posterior draws recorded. A calibrated sampler gives
   uniform ranks: we report χ² p-values of 10-bin rank histograms. To fit hundreds of
   posteriors on 2 CPU cores the SBC loop runs numpyro's NUTS kernel (`numpyro.infer.hmc`)
   on the model's potential, jit-compiled once and vmapped over the draws.

Figures go to benchmarks/out/. Usage:
    python benchmarks/calibration.py [--sbc-draws 100] [--cohorts 10] [--quick]
    python benchmarks/calibration.py --sbc-draws 0 --cohorts 10 --first-seed 10 --append  # another batch
"""

import argparse
import functools
import pathlib
import time

import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from numpyro.infer import Predictive  # noqa: E402
from numpyro.infer.hmc import hmc  # noqa: E402
from numpyro.infer.util import initialize_model  # noqa: E402
from scipy import stats  # noqa: E402

import jaxcilia as jc  # noqa: E402, F401
from jaxcilia import sharding  # noqa: E402
from jaxcilia.inference import fit  # noqa: E402
from jaxcilia.inference.diagnostics import verdict  # noqa: E402
from jaxcilia.inference.model import ModelSettings, cohort_model  # noqa: E402
from jaxcilia.inference.synthetic import PAPER_K_T_PN_PER_UM, PAPER_VALUES, simulate_cohort  # noqa: E402
from jaxcilia.params import Cilium  # noqa: E402

OUT = pathlib.Path(__file__).resolve().parent / "out"
TRUTH = {("all", "k_T_pN_per_um"): PAPER_K_T_PN_PER_UM,
         **{(g, p): v for g, d in PAPER_VALUES.items() for p, v in d.items()}}


def recovery(seeds, warmup: int, samples: int, *, n_per_group: int = 25, msd_sigma_log: float = 0.1) -> pd.DataFrame:
    """One row per (cohort, parameter): the truth, the posterior's 5/50/95 % and mean, and the fit's gates.

    In a multi-process run (`jaxcilia.sharding.join`) the cohorts are split over the processes,
    each fitting its own alone (`sharding.process_local`), and the rows are gathered."""
    seeds = list(seeds)

    def one(i):
        seed = seeds[i]
        df = simulate_cohort(np.random.default_rng(1000 + seed), n_per_group=n_per_group, msd_sigma_log=msd_sigma_log)
        with sharding.process_local():
            f = fit(df, warmup=warmup, samples=samples, compare=False, progress_bar=False, seed=seed,
                    msd_error=msd_sigma_log)
        s = f.summary().set_index(["group", "parameter"])
        divergences = int(f.idata.sample_stats["diverging"].values.sum())
        contraction = f.contraction().set_index(["group", "parameter"]).contraction
        print(f"  cohort {seed}: {time.strftime('%H:%M:%S')}", flush=True)
        return [dict(seed=seed, group=g, parameter=p, truth=v, mean=s.loc[(g, p)]["mean"], q05=s.loc[(g, p)]["q05"],
                     q50=s.loc[(g, p)]["q50"], q95=s.loc[(g, p)]["q95"], contraction=contraction[(g, p)],
                     converged=f.converged, divergences=divergences) for (g, p), v in TRUTH.items()]

    rows = []
    for outcome in sharding.map_objects(one, len(seeds)):
        if isinstance(outcome, Exception):
            raise outcome
        rows += outcome
    return pd.DataFrame(rows)


def report_recovery(table: pd.DataFrame):
    """Coverage of the central 90 % intervals and the bias of the posterior median, per parameter."""
    n = table["seed"].nunique()
    table = table.assign(covered=(table.q05 <= table.truth) & (table.truth <= table.q95),
                         log_ratio=np.log(table.q50 / table.truth), log_width=np.log10(table.q95 / table.q05))
    print(f"\nRecovery: {n} cohorts at the paper's values ({int(table.groupby('seed').converged.first().sum())} passed "
          f"every gate), 90 % interval coverage (binomial se ≈ {np.sqrt(0.09 / n):.2f})")
    for (g, p), t in table.groupby(["group", "parameter"], sort=False):
        ok = t[t.converged]
        print(f"  {g:>14s} {p:<22s} coverage {t.covered.mean():.2f} (converged fits {ok.covered.mean():.2f})   "
              f"median/truth {np.exp(t.log_ratio.mean()):.3f} (± {t.log_ratio.std(ddof=1) / np.sqrt(n):.3f} in log)   "
              f"width {t.log_width.mean():.2f} decades   contraction {t.contraction.mean():.2f}")
    verdicts = table.contraction.map(verdict).str.split(":").str[0]
    print("  by the fit's own identification verdict, over every (cohort, parameter):")
    for v, t in table.groupby(verdicts):
        print(f"    {v:<18s} coverage {t.covered.mean():.3f} of {len(t)}")
    return table


def _sbc_model(n_per_group: int):
    groups = 2
    index = jnp.asarray(np.repeat(np.arange(groups), n_per_group))
    model = functools.partial(cohort_model, settings=ModelSettings(), base=Cilium(), n_groups=groups)
    return model, index


def sbc(n_draws: int, warmup: int, samples: int, thin: int, n_per_group: int, seed: int = 0):
    """Ranks (n_draws, n_params) of the true values among the thinned posterior draws.

    Each prior draw simulates the whole data set — measured lengths and MSD∞ — from the model.
    """
    model, index = _sbc_model(n_per_group)
    k_prior, k_init, k_run = jax.random.split(jax.random.PRNGKey(seed), 3)
    truth = Predictive(model, num_samples=n_draws)(k_prior, None, index)
    names = ["z_k_T_pN_per_um", "z_G_over_Ez", "z_theta_bb_um4_per_pN"]
    lengths = truth["length_obs_um"]
    with jax.numpy_dtype_promotion("standard"):
        info = initialize_model(k_init, model, model_args=(lengths[0], index),
                                model_kwargs={"msd_obs_um2": truth["msd_inf_um2"][0]}, dynamic_args=True)
        init_kernel, sample_kernel = hmc(potential_fn_gen=info.potential_fn, algo="NUTS")

        def one(key, msd, length):
            kw, args = {"msd_obs_um2": msd}, (length, index)
            k1, k2 = jax.random.split(key)
            z0 = {**info.param_info.z, "log_length_true_um": jnp.log(jnp.maximum(length, 0.1))}  # start at the data
            state = init_kernel(z0, num_warmup=warmup, target_accept_prob=0.95,
                                model_args=args, model_kwargs=kw, rng_key=k1)

            def step(s, _):
                s = sample_kernel(s, model_args=args, model_kwargs=kw)
                return s, (s.z, s.diverging)

            state, _ = jax.lax.scan(step, state, None, length=warmup)
            _, (z, div) = jax.lax.scan(step, state, None, length=samples)
            return {n: z[n][::thin] for n in names}, div.sum()

        t = time.perf_counter()
        keys, run = jax.random.split(k_run, n_draws), jax.jit(jax.vmap(one))
        # the draws are split over the processes of a multi-process run and gathered
        draws, divergences = sharding.map_processes(
            lambda i: run(keys[i], truth["msd_inf_um2"][i], lengths[i]), n_draws)
        jax.block_until_ready(draws)
    print(f"\nSBC: {n_draws} prior draws, {samples} draws/fit thinned by {thin}, "
          f"{time.perf_counter() - t:.0f} s, {int(divergences.sum())} divergences in total, "
          f"{int((divergences > 0).sum())} fits with any")
    ranks, labels = [], []
    for n in names:
        true = np.asarray(truth[n]).reshape(n_draws, -1)
        post = np.asarray(draws[n]).reshape(n_draws, samples // thin + (samples % thin > 0), -1)
        ranks.append((post < true[:, None, :]).sum(axis=1))
        labels += [f"{n[2:]}[{j}]" if true.shape[1] > 1 else n[2:] for j in range(true.shape[1])]
    return np.concatenate(ranks, axis=1), labels, post.shape[1]


def plot_sbc(ranks, labels, n_post, path, bins=10):
    fig, axes = plt.subplots(1, len(labels), figsize=(2.6 * len(labels), 2.4), squeeze=False)
    expected = ranks.shape[0] / bins
    band = stats.binom.ppf([0.005, 0.995], ranks.shape[0], 1 / bins)
    print("  rank-histogram χ² p-values (10 bins):")
    for ax, r, lab in zip(axes[0], ranks.T, labels):
        counts, edges, _ = ax.hist(r, bins=np.linspace(0, n_post + 1, bins + 1), color="tab:blue", alpha=0.7)
        ax.axhspan(*band, color="0.8", zorder=0)
        ax.axhline(expected, color="k", lw=0.8)
        p = stats.chisquare(counts).pvalue
        ax.set_title(f"{lab}\np = {p:.2f}", fontsize=8)
        ax.set_yticks([])
        print(f"    {lab:<26s} p = {p:.3f}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sbc-draws", type=int, default=100)
    ap.add_argument("--cohorts", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0, help="seed of the first recovery cohort")
    ap.add_argument("--n-per-group", type=int, default=25, help="cilia per group in the recovery cohorts")
    ap.add_argument("--msd-sigma-log", type=float, default=0.1, help="MSD∞ error of the recovery cohorts (and the fit)")
    ap.add_argument("--tag", default="paper", help="recovery results go to out/recovery_<tag>.csv")
    ap.add_argument("--append", action="store_true", help="add to (or, for seeds run again, replace rows of) out/recovery_<tag>.csv")
    ap.add_argument("--quick", action="store_true", help="fewer NUTS iterations (say so when quoting results)")
    args = ap.parse_args()
    sharding.join()  # a multi-process run, where the environment describes one (README, Scale-out)
    OUT.mkdir(exist_ok=True)
    warm, samp = (200, 200) if args.quick else (500, 500)
    if args.sbc_draws:
        ranks, labels, n_post = sbc(args.sbc_draws, warmup=warm, samples=2 * samp, thin=4, n_per_group=10)
        if sharding.is_writer():  # only process 0 of a multi-process run writes
            plot_sbc(ranks, labels, n_post, OUT / "calibration_sbc_ranks.png")
    if args.cohorts:
        path = OUT / f"recovery_{args.tag}.csv"
        seeds = range(args.first_seed, args.first_seed + args.cohorts)
        t = time.perf_counter()
        table = recovery(seeds, warm, samp, n_per_group=args.n_per_group, msd_sigma_log=args.msd_sigma_log)
        print(f"recovery: {args.cohorts} cohorts in {time.perf_counter() - t:.1f} s on {sharding.process_count()} "
              f"process(es)", flush=True)
        if not sharding.is_writer():
            return
        if args.append and path.exists():
            table = pd.concat([pd.read_csv(path), table], ignore_index=True).drop_duplicates(["seed", "group", "parameter"], keep="last")
        table.to_csv(path, index=False)
        table = report_recovery(table)
        fig, ax = plt.subplots(figsize=(6, 2.8))
        cov = table.groupby(["group", "parameter"], sort=False).covered.mean()
        ax.bar(range(len(cov)), cov.values, color="tab:blue")
        ax.axhline(0.9, color="k", lw=0.8)
        ax.set_xticks(range(len(cov)), [f"{g}\n{p}" for g, p in cov.index], fontsize=6, rotation=45, ha="right")
        ax.set_ylabel("90 % interval coverage")
        fig.tight_layout()
        fig.savefig(OUT / f"calibration_recovery_{args.tag}.png", dpi=110)
        plt.close(fig)
    print(f"\nfigures in {OUT}")


if __name__ == "__main__":
    main()
