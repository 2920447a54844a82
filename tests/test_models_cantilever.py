"""Static cantilever mechanics (eqs 1a, 1b, 4a, 4b; SI eq 11; EI(s)) against limits, the
beam ODE integrated by scipy, scipy root finding and scipy quadrature.

Convention (see `cantilever.k_rotary`): J here is a torque stiffness, pN·µm/rad; the paper's
J (the coefficient of its force law F(θ), multiplied by the lever L in its eq 10) is J/L.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.optimize

from jaxcilia.models import cantilever as cv

EI, L, F = 25.0, 6.0, 0.8  # pN·µm², µm, pN
J = 40.0  # pN·µm/rad


def _beam_tip_by_ode(EI_of_s, length, force, theta0):
    """Integrate EI(s)·Y″ = F(L − s), Y(0) = 0, Y′(0) = θ₀ with scipy; return Y(L)."""

    def rhs(s, y):
        return [y[1], force * (length - s) / EI_of_s(s)]

    sol = scipy.integrate.solve_ivp(rhs, (0.0, length), [0.0, theta0], rtol=1e-12, atol=1e-14)
    return sol.y[0, -1]


def test_classical_stiffness_is_the_inverse_of_the_ode_tip_compliance():
    tip = _beam_tip_by_ode(lambda s: EI, L, F, 0.0)
    assert float(cv.k_classical(EI, L)) == pytest.approx(F / tip, rel=1e-10)


def test_rotary_stiffness_is_the_series_compliance():
    k = float(cv.k_rotary(EI, L, J))
    assert 1.0 / k == pytest.approx(L**3 / (3 * EI) + L**2 / J, rel=1e-14)
    # and from the beam ODE with the base rotated by θ = torque/J = F·L/J
    tip = _beam_tip_by_ode(lambda s: EI, L, F, F * L / J)
    assert k == pytest.approx(F / tip, rel=1e-10)


def test_rotary_stiffness_is_the_papers_eq_1b_with_its_force_coefficient():
    j_paper = J / L  # the paper's J multiplies θ in a force law; its torque is L·F(θ)
    paper = 3 * EI * j_paper / (3 * EI * L + j_paper * L**3)
    assert float(cv.k_rotary(EI, L, J)) == pytest.approx(paper, rel=1e-14)


def test_rotary_tends_to_classical_as_J_grows():
    k_cl = float(cv.k_classical(EI, L))
    assert float(cv.k_rotary(EI, L, jnp.inf)) == k_cl
    gaps = [abs(float(cv.k_rotary(EI, L, j)) / k_cl - 1) for j in (1e2, 1e4, 1e6, 1e8, 1e10)]
    assert all(b < a for a, b in zip(gaps, gaps[1:]))
    assert gaps[-1] < 1e-8


def test_rotary_base_is_softer_than_the_clamped_beam_and_the_spring_alone():
    k = float(cv.k_rotary(EI, L, J))
    assert k < float(cv.k_classical(EI, L)) and k < J / L**2


def _theta_by_brentq(force, length, j, alpha):
    """Root of Jθ + αθ² = F·L on the branch through θ = 0 at F = 0, by scipy."""
    torque = force * length
    lo, hi = sorted((0.0, 2 * torque / j))
    return scipy.optimize.brentq(lambda t: j * t + alpha * t**2 - torque, lo, hi, xtol=1e-16, rtol=1e-15)


@pytest.mark.parametrize("force, alpha", [(0.8, 15.0), (0.8, -15.0), (-0.8, 15.0), (2.0, 3.0), (0.8, 0.0)])
def test_base_angle_solves_the_nonlinear_spring_balance(force, alpha):
    theta = float(cv.base_angle_rad(force, L, J, alpha))
    assert theta == pytest.approx(_theta_by_brentq(force, L, J, alpha), rel=1e-13)
    assert J * theta + alpha * theta**2 == pytest.approx(force * L, rel=1e-13)


@pytest.mark.parametrize("alpha", [0.0, 15.0, -10.0])
def test_static_shape_satisfies_the_beam_equation_and_base_conditions(alpha):
    def y(s):
        return cv.deflection(s, F, EI, L, J, alpha)

    s = jnp.linspace(0.0, L, 13)
    y2 = jax.vmap(jax.grad(jax.grad(y)))(s)
    np.testing.assert_allclose(EI * np.asarray(y2), F * (L - np.asarray(s)), rtol=1e-12, atol=1e-12)
    assert float(y(0.0)) == 0.0
    theta0 = float(jax.grad(y)(0.0))
    assert J * theta0 + alpha * theta0**2 == pytest.approx(F * L, rel=1e-12)  # Jθ + αθ² = F·L
    # free end: no moment, shear = −F
    assert float(jax.grad(jax.grad(y))(L)) == pytest.approx(0.0, abs=1e-14)
    assert float(EI * jax.grad(jax.grad(jax.grad(y)))(L)) == pytest.approx(-F, rel=1e-12)


def test_static_shape_matches_the_ode_with_the_nonlinear_base():
    alpha = 12.0
    theta0 = _theta_by_brentq(F, L, J, alpha)
    assert float(cv.tip_deflection(F, EI, L, J, alpha)) == pytest.approx(
        _beam_tip_by_ode(lambda s: EI, L, F, theta0), rel=1e-10
    )


def test_static_shape_is_the_papers_si_eq_11_in_its_convention():
    j_p, a_p = J / L, 12.0 / L  # the paper's force-law coefficients
    s = np.linspace(0.0, L, 7)
    root = math.sqrt(j_p**2 + 4 * F * a_p)
    paper = s * (s * F * (3 * L - s) * a_p + 3 * EI * (root - j_p)) / (6 * EI * a_p)
    paper_tip = L * (2 * L**2 * F * a_p + 3 * EI * (root - j_p)) / (6 * EI * a_p)
    np.testing.assert_allclose(np.asarray(cv.deflection(jnp.asarray(s), F, EI, L, J, 12.0)), paper, rtol=1e-12)
    assert float(cv.tip_deflection(F, EI, L, J, 12.0)) == pytest.approx(paper_tip, rel=1e-12)


def test_eq_11_recovers_1b_as_alpha_vanishes_and_1a_as_J_grows():
    linear = F / float(cv.k_rotary(EI, L, J))
    assert float(cv.tip_deflection(F, EI, L, J, 0.0)) == pytest.approx(linear, rel=1e-14)
    gaps = [abs(float(cv.tip_deflection(F, EI, L, J, a)) / linear - 1) for a in (1.0, 1e-3, 1e-6, 1e-9)]
    assert all(b < a for a, b in zip(gaps, gaps[1:])) and gaps[-1] < 1e-10
    clamped = F / float(cv.k_classical(EI, L))
    assert float(cv.tip_deflection(F, EI, L, jnp.inf, 7.0)) == pytest.approx(clamped, rel=1e-15)
    assert float(cv.tip_deflection(F, EI, L, 1e12, 7.0)) == pytest.approx(clamped, rel=1e-9)


def test_small_load_stiffness_of_the_nonlinear_base_is_1b():
    # αθ² is second order in F: d Y(L)/dF at F = 0 is the linear compliance.
    dy_df = float(jax.grad(lambda f: cv.tip_deflection(f, EI, L, J, 25.0))(0.0))
    assert dy_df == pytest.approx(1.0 / float(cv.k_rotary(EI, L, J)), rel=1e-13)


def test_classical_shape_is_eq_1a():
    s = np.linspace(0.0, L, 5)
    np.testing.assert_allclose(
        np.asarray(cv.deflection(jnp.asarray(s), F, EI, L)), F * s**2 * (3 * L - s) / (6 * EI), rtol=1e-14
    )


@pytest.mark.parametrize("length", [2.0, 5.0, 10.0])
def test_eq_4a_inverts_eq_1a(length):
    kbt = 4.3097e-3
    msd_inf = 2 * kbt / float(cv.k_classical(EI, length))
    assert float(cv.EI_eff_classical(msd_inf, length, kbt)) == pytest.approx(EI, rel=1e-14)


@pytest.mark.parametrize("length, j", [(2.0, 5.0), (5.0, 40.0), (10.0, 1e3)])
def test_eq_4b_inverts_eq_1b(length, j):
    kbt = 4.3097e-3
    msd_inf = 2 * kbt / float(cv.k_rotary(EI, length, j))
    assert float(cv.EI_eff_rotary(msd_inf, length, kbt, j)) == pytest.approx(EI, rel=1e-12)


def test_eq_4b_is_the_papers_formula_in_its_convention_and_tends_to_4a():
    kbt, msd_inf = 4.3097e-3, 2e-3
    j_p = J / L
    paper = 2 * kbt * j_p * L**3 / (3 * (msd_inf * j_p - 2 * kbt * L))
    assert float(cv.EI_eff_rotary(msd_inf, L, kbt, J)) == pytest.approx(paper, rel=1e-13)
    assert float(cv.EI_eff_rotary(msd_inf, L, kbt, jnp.inf)) == pytest.approx(
        float(cv.EI_eff_classical(msd_inf, L, kbt)), rel=1e-15
    )


def test_variable_EI_with_constant_modulus_is_eq_1a():
    k = float(cv.k_variable_EI(lambda s: jnp.full_like(s, EI), L))
    assert k == pytest.approx(3 * EI / L**3, rel=1e-13)


@pytest.mark.parametrize(
    "profile",
    [
        lambda s: 10.0 + 6.0 * s,  # linear
        lambda s: 30.0 * jnp.exp(-s / 4.0),  # exponential
        lambda s: 12.0 + 40.0 * (s / 6.0) ** 2,  # quadratic
    ],
)
def test_variable_EI_matches_scipy_quadrature_and_the_ode(profile):
    def np_profile(s):
        return float(profile(jnp.asarray(s)))

    integral, _ = scipy.integrate.quad(lambda s: (L - s) ** 2 / np_profile(s), 0.0, L, epsabs=0, epsrel=1e-13)
    k = float(cv.k_variable_EI(profile, L))
    assert k == pytest.approx(1.0 / integral, rel=1e-11)
    assert k == pytest.approx(F / _beam_tip_by_ode(np_profile, L, F, 0.0), rel=1e-9)


def test_closed_forms_vmap_over_lengths_and_differentiate():
    lengths = jnp.linspace(2.0, 10.0, 5)
    np.testing.assert_allclose(
        np.asarray(jax.vmap(cv.k_rotary, in_axes=(None, 0, None))(EI, lengths, J)),
        [float(cv.k_rotary(EI, x, J)) for x in lengths],
        rtol=1e-15,
    )
    # d k_classical / dEI = 3/L³ exactly; d k_rotary / dJ against central differences
    assert float(jax.grad(cv.k_classical)(EI, L)) == pytest.approx(3 / L**3, rel=1e-15)
    h = 1e-4
    fd = (float(cv.k_rotary(EI, L, J + h)) - float(cv.k_rotary(EI, L, J - h))) / (2 * h)
    assert float(jax.grad(cv.k_rotary, argnums=2)(EI, L, J)) == pytest.approx(fd, rel=1e-8)
    grad_variable = jax.grad(lambda a: cv.k_variable_EI(lambda s: a * (1 + s), L))(2.0)
    assert float(grad_variable) == pytest.approx(float(cv.k_variable_EI(lambda s: 1 + s, L)), rel=1e-13)
