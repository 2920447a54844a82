"""Outputs that cannot destroy anything (issue 14), through the CLI and real processes.

Every case asserts its exit code, exactly one line on stderr, and that every file that
existed before is byte-identical afterwards. Signals, locks and full or read-only disks use
real processes and real filesystems (a small tmpfs, a read-only remount: root only, skipped
cleanly elsewhere).
"""

import gc
import hashlib
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import pytest

from jaxcilia import _io
from jaxcilia.cli import main

ROOT = pathlib.Path(__file__).resolve().parent.parent
BAD = ROOT / "tests" / "data" / "bad"
TRACE = BAD / "good_trace.h5"
COHORT = BAD / "good_cohort.csv"
TINY_FIT = ["--chains", "2", "--warmup", "10", "--samples", "10", "--no-compare"]
TIMEOUT_S = 240


def _digest(*roots) -> dict:
    out = {}
    for root in map(pathlib.Path, roots):
        for p in [root] if root.is_file() else sorted(root.rglob("*")):
            if p.is_file() and not p.is_symlink():
                out[p] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _one_line(text: str, must_name: str) -> str:
    lines = text.strip().splitlines()
    assert len(lines) == 1, lines
    assert must_name in lines[0], lines[0]
    return lines[0]


def _run(args, capsys, code: int, must_name: str):
    assert main([str(a) for a in args]) == code
    return _one_line(capsys.readouterr().err, must_name)


def _leftovers(folder) -> list[str]:
    return [p.name for p in pathlib.Path(folder).rglob("*") if p.name.endswith((".jaxcilia-tmp", ".jaxcilia-lock", ".tmp"))]


@pytest.fixture
def traces(tmp_path):
    folder = tmp_path / "traces"
    folder.mkdir()
    shutil.copy(TRACE, folder / TRACE.name)
    (folder / "notes.txt").write_text("the lab book\n")
    return folder


# --- --force never deletes what jaxcilia did not write -------------------------------------


def test_plots_folder_holding_the_traces_is_refused(traces, tmp_path, capsys):
    before = _digest(tmp_path)
    _run(["analyze", traces / TRACE.name, "-o", tmp_path / "cohort.csv", "--plots", traces, "--force"],
         capsys, 2, "holds the input")
    assert _digest(tmp_path) == before and not (tmp_path / "cohort.csv").exists()


@pytest.mark.parametrize("case", ["trace", "manifest", "cohort", "cohort-in-dir", "plots-is-output", "demo-data",
                                  "checkpoint-is-output"])
def test_output_that_is_or_holds_an_input_is_refused(case, traces, tmp_path, capsys):
    trace = traces / TRACE.name
    manifest = tmp_path / "manifest.csv"
    manifest.write_text(f"trace_file,cilium_id,treatment,length_um,sample_rate_hz\ntraces/{TRACE.name},c0,untreated,5,10000\n")
    shutil.copy(COHORT, tmp_path / "c.csv")
    (tmp_path / "d").mkdir()
    shutil.copy(COHORT, tmp_path / "d" / "c.csv")
    args, name = {
        "trace": (["analyze", trace, "-o", trace], "is the input"),
        "manifest": (["analyze", "--manifest", manifest, "-o", manifest], "is the input"),
        "cohort": (["fit", tmp_path / "c.csv", "-o", tmp_path / "c.csv", *TINY_FIT], "is the input"),
        "cohort-in-dir": (["fit", tmp_path / "d" / "c.csv", "-o", tmp_path / "d", *TINY_FIT], "holds the input"),
        "plots-is-output": (["analyze", trace, "-o", tmp_path / "x", "--plots", tmp_path / "x"], "--plots must not be"),
        "demo-data": (["demo", "-o", tmp_path, "--data", traces], "holds the input"),
        "checkpoint-is-output": (["simulate", "dpd", "-o", tmp_path / "x.npz", "--checkpoint", tmp_path / "x.npz"],
                                 "is the input"),
    }[case]
    before = _digest(tmp_path)
    _run([*args, "--force"], capsys, 2, name)
    assert _digest(tmp_path) == before and not (tmp_path / "x").exists()


