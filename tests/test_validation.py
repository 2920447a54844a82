"""Issue 30, inputs: one check of every numeric input (`jaxcilia._validate`, the ranges of
`_plausible`), lab files as labs save them, calibration tables and calibrated results within
plausible traps, and Bluelake files as pylake's own tests write them — through the Python API
(`InputError` naming the argument or field) and the CLI (exit 2, one line, nothing written).
The files are tests/data/bad/ (`make_corpus.issue30`)."""

import codecs

import numpy as np
import pandas as pd
import pytest

import jaxcilia as jc
from jaxcilia.cli import main
from jaxcilia.errors import InputError
from jaxcilia.traces import read_manifest
from test_bad_inputs import BAD, _one_line_error, corpus_unchanged  # noqa: F401  (a fixture)

RNG = np.random.default_rng(0)
XY = RNG.normal(0.0, 0.02, (500, 2))
_nan = XY.copy()
_nan[17, 1] = np.nan

MSD_REFUSED = [
    ("nan", _nan, "1 non-finite sample(s) (NaN/inf), first at sample 17, column 1"),
    ("inf", np.where(np.arange(500)[:, None] == 3, np.inf, XY), "first at sample 3"),
    ("complex", XY + 1j * XY, "complex"),
    ("complex-zero-imaginary", XY.astype(np.complex128), "complex"),
    ("bool", XY > 0, "boolean"),
    ("text", np.array([["1", "2"], ["3", "4"]]), "not numeric"),
    ("one-sample", XY[:1], "at least 2 samples, has 1"),
    ("one-sample-1d", XY[:1, 0], "at least 2 samples, has 1"),
    ("empty", np.zeros((0, 2)), "at least 2 samples, has 0"),
    ("transposed", RNG.normal(0.0, 0.02, (2, 5000)), "looks transposed"),
    ("3-d", XY[None], "shape (1, 500, 2)"),
]


@pytest.mark.parametrize("name, r, message", MSD_REFUSED, ids=[c[0] for c in MSD_REFUSED])
def test_msd_refuses_bad_positions_naming_the_argument(name, r, message):
    with pytest.raises(InputError, match="^msd: argument r: ") as err:
        jc.msd(r, 1e4)
    assert message in str(err.value)


@pytest.mark.parametrize("kwargs, message", [
    ({"sample_rate_hz": 0.0}, "positive"), ({"sample_rate_hz": -1e4}, "positive"),
    ({"sample_rate_hz": float("nan")}, "positive"), ({"sample_rate_hz": True}, "boolean"),
    ({"sample_rate_hz": None}, "required"),
    ({"sample_rate_hz": 1e4, "lags": [1, 500]}, "0 … 499"), ({"sample_rate_hz": 1e4, "lags": [-1]}, "0 … 499"),
    ({"sample_rate_hz": 1e4, "lags": [True]}, "integer"), ({"sample_rate_hz": 1e4, "lags": []}, "non-empty"),
])
def test_msd_refuses_bad_rates_and_lags(kwargs, message):
    argument = "lags" if "lags" in kwargs else "sample_rate_hz"
    with pytest.raises(InputError, match=f"^msd: argument {argument}: .*{message}"):
        jc.msd(XY, **kwargs)


@pytest.mark.parametrize("value, message", [(1e4 + 0j, "complex"), ("1e4", "not numeric"), (None, "missing"),
                                            (np.array([1.0, 2.0]), "one number expected")])
def test_a_scalar_argument_is_one_real_number(value, message):
    """What the type hints already refuse under the test suite's beartype, checked at run time too."""
    from jaxcilia import _validate

    with pytest.raises(InputError, match=f"^f: argument x: {message}"):
        _validate.number("f", "argument x", value)
    with pytest.raises(InputError, match="whole numbers"):
        _validate.lags("f", "argument lags", [1.5], 10)


