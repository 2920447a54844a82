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
from jaxcilia.inference import diagnostics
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
    assert set(table.parameter) >= {"k_T_pN_per_um", "G_over_Ez", "ratio_vs_untreated:G_over_Ez_ratio"}
    assert table.set_index("parameter").loc["ratio_vs_untreated:G_over_Ez_ratio", "truth"] == pytest.approx(0.5)
    assert "wrote" in capsys.readouterr().out
    assert main(args) == 2
    assert main([*args, "--force"]) == 0
    assert main(["design", "-o", str(tmp_path / "x.csv"), "--effect", "taxol:G:2"]) == 2


LINEAR = D.Design(groups={"a": {"EI_pN_um2": 30.0}}, n_per_group=3, k_T_pN_per_um=1e4, length_um=(10.0, 20.0),
                  msd_sigma_log=1.0, variant="classical")
"""A linear-Gaussian design: on a 1e4 pN/µm trap k_cil ≤ 9e-6 k_T, so log MSD∞ = log k_BT − log k_T
+ N(0, σ²) per cilium and the k_T posterior is conjugate normal; EI is not identified (its
information is (k_cil/k_eff)² ≈ 1e-10 of k_T's)."""


def _conjugate(n, sigma, prior_sd, offset, level=0.9):
    """Closed form of the normal–normal model: contraction, posterior sd, bias of the posterior
    mean and the probability that its central `level` interval covers the truth `offset` prior-
    medians away (all on the log scale)."""
    prec = 1 / prior_sd**2 + n / sigma**2
    bias = -offset / (prior_sd**2 * prec)
    sd_mean, sd_post, z = math.sqrt(n) / sigma / prec, prec**-0.5, stats.norm.ppf(0.5 + level / 2)
    coverage = stats.norm.cdf((z * sd_post - bias) / sd_mean) - stats.norm.cdf((-z * sd_post - bias) / sd_mean)
    return 1 - 1 / (prec * prior_sd**2), sd_post, bias, coverage


def test_verdict_on_a_linear_gaussian_design_matches_the_closed_form():
    """k_T 4.6 prior sds above the prior median with 3 noisy cilia: contraction 0.87 (weak) and a
    posterior pulled towards the prior that covers the truth in only half of the studies — the
    verdict says weak and the note says its interval would miss the truth; EI is the prior."""
    prior = PRIORS["k_T_pN_per_um"]
    c, sd, bias, coverage = _conjugate(3, 1.0, prior.sigma_log, math.log(1e4) - prior.loc)
    t = D.design(LINEAR).set_index("parameter")
    k = t.loc["k_T_pN_per_um"]
    np.testing.assert_allclose([k.contraction, k.posterior_sd_log], [c, sd], rtol=2e-3)
    assert abs(k.bias_log - bias) < 3 * 0.5 / math.sqrt(D.COHORTS)  # the mean over 16 simulated cohorts
    assert abs(k.coverage_90 - coverage) < 3 * math.sqrt(coverage * (1 - coverage) / D.COHORTS)
    assert k.verdict == "weakly identified" and "would miss the truth" in k.verdict_note
    ei = t.loc["EI_pN_um2"]
    assert ei.contraction < 1e-3 and ei.verdict.startswith("not identified") and ei.coverage_90 == 1.0


