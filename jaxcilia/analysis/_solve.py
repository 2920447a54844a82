"""Nonlinear least squares with a convergence verdict that does not trust the optimiser alone."""

import jax
import jax.numpy as jnp
import optimistix as optx

STEP_TOL = 1e-6
"""Converged when the remaining Gauss–Newton step is below this in every (log-)parameter."""


def least_squares(fn, theta0, args, *, rtol: float = 1e-8, max_steps: int = 100):
    """Minimise ½‖fn(θ, args)‖² by Levenberg–Marquardt (optimistix).

    Returns (θ, converged, steps). Converged means θ is finite and either the solver
    reported success or the Gauss–Newton step left at θ is below `STEP_TOL` (first-order
    optimality: LM can stall rejecting steps at a minimum without firing its own test).
    Traceable: use under jit/vmap.
    """
    solver = optx.LevenbergMarquardt(rtol=rtol, atol=rtol * 1e-2)
    sol = optx.least_squares(fn, solver, theta0, args=args, max_steps=max_steps, throw=False)
    theta = sol.value
    residual = fn(theta, args)
    jac = jax.jacfwd(fn)(theta, args)
    step = jnp.linalg.lstsq(jac, residual)[0]
    finite = jnp.all(jnp.isfinite(theta)) & jnp.all(jnp.isfinite(residual))
    stationary = jnp.all(jnp.abs(step) <= STEP_TOL * (1.0 + jnp.abs(theta)))
    return theta, finite & ((sol.result == optx.RESULTS.successful) | stationary), sol.stats["num_steps"]
