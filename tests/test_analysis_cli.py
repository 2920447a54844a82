"""`jaxcilia analyze` end to end through `jaxcilia.cli.main`: cohort, plots, exit codes, refusals."""

import numpy as np
import pandas as pd
import pytest

from jaxcilia._io import MARKER, owned_files
from jaxcilia.analysis import analyze_traces
from jaxcilia.cli import main
from jaxcilia.traces import write_manifest, write_trace
from test_analysis_calibration import KBT, ou_traces

DT_S = 1e-4
K_PN_PER_UM = 15.5
N_SAMPLES = 2**13


def _qpd_from_xy(xy_um, beta_um):
    """Quadrant volts whose sum-normalised differences are xy/β (sum 4 V, Q1..Q4 order)."""
    sx, sy = xy_um[:, 0] / beta_um, xy_um[:, 1] / beta_um
    # x = (Q1+Q4−Q2−Q3)/4, y = (Q1+Q2−Q3−Q4)/4 with ΣQ = 4 and Q1+Q3 = Q2+Q4.
    return np.stack([1 + sx + sy, 1 + sy - sx, 1 - sx - sy, 1 + sx - sy], axis=1)


@pytest.fixture(scope="module")
def traces():
    return ou_traces(3, N_SAMPLES, DT_S, K_PN_PER_UM, K_PN_PER_UM * 3e-4, KBT, seed=11, n_axes=2)


@pytest.fixture
def manifest(tmp_path, traces):
    rows = []
    for i, xy in enumerate(traces):
        name = f"tip{i}.{['h5', 'csv', 'tdms'][i]}"
        write_trace(tmp_path / name, qpd=_qpd_from_xy(xy, 0.25), metadata={"sample_rate_hz": 1 / DT_S, "qpd_sensitivity_um": 0.25})
        rows.append(dict(trace_file=name, cilium_id=f"c{i}", treatment="untreated", length_um=3.0 + i,
                         sample_rate_hz=1 / DT_S, qpd_sensitivity_um=0.25))
    return write_manifest(tmp_path / "manifest.csv", rows)


def test_analyze_manifest_writes_cohort_and_plots(tmp_path, manifest, traces):
    out, plots = tmp_path / "cohort.csv", tmp_path / "figs"
    assert main(["analyze", "--manifest", str(manifest), "-o", str(out), "--plots", str(plots)]) == 0
    cohort = pd.read_csv(out)
    assert list(cohort.columns[:7]) == ["cilium_id", "treatment", "length_um", "msd_inf_um2", "msd_inf_se_um2", "session", "trace_file"]
    assert list(cohort["cilium_id"]) == ["c0", "c1", "c2"] and (cohort["status"] == "ok").all()
    truth = 2 * KBT / K_PN_PER_UM
    assert np.all(np.abs(cohort["msd_inf_um2"] - truth) < 4 * cohort["msd_inf_se_um2"])
    np.testing.assert_allclose(cohort["k_eff_pN_per_um"], 2 * KBT / cohort["msd_inf_um2"], rtol=1e-12)
    assert sorted(p.name for p in plots.iterdir()) == [MARKER, "c0.png", "c1.png", "c2.png"]
    assert owned_files(plots) == ["c0.png", "c1.png", "c2.png"]
    # The Python API gives the same rows as the command line.
    again = analyze_traces(manifest)
    np.testing.assert_allclose(again["msd_inf_um2"], cohort["msd_inf_um2"], rtol=1e-12)
    # Existing outputs are refused without --force, replaced with it.
    assert main(["analyze", "--manifest", str(manifest), "-o", str(out)]) == 2
    assert main(["analyze", "--manifest", str(manifest), "-o", str(out), "--axis", "x", "--force"]) == 0
    x_only = pd.read_csv(out)
    np.testing.assert_allclose(x_only["msd_inf_um2"], cohort["msd_inf_x_um2"], rtol=1e-12)


def _npz(tmp_path, name, **arrays):
    meta = dict(sample_rate_hz=1 / DT_S, treatment="untreated", length_um=4.0)
    meta.update(arrays.pop("meta", {}))
    np.savez(tmp_path / name, **arrays, **{k: v for k, v in meta.items() if v is not None})
    return str(tmp_path / name)


