"""Rank-normalised split R̂ and bulk/tail ESS (Vehtari et al. 2021), vectorised over variables.

The same numbers as ArviZ's `rhat(method="rank")` and `ess(method="bulk" | "tail")` (tested to
1e-10 in tests/test_inference_rank.py), computed for every element of a (chain, draw, K) array at
once: ArviZ loops over the elements in Python, which for the 10,000 per-cilium lengths of a
large cohort took minutes (issue 30). Each statistic follows ArviZ step by step:

- split chains: each chain's first and last ⌊draws/2⌋ draws become two chains;
- z-scale: ranks over all split draws of a variable (ties averaged), back-transformed with
  Blom's offset, (r − 3/8)/(S − 3/4 + 1) for S draws, through the normal quantile;
- R̂ = √((B/W + n − 1)/n) of the split chains (n draws each, B = n·var of the chain means,
  W = mean within-chain variance); the rank R̂ is the larger of the z-scaled draws' and the
  z-scaled folded draws' |x − median|;
- ESS = M·n/τ̂, τ̂ = −1 + 2·Σ ρ̂_t over Geyer's initial positive and then monotone sequence of
  the autocorrelations (FFT autocovariances), τ̂ ≥ 1/log10(M·n); bulk: of the z-scaled split
  draws; tail: the smaller of the split indicators x ≤ q at the 5 % and 95 % quantiles (type 7).

A variable with a NaN draw gets NaN; one with fewer than 4 draws (or, for R̂, 2 chains) NaN.
"""

import warnings

import numpy as np
from scipy import fft, special, stats

MIN_DRAWS = 4
TAIL_PROBS = (0.05, 0.95)


def _split(x: np.ndarray) -> np.ndarray:
    """(C, D, K) → (2C, ⌊D/2⌋, K): each chain's first and last halves."""
    half = x.shape[1] // 2
    return np.concatenate([x[:, :half], x[:, x.shape[1] - half:]], axis=0)


def _z_scale(x: np.ndarray) -> np.ndarray:
    """Normal scores of the ranks over all (chain, draw) of each variable (ties averaged)."""
    rows = np.ascontiguousarray(x.reshape(-1, x.shape[-1]).T)  # (K, draws): each variable's draws contiguous
    rank = stats.rankdata(rows, method="average", axis=1)
    return special.ndtri((rank - 3 / 8) / (rows.shape[1] - 2 * 3 / 8 + 1)).T.reshape(x.shape)


def _rhat(x: np.ndarray) -> np.ndarray:
    """Plain R̂ of (M, n, K) chains."""
    n = x.shape[1]
    between = n * np.var(x.mean(axis=1), axis=0, ddof=1)
    within = np.mean(np.var(x, axis=1, ddof=1), axis=0)
    return np.sqrt((between / within + n - 1) / n)


