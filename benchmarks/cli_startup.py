"""Start-up time of the command line (issue 19: `jaxcilia --help` and `--version` under 1.5 s).

Wall time (median of interleaved repeats, fresh interpreters) of

- `python -m jaxcilia --help`, `python -m jaxcilia --version`, `python -c "import jaxcilia"`,
- `python -m jaxcilia analyze ONE_TRACE` (a warm run: the JAX compilation cache is filled by a
  first run that is not counted), whose import share `-X importtime` reports,
- three refusals (issue 31: a refusal answers before JAX is imported): `fit` onto an existing
  output without `--force`, `fit --reference` naming no group of the cohort, `report` of a
  folder without posterior.nc (each must exit 2),

against their peer `python -c pass` (the interpreter alone), printed as seconds and as the
ratio to the peer. `--baseline DIR` times another checkout (e.g. the release before the lazy
imports) interleaved with this one, so that machine load hits both alike.
Usage: python benchmarks/cli_startup.py [--repeats N] [--no-analyze] [--no-refusals] [--baseline DIR]
"""

import argparse
import os
import pathlib
import re
import statistics
import subprocess
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parents[1]


def _env(root: pathlib.Path) -> dict:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}


def wall(cmd: list[str], env: dict, code: int = 0) -> float:
    """Seconds of `cmd` in a fresh interpreter (NaN unless it exits `code`, e.g. `--version` before it existed)."""
    start = time.perf_counter()  # run elsewhere than a checkout: `python -m` looks in the cwd first
    done = subprocess.run(cmd, capture_output=True, env=env, timeout=600, cwd=tempfile.gettempdir())
    return time.perf_counter() - start if done.returncode == code else float("nan")


def import_seconds(cmd: list[str], env: dict) -> float:
    """Total cumulative import time of the top-level imports (`-X importtime`), s."""
    done = subprocess.run([cmd[0], "-X", "importtime", *cmd[1:]], capture_output=True, text=True, env=env,
                          timeout=600, cwd=tempfile.gettempdir())
    total = 0
    for line in done.stderr.splitlines():
        m = re.match(r"import time:\s+\d+ \|\s+(\d+) \| (\S.*)$", line)
        if m:
            total += int(m.group(1))
    return total / 1e6


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-analyze", action="store_true")
    parser.add_argument("--no-refusals", action="store_true")
    parser.add_argument("--baseline", type=pathlib.Path, default=None)
    args = parser.parse_args()
    roots = {"this": HERE, **({"baseline": args.baseline.resolve()} if args.baseline else {})}
    py = sys.executable
    with tempfile.TemporaryDirectory() as tmp:
        cases = {"python -c pass (peer)": ("this", [py, "-c", "pass"], 0)}
        cohort, taken = pathlib.Path(tmp) / "cohort.csv", pathlib.Path(tmp) / "taken"
        taken.mkdir()
        (taken / "keep.txt").write_text("not jaxcilia's\n")
        cohort.write_text((HERE / "data" / "synthetic_cohort.csv").read_text())
        for label, root in roots.items():
            found = subprocess.run([py, "-c", "import jaxcilia; print(jaxcilia.__file__)"], capture_output=True,
                                   text=True, env=_env(root), cwd=tmp, timeout=600).stdout.strip()
            print(f"{label}: jaxcilia from {found}")
            cases[f"[{label}] jaxcilia --help"] = label, [py, "-m", "jaxcilia", "--help"], 0
            cases[f"[{label}] jaxcilia --version"] = label, [py, "-m", "jaxcilia", "--version"], 0
            cases[f"[{label}] import jaxcilia"] = label, [py, "-c", "import jaxcilia"], 0
            if not args.no_refusals:
                fit = [py, "-m", "jaxcilia", "fit", str(cohort), "-o"]
                cases[f"[{label}] refuse: fit, output exists"] = label, [*fit, str(taken)], 2
                cases[f"[{label}] refuse: fit, unknown --reference"] = label, [*fit, f"{tmp}/new", "--reference", "x"], 2
                cases[f"[{label}] refuse: report, not a fit folder"] = label, [py, "-m", "jaxcilia", "report", str(taken)], 2
            if not args.no_analyze:
                trace = pathlib.Path(tmp) / "tip.h5"
                if not trace.exists():
                    subprocess.run([py, "-m", "jaxcilia", "simulate", "langevin", "-o", str(trace), "--duration-s",
                                    "30"], check=True, capture_output=True, env=_env(root), timeout=600, cwd=tmp)
                analyze = [py, "-m", "jaxcilia", "analyze", str(trace), "-o", str(pathlib.Path(tmp) / f"{label}.csv"),
                           "--force"]
                wall(analyze, _env(root))  # fills the compilation cache: the timed runs are warm
                cases[f"[{label}] analyze one 30 s trace (warm)"] = label, analyze, 0
        times = {name: [] for name in cases}
        for _ in range(args.repeats):
            for name, (label, cmd, code) in cases.items():
                times[name].append(wall(cmd, _env(roots[label]), code))
        peer = statistics.median(times["python -c pass (peer)"])
        print(f"{'command':46s} {'median s':>9s} {'× peer':>8s}")
        for name, ts in times.items():
            t = statistics.median(ts)
            print(f"{name:46s} {t:9.3f} {t / peer:8.1f}")
        for name, (label, cmd, _) in cases.items():
            if "analyze" in name:
                print(f"{name}: imports (-X importtime) {import_seconds(cmd, _env(roots[label])):.2f} s")


if __name__ == "__main__":
    main()
