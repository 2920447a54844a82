"""Gradient fits of a whole measured MSD(τ) curve to an exact forward model (docs/science.md §4.5).

The model is any differentiable `model(tree, lags_s) -> MSD` on the parameter tree, such as
`tip_msd` (eqs 3, 7) or `beam_msd` (eq 8). Free leaves are named by path
(``"trap.k_T_pN_per_um"``) and fitted in log space (`params.to_unconstrained`) by
Levenberg–Marquardt (optimistix) on residuals (model − data)/σ.

Uncertainty. MSD points at neighbouring lags are strongly correlated, so σ alone does not
give honest error bars. Pass the covariance C of the measured mean curve (from independent
traces or segments, `msd_curves`): the parameter covariance is then the sandwich
(JᵀWJ)⁻¹ JᵀWCWJ (JᵀWJ)⁻¹ with W = diag(1/σ²) and J the Jacobian at the optimum; without C
it is (JᵀWJ)⁻¹, right only for independent points. Log-space covariances are carried to
the parameters (and to any derived quantity) by the delta method.
"""

import dataclasses
from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _lsq, _x64  # noqa: F401
from ..analysis import msd_batch
from ..params import Cilium, from_unconstrained, to_unconstrained


def msd_curves(x_um, lags: Sequence[int], n_segments: int):
    """Per-axis MSD at integer `lags` (samples) of `n_segments` independent pieces of each trace.

    Arguments:
        x_um: positions (N,), (N, d) or (n_traces, N, d), µm; every axis and trace is cut
            into `n_segments` contiguous pieces.
        lags: lags in samples (each < N/n_segments).
        n_segments: pieces per axis.

    Returns:
        (mean curve (n_lags,), its covariance (n_lags, n_lags), per-piece curves), µm²:
        the covariance of the mean is the sample covariance of the pieces / their number.
    """
    x = np.asarray(x_um, dtype=np.float64)
    x = x.reshape((-1,) + x.shape[-2:]) if x.ndim == 3 else x.reshape(1, x.shape[0], -1)
    size = x.shape[1] // n_segments
    lags = np.asarray(lags)
    if lags.max() >= size:
        raise ValueError(f"msd_curves: lag {lags.max()} does not fit in pieces of {size} samples")
    pieces = x[:, : size * n_segments].reshape(x.shape[0], n_segments, size, x.shape[2])
    series = [pieces[i, j, :, a] for i in range(x.shape[0]) for j in range(n_segments) for a in range(x.shape[2])]
    curves = np.stack(msd_batch(series, max_lag=int(lags.max())))[:, lags]
    return curves.mean(axis=0), np.cov(curves, rowvar=False) / curves.shape[0], curves


@dataclasses.dataclass(frozen=True)
class MSDFit:
    """Result of `fit_msd_curve`.

    Attributes:
        tree: the fitted parameter tree.
        paths: the fitted leaves; values: their fitted values; covariance: their covariance
            (units of the leaves); se: standard errors.
        log_covariance: covariance of the log-parameters.
        converged: the fit converged by the rule of `jaxcilia._lsq` (docs/science.md §7.6)
            and the Jacobian has full rank; if False the numbers must not be used.
        status: "ok", "not_converged: …" or "not_identifiable: …" (a parameter combination
            the curve does not determine); n_steps: optimiser steps; chi2: Σ residual²; n_points.
    """

    tree: Cilium
    paths: tuple[str, ...]
    values: np.ndarray
    covariance: np.ndarray
    log_covariance: np.ndarray
    converged: bool
    status: str
    n_steps: int
    chi2: float
    n_points: int

    @property
    def se(self) -> np.ndarray:
        return np.sqrt(np.diag(self.covariance))

    def derived(self, fn: Callable[[Cilium], jax.Array]) -> tuple[float, float]:
        """(value, se) of a scalar function of the fitted tree, e.g. `models.cilium.EI_pN_um2`."""
        z = to_unconstrained(self.tree, self.paths)
        g = jax.grad(lambda z: fn(from_unconstrained(self.tree, self.paths, z)))(z)
        value = float(fn(self.tree))
        return value, float(np.sqrt(np.asarray(g) @ self.log_covariance @ np.asarray(g)))


