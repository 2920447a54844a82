"""Linear SDEs dX = A·X dt + dW, ⟨dW dWᵀ⟩ = Q_c dt: exact covariance, MSD and sampling.

Every linear stochastic model in jaxcilia (the trapped tip of eqs 2 and 7, the discretised
beam of eq 8) is an Ornstein–Uhlenbeck process. For a stable drift A:

- the stationary covariance Σ solves the Lyapunov equation AΣ + ΣAᵀ + Q_c = 0;
- over an interval Δ the exact update is X(t+Δ) = Φ X(t) + η with Φ = e^{AΔ} and
  η ~ N(0, Σ − ΦΣΦᵀ), for any Δ however stiff A is (no step-size restriction);
- the stationary autocovariance is C(τ) = e^{Aτ}Σ, so an observable y = cᵀX has
  MSD(τ) = 2cᵀ(Σ − e^{Aτ}Σ)c (per axis).

All of it is differentiable in the parameters that build A and Q_c.
"""

import abc
import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec
from jaxtyping import Array, ArrayLike, Float, PRNGKeyArray

from .. import _x64  # noqa: F401
from .._typing import Scalar
from ..sharding import BATCH_AXIS, batch_mesh, map_batch, map_processes, padded_size


class AbstractLinearSDE(eqx.Module):
    """A stable linear SDE; subclasses give Σ and e^{At} (shapes (n, n))."""

    @abc.abstractmethod
    def stationary_covariance(self) -> Float[Array, "n n"]:
        """Σ, the solution of AΣ + ΣAᵀ + Q_c = 0."""

    @abc.abstractmethod
    def propagator(self, t_s: Scalar) -> Float[Array, "n n"]:
        """e^{A t} for a scalar time t ≥ 0 (s)."""


class DenseLinearSDE(AbstractLinearSDE):
    """Small dense system: Lyapunov by a Kronecker solve, propagator by `expm` (exp when 1 × 1).

    Fields:
        drift: A, (n, n), 1/s.
        noise_covariance: Q_c, (n, n), state units² per s.
        scale: a diagonal state scaling d (n,) used internally (X = d·X̃) so that the
            Kronecker system is well conditioned when rates differ by many decades.
    """

    drift: Float[Array, "n n"]
    noise_covariance: Float[Array, "n n"]
    scale: Float[Array, " n"]

    def stationary_covariance(self):
        d = self.scale
        a = self.drift * d[None, :] / d[:, None]
        q = self.noise_covariance / jnp.outer(d, d)
        n = a.shape[0]
        eye = jnp.eye(n, dtype=a.dtype)
        kron = jnp.kron(eye, a) + jnp.kron(a, eye)
        sigma = jnp.linalg.solve(kron, -q.reshape(-1)).reshape(n, n)
        sigma = 0.5 * (sigma + sigma.T)
        return sigma * jnp.outer(d, d)

    def propagator(self, t_s):
        if self.drift.shape == (1, 1):
            return jnp.exp(self.drift * t_s)
        d = self.scale
        a = self.drift * d[None, :] / d[:, None]
        return jax.scipy.linalg.expm(a * t_s, max_squarings=64) * d[:, None] / d[None, :]


class ModalLinearSDE(AbstractLinearSDE):
    """A system already diagonal in its state: A = −diag(λ), any noise covariance.

    Then Σ_ij = R_ij/(λ_i + λ_j) in closed form (the Lyapunov equation is diagonal) and
    e^{At} = diag(e^{−λt}); the beam of eq 8 is written in this (modal) form.

    Fields:
        rates: λ > 0, (n,), 1/s.
        noise_covariance: R, (n, n), state units² per s.
    """

    rates: Float[Array, " n"]
    noise_covariance: Float[Array, "n n"]

    def stationary_covariance(self):
        return self.noise_covariance / (self.rates[:, None] + self.rates[None, :])

    def propagator(self, t_s):
        return jnp.diag(jnp.exp(-self.rates * t_s))


def transition(system: AbstractLinearSDE, dt_s: Scalar) -> tuple[Float[Array, "n n"], Float[Array, "n n"]]:
    """Exact one-interval update: (Φ = e^{AΔ}, Q_Δ = Σ − ΦΣΦᵀ), the noise covariance of η."""
    sigma = system.stationary_covariance()
    phi = system.propagator(dt_s)
    q = sigma - phi @ sigma @ phi.T
    return phi, 0.5 * (q + q.T)


def sqrt_psd(matrix: Float[Array, "n n"]) -> Float[Array, "n n"]:
    """A square root S with S Sᵀ = `matrix` for a symmetric positive semi-definite matrix.

    By eigendecomposition, clipping round-off negative eigenvalues to 0 (a Cholesky
    factor fails on the near-singular Q_Δ of very stiff modes).
    """
    w, v = jnp.linalg.eigh(matrix)
    return v * jnp.sqrt(jnp.clip(w, 0.0, None))[None, :]


@eqx.filter_jit
def autocovariance(
    system: AbstractLinearSDE, lags_s: Float[ArrayLike, "*lags"], observable: Float[ArrayLike, " n"]
) -> Float[Array, "*lags"]:
    """Stationary C(τ) = cᵀe^{Aτ}Σc of y = cᵀX at each lag τ (s), shape of `lags_s`."""
    sigma_c = system.stationary_covariance() @ observable
    lags = jnp.asarray(lags_s, dtype=jnp.float64)
    flat = jax.vmap(lambda t: observable @ system.propagator(t) @ sigma_c)(lags.reshape(-1))
    return flat.reshape(lags.shape)


