"""The shared CLI options: their defaults are the parameter tree's, groups expand in place, and
a refused field of the tree is named at its option (one error format, `InputError.where`)."""

import inspect
import math
import pickle
import re

import pytest
import typer

from jaxcilia import errors, params
from jaxcilia.cli import app, main
from jaxcilia.cli._options import CiliumOptions, DetectorOptions, expand_options
from jaxcilia.solvers import Detector


def _defaults(command: str) -> dict:
    group = typer.main.get_command(app).commands["simulate"].commands[command]
    return {p.opts[0] if p.opts[0].startswith("--") else p.opts[-1]: p.default for p in group.params}


@pytest.mark.parametrize("command", ["langevin", "beam"])
def test_simulate_defaults_are_the_trees(command):
    """Each shown default equals the leaf a default `Cilium`/`Detector` holds (an independent read)."""
    c, d, shown = params.Cilium(), Detector(), _defaults(command)
    tree = {
        "--length-um": c.geometry.length_um, "--k-trap-pn-per-um": c.trap.k_T_pN_per_um,
        "--theta-bb-um4-per-pn": c.basal_body.theta_bb_um4_per_pN, "--g-over-ez": c.shell.G_over_Ez,
        "--j-pn-um-per-rad": c.basal_body.J_pN_um_per_rad, "--temperature-c": c.fluid.temperature_K - 273.15,
        "--qpd-sensitivity-um": d.sensitivity_um, "--sum-volts": d.sum_volts, "--noise-volts-rms": d.noise_volts_rms,
        "--diode-f3db-hz": d.bandwidth_hz, "--adc-bits": d.adc_bits, "--adc-range-volts": d.adc_range_volts,
    }
    if command == "beam":
        tree["--alpha-pn-um-per-rad2"] = c.basal_body.alpha_pN_um_per_rad2
    for option, leaf in tree.items():
        assert math.isclose(shown[option], float(leaf), rel_tol=1e-12) or shown[option] == float(leaf), option
    assert shown["--drag-per-length-pn-s-per-um2"] is None and c.drag_per_length_pN_s_per_um2 is None


def test_other_commands_share_the_trap_default():
    k = float(params.Trap().k_T_pN_per_um)
    group = typer.main.get_command(app)
    for cmd in (group.commands["design"], group.commands["simulate"].commands["dpd"]):
        (trap,) = [p for p in cmd.params if "--k-trap-pn-per-um" in p.opts]
        assert trap.default == k


def test_groups_expand_in_place_and_come_back_as_one_object():
    seen = {}

    @expand_options
    def command(first: int = 1, cilium: CiliumOptions = CiliumOptions(length_um=8.0), last: int = 2,
                detector: DetectorOptions = DetectorOptions()):
        seen.update(first=first, cilium=cilium, last=last, detector=detector)

    names = list(inspect.signature(command).parameters)
    assert names == ["first", "length_um", "k_trap", "theta_bb", "g_over_ez", "j_rot", "last",
                     "sensitivity", "sum_volts", "noise", "f3db", "adc_bits", "adc_range"]
    assert inspect.signature(command).parameters["length_um"].default == 8.0
    values = {n: p.default for n, p in inspect.signature(command).parameters.items()}
    command(**{**values, "k_trap": 3.0})
    assert seen["cilium"] == CiliumOptions(length_um=8.0, k_trap=3.0) and seen["detector"] == DetectorOptions()
    assert (seen["first"], seen["last"]) == (1, 2)

    with pytest.raises(TypeError, match="repeats"):
        @expand_options
        def clash(length_um: float = 1.0, cilium: CiliumOptions = CiliumOptions()):
            pass


def test_input_error_has_one_format_and_survives_pickling():
    err = errors.InputError("must be positive, got -1", where="Trap.k_T_pN_per_um")
    assert str(err) == "Trap.k_T_pN_per_um: must be positive, got -1"
    outer = err.within("simulate beam: option --k-trap-pn-per-um")
    assert (outer.where, outer.message) == ("simulate beam: option --k-trap-pn-per-um: Trap.k_T_pN_per_um", err.message)
    assert str(errors.InputError("no place")) == "no place"
    back = pickle.loads(pickle.dumps(outer))
    assert (type(back), back.where, back.message) == (errors.InputError, outer.where, outer.message)
    with pytest.raises(errors.InputError) as raised:
        params.BasalBody(J_pN_um_per_rad=-1.0)
    assert raised.value.where == "BasalBody.J_pN_um_per_rad" and isinstance(raised.value, ValueError)


@pytest.mark.parametrize("option, value, field", [
    ("--j-pn-um-per-rad", "-1", "BasalBody.J_pN_um_per_rad"),
    ("--theta-bb-um4-per-pN", "-1", "BasalBody.theta_bb_um4_per_pN"),
    ("--sum-volts", "-1", "Detector.sum_volts"),
])
def test_a_refused_field_is_named_at_its_option(option, value, field, tmp_path, capsys):
    out = tmp_path / "t.h5"
    assert main(["simulate", "langevin", "-o", str(out), option, value, "--duration-s", "0.01"]) == errors.EXIT_BAD_INPUT
    (line,) = capsys.readouterr().err.strip().splitlines()
    canonical = option.lower()
    assert line.startswith(f"jaxcilia: error: simulate langevin: option {canonical}: {field}: must be"), line
    assert not out.exists()


def _commands(command, path=()):
    yield path
    for name, sub in getattr(command, "commands", {}).items():
        yield from _commands(sub, (*path, name))


@pytest.mark.parametrize("path", list(_commands(typer.main.get_command(app))), ids=" ".join)
def test_help_shows_no_type_for_a_plain_flag(path, capsys, monkeypatch):
    """`--force`, `--help` and the other flags take no value: their --help row has no `<bool>`, while
    an option with a value keeps its type."""
    monkeypatch.setenv("COLUMNS", "200")
    assert main([*path, "--help"]) == 0
    out = capsys.readouterr().out
    assert "--help" in out and "<bool>" not in out
    if path and path != ("simulate",):  # a command's typed options still say <int>, <float>, <path>…
        assert re.search(r"<(int|float|text|path|file)[^>]*>", out), out
