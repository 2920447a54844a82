"""Least squares: exact recovery on noise-free data, Jacobian SEs against replicate spread,
and the unidentified basal-body term flagged."""

import numpy as np
import pytest

from jaxcilia.inference import lsq, population, read_cohort
from jaxcilia.inference.synthetic import simulate_cohort
from jaxcilia.params import Cilium

GROUPS = {"untreated": {"G_over_Ez": 4.28e-6}, "taxol": {"G_over_Ez": 4.04e-7}}


def test_noise_free_shell_cohort_is_recovered_exactly():
    df = simulate_cohort(np.random.default_rng(1), GROUPS, n_per_group=12, length_sigma_um=0.0,
                         msd_sigma_log=0.0, variant="shell")
    table = lsq.to_frame(lsq.paper_protocol(population.get_variant("shell"), Cilium(), read_cohort(df)))
    free = table[~table.fixed]
    assert free.converged.all() and free.identifiable.all()
    got = {(r.stage, r.group, r.parameter): r.estimate for r in free.itertuples()}
    assert got[("reference", "all", "k_T_pN_per_um")] == pytest.approx(15.5, rel=1e-6)
    assert got[("per-group", "taxol", "G_over_Ez")] == pytest.approx(4.04e-7, rel=1e-5)
    assert got[("joint", "taxol", "G_over_Ez")] == pytest.approx(4.04e-7, rel=1e-5)


def test_jacobian_se_matches_replicate_spread():
    """Across 40 noisy replicates the sd of log G/E_z estimates agrees with the mean Jacobian se
    (sd of a sample sd of 40 is ≈ 11 %; tolerance 35 %)."""
    v = population.get_variant("shell")
    fn, layout = lsq._residual_fn(v, 2), lsq._layout(v, ("untreated", "taxol"))
    logs, ses = [], []
    for seed in range(40):
        df = simulate_cohort(np.random.default_rng(100 + seed), GROUPS, n_per_group=15, length_sigma_um=0.0,
                             msd_sigma_log=0.005, variant="shell")
        s = lsq.fit_stage("per-group", fn, layout, Cilium(), read_cohort(df), ["taxol"], [("taxol", "G_over_Ez")],
                          {lsq.K_T: 15.5})
        value, se_log = s.free[("taxol", "G_over_Ez")]
        logs.append(np.log(value))
        ses.append(se_log)
    assert np.std(logs, ddof=1) == pytest.approx(np.mean(ses), rel=0.35)


def test_unidentified_basal_body_is_flagged():
    df = simulate_cohort(np.random.default_rng(2), n_per_group=10, msd_sigma_log=0.05, length_sigma_um=0.0)
    stages = lsq.paper_protocol(population.get_variant("shell-bb"), Cilium(), read_cohort(df))
    ref = stages[0]
    assert ref.stage == "reference"
    assert not ref.identifiable
    assert np.isinf(ref.free[("untreated", "theta_bb_um4_per_pN")][1])
    assert np.isfinite(ref.free[lsq.K_T][1])
    assert ref.free[lsq.K_T][0] == pytest.approx(15.5, rel=0.05)
