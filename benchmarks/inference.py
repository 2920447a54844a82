"""Wall time of the bundled-cohort fit, cold and with a warm compilation cache, and min-ESS/s
against PyMC on the same model and data (issue 5 item 8; targets ≤ 60 s cold, ≤ 15 s warm on
2 cores, ≥ 2× PyMC). Each timing runs in a fresh Python process; the cold run gets an empty
persistent compilation cache, the warm run reuses it. Both run twice: on JAX's default single
CPU device (what `jc.fit` gets in a plain Python session) and on one host device per core
(what the `jaxcilia` command sets up; the chains then run side by side). PyMC runs on as many
processes as jaxcilia has devices, so each ratio compares the same cores. PyMC is skipped
with a message when it is not installed (`make bench` installs it).

The PyMC model is written here independently of jaxcilia's numpyro model — the shell-bb
forward model (eqs 5, 6, 7, 30) in PyTensor, the same priors (`PRIORS`), non-centred
parametrisation, errors-in-variables length and log-normal MSD∞ error — and before timing we
check that its log density equals numpyro's potential at random points (an independent
implementation of the whole posterior). jaxcilia's fit is given that likelihood (`likelihood=
"fraction", msd_error=0.1`: fit's default, se+extra, is another model) and min-ESS/s is, for
both, the smallest rank-normalised bulk ESS of k_T, G/E_z and θ_bb per second (`min_bulk_ess`).
Both samplers run NUTS, 4 chains × warmup + samples, target_accept 0.99, once per seed (`--seeds`, default 5:
one seed's ESS is one draw of a random quantity — over seeds 0–5 jaxcilia's min bulk ESS ranged
from 1544 to 2248 — so the ratio compared is that of the medians over the seeds of each sampler's
min-ESS/s, with every seed's figures printed; the two samplers alternate, seed by seed, so that a
drift in the machine's speed hits both alike). PyMC's time is `pm.sample` alone after its
compilation; jaxcilia's is given twice: its NUTS run alone (like for like, though its trace and
compilation-cache load are included) and the whole `fit` (least squares, NUTS, predictive draws,
the LOO integral), each seed's in its own fresh process with a warm compilation cache. A second
`fit` of the same seed in that process compiles nothing and repeats the same draws; its time is
reported too.

`report` (issue 31 item 5; target < 15 s each on the demo fit): the wall time, in fresh
processes with a warm compilation cache, of `jaxcilia report DIR` and of `jaxcilia.report.load(DIR)`
(imports included) on the demo's folder (`jaxcilia demo`, made first unless `--folder` names a fit
folder), against their peer measured in the same run: the same folder with posterior.nc's `saved`
record removed (a fit saved before it: the checks, design advice, summary and stiffness are then
computed again, as every re-render did before).

Usage: python benchmarks/inference.py fit [--warmup 1000] [--samples 1000] [--seeds 5] [--cores-only]
       python benchmarks/inference.py report [--folder DIR] [--repeats 3]
"""

import argparse
import functools
import json
import math
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

from jaxcilia.__main__ import host_cores

ROOT = pathlib.Path(__file__).resolve().parent.parent
COHORT = ROOT / "data" / "synthetic_cohort.csv"

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import jax
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", sys.argv[1])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
from jaxcilia.inference import fit, posterior
nuts_s = []
def timed_nuts(*args, **kwargs):  # the NUTS run alone (its trace and cache load included)
    start = time.perf_counter()
    out = jax.block_until_ready(run_nuts(*args, **kwargs))
    nuts_s.append(time.perf_counter() - start)
    return out
run_nuts, posterior.run_nuts = posterior.run_nuts, timed_nuts
t1 = time.perf_counter()
same = dict(likelihood="fraction", msd_error=0.1, compare=False, progress_bar=False, seed=int(sys.argv[6]))  # PyMC's likelihood
f = fit(sys.argv[2], warmup=int(sys.argv[3]), samples=int(sys.argv[4]), **same)
t2 = time.perf_counter()
again = fit(sys.argv[2], warmup=int(sys.argv[3]), samples=int(sys.argv[4]), **same)  # the same draws, nothing compiled
t3 = time.perf_counter()
sys.path.insert(0, sys.argv[5])
from inference import min_bulk_ess
print(json.dumps({"import_s": t1 - t0, "fit_s": t2 - t1, "min_ess_bulk": min_bulk_ess(f.idata.posterior),
                  "converged": f.converged, "divergences": int(f.idata.sample_stats["diverging"].values.sum()),
                  "refit_s": t3 - t2, "nuts_s": nuts_s[0], "refit_nuts_s": nuts_s[1]}))
"""


ESS_VARIABLES = ("k_T_pN_per_um", "G_over_Ez", "theta_bb_um4_per_pN")
"""The model's physical parameters; min-ESS/s is the smallest bulk ESS among them (every group), per second."""


