"""Closed forms on the parameter tree (`models.cilium`) against their definitions (eqs 1b,
6, 7, 13), a Lyapunov solution of the Langevin equation, and limits."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from jaxcilia import params
from jaxcilia.models import cilium as cm
from jaxcilia.models import shell

msd_jit = jax.jit(cm.msd)


def _cilium(length=5.0, **kw):
    return params.Cilium(geometry=params.Geometry(length_um=length), **kw)


def test_k_cilium_is_the_shell_cantilever_in_series_with_the_base():
    c = _cilium(4.0)
    kbt = 1.380649e-5 * 312.15
    p = float(shell.persistence_length_um(c.shell, 4.0, kbt))
    clamped = 3 * 9 * p * kbt / 4.0**3  # eq 6 with 9 uncoupled shells
    assert float(cm.k_cilium(c)) == pytest.approx(clamped, rel=1e-13)
    assert float(cm.k_eff(c)) == pytest.approx(clamped + 15.5, rel=1e-13)
    hinged = _cilium(4.0, basal_body=params.BasalBody(J_pN_um_per_rad=2.0))
    assert 1 / float(cm.k_cilium(hinged)) == pytest.approx(1 / clamped + 4.0**2 / 2.0, rel=1e-13)


def test_drag_defaults_to_resistive_force_theory():
    c = _cilium(6.0)
    eta = float(c.fluid.viscosity_pN_s_per_um2)
    zeta = 4 * math.pi * eta / (math.log(6.0 / 0.1) + 0.5)
    assert float(cm.drag_per_length(c)) == pytest.approx(zeta, rel=1e-14)
    assert float(cm.drag(c)) == pytest.approx(zeta * 6.0, rel=1e-14)  # γ = γ₀L
    assert float(cm.msd_bb_um2_s(c)) == pytest.approx(5.89e-6 * zeta, rel=1e-14)  # MSD_bb = θ_bb γ₀
    fixed = _cilium(6.0, drag_per_length_pN_s_per_um2=0.5)
    assert float(cm.drag_per_length(fixed)) == 0.5
    assert float(cm.drag(fixed)) == pytest.approx(3.0, rel=1e-15)


def test_msd_inf_matches_the_stationary_langevin_variance():
    c = _cilium(3.0, drag_per_length_pN_s_per_um2=2e-3, basal_body=params.BasalBody(theta_bb_um4_per_pN=4e-4))
    k_cil, k_eff, gamma = float(cm.k_cilium(c)), float(cm.k_eff(c)), float(cm.drag(c))
    kbt, msd_bb = float(c.kbt_pN_um), float(cm.msd_bb_um2_s(c))
    m = 0.1 * gamma**2 / k_eff
    a = np.array([[0.0, 1.0], [-k_eff / m, -gamma / m]])
    q = np.diag([0.0, (2 * kbt * gamma + k_cil**2 * msd_bb) / m**2])
    plateau = 2 * scipy.linalg.solve_continuous_lyapunov(a, -q)[0, 0]
    assert float(cm.msd_inf(c)) == pytest.approx(plateau, rel=1e-9)
    assert float(cm.msd_inf(c)) > 2 * kbt / k_eff  # the active part adds


@pytest.mark.parametrize("inertia", [0.1, 10.0])  # m in units of γ²/k_eff: over-, underdamped
def test_msd_with_basal_noise_matches_the_langevin_autocorrelation(inertia):
    # MSD(t) = 2(Σ_xx − [e^{At}Σ]_xx) for the linear SDE with both white noises (eq 7)
    c = _cilium(3.0, drag_per_length_pN_s_per_um2=2e-3, basal_body=params.BasalBody(theta_bb_um4_per_pN=4e-4))
    k_cil, k_eff, gamma = float(cm.k_cilium(c)), float(cm.k_eff(c)), float(cm.drag(c))
    kbt, msd_bb = float(c.kbt_pN_um), float(cm.msd_bb_um2_s(c))
    m = inertia * gamma**2 / k_eff
    a = np.array([[0.0, 1.0], [-k_eff / m, -gamma / m]])
    q = np.diag([0.0, (2 * kbt * gamma + k_cil**2 * msd_bb) / m**2])
    sigma = scipy.linalg.solve_continuous_lyapunov(a, -q)
    t = np.array([0.05, 0.3, 1.0, 4.0]) * max(gamma / k_eff, 2 * m / gamma)
    expected = [2 * (sigma[0, 0] - (scipy.linalg.expm(a * x) @ sigma)[0, 0]) for x in t]
    np.testing.assert_allclose(np.asarray(msd_jit(c, jnp.asarray(t), m)), expected, rtol=1e-8)


def test_msd_inf_does_not_depend_on_the_drag():
    # with θ_bb = MSD_bb/γ₀ held, γ₀ cancels from eq 7 (docs/science.md §4.3: drag changes dynamics only)
    a = _cilium(5.0, drag_per_length_pN_s_per_um2=1e-3)
    b = _cilium(5.0, drag_per_length_pN_s_per_um2=0.5)
    assert float(cm.msd_inf(a)) == pytest.approx(float(cm.msd_inf(b)), rel=1e-15)
    assert float(cm.relaxation_time_s(b)) == pytest.approx(500 * float(cm.relaxation_time_s(a)), rel=1e-13)


def test_msd_approaches_msd_inf_at_long_times_and_vanishes_at_zero():
    c = _cilium(5.0)
    tau = float(cm.relaxation_time_s(c))
    t = jnp.asarray(tau * np.array([0.0, 50.0, 1e3]))
    plateau = float(cm.msd_inf(c))
    for mass in (0.0, 1.6e-10):
        out = np.asarray(msd_jit(c, t, mass))
        assert out[0] == 0.0
        assert out[1] == pytest.approx(plateau, rel=1e-14)
        assert out[2] == pytest.approx(plateau, rel=1e-13)


def test_relaxation_time_is_the_eq_13_decay_time():
    c = _cilium(7.0)
    tau = float(cm.relaxation_time_s(c))
    assert tau == pytest.approx(float(cm.drag(c)) / float(cm.k_eff(c)), rel=1e-15)
    # eq 13: MSD(τ) = MSD∞(1 − 1/e), MSD(2τ) = MSD∞(1 − 1/e²)
    out = np.asarray(msd_jit(c, jnp.array([tau, 2 * tau]), 0.0))
    plateau = float(cm.msd_inf(c))
    np.testing.assert_allclose(out, plateau * (1 - np.exp([-1.0, -2.0])), rtol=1e-13)


def test_tree_level_closed_forms_vmap_over_lengths_and_differentiate():
    lengths = jnp.linspace(2.0, 10.0, 5)

    @jax.jit
    def f(length):
        return cm.msd_inf(_cilium(length))

    batched = np.asarray(jax.jit(jax.vmap(f))(lengths))
    np.testing.assert_allclose(batched, [float(f(x)) for x in lengths], rtol=1e-14)
    assert np.all(np.isfinite(batched))
    h = 1e-5
    for x in (2.0, 6.0):
        fd = (float(f(x + h)) - float(f(x - h))) / (2 * h)
        assert float(jax.grad(f)(x)) == pytest.approx(fd, rel=1e-6)
