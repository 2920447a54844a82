"""Start-up time of the command line (issue 19: `jaxcilia --help` and `--version` under 1.5 s).

Wall time (median of interleaved repeats, fresh interpreters) of

- `python -m jaxcilia --help`, `python -m jaxcilia --version`, `python -c "import jaxcilia"`,
- `python -m jaxcilia analyze ONE_TRACE` (a warm run: the JAX compilation cache is filled by a
  first run that is not counted), whose import share `-X importtime` reports,

against their peer `python -c pass` (the interpreter alone), printed as seconds and as the
ratio to the peer. Usage: python benchmarks/cli_startup.py [--repeats N] [--no-analyze] [--root DIR]
(`--root`: another checkout to time, e.g. the release before the lazy imports).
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

ENV = dict(os.environ)


def wall(cmd: list[str]) -> float:
    """Seconds of `cmd` in a fresh interpreter (NaN if it fails, e.g. `--version` before it existed)."""
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, env=ENV, timeout=600, cwd=tempfile.gettempdir())
    return time.perf_counter() - start if done.returncode == 0 else float("nan")


def import_seconds(cmd: list[str]) -> float:
    """Total cumulative import time of the top-level imports (`-X importtime`), s."""
    done = subprocess.run([cmd[0], "-X", "importtime", *cmd[1:]], capture_output=True, text=True, env=ENV,
                          timeout=600, cwd=tempfile.gettempdir())  # not this folder: `-m` looks there first
    total = 0
    for line in done.stderr.splitlines():
        m = re.match(r"import time:\s+\d+ \|\s+(\d+) \| (\S.*)$", line)
        if m and not m.group(2).startswith(" "):
            total += int(m.group(1))
    return total / 1e6


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-analyze", action="store_true")
    parser.add_argument("--root", type=pathlib.Path, default=pathlib.Path(__file__).resolve().parents[1])
    args = parser.parse_args()
    ENV["PYTHONPATH"] = os.pathsep.join([str(args.root.resolve()), os.environ.get("PYTHONPATH", "")])
    print(f"checkout: {args.root.resolve()}")
    check = subprocess.run([sys.executable, "-c", "import jaxcilia; print(jaxcilia.__file__)"], capture_output=True,
                           text=True, env=ENV, cwd=tempfile.gettempdir(), timeout=600)
    print(f"jaxcilia from: {check.stdout.strip()}")
    py = sys.executable
    cases = {
        "python -c pass (peer)": [py, "-c", "pass"],
        "jaxcilia --help": [py, "-m", "jaxcilia", "--help"],
        "jaxcilia --version": [py, "-m", "jaxcilia", "--version"],
        "import jaxcilia": [py, "-c", "import jaxcilia"],
    }
    with tempfile.TemporaryDirectory() as tmp:
        if not args.no_analyze:
            trace = pathlib.Path(tmp) / "tip.h5"
            subprocess.run([py, "-m", "jaxcilia", "simulate", "langevin", "-o", str(trace), "--duration-s", "30"],
                           check=True, capture_output=True, env=ENV, timeout=600, cwd=tmp)
            analyze = [py, "-m", "jaxcilia", "analyze", str(trace), "-o", str(pathlib.Path(tmp) / "c.csv"), "--force"]
            wall(analyze)  # fills the compilation cache: the timed runs are warm
            cases["jaxcilia analyze (one 30 s trace, warm)"] = analyze
        times = {name: [] for name in cases}
        for _ in range(args.repeats):
            for name, cmd in cases.items():
                times[name].append(wall(cmd))
        peer = statistics.median(times["python -c pass (peer)"])
        print(f"{'command':44s} {'median s':>9s} {'× peer':>8s}")
        for name, ts in times.items():
            t = statistics.median(ts)
            print(f"{name:44s} {t:9.3f} {t / peer:8.1f}")
        if not args.no_analyze:
            print(f"imports of the warm analyze (-X importtime): {import_seconds(cases[list(cases)[-1]]):.2f} s")


if __name__ == "__main__":
    main()
