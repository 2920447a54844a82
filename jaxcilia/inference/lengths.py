"""Each cilium's latent length integrated out of the cohort model (eq 8.2a), and drawn back
afterwards (docs/science.md §8.2, "Integrated lengths").

With t = log L (µm) the length terms of cilium i are the log integrand

    f_i(t) = log N(t; µ_L, τ_L) + log N(L_obs,i; eᵗ, σ_L) + log p(MSD∞_obs,i | eᵗ, θ),

elementwise in t (`f` maps an (N,) vector of log lengths to the (N,) log integrands). The
model's marginal log density per cilium is log ∫ exp f_i(t) dt, computed by adaptive
Gauss–Hermite quadrature (`log_integral`): the centre c_i and scale s_i are the Laplace
approximation of f_i (`laplace`: `NEWTON_STEPS` Newton steps from the best node of a coarse
search below the precision-weighted combination of population and measurement, `start`), and

    ∫ e^f dt ≈ √2·s·Σ_k w_k·e^{x_k²}·e^{f(c + √2·s·x_k)}                              (GH)

with the `GH_NODES` Hermite nodes x_k and weights w_k. The rule is exact for any c, s > 0 as
K → ∞ and exact for a Gaussian e^f at K ≥ 1; its error comes from the integrand's departure
from a Gaussian, bounded in tests against a fine trapezoid rule (tests/test_inference_lengths.py).
The centre and scale are held fixed in the gradient (`laplace`).

The true lengths are then drawn from their exact conditional p(t_i | θ, data_i) ∝ e^{f_i(t)},
per posterior draw (`draw`): inverse-CDF sampling of the piecewise-linear interpolant of the
density on `DRAW_NODES` nodes over c ± `DRAW_HALF_WIDTH`·s (the interpolant's relative error
in the density is about (h/s)²/8 near the centre, h the node spacing: 5e-4 at the defaults;
tested against the fine-grid CDF).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np

GH_NODES = 20
"""Gauss–Hermite nodes per cilium: the marginal's error is below 1e-8 per cilium in the tests
(16 nodes: up to 4e-8; the trapezoid rule on ± 6 scales with 21 nodes: up to 3e-6, its tails
cut)."""
NEWTON_STEPS = 3
"""Newton steps on f to the Laplace centre from the best of the `SEARCH` nodes."""
SEARCH = np.linspace(-6.0, 0.5, 27)
"""Offsets (log µm, spacing 0.25) from `start`'s centre at which f is evaluated to start
Newton: from 1/400 to 1.6 times the start, since a length far above its measurement is ruled
out by the measurement itself but the plateau may ask for a much shorter one."""
DRAW_NODES = 257
"""Nodes of the grid on which each conditional length is drawn (`draw`)."""
DRAW_HALF_WIDTH = 8.0
"""The draw's grid spans the Laplace centre ± 8 Laplace scales."""
_X, _W = np.polynomial.hermite.hermgauss(GH_NODES)


def start(mu_log, tau_log, length_obs_um, length_sigma_um):
    """The precision-weighted combination of the population N(µ_L, τ_L) and the measurement
    (linearised in t: N(log L_obs, σ_L/L_obs)): its centre (log µm) and precision (1/log²)."""
    meas = (length_obs_um / length_sigma_um) ** 2
    precision = 1.0 / tau_log**2 + meas
    return (mu_log / tau_log**2 + jnp.log(length_obs_um) * meas) / precision, precision


def _derivatives(f, t):
    """f(t), f'(t), f''(t) of the elementwise `f` (forward mode: its Jacobian is diagonal)."""
    one = jnp.ones_like(t)
    first = lambda t: jax.jvp(f, (t,), (one,))
    (value, d1), (_, d2) = jax.jvp(first, (t,), (one,))
    return value, d1, d2


