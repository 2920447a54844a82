"""Outputs and processes without exceptions (issue 30, items 2, 3, 5 and the rest).

Links inside an output folder are never followed for deletion; checkpoint side files are part
of the claim; every OS error on an output path is one line; a killed run's lock blocks nothing;
multi-process misconfiguration is refused before anything joins; `report` checks the cohort
stored in `posterior.nc`; `simulate dpd` draws no bar on a non-terminal stderr. Every case
asserts its exit code, one line on stderr, and that the files that existed are unchanged.
"""

import errno
import fcntl
import json
import os
import pathlib
import signal
import socket
import subprocess
import sys
import time

import pytest

from jaxcilia import _io
from jaxcilia.cli import main
from jaxcilia.errors import EXIT_BAD_INPUT, EXIT_FAILED, InputError

from test_output_safety import COHORT, TINY_FIT, TRACE, _digest, _run, small_fs  # noqa: F401 (fixture)

ROOT = pathlib.Path(__file__).resolve().parent.parent
TIMEOUT_S = 240


# --- links inside an output folder -----------------------------------------------------------


@pytest.fixture
def linked_figures(tmp_path):
    """A jaxcilia folder `out` whose marker lists figures/a.png, with `out/figures` a link to a
    user's folder holding a.png and notes.txt."""
    user = tmp_path / "user"
    user.mkdir()
    (user / "a.png").write_bytes(b"the user's figure")
    (user / "notes.txt").write_text("lab book\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("ours\n")
    (out / _io.MARKER).write_text(json.dumps({"written_by": "jaxcilia", "files": ["figures/a.png", "old.txt"]}))
    (out / "figures").symlink_to(user, target_is_directory=True)
    return out, user


def test_force_deletes_nothing_through_a_link_in_the_folder(linked_figures, tmp_path):
    out, user = linked_figures
    before = _digest(user)
    with _io.claim(out, True, folder=True), _io.atomic_dir(out, True) as tmp:
        (tmp / "new.txt").write_text("new\n")
    assert _digest(user) == before
    assert sorted(p.name for p in out.iterdir()) == [_io.MARKER, "figures", "new.txt"]
    assert (out / "figures").is_symlink()


def test_force_writes_nothing_through_a_link_in_the_folder(linked_figures):
    out, user = linked_figures
    before = _digest(user)
    with pytest.raises(InputError, match="a link in the way"):
        with _io.claim(out, True, folder=True), _io.atomic_dir(out, True) as tmp:
            (tmp / "figures").mkdir()
            (tmp / "figures" / "a.png").write_bytes(b"new figure")
    assert _digest(user) == before and (out / "old.txt").read_text() == "ours\n"


def test_a_listed_file_that_is_a_link_is_neither_replaced_nor_removed(tmp_path):
    user = tmp_path / "precious.txt"
    user.write_text("keep\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / _io.MARKER).write_text(json.dumps({"written_by": "jaxcilia", "files": ["a.txt", "b.txt"]}))
    (out / "a.txt").symlink_to(user)
    (out / "b.txt").symlink_to(user)
    with _io.atomic_dir(out, True) as tmp:
        (tmp / "c.txt").write_text("c\n")
    assert user.read_text() == "keep\n" and (out / "a.txt").is_symlink() and (out / "b.txt").is_symlink()
    with pytest.raises(InputError, match="a link in the way"), _io.atomic_dir(out, True) as tmp:
        (tmp / "a.txt").write_text("a\n")
    assert user.read_text() == "keep\n" and (out / "a.txt").is_symlink()


def test_analyze_plots_force_keeps_the_files_behind_a_link(linked_figures, tmp_path, capsys):
    """The issue's case: `analyze --plots DIR --force` into a jaxcilia folder whose marker lists
    figures/* (a fit's), DIR/figures a link to a user's folder."""
    out, user = linked_figures
    before = _digest(user)
    assert main(["analyze", str(TRACE), "-o", str(tmp_path / "c.csv"), "--plots", str(out), "--force"]) == 0
    assert _digest(user) == before and (out / "figures").is_symlink() and (out / f"{TRACE.stem}.png").is_file()


# --- every OS error on an output path is one line, exit 1 ----------------------------------


@pytest.mark.parametrize("case", ["parent-is-a-file", "name-too-long", "parent-of-parent-is-a-file"])
def test_paths_the_system_cannot_hold_are_one_line(case, tmp_path, capsys):
    (tmp_path / "afile").write_text("a user's file\n")
    output = {"parent-is-a-file": tmp_path / "afile" / "c.csv",
              "name-too-long": tmp_path / ("c" * 300 + ".csv"),
              "parent-of-parent-is-a-file": tmp_path / "afile" / "x" / "c.csv"}[case]
    before = _digest(tmp_path)
    _run(["analyze", TRACE, "-o", output], capsys, EXIT_FAILED, "cannot write")
    assert _digest(tmp_path) == before and sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_full_disk_on_the_plots_folder_names_that_folder(small_fs, tmp_path, capsys):  # noqa: F811
    with open(small_fs / "filler", "wb", buffering=0) as fh, pytest.raises(OSError, match="No space left"):
        while True:  # a user's file fills the disk
            fh.write(b"x" * 4096)
    before = _digest(small_fs)
    line = _run(["analyze", TRACE, "-o", tmp_path / "cohort.csv", "--plots", small_fs / "plots"], capsys, 1,
                "No space left on device")
    assert str(small_fs / "plots") in line and "cohort.csv" not in line
    assert not (tmp_path / "cohort.csv").exists() and _digest(small_fs) == before
    assert [p.name for p in small_fs.iterdir()] == ["filler"]


# --- a killed run's lock blocks nothing ----------------------------------------------------

HOLDER = r"""
import sys, time
from jaxcilia import _io
with _io.claim(sys.argv[1], False):
    print("held", flush=True)
    time.sleep(600)
"""


def test_a_killed_run_leaves_no_lock_that_blocks_the_next(tmp_path):
    target = tmp_path / "c.csv"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(target)], stdout=subprocess.PIPE, text=True,
                              env=os.environ | {"PYTHONPATH": str(ROOT)})
    try:
        assert holder.stdout.readline() == "held\n"
        with pytest.raises(InputError, match=f"in use by another jaxcilia run \\(pid {holder.pid} on "):
            with _io.claim(target, False):
                pass
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert (tmp_path / ".c.csv.jaxcilia-lock").exists()  # SIGKILL runs no cleanup
    with _io.claim(target, False), _io.atomic_file(target) as fh:
        fh.write("x\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.csv"]


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


