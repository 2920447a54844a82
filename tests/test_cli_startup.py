"""The CLI starts without the heavy libraries, prints its version, and names options one way."""

import importlib.metadata
import os
import subprocess
import sys

import pytest
import typer

import jaxcilia
from jaxcilia import cli

HEAVY = ("jax", "jax_md", "arviz", "numpyro", "matplotlib", "equinox")
_PROBE = """
import sys, runpy
sys.argv = ["jaxcilia", *sys.argv[1:]]
try:
    runpy.run_module("jaxcilia", run_name="__main__")
except SystemExit:
    pass
print(sorted(m for m in {heavy!r} if m in sys.modules), file=sys.stderr)
"""


def _run(*args):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([os.path.dirname(os.path.dirname(jaxcilia.__file__)),
                                                        os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-c", _PROBE.format(heavy=HEAVY), *args], capture_output=True, text=True,
                          timeout=120, env=env)


@pytest.mark.parametrize("args", [["--help"], ["--version"], ["analyze", "--help"], ["simulate", "dpd", "--help"],
                                  ["fit", "--help"], ["calibrate", "--help"]])
def test_help_and_version_import_no_heavy_library(args):
    done = _run(*args)
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip().splitlines()[-1] == "[]", done.stderr
    if args == ["--version"]:
        assert done.stdout.strip() == f"jaxcilia {importlib.metadata.version('jaxcilia')}"


def test_import_jaxcilia_is_lazy_but_complete():
    code = "import sys, jaxcilia as jc; print(sorted(m for m in %r if m in sys.modules)); jc.fit; jc.Cilium; jc.msd" % (HEAVY,)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": os.path.dirname(os.path.dirname(jaxcilia.__file__))})
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
    for name in jaxcilia.__all__:  # every public name resolves
        assert getattr(jaxcilia, name) is not None, name
    assert set(jaxcilia.__all__) <= set(dir(jaxcilia))


def _commands():
    group = typer.main.get_command(cli.app)
    for name in ("analyze", "calibrate", "design"):
        yield name, group.commands[name]
    for name, cmd in group.commands["simulate"].commands.items():
        yield f"simulate {name}", cmd


def test_options_are_lower_case_kebab_with_one_trap_stiffness_name():
    trap = set()
    for name, cmd in _commands():
        for param in cmd.params:
            long = [o for o in param.opts if o.startswith("--")]
            if not long:
                continue
            assert long[0] == long[0].lower() and "_" not in long[0], (name, long)
            if "--k-trap-pN-per-um" in param.opts or "--k-T-pN-per-um" in param.opts:
                trap.add(long[0])
                assert {"--k-trap-pN-per-um", "--k-T-pN-per-um"} <= set(param.opts), (name, param.opts)
    assert trap == {"--k-trap-pn-per-um"}


def test_choices_are_listed_in_help(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "250")
    for args, choices in ((["analyze"], ("overdamped|inertial", "bootstrap|subsets", "x|y")),
                          (["simulate", "dpd"], ("implicit|dpd", "cell|fixed", "jax|lammps")),
                          (["simulate", "langevin"], ("rft|oseen-lamb", "h5|npz|csv|tdms")),
                          (["design"], ("classical|generalized|shell|shell-bb", "grid|laplace"))):
        assert cli.main([*args, "--help"]) == 0
        text = capsys.readouterr().out
        for choice in choices:
            assert choice in text, (args, choice)


def test_old_spellings_still_accepted(tmp_path, capsys):
    for spelling in ("--G-over-Ez", "--g-over-ez"):
        out = tmp_path / f"{spelling.strip('-')}.h5"
        assert cli.main(["simulate", "langevin", "-o", str(out), spelling, "5e-6", "--k-T-pN-per-um", "20",
                         "--duration-s", "0.05"]) == 0
    assert "wrote" in capsys.readouterr().out
    a, b = (jaxcilia.read_trace(tmp_path / f"{s}.h5") for s in ("G-over-Ez", "g-over-ez"))
    assert (a.xy_um == b.xy_um).all()


def test_progress_on_stderr_when_forced(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("JAXCILIA_PROGRESS", "1")
    assert cli.main(["simulate", "langevin", "-o", str(tmp_path / "t"), "--n-traces", "2", "--duration-s", "0.05"]) == 0
    captured = capsys.readouterr()
    assert "simulate langevin" in captured.err and "wrote" in captured.out and "manifest.csv" in captured.out
    assert "simulate langevin" not in captured.out
