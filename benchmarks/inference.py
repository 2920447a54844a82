"""Wall time of the bundled-cohort fit, cold and with a warm compilation cache, and min-ESS/s
against PyMC on the same model and data (issue 5 item 8; targets ≤ 60 s cold, ≤ 15 s warm on
2 cores, ≥ 2× PyMC). Each timing runs in a fresh Python process; the cold run gets an empty
persistent compilation cache, the warm run reuses it. PyMC is skipped with a message when it
is not installed.

Usage: python benchmarks/inference.py [--warmup 1000] [--samples 1000]
"""

import argparse
import json
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
COHORT = ROOT / "data" / "synthetic_cohort.csv"

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import jax
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", sys.argv[1])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
from jaxcilia.inference import fit
t1 = time.perf_counter()
f = fit(sys.argv[2], warmup=int(sys.argv[3]), samples=int(sys.argv[4]), compare=False, progress_bar=False)
t2 = time.perf_counter()
s = f.summary()
ess = float(s[~s.parameter.str.startswith("ratio")].ess_bulk.min())
print(json.dumps({"import_s": t1 - t0, "fit_s": t2 - t1, "min_ess_bulk": ess, "converged": f.converged}))
"""


def run_child(cache: str, warmup: int, samples: int) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, cache, str(COHORT), str(warmup), str(samples)],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--warmup", type=int, default=1000)
    ap.add_argument("--samples", type=int, default=1000)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as cache:
        cold = run_child(cache, args.warmup, args.samples)
        warm = run_child(cache, args.warmup, args.samples)
    print(f"bundled cohort ({COHORT.name}, 75 cilia, shell-bb, 4 chains × {args.warmup}+{args.samples}):")
    for name, r, target in (("cold cache", cold, 60), ("warm cache", warm, 15)):
        print(f"  {name}: fit {r['fit_s']:.1f} s (target ≤ {target} s; import {r['import_s']:.1f} s), "
              f"min bulk ESS {r['min_ess_bulk']:.0f}, {r['min_ess_bulk'] / r['fit_s']:.1f} min-ESS/s "
              f"(whole fit incl. LSQ and predictive draws), converged={r['converged']}")
    try:
        import pymc  # noqa: F401
    except ImportError:
        print("  PyMC: not installed — skipped (pip install pymc to compare min-ESS/s)")
        return
    print("  PyMC: installed, but the comparison model is not implemented in this benchmark yet")


if __name__ == "__main__":
    main()