@pytest.fixture
def no_flock(monkeypatch):
    """A file system without `flock` (some network and FUSE mounts)."""
    def refuse(fd, op):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(fcntl, "flock", refuse)


def test_without_flock_a_dead_holder_on_this_host_is_stale(no_flock, tmp_path):
    target = tmp_path / "c.csv"
    (tmp_path / ".c.csv.jaxcilia-lock").write_text(f"jaxcilia-lock pid={_dead_pid()} host={socket.gethostname()}\n")
    with _io.claim(target, False), _io.atomic_file(target) as fh:
        fh.write("x\n")
        assert (tmp_path / ".c.csv.jaxcilia-lock").read_text() == f"jaxcilia-lock pid={os.getpid()} host={socket.gethostname()}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.csv"]


@pytest.mark.parametrize("holder", ["alive-here", "other-host", "not-ours"])
def test_without_flock_a_live_or_unknown_holder_blocks(no_flock, holder, tmp_path):
    lock = tmp_path / ".c.csv.jaxcilia-lock"
    lock.write_text({"alive-here": f"jaxcilia-lock pid={os.getppid()} host={socket.gethostname()}\n",
                     "other-host": f"jaxcilia-lock pid={_dead_pid()} host=not-{socket.gethostname()}\n",
                     "not-ours": "a user's file\n"}[holder])
    before = lock.read_text()
    with pytest.raises(InputError, match="output in use"), _io.claim(tmp_path / "c.csv", False):
        pass
    assert lock.read_text() == before and not (tmp_path / "c.csv").exists()


