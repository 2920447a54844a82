"""Exact MSD: FFT result against the direct O(N²) definition, batching and bucketing."""

import numpy as np
import pytest

from jaxcilia.analysis import exact_msd as msd  # the bare-array kernel of jc.msd
from jaxcilia.analysis import log_lags, msd_batch
from jaxcilia.analysis import _msd as msd_module


def direct_msd(r):
    """MSD(τ) = 1/(N − τ) Σ_t |r(t + τ) − r(t)|², by the definition."""
    r = np.asarray(r, dtype=np.float64).reshape(len(r), -1)
    n = len(r)
    return np.array([np.mean(np.sum((r[lag:] - r[: n - lag]) ** 2, axis=1)) for lag in range(n)])


def _relative_error(a, b):
    """Normwise: the worst lag's error over the largest MSD (a single-window last lag can be
    ~0 by chance, where no O(N log N) method keeps per-lag relative accuracy)."""
    return np.max(np.abs(np.asarray(a) - b)) / np.max(np.abs(b))


@pytest.mark.parametrize("shape", [(2,), (3,), (17,), (1000,), (1000, 2), (777, 3), (500, 4)])
def test_fft_msd_equals_direct_sum(shape):
    rng = np.random.default_rng(sum(shape))
    r = np.cumsum(rng.standard_normal(shape), axis=0) + 50.0  # a random walk far from the origin
    got = np.asarray(msd(r))
    want = direct_msd(r)
    assert got[0] == 0.0
    assert _relative_error(got, want) < 1e-12


def test_per_axis_msd_and_sum_over_axes():
    r = np.random.default_rng(5).standard_normal((600, 3)).cumsum(axis=0)
    per_axis = np.asarray(msd(r, per_axis=True))
    for j in range(3):
        assert _relative_error(per_axis[:, j], direct_msd(r[:, j])) < 1e-12
    np.testing.assert_allclose(per_axis.sum(axis=1), np.asarray(msd(r)), rtol=1e-12, atol=1e-14)


def test_ballistic_motion_is_exact():
    # r(t) = v t: MSD(τ) = |v|² τ² at every lag.
    t = np.arange(400.0)
    v = np.array([0.3, -1.2])
    np.testing.assert_allclose(np.asarray(msd(t[:, None] * v)), (v @ v) * t**2, rtol=1e-11, atol=1e-9)


def test_batch_matches_single_and_shares_compiled_programs():
    rng = np.random.default_rng(7)
    lengths = [513, 530, 600, 640, 2, 1]
    trajectories = [rng.standard_normal((n, 2)).cumsum(axis=0) for n in lengths]
    compiled = msd_module._msd_chunk._cache_size
    before = compiled()
    batch = msd_batch(trajectories, per_axis=True)
    buckets = {msd_module.bucket_fft_size(n) for n in lengths}
    assert compiled() - before <= len(buckets)
    # Other lengths in an already-seen bucket reuse its program.
    assert msd_module.bucket_fft_size(515) == msd_module.bucket_fft_size(530)
    msd_batch([trajectories[0][:515], trajectories[1][:520]], per_axis=True)
    seen = compiled()
    again = msd_batch([trajectories[0][:517], trajectories[1]], per_axis=True)
    assert compiled() == seen
    assert _relative_error(again[0][:, 1], direct_msd(trajectories[0][:517, 1])) < 1e-12
    for r, got in zip(trajectories, batch):
        assert got.shape == r.shape
        if len(r) > 1:
            assert _relative_error(got[:, 0], direct_msd(r[:, 0])) < 1e-12
    capped = msd_batch(trajectories[:2], max_lag=10)
    assert [c.shape for c in capped] == [(11,), (11,)]


def test_bucket_sizes_are_valid_and_tight():
    for n in [1, 2, 3, 100, 1000, 12345, 600_000]:
        size = msd_module.bucket_fft_size(n)
        assert size >= 2 * n - 1 and size <= 1.25 * max(2 * n - 1, 8)
        assert msd_module.fft_size(n) >= 2 * n - 1


def test_log_lags_and_selected_lags():
    lags = log_lags(10_000, 30)
    assert lags[0] == 1 and lags[-1] == 9999 and np.all(np.diff(lags) > 0)
    r = np.random.default_rng(3).standard_normal((300, 2))
    lags = log_lags(300, 12)
    np.testing.assert_array_equal(np.asarray(msd(r, lags=lags)), np.asarray(msd(r))[lags])
