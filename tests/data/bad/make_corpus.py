"""Write the bad-input corpus (run from anywhere: `python tests/data/bad/make_corpus.py`).

Each file is small and wrong in exactly one way; `tests/test_bad_inputs.py` runs them through
the CLI and expects exit 2, a one-line message naming the file/row/field, and no output.
`issue30()` adds the lab files as labs save them (`lab_*`, read or refused naming the problem),
bead files for `calibrate` and calibration tables; `tests/test_validation.py` runs them through
the CLI and the Python API.
"""

import pathlib

import h5py
import numpy as np
from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

HERE = pathlib.Path(__file__).resolve().parent
N = 2000
N_GOOD = 4000
RATE_HZ = 10_000.0


def _qpd(seed=0):
    rng = np.random.default_rng(seed)
    x, y = 0.02 * rng.standard_normal((2, N))
    total = 4.0
    q1 = total / 4 * (1 + x + y)
    q2 = total / 4 * (1 - x + y)
    q3 = total / 4 * (1 - x - y)
    q4 = total / 4 * (1 + x - y)
    return np.stack([q1, q2, q3, q4], axis=1)


def _h5(name, qpd, **attrs):
    meta = dict(sample_rate_hz=RATE_HZ, cilium_id=name, treatment="untreated", length_um=5.0, qpd_sensitivity_um=0.5)
    meta.update(attrs)
    with h5py.File(HERE / f"{name}.h5", "w") as f:
        f.create_dataset("qpd", data=qpd)
        for k, v in meta.items():
            if v is not None:
                f.attrs[k] = v


def _ou_xy(n, seed, rms_um=0.02, tau_s=5e-4):
    """Two independent Ornstein–Uhlenbeck axes (a trapped tip), µm."""
    rng = np.random.default_rng(seed)
    a = np.exp(-1.0 / (RATE_HZ * tau_s))
    xi = rng.standard_normal((n, 2)) * rms_um * np.sqrt(1 - a * a)
    xy = np.empty((n, 2))
    xy[0] = rng.standard_normal(2) * rms_um
    for i in range(1, n):
        xy[i] = a * xy[i - 1] + xi[i]
    return xy


def _h5_xy(name, xy, **attrs):
    meta = dict(sample_rate_hz=RATE_HZ, cilium_id=name, treatment="untreated", length_um=5.0)
    meta.update(attrs)
    with h5py.File(HERE / f"{name}.h5", "w") as f:
        f.create_dataset("xy_um", data=xy)
        for k, v in meta.items():
            f.attrs[k] = v


def _cohort(name, rows, header="cilium_id,treatment,length_um,msd_inf_um2,msd_inf_se_um2"):
    (HERE / f"{name}.csv").write_text(header + "\n" + "".join(r + "\n" for r in rows))


def _good_rows(prefix="c", treatment="untreated", n=3, start=0):
    return [f"{prefix}{start + i},{treatment},{3.0 + i},5.3e-4,4e-5" for i in range(n)]