def rank_rhat(x: np.ndarray) -> np.ndarray:
    """(K,) rank-normalised split R̂ of (chain, draw, K) draws (module docstring)."""
    x = np.asarray(x, dtype=float)
    if x.shape[0] < 2 or x.shape[1] < MIN_DRAWS:
        return np.full(x.shape[2:], np.nan)
    with warnings.catch_warnings(), np.errstate(invalid="ignore", divide="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        split = _split(x)
        bulk = _rhat(_z_scale(split))
        flat = split.reshape(-1, x.shape[-1])
        tail = _rhat(_z_scale(np.abs(split - np.median(flat, axis=0))))
        out = np.where(tail > bulk, tail, bulk)
    return np.where(np.isnan(x).any(axis=(0, 1)), np.nan, out)


def _ess(x: np.ndarray) -> np.ndarray:
    """(K,) ESS of (M, n, K) chains (ArviZ's `_ess`, module docstring)."""
    m, n, k = x.shape
    constant = (x.max(axis=(0, 1)) - x.min(axis=(0, 1))) < np.finfo(float).resolution
    size = fft.next_fast_len(2 * n, real=True)
    centred = x - x.mean(axis=1, keepdims=True)
    spectrum = np.fft.rfft(centred, n=size, axis=1)
    acov = np.fft.irfft(spectrum * np.conjugate(spectrum), n=size, axis=1)[:, :n] / n
    mean_acov = acov.mean(axis=0)  # (n, K)
    mean_var = mean_acov[0] * n / (n - 1.0)
    var_plus = mean_var * (n - 1.0) / n + (np.var(x.mean(axis=1), axis=0, ddof=1) if m > 1 else 0.0)
    rho_of = lambda t: 1.0 - (mean_var - mean_acov[t]) / var_plus
    rho = np.zeros((n, k))
    rho[0], even, odd = 1.0, np.ones(k), rho_of(1)
    rho[1] = odd
    active, end = np.ones(k, bool), np.ones(k, int)  # Geyer's initial positive sequence
    t = 1
    while t < n - 3 and active.any():
        new_even, new_odd = rho_of(t + 1), rho_of(t + 2)
        keep = active & (new_even + new_odd >= 0)
        rho[t + 1] = np.where(keep, new_even, rho[t + 1])
        rho[t + 2] = np.where(keep, new_odd, rho[t + 2])
        even, odd = np.where(active, new_even, even), np.where(active, new_odd, odd)
        end = np.where(active, t + 2, end)
        active &= new_even + new_odd > 0
        t += 2
    max_t = end - 2
    cols = np.arange(k)
    last = np.minimum(max_t + 1, n - 1)
    rho[last, cols] = np.where(even > 0, even, rho[last, cols])
    for t in range(1, n - 2, 2):  # Geyer's initial monotone sequence
        raise_ = (t <= max_t - 2) & (rho[t + 1] + rho[t + 2] > rho[t - 1] + rho[t])
        mean = (rho[t - 1] + rho[t]) / 2.0
        rho[t + 1] = np.where(raise_, mean, rho[t + 1])
        rho[t + 2] = np.where(raise_, mean, rho[t + 2])
    lags = np.arange(n)[:, None]
    tau = (-1.0 + 2.0 * np.sum(np.where(lags <= max_t, rho, 0.0), axis=0)
           + np.sum(np.where(lags == max_t + 1, rho, 0.0), axis=0))
    total = m * n
    ess = total / np.maximum(tau, 1 / np.log10(total))
    ess = np.where(np.isnan(rho).any(axis=0), np.nan, ess)
    return np.where(constant, float(total), ess)


def ess_bulk(x: np.ndarray) -> np.ndarray:
    """(K,) bulk ESS of (chain, draw, K) draws: of the z-scaled split chains."""
    x = np.asarray(x, dtype=float)
    if x.shape[1] < MIN_DRAWS:
        return np.full(x.shape[2:], np.nan)
    with warnings.catch_warnings(), np.errstate(invalid="ignore", divide="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        out = _ess(_z_scale(_split(x)))
    return np.where(np.isnan(x).any(axis=(0, 1)), np.nan, out)


def ess_tail(x: np.ndarray) -> np.ndarray:
    """(K,) tail ESS of (chain, draw, K) draws: the smaller ESS of the split indicators
    x ≤ q at the `TAIL_PROBS` quantiles (type 7, over all draws of a variable)."""
    x = np.asarray(x, dtype=float)
    if x.shape[1] < MIN_DRAWS:
        return np.full(x.shape[2:], np.nan)
    flat = x.reshape(-1, x.shape[-1])
    with warnings.catch_warnings(), np.errstate(invalid="ignore", divide="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        low, high = (_ess(_split((x <= np.quantile(flat, p, axis=0)).astype(float))) for p in TAIL_PROBS)
        out = np.where(high < low, high, low)
    return np.where(np.isnan(x).any(axis=(0, 1)), np.nan, out)