def fit_msd_curve(
    model: Callable[[Cilium, jax.Array], jax.Array],
    c0: Cilium,
    paths: Sequence[str],
    lags_s,
    msd_um2,
    sigma_um2,
    data_covariance=None,
    *,
    max_steps: int = 200,
    rtol: float = 1e-10,
    atol: float = 1e-10,
) -> MSDFit:
    """Fit the leaves at `paths` of `c0` so that `model(tree, lags_s)` matches `msd_um2`.

    Arguments:
        model: differentiable forward model, tree × lags (s) → per-axis MSD, µm². It is
            traced with the whole tree abstract, so it must not branch on leaf values (for
            `beam_msd` pass `clamped=`).
        c0: starting tree (every leaf at `paths` a positive scalar).
        paths: leaves to fit, e.g. ``("shell.E_z_pN_per_um2", "drag_per_length_pN_s_per_um2",
            "trap.k_T_pN_per_um")`` (EI ∝ E_z at fixed modulus ratios).
        lags_s: lags, s; msd_um2: measured MSD there, µm²; sigma_um2: its standard errors.
        data_covariance: covariance of `msd_um2` (module docstring); `None` treats the
            points as independent.
        max_steps, rtol, atol: Levenberg–Marquardt settings.

    Returns:
        `MSDFit`; `converged` False (with `status`) when the fit did not converge or is not identifiable.
    """
    paths = tuple(paths)
    lags = jnp.asarray(lags_s, dtype=jnp.float64)
    data = jnp.asarray(msd_um2, dtype=jnp.float64)
    sigma = jnp.asarray(sigma_um2, dtype=jnp.float64)
    sol = _fit_core(model, c0, paths, lags, data, sigma, max_steps, rtol, atol)
    jac, r = np.asarray(sol.jacobian), np.asarray(sol.residual)
    converged = bool(sol.status == _lsq.Status.successful)
    if converged:
        status = "ok"
    elif sol.status == _lsq.Status.not_identifiable:
        singular = np.linalg.svd(jac, compute_uv=False)
        status = f"not_identifiable: Jacobian singular values span {singular.max() / max(singular.min(), 1e-300):.1e}"
    else:
        status = f"not_converged: {_lsq.Status[sol.status]}"
    noise = None if data_covariance is None else np.asarray(data_covariance) / np.outer(sigma, sigma)
    cov_log = _lsq.covariance(jac, residual_covariance=noise)
    tree = from_unconstrained(c0, paths, sol.value)
    values = np.exp(np.asarray(sol.value))
    return MSDFit(
        tree=tree,
        paths=paths,
        values=values,
        covariance=values[:, None] * cov_log * values[None, :],
        log_covariance=cov_log,
        converged=converged,
        status=status,
        n_steps=int(sol.num_steps),
        chi2=float(r @ r),
        n_points=int(r.size),
    )


_MIN_SINGULAR_RATIO = 1e-7
"""Smallest/largest singular value of the whitened Jacobian at or below which a fit is flagged:
some combination of the parameters is not determined by the curve."""


@eqx.filter_jit
def _fit_core(model, c0, paths, lags, data, sigma, max_steps, rtol, atol):
    """Levenberg–Marquardt in log space → `_lsq.Solution` (residuals, Jacobian at z*), identifiability checked."""

    def residuals(z, _):
        return (model(from_unconstrained(c0, paths, z), lags) - data) / sigma

    sol = _lsq.least_squares(residuals, to_unconstrained(c0, paths), rtol=rtol, atol=atol, max_steps=max_steps)
    return sol.identify(_MIN_SINGULAR_RATIO)
