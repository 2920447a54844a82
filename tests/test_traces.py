"""Trace files: round trips in every format, QPD → µm, manifests, and named errors."""

import importlib

import numpy as np
import pytest

import jaxcilia
from jaxcilia import traces
from jaxcilia.analysis import detrend
from jaxcilia.errors import InputError
from jaxcilia.traces import (SUFFIXES, expand_sources, normalised_signal, qpd_to_xy_um, read_manifest, read_trace,
                             volts_to_xy_um, write_manifest, write_trace, xy_um_to_qpd)

META = dict(sample_rate_hz=1e4, cilium_id="c7", treatment="taxol", length_um=4.5, session="day2", temperature_c=37.0)


@pytest.fixture
def qpd():
    return np.random.default_rng(0).uniform(0.5, 1.5, (257, 4))


def _expected_xy(q, order, beta):
    """x = ((Q1+Q4) − (Q2+Q3))/ΣQ, y = ((Q1+Q2) − (Q3+Q4))/ΣQ, written out by quadrant name."""
    quad = {name: q[:, j] for j, name in enumerate(order)}
    total = q.sum(axis=1)
    x = (quad["Q1"] + quad["Q4"] - quad["Q2"] - quad["Q3"]) / total
    y = (quad["Q1"] + quad["Q2"] - quad["Q3"] - quad["Q4"]) / total
    return np.stack([x * beta[0], y * beta[1]], axis=1)


