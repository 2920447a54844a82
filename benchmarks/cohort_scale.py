"""How `jaxcilia fit` grows with the cohort: time, memory and the cost of one gradient from 100 to
10,000 cilia (issue 30 item 5; target: 10,000 cilia with small sampler settings in under 3 min
on 2 cores).

Each size runs in a fresh Python process on one host device per core (as the `jaxcilia`
command sets up) with its own empty compilation cache, on a synthetic cohort of three groups
(`inference.synthetic.simulate_cohort`). The child times every stage of the fit and of writing
its folder — least squares, NUTS, predictive draws, the LOO integral, the summary, `save`
(report, figures, posterior.nc) — and the compiled gradient of the model's potential (the
median of repeated calls after a warm-up call). Peak memory is the child's maximum resident
set. The peer of every size is the smallest one: the table gives each stage's time and the
gradient's cost per cilium relative to it, so linear growth reads 1.0 and a super-linear
stage stands out.

`--cli` also times `jaxcilia fit` end to end (reading the cohort, fitting, writing the folder)
on the same cohort, in its own process with its own empty compilation cache.

The fit integrates the latent lengths out of NUTS (`--lengths integrate`) or samples them
(`--lengths sample`, `fit`'s default); the table adds the per-draw conditional length draws, the
mean leapfrog steps per iteration and whether the R̂/ESS/divergence gates pass.

Usage: python benchmarks/cohort_scale.py [--sizes 100 1000 10000] [--warmup 100] [--samples 100] [--chains 2] [--cli]
       [--lengths integrate|sample]
"""

import argparse
import json
import os
import pathlib
import resource
import subprocess
import sys
import tempfile
import time

from jaxcilia.__main__ import host_cores

ROOT = pathlib.Path(__file__).resolve().parent.parent