def min_bulk_ess(posterior) -> float:
    """The smallest bulk ESS (`arviz.ess`, rank-normalised) of `ESS_VARIABLES`: one definition for both samplers."""
    import arviz as az

    ess = az.ess(posterior[list(ESS_VARIABLES)], method="bulk")
    return float(min(ess[v].values.min() for v in ESS_VARIABLES))


def run_child(cache: str, warmup: int, samples: int, devices: int, seed: int = 0) -> dict:
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}")
    out = subprocess.run([sys.executable, "-c", CHILD, cache, str(COHORT), str(warmup), str(samples),
                          str(pathlib.Path(__file__).parent), str(seed)],
                         capture_output=True, text=True, check=True, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _spread(values, fmt: str = ".1f") -> str:
    """'median (min–max)' of `values`."""
    return f"{statistics.median(values):{fmt}} ({min(values):{fmt}}–{max(values):{fmt}})"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    f = sub.add_parser("fit", help="the bundled cohort's fit against PyMC")
    f.add_argument("--warmup", type=int, default=1000)
    f.add_argument("--samples", type=int, default=1000)
    f.add_argument("--cores-only", action="store_true",
                   help="time only one device per core (the jaxcilia command's default), not also one device")
    f.add_argument("--seeds", type=int, default=5,
                   help="seeds 0..N-1 for each sampler (jaxcilia: one fresh warm-cache process each); medians compared")
    r = sub.add_parser("report", help="`jaxcilia report` and `report.load` of a saved fit")
    r.add_argument("--folder", type=pathlib.Path, default=None, help="a fit folder (default: make the demo's)")
    r.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    (bench_fit if args.command == "fit" else bench_report)(args)


def bench_fit(args):
    cores, seeds = host_cores(), range(max(args.seeds, 1))
    print(f"bundled cohort ({COHORT.name}, 75 cilia, shell-bb, 4 chains × {args.warmup}+{args.samples}), "
          f"{cores} cores, seeds 0–{seeds[-1]}:")
    print(f"  load average at the start: {os.getloadavg()[0]:.2f}")
    try:
        import pymc  # noqa: F401
    except ImportError:
        pymc = None
        print("  PyMC: not installed — skipped (`make bench` or pip install pymc to compare min-ESS/s)")
    if pymc is not None:
        peer, info = pymc_setup()
        print(f"  PyMC {info['version']}: log density equals numpyro's to {info['logp_max_rel_err']:.1e} (relative) at "
              f"{info['logp_points']} random points, up to a constant {info['logp_offset']:.1e}; compile "
              f"{info['compile_s']:.1f} s")
    for devices in [cores] if args.cores_only else sorted({1, cores}):
        ours, theirs = [], []
        with tempfile.TemporaryDirectory() as cache:
            cold = run_child(cache, args.warmup, args.samples, devices)
            for seed in seeds:  # interleaved, so that the machine's drift hits both samplers alike
                ours.append(run_child(cache, args.warmup, args.samples, devices, seed))
                if pymc is not None:
                    theirs.append(pymc_sample(peer, args.warmup, args.samples, devices, seed))
        default = " (the jaxcilia command's default)" if devices == cores else ""
        print(f"  {devices} JAX device{'s' if devices > 1 else ''}{default}, PyMC on {devices} "
              f"process{'es' if devices > 1 else ''} (its compilation excluded):")
        print(f"    jaxcilia cold cache (seed 0): fit {cold['fit_s']:.1f} s (target ≤ 60 s; import {cold['import_s']:.1f} s)")
        for seed, r in zip(seeds, ours):
            print(f"    seed {seed}: jaxcilia, fresh process, warm cache: fit {r['fit_s']:.1f} s (NUTS {r['nuts_s']:.1f} s), "
                  f"min bulk ESS {r['min_ess_bulk']:.0f}, {r['min_ess_bulk'] / r['fit_s']:.0f} min-ESS/s, "
                  f"divergences {r['divergences']}, converged={r['converged']}; refit {r['refit_s']:.1f} s")
            if theirs:
                p = theirs[seed]
                print(f"            PyMC pm.sample {p['sample_s']:.1f} s, min bulk ESS {p['min_ess_bulk']:.0f}, "
                      f"{p['min_ess_bulk'] / p['sample_s']:.0f} min-ESS/s, divergences {p['divergences']}")
        print(f"    jaxcilia median (range): warm fit {_spread([r['fit_s'] for r in ours])} s (target ≤ 15 s), "
              f"min bulk ESS {_spread([r['min_ess_bulk'] for r in ours], '.0f')}, whole-fit min-ESS/s "
              f"{_spread([r['min_ess_bulk'] / r['fit_s'] for r in ours], '.0f')}")
        if theirs:
            rate = lambda runs, time_s: statistics.median(p["min_ess_bulk"] / p[time_s] for p in runs)  # noqa: E731
            base = rate(theirs, "sample_s")
            print(f"    PyMC median (range): min bulk ESS {_spread([p['min_ess_bulk'] for p in theirs], '.0f')}, "
                  f"min-ESS/s {_spread([p['min_ess_bulk'] / p['sample_s'] for p in theirs], '.0f')}")
            print(f"    ratio of the medians' min-ESS/s to PyMC's (target ≥ 3 for the whole fit): NUTS run "
                  f"{rate(ours, 'nuts_s') / base:.2f}x, whole fit (with LSQ, LOO, predictive draws) "
                  f"{rate(ours, 'fit_s') / base:.2f}x; refit, whole: {rate(ours, 'refit_s') / base:.2f}x")
    print(f"  load average at the end: {os.getloadavg()[0]:.2f}")


LOAD = "import sys, time; t = time.perf_counter(); import jaxcilia.report as r; r.load(sys.argv[1]); print(time.perf_counter() - t)"


def _wall(cmd: list[str]) -> float:
    """Seconds of `cmd` in a fresh process; it must exit 0, or 3 (a fit that did not converge)."""
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=1200)
    if done.returncode not in (0, 3):
        raise SystemExit(f"{' '.join(cmd)}: exit {done.returncode}\n{done.stderr[-2000:]}")
    return time.perf_counter() - start