# --- multi-process configuration is checked before joining ---------------------------------

BAD_ENVIRONMENTS = {
    "id-not-below-count": ({"JAX_COORDINATOR_ADDRESS": "127.0.0.1:1", "JAX_NUM_PROCESSES": "2", "JAX_PROCESS_ID": "2"},
                           "JAX_PROCESS_ID=2: must be below JAX_NUM_PROCESSES=2"),
    "zero-count": ({"JAX_COORDINATOR_ADDRESS": "127.0.0.1:1", "JAX_NUM_PROCESSES": "0", "JAX_PROCESS_ID": "0"},
                   "JAX_NUM_PROCESSES='0': must be ≥ 1"),
    "negative-count": ({"JAX_COORDINATOR_ADDRESS": "127.0.0.1:1", "JAX_NUM_PROCESSES": "-2", "JAX_PROCESS_ID": "0"},
                       "JAX_NUM_PROCESSES='-2'"),
    "negative-id": ({"JAX_COORDINATOR_ADDRESS": "127.0.0.1:1", "JAX_NUM_PROCESSES": "2", "JAX_PROCESS_ID": "-1"},
                    "JAX_PROCESS_ID='-1'"),
    "id-without-coordinator": ({"JAX_NUM_PROCESSES": "2", "JAX_PROCESS_ID": "1"},
                               "JAX_NUM_PROCESSES is set but JAX_COORDINATOR_ADDRESS is not"),
    "coordinator-without-count": ({"JAX_COORDINATOR_ADDRESS": "127.0.0.1:1"}, "JAX_NUM_PROCESSES and JAX_PROCESS_ID"),
    "address-without-port": ({"JAX_COORDINATOR_ADDRESS": "localhost", "JAX_NUM_PROCESSES": "2", "JAX_PROCESS_ID": "0"},
                             "must be HOST:PORT"),
    "lone-slurm": ({"SLURM_STEP_NUM_TASKS": "4"}, "not an srun step"),
    "lone-ompi": ({"OMPI_COMM_WORLD_SIZE": "2"}, "not an Open MPI job"),
    "bad-join-timeout": ({"JAXCILIA_JOIN_TIMEOUT_S": "ten"}, "JAXCILIA_JOIN_TIMEOUT_S='ten': must be an integer"),
    "zero-heartbeat": ({"JAXCILIA_HEARTBEAT_TIMEOUT_S": "0"}, "JAXCILIA_HEARTBEAT_TIMEOUT_S='0'"),
}


@pytest.mark.parametrize("case", sorted(BAD_ENVIRONMENTS))
def test_a_bad_multiprocess_environment_is_refused_before_joining(case, tmp_path):
    extra, message = BAD_ENVIRONMENTS[case]
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COORD", "JAX_NUM", "JAX_PROCESS", "SLURM_",
                                                                    "OMPI_", "JAXCILIA_JOIN", "JAXCILIA_HEART"))}
    done = subprocess.run([sys.executable, "-m", "jaxcilia", "fit", str(COHORT), "-o", "out", *TINY_FIT],
                          cwd=tmp_path, env=env | extra | {"PYTHONPATH": str(ROOT)}, capture_output=True, text=True,
                          timeout=TIMEOUT_S)
    assert done.returncode == EXIT_BAD_INPUT, done.stderr[-1500:]
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith("jaxcilia: error: ") and message in line, line
    assert list(tmp_path.iterdir()) == []


# --- simulate dpd: ranks and launcher; checkpoint side files; no bar off a terminal ----------

from jaxcilia import lammps  # noqa: E402 (importable without LAMMPS; runs need it)
DPD = ["simulate", "dpd", "--samples", "20", "--every", "5", "--segments", "2", "--length-um", "3"]