def test_msd_at_the_smallest_sizes_is_the_definition():
    two = jc.msd(np.array([0.0, 0.3]), 2.0)
    np.testing.assert_allclose(two.msd_um2, [0.0, 0.09], atol=1e-15)
    np.testing.assert_allclose(two.lag_s, [0.0, 0.5])
    square = np.array([[0.0, 1.0, 2.0], [1.0, 1.0, 0.0], [3.0, 0.0, 2.0]])  # N = d = 3: not transposed
    r = jc.msd(square, 1.0, lags=[1, 2])
    direct = [np.mean((square[k:] - square[:-k]) ** 2, axis=0) for k in (1, 2)]
    np.testing.assert_allclose(r.msd_um2, direct, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("key, data, message", [
    ("qpd", np.ones((100, 4)) + 1j, "complex"),
    ("xy_um", (XY + 0j), "complex"),
    ("xy_um", XY.T, "looks transposed"),
    ("xysum", np.ones((3, 100)), "looks transposed"),
    ("xy_um", XY[:1], "at least 2 samples"),
    ("xy_um", _nan, "non-finite"),
])
def test_write_trace_refuses_bad_samples(key, data, message, tmp_path):
    out = tmp_path / "t.h5"
    with pytest.raises(InputError, match=f"field {key}: .*{message}"):
        jc.write_trace(out, **{key: data}, metadata={"sample_rate_hz": 1e4, "qpd_sensitivity_um": 0.5})
    assert not out.exists()


@pytest.mark.parametrize("metadata, message", [
    ({"sample_rate_hz": True}, "boolean"), ({"sample_rate_hz": 1e4 + 1j}, "complex"),
    ({"sample_rate_hz": 1e4, "length_um": np.array([5.0, 6.0])}, "one number"),
])
def test_write_trace_refuses_bad_metadata_numbers(metadata, message, tmp_path):
    with pytest.raises(InputError, match=message):
        jc.write_trace(tmp_path / "t.h5", xy_um=XY, metadata=metadata)


def test_read_trace_refuses_complex_and_transposed_files():
    with pytest.raises(InputError, match="complex_samples.h5: field qpd: complex"):
        jc.read_trace(BAD / "complex_samples.h5")
    with pytest.raises(InputError, match=r"transposed_positions.h5: field xy_um: shape \(2, 2000\) looks transposed"):
        jc.read_trace(BAD / "transposed_positions.h5")


# --- lab files: encodings, line ends, duplicated columns ---------------------------------------

@pytest.mark.parametrize("name", ["lab_manifest_excel.csv", "lab_manifest_latin1.csv"])
def test_manifests_saved_by_excel_are_read(name):
    (row,) = read_manifest(BAD / name)
    assert row["treatment"] == "Kontrolle µ-Gruppe é" and row["cilium_id"] == "k1"
    assert row["sample_rate_hz"] == "10000" and row["trace_file"] == str(BAD / "good_trace.h5")


@pytest.mark.parametrize("encoding", ["utf-16", "utf-8-sig"])
def test_manifest_encodings_with_a_byte_order_mark(encoding, tmp_path):
    (tmp_path / "m.csv").write_bytes("trace_file,cilium_id,treatment,length_um,sample_rate_hz\r\n"
                                     "a.h5,c1,Gruppe ü,5,10000\r".encode(encoding))  # a lone CR ends the last row
    assert read_manifest(tmp_path / "m.csv")[0]["treatment"] == "Gruppe ü"


def test_a_table_that_is_no_text_names_the_encoding(tmp_path):
    (tmp_path / "m.csv").write_bytes("trace_file,cilium_id\n".encode("utf-16-le"))  # no byte-order mark
    with pytest.raises(InputError, match="NUL bytes.*UTF-16"):
        read_manifest(tmp_path / "m.csv")
    (tmp_path / "b.csv").write_bytes(codecs.BOM_UTF8 + "trace_file,é\n".encode("latin-1"))
    with pytest.raises(InputError, match="UTF-8 byte-order mark but is not UTF-8"):
        read_manifest(tmp_path / "b.csv")


@pytest.mark.parametrize("name", ["lab_cohort_excel.csv", "lab_cohort_latin1.csv"])
def test_cohorts_saved_by_excel_are_read(name):
    cohort = jc.read_cohort(BAD / name)
    assert cohort.groups == ("untreated", "Taxol-behandelt ä") and len(cohort.length_um) == 6
    np.testing.assert_array_equal(cohort.length_um, [3.0, 4.0, 5.0] * 2)


def test_duplicated_columns_are_refused_everywhere():
    with pytest.raises(InputError, match="column 'length_um' appears twice in the header \\(columns 3 and 6\\)"):
        jc.read_cohort(BAD / "cohort_duplicated_column.csv")
    table = pd.read_csv(BAD / "good_cohort.csv")
    with pytest.raises(InputError, match="^cohort: column 'length_um' appears twice"):
        jc.read_cohort(pd.concat([table, table[["length_um"]]], axis=1))
    with pytest.raises(InputError, match="lab_manifest_duplicated_column.csv: column 'length_um' appears twice"):
        read_manifest(BAD / "lab_manifest_duplicated_column.csv")
    with pytest.raises(InputError, match="trace_duplicated_column.csv: column 'x_um' appears twice"):
        jc.read_trace(BAD / "trace_duplicated_column.csv", {"sample_rate_hz": 1e4})
    with pytest.raises(InputError, match="calibration_duplicated_column.csv: column 'k_T_pN_per_um' appears twice"):
        jc.analysis.read_calibration(BAD / "calibration_duplicated_column.csv")


def test_a_trace_csv_with_a_byte_order_mark_is_read():
    trace = jc.read_trace(BAD / "lab_trace_bom.csv", {"sample_rate_hz": 1e4})
    np.testing.assert_array_equal(trace.xy_um, jc.read_trace(BAD / "good_trace.h5").xy_um)


# --- cohort temperatures -------------------------------------------------------------------------

@pytest.mark.parametrize("name, message", [
    ("cohort_temperature_in_kelvin.csv", "line 2: temperature_c = 312.15 is implausible .*looks like kelvin"),
    ("cohort_temperature_text.csv", "line 6: temperature_c: not a number"),
])
def test_read_cohort_refuses_bad_temperatures(name, message):
    with pytest.raises(InputError, match=message):
        jc.read_cohort(BAD / name)


# --- calibration tables and calibrated results ---------------------------------------------------

def test_calibration_tables_outside_any_trap_are_refused():
    from jaxcilia.inference.fitting import read_calibration

    cohort = jc.read_cohort(BAD / "session_cohort.csv")
    with pytest.raises(InputError, match="line 2: k_T_pN_per_um = 1.55e\\+07 is implausible .*looks like pN/m"):
        read_calibration(BAD / "calibration_k_T_in_pN_per_m.csv", cohort)
    with pytest.raises(InputError, match="line 2: beta_x_um_per_V = -0.5: a detector sensitivity must be positive"):
        jc.analysis.read_calibration(BAD / "calibration_beta_negative.csv")
    with pytest.raises(InputError, match="beta_x_um_per_V = 500 is implausible .*looks like nm"):
        jc.analysis.read_calibration(BAD / "calibration_beta_in_nm.csv")


@pytest.fixture(scope="module")
def bead_table():
    return jc.calibrate([BAD / "bead_a.h5", BAD / "bead_b.h5"], bead_diameter_um=1.0, viscosity_pa_s=8.9e-4)


def test_the_corpus_beads_calibrate_to_their_trap(bead_table):
    (row,) = bead_table.to_dict("records")
    assert abs(row["k_T_pN_per_um"] - 40.0) < 5 * row["k_T_se_pN_per_um"]
    assert abs(row["beta_x_um_per_V"] - 0.6) < 5 * row["beta_x_se_um_per_V"]


@pytest.mark.parametrize("kwargs, message", [
    ({"viscosity_pa_s": 0.89}, "calibrated k_T_pN_per_um = .* implausible .*--viscosity-pa-s 0.89 looks like mPa·s"),
    ({"viscosity_pa_s": 1j}, "option --viscosity-pa-s: complex"),
    ({"viscosity_pa_s": 8.9e-4, "temperature_K": True}, "option --temperature-k: boolean"),
    ({"viscosity_pa_s": 8.9e-4, "height_um": float("nan")}, "option --height-um: must be finite"),
])
def test_calibrate_refuses_inputs_and_results_outside_any_trap(kwargs, message):
    with pytest.raises(InputError, match=message):
        jc.calibrate([BAD / "bead_a.h5"], bead_diameter_um=1.0, **kwargs)


# --- Bluelake, written as pylake's own tests write their files ------------------------------------

def test_bluelake_positions_as_time_series_and_continuous_channels():
    pytest.importorskip("lumicks.pylake")
    good = jc.read_trace(BAD / "good_trace.h5").xy_um
    series = jc.read_trace(BAD / "bluelake_time_series.h5", {"channels": "Bead position/Bead 1 X;Bead position/Bead 1 Y"})
    continuous = jc.read_trace(BAD / "bluelake_continuous.h5", {"channels": "Trap position/1X;Trap position/1Y"})
    np.testing.assert_array_equal(series.xy_um, good)
    np.testing.assert_array_equal(continuous.xy_um, good)
    assert continuous.sample_rate_hz == 1e4
    assert series.sample_rate_hz == pytest.approx(1e4, rel=1e-6)  # mean interval of ±50 ns jitter
    with pytest.raises(InputError, match="'Photon Time Tags/Red' holds time tags"):
        jc.read_trace(BAD / "bluelake_time_series.h5", {"channels": "Photon Time Tags/Red;Bead position/Bead 1 Y"})


def test_bluelake_series_that_are_not_sampled_together_are_refused(tmp_path):
    pytest.importorskip("lumicks.pylake")
    import h5py

    stamps = 20_000_000_000 + 100_000 * np.arange(100, dtype=np.int64)
    rec = np.dtype([("Timestamp", np.int64), ("Value", float)])
    with h5py.File(tmp_path / "bl.h5", "w") as f:
        f.attrs.update({"Bluelake version": "2.5.0", "File format version": 2})
        for name, t in (("x", stamps), ("y", stamps + 100_000), ("irregular", stamps + (np.arange(100) % 2) * 30_000)):
            f.require_group("Bead position").create_dataset(name, data=np.array(list(zip(t, XY[:100, 0])), rec))
    with pytest.raises(InputError, match="not sampled together"):
        jc.read_trace(tmp_path / "bl.h5", {"channels": "Bead position/x;Bead position/y"})
    with pytest.raises(InputError, match="'Bead position/irregular' is not regularly sampled"):
        jc.read_trace(tmp_path / "bl.h5", {"channels": "Bead position/x;Bead position/irregular"})


# --- the CLI: one line, exit 2, nothing written (or the lab file read) ----------------------------

REFUSED = [
    ("analyze", ["complex_samples.h5"], "complex_samples.h5: field qpd: complex"),
    ("analyze", ["transposed_positions.h5"], "looks transposed"),
    ("analyze", ["lab_manifest_duplicated_column.csv"], "column 'length_um' appears twice"),
    ("analyze", ["trace_duplicated_column_manifest.csv"], "column 'x_um' appears twice"),
    ("analyze", ["bluelake_time_tags_manifest.csv"], "holds time tags"),
    ("analyze", ["session_trace.h5", "--calibration", "calibration_beta_negative.csv"], "beta_x_um_per_V = -0.5"),
    ("analyze", ["session_trace.h5", "--calibration", "calibration_beta_in_nm.csv"], "calibration_beta_in_nm.csv line 2"),
    ("analyze", ["session_trace.h5", "--calibration", "calibration_duplicated_column.csv"], "appears twice"),
    ("fit", ["cohort_duplicated_column.csv"], "column 'length_um' appears twice"),
    ("fit", ["cohort_temperature_in_kelvin.csv"], "looks like kelvin"),
    ("fit", ["cohort_temperature_text.csv"], "line 6: temperature_c"),
    ("fit", ["session_cohort.csv", "--calibration", "calibration_k_T_in_pN_per_m.csv"], "looks like pN/m"),
    ("fit", ["session_cohort.csv", "--calibration", "calibration_duplicated_column.csv"], "appears twice"),
    ("calibrate", ["bead_a.h5", "--bead-diameter-um", "1", "--viscosity-pa-s", "0.89"],
     "--viscosity-pa-s 0.89 looks like mPa·s"),
]
SAMPLER = ["--chains", "2", "--warmup", "10", "--samples", "10"]


@pytest.mark.parametrize("command, args, message", REFUSED, ids=[f"{c} {a[0]} {a[-1]}" for c, a, _ in REFUSED])
def test_the_cli_refuses(command, args, message, tmp_path, capsys, corpus_unchanged):
    out = tmp_path / ("fit" if command == "fit" else "out.csv")
    args = [str(BAD / a) if a.endswith((".h5", ".csv")) else a for a in args]
    assert main([command, *args, "-o", str(out), *(SAMPLER if command == "fit" else [])]) == 2
    _one_line_error(capsys, message)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name, treatment", [("lab_manifest_excel.csv", "Kontrolle µ-Gruppe é"),
                                             ("lab_manifest_latin1.csv", "Kontrolle µ-Gruppe é"),
                                             ("lab_trace_bom_manifest.csv", "untreated"),
                                             ("bluelake_manifest.csv", "untreated")])
def test_analyze_reads_lab_files(name, treatment, tmp_path, capsys, corpus_unchanged):
    if name.startswith("bluelake"):
        pytest.importorskip("lumicks.pylake")
    out = tmp_path / "cohort.csv"
    assert main(["analyze", str(BAD / name), "-o", str(out)]) == 0, capsys.readouterr().err
    table = pd.read_csv(out)
    assert set(table["treatment"]) == {treatment} and set(table["status"]) == {"ok"}
    if name.startswith("bluelake"):  # the same positions as continuous channels and as a time series
        assert len(table) == 2
        np.testing.assert_allclose(table["msd_inf_um2"].iloc[0], table["msd_inf_um2"].iloc[1], rtol=1e-9)
