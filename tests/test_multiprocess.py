"""Several processes (`jax.distributed`, issue 17): real local processes give the one-process answer.

Each run starts N local processes that join through `JAX_COORDINATOR_ADDRESS` (a free port) with
one or two forced host devices each, and every subprocess has a hard timeout, so that no failure
can hang the suite. Each chain, trace, path and run draws from its own key, so splitting them over
processes changes no number: the cohort CSV, `summary.csv` and the simulated paths are compared
byte for byte with one process. The DPD sweep integrates its runs in lock step (one vmapped
batch per process), and a different batch composition changes XLA's round-off, so its tips are
compared to 1e-9, as the sharded sweep already is (tests/test_cgmodel_sweep.py).
"""

import json
import os
import pathlib
import signal
import socket
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest

from jaxcilia.sharding import FAILED_EXIT

ROOT = pathlib.Path(__file__).resolve().parent.parent
TRACES = sorted(str(p) for p in (ROOT / "data" / "traces").glob("*.h5"))[:3]
COHORT = str(ROOT / "data" / "synthetic_cohort.csv")
LIMIT_S = 420
"""Hard wall-clock limit of one multi-process run (the CI machine may be shared and slow)."""

SCRIPT = r"""
import json, sys
from jaxcilia import sharding
joined = sharding.join()
import jax
jax.config.update("jax_compilation_cache_dir", sys.argv[1])
import numpy as np
import jaxcilia as jc
from jaxcilia import params
from jaxcilia.cgmodel import CGConfig, sweep
cohort = jc.analyze_traces(json.loads(sys.argv[2])).to_csv(index=False)
fit = jc.fit(sys.argv[3], chains=3, warmup=50, samples=50, compare=False, progress_bar=False)
paths = jc.simulate_tip(jc.Cilium(), jax.random.PRNGKey(1), 300, n_traces=3)
base = params.Cilium(shell=params.ShellMaterial(n_shells=1))
tips = sweep(base, [2.0, 4.0, 6.0], [312.15], CGConfig(base="fixed", n_segments=3), n_samples=20, every=5,
             burn_in=0, n_blocks=2, chunk=20).tips_um
if sharding.is_writer():
    print(json.dumps({"joined": joined, "processes": jax.process_count(), "devices": jax.device_count(),
                      "cohort_csv": cohort, "summary_csv": fit.summary().to_csv(index=False),
                      "paths": np.asarray(paths).tolist(), "tips": np.asarray(tips).tolist()}))
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env(devices: int, **extra) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_", "SLURM_", "OMPI_"))}
    return env | {"JAX_PLATFORMS": "cpu", "XLA_FLAGS": f"--xla_force_host_platform_device_count={devices}",
                  "JAXCILIA_CACHE_DIR": str(ROOT / ".jax_cache"), "PYTHONPATH": str(ROOT)} | extra


def _launch(command: list[str], processes: int, devices: int, cwd, started=None, **extra) -> list[subprocess.Popen]:
    """Local processes of `command` (`started` of the `processes`, default all) joined through a
    fresh port; each in its own session, so that a test can kill one with its children."""
    port = _free_port()
    joined = {"JAX_COORDINATOR_ADDRESS": f"127.0.0.1:{port}", "JAX_NUM_PROCESSES": str(processes)}
    procs = []
    for i in range(processes) if started is None else range(started):
        # files, not pipes: a process blocked on a full pipe would stall the others' collectives
        out, err = tempfile.TemporaryFile("w+"), tempfile.TemporaryFile("w+")
        procs.append(subprocess.Popen(command, cwd=cwd, env=_env(devices, **joined, JAX_PROCESS_ID=str(i), **extra),
                                      stdout=out, stderr=err, text=True, start_new_session=True))
        procs[-1].logs = out, err
    return procs


def _finish(procs, limit_s=LIMIT_S) -> list[tuple[int, str, str]]:
    """Wait for every process (killing all of them, with their children, past `limit_s`)."""
    deadline = time.monotonic() + limit_s
    try:
        for p in procs:
            p.wait(timeout=max(1.0, deadline - time.monotonic()))
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
    results = []
    for p in procs:
        for log in p.logs:
            log.seek(0)
        results.append((p.returncode, p.logs[0].read(), p.logs[1].read()))
    return results


def _script(processes: int, devices: int, tmp_path) -> dict:
    command = [sys.executable, "-c", SCRIPT, str(ROOT / ".jax_cache"), json.dumps(TRACES), COHORT]
    if processes == 1:
        out = subprocess.run(command, env=_env(devices), capture_output=True, text=True, timeout=LIMIT_S)
        results = [(out.returncode, out.stdout, out.stderr)]
    else:
        results = _finish(_launch(command, processes, devices, tmp_path))
    assert [r[0] for r in results] == [0] * processes, [r[2][-1500:] for r in results]
    reports = [[line for line in r[1].splitlines() if line.startswith("{")] for r in results]
    assert len(reports[0]) == 1 and not any(reports[1:]), "only process 0 reports"
    return json.loads(reports[0][0])


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    return _script(1, 2, tmp_path_factory.mktemp("one"))


@pytest.mark.parametrize("processes, devices", [(2, 2), (3, 1)])
def test_processes_give_the_one_process_answer(single, processes, devices, tmp_path):
    """3 traces, 3 chains, 3 paths and 3 sweep runs over 2 processes × 2 devices (uneven: 2 + 1
    items, padded) and over 3 processes × 1 device."""
    run = _script(processes, devices, tmp_path)
    assert (single["joined"], run["joined"]) == (False, True)
    assert (run["processes"], run["devices"]) == (processes, processes * devices)
    assert run["cohort_csv"].count("\n") == len(TRACES) + 1 and "msd_inf_um2" in run["cohort_csv"]
    assert run["cohort_csv"] == single["cohort_csv"]
    assert "k_T_pN_per_um" in run["summary_csv"]
    assert run["summary_csv"] == single["summary_csv"]
    np.testing.assert_array_equal(np.array(run["paths"]), np.array(single["paths"]))
    np.testing.assert_allclose(np.array(run["tips"]), np.array(single["tips"]), rtol=1e-9, atol=1e-15)


def test_cli_fit_on_two_processes_writes_once_the_one_process_summary(single, tmp_path):
    """`jaxcilia fit` joined from the environment: process 0 writes the output directory
    (summary.csv byte-identical to one process's), process 1 writes nothing."""
    command = [sys.executable, "-m", "jaxcilia", "fit", COHORT, "-o", "out", "--chains", "3", "--warmup", "50",
               "--samples", "50", "--no-compare"]
    results = _finish(_launch(command, 2, 1, tmp_path))
    assert [r[0] for r in results] in ([0, 0], [3, 3]), [r[2][-1500:] for r in results]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no second copy, no temporary left
    assert (tmp_path / "out" / "summary.csv").read_text() == single["summary_csv"]
    assert "wrote" in results[0][1]


def test_a_process_that_cannot_join_fails_in_bounded_time(tmp_path):
    """One of two processes started: it gives up after JAXCILIA_JOIN_TIMEOUT_S with one clear
    line and exit status FAILED_EXIT, and writes nothing."""
    command = [sys.executable, "-m", "jaxcilia", "fit", COHORT, "-o", "out", "--no-compare"]
    procs = _launch(command, 2, 1, tmp_path, started=1, JAXCILIA_JOIN_TIMEOUT_S="3")
    (code, _, err), = _finish(procs, 120)
    assert code == FAILED_EXIT, err[-1500:]
    assert err.strip().splitlines()[-1].startswith("jaxcilia: error: process 0 of 2: the multi-process run failed")
    # no output; a killed writer may leave its lock file, which the next run takes over
    assert [p for p in tmp_path.iterdir() if not p.name.endswith(".jaxcilia-lock")] == []


def test_a_process_that_dies_stops_the_others_without_output(tmp_path):
    """Process 1 of a two-process `jaxcilia fit` is killed mid-run: process 0 stops within the
    heartbeat timeout with the one-line error and leaves no output."""
    command = [sys.executable, "-m", "jaxcilia", "fit", COHORT, "-o", "out", "--warmup", "2000", "--samples", "2000",
               "--no-compare"]
    procs = _launch(command, 2, 1, tmp_path, JAXCILIA_HEARTBEAT_TIMEOUT_S="5", JAXCILIA_JOIN_TIMEOUT_S="60")
    try:
        time.sleep(15)  # both have joined and are sampling (a fit this long takes minutes)
        assert procs[0].poll() is None and procs[1].poll() is None
    finally:
        os.killpg(procs[1].pid, signal.SIGKILL)
    (code, _, err), = _finish(procs[:1], 180)
    procs[1].wait()
    assert code == FAILED_EXIT, err[-1500:]
    assert err.strip().splitlines()[-1].startswith("jaxcilia: error: process 0 of 2: the multi-process run failed")
    # no output; a killed writer may leave its lock file, which the next run takes over
    assert [p for p in tmp_path.iterdir() if not p.name.endswith(".jaxcilia-lock")] == []