def test_the_grid_of_given_cohorts_is_their_conjugate_posterior():
    """`cohort_tables` on cohorts of the linear-Gaussian design (`draw_cohort`; σ = 0.1, so that a
    cohort's shift stays inside the guarded Newton step of k_T's conditional): each cohort's own
    noise ε gives the conjugate posterior of that very cohort, mean shift ((m₀ − x)/s₀² − Σε/σ)/prec
    and sd prec^-½ in log k_T; `drawn_design` over the same cohorts averages them."""
    prior = PRIORS["k_T_pN_per_um"]
    design = dataclasses.replace(LINEAR, msd_sigma_log=0.1)
    rng = np.random.default_rng(0)
    draws = [D.draw_cohort(design, rng) for _ in range(D.COHORTS)]  # `drawn_design`'s cohorts (seed 0)
    n, sigma, offset = 3, 0.1, math.log(1e4) - prior.loc
    _, sd, _, _ = _conjugate(n, sigma, prior.sigma_log, offset)
    shifts = [(-offset / prior.sigma_log**2 - np.sum(c["a"]["eps_msd"]) / sigma) * sd**2 for c in draws]
    for shift, t in zip(shifts, D.cohort_tables(design, draws)):
        k = t.set_index("parameter").loc["k_T_pN_per_um"]
        np.testing.assert_allclose([k.posterior_sd_log, k.bias_log], [sd, shift], rtol=2e-3, atol=2e-3 * sd)
    k = D.drawn_design(design).set_index("parameter").loc["k_T_pN_per_um"]
    np.testing.assert_allclose([k.posterior_sd_log, k.bias_log], [sd, np.mean(shifts)], rtol=2e-3, atol=2e-3 * sd)
    covered = np.mean(np.abs(shifts) < stats.norm.ppf(0.95) * sd)
    assert k.coverage_90 == pytest.approx(covered)


def test_a_calibrated_trap_is_known_from_the_prior_not_identified_by_more_cilia():
    """A calibration of sd 0.05 in log k_T: the prior alone contracts by 1 − 1/(1 + σ₀²/0.05²);
    the data of 3 cilia add ~1 % — "known from the prior"; with 10⁴ cilia the data dominate."""
    known = D.design(dataclasses.replace(LINEAR, k_T_calibration_sd_log=0.05), method="laplace").set_index("parameter")
    assert known.loc["k_T_pN_per_um", "verdict"] == D.verdict.KNOWN
    data = D.design(dataclasses.replace(LINEAR, k_T_calibration_sd_log=0.05, n_per_group=1e4, msd_sigma_log=0.1),
                    method="laplace").set_index("parameter")
    assert data.loc["k_T_pN_per_um", "verdict"] == diagnostics.IDENTIFIED_WORDS


def test_verdict_rule_edges():
    band = D.verdict.coverage_band(D.COHORTS, D.LEVEL)
    assert band[0] < D.LEVEL <= band[1]
    assert D.verdict.verdict(0.95, coverage=D.LEVEL, sd_ratio=1.0, band=band) == (diagnostics.IDENTIFIED_WORDS, "")
    text, note = D.verdict.verdict(0.5, coverage=0.2, sd_ratio=5.0, band=band)
    assert text == D.verdict.MISLEADING and "most studies" in note and "flattens" in note
    text, note = D.verdict.verdict(0.95, coverage=0.2, sd_ratio=5.0, band=band)  # identified stays, but warned
    assert text == diagnostics.IDENTIFIED_WORDS and "miss the truth" in note
    assert D.verdict.verdict(0.05, coverage=D.LEVEL, sd_ratio=1.0, band=band)[0].startswith("not identified")
    assert D.verdict.verdict(0.95, prior_contraction=0.99, data_contraction=0.2)[0] == D.verdict.KNOWN
    assert D.verdict.verdict(0.999, prior_contraction=0.95, data_contraction=0.95)[0] == diagnostics.IDENTIFIED_WORDS


THETA_BB_CASE = D.Design(groups={"untreated": {"theta_bb_um4_per_pN": 1e-3, "G_over_Ez": 4.28e-6}}, n_per_group=100,
                         k_T_pN_per_um=1.0)
"""Issue 27's case: NUTS fits of its cohorts report θ_bb not identified (sd of the log 3.4–3.7,
contraction < 0), k_T and G/E_z identified (benchmarks/design.py validate)."""


