"""Study design (`inference.design`): the information against a hand-derived Fisher matrix,
the 1/√n limit, the MSD∞ error model against fresh OU traces, simulation, and refusals."""

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest
from scipy import integrate, signal, stats

from jaxcilia.analysis import FitOptions, fit_axis
from jaxcilia.cli import main
from jaxcilia.errors import InputError
from jaxcilia.inference import design as D
from jaxcilia.inference.model import PRIORS
from jaxcilia.params import Cilium

CALIBRATION_REL_SE = 0.014
"""Relative uncertainty of `MSD_REL_SE_PREFACTOR`: the spread of a over the 8 calibration points
(200 axes each) of benchmarks/design.py --calibrate, divided by √8."""
CLASSICAL = D.Design(groups={"a": {"EI_pN_um2": 30.0}}, n_per_group=40, k_T_pN_per_um=2.0, length_um=(3.0, 9.0),
                     length_sigma_um=1e-4, variant="classical")


def test_information_matches_hand_derived_fisher():
    """Lengths known exactly (σ_L → 0): the information about (log k_T, log EI) is
    n·E_L[JᵀJ]/σ² with J = −(k_T, k_cil)/k_eff (d log MSD∞ = −d log k_eff), integrated by quad."""
    kbt, k_T, EI, n, sigma = Cilium().kbt_pN_um, 2.0, 30.0, 40, 0.1
    del kbt

    def entry(i, j):
        def f(L):
            k_cil = 3 * EI / L**3
            J = np.array([-k_T, -k_cil]) / (k_T + k_cil)
            return J[i] * J[j] / 6.0
        return n * integrate.quad(f, 3.0, 9.0)[0] / sigma**2

    info = np.array([[entry(i, j) for j in range(2)] for i in range(2)])
    s = np.array([PRIORS["k_T_pN_per_um"].sigma_log, PRIORS["EI_pN_um2"].sigma_log])
    cov = np.linalg.inv(info * np.outer(s, s) + np.eye(2)) * np.outer(s, s)  # log scale, prior N(0, 1) in z
    t = D.design(CLASSICAL, method="laplace").set_index("parameter")
    np.testing.assert_allclose(t.loc["k_T_pN_per_um", "laplace_sd_log"], math.sqrt(cov[0, 0]), rtol=1e-3)
    np.testing.assert_allclose(t.loc["EI_pN_um2", "laplace_sd_log"], math.sqrt(cov[1, 1]), rtol=1e-3)


def test_laplace_sd_halves_with_four_times_the_cilia():
    small, large = D.evaluate_many([dataclasses.replace(CLASSICAL, n_per_group=400.0),
                                    dataclasses.replace(CLASSICAL, n_per_group=1600.0)], method="laplace")
    ratio = large.laplace_sd_log / small.laplace_sd_log
    np.testing.assert_allclose(ratio, 0.5, rtol=0.01)


def test_identified_where_data_dominate_and_grid_agrees_with_laplace():
    t = D.design(dataclasses.replace(CLASSICAL, n_per_group=400.0)).set_index("parameter")
    assert (t.verdict == "identified by the data").all()
    np.testing.assert_allclose(t.posterior_sd_log, t.laplace_sd_log, rtol=0.1)


def test_error_model_prefactor_on_fresh_ou_traces():
    """200 OU axes, T = 4000 τ: the relative scatter s of fit_axis MSD∞ is a·√(τ/T) within 3
    combined sds: the sample's own, √((κ − 1)/(4n)) with its kurtosis κ (the estimates are not
    normal), and the calibration's (`CALIBRATION_REL_SE`)."""
    tau, n_axes, ratio = 4.0, 200, 4000
    rng = np.random.default_rng(20261216)
    c = math.exp(-1.0 / tau)
    noise = rng.standard_normal((n_axes, int(ratio * tau))) * math.sqrt(1 - c * c)
    noise[:, 0] = rng.standard_normal(n_axes)
    x = signal.lfilter([1.0], [1.0, -c], noise, axis=-1) * 0.01
    est = np.array([fit_axis(a, 1.0, FitOptions(n_boot=2, n_subsets=2)).msd_inf_um2 for a in x]) / 2e-4
    predicted = float(D.msd_rel_sigma(tau, ratio * tau, 0.0))
    kurtosis = stats.kurtosis(est, fisher=False)
    se = math.hypot(math.sqrt((kurtosis - 1) / (4 * n_axes)), CALIBRATION_REL_SE)
    assert abs(np.std(est, ddof=1) / predicted - 1) < 3 * se


def test_simulate_follows_the_design():
    d = D.Design(n_per_group={"untreated": 4, "taxol": 6, "hif_inhibitor": 5}, duration_s=20.0)
    df = D.simulate(d, np.random.default_rng(0))
    assert df.treatment.value_counts().to_dict() == {"untreated": 4, "taxol": 6, "hif_inhibitor": 5}
    rel = df.msd_inf_se_um2 / df.msd_inf_um2
    assert (rel > d.msd_sigma_log).all() and (rel < d.msd_sigma_log + 0.01).all()


@pytest.mark.parametrize("field, value", [("n_per_group", 0), ("k_T_pN_per_um", -1.0), ("length_um", (9.0, 2.0)),
                                          ("variant", "nope"), ("duration_s", 1e-3), ("length_sigma_um", float("nan"))])
def test_bad_fields_are_refused_by_name(field, value):
    with pytest.raises(InputError, match=field):
        D.design(**{field: value})


def test_cli_writes_csv_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "design.csv"
    args = ["design", "-o", str(out), "--groups", "untreated,taxol", "--n-per-group", "10", "--effect", "taxol:G_over_Ez:0.5",
            "--method", "laplace"]
    assert main(args) == 0
    table = pd.read_csv(out)
    assert set(table.parameter) >= {"k_T_pN_per_um", "G_over_Ez", "ratio_vs_untreated:G_over_Ez"}
    assert table.set_index("parameter").loc["ratio_vs_untreated:G_over_Ez", "truth"] == pytest.approx(0.5)
    assert "wrote" in capsys.readouterr().out
    assert main(args) == 2
    assert main([*args, "--force"]) == 0
    assert main(["design", "-o", str(tmp_path / "x.csv"), "--effect", "taxol:G:2"]) == 2
