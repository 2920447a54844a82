"""The bad-input corpus (tests/data/bad/) through the CLI: exit 2, exactly one line on stderr
naming the file/row/field (or option), no output written, every input byte-identical (issues 8, 14).
Output safety, signals, locks and full or read-only disks: test_output_safety.py."""

import hashlib
import pathlib
import shutil

import pytest

from jaxcilia.cli import main

BAD = pathlib.Path(__file__).resolve().parent / "data" / "bad"

ANALYZE = [
    ("nan_samples.h5", "qpd"),
    ("inf_samples.h5", "qpd"),
    ("zero_quadrant_sum.h5", "quadrant sum"),
    ("truncated.h5", "truncated.h5"),
    ("missing_sample_rate.h5", "sample_rate_hz"),
    ("constant_trace.h5", "axis x is constant"),
    ("positions_in_nm.h5", "looks like nm"),
    ("sensitivity_in_nm.h5", "qpd_sensitivity_um looks like nm"),
    ("length_in_nm.h5", "looks like nm"),
    ("temperature_in_kelvin.h5", "looks like kelvin"),
    ("sample_rate_absurd.h5", "sample_rate_hz = 1e+12"),
    ("sample_rate_in_khz.h5", "looks like kHz"),
]
FIT = [
    ("empty.csv", [], "empty.csv"),
    ("length_negative.csv", [], "length_um"),
    ("length_zero.csv", [], "length_um"),
    ("length_text.csv", [], "length_um"),
    ("duplicate_ids.csv", [], "cilium_id"),
    ("one_cilium_group.csv", [], "hif_inhibitor"),
    ("msd_in_nm2.csv", [], "msd_inf_um2"),
    ("unknown_reference.csv", ["--reference", "vehicle"], "vehicle"),
    ("length_in_nm.csv", [], "looks like nm"),
    ("treatment_case.csv", [], "differ only in case"),
    ("trace_listed_twice.csv", [], "listed twice"),
    ("good_cohort.csv", ["--reference", "Untreated"], "did you mean --reference 'untreated'"),
]
FIT_OPTIONS = [  # on a valid cohort: refused before any sampling
    (["--chains", "1"], "--chains"),
    (["--samples", "3"], "--samples"),
    (["--warmup", "0"], "--warmup"),
    (["--seed", "-1"], "--seed"),
    (["--msd-error", "10"], "looks like a percentage"),
    (["--msd-error", "-0.1"], "--msd-error"),
    (["--length-sigma-um", "300"], "looks like nm"),
    (["--model", "shel"], "--model"),
    (["--chains", "four"], "--chains"),
    (["--no-such-option"], "--no-such-option"),
]
ANALYZE_OPTIONS = [
    (["--window-tau", "0"], "--window-tau"),
    (["--window-tau", "1e9"], "--window-tau"),
    (["--alpha-diode", "2"], "--alpha-diode"),
    (["--f-diode-hz", "-1"], "--f-diode-hz"),
    (["--detrend", "9"], "--detrend"),
    (["--seed", "-3"], "--seed"),
    (["--axis", "z"], "axis"),
    (["--model", "ballistic"], "model"),
    (["--se-method", "jackknife"], "se-method"),
    (["--window-tau", "ten"], "--window-tau"),
]
SIMULATE_OPTIONS = [
    (["langevin", "--temperature-c", "310"], "looks like kelvin"),
    (["langevin", "--length-um", "5000"], "looks like nm"),
    (["beam", "--sample-rate-hz", "10"], "looks like kHz"),
    (["dpd", "--basal-body-temperature-K", "39"], "looks like °C"),
    (["dpd", "--length-um", "5000"], "looks like nm"),
    (["dpd", "--k-T-pN-per-um", "15500"], "looks like pN/m"),
    (["dpd", "--persistence-um", "5e8"], "looks like nm"),
    (["dpd", "--segments", "0"], "--segments"),
    (["dpd", "--ranks", "0"], "--ranks"),
    (["langevin", "--k-trap-pN-per-um", "15500"], "looks like pN/m"),
    (["langevin", "--G-over-Ez", "3"], "--g-over-ez"),  # the old spelling, named by the canonical one
    (["beam", "--qpd-sensitivity-um", "500"], "looks like nm"),
    (["beam", "--n-nodes", "100000"], "--n-nodes"),
    (["langevin", "--duration-s", "1e6"], "memory"),
]


