"""Hydrodynamics and cantilever dynamics (eqs 14–16) against scipy root finding, the
Σ 1/C_n⁴ = 1/12 identity, hand evaluation of docs/science.md §3.3 and the eq-12 form of the PSD."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

from jaxcilia.models import hydro, stochastic

EULER_GAMMA = 0.5772156649015329  # γ_E, typed in (not taken from the code under test)


def _root_by_brentq(n):
    mid = (n - 0.5) * math.pi
    return scipy.optimize.brentq(lambda c: math.cos(c) * math.cosh(c) + 1, mid - 0.6, mid + 0.6, xtol=1e-15, rtol=1e-15)


def test_cantilever_roots_solve_the_characteristic_equation():
    roots = np.asarray(hydro.cantilever_roots(6))
    for n, c in enumerate(roots, start=1):
        assert c == pytest.approx(_root_by_brentq(n), rel=1e-14)
        # the well-conditioned form, |f′| ≈ 1: as small as one ulp of C allows
        assert abs(math.cos(c) + 1 / math.cosh(c)) <= 2 * np.spacing(c)
    # cos C cosh C = −1 itself to 1e-12 while cosh C is small enough for that to be
    # representable (one ulp of C_4 already moves the product by ~5e-11)
    for c in roots[:3]:
        assert abs(math.cos(c) * math.cosh(c) + 1) < 1e-12


def test_cantilever_roots_match_the_textbook_values():
    np.testing.assert_allclose(np.asarray(hydro.cantilever_roots(4)), [1.8751, 4.6941, 7.8548, 10.9955], atol=5e-5)


def test_sum_of_inverse_fourth_powers_of_the_roots_is_one_twelfth():
    n = 200
    roots = np.asarray(hydro.cantilever_roots(n))
    tail = 1 / (3 * math.pi**4 * n**3)  # Σ_{m>n} ((m − ½)π)⁻⁴ ≈ ∫_n^∞ (πx)⁻⁴ dx
    assert np.sum(roots**-4.0) + tail == pytest.approx(1 / 12, rel=1e-11)


def test_many_roots_are_finite_and_approach_the_asymptote():
    roots = np.asarray(hydro.cantilever_roots(400))
    assert np.all(np.isfinite(roots))
    n = np.arange(1, 401)
    np.testing.assert_allclose(roots[20:], (n[20:] - 0.5) * math.pi, rtol=1e-15)
    assert np.all(np.diff(roots) > 0)


def test_omega_1_is_3516_sqrt_EI_over_mu_L4():
    ei, mu, length = 25.0, 3.3e-11, 5.0
    w1 = float(hydro.omega_1(ei, mu, length))
    assert w1 == pytest.approx(3.516 * math.sqrt(ei / (mu * length**4)), rel=1e-4)
    assert w1 == pytest.approx(_root_by_brentq(1) ** 2 * math.sqrt(ei / (mu * length**4)), rel=1e-14)


def test_reynolds_number_hand_evaluated():
    assert float(hydro.reynolds_number(2e3, 0.1, 1e-9, 7e-4)) == pytest.approx(2e3 * 0.01 * 1e-9 / 7e-4, rel=1e-15)


@pytest.mark.parametrize("re", [1e-8, 1e-5, 1e-3, 0.05])
def test_oseen_lamb_drag_hand_evaluated(re):
    delta = 1 / (0.5 - EULER_GAMMA - math.log(re / 4))
    assert float(hydro.oseen_lamb_delta(re)) == pytest.approx(delta, rel=1e-14)
    assert float(hydro.oseen_lamb_xi(re)) == pytest.approx(4 * math.pi / re * (delta - 0.87 * delta**3), rel=1e-13)


def test_oseen_lamb_small_reynolds_behaviour():
    re = np.logspace(-300, -2, 30)
    xi = np.asarray(hydro.oseen_lamb_xi(jnp.asarray(re)))
    assert np.all(np.diff(xi) < 0) and np.all(xi > 0)  # diverges as Re → 0
    re_xi = re * xi
    assert np.all(np.diff(re_xi) > 0)  # but slower than 1/Re: Re·Ξ → 0 like 4π/ln(4/Re)
    ratio = re_xi * np.log(4 / re) / (4 * math.pi)
    assert abs(ratio[0] - 1) < 2e-3
    assert np.all(np.diff(np.abs(ratio - 1)) > 0)


def test_added_mass_and_damping_rate_hand_evaluated():
    w, a, rho, eta, mu = 2 * math.pi * 50.0, 0.1, 1e-9, 7e-4, 3.3e-11
    re = w * a**2 * rho / eta
    alpha = 1 + math.pi * rho * a**2 * float(hydro.oseen_lamb_xi(re)) / (4 * mu)
    assert float(hydro.added_mass_factor(w, a, rho, eta, mu)) == pytest.approx(alpha, rel=1e-14)
    assert alpha > 1
    assert float(hydro.fluid_damping_rate(eta, mu, alpha)) == pytest.approx(3 * math.pi * eta / (mu * alpha), rel=1e-15)


def test_cantilever_psd_in_fluid_has_the_eq_12_form():
    ei, length, a, mu, eta, rho, kbt = 25.0, 5.0, 0.1, 3.3e-11, 6.6e-4, 9.9e-10, 4.3097e-3
    w = np.logspace(0, 7, 15)
    psd = np.asarray(hydro.cantilever_psd_fluid(jnp.asarray(w), ei, length, a, mu, eta, rho, kbt))
    w1 = _root_by_brentq(1) ** 2 * math.sqrt(ei / (mu * length**4))
    for wi, pi in zip(w, psd):
        re = wi * a**2 * rho / eta
        delta = 1 / (0.5 - EULER_GAMMA - math.log(re / 4))
        alpha = 1 + math.pi * rho * a**2 * (4 * math.pi / re * (delta - 0.87 * delta**3)) / (4 * mu)
        gamma_rate = 3 * math.pi * eta / (mu * alpha)  # Γ′
        wc2 = w1**2 / alpha
        d = kbt / (mu * length * gamma_rate)  # D = k_BT/γ, γ = mΓ′ = 3πLη/α
        assert pi == pytest.approx(2 * d * gamma_rate**2 / ((wc2 - wi**2) ** 2 + wi**2 * gamma_rate**2), rel=1e-12)
        # the trapped-object PSD (eq 12) with m = µL, k = mω_c², γ = 3πLη/α at this ω
        m = mu * length
        assert pi == pytest.approx(float(stochastic.psd_trapped(wi, m * wc2, m * gamma_rate, m, kbt)), rel=1e-12)


def test_rft_drag_per_length():
    assert float(hydro.rft_drag_per_length(1.0, math.exp(3.5), 1.0)) == pytest.approx(math.pi, rel=1e-15)
    eta = 6.6e-4
    assert float(hydro.rft_drag_per_length(eta, 10.0, 0.2)) == pytest.approx(
        float(hydro.rft_drag_per_length(eta, 5.0, 0.1)), rel=1e-15
    )  # depends on L/a only
    assert float(hydro.rft_drag_per_length(2 * eta, 5.0, 0.1)) == pytest.approx(
        2 * float(hydro.rft_drag_per_length(eta, 5.0, 0.1)), rel=1e-15
    )


def test_psd_in_fluid_vmaps_and_differentiates():
    args = (25.0, 5.0, 0.1, 3.3e-11, 6.6e-4, 9.9e-10, 4.3097e-3)
    w = jnp.logspace(1, 5, 4)
    batched = np.asarray(jax.vmap(lambda x: hydro.cantilever_psd_fluid(x, *args))(w))
    np.testing.assert_allclose(batched, np.asarray(hydro.cantilever_psd_fluid(w, *args)), rtol=1e-14)

    @jax.jit
    def f(ei):
        return jnp.log(hydro.cantilever_psd_fluid(300.0, ei, *args[1:]))

    h = 1e-5
    fd = (float(f(25.0 + h)) - float(f(25.0 - h))) / (2 * h)
    assert float(jax.grad(f)(25.0)) == pytest.approx(fd, rel=1e-6)