def _without_saved(folder: pathlib.Path, into: pathlib.Path) -> pathlib.Path:
    """A copy of the fit folder whose posterior.nc lacks the `saved` record (the peer)."""
    import shutil

    import arviz as az

    from jaxcilia.report import outputs

    shutil.copytree(folder, into)
    idata = az.from_netcdf(str(folder / "posterior.nc"), engine="h5netcdf")
    meta = json.loads(idata.posterior.attrs["jaxcilia"])
    meta.pop("saved", None)
    idata.posterior.attrs["jaxcilia"] = json.dumps(meta)
    (into / "posterior.nc").write_bytes(outputs._netcdf_bytes(idata))
    return into


def bench_report(args):
    py = sys.executable
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        folder = args.folder
        if folder is None:
            folder = tmp / "demo"
            print(f"jaxcilia demo (the fit to re-render): {_wall([py, '-m', 'jaxcilia', 'demo', '-o', str(folder)]):.1f} s")
        folders = {"saved answers": folder, "peer: recomputed (no saved record)": _without_saved(folder, tmp / "peer")}
        times = {(name, what): [] for name in folders for what in ("report", "report.load")}
        for name, f in folders.items():  # a first, untimed run of each fills the compilation cache
            _wall([py, "-m", "jaxcilia", "report", str(f), "-o", str(tmp / "warm.html"), "--force"])
        for _ in range(args.repeats):  # interleaved, so that machine load hits both alike
            for name, f in folders.items():
                times[name, "report"].append(_wall([py, "-m", "jaxcilia", "report", str(f), "-o",
                                                    str(tmp / "again.html"), "--force"]))
                times[name, "report.load"].append(_wall([py, "-c", LOAD, str(f)]))
    median = {k: statistics.median(v) for k, v in times.items()}
    print(f"report of {folder.name if args.folder else 'the demo fit'} ({args.repeats} repeats, median wall s, fresh "
          "process, warm cache, imports included; target < 15 s):")
    for what in ("report", "report.load"):
        ours, peer = median["saved answers", what], median["peer: recomputed (no saved record)", what]
        print(f"  {what:12s} {ours:6.1f} s  (peer, answers recomputed: {peer:6.1f} s; peer / ours {peer / ours:.2f})")