def _one_line_error(capsys, must_name: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jaxcilia: error:"), err
    assert must_name in err[0], err[0]
    return err[0]


def _digest(folder: pathlib.Path) -> dict:
    return {p.relative_to(folder): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def corpus_unchanged():
    before = _digest(BAD)
    yield
    assert _digest(BAD) == before


@pytest.mark.parametrize("name, field", ANALYZE, ids=[a[0] for a in ANALYZE])
def test_analyze_refuses(name, field, tmp_path, capsys, corpus_unchanged):
    out = tmp_path / "cohort.csv"
    assert main(["analyze", str(BAD / name), "-o", str(out)]) == 2
    line = _one_line_error(capsys, field)
    assert name in line
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_analyze_refuses_tdms_missing_channels(tmp_path, capsys):
    for f in ("missing_channels.tdms", "missing_channels_manifest.csv"):
        shutil.copy(BAD / f, tmp_path / f)
    before = _digest(tmp_path)
    out = tmp_path / "out" / "cohort.csv"
    assert main(["analyze", "--manifest", str(tmp_path / "missing_channels_manifest.csv"), "-o", str(out)]) == 2
    line = _one_line_error(capsys, "channels")
    assert "missing_channels.tdms" in line
    assert not out.parent.exists() and _digest(tmp_path) == before


def test_analyze_refuses_labels_differing_in_case(tmp_path, capsys, corpus_unchanged):
    out = tmp_path / "cohort.csv"
    assert main(["analyze", str(BAD / "good_trace.h5"), str(BAD / "good_trace_b.h5"), "-o", str(out)]) == 2
    _one_line_error(capsys, "'Untreated' and 'untreated' differ only in case")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("twice", ["same", "spelled", "linked"])
def test_analyze_refuses_a_trace_listed_twice(twice, tmp_path, capsys, corpus_unchanged):
    first = BAD / "good_trace.h5"
    second = {"same": first, "spelled": BAD / ".." / "bad" / "good_trace.h5", "linked": tmp_path / "link.h5"}[twice]
    if twice == "linked":
        second.symlink_to(first)
    out = tmp_path / "cohort.csv"
    assert main(["analyze", str(first), str(second), "-o", str(out)]) == 2
    _one_line_error(capsys, "listed twice")
    assert not out.exists()


@pytest.mark.parametrize("options, field", ANALYZE_OPTIONS, ids=[" ".join(o) for o, _ in ANALYZE_OPTIONS])
def test_analyze_refuses_options(options, field, tmp_path, capsys, corpus_unchanged):
    out = tmp_path / "cohort.csv"
    assert main(["analyze", str(BAD / "good_trace.h5"), "-o", str(out), *options]) == 2
    _one_line_error(capsys, field)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name, extra, field", FIT, ids=[f[0] for f in FIT])
def test_fit_refuses(name, extra, field, tmp_path, capsys, corpus_unchanged):
    out = tmp_path / "fit"
    code = main(["fit", str(BAD / name), "-o", str(out), "--chains", "2", "--warmup", "10", "--samples", "10", *extra])
    assert code == 2
    line = _one_line_error(capsys, field)
    assert name in line
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("options, field", FIT_OPTIONS, ids=[" ".join(o) for o, _ in FIT_OPTIONS])
def test_fit_refuses_options(options, field, tmp_path, capsys, corpus_unchanged):
    out = tmp_path / "fit"
    args = ["fit", str(BAD / "good_cohort.csv"), "-o", str(out), "--chains", "2", "--warmup", "10", "--samples", "10"]
    assert main([*args, *options]) == 2
    _one_line_error(capsys, field)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("options, field", SIMULATE_OPTIONS, ids=[" ".join(o) for o, _ in SIMULATE_OPTIONS])
def test_simulate_refuses_implausible_options(options, field, tmp_path, capsys):
    out = tmp_path / "sim.h5"
    assert main(["simulate", options[0], "-o", str(out), *options[1:]]) == 2
    _one_line_error(capsys, field)
    assert list(tmp_path.iterdir()) == []


def test_existing_output_needs_force(tmp_path, capsys):
    out = tmp_path / "cohort.csv"
    out.write_text("precious\n")
    assert main(["analyze", str(BAD / "nan_samples.h5"), "-o", str(out)]) == 2
    _one_line_error(capsys, "--force")
    assert out.read_text() == "precious\n"
