"""`jaxcilia simulate langevin|beam` through `jaxcilia.cli.main`."""

import numpy as np
import pandas as pd

import jaxcilia as jc
from jaxcilia.cli import main
from jaxcilia.models import cilium as cm
from jaxcilia.traces import read_manifest, read_trace


def test_langevin_file_round_trip_through_analyze(tmp_path):
    """simulate → QPD HDF5 → `jaxcilia analyze` → MSD∞ of eq 7 within the reported error."""
    trace = tmp_path / "tip.h5"
    args = ["simulate", "langevin", "-o", str(trace), "--duration-s", "6", "--seed", "3", "--noise-volts-rms", "1e-4"]
    assert main(args) == 0
    t = read_trace(trace)
    assert t.qpd.shape == (60000, 4) and t.sample_rate_hz == 1e4 and t.length_um == 5.0
    assert t.session == "synthetic-langevin-seed3" and t.qpd_sensitivity_um == (0.5, 0.5)
    cohort = tmp_path / "cohort.csv"
    assert main(["analyze", str(trace), "-o", str(cohort)]) == 0
    row = pd.read_csv(cohort).iloc[0]
    assert abs(row["msd_inf_um2"] - float(cm.msd_inf(jc.Cilium()))) < 4 * row["msd_inf_se_um2"]


def test_refuses_to_overwrite_without_force(tmp_path, capsys):
    trace = tmp_path / "tip.npz"
    args = ["simulate", "langevin", "-o", str(trace), "--duration-s", "0.05", "--positions"]
    assert main(args) == 0
    before = trace.read_bytes()
    assert main(args + ["--seed", "1"]) == 2
    assert "--force" in capsys.readouterr().err
    assert trace.read_bytes() == before
    assert main(args + ["--seed", "1", "--force"]) == 0
    assert trace.read_bytes() != before


def test_beam_folder_with_manifest(tmp_path):
    out = tmp_path / "beam"
    args = ["simulate", "beam", "-o", str(out), "--duration-s", "0.2", "--n-traces", "3", "--n-nodes", "8", "--format", "csv",
            "--drag-model", "oseen-lamb"]
    assert main(args) == 0
    rows = read_manifest(out / "manifest.csv")
    assert [r["cilium_id"] for r in rows] == ["sim_beam_000", "sim_beam_001", "sim_beam_002"]
    traces = [read_trace(r["trace_file"], manifest_row=r) for r in rows]
    assert all(t.xy_um.shape == (2000, 2) for t in traces)
    assert not np.allclose(traces[0].xy_um, traces[1].xy_um)


def test_bad_options_exit_2_and_write_nothing(tmp_path, capsys):
    out = tmp_path / "x.h5"
    assert main(["simulate", "beam", "-o", str(out), "--length-um", "-2"]) == 2
    assert "--length-um" in capsys.readouterr().err
    assert main(["simulate", "langevin", "-o", str(out), "--n-traces", "2", "--duration-s", "0.01"]) == 2
    assert "--n-traces" in capsys.readouterr().err
    assert main(["simulate", "beam", "-o", str(out), "--alpha-pN-um-per-rad2", "3", "--J-pN-um-per-rad", "20"]) == 2
    assert "--no-basal-body" in capsys.readouterr().err
    assert main(["simulate", "langevin", "-o", str(out), "--drag-model", "stokes"]) == 2
    assert "--drag-model" in capsys.readouterr().err
    assert main(["simulate", "langevin", "-o", str(out), "--drag-model", "oseen-lamb", "--drag-per-length-pN-s-per-um2", "1e-3"]) == 2
    assert "not both" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