def pymc_model(cohort, base):
    """The shell-bb cohort model of `jaxcilia.inference.model`, written again in PyMC."""
    import pymc as pm
    import pytensor.tensor as pt

    from jaxcilia.inference.model import LENGTH_PRIORS, PRIORS

    shell, kbt = base.shell, float(base.kbt_pN_um)
    mu_z, radius = float(shell.mu_z), float(shell.radius_um)
    mu_phi = mu_z * float(shell.Ephi_over_Ez)
    p_inf = (math.pi**2 * float(shell.wall_thickness_um) * radius**3 * float(shell.E_z_pN_per_um2)
             * (1 - mu_phi**2) / (kbt * (1 - mu_z * mu_phi)))  # eq 31
    n_groups, gi = len(cohort.groups), cohort.group_index
    length_obs = cohort.length_um

    def log_normal(name, shape=None):
        prior = PRIORS[name]
        z = pm.Normal(f"z_{name}", 0.0, 1.0, shape=shape)
        return pm.Deterministic(name, pt.exp(prior.loc + prior.sigma_log * z))

    with pm.Model() as m:
        k_T = log_normal("k_T_pN_per_um")
        g_over_ez = log_normal("G_over_Ez", n_groups)
        theta = log_normal("theta_bb_um4_per_pN", n_groups)
        mu_L = pm.Normal("length_mu_log", *LENGTH_PRIORS["length_mu_log"], shape=n_groups)
        tau_L = pm.HalfNormal("length_sd_log", LENGTH_PRIORS["length_sd_log"], shape=n_groups)
        log_length = pm.Normal("log_length_true_um", mu_L[gi], tau_L[gi], shape=len(length_obs))
        length = pt.exp(log_length)
        pm.Normal("length_obs_um", length, 0.3, observed=length_obs)
        aspect = length / radius
        p = p_inf / (1 + math.pi**2 / aspect**2 * (1 / g_over_ez[gi] - 1.5 * mu_z)
                     + math.pi**4 / (2 * aspect**4 * float(shell.Ephi_over_Ez)))  # eqs 5, 30
        k_cil = 3 * shell.n_shells * p * kbt / length**3  # eq 6
        k_eff = k_cil + k_T
        msd = 2 * kbt / k_eff + k_cil**2 * theta[gi] / (k_eff * length)  # eq 7
        pm.LogNormal("msd_inf_um2", mu=pt.log(msd), sigma=0.1, observed=cohort.msd_inf_um2)
    return m


def numpyro_potential(cohort, base):
    """numpyro's potential (−log density in unconstrained space) of the same model, as a function of a point dict."""
    import jax
    from numpyro.infer.util import potential_energy

    from jaxcilia.inference import posterior
    from jaxcilia.inference.model import ModelSettings, cohort_model

    settings = ModelSettings()
    model = functools.partial(cohort_model, settings=settings, base=base, n_groups=len(cohort.groups))
    kwargs = {**posterior._model_inputs(cohort, settings), "msd_obs_um2": cohort.msd_inf_um2}
    with jax.numpy_dtype_promotion("standard"):
        return lambda point: float(potential_energy(model, (), kwargs, point))


def pymc_setup():
    """(the PyMC model of the bundled cohort, compiled and warmed up; its check against numpyro's log density)."""
    import jax.numpy as jnp
    import numpy as np
    import pymc as pm

    from jaxcilia import Cilium
    from jaxcilia.inference.cohort import MIN_PER_GROUP_FIT, read_cohort

    cohort, base = read_cohort(COHORT, "untreated", min_per_group=MIN_PER_GROUP_FIT), Cilium()
    m = pymc_model(cohort, base)
    names = ("z_k_T_pN_per_um", "z_G_over_Ez", "z_theta_bb_um4_per_pN", "length_mu_log", "log_length_true_um")
    t0 = time.perf_counter()
    logp = m.compile_logp()
    rng = np.random.default_rng(0)
    potential, errors = numpyro_potential(cohort, base), []
    for _ in range(5):
        point = {n: rng.uniform(-2, 2, size=np.shape(m.initial_point()[n])) for n in names}
        point["log_length_true_um"] = np.log(cohort.length_um) + rng.uniform(-0.05, 0.05, len(cohort.length_um))
        point["length_sd_log_log__"] = rng.uniform(-2, 0, len(cohort.groups))  # both sample τ_L on the log scale
        ours = potential({**{n: jnp.asarray(v) for n, v in point.items() if not n.endswith("_log__")},
                          "length_sd_log": jnp.asarray(point["length_sd_log_log__"])})
        errors.append((-float(logp(point)), ours))
    theirs, ours = np.array(errors).T
    offset = float(np.mean(theirs - ours))  # normalising constants may differ in the last digits
    rel = float(np.max(np.abs(theirs - ours - offset)) / np.max(np.abs(ours)))
    if rel > 1e-12:
        raise SystemExit(f"the PyMC and numpyro log densities differ (relative {rel:.1e}): not the same model")
    with m:
        pm.sample(draws=10, tune=10, chains=1, progress_bar=False, random_seed=1, compute_convergence_checks=False)
    return m, {"version": pm.__version__, "logp_max_rel_err": rel, "logp_offset": offset, "logp_points": len(errors),
               "compile_s": time.perf_counter() - t0}


def pymc_sample(m, warmup: int, samples: int, cores: int, seed: int) -> dict:
    """One timed `pm.sample` of 4 chains on `cores` processes: its seconds, min bulk ESS and divergences."""
    import pymc as pm

    with m:
        start = time.perf_counter()
        idata = pm.sample(draws=samples, tune=warmup, chains=4, cores=cores, target_accept=0.99, random_seed=seed,
                          progress_bar=False, compute_convergence_checks=False)
        seconds = time.perf_counter() - start
    return {"sample_s": seconds, "min_ess_bulk": min_bulk_ess(idata.posterior),
            "divergences": int(idata.sample_stats["diverging"].values.sum())}


if __name__ == "__main__":
    main()
