"""Write the bad-input corpus (run from anywhere: `python tests/data/bad/make_corpus.py`).

Each file is small and wrong in exactly one way; `tests/test_bad_inputs.py` runs them through
the CLI and expects exit 2, a one-line message naming the file/row/field, and no output.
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


if __name__ == "__main__":
    main()
