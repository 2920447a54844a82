"""Calibration on synthetic truth: MSD∞ and PSD estimates are unbiased and their error bars cover.

Overdamped OU traces with known k and γ come from the exact discretisation
x_{n+1} = c·x_n + σ√(1 − c²)·ξ_n, c = e^{−k dt/γ}, σ² = k_BT/k, x_0 ~ N(0, σ²).
Each 2-D trace gives two independent axes. Tolerances: the bias test allows 3 standard
errors of the mean; coverage must be within ±5 points of 68 % / 95 % (with 600 axes the
binomial sd is 1.9 / 0.9 points, so ±5 points is ≥ 2.6 sd).
"""

import math

import numpy as np
import pytest
from scipy import signal, stats

from jaxcilia import units
from jaxcilia.analysis import FitOptions, fit_axis, fit_psd

KBT = float(units.kbt_pN_um(units.celsius_to_kelvin(39.0)))
K_PN_PER_UM = 15.5
DT_S = 1e-4
TAU_S = 4 * DT_S
GAMMA = K_PN_PER_UM * TAU_S
N_TRACES = 300
N_SAMPLES = 2**14


def ou_traces(n_traces, n_samples, dt_s, k_pN_per_um, gamma_pN_s_per_um, kbt_pN_um, seed, n_axes=1):
    """Exact-discretisation overdamped OU traces, shape (n_traces, n_samples, n_axes), µm."""
    rng = np.random.default_rng(seed)
    c = math.exp(-k_pN_per_um * dt_s / gamma_pN_s_per_um)
    sigma = math.sqrt(kbt_pN_um / k_pN_per_um)
    noise = rng.standard_normal((n_traces, n_axes, n_samples)) * sigma * math.sqrt(1.0 - c * c)
    noise[:, :, 0] = rng.standard_normal((n_traces, n_axes)) * sigma
    return np.moveaxis(signal.lfilter([1.0], [1.0, -c], noise, axis=-1), 1, 2)


@pytest.fixture(scope="module")
def axes():
    traces = ou_traces(N_TRACES, N_SAMPLES, DT_S, K_PN_PER_UM, GAMMA, KBT, seed=20261213, n_axes=2)
    return traces.transpose(0, 2, 1).reshape(-1, N_SAMPLES)


@pytest.fixture(scope="module")
def msd_fits(axes):
    return [fit_axis(x, DT_S, FitOptions(n_boot=200, seed=i)) for i, x in enumerate(axes)]


def _coverage(estimate, se, truth, quantiles):
    z = np.abs((np.asarray(estimate) - truth) / np.asarray(se))
    return [float(np.mean(z <= q)) for q in quantiles]


def _check_unbiased_and_covering(estimate, se, truth, quantiles=(stats.norm.ppf(0.84), stats.norm.ppf(0.975))):
    estimate, se = np.asarray(estimate), np.asarray(se)
    assert np.all(np.isfinite(estimate)) and np.all(se > 0)
    sem = estimate.std(ddof=1) / math.sqrt(estimate.size)
    assert abs(estimate.mean() - truth) < 3 * sem, (estimate.mean(), truth, sem)
    c68, c95 = _coverage(estimate, se, truth, quantiles)
    assert abs(c68 - 0.68) <= 0.05 and abs(c95 - 0.95) <= 0.05, (c68, c95)


def test_msd_inf_bootstrap_unbiased_and_covers(msd_fits):
    assert all(f.status == "ok" for f in msd_fits)
    truth = 2 * KBT / K_PN_PER_UM
    _check_unbiased_and_covering([f.msd_inf_um2 for f in msd_fits], [f.msd_inf_se_um2 for f in msd_fits], truth)


def test_msd_inf_subsets_error_bar_covers_with_student_t(msd_fits):
    """The paper's error bar (spread of independent pieces) on the full-trace estimate."""
    truth = 2 * KBT / K_PN_PER_UM
    dof = FitOptions().n_subsets - 1
    quantiles = (stats.t.ppf(0.84, dof), stats.t.ppf(0.975, dof))
    estimate = [f.msd_inf_um2 for f in msd_fits]
    _check_unbiased_and_covering(estimate, [f.msd_inf_subsets_se_um2 for f in msd_fits], truth, quantiles)


def test_relaxation_time_unbiased_and_covers(msd_fits):
    _check_unbiased_and_covering([f.tau_s for f in msd_fits], [f.tau_se_s for f in msd_fits], TAU_S)


def test_equipartition_unbiased_and_covers(msd_fits):
    truth = 2 * KBT / K_PN_PER_UM
    estimate = [f.msd_inf_equipartition_um2 for f in msd_fits]
    _check_unbiased_and_covering(estimate, [f.msd_inf_equipartition_se_um2 for f in msd_fits], truth)


def test_psd_corner_and_stiffness_unbiased_and_cover(axes):
    fits = [fit_psd(x, 1 / DT_S, KBT)[0] for x in axes]
    assert all(f.converged for f in fits)
    corner = K_PN_PER_UM / (2 * math.pi * GAMMA)
    _check_unbiased_and_covering([f.corner_hz for f in fits], [f.corner_se_hz for f in fits], corner)
    _check_unbiased_and_covering([f.k_pN_per_um for f in fits], [f.k_se_pN_per_um for f in fits], K_PN_PER_UM)
    _check_unbiased_and_covering([f.msd_inf_um2 for f in fits], [f.msd_inf_se_um2 for f in fits], 2 * KBT / K_PN_PER_UM)
