"""MSD∞ fits: exact recovery on noise-free eq 13 / eq 3 curves, flags, and window errors."""

import math

import numpy as np
import pytest

from jaxcilia.analysis import FitOptions, fit_axis
from jaxcilia.analysis import fit as fit_module
from jaxcilia.errors import InputError
from jaxcilia.models.stochastic import msd_overdamped, msd_trapped
from test_analysis_calibration import ou_traces

KBT = 4.3097e-3


def _fit_curve(t_s, curve, model, dt_s):
    """Fit one noise-free curve; returns (MSD∞, τ[, p]), converged, rms."""
    weight = np.ones_like(t_s)
    theta, ok, _, rms = fit_module._fit(t_s, curve, weight, model, dt_s)
    values = np.concatenate([np.exp(theta[0, :2]), theta[0, 2:]])
    return values, bool(ok[0]), float(rms[0])


def test_noise_free_overdamped_curve_is_recovered():
    k, gamma, dt = 12.0, 12.0 * 7e-4, 1e-4
    t = np.unique(np.round(np.geomspace(1, 100, 40))) * dt
    curve = np.asarray(msd_overdamped(t, k, gamma, KBT))
    (a, tau), ok, rms = _fit_curve(t, curve, "overdamped", dt)
    assert ok and rms < 1e-9
    assert a == pytest.approx(2 * KBT / k, rel=1e-8) and tau == pytest.approx(gamma / k, rel=1e-8)


def test_noise_free_inertial_curve_is_recovered():
    # Momentum time m/γ = 2 dt is resolved by the lags, so eq 3 pins it down.
    k, gamma, dt = 12.0, 12.0 * 2e-3, 1e-4
    mass = gamma * 2e-4
    t = np.unique(np.round(np.geomspace(1, 200, 50))) * dt
    curve = np.asarray(msd_trapped(t, k, gamma, mass, KBT))
    (a, tau, p), ok, rms = _fit_curve(t, curve, "inertial", dt)
    assert ok and rms < 1e-8
    assert a == pytest.approx(2 * KBT / k, rel=1e-7)
    assert tau == pytest.approx(gamma / k, rel=1e-6) and tau * p**2 == pytest.approx(mass / gamma, rel=1e-5)


def test_inertial_fit_of_overdamped_data_converges_to_zero_mass():
    k, gamma, dt = 12.0, 12.0 * 7e-4, 1e-4
    t = np.unique(np.round(np.geomspace(1, 100, 40))) * dt
    curve = np.asarray(msd_overdamped(t, k, gamma, KBT))
    (a, tau, p), ok, rms = _fit_curve(t, curve, "inertial", dt)
    assert ok and a == pytest.approx(2 * KBT / k, rel=1e-7) and tau * p**2 < 1e-3 * dt


def test_fit_axis_on_ou_trace_reports_consistent_columns():
    k, tau, dt = 15.5, 5e-4, 1e-4
    x = ou_traces(1, 2**15, dt, k, k * tau, KBT, seed=3)[0, :, 0]
    fit = fit_axis(x, dt)
    assert fit.status == "ok" and fit.converged
    assert abs(fit.msd_inf_um2 - 2 * KBT / k) < 4 * fit.msd_inf_se_um2
    assert abs(fit.tau_s - tau) < 4 * fit.tau_se_s
    assert fit.n_blocks >= fit_module.MIN_BLOCKS and fit.lags_s[-1] < fit.block_s
    assert math.isnan(fit.momentum_time_s)
    subsets = fit_axis(x, dt, FitOptions(se_method="subsets"))
    assert subsets.msd_inf_se_um2 == fit.msd_inf_subsets_se_um2 and subsets.msd_inf_um2 == fit.msd_inf_um2


def test_random_walk_has_no_plateau_and_is_flagged():
    x = np.random.default_rng(0).standard_normal(20_000).cumsum()
    fit = fit_axis(x, 1e-4)
    assert fit.status.startswith("not_converged") and not fit.converged
    assert math.isnan(fit.msd_inf_um2) and math.isnan(fit.msd_inf_se_um2)


def test_trace_shorter_than_the_window_needs_is_an_input_error():
    x = ou_traces(1, 3000, 1e-4, 10.0, 10.0 * 2e-3, KBT, seed=1)[0, :, 0]
    with pytest.raises(InputError, match="short.npz.*n_samples.*needs at least"):
        fit_axis(x, 1e-4, where="short.npz")


def test_bad_options_are_input_errors():
    with pytest.raises(InputError, match="model"):
        FitOptions(model="quantum")
    with pytest.raises(InputError, match="se_method"):
        FitOptions(se_method="vibes")
