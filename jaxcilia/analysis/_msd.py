"""Exact mean-squared displacement at every lag, O(N log N) (paper, "Calculation of trapped object MSD").

MSD(τ) = 1/(N − τ) Σ_{t=0}^{N−1−τ} |r(t + τ) − r(t)|² for τ = 0 … N − 1 samples, over all
overlapping windows. Expanding the square gives squared-sum terms (two cumulative sums) and
the autocorrelation Σ_t r(t)·r(t + τ), computed by zero-padded FFT of size M ≥ 2N − 1 so the
circular correlation equals the linear one. For a sum over axes, pairs of axes are packed
as one complex signal z = x + iy: Re Σ z*(t) z(t+τ) is the summed autocorrelation, so one
complex FFT and one real inverse replace two real pairs. Positions are centred first (the
MSD does not depend on the mean), which keeps the cancellation error at ~1e-13 of the
largest MSD value.
"""

import functools
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from .. import _validate as validate
from .. import _x64  # noqa: F401
from ..errors import InputError
from ..sharding import batch_mesh, map_batch, padded_size

_LADDER = (8, 9, 10, 12, 15)
"""FFT sizes used for batches: 2^k × {1, 9/8, 5/4, 3/2, 15/8}; at most 25 % above the minimum."""

_CHUNK_ELEMENTS = 2**24
"""Batches are sent to the device in chunks of about this many padded samples × axes."""

_VMAP_ELEMENTS = 2**18
"""Within a chunk, traces are vmapped in groups of about this many padded samples × axes."""


def fft_size(n_samples: int) -> int:
    """Smallest 2^a·3^b·5^c ≥ 2n − 1: the exact FFT length for one trace of n samples."""
    import scipy.fft

    return int(scipy.fft.next_fast_len(max(2 * int(n_samples) - 1, 1), real=True))


def bucket_fft_size(n_samples: int) -> int:
    """FFT length from the coarse ladder 2^k·{1, 9/8, 5/4, 3/2, 15/8} ≥ 2n − 1.

    Traces whose lengths share a bucket share one compiled program.
    """
    need = max(2 * int(n_samples) - 1, 8)
    k = max(int(np.floor(np.log2(need))) - 3, 0)
    while True:
        for m in _LADDER:
            if m << k >= need:
                return m << k
        k += 1


def _autocorrelation(r, fft_n: int, per_axis: bool):
    """Σ_t r(t)·r(t + τ) for τ = 0 … L − 1 of zero-padded r (L, d): (L, d) or summed (L,)."""
    length, d = r.shape
    if per_axis or d == 1:
        spectrum = jnp.fft.rfft(r, n=fft_n, axis=0)
        acf = jnp.fft.irfft(spectrum.real**2 + spectrum.imag**2, n=fft_n, axis=0)[:length]
        return acf if per_axis else acf[:, 0]
    if d % 2:
        r = jnp.concatenate([r, jnp.zeros((length, 1), r.dtype)], axis=1)
    z = jax.lax.complex(r[:, 0::2], r[:, 1::2])
    spectrum = jnp.fft.fft(z, n=fft_n, axis=0)
    power = jnp.sum(spectrum.real**2 + spectrum.imag**2, axis=1)
    half = fft_n // 2 + 1
    mirrored = jnp.concatenate([power[:1], power[::-1][: half - 1]])
    return jnp.fft.irfft(0.5 * (power[:half] + mirrored), n=fft_n)[:length]


@functools.partial(jax.jit, static_argnames=("fft_n", "per_axis"))
def _msd_padded(r, n_valid, fft_n: int, per_axis: bool):
    """MSD of the first `n_valid` rows of r (L, d); lags ≥ n_valid are NaN."""
    length = r.shape[0]
    valid = (jnp.arange(length) < n_valid)[:, None]
    mean = jnp.sum(jnp.where(valid, r, 0.0), axis=0) / n_valid.astype(r.dtype)
    r = jnp.where(valid, r - mean[None, :], 0.0)
    # head[τ] = Σ_{t<n−τ} r(t)² (a prefix sum read backwards), tail[τ] = Σ_{t≥τ} r(t)² (a
    # suffix sum; the zero padding adds nothing): no differences of large sums.
    squares = r**2 if per_axis else jnp.sum(r**2, axis=1, keepdims=True)
    zeros = jnp.zeros_like(squares)
    cum = jnp.concatenate([zeros[:1], jax.lax.associative_scan(jnp.add, squares, axis=0)])
    head = jax.lax.dynamic_slice_in_dim(jnp.concatenate([cum[::-1], zeros]), length - n_valid, length)
    tail = jax.lax.associative_scan(jnp.add, squares, axis=0, reverse=True)
    lag = jnp.arange(length)
    acf = _autocorrelation(r, fft_n, per_axis)
    acf = acf if per_axis else acf[:, None]
    windows = (n_valid - lag)[:, None]
    out = jnp.where(windows > 0, (head + tail - 2.0 * acf) / jnp.maximum(windows, 1).astype(r.dtype), jnp.nan)
    out = out.at[0].set(0.0)
    return out if per_axis else out[:, 0]