CHILD = r"""
import functools, json, os, resource, sys, tempfile, time
import jax
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", sys.argv[1])
import numpy as np
compiles = []
jax.monitoring.register_event_duration_secs_listener(
    lambda event, secs, **kw: compiles.append(secs) if event == "/jax/core/compile/backend_compile_duration" else None)
cpu = lambda: sum(resource.getrusage(resource.RUSAGE_SELF)[:2])
from numpyro.infer.util import potential_energy
from jaxcilia.inference import fitting, posterior, sampler, synthetic
from jaxcilia.report import save

n, warmup, samples, chains = map(int, sys.argv[2:6])
lengths = sys.argv[7]
stages, cpus = {}, {}
def timed(module, name, label):
    inner = getattr(module, name)
    @functools.wraps(inner)
    def wrapper(*args, **kwargs):
        start, used = time.perf_counter(), cpu()
        out = jax.block_until_ready(inner(*args, **kwargs))
        stages[label] = stages.get(label, 0.0) + time.perf_counter() - start
        cpus[label] = cpus.get(label, 0.0) + cpu() - used
        return out
    setattr(module, name, wrapper)
for module, name, label in ((fitting.lsq, "paper_protocol", "least squares"), (posterior, "run_nuts", "NUTS"),
                            (posterior, "prior_predictive", "predictive"), (posterior, "posterior_predictive", "predictive"),
                            (posterior, "integrated_log_likelihood", "LOO integral"),
                            (posterior, "conditional_lengths", "length draws")):
    timed(module, name, label)
groups = len(synthetic.PAPER_VALUES)
cohort = synthetic.simulate_cohort(np.random.default_rng(0), n_per_group=-(-n // groups))[:n]
cohort["cilium_id"] = [f"c{i:05d}" for i in range(len(cohort))]
cohort.to_csv(sys.argv[6], index=False)  # for the `jaxcilia fit` run of `--cli`
def stage(label, fn):
    start, used, before = time.perf_counter(), cpu(), len(compiles)
    out = fn()
    stages[label], cpus[label] = time.perf_counter() - start, cpu() - used
    counts[label] = (len(compiles) - before, sum(compiles[before:]))
    return out
counts = {}
out = tempfile.mkdtemp() + "/out"
fit = stage("fit", lambda: fitting.fit(cohort, chains=chains, warmup=warmup, samples=samples, compare=False,
                                        progress_bar=False, lengths=lengths))
stage("summary", fit.summary)
stage("save (report)", lambda: save(fit, out))

key = sampler.ModelKey(fit.settings, len(fit.cohort.groups), len(fit.cohort.sessions))
data = {**posterior._model_inputs(fit.cohort, fit.settings), "base": fit.cohort.physics(fit.base),
        "msd_obs_um2": jax.numpy.asarray(fit.cohort.msd_inf_um2)}
with jax.numpy_dtype_promotion("standard"):
    z = jax.tree.map(lambda v: v[0], sampler.initial_points(jax.random.PRNGKey(0), data, key=key, chains=1))
    grad = jax.jit(jax.grad(lambda z, data: potential_energy(sampler.bound_model(key), (), data, z)))
    jax.block_until_ready(grad(z, data))
    times = []
    for _ in range(30):
        start = time.perf_counter()
        jax.block_until_ready(grad(z, data))
        times.append(time.perf_counter() - start)
stages["gradient"] = float(np.median(times))
print(json.dumps({"n": len(cohort), "stages": stages, "cpu": cpus, "compiles": counts,
                  "leapfrog": float(fit.idata.sample_stats["n_steps"].mean()), "converged": bool(fit.converged),
                  "failed": [c.name for c in fitting.diagnostics.convergence_checks(fit.idata) if not c.passed],
                  "nc_mb": os.path.getsize(out + "/posterior.nc") / 1e6,
                  "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""

SHOWN = ("least squares", "NUTS", "length draws", "predictive", "LOO integral", "fit", "summary", "save (report)",
         "CLI fit")


def measure(n: int, warmup: int, samples: int, chains: int, cli: bool, lengths: str) -> dict:
    env = os.environ | {"XLA_FLAGS": f"--xla_force_host_platform_device_count={host_cores()}",
                        "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)}
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as work:
        csv = os.path.join(work, "cohort.csv")
        out = subprocess.run([sys.executable, "-c", CHILD, cache, str(n), str(warmup), str(samples), str(chains), csv,
                              lengths],
                             env=env, capture_output=True, text=True, check=False)
        if out.returncode != 0:
            raise SystemExit(f"n = {n}: the fit failed:\n{out.stderr[-3000:]}")
        row = json.loads(out.stdout.strip().splitlines()[-1])
        if cli:  # `jaxcilia fit` end to end, with its own empty compilation cache
            used, start = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
            run = subprocess.run([sys.executable, "-m", "jaxcilia", "fit", csv, "-o", os.path.join(work, "out"),
                                  "--chains", str(chains), "--warmup", str(warmup), "--samples", str(samples), "--quiet",
                                  "--lengths", lengths],
                                 env=env | {"JAXCILIA_CACHE_DIR": os.path.join(work, "cache")},
                                 capture_output=True, text=True, check=False)
            wall, after = time.perf_counter() - start, resource.getrusage(resource.RUSAGE_CHILDREN)
            if run.returncode not in (0, 3):  # 3: not converged, which tiny sampler settings may be
                raise SystemExit(f"n = {n}: jaxcilia fit failed:\n{run.stderr[-3000:]}")
            row["stages"]["CLI fit"] = wall
            row["cpu"]["CLI fit"] = after.ru_utime + after.ru_stime - used.ru_utime - used.ru_stime
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 3000, 10000])
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument("--samples", type=int, default=100)
    ap.add_argument("--chains", type=int, default=2)
    ap.add_argument("--cli", action="store_true", help="also time `jaxcilia fit` end to end on the same cohort")
    ap.add_argument("--lengths", choices=("integrate", "sample"), default="integrate",
                    help="the latent lengths integrated out or sampled (fit's default)")
    args = ap.parse_args()
    print(f"{args.chains} chains × ({args.warmup} warmup + {args.samples} samples), lengths {args.lengths}, "
          f"{host_cores()} cores, load {os.getloadavg()[0]:.1f}")
    rows = []
    for n in sorted(args.sizes):
        rows.append(measure(n, args.warmup, args.samples, args.chains, args.cli, args.lengths))
        print(json.dumps(rows[-1]), f"load {os.getloadavg()[0]:.1f}", flush=True)
    peer = rows[0]
    print("each stage: wall s / CPU s of the child (user + system)")
    print(f"{'cilia':>7} " + " ".join(f"{s:>15}" for s in SHOWN) + f" {'peak MB':>8} {'nc MB':>6} {'leapfrog':>8} "
          f"{'compiles fit/save':>18} {'grad ms':>8} {'grad/cilium vs peer':>20} {'R̂/ESS gates':>14}")
    for r in rows:
        per = (r["stages"]["gradient"] / r["n"]) / (peer["stages"]["gradient"] / peer["n"])
        (cf, sf), (cs, ss) = r["compiles"]["fit"], r["compiles"]["save (report)"]
        print(f"{r['n']:>7} " + " ".join(f"{r['stages'].get(s, 0.0):>7.1f}/{r['cpu'].get(s, 0.0):>6.1f}s" for s in SHOWN)
              + f" {r['maxrss_mb']:>8.0f} {r['nc_mb']:>6.1f} {r['leapfrog']:>8.0f} {f'{cf} ({sf:.0f} s)/{cs} ({ss:.0f} s)':>18}"
              f" {1e3 * r['stages']['gradient']:>8.3f} {per:>20.2f} {'pass' if r['converged'] else ','.join(r['failed']):>14}")
    print(f"load at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
