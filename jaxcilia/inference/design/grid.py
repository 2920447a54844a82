"""Grid posteriors of a planned study over simulated cohorts (docs/science.md §9).

The Laplace Gaussian is overconfident where a likelihood flattens — a small G/E_z makes k_cil
vanish beside k_T, and the posterior grows a tail into the prior. So per group its own
parameters are put on a grid (trapezoid weights; axes over ±8 Laplace sds joined with the
prior's ±4.5 sds), the other parameters follow their Laplace conditional means, log k_T and the
latent log lengths are re-optimised by guarded Newton steps at each point, and the log density
is the expected one plus the data noise of `COHORTS` simulated cohorts (a quadrature node
standing for w cilia carries noise of sd s/√w). log k_T's own posterior is its marginal over each
group's grid: at every point its conditional (a Newton step from the re-optimised value, variance
the inverse curvature with the latent lengths integrated out), combined by the law of total
variance (a 1-D grid in k_T with the other parameters on their Laplace conditional means was a
path, not a marginal: half NUTS's sd where log k_T trades off against a weakly identified G/E_z,
docs/science.md §9.1). Posterior sd, contraction, 90 % coverage of the truth and the detection
probability of a contrast are averaged over those cohorts.
"""

import functools

import jax
import jax.numpy as jnp

from .laplace import OBSERVED

COHORTS = 16
"""Simulated cohorts (data noise drawn per quadrature node) over which the posterior is averaged."""
NEWTON_STEPS = 3
"""Newton steps re-optimising log k_T and the latent log lengths at each grid point of a group's parameters."""
MAX_NEWTON_STEP = 0.2
"""Largest Newton step (standardised units of k_T, 0.3 in log k_T; log length)."""
GRID_POINTS = 31
GRID_HALF_WIDTH = 4.5
"""Per group, the posterior of its own parameters is evaluated on a product grid whose axes
join `GRID_POINTS` nodes over ±min(4.5, 8 Laplace sds) and `GRID_POINTS` − 1 over the prior's
±4.5 sds (standardised units), so that both a sharp peak and a flat tail into the prior (a
saturating parameter) are resolved; trapezoid weights."""


def _newton(grad, curvature):
    """A guarded Newton step towards a maximum: −grad/curvature, clipped to ±`MAX_NEWTON_STEP`."""
    step = jnp.clip(-grad / jnp.minimum(curvature, -1e-12), -MAX_NEWTON_STEP, MAX_NEWTON_STEP)
    return jnp.where(jnp.isfinite(step), step, 0.0)


def _trapezoid_weights(x):
    """Trapezoid-rule weights of the sorted nodes x."""
    gaps = jnp.diff(x)
    return 0.5 * (jnp.concatenate([gaps, jnp.zeros(1)]) + jnp.concatenate([jnp.zeros(1), gaps]))



