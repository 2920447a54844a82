"""Least squares and minimisation (optimistix) with one convergence verdict (docs/science.md §7.6).

Every fit of the package (MSD∞ per axis, the Allan and Whittle PSD fits, the paper's
least-squares stages, whole-curve fits through the solvers) goes through `least_squares`
(Levenberg–Marquardt) or `minimise` (BFGS) and reads its verdict from `Solution.status`.

The rule. A solution is `Status.successful` when θ, the residuals (or the objective) and the
Jacobian (or the gradient) are finite, and either the optimiser reported success or the
Newton step left at θ is below `STEP_TOL`·(1 + |θ|) in every parameter (first-order
optimality: Levenberg–Marquardt can stall rejecting steps at a minimum without firing its own
test). The step is the Gauss–Newton step J⁺r for least squares, H⁻¹∇f for minimisation (H the
caller's information matrix, or the Hessian). Otherwise the status is the optimiser's own
failure (`max_steps_reached`, …) or `nonfinite_solution`. `identify` then flags
`not_identifiable` when a direction of the (free) parameters is nearly a null vector of J:
singular value ≤ rcond × the largest.

Traceable: use under jit/vmap; `Status[sol.status]` reads the message outside.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from . import _x64  # noqa: F401

STEP_TOL = 1e-6
"""Converged when the remaining Newton step is below this × (1 + |θ|) in every parameter."""


# optimistix's `RESULTS` (successful, nonlinear_max_steps_reached, …) plus our verdicts; equinox
# writes the docstring listing every member and its message.
class Status(optx.RESULTS):  # pyright: ignore
    nonfinite_solution = "non-finite residuals or Jacobian"
    not_identifiable = "the Jacobian is rank deficient: a parameter combination is not determined"


class Solution(eqx.Module):
    """A fit and its verdict.

    Attributes:
        value: θ at the end. status: a `Status` item (module docstring); `Status[status]` is
            its message ("" when successful). num_steps: optimiser steps.
        residual: r(θ) (least squares) or f(θ) (minimise).
        jacobian: ∂r/∂θ (least squares) or ∇f(θ) (minimise).
        covariance: the inverse information matrix, when `minimise` was given one; else None.
    """

    value: jax.Array
    status: Status
    num_steps: jax.Array
    residual: jax.Array
    jacobian: jax.Array
    covariance: jax.Array | None = None

    @property
    def converged(self) -> jax.Array:
        """Stopped at a minimum by the rule, whether or not every parameter is identifiable."""
        return (self.status == Status.successful) | (self.status == Status.not_identifiable)

    def identify(self, rcond: float, columns=None) -> "Solution":
        """This solution, `not_identifiable` if it is successful but J[:, columns] has a
        singular value ≤ rcond × its largest (`columns`: the free parameters; default all)."""
        jac = self.jacobian if columns is None else self.jacobian[:, columns]
        s = jnp.linalg.svd(jac, compute_uv=False)
        rank_deficient = jnp.any(_null(s, rcond)) if s.size else jnp.asarray(False)
        ok = self.status == Status.successful
        status = Status.where(ok & rank_deficient, Status.not_identifiable, self.status)
        return eqx.tree_at(lambda sol: sol.status, self, status)


def _null(s, rcond):
    """Which singular values s (descending) count as zero: s ≤ rcond · max s."""
    return s <= rcond * s[0]


def _verdict(result, value, residual, jacobian, step) -> Status:
    finite = jnp.all(jnp.isfinite(value)) & jnp.all(jnp.isfinite(residual)) & jnp.all(jnp.isfinite(jacobian))
    stationary = jnp.all(jnp.abs(step) <= STEP_TOL * (1.0 + jnp.abs(value)))
    stopped = (result == optx.RESULTS.successful) | stationary
    ok = Status.where(finite, Status.successful, Status.nonfinite_solution)
    return Status.where(stopped, ok, Status.promote(result))


def least_squares(fn, y0, args=None, *, rtol: float, atol: float, max_steps: int) -> Solution:
    """Minimise ½‖fn(θ, args)‖² by Levenberg–Marquardt(rtol, atol), at most `max_steps` steps."""
    solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol)
    sol = optx.least_squares(fn, solver, y0, args=args, max_steps=max_steps, throw=False)
    theta = sol.value
    residual = fn(theta, args)
    jac = jax.jacfwd(fn)(theta, args)
    step = jnp.linalg.lstsq(jac, residual)[0]
    status = _verdict(sol.result, theta, residual, jac, step)
    return Solution(theta, status, sol.stats["num_steps"], residual, jac)


def minimise(fn, y0, args=None, *, rtol: float, atol: float, max_steps: int, information=None) -> Solution:
    """Minimise the scalar fn(θ, args) by BFGS(rtol, atol), at most `max_steps` steps.

    `information(θ)`: a positive-definite curvature (e.g. the Fisher information of a
    likelihood); the Newton step of the rule uses it and `Solution.covariance` is its
    inverse. Without it the Hessian of fn is used and no covariance is returned.
    """
    sol = optx.minimise(fn, optx.BFGS(rtol=rtol, atol=atol), y0, args=args, max_steps=max_steps, throw=False)
    theta = sol.value
    grad = jax.grad(fn)(theta, args)
    if information is None:
        cov = None
        step = jnp.linalg.solve(jax.hessian(fn)(theta, args), grad)
    else:
        cov = jnp.linalg.inv(information(theta))
        step = cov @ grad
    value = fn(theta, args)
    return Solution(theta, _verdict(sol.result, theta, value, grad, step), sol.stats["num_steps"], value, grad, cov)


def null_loading(jacobian, rcond: float) -> np.ndarray:
    """Per parameter (column of J), the squared weight of J's near-null right singular vectors
    (singular value ≤ rcond × the largest): 0 for a determined parameter, up to 1."""
    _, s, vt = np.linalg.svd(np.asarray(jacobian), full_matrices=False)
    null = np.asarray(_null(s, rcond)) if s.size else np.zeros(0, bool)
    return np.sum(vt[null] ** 2, axis=0)


def covariance(jacobian, *, rcond: float | None = None, residual_covariance=None) -> np.ndarray:
    """Covariance of θ for residuals whitened to unit variance: (JᵀJ)⁻¹ (pseudo-inverse,
    cut at rcond as `np.linalg.pinv`), or the sandwich (JᵀJ)⁻¹ JᵀCJ (JᵀJ)⁻¹ when the whitened residuals have
    covariance C (correlated data, docs/science.md §4.5). Multiply by σ² for unit-less r."""
    jac = np.asarray(jacobian)
    bread = np.linalg.pinv(jac.T @ jac, rcond=rcond)
    if residual_covariance is None:
        return bread
    return bread @ (jac.T @ residual_covariance @ jac) @ bread