def laplace(f, t0, precision0):
    """Centre c (log µm) and scale s of the Laplace approximation of the elementwise log
    integrand `f`: `NEWTON_STEPS` Newton steps from `t0`, each at most one `SEARCH` spacing
    long, with the curvature held below −`precision0`/4 where f is not concave enough; where
    an element's last step is not below a tenth of a spacing, its steps are taken again from
    the best node of its search grid `t0` + `SEARCH` (the search runs only when some element
    needs it, and each element's centre depends on its own integrand alone, so a batch's
    split over devices changes no number). (From `t0` alone, a point of the parameter space
    where the plateaus ask for sub-µm cilia would leave the centre far from the integrand's
    mass.)

    Both are returned under `jax.lax.stop_gradient`: eq (GH) holds for any c, s, so the model's
    value is the quadrature at this c, s, and its gradient is taken with c, s held (its error
    is of the order of the quadrature's). Leapfrog steps are shears, volume-preserving and
    reversible for any position-dependent force, so NUTS stays exact for the density it
    evaluates; differentiating through the Newton steps would cost 2.7× the gradient."""
    floor, reach = -0.25 * precision0, SEARCH[1] - SEARCH[0]

    def newton(t):
        for _ in range(NEWTON_STEPS):
            _, d1, d2 = _derivatives(f, t)
            step = -d1 / jnp.minimum(d2, floor)
            t = t + jnp.clip(step, -reach, reach)
        return t, jnp.abs(step) < 0.1 * reach

    def searched(t):
        def best(carry, offset):  # the first best node, streamed (memory of one evaluation of f)
            top, at = carry
            value = f(t0 + offset)
            better = value > top
            return (jnp.where(better, value, top), jnp.where(better, t0 + offset, at)), None

        start = (jnp.full_like(t0, -jnp.inf), t0 + SEARCH[0])
        return newton(jax.lax.scan(best, start, jnp.asarray(SEARCH))[0][1])[0]

    t, settled = newton(t0)
    t = jax.lax.cond(jnp.all(settled), lambda t: t, lambda t: jnp.where(settled, t, searched(t)), t)
    _, _, d2 = _derivatives(f, t)
    return jax.lax.stop_gradient(t), jax.lax.stop_gradient(1.0 / jnp.sqrt(-jnp.minimum(d2, floor)))


def log_integral(f, centre, scale):
    """log ∫ exp f(t) dt per element by eq (GH) at `centre`, `scale` (module docstring), the
    nodes streamed one after another (`lse_add`): each pass works on (N,) arrays, which stay in
    cache where a (K, N) block does not (at 10,000 cilia a vmap over the nodes cost 3.5× more)."""
    def add(state, node):
        x, log_w = node
        return lse_add(state, f(centre + math.sqrt(2.0) * scale * x) + log_w), None

    empty = (jnp.full_like(centre, -jnp.inf), jnp.zeros_like(centre))
    state, _ = jax.lax.scan(add, empty, (jnp.asarray(_X), jnp.asarray(np.log(_W) + _X**2)))
    return jnp.log(math.sqrt(2.0) * scale) + lse_value(state)


def lse_add(state, term):
    """Streaming log-sum-exp: fold `term` into (running max, sum of exp(x − max))."""
    peak, total = state
    new = jnp.maximum(peak, term)
    return new, total * jnp.exp(peak - new) + jnp.exp(term - new)


def lse_value(state):
    """The log-sum-exp of the terms folded into `state` (`lse_add`)."""
    peak, total = state
    return peak + jnp.log(total)


def draw(f, centre, scale, uniform):
    """One draw per element of t ∝ exp f(t) (log µm), by inverse CDF on the piecewise-linear
    interpolant of exp f over centre ± `DRAW_HALF_WIDTH`·scale (`DRAW_NODES` nodes); `uniform`
    holds the U(0, 1) variates, shaped like `centre`."""
    u = jnp.linspace(-DRAW_HALF_WIDTH, DRAW_HALF_WIDTH, DRAW_NODES)
    h = u[1] - u[0]
    log_p = jax.vmap(lambda x: f(centre + x * scale))(u[:, None] * jnp.ones_like(centre)[None])
    p = jnp.exp(log_p - jnp.max(log_p, axis=0, keepdims=True))
    cell = 0.5 * h * (p[1:] + p[:-1])
    cdf = jnp.cumsum(cell, axis=0)
    target = uniform * cdf[-1]
    j = jnp.minimum(jnp.sum(cdf < target[None], axis=0), DRAW_NODES - 2)
    take = lambda a, i: jnp.take_along_axis(a, i[None], axis=0)[0]
    rest = target - (take(cdf, j) - take(cell, j))
    p0, p1 = take(p, j), take(p, j + 1)
    # the linear density p0 + (p1 − p0)·x/h has CDF p0·x + (p1 − p0)·x²/(2h) = rest in the cell
    root = p0 + jnp.sqrt(jnp.maximum(p0**2 + 2.0 * (p1 - p0) * rest / h, 0.0))
    x = 2.0 * rest / jnp.where(root > 0, root, 1.0)
    return centre + (u[0] + j.astype(float) * h + jnp.clip(x, 0.0, h)) * scale
