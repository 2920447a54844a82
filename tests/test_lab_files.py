"""Lab files as they are (issue 19 item 5): channel names with spaces, X/Y/SUM detectors, HDF5
dataset names, folders and manifests as `analyze` arguments, repeated recordings, Bluelake."""

import csv

import h5py
import numpy as np
import pandas as pd
import pytest

import jaxcilia as jc
from jaxcilia.analysis import analyze_traces
from jaxcilia.cli import main
from jaxcilia.errors import InputError
from jaxcilia.traces import read_manifest, read_trace, write_manifest, write_trace
from test_analysis_calibration import KBT, ou_traces
from test_analysis_cli import _qpd_from_xy

FS_HZ = 1e4
BETA = 0.25


@pytest.fixture(scope="module")
def xy():
    return ou_traces(3, 2**13, 1 / FS_HZ, 15.5, 15.5 * 3e-4, KBT, seed=5, n_axes=2)


def _xysum(q):
    return np.stack([q[:, 0] + q[:, 3] - q[:, 1] - q[:, 2], q[:, 0] + q[:, 1] - q[:, 2] - q[:, 3], q.sum(1)], 1)


META = {"sample_rate_hz": FS_HZ, "treatment": "untreated", "length_um": 5.0, "qpd_sensitivity_um": BETA}


def test_xysum_gives_the_positions_of_the_quadrants(tmp_path, xy):
    q = _qpd_from_xy(xy[0], BETA)
    write_trace(tmp_path / "q.h5", qpd=q, metadata=META)
    write_trace(tmp_path / "s.h5", xysum=_xysum(q) * 3.7, metadata=META)  # any gain: x = X/SUM
    np.testing.assert_allclose(read_trace(tmp_path / "s.h5").xy_um, read_trace(tmp_path / "q.h5").xy_um, rtol=1e-12,
                               atol=1e-15)
    np.testing.assert_allclose(read_trace(tmp_path / "s.h5").xy_um, xy[0], rtol=1e-9, atol=1e-15)


def test_channel_names_with_spaces_in_a_quoted_manifest(tmp_path, xy):
    from nptdms import ChannelObject, GroupObject, TdmsWriter

    q = _qpd_from_xy(xy[0], BETA)
    names = ["Dev1/ai 0", "QPD X, raw", "Sum (V)"]  # a comma too: the CSV cell must be quoted
    with TdmsWriter(tmp_path / "lab.tdms") as w:
        w.write_segment([GroupObject("Untitled 1"),
                         *[ChannelObject("Untitled 1", n, np.ascontiguousarray(c)) for n, c in zip(names, _xysum(q).T)]])
    pd.DataFrame(_xysum(q), columns=names).to_csv(tmp_path / "lab.csv", index=False)
    with open(tmp_path / "manifest.csv", "w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(["trace_file", "cilium_id", "treatment", "length_um", "sample_rate_hz", "qpd_sensitivity_um",
                      "channels"])
        out.writerow(["lab.tdms", "c1", "untreated", 5, FS_HZ, BETA, ";".join(f"Untitled 1/{n}" for n in names)])
        out.writerow(["lab.csv", "c2", "untreated", 5, FS_HZ, BETA, ";".join(names)])
    assert '"' in (tmp_path / "manifest.csv").read_text()
    rows = read_manifest(tmp_path / "manifest.csv")
    assert rows[0]["channels"].split(";")[1] == "Untitled 1/QPD X, raw"
    for row in rows:
        np.testing.assert_allclose(read_trace(row["trace_file"], row).xy_um, xy[0], rtol=1e-9, atol=1e-15)