def _as_trajectory(r) -> tuple[jax.Array, bool]:
    r = jnp.asarray(r, dtype=jnp.float64)
    if r.ndim not in (1, 2) or r.shape[0] < 1:
        raise ValueError(f"msd needs r of shape (N,) or (N, d) with N ≥ 1, got {r.shape}")
    return (r[:, None], True) if r.ndim == 1 else (r, False)


def exact_msd(
    r: Float[ArrayLike, "n_samples *n_axes"], *, per_axis: bool = False, lags: Int[ArrayLike, " n_lags"] | Sequence[int] | None = None
) -> Float[Array, "n_lags ..."]:
    """Exact MSD at every lag τ = 0 … N − 1 samples, µm² when r is in µm (the bare-array kernel of `msd`).

    Arguments:
        r: trajectory of shape (N,) or (N, d).
        per_axis: for (N, d) input, return each axis' 1-D MSD, shape (N, d), instead of
            the sum over axes |Δr|², shape (N,). The paper's MSD∞ is per axis.
        lags: optional integer lags (samples, e.g. `log_lags(N, 50)`): return only those.

    Returns:
        MSD(τ) with lag τ in samples (multiply by dt for seconds); MSD(0) = 0.
        Equal to the direct O(N²) sum to ~1e-13 of the largest MSD value at every lag.
    """
    r, one_d = _as_trajectory(r)
    out = _msd_padded(r, jnp.asarray(r.shape[0]), fft_size(r.shape[0]), per_axis and not one_d)
    return out if lags is None else out[jnp.asarray(lags)]


class MSD(NamedTuple):
    """`msd`'s result: lag times and the MSD at each, per axis (or summed over axes).

    Fields:
        lag_s: lag times τ, s, shape (L,).
        msd_um2: MSD(τ), µm² (when the positions are µm): (L, d) per axis for (N, d) input,
            (L,) for (N,) input or `summed=True` (the sum over axes |Δr|²).
    """

    lag_s: Float[np.ndarray, " n_lags"]
    msd_um2: Float[np.ndarray, "n_lags *n_axes"]

    @property
    def x(self) -> np.ndarray:
        """MSD of the first axis, µm²."""
        return self.msd_um2 if self.msd_um2.ndim == 1 else self.msd_um2[:, 0]

    @property
    def y(self) -> np.ndarray:
        """MSD of the second axis, µm²."""
        return self.msd_um2[:, 1]


def msd(r, sample_rate_hz: float | None = None, *, lags: Int[ArrayLike, " n_lags"] | Sequence[int] | None = None, summed: bool = False) -> MSD:
    """Exact MSD of a trajectory at every lag (or at `lags`), per axis, with its lag times.

    Arguments:
        r: positions, µm: shape (N,) or (N, d), or a `Trace` (its `xy_um` and sample rate).
        sample_rate_hz: samples per second (required unless r is a `Trace`).
        lags: integer lags in samples (e.g. `log_lags(N, 50)`); default every lag 0 … N − 1.
        summed: return the sum over axes |Δr|² (d× a per-axis MSD of an isotropic motion)
            instead of each axis; the paper's MSD∞ is per axis.

    Returns:
        `MSD(lag_s, msd_um2)`, NumPy arrays; MSD(0) = 0 and it equals the direct O(N²) sum to
        ~1e-13 of its largest value at every lag (`exact_msd`).

    Raises:
        InputError: r not real, finite (N,) or (N, d) with 2 ≤ N and d ≤ N (a transposed array is
            named as such), a sample rate not positive, lags outside 0 … N − 1 (`jaxcilia._validate`).
    """
    if sample_rate_hz is None and hasattr(r, "xy_um"):
        r, sample_rate_hz = r.xy_um, r.sample_rate_hz
    if sample_rate_hz is None:
        raise InputError("argument sample_rate_hz: required unless r is a Trace", where="msd")
    rate = validate.number("msd", "argument sample_rate_hz", sample_rate_hz, positive=True)
    r = validate.samples("msd", "argument r", r)
    lag = np.arange(r.shape[0]) if lags is None else validate.lags("msd", "argument lags", lags, r.shape[0])
    values = np.asarray(exact_msd(r, per_axis=not summed, lags=None if lags is None else lag))
    return MSD(lag / rate, values)