@pytest.mark.parametrize("case", ["foreign-folder", "file-as-folder", "folder-as-file", "simulate-folder",
                                  "checkpoint"])
def test_force_never_replaces_what_jaxcilia_did_not_write(case, tmp_path, capsys):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep\n")
    (tmp_path / "paper.txt").write_text("keep too\n")
    args, name = {
        "foreign-folder": (["fit", COHORT, "-o", tmp_path / "mine", *TINY_FIT, "--force"], "not written by jaxcilia"),
        "file-as-folder": (["fit", COHORT, "-o", tmp_path / "paper.txt", *TINY_FIT, "--force"], "not a folder"),
        "folder-as-file": (["analyze", TRACE, "-o", tmp_path / "mine", "--force"], "is a folder"),
        "simulate-folder": (["simulate", "langevin", "-o", tmp_path / "mine", "--n-traces", "2", "--force"],
                            "not written by jaxcilia"),
        "checkpoint": (["simulate", "dpd", "-o", tmp_path / "t.h5", "--checkpoint", tmp_path / "paper.txt"], "--force"),
    }[case]
    before = _digest(tmp_path)
    _run(args, capsys, 2, name)
    assert _digest(tmp_path) == before


def test_force_replaces_only_the_files_jaxcilia_wrote(tmp_path, capsys):
    out, plots = tmp_path / "cohort.csv", tmp_path / "plots"
    assert main(["analyze", str(TRACE), "-o", str(out), "--plots", str(plots)]) == 0
    assert _io.owned_files(plots) == ["good_trace.png"]
    (plots / "notes.txt").write_text("my annotations\n")
    kept = (plots / "notes.txt").read_bytes()
    assert main(["analyze", str(TRACE), "-o", str(out), "--plots", str(plots), "--force"]) == 0
    assert (plots / "notes.txt").read_bytes() == kept and _io.owned_files(plots) == ["good_trace.png"]
    # a file of the user's where jaxcilia would write refuses the whole run, cohort included
    other = tmp_path / "b.h5"
    shutil.copy(BAD / "good_trace_b.h5", other)
    (plots / "good_trace_b.png").write_bytes(b"the user's own figure")
    before = _digest(tmp_path)
    _run(["analyze", other, "-o", out, "--plots", plots, "--force"], capsys, 2, "not written by jaxcilia")
    assert _digest(tmp_path) == before and _leftovers(tmp_path) == []


# --- two runs into one output refuse each other --------------------------------------------

HOLD = """
import fcntl, sys
locks = [open(p, "w") for p in sys.argv[1:]]
for f in locks:
    fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
print("held", flush=True)
sys.stdin.read()
"""