def test_hdf5_dataset_names_chosen_by_the_user(tmp_path, xy):
    q = _qpd_from_xy(xy[0], BETA)
    with h5py.File(tmp_path / "lab.h5", "w") as f:
        for name, column in zip(("raw/QPD A", "raw/QPD B", "raw/QPD C", "raw/QPD D"), q.T):
            f[name] = column
        f["stacked"] = q
        f.attrs.update(sample_rate_hz=FS_HZ, qpd_sensitivity_um=BETA)
    four = read_trace(tmp_path / "lab.h5", {"channels": "raw/QPD A;raw/QPD B;raw/QPD C;raw/QPD D"})
    one = read_trace(tmp_path / "lab.h5", {"channels": "stacked"})
    np.testing.assert_allclose(four.xy_um, xy[0], rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(one.xy_um, four.xy_um)
    with pytest.raises(InputError, match="no dataset 'raw/QPD E'"):
        read_trace(tmp_path / "lab.h5", {"channels": "raw/QPD A;raw/QPD B;raw/QPD C;raw/QPD E"})


@pytest.fixture
def folder(tmp_path, xy):
    rows = []
    for i in range(3):
        name = f"t{i}.npz"
        write_trace(tmp_path / name, qpd=_qpd_from_xy(xy[i], BETA), metadata={**META, "cilium_id": f"c{i}"})
        rows.append(dict(trace_file=name, cilium_id=f"c{i}", treatment="untreated", length_um=4.0 + i,
                         sample_rate_hz=FS_HZ, session="s1"))
    write_manifest(tmp_path / "manifest.csv", rows)
    return tmp_path


def test_analyze_folder_and_manifest_arguments_agree(folder, tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    assert main(["analyze", str(folder / "manifest.csv"), "-o", str(out / "a.csv")]) == 0
    assert main(["analyze", str(folder), "-o", str(out / "b.csv")]) == 0  # the folder's manifest.csv
    assert main(["analyze", "--manifest", str(folder / "manifest.csv"), "-o", str(out / "c.csv")]) == 0
    a, b, c = (pd.read_csv(out / f"{n}.csv") for n in "abc")
    pd.testing.assert_frame_equal(a, b)
    pd.testing.assert_frame_equal(a, c)
    assert list(a.length_um) == [4.0, 5.0, 6.0]  # the manifest's values, not the files'
    (folder / "manifest.csv").unlink()
    assert main(["analyze", str(folder), "-o", str(out / "d.csv")]) == 0  # no manifest: every trace file
    d = pd.read_csv(out / "d.csv")
    assert list(d.cilium_id) == ["c0", "c1", "c2"] and list(d.length_um) == [5.0] * 3
    np.testing.assert_allclose(d.msd_inf_um2, a.msd_inf_um2, rtol=1e-12)


def test_repeated_recordings_are_averaged_with_inverse_variance(folder):
    rows = read_manifest(folder / "manifest.csv")
    alone = analyze_traces(folder / "manifest.csv")
    for r, rec in zip(rows, ("1", "2", "1")):
        r.update(cilium_id="same" if rec == "2" or r["cilium_id"] == "c0" else r["cilium_id"], recording=rec)
    write_manifest(folder / "m2.csv", rows)
    table = analyze_traces(folder / "m2.csv")
    assert list(table.cilium_id) == ["same", "c2"] and list(table.n_recordings) == [2, 1]
    m, se = alone.msd_inf_um2[:2].to_numpy(), alone.msd_inf_se_um2[:2].to_numpy()
    w = se**-2
    assert table.msd_inf_um2[0] == pytest.approx(np.sum(w * m) / w.sum(), rel=1e-12)
    assert table.msd_inf_se_um2[0] == pytest.approx(w.sum() ** -0.5, rel=1e-12)
    assert table.n_samples[0] == alone.n_samples[0] + alone.n_samples[1]
    assert table.trace_file[0].count(";") == 1
    from jaxcilia.inference import read_cohort

    assert read_cohort(table).table.shape[0] == 2  # the inference reader takes the averaged cohort
    for r in rows:
        r.pop("recording")
    write_manifest(folder / "m3.csv", rows, force=True)
    with pytest.raises(InputError, match="recording"):
        read_manifest(folder / "m3.csv")


def _bluelake_file(path, series, rate_hz):
    """A Bluelake HDF5 file (format version 2, as Lumicks' own pylake test files are written)."""
    with h5py.File(path, "w") as f:
        f.attrs.update({"Bluelake version": "2.5.0", "File format version": 2, "Experiment": "test",
                        "Description": "jaxcilia test", "GUID": "none", "Export time (ns)": -1})
        dt_ns = int(1e9 / rate_hz)
        for name, data in series.items():
            group, _, channel = name.partition("/")
            d = f.require_group(group).create_dataset(channel, data=data)
            d.attrs.update({"Kind": "Continuous", "Start time (ns)": 1_000_000, "Sample rate (Hz)": rate_hz,
                            "Stop time (ns)": 1_000_000 + len(data) * dt_ns})


def test_bluelake_file_is_read_through_pylake_or_names_the_vendor_extra(tmp_path):
    rng = np.random.default_rng(3)
    x, y = rng.normal(0.0, 0.02, (2, 4000))
    _bluelake_file(tmp_path / "bl.h5", {"Tip position/x um": x, "Tip position/y um": y}, 10_000.0)
    meta = {"channels": "Tip position/x um;Tip position/y um", "cilium_id": "c1", "treatment": "untreated",
            "length_um": 5.0}
    try:
        import lumicks.pylake  # noqa: F401
    except ImportError:
        with pytest.raises(InputError, match=r"jaxcilia\[vendor\]"):
            read_trace(tmp_path / "bl.h5", meta)
        pytest.skip("lumicks.pylake not installed: only the missing-extra error is checked")
    trace = read_trace(tmp_path / "bl.h5", meta)
    np.testing.assert_array_equal(np.asarray(trace.xy_um), np.stack([x, y], axis=1))
    assert trace.sample_rate_hz == pytest.approx(10_000.0)
    with pytest.raises(InputError, match="channels"):
        read_trace(tmp_path / "bl.h5")
    with pytest.raises(InputError, match="no Bluelake series 'Tip position/z um'"):
        read_trace(tmp_path / "bl.h5", {**meta, "channels": "Tip position/x um;Tip position/z um"})


def test_msd_returns_per_axis_values_with_lag_times(xy):
    from jaxcilia.analysis import exact_msd

    r = jc.msd(xy[0], FS_HZ)
    assert isinstance(r, jc.MSD) and r.msd_um2.shape == (xy.shape[1], 2)
    np.testing.assert_array_equal(r.lag_s, np.arange(xy.shape[1]) / FS_HZ)
    direct = np.mean((xy[0][7:] - xy[0][:-7]) ** 2, axis=0)  # lag 7 by the definition
    np.testing.assert_allclose(r.msd_um2[7], direct, rtol=1e-10)
    np.testing.assert_allclose(r.x, r.msd_um2[:, 0])
    summed = jc.msd(xy[0], FS_HZ, summed=True, lags=[3, 7])
    np.testing.assert_allclose(summed.msd_um2, r.msd_um2[[3, 7]].sum(1), rtol=1e-12)
    np.testing.assert_array_equal(summed.lag_s, [3 / FS_HZ, 7 / FS_HZ])
    np.testing.assert_allclose(np.asarray(exact_msd(xy[0])), r.msd_um2.sum(1), rtol=1e-12, atol=1e-18)
    with pytest.raises(ValueError, match="sample_rate_hz"):
        jc.msd(xy[0])
