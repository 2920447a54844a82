"""The one convergence rule of `jaxcilia._lsq`: exact linear least squares and its covariance,
the stationarity clause when the optimiser stalls at a minimum, a product of two parameters
flagged not identifiable, and non-finite solutions."""

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest

from jaxcilia import _lsq
from jaxcilia._lsq import Status

SIGMA = 0.1
A = np.array([[1.0, 0.0], [1.0, 1.0], [1.0, 2.0], [1.0, 3.0], [1.0, 4.0]])
B = np.array([0.1, 0.9, 2.2, 2.8, 4.1])
LM = dict(rtol=1e-10, atol=1e-12)


def _line(theta, _):
    return (jnp.asarray(A) @ theta - jnp.asarray(B)) / SIGMA


def test_linear_least_squares_is_exact_with_its_closed_form_covariance():
    """θ* = A⁺b and cov = σ²(AᵀA)⁻¹ for whitened residuals (Aθ − b)/σ; with correlated data Σ
    the sandwich is the covariance A⁺ΣA⁺ᵀ of the linear estimator θ* = A⁺b."""
    sol = _lsq.least_squares(_line, jnp.zeros(2), **LM, max_steps=100)
    assert sol.status == Status.successful and bool(sol.converged) and Status[sol.status] == ""
    np.testing.assert_allclose(sol.value, np.linalg.pinv(A) @ B, rtol=1e-12)
    np.testing.assert_allclose(sol.jacobian, A / SIGMA, rtol=1e-15)
    np.testing.assert_allclose(_lsq.covariance(sol.jacobian), SIGMA**2 * np.linalg.inv(A.T @ A), rtol=1e-12)
    sigma_data = np.exp(-0.5 * np.subtract.outer(np.arange(5.0), np.arange(5.0)) ** 2) * SIGMA**2
    sandwich = _lsq.covariance(sol.jacobian, residual_covariance=sigma_data / SIGMA**2)
    pinv = np.linalg.pinv(A)
    np.testing.assert_allclose(sandwich, pinv @ sigma_data @ pinv.T, rtol=1e-10)


def test_stalled_at_the_minimum_counts_as_converged():
    """Started at the exact minimum with one step, Levenberg–Marquardt reports max steps;
    the Gauss–Newton step left is 0, so the rule calls it converged. Far away it does not."""
    theta_star = jnp.asarray(np.linalg.pinv(A) @ B)
    raw = optx.least_squares(_line, optx.LevenbergMarquardt(**LM), theta_star, max_steps=1, throw=False)
    assert raw.result == optx.RESULTS.nonlinear_max_steps_reached
    sol = _lsq.least_squares(_line, theta_star, **LM, max_steps=1)
    assert sol.status == Status.successful
    far = _lsq.least_squares(_line, jnp.zeros(2), **LM, max_steps=1)
    assert far.status == Status.nonlinear_max_steps_reached and not bool(far.converged)
    assert Status[far.status] == optx.RESULTS[raw.result]  # the message the tables print


def test_minimise_with_and_without_information():
    """A quadratic ½θᵀHθ − cᵀθ: minimum H⁻¹c; the information H gives covariance H⁻¹; a stall
    at the minimum is converged with the Hessian step too."""
    h, c = jnp.array([[2.0, 0.5], [0.5, 1.0]]), jnp.array([1.0, -1.0])
    quadratic = lambda theta, _: 0.5 * theta @ h @ theta - c @ theta  # noqa: E731
    want = np.linalg.solve(np.asarray(h), np.asarray(c))
    sol = _lsq.minimise(quadratic, jnp.zeros(2), **LM, max_steps=100, information=lambda _: h)
    assert sol.status == Status.successful
    np.testing.assert_allclose(sol.value, want, rtol=1e-10)
    np.testing.assert_allclose(sol.covariance, np.linalg.inv(np.asarray(h)), rtol=1e-14)
    stalled = _lsq.minimise(quadratic, jnp.asarray(want), **LM, max_steps=1)
    assert stalled.status == Status.successful and stalled.covariance is None
    far = _lsq.minimise(quadratic, jnp.array([10.0, 10.0]), **LM, max_steps=1)
    assert not bool(far.converged)


def test_product_of_two_parameters_is_not_identifiable():
    """y = a·b·x fixes only ab: J = (b x, a x) has rank 1; the fit is at a minimum but flagged,
    and the null direction ∝ (a, −b) loads (a², b²)/(a² + b²)."""
    x = jnp.linspace(1.0, 2.0, 6)
    product = lambda theta, _: theta[0] * theta[1] * x - 3.0 * x  # noqa: E731
    sol = _lsq.least_squares(product, jnp.array([1.0, 2.0]), **LM, max_steps=100)
    assert sol.status == Status.successful
    assert float(sol.value[0] * sol.value[1]) == pytest.approx(3.0, rel=1e-12)
    flagged = sol.identify(1e-7)
    assert flagged.status == Status.not_identifiable and bool(flagged.converged)
    a, b = np.asarray(sol.value)
    np.testing.assert_allclose(_lsq.null_loading(sol.jacobian, 1e-7), np.array([a**2, b**2]) / (a**2 + b**2), rtol=1e-10)
    single = sol.identify(1e-7, columns=np.array([0]))  # with b held fixed, a alone is determined
    assert single.status == Status.successful
    line = _lsq.least_squares(_line, jnp.zeros(2), **LM, max_steps=100)
    assert line.identify(1e-7).status == Status.successful
    np.testing.assert_array_equal(_lsq.null_loading(line.jacobian, 1e-7), [0.0, 0.0])


def test_nonfinite_solutions_are_not_converged():
    """A cusp at the minimum (r = θ − 1 + 10⁻³⁰⁰√|θ − 1|: LM succeeds at θ = 1, where the
    Jacobian is infinite) → `nonfinite_solution`; residuals NaN from the start → the
    optimiser's own failure."""
    cusp = lambda theta, _: theta - 1.0 + 1e-300 * jnp.sqrt(jnp.abs(theta - 1.0))  # noqa: E731
    sol = _lsq.least_squares(cusp, jnp.array([3.0]), **LM, max_steps=100)
    assert not np.all(np.isfinite(sol.jacobian))
    assert sol.status == Status.nonfinite_solution and not bool(sol.converged)
    assert Status[sol.status] == "non-finite residuals or Jacobian"
    nan = _lsq.least_squares(lambda theta, _: jnp.log(theta) - 1.0, jnp.array([-1.0]), **LM, max_steps=100)
    assert not bool(nan.converged) and nan.status != Status.nonfinite_solution


def test_the_rule_vectorises():
    """Under jit and vmap (as the per-axis bootstrap uses it) the verdict is per fit: one
    start at the minimum, one far away, one step each."""

    @jax.jit
    def fit(starts):
        return jax.vmap(lambda y: _lsq.least_squares(_line, y, **LM, max_steps=1))(starts)

    sols = fit(jnp.stack([jnp.asarray(np.linalg.pinv(A) @ B), jnp.zeros(2)]))
    np.testing.assert_array_equal(sols.converged, [True, False])
