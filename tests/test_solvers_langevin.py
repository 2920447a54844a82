"""Trapped-tip Langevin solvers against eqs 3, 7, 13 and the QPD detector model.

Statistical checks use fixed keys and tolerances of 4 standard errors estimated from the
spread over independent traces.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcilia as jc
from jaxcilia import solvers, traces
from jaxcilia.analysis import fit as analysis_fit
from jaxcilia.analysis import msd_batch
from jaxcilia.models import cilium as cm
from jaxcilia.models import stochastic

RATE_HZ = 1e4
DT_S = 1.0 / RATE_HZ


def _active(theta_bb=0.1, k_T=2.0):
    """A tree where the basal-body term of eq 7 is comparable to the thermal one."""
    c = jc.Cilium(trap=jc.Trap(k_T))
    return eqx.tree_at(lambda t: t.basal_body.theta_bb_um4_per_pN, c, theta_bb)


def _per_trace_msd(xy, lags):
    """MSD of each trace and axis at integer lags: (n_traces·2, n_lags)."""
    series = [xy[i, :, a] for i in range(xy.shape[0]) for a in range(xy.shape[2])]
    return np.stack(msd_batch(series, max_lag=int(max(lags))))[:, lags]


def _assert_agree(curves, expected, n_se=4.0):
    mean = curves.mean(axis=0)
    se = curves.std(axis=0, ddof=1) / np.sqrt(curves.shape[0])
    assert np.all(np.abs(mean - expected) < n_se * se), (mean, expected, se)
    return mean, se


@pytest.mark.parametrize("mass", [0.0, 1e-9, 1.0e-6, 1.4e-6, 1e-5])
@pytest.mark.parametrize("basal_body", [False, True])
def test_lyapunov_msd_equals_eq3(mass, basal_body):
    """Lyapunov + expm MSD equals eq 3 (eq 13 at m = 0) with the eq 7 plateau, in every regime."""
    c = _active()
    lags = jnp.geomspace(1e-6, 1.0, 25)
    got = solvers.tip_msd(c, lags, mass, basal_body)
    shape = stochastic.msd_trapped(lags, cm.k_eff(c), cm.drag(c), mass, c.kbt_pN_um)
    plateau = cm.msd_inf(c) if basal_body else stochastic.msd_inf_passive(cm.k_eff(c), c.kbt_pN_um)
    want = shape / stochastic.msd_inf_passive(cm.k_eff(c), c.kbt_pN_um) * plateau
    np.testing.assert_allclose(got, want, rtol=1e-9)


def test_lyapunov_msd_gradient_matches_closed_form():
    lags = jnp.array([1e-4, 1e-3, 1e-2])
    g_exact = jax.jit(jax.grad(lambda k: solvers.tip_msd(jc.Cilium(trap=jc.Trap(k)), lags, 1e-5).sum()))(15.5)
    g_closed = jax.grad(lambda k: cm.msd(jc.Cilium(trap=jc.Trap(k)), lags, 1e-5).sum())(15.5)
    np.testing.assert_allclose(g_exact, g_closed, rtol=1e-8)


@pytest.mark.parametrize("basal_body", [False, True])
def test_overdamped_simulation_matches_eq13_and_eq7(basal_body):
    c = _active()
    xy = np.asarray(solvers.simulate_tip(c, jax.random.key(1), 8000, RATE_HZ, 24, basal_body=basal_body))
    tau = float(cm.relaxation_time_s(c))
    lags = np.array([1, 3, 10, 30, int(15 * tau / DT_S)])
    curves = _per_trace_msd(xy, lags)
    expected = np.asarray(solvers.tip_msd(c, lags * DT_S, 0.0, basal_body))
    np.testing.assert_allclose(expected, cm.msd(c, lags * DT_S) if basal_body else expected)
    mean, se = _assert_agree(curves, expected)
    thermal = float(stochastic.msd_inf_passive(cm.k_eff(c), c.kbt_pN_um))
    active = float(cm.msd_inf(c))
    assert active > 1.5 * thermal
    plateau = active if basal_body else thermal
    other = thermal if basal_body else active
    assert abs(mean[-1] - plateau) < 4 * se[-1] < abs(mean[-1] - other) / 4


def test_inertial_simulation_matches_eq3_underdamped():
    """m above γ²/4k_eff: the MSD overshoots its plateau, as eq 3 with imaginary Ω says."""
    c = jc.Cilium()
    mass = 1e-5
    assert float(cm.drag(c)) ** 2 < 4 * mass * float(cm.k_eff(c))
    xy = np.asarray(solvers.simulate_tip(c, jax.random.key(2), 6000, RATE_HZ, 16, mass_pN_s2_per_um=mass))
    lags = np.array([1, 5, 12, 25, 40, 80])
    expected = np.asarray(cm.msd(c, lags * DT_S, mass))
    assert expected.max() > 1.2 * float(cm.msd_inf(c))
    _assert_agree(_per_trace_msd(xy, lags), expected)


def test_stiff_inertial_sampler_is_exact():
    """A real cilium mass (m/γ ~ 10 ns ≪ Δ): the exact update stays stable and overdamped-like."""
    c = jc.Cilium()
    mass = float(c.geometry.mass_per_length_pN_s2_per_um2 * c.geometry.length_um)
    xy = np.asarray(solvers.simulate_tip(c, jax.random.key(3), 4000, RATE_HZ, 16, mass_pN_s2_per_um=mass))
    lags = np.array([1, 4, 20])
    _assert_agree(_per_trace_msd(xy, lags), np.asarray(cm.msd(c, lags * DT_S, mass)))


def test_diffrax_route_matches_eq13():
    c = _active()
    ts = jnp.arange(200, dtype=jnp.float64) * DT_S
    solve = jax.jit(jax.vmap(lambda k: solvers.solve_tip_sde(c, k, ts, DT_S)))
    x = np.asarray(solve(jax.random.split(jax.random.key(4), 24)))
    lags = np.array([1, 3, 10])
    curves = np.stack(msd_batch(list(x), max_lag=10))[:, lags]
    _assert_agree(curves, np.asarray(cm.msd(c, lags * DT_S)))


def test_same_key_same_traces():
    c = jc.Cilium()
    a = solvers.simulate_tip(c, jax.random.key(7), 300, RATE_HZ, 2)
    b = solvers.simulate_tip(c, jax.random.key(7), 300, RATE_HZ, 2)
    d = solvers.simulate_tip(c, jax.random.key(8), 300, RATE_HZ, 2)
    assert a.shape == (2, 300, 2)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, d)


def test_detector_is_the_inverse_of_qpd_decoding():
    det = solvers.Detector(adc_bits=None)
    xy = jnp.array([[0.01, -0.02], [0.0, 0.0], [-0.1, 0.07]])
    v = solvers.quadrant_voltages(jax.random.key(0), xy, det, RATE_HZ)
    np.testing.assert_allclose(v.sum(axis=1), det.sum_volts, rtol=1e-14)
    np.testing.assert_allclose(traces.qpd_to_xy_um(v, det.sensitivity_um), xy, atol=1e-15)


def test_low_pass_step_response():
    f3db = 800.0
    u = jnp.ones((50, 1)).at[0].set(0.0)
    v = solvers.low_pass(u, RATE_HZ, f3db)[:, 0]
    n = jnp.arange(50, dtype=jnp.float64)
    np.testing.assert_allclose(v[1:], -jnp.expm1(-2 * jnp.pi * f3db * n[1:] * DT_S), rtol=1e-12)
    np.testing.assert_array_equal(solvers.low_pass(u, RATE_HZ, jnp.inf), u)


def test_detector_noise_and_quantisation():
    det = solvers.Detector(noise_volts_rms=0.01, adc_bits=12, adc_range_volts=4.0)
    xy = jnp.zeros((20000, 2))
    v = np.asarray(solvers.quadrant_voltages(jax.random.key(5), xy, det, RATE_HZ))
    step = 4.0 / 2**12
    np.testing.assert_allclose(v / step, np.round(v / step), atol=1e-9)
    x = np.asarray(traces.normalised_signal(v))[:, 0]
    # x = (sum of four independent noises)/ΣQ, plus four quantisation errors of variance step²/12.
    want = (4 * 0.01**2 + 4 * step**2 / 12) / 4.0**2
    assert abs(x.var() / want - 1) < 4 * np.sqrt(2 / x.size)


def test_bad_detector_settings_raise():
    with pytest.raises(ValueError, match="sensitivity_um"):
        solvers.Detector(sensitivity_um=-1.0)
    with pytest.raises(ValueError, match="adc_bits"):
        solvers.Detector(adc_bits=0)


def test_round_trip_through_trace_file_and_analysis(tmp_path):
    """simulate → QPD volts → HDF5 → read_trace → analysis fit: MSD∞ and k_eff within the reported error."""
    c = jc.Cilium()
    det = solvers.Detector(noise_volts_rms=2e-4, bandwidth_hz=5e4)
    xy = solvers.simulate_tip(c, jax.random.key(6), 60000, RATE_HZ, 1)[0]
    volts = solvers.quadrant_voltages(jax.random.key(7), xy, det, RATE_HZ)
    meta = {"sample_rate_hz": RATE_HZ, "cilium_id": "sim", "length_um": 5.0, "qpd_sensitivity_um": 0.5}
    path = traces.write_trace(tmp_path / "t.h5", qpd=np.asarray(volts), metadata=meta)
    trace = traces.read_trace(path)
    k_eff = float(cm.k_eff(c))
    for axis in range(2):
        fit = analysis_fit.fit_axis(trace.xy_um[:, axis], trace.dt_s)
        assert fit.status == "ok"
        assert abs(fit.msd_inf_um2 - float(cm.msd_inf(c))) < 4 * fit.msd_inf_se_um2
        k_fit = 2 * c.kbt_pN_um / fit.msd_inf_um2
        assert abs(k_fit - k_eff) < 4 * k_fit * fit.msd_inf_se_um2 / fit.msd_inf_um2