def test_large_studies_agree_with_the_laplace_limit():
    """From 10³ to 10⁹ cilia per group the grid posterior is the Laplace one (sd within 5 %,
    same verdict), and from 10 to 10⁶ the verdicts agree wherever the grid agrees with Laplace."""
    ns = (1e3, 1e4, 1e6, 1e9)  # one design at a time: every n shares the compiled function of the other tests
    for n, t in zip(ns, (D.design(THETA_BB_CASE, n_per_group=n) for n in ns)):
        params = t[~t.parameter.str.startswith("ratio")]
        np.testing.assert_allclose(params.posterior_sd_log, params.laplace_sd_log, rtol=0.05 if n > 1e3 else 0.5,
                                   err_msg=f"n = {n:g}")
        assert (params.verdict == diagnostics.IDENTIFIED_WORDS).all(), (n, params.verdict.tolist())
    for n in (10, 100, 1e4, 1e6):
        grid, laplace = (D.design(CLASSICAL, n_per_group=n, method=m) for m in ("grid", "laplace"))
        assert grid.verdict.tolist() == laplace.verdict.tolist(), n


def test_issue_27_theta_bb_case_is_not_identified_like_nuts():
    t = D.design(THETA_BB_CASE).set_index("parameter")
    assert t.loc["theta_bb_um4_per_pN", "verdict"] == D.verdict.MISLEADING
    assert (t.loc[["k_T_pN_per_um", "G_over_Ez"], "verdict"] == diagnostics.IDENTIFIED_WORDS).all()


def test_detection_limits_sit_where_their_definitions_cross():
    """The θ_bb limit is where the contraction crosses 0.9, the G/E_z fold where P(detect) reaches
    `DETECT_POWER` (re-evaluated independently at the returned values); more cilia lower both."""
    d = D.Design(groups={g: D.Design().groups[g] for g in ("untreated", "taxol")})
    limits = D.detection_limits(d, k_T_grid=(2.0,), n_grid=(25, 100)).set_index("n_per_group")
    assert (np.diff(limits.theta_bb_um4_per_pN_identified) < 0).all()
    assert (limits.theta_bb_um4_per_pN_weak <= limits.theta_bb_um4_per_pN_identified).all()
    assert (np.diff(limits.G_over_Ez_fold_detected_taxol) < 0).all()
    row = limits.loc[100]
    ref = d.groups["untreated"]
    at = dataclasses.replace(d, k_T_pN_per_um=2.0, n_per_group=100.0,
                             groups={"untreated": {**ref, "theta_bb_um4_per_pN": row.theta_bb_um4_per_pN_identified},
                                     "taxol": {**d.groups["taxol"],
                                               "G_over_Ez": ref["G_over_Ez"] / row.G_over_Ez_fold_detected_taxol}})
    t = D.design(at, method="laplace").set_index(["group", "parameter"])
    assert t.loc[("untreated", "theta_bb_um4_per_pN"), "contraction"] == pytest.approx(0.9, abs=0.03)
    assert t.loc[("taxol", "ratio_vs_untreated:G_over_Ez_ratio"), "p_detect"] == pytest.approx(D.DETECT_POWER, abs=0.05)


def test_recommend_keeps_the_budget_and_beats_the_default_design():
    """The recommended design spends at most the budget, stays in its bounds and gives the targets
    a smaller Laplace variance than the default design at the same count and recording time."""
    d = D.Design(groups={"untreated": D.Design().groups["untreated"]})
    budget, overhead = 20 * 400.0, 300.0
    best, tried = D.recommend(d, budget, overhead_s=overhead, n_grid=(10, 20), steps=60)
    assert best.n_per_group * (overhead + best.duration_s) <= budget * (1 + 1e-9)
    assert 0.5 <= best.k_T_pN_per_um <= 50 and 1.0 <= best.length_um[0] < best.length_um[1] <= 15.0
    assert best.duration_s >= D.minimum_duration_s(best)
    plain = dataclasses.replace(best, k_T_pN_per_um=d.k_T_pN_per_um, length_um=d.length_um)
    score = lambda x: float(np.sum(np.log(D.design(x, method="laplace").query("group != 'all'").laplace_sd_log ** 2)))
    assert score(best) < score(plain)
    assert set(tried.n_per_group) <= {10, 20}


