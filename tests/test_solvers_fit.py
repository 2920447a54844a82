"""Full-curve gradient fits recover known parameters from simulated traces."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxcilia as jc
from jaxcilia import solvers
from jaxcilia.models import cilium as cm

RATE_HZ = 1e4
BEAM_PATHS = ("shell.E_z_pN_per_um2", "drag_per_length_pN_s_per_um2", "trap.k_T_pN_per_um")
TIP_PATHS = ("drag_per_length_pN_s_per_um2", "trap.k_T_pN_per_um")


def _perturbed(c, paths, factors):
    return jc.params.from_unconstrained(c, paths, jc.params.to_unconstrained(c, paths) + jnp.log(jnp.array(factors)))


def _truth(c, paths):
    return np.exp(np.asarray(jc.params.to_unconstrained(c, paths)))


def test_beam_fit_recovers_EI_drag_and_trap():
    """EI (via E_z), γ₀ and k_T from the whole MSD curve of simulated beam traces, within 4σ."""
    n_nodes = 6
    c = solvers.with_explicit_drag(jc.Cilium(trap=jc.Trap(1.0)))
    xy = solvers.simulate_beam(c, jax.random.key(11), 20000, RATE_HZ, 8, n_nodes, basal_body=False)
    lags = np.unique(np.round(np.geomspace(1, 400, 12)).astype(int))
    mean, cov, _ = solvers.msd_curves(xy, lags, n_segments=10)
    model = lambda tree, t: solvers.beam_msd(tree, t, n_nodes, clamped=True, basal_body=False)
    fit = solvers.fit_msd_curve(
        model, _perturbed(c, BEAM_PATHS, [2.0, 0.6, 1.5]), BEAM_PATHS, lags / RATE_HZ, mean, np.sqrt(np.diag(cov)), cov
    )
    assert fit.converged, fit.status
    truth = _truth(c, BEAM_PATHS)
    assert np.all(np.abs(fit.values - truth) < 4 * fit.se), (fit.values, truth, fit.se)
    assert np.all(fit.se < 0.15 * truth)
    ei, ei_se = fit.derived(cm.EI_pN_um2)
    assert abs(ei - float(cm.EI_pN_um2(c))) < 4 * ei_se
    np.testing.assert_allclose(ei_se / ei, fit.se[0] / fit.values[0], rtol=1e-6)


def test_tip_fit_recovers_drag_and_trap_and_flags_unconverged():
    c = solvers.with_explicit_drag(jc.Cilium(trap=jc.Trap(4.0)))
    xy = solvers.simulate_tip(c, jax.random.key(12), 40000, RATE_HZ, 4)
    lags = np.unique(np.round(np.geomspace(1, 300, 10)).astype(int))
    mean, cov, _ = solvers.msd_curves(xy, lags, n_segments=10)
    model = lambda tree, t: solvers.tip_msd(tree, t)
    start = _perturbed(c, TIP_PATHS, [1.5, 0.7])
    args = (model, start, TIP_PATHS, lags / RATE_HZ, mean, np.sqrt(np.diag(cov)), cov)
    fit = solvers.fit_msd_curve(*args)
    assert fit.converged, fit.status
    truth = _truth(c, TIP_PATHS)
    assert np.all(np.abs(fit.values - truth) < 4 * fit.se), (fit.values, truth, fit.se)
    assert np.all(fit.se < 0.1 * truth)
    stopped = solvers.fit_msd_curve(*args, max_steps=2)
    assert not stopped.converged and stopped.status.startswith("not_converged")


def test_sandwich_covariance_reduces_to_least_squares_for_independent_points():
    """With C = diag(σ²) the sandwich equals (JᵀWJ)⁻¹ (and is invariant to rescaling σ)."""
    c = solvers.with_explicit_drag(jc.Cilium(trap=jc.Trap(4.0)))
    lags = jnp.geomspace(1e-4, 3e-2, 8)
    model = lambda tree, t: solvers.tip_msd(tree, t)
    data = model(c, lags)
    sigma = 0.02 * data
    plain = solvers.fit_msd_curve(model, c, TIP_PATHS, lags, data, sigma)
    sandwich = solvers.fit_msd_curve(model, c, TIP_PATHS, lags, data, 3 * sigma, jnp.diag(sigma**2))
    np.testing.assert_allclose(sandwich.covariance, plain.covariance, rtol=1e-6)
    np.testing.assert_allclose(plain.values, _truth(c, TIP_PATHS), rtol=1e-8)


def test_unidentifiable_parameters_are_flagged():
    """Without basal-body noise the tip MSD depends on E_z and k_T only through k_eff (eq 6)."""
    c = solvers.with_explicit_drag(jc.Cilium(trap=jc.Trap(4.0)))
    c = eqx.tree_at(lambda t: t.basal_body.theta_bb_um4_per_pN, c, 0.0)
    lags = jnp.geomspace(1e-4, 3e-2, 8)
    model = lambda tree, t: solvers.tip_msd(tree, t)
    data = model(c, lags)
    fit = solvers.fit_msd_curve(model, c, ("shell.E_z_pN_per_um2",) + TIP_PATHS, lags, data, 0.02 * data)
    assert not fit.converged and fit.status.startswith("not_identifiable")