def moments(e: dict, cohort_noise=None) -> dict:
    """Per group block (k_T first, then each group's own parameters), per simulated cohort, the
    grid posterior's mean, covariance and the truth's marginal CDF (standardised units), from
    the Laplace expansion `e` (`laplace.expansion`).

    cohort_noise: None (the design's `COHORTS` simulated cohorts of its expected data), or
    (R, 2, N) the standard normal noise of given cohorts' observations (`OBSERVED` order) whose
    nodes are their own cilia, each of weight 1 (`simulate.draw_cohort`): the posterior of exactly
    those cohorts, their population score kept (it is their own, not the quadrature's)."""
    flat, latent, terms, locs, scales = e["flat"], e["latent"], e["terms"], e["locs"], e["scales"]
    S, B, d, prec, w, calib, G, variant = (e[k] for k in ("S", "B", "d", "prec", "w", "calib", "G", "variant"))
    loc0 = locs(flat, latent)
    pop_score = (jax.grad(lambda l: jnp.sum(w * terms(flat, l)[1]))(latent) if cohort_noise is None
                 else jnp.zeros_like(latent))

    def expected_log_joint(fg, l):
        """The log joint with the data at their expectation; the population density's score in
        the latent lengths at the truth is removed (it has mean zero over real cohorts, whose
        measured lengths scatter by σ_L, but not at the noise-free nodes, where it would pull
        the latents and, through them, k_T by O(√n) sds)."""
        glob_, pop, obs = terms(fg, l)
        loc = jnp.stack([obs[n][0] for n in OBSERVED])
        return (glob_ + jnp.sum(w * pop) - jnp.sum(pop_score * (l - latent)) - 0.5 * jnp.sum(prec * (loc - loc0) ** 2)
                - 0.5 * calib[0] * (fg[0] - flat[0]) ** 2)

    base_value = expected_log_joint(flat, latent)
    P_g = len(variant.parameters)

    eps = jax.random.normal(jax.random.PRNGKey(0), (COHORTS, *loc0.shape)) if cohort_noise is None else cohort_noise
    noise = eps * jnp.sqrt(w)[None, None, :] / scales[None]  # a node standing for w cilia carries noise of sd s/√w

    def perturbation(fg, l):
        """(COHORTS,) each simulated cohort's data noise: linear in the observations' locations."""
        return jnp.sum(noise * (locs(fg, l) - loc0)[None], axis=(1, 2))

    e0 = jnp.zeros_like(flat).at[0].set(1.0)

    def k_T_conditional(fg, l):
        """Per simulated cohort, the mean of standardised log k_T given a grid point's group
        parameters (one guarded Newton step from the re-optimised point, the cohort's noise included), and
        its variance: the inverse curvature in k_T with the latent lengths integrated out (Schur
        complement of their diagonal), no wider than the prior's."""
        h = lambda u, x: expected_log_joint(fg + u * e0, x)
        g_k, h_kk = jax.grad(h)(0.0, l), jax.grad(jax.grad(h))(0.0, l)
        h_kl = jax.grad(jax.grad(h), argnums=1)(0.0, l)
        gl = lambda x: jax.grad(expected_log_joint, argnums=1)(fg, x)
        h_ll = jnp.minimum(jax.jvp(gl, (l,), (jnp.ones_like(l),))[1], -1e-12)
        g_noise = (jax.jvp(lambda u: perturbation(fg + u * e0, l), (0.0,), (1.0,))[1]  # (COHORTS,); each location
                   - jax.jacfwd(lambda x: perturbation(fg, x))(l) @ (h_kl / h_ll))  # has its own latent
        precision = jnp.maximum(-(h_kk - jnp.sum(h_kl**2 / h_ll)), 1.0)
        step = jnp.clip((g_k + g_noise) / precision, -MAX_NEWTON_STEP, MAX_NEWTON_STEP)  # guarded as `_newton`
        return fg[0] - flat[0] + step, 1.0 / precision

    def grid_moments(K):
        """Per simulated cohort, the mean, covariance and the truth's marginal CDF of the
        posterior on a grid over the coordinates K, the other parameters following their
        conditional means (Laplace), log k_T and the latent lengths re-optimised; and log k_T's
        marginal over the grid (`k_T_conditional` at each point: law of total variance)."""
        SK = S[jnp.ix_(K, K)]
        V = S[:, K] @ jnp.linalg.inv(SK)  # (P, |K|): response of every parameter to a move of K
        half = jnp.minimum(GRID_HALF_WIDTH, 8.0 * jnp.sqrt(jnp.diag(SK)))
        wide = jnp.linspace(-GRID_HALF_WIDTH, GRID_HALF_WIDTH, GRID_POINTS - 1)
        axes = [jnp.sort(jnp.concatenate([h * jnp.linspace(-1.0, 1.0, GRID_POINTS), wide])) for h in half]
        weights = [_trapezoid_weights(a) for a in axes]
        t = jnp.stack([a.reshape(-1) for a in jnp.meshgrid(*axes, indexing="ij")], axis=1)  # (Q, |K|)
        area = functools.reduce(jnp.multiply, jnp.meshgrid(*weights, indexing="ij")).reshape(-1)

        def value(tk):
            dg = V @ tk
            fg, l = flat + dg, latent - (B @ dg) / d
            for _ in range(NEWTON_STEPS):  # k_T and the latent lengths re-optimised:
                h = lambda u: expected_log_joint(fg + u * e0, l)  # their linear response fails where k_cil → 0
                g1, g2 = jax.grad(h)(0.0), jax.grad(jax.grad(h))(0.0)
                fg = fg + e0 * _newton(g1, g2)
                gl = lambda x: jax.grad(expected_log_joint, argnums=1)(fg, x)
                l = l + _newton(gl(l), jax.jvp(gl, (l,), (jnp.ones_like(l),))[1])  # diagonal in the lengths
            return (expected_log_joint(fg, l), perturbation(fg, l)), k_T_conditional(fg, l)

        (f, r), (k_hat, k_var) = jax.lax.map(value, t, batch_size=GRID_POINTS)
        f = f[None, :] + r.T - base_value  # (COHORTS, Q)
        p = jnp.exp(f - jnp.max(f, axis=1, keepdims=True)) * area[None, :]
        p = p / jnp.sum(p, axis=1, keepdims=True)
        m = p @ t
        dev = t[None] - m[:, None]
        cov = jnp.einsum("rq,rqi,rqj->rij", p, dev, dev)
        below = jnp.where(t < 0, 1.0, jnp.where(t == 0, 0.5, 0.0))  # (Q, |K|): the truth sits at t = 0
        k_hat = k_hat.T  # (COHORTS, Q)
        k_mean = jnp.sum(p * k_hat, axis=1)
        k_T = (k_mean, jnp.sum(p * (k_var[None] + (k_hat - k_mean[:, None]) ** 2), axis=1),
               jnp.sum(p * jax.scipy.stats.norm.cdf(-k_hat / jnp.sqrt(k_var[None])), axis=1))
        return (m, cov, p @ below), k_T

    blocks, k_T = zip(*[grid_moments(jnp.array([1 + j * G + g for j in range(P_g)])) for g in range(G)])
    k_mean = sum(k[0] for k in k_T)  # each group's shift of k_T, and its excess variance over Laplace, add
    k_var = S[0, 0] + sum(k[1] - S[0, 0] for k in k_T)
    k_cdf = k_T[0][2] if G == 1 else jax.scipy.stats.norm.cdf(-k_mean / jnp.sqrt(k_var))
    out = [(k_mean[:, None], k_var[:, None, None], k_cdf[:, None]), *blocks]
    means, covs, cdfs = (list(x) for x in zip(*out))
    return dict(grid_mean=means, grid_cov=covs, grid_cdf=cdfs)