@pytest.mark.parametrize(
    "case, message",
    [
        ("nan", "nan.npz: field xy_um: 1 non-finite"),
        ("zero_sum", "zero_sum.npz: field qpd: quadrant sum is zero"),
        ("no_length", "no_length.npz: field length_um: missing"),
        ("junk", "junk.npz: unreadable"),
    ],
)
def test_bad_input_exits_2_names_file_and_writes_nothing(tmp_path, traces, capsys, case, message):
    good = _npz(tmp_path, "good.npz", xy_um=traces[0])
    xy = traces[1].copy()
    if case == "nan":
        xy[100, 0] = np.nan
        bad = _npz(tmp_path, "nan.npz", xy_um=xy)
    elif case == "zero_sum":
        q = _qpd_from_xy(xy, 0.25)
        q[7] = 0.0
        bad = _npz(tmp_path, "zero_sum.npz", qpd=q, meta={"qpd_sensitivity_um": 0.25})
    elif case == "no_length":
        bad = _npz(tmp_path, "no_length.npz", xy_um=xy, meta={"length_um": None})
    else:
        (tmp_path / "junk.npz").write_bytes(b"\x00garbage")
        bad = str(tmp_path / "junk.npz")
    out = tmp_path / "cohort.csv"
    assert main(["analyze", good, bad, "-o", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.glob(".cohort.csv.*"))


def test_unconverged_rows_are_flagged_with_exit_3(tmp_path, traces):
    # A drifting tip: MSD ∝ τ² never levels off within N/10 lags.
    drift = np.arange(N_SAMPLES)[:, None] * np.array([[1e-5, -2e-5]]) + traces[1]
    paths = [_npz(tmp_path, "ok.npz", xy_um=traces[2]), _npz(tmp_path, "drift.npz", xy_um=drift)]
    out = tmp_path / "cohort.csv"
    assert main(["analyze", *paths, "-o", str(out)]) == 3
    cohort = pd.read_csv(out)
    assert list(cohort["status"] == "ok") == [True, False]
    assert np.isnan(cohort.loc[1, "msd_inf_um2"]) and np.isnan(cohort.loc[1, "k_eff_pN_per_um"])
    # Removing the linear drift recovers the plateau of the same tip.
    assert main(["analyze", paths[1], "-o", str(out), "--detrend", "1", "--force"]) == 0
    row = pd.read_csv(out).iloc[0]
    assert abs(row["msd_inf_um2"] - 2 * KBT / K_PN_PER_UM) < 4 * row["msd_inf_se_um2"]


def test_no_traces_is_an_error(tmp_path):
    assert main(["analyze", "-o", str(tmp_path / "c.csv")]) == 2


def test_short_trace_is_a_flagged_row_with_its_fix_and_the_rest_is_analysed(tmp_path, traces, capsys):
    day = {"meta": {"session": "day1"}}
    good = _npz(tmp_path, "good.npz", xy_um=traces[0], **day)
    short = _npz(tmp_path, "short.npz", xy_um=traces[1][:500], **day)
    out = tmp_path / "cohort.csv"
    assert main(["analyze", short, good, "-o", str(out)]) == 3  # written, some rows flagged
    cohort = pd.read_csv(out)
    assert list(cohort["cilium_id"]) == ["short", "good"] and cohort.loc[1, "status"] == "ok"
    flag = cohort.loc[0, "status"]
    assert flag.startswith("too_short: axis ") and "needs at least" in flag and "window_tau ≤" in flag, flag
    assert np.isnan(cohort.loc[0, "msd_inf_um2"]) and cohort.loc[0, "n_samples"] == 500
    assert cohort.loc[0, "length_um"] == 4.0 and cohort.loc[0, "treatment"] == "untreated"
    printed = capsys.readouterr()
    assert "short.npz: too_short" in printed.err and "a smaller --window-tau" in printed.err
    assert "1 flagged" in printed.out
    alone = analyze_traces([good])  # the good row is what it is without the short trace
    np.testing.assert_allclose(cohort.loc[1, "msd_inf_um2"], alone["msd_inf_um2"][0], rtol=1e-12)
    # `fit` skips the flagged row with one warning that names it; a cohort of flagged rows only is refused
    from jaxcilia.errors import InputError
    from jaxcilia.inference import read_cohort

    with pytest.warns(UserWarning, match=r"skipped 1 row\(s\) flagged by analyze.*line 2 short: too_short"):
        kept = read_cohort(out)
    assert list(kept.table["cilium_id"]) == ["good"]
    with pytest.raises(InputError, match="every row is flagged"):
        read_cohort(cohort.iloc[:1])


def test_every_trace_is_checked_before_any_is_analysed(tmp_path, traces, monkeypatch):
    import jaxcilia.analysis.cohort as cohort_module

    calls = []
    monkeypatch.setattr(cohort_module, "analyze_trace", lambda *a, **k: calls.append(a) or pytest.fail("analysed"))
    paths = [_npz(tmp_path, "a.npz", xy_um=traces[0]), _npz(tmp_path, "b.npz", xy_um=traces[1], meta={"length_um": None})]
    with pytest.raises(Exception, match="b.npz: field length_um: missing"):
        analyze_traces(paths)
    again = _npz(tmp_path, "c.npz", xy_um=traces[2], meta={"cilium_id": "a"})  # a's cilium_id once more
    with pytest.raises(Exception, match="c.npz: field cilium_id: 'a' already used by .*a.npz"):
        analyze_traces([paths[0], again])
    assert calls == []


def test_window_rule_and_recording_time(traces):
    import math

    from jaxcilia.analysis import recording_time_s
    from jaxcilia.analysis.fit import FitOptions, TraceTooShort, fit_window
    from jaxcilia.models import cilium as cil
    from jaxcilia.models import hydro
    from jaxcilia.params import Cilium, Geometry, Trap

    x = traces[0][:700, 0]
    with pytest.raises(TraceTooShort) as info:
        fit_window(x, DT_S)
    e = info.value
    lag = max(math.ceil(10 * e.tau_samples), 8)
    assert e.needed_samples == 2 * 20 * lag and e.n_samples == 700
    assert recording_time_s(e.tau_samples * DT_S, sample_rate_hz=1 / DT_S) == pytest.approx(e.needed_samples * DT_S, rel=1e-12)
    # the largest window the message offers fits this very trace; a slightly larger one does not
    w = math.floor(e.max_window_tau * 100) / 100
    assert fit_window(x, DT_S, FitOptions(window_tau=w))[0] is not None
    with pytest.raises(TraceTooShort):
        fit_window(x, DT_S, FitOptions(window_tau=e.max_window_tau * 1.01))
    # limits: 40·window_tau·τ without sampling, the 8-sample floor for a fast tip; arrays elementwise
    assert recording_time_s(0.01) == pytest.approx(4.0, rel=1e-15)
    assert recording_time_s(0.01, window_tau=3.0) == pytest.approx(1.2, rel=1e-15)
    assert recording_time_s(1e-6, sample_rate_hz=1e4) == pytest.approx(2 * 20 * 8 / 1e4, rel=1e-15)
    np.testing.assert_allclose(recording_time_s(np.array([0.01, 0.02])), [4.0, 8.0], rtol=1e-15)
    # a parameter tree: τ = γ₀L/(k_T + k_cil(L)) (eq 13, §4.2), so a softer trap needs a longer recording
    c, soft = Cilium(geometry=Geometry(length_um=4.0)), Cilium(geometry=Geometry(length_um=4.0), trap=Trap(k_T_pN_per_um=1.0))
    for tip in (c, soft):
        gamma = hydro.rft_drag_per_length(tip.fluid.viscosity_pN_s_per_um2, 4.0, tip.geometry.radius_um) * 4.0
        tau = gamma / (float(cil.k_cilium(tip)) + float(tip.trap.k_T_pN_per_um))
        assert recording_time_s(tip) == pytest.approx(400 * float(tau), rel=1e-12)
    assert recording_time_s(soft) > recording_time_s(c)


def test_a_short_recording_flags_its_cilium_and_not_the_others(tmp_path, traces):
    meta = lambda rec: {"meta": {"cilium_id": "c1", "recording": rec}}
    paths = [_npz(tmp_path, "long.npz", xy_um=traces[0], **meta("r1")),
             _npz(tmp_path, "brief.npz", xy_um=traces[1][:400], **meta("r2")),
             _npz(tmp_path, "other.npz", xy_um=traces[2])]
    table = analyze_traces(paths)
    assert list(table["cilium_id"]) == ["c1", "other"] and table.loc[1, "status"] == "ok"
    assert table.loc[0, "status"].startswith("recording 'r2': too_short: axis")
    assert np.isnan(table.loc[0, "msd_inf_um2"]) and table.loc[0, "n_recordings"] == 2
    assert table.loc[0, "n_samples"] == N_SAMPLES + 400