def _has_lammps() -> bool:
    try:
        lammps.lammps_instance().close()
    except InputError:
        return False
    return True


needs_lammps = pytest.mark.skipif(not _has_lammps(), reason="LAMMPS not available")


@needs_lammps
@pytest.mark.parametrize("case", ["ranks", "launcher"])
def test_ranks_and_launcher_that_cannot_run_are_one_line(case, tmp_path, capsys):
    args, name = {"ranks": (["--ranks", "1000"], "1000 ranks on the"),
                  "launcher": (["--ranks", "2", "--launcher", "no-such-mpirun -np"], "no such program")}[case]
    _run([*DPD, "--engine", "lammps", "-o", tmp_path / "t.h5", "--checkpoint", tmp_path / "c.restart", *args],
         capsys, 2, name)
    assert list(tmp_path.iterdir()) == []


@needs_lammps
@pytest.mark.parametrize("force", [False, True])
def test_checkpoint_side_files_jaxcilia_did_not_write_are_kept(force, tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    for name in ("c.restart.tmp", "c.restart.data", "c.restart.tips.0.txt", "c.restart.log"):
        (run / name).write_text(f"the user's {name}\n")
    before = _digest(tmp_path)
    _run([*DPD, "--engine", "lammps", "-o", tmp_path / "t.h5", "--checkpoint", run / "c.restart",
          *(["--force"] if force else [])], capsys, 2, "not written by jaxcilia")
    assert _digest(tmp_path) == before and sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    assert len(list(run.iterdir())) == 4


@needs_lammps
def test_checkpoint_side_files_jaxcilia_wrote_need_force_and_are_then_replaced(tmp_path, capsys):
    ckpt = tmp_path / "c.restart"
    args = [*DPD, "--engine", "lammps", "-o", tmp_path / "t.h5", "--checkpoint", ckpt]
    assert main([str(a) for a in args]) == 0
    written = sorted(p.name for p in tmp_path.iterdir())
    assert "c.restart.data" in written and "c.restart.tips.0.txt" in written
    assert not any(n.endswith((".tmp", ".jaxcilia-tmp", ".jaxcilia-lock")) for n in written), written
    ckpt.unlink()  # the restart file gone, its side files still there
    capsys.readouterr()
    before = _digest(tmp_path)
    _run([*args[:-2], "-o", tmp_path / "u.h5", "--checkpoint", ckpt], capsys, 2, "pass --force")
    assert _digest(tmp_path) == before
    assert main([str(a) for a in [*args, "--force"]]) == 0
    assert ckpt.exists() and sorted(p.name for p in tmp_path.iterdir()) == written


@pytest.mark.parametrize("engine", ["jax", *(["lammps"] if _has_lammps() else [])])
@pytest.mark.parametrize("flag", ["0", None])
def test_simulate_dpd_draws_no_bar_off_a_terminal(engine, flag, tmp_path, capfd, monkeypatch):
    if flag is None:
        monkeypatch.delenv("JAXCILIA_PROGRESS", raising=False)
    else:
        monkeypatch.setenv("JAXCILIA_PROGRESS", flag)
    assert main([*DPD, "--engine", engine, "-o", str(tmp_path / "t.h5")]) == 0
    err = capfd.readouterr().err
    assert "sample/s" not in err and "it/s" not in err and "%|" not in err, err


# --- report checks the cohort stored in posterior.nc ----------------------------------------


@pytest.fixture(scope="module")
def fit_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("fit") / "fit"
    assert main(["fit", str(COHORT), "-o", str(out), *TINY_FIT, "--quiet"]) in (0, 3)
    return out


def _edited(fit_folder, tmp_path, edit) -> pathlib.Path:
    import arviz as az

    folder = tmp_path / "edited"
    folder.mkdir()
    (folder / "lsq.csv").write_bytes((fit_folder / "lsq.csv").read_bytes())
    idata = az.from_netcdf(str(fit_folder / "posterior.nc"), engine="h5netcdf")
    meta = json.loads(idata.posterior.attrs["jaxcilia"])
    lines = meta["cohort_csv"].splitlines(keepends=True)
    meta["cohort_csv"] = "".join(edit(lines))
    idata.posterior.attrs["jaxcilia"] = json.dumps(meta)
    idata.to_netcdf(str(folder / "posterior.nc"), engine="h5netcdf")
    return folder


def _set(lines, column, value, row=1):
    """The CSV `lines` with `column` of data row `row` set to `value`."""
    cells = lines[row].rstrip("\n").split(",")
    cells[lines[0].rstrip("\n").split(",").index(column)] = value
    return [*lines[:row], ",".join(cells) + "\n", *lines[row + 1:]]


EDITS = {
    "row-dropped": lambda lines: lines[:-1],
    "row-added": lambda lines: [*lines, *_set(lines, "cilium_id", "extra", row=len(lines) - 1)[-1:]],
    "cilium-renamed": lambda lines: _set(lines, "cilium_id", "renamed"),
    "rows-reordered": lambda lines: [lines[0], *lines[:0:-1]],
    "treatment-changed": lambda lines: _set(lines, "treatment", lines[-1].split(",")[1]),
    "length-edited": lambda lines: _set(lines, "length_um", "9.5"),
    "msd-edited": lambda lines: _set(lines, "msd_inf_um2", "0.002"),
}


@pytest.mark.parametrize("case", sorted(EDITS))
def test_report_refuses_an_edited_stored_cohort_naming_the_file(case, fit_folder, tmp_path, capsys):
    folder = _edited(fit_folder, tmp_path, EDITS[case])
    before = _digest(folder)
    _run(["report", folder], capsys, 2, f"{folder / 'posterior.nc'}: the stored cohort")
    assert _digest(folder) == before and not (folder / "report.html").exists()


def test_report_of_an_unedited_fit_still_renders(fit_folder, tmp_path, capsys):
    folder = _edited(fit_folder, tmp_path, lambda lines: lines)
    assert main(["report", str(folder), "-o", str(tmp_path / "r.html")]) in (0, 3)
    assert (tmp_path / "r.html").exists()


# --- scale: the convergence gates skip what a monotone transform repeats ---------------------


def test_convergence_gates_equal_those_of_every_variable():
    """`X` = exp(`log_X`) and `log10_X` have the rank R̂ and ESS of `log_X`: the gates over the
    kept variables equal arviz's over all of them (per-cilium lengths included), at half the cost."""
    import arviz as az
    import numpy as np

    from jaxcilia.inference import diagnostics

    rng = np.random.default_rng(3)
    log_k = rng.standard_normal((2, 200)) + 0.3 * np.arange(2)[:, None]
    log_L = rng.standard_normal((2, 200, 50)) * np.linspace(0.1, 2, 50) + np.linspace(0, 1, 50)
    log_L[1, :, 7] += 0.4  # the worst cilium
    post = {"log_k": log_k, "k": np.exp(log_k), "log10_k": log_k / np.log(10), "log_length_true_um": log_L,
            "length_true_um": np.exp(log_L)}
    idata = az.from_dict(posterior=post, sample_stats={"diverging": np.zeros((2, 200), bool),
                                                       "energy": rng.standard_normal((2, 200))},
                         dims={"log_length_true_um": ["cilium"], "length_true_um": ["cilium"]})
    assert diagnostics._sampled(idata) == ["log_k", "log_length_true_um"]
    checks = {c.name: c.value for c in diagnostics.convergence_checks(idata)}
    every = list(post)
    assert checks["r_hat"] == pytest.approx(max(float(v.max()) for v in az.rhat(idata, var_names=every, method="rank").values()))
    assert checks["ess_bulk"] == pytest.approx(min(float(v.min()) for v in az.ess(idata, var_names=every, method="bulk").values()))
    assert checks["ess_tail"] == pytest.approx(min(float(v.min()) for v in az.ess(idata, var_names=every, method="tail").values()))