@eqx.filter_jit
def msd(
    system: AbstractLinearSDE, lags_s: Float[ArrayLike, "*lags"], observable: Float[ArrayLike, " n"]
) -> Float[Array, "*lags"]:
    """Exact stationary MSD(τ) = 2(C(0) − C(τ)) of y = cᵀX, per axis, at each lag (s)."""
    c0 = observable @ system.stationary_covariance() @ observable
    return 2.0 * (c0 - autocovariance(system, lags_s, observable))


def simulate(
    system: AbstractLinearSDE, key: PRNGKeyArray, n_samples: int, dt_s: Scalar, n_paths: int,
    observable: Float[ArrayLike, " n"], *, progress=None, forcing=None,
) -> Float[Array, "n_paths n_samples"]:
    """Sample y = cᵀX at t = 0, Δ, …, (n_samples − 1)Δ for `n_paths` independent paths.

    Starts in the stationary distribution N(0, Σ) (no burn-in) and applies the exact
    update of `transition` once per sample interval, so the result is exact for any
    stiffness. Path i draws its Gaussian increments from its own key `fold_in(key, i)`,
    block of intervals by block, inside the compiled update, and discards them: memory is
    O(block·n_paths·n), not O(n_samples·n); only the output (n_paths, n_samples) is kept.
    The paths are split over the processes of a multi-process run and gathered
    (`jaxcilia.sharding.map_processes`), and over each process's devices
    (`jaxcilia.sharding.map_batch`), each device drawing its own paths' increments; since a
    path depends only on its own key, the numbers do not depend on the device or process count.

    Arguments:
        system: the linear SDE.
        key: a JAX PRNG key; the same key gives the same paths.
        n_samples: number of output samples per path.
        dt_s: sample interval Δ, s (1/sample rate).
        n_paths: number of independent paths.
        observable: c, (n,).
        progress: optional callable(n_done) called after each block (for progress bars).
        forcing: optional callable X → increment added to each update (an explicit,
            exponential-Euler term for a weak nonlinearity); `None` for the linear SDE.

    Returns:
        (n_paths, n_samples) array of y, in the units of cᵀX.
    """
    phi, noise, start = _prepare(system, dt_s)
    chunk = max(1, _BLOCK // (n_paths * noise.shape[0]))
    mesh = batch_mesh()
    keys = _path_keys(key, n_paths)

    def paths(items):
        """The paths `items` (this process's share), padded to a multiple of its devices."""
        padded = np.concatenate([items, np.full(padded_size(len(items), mesh) - len(items), items[-1])])
        own = keys[padded]
        state = _start(own, start, mesh)
        out = jnp.zeros((own.shape[0], n_samples), jnp.float64, device=NamedSharding(mesh, PartitionSpec(BATCH_AXIS)))
        for index, first in enumerate(range(0, n_samples, chunk)):
            state, ys = _advance(state, own, jnp.asarray(index), phi, noise, observable, forcing, chunk, mesh)
            out = _write(out, ys[:, : n_samples - first], first)
            if progress is not None:
                progress(min(first + chunk, n_samples))
        return out[: len(items)] if own.shape[0] > len(items) else out

    return map_processes(paths, n_paths)


_BLOCK = 2**20
"""Gaussian increments per block, all paths together (the scan's length is _BLOCK/(paths·n))."""


@functools.partial(jax.jit, static_argnums=1)
def _path_keys(key, n: int):
    return jax.vmap(jax.random.fold_in, (None, 0))(key, jnp.arange(n))


@functools.partial(jax.jit, donate_argnums=0)
def _write(out, ys, first):
    """Block `ys` into columns first… of `out`, in place (the output is the only big buffer)."""
    return jax.lax.dynamic_update_slice(out, ys, (0, first))


@eqx.filter_jit
def _start(keys, start, mesh):
    """Stationary initial states N(0, Σ) = start·ξ, one per path key (the key's first split)."""
    draw = lambda k: start @ jax.random.normal(jax.random.split(k)[0], (start.shape[0],), jnp.float64)
    return map_batch(jax.vmap(draw), keys, mesh=mesh)


@eqx.filter_jit
def _prepare(system, dt_s):
    """Φ (its diagonal for a modal system), the factor of Q_Δ and the factor of Σ."""
    phi, q = transition(system, dt_s)
    step = jnp.diag(phi) if isinstance(system, ModalLinearSDE) else phi
    return step, sqrt_psd(q), sqrt_psd(system.stationary_covariance())


@eqx.filter_jit
def _advance(state, keys, block, phi, noise, observable, forcing, chunk, mesh):
    """`chunk` updates of every path; returns the last states and y before each update (n_paths, chunk).

    Block `block` of path i uses the normals of `fold_in(split(key_i)[1], block)`.
    """
    block_keys = jax.vmap(lambda k: jax.random.fold_in(jax.random.split(k)[1], block))(keys)

    def paths(x, k):
        xi = jax.vmap(lambda k: jax.random.normal(k, (chunk, x.shape[1]), jnp.float64))(k)
        eta = jnp.einsum("pti,ji->tpj", xi, noise)  # increments η = S·ξ, (chunk, paths, n)

        def step(x, e):
            new = (x * phi[None, :] if phi.ndim == 1 else x @ phi.T) + e
            return (new if forcing is None else new + forcing(x)), x @ observable

        x, ys = jax.lax.scan(step, x, eta)
        return x, ys.T

    return map_batch(paths, state, block_keys, mesh=mesh)
