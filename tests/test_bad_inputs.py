"""The bad-input corpus (tests/data/bad/) through the CLI: exit 2, one line naming the
file/row/field, and no output written (issue 8)."""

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
]


def _one_line_error(capsys, must_name: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if line.startswith("jaxcilia: error:")]
    assert len(errors) == 1, err
    assert must_name in errors[0], errors[0]
    return errors[0]


@pytest.mark.parametrize("name, field", ANALYZE, ids=[a[0] for a in ANALYZE])
def test_analyze_refuses(name, field, tmp_path, capsys):
    out = tmp_path / "cohort.csv"
    assert main(["analyze", str(BAD / name), "-o", str(out)]) == 2
    line = _one_line_error(capsys, field)
    assert name in line
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_analyze_refuses_tdms_missing_channels(tmp_path, capsys):
    for f in ("missing_channels.tdms", "missing_channels_manifest.csv"):
        shutil.copy(BAD / f, tmp_path / f)
    out = tmp_path / "out" / "cohort.csv"
    assert main(["analyze", "--manifest", str(tmp_path / "missing_channels_manifest.csv"), "-o", str(out)]) == 2
    line = _one_line_error(capsys, "channels")
    assert "missing_channels.tdms" in line
    assert not out.parent.exists()


@pytest.mark.parametrize("name, extra, field", FIT, ids=[f[0] for f in FIT])
def test_fit_refuses(name, extra, field, tmp_path, capsys):
    out = tmp_path / "fit"
    code = main(["fit", str(BAD / name), "-o", str(out), "--chains", "1", "--warmup", "10", "--samples", "10", *extra])
    assert code == 2
    line = _one_line_error(capsys, field)
    assert name in line
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_existing_output_needs_force(tmp_path, capsys):
    out = tmp_path / "cohort.csv"
    out.write_text("precious\n")
    assert main(["analyze", str(BAD / "nan_samples.h5"), "-o", str(out)]) == 2
    _one_line_error(capsys, "--force")
    assert out.read_text() == "precious\n"
