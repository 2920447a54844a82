"""A lab's day with jaxcilia, before and after (issue 31 item 5): the wall time of each step a
user takes, for this checkout and for an earlier one, measured in one run.

The steps, each a fresh process (`python -m jaxcilia …` or `python -c …`, imports included),
in a lab's order, on the demo cohort (the bundled traces analysed once, by this checkout's
`jaxcilia analyze`, untimed; both checkouts fit the same `cohort.csv`):

1. a refusal: `fit` into an output folder that exists, without `--force` (exit 2);
2. a refusal: `fit --reference` naming a group the cohort lacks (exit 2);
3. `fit cohort.csv -o DIR` with the default settings of each checkout (exit 0, or 3 when
   not converged), into an empty compilation cache (`JAXCILIA_CACHE_DIR`, one per checkout:
   a first fit);
4. `report DIR -o …` (re-render the fit's report; warm cache from step 3);
5. `jaxcilia.report.load(DIR)` in a new Python process;
6. one `design -o design.csv --k-trap-pn-per-um 2 --n-per-group 50` (the README's).

Each step runs for the earlier checkout, then for this one, before the next step starts, so
that load drifting on a shared machine hits both alike; `uptime` is printed at the start and
the end. The earlier checkout runs on the same interpreter and packages, with its own folder
first on `PYTHONPATH` (make it with `git worktree add /work/wt/before 97851d4`). A step that
exits with an unexpected code stops the run with its stderr. Without BEFORE_CHECKOUT only this
checkout is timed (`make bench`).

Usage: python benchmarks/lab_day.py [BEFORE_CHECKOUT] [--keep DIR]
"""

import argparse
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
LOAD = "import sys, jaxcilia.report as r; r.load(sys.argv[1])"
DESIGN = ["design", "--k-trap-pn-per-um", "2", "--n-per-group", "50"]


def _uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def _run(checkout: pathlib.Path, cache: pathlib.Path, args: list[str], codes: tuple[int, ...]) -> tuple[float, int]:
    """Wall seconds and exit code of `python args` with `checkout` first on PYTHONPATH."""
    env = dict(os.environ, PYTHONPATH=str(checkout), JAXCILIA_CACHE_DIR=str(cache), JAX_PLATFORMS="cpu")
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env, cwd=checkout, timeout=3600)
    seconds = time.perf_counter() - start
    if done.returncode not in codes:
        raise SystemExit(f"{checkout}: {' '.join(args)}: exit {done.returncode} (expected {codes})\n{done.stderr[-3000:]}")
    return seconds, done.returncode


def _steps(tmp: pathlib.Path, cohort: pathlib.Path, name: str) -> list[tuple[str, list[str], tuple[int, ...]]]:
    """(label, python arguments, accepted exit codes) of each step for the checkout `name`."""
    fit_dir, exists = tmp / f"fit_{name}", tmp / f"exists_{name}"
    exists.mkdir()
    (exists / "summary.csv").write_text("an earlier fit\n")
    cli = ["-m", "jaxcilia"]
    return [
        ("refusal: output exists", [*cli, "fit", str(cohort), "-o", str(exists)], (2,)),
        ("refusal: unknown --reference", [*cli, "fit", str(cohort), "-o", str(tmp / f"new_{name}"),
                                          "--reference", "no_such_group"], (2,)),
        ("fit, default settings", [*cli, "fit", str(cohort), "-o", str(fit_dir)], (0, 3)),
        ("report re-render", [*cli, "report", str(fit_dir), "-o", str(tmp / f"again_{name}.html")], (0, 3)),
        ("report.load", ["-c", LOAD, str(fit_dir)], (0,)),
        ("design", [*cli, *DESIGN, "-o", str(tmp / f"design_{name}.csv")], (0,)),
    ]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before", type=pathlib.Path, nargs="?", default=None,
                    help="the earlier checkout (e.g. a worktree of 97851d4); none: time this checkout only")
    ap.add_argument("--keep", type=pathlib.Path, default=None, help="copy the run's folders here")
    args = ap.parse_args()
    before = None if args.before is None else args.before.resolve()
    if before is not None and not (before / "jaxcilia" / "__init__.py").is_file():
        raise SystemExit(f"{before}: not a jaxcilia checkout (no jaxcilia/__init__.py)")
    print(f"start: {_uptime()}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        cohort = tmp / "cohort.csv"
        seconds, _ = _run(ROOT, tmp / "cache_analyze", ["-m", "jaxcilia", "analyze", str(ROOT / "data" / "traces"),
                                                        "-o", str(cohort)], (0,))
        print(f"demo cohort analysed by this checkout in {seconds:.1f} s (untimed below)", flush=True)
        checkouts = {"after": ROOT} if before is None else {"before": before, "after": ROOT}
        steps = {name: _steps(tmp, cohort, name) for name in checkouts}
        rows = []
        for i, (label, *_) in enumerate(steps["after"]):
            times = {}
            for name, checkout in checkouts.items():
                _, step_args, codes = steps[name][i]
                times[name] = _run(checkout, tmp / f"cache_{name}", step_args, codes)
            rows.append((label, times))
            print(f"  {label:30s}" + "   ".join(f"{name} {t:7.1f} s (exit {code})" for name, (t, code) in times.items()),
                  flush=True)
        if args.keep is not None:
            shutil.copytree(tmp, args.keep, dirs_exist_ok=True)
    print(f"end: {_uptime()}")
    if before is None:
        return
    print(f"\n| step ({before.name} → this checkout) | before, s | after, s | before / after |\n|---|---|---|---|")
    for label, t in rows:
        print(f"| {label} | {t['before'][0]:.1f} | {t['after'][0]:.1f} | {t['before'][0] / t['after'][0]:.1f} |")


if __name__ == "__main__":
    main()
