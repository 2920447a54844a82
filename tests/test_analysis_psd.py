"""PSD and Allan closed forms against independent sums and limits; the estimators on data."""

import math

import numpy as np
import pytest
from scipy import integrate

from jaxcilia.analysis import aliased_psd_hz, allan_variance, allan_variance_ou, periodogram
from jaxcilia.models.stochastic import lorentzian_psd_hz

KBT = 4.3097e-3
K, GAMMA, FS = 15.5, 15.5 * 4e-4, 1e4
FC, D = K / (2 * math.pi * GAMMA), KBT / GAMMA


def _image_sum(f, weight=lambda f: 1.0, n_images=400_000):
    n = np.arange(-n_images, n_images + 1)
    return np.array([np.sum(np.asarray(lorentzian_psd_hz(fi + n * FS, FC, D)) * weight(fi + n * FS)) for fi in f])


def test_aliased_psd_is_the_image_sum_of_the_lorentzian():
    f = np.linspace(10, FS / 2, 9)
    tail = 2 * D / (math.pi**2 * FS**2 * 400_000)  # images beyond ±n fall off as 1/n²
    np.testing.assert_allclose(np.asarray(aliased_psd_hz(f, FC, D, FS)), _image_sum(f), rtol=0, atol=2 * tail)


def test_diode_filtered_psd_is_the_image_sum_with_the_filter():
    fd, alpha = 2500.0, 0.4
    lowpass = lambda f: alpha**2 + (1 - alpha**2) / (1 + (f / fd) ** 2)
    f = np.linspace(10, FS / 2, 9)
    want = _image_sum(f, lowpass)
    tail = 2 * D * alpha**2 / (math.pi**2 * FS**2 * 400_000)
    np.testing.assert_allclose(np.asarray(aliased_psd_hz(f, FC, D, FS, fd, alpha)), want, rtol=1e-12, atol=2 * tail)


def test_aliased_psd_equals_the_sampled_ou_spectrum_and_integrates_to_the_variance():
    # The sampled OU process is AR(1) with c = e^{−2π f_c/f_s}, variance k_BT/k; its
    # one-sided spectrum is 2σ²(1 − c²)/(f_s(1 + c² − 2c cos 2πf/f_s)).
    c, var = math.exp(-2 * math.pi * FC / FS), KBT / K
    f = np.linspace(0, FS / 2, 101)
    ar1 = 2 * var * (1 - c**2) / (FS * (1 + c**2 - 2 * c * np.cos(2 * math.pi * f / FS)))
    np.testing.assert_allclose(np.asarray(aliased_psd_hz(f, FC, D, FS)), ar1, rtol=1e-12)
    grid = np.linspace(0, FS / 2, 2**14 + 1)
    total = integrate.romb(np.asarray(aliased_psd_hz(grid, FC, D, FS)), dx=grid[1] - grid[0])
    assert total == pytest.approx(var, rel=1e-9)


def test_periodogram_of_white_noise_is_flat_at_two_sigma2_over_fs():
    x = np.random.default_rng(0).standard_normal(2**16)
    f, p, n = periodogram(x, FS, n_segments=16)
    assert np.mean(p) == pytest.approx(2 / FS, rel=4 / math.sqrt(p.size * n))


def test_allan_variance_ou_limits():
    # dt → 0 at fixed τ: Czerwinski et al.'s continuous formula.
    tau_c = GAMMA / K
    for tau in (0.3 * tau_c, 3 * tau_c, 30 * tau_c):
        dt = tau / 20_000
        u = tau / tau_c
        cont = 2 * KBT * GAMMA / (K**2 * tau) * (1 + 2 / u * math.exp(-u) - 1 / (2 * u) * math.exp(-2 * u) - 3 / (2 * u))
        assert float(allan_variance_ou(20_000, dt, K, GAMMA, KBT)) == pytest.approx(cont, rel=1e-3)
    # k dt/γ → ∞: uncorrelated samples, AVAR of m-sample means = σ²/m.
    m = np.array([1, 2, 5, 40])
    np.testing.assert_allclose(np.asarray(allan_variance_ou(m, 1.0, K, 1e-6, KBT)), KBT / K / m, rtol=1e-12)


def test_allan_variance_estimator_on_white_noise():
    x = np.random.default_rng(1).standard_normal(2**16)
    m = np.array([1, 4, 16])
    avar = allan_variance(x, m)
    assert np.all(np.abs(avar * m - 1.0) < 5 * np.sqrt(3 * m / x.size))


def _filtered_ou(n_traces, n_samples, f_diode_hz, seed):
    """Exact discretisation of the trap x and its first-order diode output y (α = 0):
    dx = −x/τ dt + √(2D) dW, dy = ω_d (x − y) dt, stepped with e^{A dt} and the Van Loan
    covariance; started from the stationary (Lyapunov) covariance."""
    from scipy import linalg

    w_d = 2 * math.pi * f_diode_hz
    a = np.array([[-K / GAMMA, 0.0], [w_d, -w_d]])
    b = np.array([[math.sqrt(2 * D)], [0.0]])
    dt = 1 / FS
    block = linalg.expm(np.block([[a, b @ b.T], [np.zeros((2, 2)), -a.T]]) * dt)
    phi = block[:2, :2]
    q = block[:2, 2:] @ phi.T
    stationary = linalg.solve_continuous_lyapunov(a, -b @ b.T)
    rng = np.random.default_rng(seed)
    state = rng.standard_normal((n_traces, 2)) @ np.linalg.cholesky(stationary).T
    chol = np.linalg.cholesky(q).T
    out = np.empty((n_traces, n_samples))
    for i in range(n_samples):
        out[:, i] = state[:, 1]
        state = state @ phi.T + rng.standard_normal((n_traces, 2)) @ chol
    return out


def test_diode_correction_removes_the_filter_bias():
    from jaxcilia.analysis import fit_psd

    fd = 1500.0
    traces = _filtered_ou(200, 2**14, fd, seed=4)
    fits = [fit_psd(y, FS, KBT, f_diode_hz=fd, alpha_diode=0.0)[0] for y in traces]
    k = np.array([f.k_pN_per_um for f in fits])
    se = np.array([f.k_se_pN_per_um for f in fits])
    assert abs(k.mean() - K) < 3 * k.std(ddof=1) / math.sqrt(k.size)
    # sd of the estimates vs the mean Fisher se; the sd of a 200-sample sd is 5 %.
    assert abs(k.std(ddof=1) / se.mean() - 1) < 0.15
    ignored = np.array([fit_psd(y, FS, KBT)[0].k_pN_per_um for y in traces[:20]])
    assert abs(ignored.mean() - K) > 10 * k.std(ddof=1) / math.sqrt(20)
    fitted = fit_psd(traces[:8].reshape(-1), FS, KBT, n_segments=64, f_diode_hz=3000.0, alpha_diode=0.3, fit_diode=True)[0]
    assert fitted.converged and abs(fitted.k_pN_per_um - K) < 4 * fitted.k_se_pN_per_um
    assert fitted.alpha_diode < 0.2 and abs(fitted.f_diode_hz - fd) < 0.25 * fd