def _env():
    return dict(os.environ, PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu", JAXCILIA_CACHE_DIR=str(ROOT / ".jax_cache"))


def test_second_run_into_an_output_in_use_is_refused(tmp_path, capsys):
    """Another run holds the outputs' locks (`.NAME.jaxcilia-lock` beside each, flock): both
    commands refuse at once, before any work; once it is gone (killed), the next run goes ahead."""
    fit_out, cohort_out = tmp_path / "fit", tmp_path / "cohort.csv"
    locks = [str(tmp_path / f".{p.name}.jaxcilia-lock") for p in (fit_out, cohort_out)]
    holder = subprocess.Popen([sys.executable, "-c", HOLD, *locks], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        _run(["fit", COHORT, "-o", fit_out, *TINY_FIT, "--force"], capsys, 2, "output in use")
        _run(["analyze", TRACE, "-o", cohort_out, "--force"], capsys, 2, "output in use")
        assert sorted(p.name for p in tmp_path.iterdir()) == sorted(pathlib.Path(p).name for p in locks)
    finally:
        holder.kill()
        holder.wait(TIMEOUT_S)
    assert main(["analyze", str(TRACE), "-o", str(cohort_out)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [".fit.jaxcilia-lock", "cohort.csv", "cohort.spectra.h5"]


def test_runs_in_one_process_share_their_lock(tmp_path):
    """`claim` is reentrant in a process (a command's own writers take the lock it holds), and
    a stale lock file whose holder died is taken over."""
    out = tmp_path / "cohort.csv"
    (tmp_path / ".cohort.csv.jaxcilia-lock").write_text("")
    with _io.claim(out, force=False), _io.atomic_file(out) as fh:
        fh.write("a\n")
    assert out.read_text() == "a\n" and sorted(p.name for p in tmp_path.iterdir()) == ["cohort.csv"]


# --- signals: one line, exit 128 + N, nothing written; a kill leaves nothing harmful --------


def _start(args, tmp_path):
    return subprocess.Popen([sys.executable, "-m", "jaxcilia", *map(str, args)], cwd=tmp_path, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for(proc, predicate, what):
    deadline = time.monotonic() + TIMEOUT_S
    while not predicate():
        if proc.poll() is not None:
            pytest.fail(f"run ended ({proc.returncode}) before {what}: {proc.stderr.read()}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.01)


def _saving(folder):
    return lambda: any(p.name.startswith(".plots.") and p.name.endswith(".jaxcilia-tmp") for p in folder.iterdir())


@pytest.mark.parametrize("signum, when", [(signal.SIGINT, "saving"), (signal.SIGTERM, "working")])
def test_interrupted_run_is_one_line_and_writes_nothing(signum, when, traces, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.csv").write_text("an earlier cohort\n")
    before = _digest(tmp_path)
    proc = _start(["analyze", traces / TRACE.name, "-o", out / "cohort.csv", "--plots", out / "plots"], tmp_path)
    ready = _saving(out) if when == "saving" else (lambda: (out / ".cohort.csv.jaxcilia-lock").exists())
    _wait_for(proc, ready, when)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=TIMEOUT_S)
    assert proc.returncode == 128 + signum
    _one_line(err, f"interrupted ({signal.Signals(signum).name}); nothing written")
    assert _digest(tmp_path) == before and sorted(p.name for p in out.iterdir()) == ["old.csv"]


def test_killed_run_leaves_nothing_the_next_run_trips_on(traces, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / ".cohort.csv.notes.txt").write_text("hidden but mine\n")
    proc = _start(["analyze", traces / TRACE.name, "-o", out / "cohort.csv", "--plots", out / "plots"], tmp_path)
    _wait_for(proc, lambda: (out / ".plots.jaxcilia-lock").exists(), "the locks")
    proc.kill()
    proc.communicate(timeout=TIMEOUT_S)
    assert (out / ".cohort.csv.jaxcilia-lock").exists()  # SIGKILL cannot be caught: its lock files remain
    # and so would the temporaries of a kill while saving: made here just as `_io` makes them
    tempfile.mkstemp(dir=out, prefix=".cohort.csv.", suffix=".jaxcilia-tmp")
    stale = pathlib.Path(tempfile.mkdtemp(dir=out, prefix=".plots.", suffix=".jaxcilia-tmp"))
    (stale / _io.MARKER).write_text('{"files": []}')
    (stale / "c0.png").write_bytes(b"\0" * 2_000_000)
    legacy = out / ".cohort.csv.a1b2c3d4.tmp"  # named like an older release's temporary: not provably ours
    legacy.write_bytes(b"\0" * 1000)
    before = {**_digest(traces), **_digest(out / ".cohort.csv.notes.txt"), **_digest(legacy)}
    assert main(["analyze", str(traces / TRACE.name), "-o", str(out / "cohort.csv"), "--plots", str(out / "plots")]) == 0
    assert _leftovers(tmp_path) == [legacy.name]
    assert sorted(p.name for p in out.iterdir()) == [legacy.name, ".cohort.csv.notes.txt", "cohort.csv", "cohort.spectra.h5",
                                                     "plots"]
    assert {**_digest(traces), **_digest(out / ".cohort.csv.notes.txt"), **_digest(legacy)} == before


def test_swallowed_ctrl_c_still_stops_the_write(tmp_path, capsys):
    """A KeyboardInterrupt raised inside a gc callback is "ignored" by Python (issue 14's
    `_xla_gc_callback`); the signal is remembered and the commit refuses."""
    fired = []

    def callback(phase, info):
        if not fired:
            fired.append(phase)
            os.kill(os.getpid(), signal.SIGINT)

    target = tmp_path / "cohort.csv"
    with _io.signals_raise():
        gc.callbacks.append(callback)
        try:
            with pytest.raises(_io.Interrupted), _io.atomic_file(target) as fh:
                fh.write("a,b\n")
                gc.collect()  # the signal's exception is raised, and swallowed, in here
                fh.write("1,2\n")  # so the block goes on
        finally:
            gc.callbacks.remove(callback)
    assert fired and list(tmp_path.iterdir()) == []
    assert capsys.readouterr().err == ""  # not "Exception ignored in ..."


@pytest.mark.parametrize("step", ["lock", "file", "folder"])
def test_a_signal_while_a_file_is_made_leaves_nothing(step, tmp_path, monkeypatch):
    """SIGTERM arriving just after the lock file, the temporary file or the temporary folder is
    created, before its cleanup is in place (the race behind a lock left by `analyze` in CI):
    the signal is held for that step and raised once the cleanup would remove it."""
    made = {"lock": (_io, "_take"), "file": (tempfile, "mkstemp"), "folder": (tempfile, "mkdtemp")}[step]
    original = getattr(*made)

    def then_signal(*args, **kwargs):
        out = original(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGTERM)
        return out

    monkeypatch.setattr(*made, then_signal)
    target = tmp_path / ("plots" if step == "folder" else "cohort.csv")
    writer = _io.atomic_dir(target, force=False) if step == "folder" else _io.atomic_file(target)
    with _io.signals_raise(), pytest.raises(_io.Interrupted):
        with writer:
            pytest.fail("the block ran after the signal")
    assert list(tmp_path.iterdir()) == []


# --- full and read-only disks --------------------------------------------------------------


@pytest.fixture
def small_fs(tmp_path):
    """A 64 KiB tmpfs (root only; skipped elsewhere), unmounted afterwards."""
    mount = tmp_path / "small"
    mount.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)],
                                           capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def test_full_disk_is_one_line_and_leaves_nothing(small_fs, capsys):
    (small_fs / "notes.txt").write_text("already here\n")
    before = _digest(small_fs)
    _run(["analyze", TRACE, "-o", small_fs / "cohort.csv", "--plots", small_fs / "plots"], capsys, 1,
         "No space left on device")
    assert _digest(small_fs) == before and sorted(p.name for p in small_fs.iterdir()) == ["notes.txt"]


def test_read_only_target_is_one_line(small_fs, capsys):
    (small_fs / "cohort.csv").write_text("an earlier cohort\n")
    before = _digest(small_fs)
    if subprocess.run(["mount", "-o", "remount,ro", str(small_fs)], capture_output=True).returncode != 0:
        pytest.skip("cannot remount read-only")
    _run(["analyze", TRACE, "-o", small_fs / "cohort.csv", "--force"], capsys, 1, "Read-only file system")
    _run(["fit", COHORT, "-o", small_fs / "fit", *TINY_FIT], capsys, 1, "Read-only file system")
    assert _digest(small_fs) == before


def test_unwritable_target_is_one_line(tmp_path, capsys):
    """EACCES (a folder without write permission); root writes anyway, so it is skipped there
    and covered by the read-only mount above."""
    if os.geteuid() == 0:
        pytest.skip("root is not refused by permissions")
    locked = tmp_path / "locked"
    locked.mkdir()
    (locked / "cohort.csv").write_text("an earlier cohort\n")
    before = _digest(locked)
    locked.chmod(0o555)
    try:
        _run(["analyze", TRACE, "-o", locked / "cohort.csv", "--force"], capsys, 1, "Permission denied")
    finally:
        locked.chmod(0o755)
    assert _digest(locked) == before