def test_normalised_signal_on_a_single_lit_quadrant():
    # All light on Q1: x = y = +1; on Q3: x = y = −1; on Q2: x = −1, y = +1.
    q = np.array([[1.0, 0, 0, 0], [0, 0, 2.0, 0], [0, 3.0, 0, 0]])
    np.testing.assert_allclose(np.asarray(normalised_signal(q)), [[1, 1], [-1, -1], [-1, 1]])


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_qpd_round_trip_through_manifest(tmp_path, qpd, suffix):
    order, beta = ("Q3", "Q1", "Q4", "Q2"), (0.21, 0.34)
    meta = {**META, "quadrant_order": ",".join(order), "qpd_sensitivity_um": beta}
    path = write_trace(tmp_path / f"t{suffix}", qpd=qpd, metadata=meta)
    row = {**meta, "trace_file": path.name}
    write_manifest(tmp_path / "m.csv", [row])
    (entry,) = read_manifest(tmp_path / "m.csv")
    trace = read_trace(entry["trace_file"], entry)
    np.testing.assert_allclose(trace.xy_um, _expected_xy(qpd, order, beta), rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(trace.qpd, qpd)
    assert trace.metadata() == {**META, "quadrant_order": order, "qpd_sensitivity_um": beta}


@pytest.mark.parametrize("suffix", [".h5", ".npz", ".tdms"])
def test_self_describing_formats_keep_metadata(tmp_path, suffix):
    xy = np.random.default_rng(1).standard_normal((100, 2))
    trace = read_trace(write_trace(tmp_path / f"t{suffix}", xy_um=xy, metadata=META))
    np.testing.assert_array_equal(trace.xy_um, xy)
    assert (trace.cilium_id, trace.length_um, trace.temperature_c) == ("c7", 4.5, 37.0)


def test_manifest_overrides_and_channels(tmp_path):
    xy = np.random.default_rng(2).standard_normal((50, 2))
    np.savetxt(tmp_path / "raw.csv", np.c_[np.arange(50), xy[:, 1], xy[:, 0]], delimiter=",", header="t,b,a", comments="")
    row = {"trace_file": "raw.csv", "cilium_id": "r1", "treatment": "untreated", "length_um": 3, "sample_rate_hz": 5e3, "channels": "a;b"}
    write_manifest(tmp_path / "m.csv", [row])
    (entry,) = read_manifest(tmp_path / "m.csv")
    trace = read_trace(entry["trace_file"], entry)
    np.testing.assert_allclose(trace.xy_um, xy, rtol=1e-15)
    assert trace.sample_rate_hz == 5e3 and trace.cilium_id == "r1"


def test_volts_to_xy_um_is_the_formula_for_both_layouts_and_inverts_the_detector(qpd):
    order, beta = ("Q2", "Q4", "Q1", "Q3"), (0.3, -0.7)
    np.testing.assert_allclose(volts_to_xy_um(qpd, beta, "qpd", order), _expected_xy(qpd, order, beta), rtol=1e-13)
    xysum = qpd[:, :3]
    np.testing.assert_array_equal(volts_to_xy_um(xysum, beta, "xysum"),
                                  np.stack([xysum[:, 0] / xysum[:, 2] * beta[0], xysum[:, 1] / xysum[:, 2] * beta[1]], 1))
    xy = np.random.default_rng(3).uniform(-0.1, 0.1, (64, 2))
    q = np.asarray(xy_um_to_qpd(xy, 0.5, 4.0))
    np.testing.assert_allclose(q.sum(axis=1), 4.0, rtol=1e-15)
    np.testing.assert_allclose(np.asarray(qpd_to_xy_um(q, 0.5)), xy, rtol=1e-13, atol=1e-16)
    with pytest.raises(InputError, match=r"^here: field xysum: SUM is zero at 1 sample\(s\), first at 2$"):
        volts_to_xy_um(np.c_[xysum[:3, :2], [1.0, 2.0, 0.0]], beta, "xysum", where="here")


def test_expand_sources_reads_folders_manifests_and_files_in_order(tmp_path):
    xy = np.zeros((10, 2))
    npz = write_trace(tmp_path / "b.npz", xy_um=xy, metadata=META)
    h5 = write_trace(tmp_path / "a.h5", xy_um=xy, metadata=META)
    (tmp_path / "sub").mkdir()
    manifest = write_manifest(tmp_path / "sub" / "m.csv", [{**META, "trace_file": "../a.h5"}])
    assert [p for p, _ in expand_sources(tmp_path)] == [str(h5), str(npz)]  # no manifest.csv: every trace, sorted
    (path, row), = expand_sources([manifest], channels="x;y")
    assert path == str(h5.resolve()) and row["channels"] == "x;y" and row["cilium_id"] == "c7"
    assert [p for p, _ in expand_sources(npz, manifest=manifest)] == [str(h5.resolve()), str(npz)]
    write_manifest(tmp_path / "manifest.csv", [{**META, "trace_file": "a.h5"}])
    assert [p for p, _ in expand_sources(tmp_path)] == [str(h5.resolve())]  # a folder's manifest.csv wins
    with pytest.raises(InputError, match="no traces given"):
        expand_sources(None)


@pytest.mark.parametrize("old", ["jaxcilia.analysis.io", "jaxcilia.analysis.qpd"])
def test_the_old_modules_are_gone_and_the_names_resolve_at_home(old):
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module(old)
    for name in ("read_trace", "write_trace", "read_manifest", "write_manifest"):
        assert getattr(jaxcilia.analysis, name) is getattr(traces, name)
    for name in ("read_trace", "write_trace"):
        assert getattr(jaxcilia, name) is getattr(traces, name)


def test_detrend_removes_a_polynomial_drift_exactly():
    t = np.linspace(0, 1, 1000)
    signal = np.sin(40 * t)
    drift = 3 + 2 * t - 5 * t**2
    cleaned = detrend((signal + drift)[:, None], degree=2)[:, 0]
    np.testing.assert_allclose(cleaned, detrend(signal[:, None], degree=2)[:, 0], atol=1e-12)


def _write_raw(path, **arrays):
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize(
    "arrays, field",
    [
        (dict(xy_um=np.array([[0.0, 1.0], [np.nan, 0.0], [1.0, 1.0]]), sample_rate_hz=1e4), "xy_um"),
        (dict(qpd=np.array([[1.0, 1, 1, 1], [1, -1, 1, -1], [1, 1, 1, 1]]), sample_rate_hz=1e4, qpd_sensitivity_um=0.1), "qpd"),
        (dict(qpd=np.ones((5, 4)), sample_rate_hz=1e4), "qpd_sensitivity_um"),
        (dict(xy_um=np.ones((5, 2))), "sample_rate_hz"),
        (dict(xy_um=np.ones((5, 2)), sample_rate_hz=-3.0), "sample_rate_hz"),
        (dict(xy_um=np.ones((5, 3)), sample_rate_hz=1e4), "xy_um"),
        (dict(xy_um=np.ones((5, 2)), sample_rate_hz=1e4, quadrant_order="Q1,Q1,Q3,Q4"), "quadrant_order"),
    ],
)
def test_bad_traces_name_file_and_field(tmp_path, arrays, field):
    path = _write_raw(tmp_path / "bad.npz", **arrays)
    with pytest.raises(InputError, match=rf"bad\.npz.*{field}"):
        read_trace(path)


def test_unreadable_and_unknown_files(tmp_path):
    (tmp_path / "junk.h5").write_bytes(b"not hdf5 at all")
    with pytest.raises(InputError, match=r"junk\.h5: unreadable"):
        read_trace(tmp_path / "junk.h5")
    with pytest.raises(InputError, match="unknown trace format"):
        read_trace(tmp_path / "x.mat")
    with pytest.raises(InputError, match="no such file"):
        read_trace(tmp_path / "missing.npz")
    np.savetxt(tmp_path / "raw.csv", np.ones((4, 2)), delimiter=",", header="x_um,y_um", comments="")
    with pytest.raises(InputError, match="sample_rate_hz: missing; CSV/TDMS"):
        read_trace(tmp_path / "raw.csv")


def test_manifest_errors_name_row_and_field(tmp_path):
    (tmp_path / "m.csv").write_text("trace_file,cilium_id,treatment,length_um\na.npz,c1,taxol,3\n")
    with pytest.raises(InputError, match="missing manifest column.*sample_rate_hz"):
        read_manifest(tmp_path / "m.csv")
    (tmp_path / "m.csv").write_text(
        "trace_file,cilium_id,treatment,length_um,sample_rate_hz\na.npz,c1,taxol,3,1e4\nb.npz,c2,taxol,,1e4\n"
    )
    with pytest.raises(InputError, match=r"row 2: field length_um: empty"):
        read_manifest(tmp_path / "m.csv")
    (tmp_path / "m.csv").write_text(
        "trace_file,cilium_id,treatment,length_um,sample_rate_hz\na.npz,c1,taxol,3,1e4\nb.npz,c1,taxol,4,1e4\n"
    )
    with pytest.raises(InputError, match=r"row 2: field cilium_id: 'c1' repeats row 1"):
        read_manifest(tmp_path / "m.csv")
    (tmp_path / "m.csv").write_text("trace_file,cilium_id,treatment,length_um,sample_rate_hz\na.npz,c1,taxol,abc,1e4\n")
    with pytest.raises(InputError, match=r"row 1: field length_um: not a number"):
        read_manifest(tmp_path / "m.csv")


def test_writer_refuses_to_overwrite_and_bad_input(tmp_path):
    xy = 0.02 * np.random.default_rng(0).standard_normal((4, 2))
    path = write_trace(tmp_path / "t.npz", xy_um=np.ones((4, 2)), metadata={"sample_rate_hz": 1e4})
    with pytest.raises(InputError, match="exists"):
        write_trace(path, xy_um=np.ones((4, 2)), metadata={"sample_rate_hz": 1e4})
    write_trace(path, xy_um=xy, metadata={"sample_rate_hz": 1e4}, force=True)
    np.testing.assert_array_equal(read_trace(path).xy_um, xy)
    with pytest.raises(InputError, match="exactly one of qpd, xysum or xy_um"):
        write_trace(tmp_path / "u.npz", metadata={"sample_rate_hz": 1e4})
    with pytest.raises(InputError, match="unknown metadata field"):
        write_trace(tmp_path / "u.npz", xy_um=np.ones((4, 2)), metadata={"sample_rate_hz": 1e4, "colour": "red"})
    assert not (tmp_path / "u.npz").exists()


def test_labview_tdms_sample_rate_from_waveform_increment(tmp_path):
    from nptdms import ChannelObject, TdmsWriter

    xy = np.random.default_rng(4).standard_normal((64, 2))
    with TdmsWriter(tmp_path / "lv.tdms") as writer:
        writer.write_segment([
            ChannelObject("Untitled", name, xy[:, j], properties={"wf_increment": 2e-4})
            for j, name in enumerate(("X", "Y"))
        ])
    trace = read_trace(tmp_path / "lv.tdms", {"channels": "X Y"})
    np.testing.assert_array_equal(trace.xy_um, xy)
    assert trace.sample_rate_hz == pytest.approx(5000.0)


def test_read_trace_takes_channels_as_an_argument(tmp_path):
    """`channels=` reads the named columns like a manifest's `channels`, in either form, and wins
    over the manifest row's."""
    xy = np.random.default_rng(5).standard_normal((40, 2))
    np.savetxt(tmp_path / "raw.csv", np.c_[xy[:, 1], xy[:, 0], xy[:, 0] + 1], delimiter=",", header="b,a,c",
               comments="")
    row = {"cilium_id": "r1", "treatment": "untreated", "length_um": 3, "sample_rate_hz": 5e3, "channels": "c;b"}
    for names in ("a;b", "a b", ["a", "b"], ("a", "b")):
        np.testing.assert_array_equal(read_trace(tmp_path / "raw.csv", row, channels=names).xy_um, xy)
    np.testing.assert_array_equal(read_trace(tmp_path / "raw.csv", row).xy_um, np.c_[xy[:, 0] + 1, xy[:, 1]])
    with pytest.raises(InputError, match="raw.csv"):
        read_trace(tmp_path / "raw.csv", row, channels=["a", "nope"])
