"""A recovery study (`calibration.py`) on 1, 2 and 4 local `jax.distributed` processes (issue 17).

The cohorts are split over the processes (each fits its own, `sharding.process_local`) and the
rows gathered on process 0, which writes `out/recovery_mp<P>.csv`. Each process has one host
device. Prints the wall time of the whole run for each process count (start-up and join
included), the speed-up over one process, and checks that every process count gives the same
table (each cohort's fit depends only on its seed). On a 2-core machine the speed-up stops at
2 processes: the third and fourth only share the same two cores.

Usage: python benchmarks/multiprocess.py [--cohorts 16] [--processes 1 2 4] [--n-per-group 10]
"""

import argparse
import os
import pathlib
import socket
import subprocess
import sys
import time

import pandas as pd

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(processes: int, cohorts: int, n_per_group: int, timeout_s: float) -> float:
    """Wall seconds of `calibration.py` recovery over `processes` local processes."""
    command = [sys.executable, str(HERE / "calibration.py"), "--sbc-draws", "0", "--cohorts", str(cohorts), "--quick",
               "--n-per-group", str(n_per_group), "--tag", f"mp{processes}"]
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_", "SLURM_", "OMPI_"))}
    env |= {"JAX_PLATFORMS": "cpu", "XLA_FLAGS": "--xla_force_host_platform_device_count=1",
            "PYTHONPATH": str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")}
    if processes > 1:
        env |= {"JAX_COORDINATOR_ADDRESS": f"127.0.0.1:{_free_port()}", "JAX_NUM_PROCESSES": str(processes)}
    start = time.perf_counter()
    procs = [subprocess.Popen(command, env=env | {"JAX_PROCESS_ID": str(i)}, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True) for i in range(processes)]
    try:
        codes = [(p.wait(timeout=timeout_s), p.stderr.read()) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    if any(code for code, _ in codes):
        raise SystemExit(f"{processes} processes failed: " + " | ".join(err[-400:] for _, err in codes))
    return time.perf_counter() - start


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cohorts", type=int, default=16)
    ap.add_argument("--processes", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--n-per-group", type=int, default=10, help="cilia per group of each recovery cohort")
    ap.add_argument("--timeout-s", type=float, default=3600)
    args = ap.parse_args()
    print(f"recovery study: {args.cohorts} cohorts of 3 × {args.n_per_group} cilia, calibration.py --quick "
          f"(4 chains, 200 + 200 iterations), one host device per process, {os.cpu_count()} cores")
    times, tables = {}, {}
    for n in args.processes:
        times[n] = run(n, args.cohorts, args.n_per_group, args.timeout_s)
        tables[n] = pd.read_csv(HERE / "out" / f"recovery_mp{n}.csv")
        first = args.processes[0]
        print(f"  {n} process(es): {times[n]:7.1f} s   speed-up over {first}: {times[first] / times[n]:.2f}×   "
              f"table identical to {first}'s: {tables[n].equals(tables[first])}", flush=True)


if __name__ == "__main__":
    main()