@pytest.mark.parametrize("args, option", [
    (["--n-per-group", "2"], "--n-per-group"),
    (["--groups", "a,b,a"], "--groups"),
    (["--groups", "taxol,Taxol"], "--groups"),
    (["--length-range-um", "10,2"], "--length-range-um"),
    (["--length-range-um", "2000,10000"], "--length-range-um"),
    (["--k-trap-pn-per-um", "0"], "--k-trap-pn-per-um"),
    (["--k-trap-pn-per-um", "1e300"], "--k-trap-pn-per-um"),
    (["--sample-rate-hz", "0"], "--sample-rate-hz"),
    (["--msd-sigma-log", "0"], "--msd-sigma-log"),
    (["--length-sigma-um", "300"], "--length-sigma-um"),
    (["--effect", "taxol:G_over_Ez:-1"], "--effect"),
    (["--effect", "taxol:G:2"], "--effect"),
    (["--truth", "untreated:theta_bb_um4_per_pN=0"], "--truth"),
    (["--truth", "nope:G_over_Ez=1e-6"], "--truth"),
    (["--truth", "untreated=1"], "--truth"),
    (["--reference", "nope"], "--reference"),
])
def test_cli_refusals_name_the_option(tmp_path, capsys, args, option):
    out = tmp_path / "d.csv"
    assert main(["design", "-o", str(out), "--method", "laplace", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and option in err[0], err
    assert not out.exists()


def test_cli_any_groups_reference_and_truths(tmp_path):
    """Groups the paper did not study, another reference, and the reference's own true values."""
    out = tmp_path / "d.csv"
    assert main(["design", "-o", str(out), "--groups", "ctrl,drug", "--reference", "drug", "--n-per-group", "3",
                 "--truth", "drug:theta_bb_um4_per_pN=1e-3", "--truth", "ctrl:G_over_Ez=2e-6", "--method", "laplace"]) == 0
    t = pd.read_csv(out).set_index(["group", "parameter"])
    assert t.loc[("drug", "theta_bb_um4_per_pN"), "truth"] == pytest.approx(1e-3)
    assert t.loc[("ctrl", "ratio_vs_drug:G_over_Ez_ratio"), "truth"] == pytest.approx(2e-6 / 4.28e-6)


def test_candidate_information_adds_up_to_the_design_information():
    """n cilia at the quadrature nodes, weighted, carry exactly the design's information (the
    one-cilium expansions of `sequential` against the whole-design one of `laplace`)."""
    from jaxcilia.inference.design import laplace, sequential, table

    d = dataclasses.replace(CLASSICAL, length_sigma_um=0.3)
    nodes, weights = D.length_nodes(d)
    cands = [sequential.Candidate("a", float(L), d.k_T_pN_per_um, None) for L in nodes]
    info = sequential.candidate_information(d, cands)
    base = Cilium()
    whole = table._expected(laplace.inputs(d, base), base, variant_name="classical", length_sigma_um=0.3, grid=False)["I"]
    P = len(D.study.labels(d))  # the length population's rows: zero for a cilium chosen by its length
    np.testing.assert_allclose(np.einsum("c,cpq->pq", d.counts()[0] * weights, info)[:P, :P], np.asarray(whole)[:P, :P],
                               rtol=1e-8, atol=1e-10)
    assert not info[:, P:].any()


@pytest.fixture(scope="module")
def pilot_fit(tmp_path_factory):
    from jaxcilia.inference import fit
    from jaxcilia.report import save

    groups = {g: D.Design().groups[g] for g in ("untreated", "taxol")}
    df = D.simulate(D.Design(groups=groups, n_per_group=6, k_T_pN_per_um=2.0), np.random.default_rng(1))
    f = fit(df, chains=2, warmup=150, samples=150, compare=False, progress_bar=False, msd_error="se")
    folder = tmp_path_factory.mktemp("pilot") / "fit"
    save(f, folder)
    return f, folder


def test_next_measurement_ranks_candidates_and_stops(pilot_fit):
    f, _ = pilot_fit
    table, stop = D.next_measurement(f, [("taxol", "G_over_Ez")])
    assert (np.diff(table.gain_per_hour) <= 0).all() and (table.gain_nats >= -1e-12).all()
    assert table.iloc[0].group == "taxol"  # the untreated cilia inform taxol's G/E_z only through the shared k_T
    now = f.contraction().set_index(["group", "parameter"]).loc[("taxol", "G_over_Ez"), "posterior_sd_log"]
    assert stop["sd_log_now"]["taxol:G_over_Ez"] == pytest.approx(now, rel=0.02)
    assert stop["stop"] is False and stop["message"].startswith("next: a taxol cilium")
    assert D.next_measurement(f, [("taxol", "G_over_Ez")], stop_below=1.0)[1]["stop"] is True
    with pytest.raises(InputError, match="target"):
        D.next_measurement(f, [("taxol", "EI_pN_um2")])


def test_cli_from_fit(pilot_fit, tmp_path, capsys):
    _, folder = pilot_fit
    out = tmp_path / "next.csv"
    assert main(["design", "--from", str(folder), "--target", "taxol:G_over_Ez", "-o", str(out)]) == 0
    assert "next: a taxol cilium" in capsys.readouterr().out
    assert list(pd.read_csv(out).columns[:6]) == ["group", "length_um", "k_T_pN_per_um", "duration_s", "gain_nats",
                                                  "gain_per_hour"]
    assert main(["design", "--from", str(folder), "--target", "taxol", "-o", str(tmp_path / "x.csv")]) == 2
    assert "--target" in capsys.readouterr().err


def test_sequential_campaign_needs_fewer_cilia_than_the_uniform_design():
    """Two simulated campaigns (Laplace updates) to sd 0.4 of log G/E_z (taxol) from a pilot of 5
    per group: the sequential rule needs fewer cilia than the uniform plan (benchmarks/design.py
    sequential runs ten)."""
    from jaxcilia.inference.design.sequential import campaign

    d = D.Design(groups={g: D.Design().groups[g] for g in ("untreated", "taxol")}, n_per_group=5, k_T_pN_per_um=2.0)
    for seed in range(2):
        r = campaign(d, [("taxol", "G_over_Ez")], 0.4, 5, np.random.default_rng(seed))
        assert r["sequential"] < r["uniform"], r


def test_cli_sweeps_cohort_sizes_in_one_call_with_a_figure(tmp_path):
    out, png = tmp_path / "sweep.csv", tmp_path / "sweep.png"
    args = ["design", "-o", str(out), "--groups", "untreated,taxol", "--sweep-n-per-group", "10,3,100", "--figure", str(png),
            "--method", "laplace"]
    assert main(args) == 0
    t = pd.read_csv(out)
    assert sorted(t.n_per_group.unique()) == [3, 10, 100] and png.read_bytes()[:4] == b"\x89PNG"
    sd = t[t.parameter == "G_over_Ez"].groupby("n_per_group").laplace_sd_log.max()
    assert (np.diff(sd.to_numpy()) < 0).all()  # more cilia, narrower
    bad = ["design", "-o", str(tmp_path / "y.csv"), "--sweep-n-per-group", "2,10", "--method", "laplace"]
    assert main(bad) == 2 and not (tmp_path / "y.csv").exists()  # a count below fit's minimum


def test_many_designs_compile_once_per_shape():
    """`evaluate_many` again with the same shapes (other values) traces and compiles nothing:
    one executable of `table._expected_many` per structure and number of designs."""
    from jax import monitoring

    from jaxcilia.inference.design import table

    D.evaluate_many([CLASSICAL, dataclasses.replace(CLASSICAL, n_per_group=80.0)], method="laplace")
    size, events = table._expected_many._cache_size(), []

    def listen(name, secs, **kw):
        events.append(name)

    monitoring.register_event_duration_secs_listener(listen)
    try:
        again = D.evaluate_many([dataclasses.replace(CLASSICAL, k_T_pN_per_um=5.0),
                                 dataclasses.replace(CLASSICAL, n_per_group=20.0)], method="laplace")
    finally:
        monitoring.unregister_event_duration_listener(listen)
    assert table._expected_many._cache_size() == size
    assert not [e for e in events if "trace" in e or "compile" in e], events
    assert again[0].laplace_sd_log.iloc[0] != again[1].laplace_sd_log.iloc[0]  # the new values were used


def test_k_cil_contrast_of_a_classical_cantilever_is_the_EI_contrast():
    """k_cil = 3EI/L³ (eq 1a): the log k_cil ratio at any L_ref is the log EI ratio exactly, so its
    row equals the EI row, and its P(detect) is the normal power Φ(δ/sd − z) + Φ(−δ/sd − z)."""
    d = dataclasses.replace(CLASSICAL, groups={"a": {"EI_pN_um2": 30.0}, "b": {"EI_pN_um2": 36.0}}, n_per_group=20.0)
    t = D.design(d, method="laplace").set_index("parameter")
    ei, k = t.loc["ratio_vs_a:EI_ratio"], t.loc["ratio_vs_a:cilium_k_ratio"]
    for col in ("truth", "prior_sd_log", "posterior_sd_log", "laplace_sd_log", "p_detect"):
        assert k[col] == pytest.approx(ei[col], rel=1e-9), col
    z, delta = stats.norm.ppf(0.95), math.log(1.2)
    power = stats.norm.cdf(delta / k.posterior_sd_log - z) + stats.norm.cdf(-delta / k.posterior_sd_log - z)
    assert k.p_detect == pytest.approx(power, rel=1e-9) and 0.2 < power < 0.95


def test_k_cil_contrast_of_shells_against_sampled_laplace_posteriors():
    """Shells (eqs 5–6), where log k_cil is not linear in log G/E_z: the predicted sd of the log
    k_cil ratio at L_ref (first order) against draws of the Laplace Gaussian S pushed through
    `k_cilium` itself; P(detect) against the share of simulated estimates N(δ, sd²) whose 90 %
    interval excludes 1."""
    from jaxcilia.inference import population
    from jaxcilia.inference.design import laplace, table

    ref = D.Design().groups["untreated"]
    d = D.Design(groups={"untreated": ref, "taxol": {**ref, "G_over_Ez": ref["G_over_Ez"] / 1.05}}, n_per_group=400.0,
                 k_T_pN_per_um=2.0)
    row = D.design(d, method="laplace").set_index(["group", "parameter"]).loc[("taxol", "ratio_vs_untreated:cilium_k_ratio")]
    base = Cilium()
    S = np.asarray(table._expected(laplace.inputs(d, base), base, variant_name=d.variant,
                                   length_sigma_um=float(d.length_sigma_um), grid=False)["S"])
    labels = D.study.labels(d)
    rng = np.random.default_rng(0)
    z = rng.multivariate_normal(np.zeros(len(labels)), S[:len(labels), :len(labels)], size=4000)
    variant = population.get_variant(d.variant)
    L = d.reference_length_um
    assert L == 6.0

    def log_k(group):
        params = {p: d.groups[group][p] * np.exp(PRIORS[p].sigma_log * z[:, labels.index((group, p))])
                  for p in variant.parameters}
        return np.log(np.asarray(variant.k_cilium(base, L, params)))

    log_ratio = log_k("taxol") - log_k("untreated")
    truth = np.exp(np.mean(log_ratio))
    assert row.truth == pytest.approx(truth, rel=0.02)
    sd = np.std(log_ratio)
    assert row.laplace_sd_log == pytest.approx(sd, rel=0.05)
    estimates = math.log(row.truth) + sd * rng.standard_normal(20000)
    assert row.p_detect == pytest.approx(np.mean(np.abs(estimates) > stats.norm.ppf(0.95) * sd), abs=0.02)
    assert 0.1 < row.p_detect < 0.99


def _validation_benchmark():
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "design.py"
    spec = importlib.util.spec_from_file_location("design_benchmark", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_boundary_agreement_rule():
    """`agrees` (docs/science.md §9.1): other words count as agreement only where one cohort's
    predicted contraction range, widened by 2 MC se, holds the mark between the predicted and the
    realised contraction and holds the realised contraction itself."""
    B = _validation_benchmark()
    row = dict(contraction_q05=0.02, contraction_q95=0.2, contraction_mcse=0.02)
    t = pd.DataFrame([
        dict(row, predicted_verdict=diagnostics.NOT_IDENTIFIED_WORDS, realised_verdict=diagnostics.NOT_IDENTIFIED_WORDS,
             predicted_contraction=0.05, realised_contraction=-0.4),  # same words: agree
        dict(row, predicted_verdict=diagnostics.NOT_IDENTIFIED_WORDS, realised_verdict=diagnostics.WEAK_WORDS,
             predicted_contraction=0.07, realised_contraction=0.13),  # across 0.1, inside the range
        dict(row, predicted_verdict=diagnostics.NOT_IDENTIFIED_WORDS, realised_verdict=diagnostics.WEAK_WORDS,
             predicted_contraction=0.07, realised_contraction=0.5),  # across 0.1, far outside
        dict(row, predicted_verdict=diagnostics.WEAK_WORDS, realised_verdict=diagnostics.IDENTIFIED_WORDS,
             predicted_contraction=0.15, realised_contraction=0.95),  # 0.9 is outside the range
        dict(contraction_q05=0.3, contraction_q95=0.6, contraction_mcse=0.01, predicted_verdict=diagnostics.WEAK_WORDS,
             realised_verdict=diagnostics.NOT_IDENTIFIED_WORDS, predicted_contraction=0.45, realised_contraction=0.05),
    ])
    agree, boundary = B.agrees(t)
    assert agree.tolist() == [True, True, False, False, False]
    assert boundary.tolist() == [False, True, True, False, False]


@pytest.mark.slow
def test_validation_subset_small_cohort_against_nuts():
    """The fast subset of `benchmarks/design.py validate`: the 10-cilium design (k_T 2 pN/µm) against
    one converged NUTS fit of a cohort drawn from it — every parameter's verdict agrees (`agrees`:
    θ_bb sits at the 0.1 mark), the predicted sd is within 25 % where the realised contraction
    exceeds 0.2, and the fit's 90 % intervals cover the truths (predicted coverage, over 16 simulated
    cohorts, inside the binomial band of the nominal 0.9 for each)."""
    B = _validation_benchmark()
    name = "small cohort (k_T 2, 10)"
    pred = B.predictions([name], {})[name]
    t = pd.DataFrame(B._with_predictions(B._fit_rows(name, 0, chains=4, warmup=1000, samples=500, dense_mass=False),
                                         {name: pred}))
    assert t.converged.all(), t[["divergences", "r_hat", "ess_bulk"]].iloc[0].to_dict()
    agree, _ = B.agrees(t)
    assert agree.all(), t[["parameter", "predicted_contraction", "realised_contraction"]]
    data = t[t.realised_contraction > 0.2]
    assert len(data) == 2 and (np.abs(data.predicted_sd_log / data.realised_sd_log - 1) <= 0.25).all()
    assert (t.predicted_coverage >= D.verdict.coverage_band(D.COHORTS, D.LEVEL)[0]).all() and t.covered.all()