def main():
    q = _qpd()
    bad = q.copy()
    bad[100, 2] = np.nan
    _h5("nan_samples", bad)
    bad = q.copy()
    bad[7, 0] = np.inf
    _h5("inf_samples", bad)
    bad = q.copy()
    bad[321] = 0.0
    _h5("zero_quadrant_sum", bad)
    _h5("missing_sample_rate", q, sample_rate_hz=None)
    _h5("truncated_source", q)
    raw = (HERE / "truncated_source.h5").read_bytes()
    (HERE / "truncated.h5").write_bytes(raw[: len(raw) // 3])
    (HERE / "truncated_source.h5").unlink()
    (HERE / "empty.csv").write_text("")
    with TdmsWriter(HERE / "missing_channels.tdms") as w:
        w.write_segment([
            RootObject(),
            GroupObject("trace"),
            ChannelObject("trace", "qpd_1", q[:, 0]),
            ChannelObject("trace", "qpd_2", q[:, 1]),
        ])
    (HERE / "missing_channels_manifest.csv").write_text(
        "trace_file,cilium_id,treatment,length_um,sample_rate_hz,qpd_sensitivity_um\n"
        "missing_channels.tdms,t1,untreated,5.0,10000,0.5\n"
    )
    good = _good_rows() + _good_rows("t", "taxol")
    _cohort("length_negative", good + ["bad1,taxol,-2.0,5.3e-4,4e-5"])
    _cohort("length_zero", good + ["bad1,taxol,0,5.3e-4,4e-5"])
    _cohort("length_text", good + ["bad1,taxol,five,5.3e-4,4e-5"])
    _cohort("duplicate_ids", good + ["c1,taxol,4.0,5.3e-4,4e-5"])
    _cohort("one_cilium_group", good + ["h0,hif_inhibitor,4.0,5.3e-4,4e-5"])
    _cohort("msd_in_nm2", _good_rows() + [f"t{i},taxol,{3.0 + i},530.0,40.0" for i in range(3)])
    _cohort("unknown_reference", good)
    # issue 14: units, labels and repeats, checked like MSD∞ already is
    xy = _ou_xy(N_GOOD, 1)
    _h5_xy("good_trace", xy)  # the one valid trace: process tests and "listed twice"
    _h5_xy("good_trace_b", _ou_xy(N_GOOD, 2), cilium_id="good_trace_b", treatment="Untreated")
    _h5_xy("constant_trace", np.full((N, 2), 0.1))
    _h5_xy("positions_in_nm", 1000 * xy[:N])
    _h5("sensitivity_in_nm", q, qpd_sensitivity_um=500.0)
    _h5_xy("length_in_nm", xy[:N], length_um=5000.0)
    _h5_xy("temperature_in_kelvin", xy[:N], temperature_c=312.15)
    _h5_xy("sample_rate_absurd", xy[:N], sample_rate_hz=1e12)
    _h5_xy("sample_rate_in_khz", xy[:N], sample_rate_hz=10.0)
    _cohort("length_in_nm", _good_rows() + [f"t{i},taxol,{3000.0 + 1000 * i},5.3e-4,4e-5" for i in range(3)])
    _cohort("treatment_case", good + ["t3,Taxol,4.0,5.3e-4,4e-5"])
    _cohort("trace_listed_twice", [f"{r},a{i}.h5" for i, r in enumerate(good[:-1])] + [f"{good[-1]},a0.h5"],
            header="cilium_id,treatment,length_um,msd_inf_um2,msd_inf_se_um2,trace_file")
    _cohort("good_cohort", good)


MANIFEST_HEADER = "trace_file,cilium_id,treatment,length_um,sample_rate_hz"
BEAD_RATE_HZ, BEAD_N = 20_000.0, 2**14
BEAD_K_PN_PER_UM, BEAD_D_UM, BEAD_ETA_PA_S, BEAD_BETA_UM, BEAD_T_C = 40.0, 1.0, 8.9e-4, 0.6, 25.0


def _bead_qpd(seed):
    """A trapped bead's quadrant volts: exact OU steps of x, y (µm; γ = 3πηd), signal x/β (float32)."""
    gamma = 3 * np.pi * BEAD_ETA_PA_S * BEAD_D_UM
    kbt = 1.380649e-23 * (BEAD_T_C + 273.15) * 1e18  # pN·µm
    rms = np.sqrt(kbt / BEAD_K_PN_PER_UM)
    a = np.exp(-BEAD_K_PN_PER_UM / gamma / BEAD_RATE_HZ)
    rng = np.random.default_rng(seed)
    xi = rng.standard_normal((BEAD_N, 2)) * rms * np.sqrt(1 - a * a)
    xy = np.empty((BEAD_N, 2))
    xy[0] = rng.standard_normal(2) * rms
    for i in range(1, BEAD_N):
        xy[i] = a * xy[i - 1] + xi[i]
    s = xy / BEAD_BETA_UM
    x, y = s[:, 0], s[:, 1]
    return (np.stack([1 + x + y, 1 - x + y, 1 - x - y, 1 + x - y], axis=1)).astype(np.float32)


def _bluelake(name, series, kinds):
    """A Bluelake file written as Lumicks' own pylake tests write theirs (`MockDataFile_v2`):
    continuous channels with start/stop/rate attributes, time series as (Timestamp, Value) records."""
    with h5py.File(HERE / f"{name}.h5", "w") as f:
        f.attrs.update({"Bluelake version": "2.5.0", "File format version": 2, "Experiment": "test",
                        "Description": "jaxcilia corpus", "GUID": "invalid", "Export time (ns)": -1})
        for (channel, values), kind in zip(series.items(), kinds):
            group, _, leaf = channel.partition("/")
            g = f.require_group(group)
            if kind == "Continuous":
                d = g.create_dataset(leaf, data=values)
                d.attrs.update({"Start time (ns)": 20_000_000_000, "Sample rate (Hz)": RATE_HZ,
                                "Stop time (ns)": 20_000_000_000 + len(values) * 100_000, "Kind": "Continuous"})
            elif kind == "TimeSeries":
                d = g.create_dataset(leaf, data=np.array(values, np.dtype([("Timestamp", np.int64), ("Value", float)])))
                d.attrs["Kind"] = b"TimeSeries"
            else:
                g.create_dataset(leaf, data=values).attrs["Kind"] = "TimeTags"


def issue30():
    xy = _ou_xy(N_GOOD, 1)
    with h5py.File(HERE / "complex_samples.h5", "w") as f:
        f.create_dataset("qpd", data=_qpd().astype(np.complex128))
        f.attrs.update(sample_rate_hz=RATE_HZ, treatment="untreated", length_um=5.0, qpd_sensitivity_um=0.5)
    _h5_xy("transposed_positions", xy[:N].T.copy())
    rows = [f"{MANIFEST_HEADER}", "good_trace.h5,k1,Kontrolle µ-Gruppe é,5,10000"]
    (HERE / "lab_manifest_excel.csv").write_bytes(b"\xef\xbb\xbf" + "\r\n".join(rows + [""]).encode())
    (HERE / "lab_manifest_latin1.csv").write_bytes("\r\n".join(rows + [""]).encode("cp1252"))
    (HERE / "lab_manifest_duplicated_column.csv").write_text(
        f"{MANIFEST_HEADER},length_um\ngood_trace.h5,k1,untreated,5,10000,6\n")
    header = "cilium_id,treatment,length_um,msd_inf_um2,msd_inf_se_um2"
    good = _good_rows() + _good_rows("t", "taxol")
    text = "\r\n".join([header, *good[:3], *[r.replace("taxol", "Taxol-behandelt ä") for r in good[3:]], ""])
    (HERE / "lab_cohort_excel.csv").write_bytes(b"\xef\xbb\xbf" + text.encode())
    (HERE / "lab_cohort_latin1.csv").write_bytes(text.encode("cp1252"))
    _cohort("cohort_duplicated_column", [r + ",4.0" for r in good], header=header + ",length_um")
    _cohort("cohort_temperature_in_kelvin", [r + ",312.15" for r in good], header=header + ",temperature_c")
    _cohort("cohort_temperature_text", [r + (",warm" if i == 4 else ",39") for i, r in enumerate(good)],
            header=header + ",temperature_c")
    (HERE / "lab_trace_bom.csv").write_bytes(
        b"\xef\xbb\xbf" + ("x_um,y_um\r\n" + "".join(f"{a!r},{b!r}\r\n" for a, b in xy.tolist())).encode())
    (HERE / "lab_trace_bom_manifest.csv").write_text(f"{MANIFEST_HEADER}\nlab_trace_bom.csv,k1,untreated,5,10000\n")
    (HERE / "trace_duplicated_column.csv").write_text(
        "x_um,y_um,x_um\n" + "".join(f"{a!r},{b!r},{a!r}\n" for a, b in xy[:N].tolist()))
    (HERE / "trace_duplicated_column_manifest.csv").write_text(
        f"{MANIFEST_HEADER}\ntrace_duplicated_column.csv,k1,untreated,5,10000\n")
    # calibration tables (`jaxcilia calibrate`'s columns that analyze and fit read)
    cal = "session,beta_x_um_per_V,beta_y_um_per_V,k_T_pN_per_um,k_T_se_pN_per_um\n"
    (HERE / "calibration_k_T_in_pN_per_m.csv").write_text(cal + "day1,0.5,0.5,1.55e7,1e5\n")
    (HERE / "calibration_beta_negative.csv").write_text(cal + "day1,-0.5,0.5,15.5,0.1\n")
    (HERE / "calibration_beta_in_nm.csv").write_text(cal + "day1,500,500,15.5,0.1\n")
    (HERE / "calibration_duplicated_column.csv").write_text(
        cal.replace("\n", ",k_T_pN_per_um\n") + "day1,0.5,0.5,15.5,0.1,16\n")
    _cohort("session_cohort", [r + ",day1" for r in good], header=header + ",session")
    _h5("session_trace", _qpd(), session="day1", qpd_sensitivity_um=None)
    # bead files of a 40 pN/µm trap (d = 1 µm in water at 25 °C, β = 0.6 µm), for calibrate
    for seed, name in enumerate(("bead_a", "bead_b")):
        with h5py.File(HERE / f"{name}.h5", "w") as f:
            f.create_dataset("qpd", data=_bead_qpd(seed))
            f.attrs.update(sample_rate_hz=BEAD_RATE_HZ, session="day1", temperature_c=BEAD_T_C)
    # Bluelake: positions as a time series (regular within 0.5 ns jitter) and as continuous channels
    stamps = 20_000_000_000 + 100_000 * np.arange(N_GOOD, dtype=np.int64)
    stamps[1:-1] += np.random.default_rng(4).integers(-50, 51, N_GOOD - 2)
    _bluelake("bluelake_time_series", {
        "Bead position/Bead 1 X": list(zip(stamps, xy[:, 0])), "Bead position/Bead 1 Y": list(zip(stamps, xy[:, 1])),
        "Photon Time Tags/Red": np.arange(10, 100, 10, dtype=np.int64)}, ["TimeSeries", "TimeSeries", "TimeTags"])
    _bluelake("bluelake_continuous", {"Trap position/1X": xy[:, 0], "Trap position/1Y": xy[:, 1]},
              ["Continuous", "Continuous"])
    (HERE / "bluelake_manifest.csv").write_text(
        f"{MANIFEST_HEADER},channels\n"
        "bluelake_time_series.h5,bl1,untreated,5,10000,Bead position/Bead 1 X;Bead position/Bead 1 Y\n"
        "bluelake_continuous.h5,bl2,untreated,5,10000,Trap position/1X;Trap position/1Y\n")
    (HERE / "bluelake_time_tags_manifest.csv").write_text(
        f"{MANIFEST_HEADER},channels\n"
        "bluelake_time_series.h5,bl1,untreated,5,10000,Photon Time Tags/Red;Bead position/Bead 1 Y\n")

if __name__ == "__main__":
    main()
    issue30()