@functools.partial(jax.jit, static_argnames=("fft_n", "per_axis", "lanes", "mesh"))
def _msd_chunk(block, n_valid, *, fft_n: int, per_axis: bool, lanes: int, mesh):
    """`_msd_padded` over a chunk (B, L, d), split over the mesh's devices, `lanes` traces at a
    time on each (vmapped within, looped across). Compiled once per bucket and device set: an
    un-jitted `shard_map` would compile again at every call."""
    def local(b, n):
        return jax.lax.map(lambda args: _msd_padded(*args, fft_n, per_axis), (b, n), batch_size=lanes)

    return map_batch(local, block, n_valid, mesh=mesh)


def msd_batch(
    trajectories: Sequence[Float[ArrayLike, "_ *n_axes"]], *, per_axis: bool = False, max_lag: int | None = None
) -> list[Float[np.ndarray, "_ ..."]]:
    """`msd` of many trajectories of possibly different lengths, batched.

    Trajectories are grouped by `bucket_fft_size` of their length and zero-padded to the
    bucket, so a bucket compiles once however many distinct lengths it holds (the price:
    FFTs up to 25 % longer than `msd` uses). Each group runs as one compiled loop over
    chunks of a power-of-two count: short traces are vmapped many at a time, long ones
    one at a time (vmapping large FFTs only adds memory traffic). Chunks are spread over
    all devices (`jaxcilia.sharding.map_batch`). All trajectories must have the same
    trailing shape.

    Arguments:
        trajectories: arrays of shape (N_i,) or (N_i, d).
        per_axis: as in `msd`.
        max_lag: keep lags 0 … max_lag (samples) only; default all N_i.

    Returns:
        one NumPy array per trajectory, in input order, of length min(N_i, max_lag + 1).
    """
    arrays = [np.asarray(t, dtype=np.float64) for t in trajectories]
    if not arrays:
        return []
    shapes = {a.shape[1:] for a in arrays}
    if len(shapes) != 1 or arrays[0].ndim not in (1, 2) or min(a.shape[0] for a in arrays) < 1:
        raise ValueError(f"msd_batch needs trajectories of one shape (N_i,) or (N_i, d), got {sorted(shapes)}")
    one_d = arrays[0].ndim == 1
    d = 1 if one_d else arrays[0].shape[1]
    groups: dict[int, list[int]] = {}
    for i, a in enumerate(arrays):
        groups.setdefault(bucket_fft_size(a.shape[0]), []).append(i)
    results: list[np.ndarray | None] = [None] * len(arrays)
    mesh = batch_mesh()
    for fft_n, members in groups.items():
        length = (fft_n + 1) // 2
        chunk = min(max(1, _CHUNK_ELEMENTS // (fft_n * d)), 1 << (len(members) - 1).bit_length())
        chunk = padded_size(chunk, mesh)
        lanes = max(1, min(chunk, _VMAP_ELEMENTS // (fft_n * d)))
        for start in range(0, len(members), chunk):
            idx = members[start : start + chunk]
            block = np.zeros((chunk, length, d))
            n_valid = np.full(chunk, length)
            for j, i in enumerate(idx):
                n = arrays[i].shape[0]
                block[j, :n] = arrays[i].reshape(n, d)
                n_valid[j] = n
            out = np.asarray(_msd_chunk(block, n_valid, fft_n=fft_n, per_axis=per_axis and not one_d, lanes=lanes,
                                        mesh=mesh))
            for j, i in enumerate(idx):
                keep = arrays[i].shape[0] if max_lag is None else min(arrays[i].shape[0], max_lag + 1)
                results[i] = out[j, :keep]
    return results


def log_lags(n_samples: int, num: int, min_lag: int = 1) -> Int[np.ndarray, " n_lags"]:
    """About `num` distinct integer lags, log-spaced from `min_lag` to n − 1 samples."""
    lags = np.unique(np.round(np.geomspace(min_lag, max(n_samples - 1, min_lag), num)).astype(np.int64))
    return lags[lags < n_samples]
