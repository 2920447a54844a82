"""Trapped-object statistics (eqs 3, 7, 12, 13) against an mpmath evaluation of eq 3 with
Ω² = Γ²/4 − ω₀², Wiener–Khinchin quadrature of eq 12, a Lyapunov solution of the Langevin
equation, and finite differences."""

import math

import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from jaxcilia.models import stochastic as st

KBT = 4.3097e-3  # pN·µm
msd_jit = jax.jit(st.msd_trapped)  # compiled once per shape: eager dispatch is slow

# (k pN/µm, γ pN·s/µm, m pN·s²/µm): overdamped, exactly critical (Ω = 0: γ² = 4mk in
# floating point), nearly critical either side, underdamped, and a realistic cilium tip
# (k_eff ≈ 16, γ = γ₀L ≈ 9.5e-3, m = ρπa²L ≈ 1.6e-10: 4mk/γ² ≈ 1e-4).
REGIMES = {
    "overdamped": (1.0, 1.0, 0.01),
    "critical": (1.0, 1.0, 0.25),
    "critical_scaled": (4.0, 2.0, 0.25),
    "near_critical_over": (1.0, 1.0, 0.25 * (1 - 1e-9)),
    "near_critical_under": (1.0, 1.0, 0.25 * (1 + 1e-9)),
    "underdamped": (1.0, 1.0, 10.0),
    "cilium": (16.0, 9.5e-3, 1.6e-10),
}


def _msd_eq3_mpmath(t, k, gamma, m, kbt):
    """Eq 3 as docs/science.md §4.1 writes it, in 40-digit arithmetic; Ω is imaginary when underdamped and
    sinh(Ωt)/Ω takes its limit t at Ω = 0."""
    with mpmath.workdps(40):
        t, k, gamma, m = (mpmath.mpf(float(x)) for x in (t, k, gamma, m))
        if m == 0:
            return float(2 * kbt / k * (1 - mpmath.exp(-k * t / gamma)))  # eq 13
        big_gamma, w0_sq = gamma / m, k / m
        omega = mpmath.sqrt(mpmath.mpc(big_gamma**2 / 4 - w0_sq))
        wt = omega * t
        sinhc_t = mpmath.sinh(wt) / omega if wt != 0 else t
        decay = mpmath.exp(-big_gamma * t / 2) * (mpmath.cosh(wt) + big_gamma / 2 * sinhc_t)
        return float(2 * kbt / k * (1 - mpmath.re(decay)))


def _times(k, gamma, m=0.0):
    """Lags from far below to far above the slowest decay time, max(γ/k, 2m/γ)."""
    tau = max(gamma / k, 2 * m / gamma)
    return tau * np.array([0.0, 1e-6, 1e-3, 0.03, 0.3, 1.0, 2.5, 7.0, 30.0, 200.0])


@pytest.mark.parametrize("regime", REGIMES)
def test_msd_matches_eq_3_evaluated_with_mpmath(regime):
    k, gamma, m = REGIMES[regime]
    t = _times(k, gamma, m)
    got = np.asarray(msd_jit(jnp.asarray(t), k, gamma, m, KBT))
    ref = np.array([_msd_eq3_mpmath(x, k, gamma, m, KBT) for x in t])
    plateau = 2 * KBT / k
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, ref, rtol=1e-11, atol=2e-15 * plateau)
    assert got[0] == 0.0
    assert got[-1] == pytest.approx(plateau, rel=1e-12)


def test_msd_at_zero_mass_is_eq_13():
    k, gamma = 16.0, 9.5e-3
    t = _times(k, gamma)
    got = np.asarray(msd_jit(jnp.asarray(t), k, gamma, 0.0, KBT))
    np.testing.assert_allclose(got, [_msd_eq3_mpmath(x, k, gamma, 0.0, KBT) for x in t], rtol=1e-13, atol=1e-20)
    np.testing.assert_allclose(np.asarray(st.msd_overdamped(jnp.asarray(t), k, gamma, KBT)), got, rtol=1e-13, atol=1e-20)


def test_msd_tends_to_eq_13_as_the_mass_vanishes():
    k, gamma = 1.0, 1.0
    t = jnp.asarray(_times(k, gamma)[2:])
    od = np.asarray(st.msd_overdamped(t, k, gamma, KBT))
    gaps = [np.max(np.abs(np.asarray(msd_jit(t, k, gamma, m, KBT)) - od)) for m in (1e-2, 1e-4, 1e-6)]
    assert all(b < a / 50 for a, b in zip(gaps, gaps[1:]))


def test_msd_is_ballistic_at_short_times():
    # t ≪ m/γ: ⟨(x(t) − x(0))²⟩ ≈ ⟨v²⟩t² = k_BT t²/m, up to O(γt/m)
    k, gamma, m = 1.0, 1.0, 10.0
    t = 1e-3 * m / gamma
    assert float(msd_jit(t, k, gamma, m, KBT)) == pytest.approx(KBT * t**2 / m, rel=2e-3)


def test_msd_is_finite_across_the_damping_sweep():
    masses = jnp.concatenate([jnp.array([0.0, 0.25]), jnp.logspace(-14, 4, 181)])
    t = jnp.array([0.0, 1e-3, 0.2, 1.0, 5.0, 1e3])
    out = np.asarray(jax.vmap(lambda m: msd_jit(t, 1.0, 1.0, m, KBT))(masses))
    assert np.all(np.isfinite(out))
    assert np.all(out >= 0) and np.all(out <= 2 * (2 * KBT))  # at most twice the plateau
    settled = np.asarray(masses) <= 1.0  # decay time 2m/γ ≪ 1e3
    np.testing.assert_allclose(out[settled, -1], 2 * KBT, rtol=1e-12)


@pytest.fixture(scope="module")
def psd_fn():
    return jax.jit(st.psd_trapped)


def _quad_cos(f, t):
    value, _ = scipy.integrate.quad(f, 0.0, np.inf, weight="cos", wvar=t, limlst=100)
    return value


def _quad(f, breaks):
    total = 0.0
    for a, b in zip(breaks, breaks[1:]):
        total += scipy.integrate.quad(f, a, b, epsabs=0, epsrel=1e-13, limit=200)[0]
    return total


@pytest.mark.parametrize("regime", ["overdamped", "critical", "underdamped", "zero_mass"])
def test_wiener_khinchin_links_eq_12_and_eq_3(regime, psd_fn):
    k, gamma, m = (1.0, 1.0, 0.0) if regime == "zero_mass" else REGIMES[regime]

    def psd(w):
        return float(psd_fn(w, k, gamma, m, KBT))

    # ∫ PSD dω/2π over all ω = variance = k_BT/k (PSD is even)
    w0 = math.sqrt(k / m) if m else k / gamma
    variance = _quad(psd, [0.0, w0 / 2, w0, 2 * w0, 10 * w0, np.inf]) / math.pi
    assert variance == pytest.approx(KBT / k, rel=1e-9)
    for t in (0.3, 1.0, 3.0):
        # MSD(t) = 2∫(1 − cos ωt) PSD(ω) dω/2π
        wk = 2 * variance - 2 * _quad_cos(psd, t) / math.pi
        # the oscillatory quadrature resolves ~1e-9 of the plateau
        assert float(msd_jit(t, k, gamma, m, KBT)) == pytest.approx(wk, rel=1e-7, abs=2e-9 * KBT / k)


def test_lorentzian_psd_in_hz_integrates_to_the_variance_and_is_one_sided_eq_12():
    k, gamma = 16.0, 9.5e-3
    corner, diffusion = k / (2 * math.pi * gamma), KBT / gamma

    def lorentz(f):
        return float(st.lorentzian_psd_hz(f, corner, diffusion))

    assert _quad(lorentz, [0.0, corner, 10 * corner, np.inf]) == pytest.approx(KBT / k, rel=1e-10)
    f = jnp.logspace(-1, 5, 7)
    two_sided = np.asarray(st.psd_trapped(2 * jnp.pi * f, k, gamma, 0.0, KBT))
    np.testing.assert_allclose(np.asarray(st.lorentzian_psd_hz(f, corner, diffusion)), 2 * two_sided, rtol=1e-13)


def test_psd_is_eq_12_in_its_own_variables():
    k, gamma, m = 2.0, 0.7, 0.3
    w = np.logspace(-2, 2, 9)
    w0_sq, big_gamma, d = k / m, gamma / m, KBT / gamma
    expected = 2 * d * big_gamma**2 / ((w0_sq - w**2) ** 2 + big_gamma**2 * w**2)
    np.testing.assert_allclose(np.asarray(st.psd_trapped(jnp.asarray(w), k, gamma, m, KBT)), expected, rtol=1e-13)


def _plateau_by_lyapunov(k_eff, gamma, m, k_cil, msd_bb, kbt):
    """Stationary 2⟨x²⟩ of m ẍ + γẋ + k_eff x = √(2k_BTγ) ζ₂ + k_cil √MSD_bb ζ₁ (eq 7)."""
    a = np.array([[0.0, 1.0], [-k_eff / m, -gamma / m]])
    q = np.diag([0.0, (2 * kbt * gamma + k_cil**2 * msd_bb) / m**2])
    sigma = scipy.linalg.solve_continuous_lyapunov(a, -q)
    return 2 * sigma[0, 0]


@pytest.mark.parametrize("k_cil, length, theta, gamma0", [(0.7, 5.0, 5.89e-6, 1.9e-3), (3.0, 2.0, 1.88e-5, 0.5), (0.05, 10.0, 3.192e-7, 2e-3)])
def test_eq_7_matches_the_stationary_langevin_variance(k_cil, length, theta, gamma0):
    k_t = 15.5
    gamma = gamma0 * length
    msd_bb = theta * gamma0
    for m in (0.1 * gamma**2 / k_t, 10 * gamma**2 / k_t):  # over- and underdamped: no effect
        ref = _plateau_by_lyapunov(k_cil + k_t, gamma, m, k_cil, msd_bb, KBT)
        assert float(st.msd_inf_active(k_cil, k_t, length, theta, KBT)) == pytest.approx(ref, rel=1e-9)


def test_eq_7_reduces_to_the_thermal_plateau_without_basal_noise():
    k_cil, k_t = 0.7, 15.5
    assert float(st.msd_inf_active(k_cil, k_t, 5.0, 0.0, KBT)) == pytest.approx(2 * KBT / (k_cil + k_t), rel=1e-15)
    assert float(st.msd_inf_passive(k_cil + k_t, KBT)) == pytest.approx(2 * KBT / (k_cil + k_t), rel=1e-15)


def _central(f, x, rel_step=1e-6):
    h = rel_step * abs(x)
    return (f(x + h) - f(x - h)) / (2 * h)


GRAD_CASES = ["overdamped", "critical", "critical_scaled", "near_critical_under", "underdamped", "cilium"]


@pytest.mark.parametrize("regime", GRAD_CASES)
def test_msd_gradients_match_finite_differences(regime):
    k, gamma, m = REGIMES[regime]
    t = 0.7 * gamma / k
    f = jax.jit(lambda k_, g_, m_: msd_jit(t, k_, g_, m_, KBT))
    grads = [float(g) for g in jax.grad(f, argnums=(0, 1, 2))(k, gamma, m)]
    assert all(math.isfinite(g) for g in grads)
    fds = [
        _central(lambda x: float(f(x, gamma, m)), k),
        _central(lambda x: float(f(k, x, m)), gamma),
        _central(lambda x: float(f(k, gamma, x)), m),
    ]
    scale = 2 * KBT / k  # the plateau: derivatives measured on its scale
    for g, fd, x in zip(grads, fds, (k, gamma, m)):
        assert g * x == pytest.approx(fd * x, rel=1e-6, abs=1e-9 * scale)


@pytest.mark.parametrize("regime", GRAD_CASES)
def test_msd_gradients_vanish_at_zero_lag(regime):
    # MSD(0) = 0 for every parameter value, so every derivative is 0 there (also at m = 0)
    k, gamma, m = REGIMES[regime]
    for mass in (m, 0.0):
        grads = jax.grad(lambda p: msd_jit(0.0, p[0], p[1], p[2], KBT))(jnp.array([k, gamma, mass]))
        np.testing.assert_array_equal(np.asarray(grads), 0.0)


def test_msd_gradients_at_zero_mass():
    k, gamma, t = 1.0, 1.0, 0.5
    f = jax.jit(lambda k_, g_, m_: msd_jit(t, k_, g_, m_, KBT))
    gk, gg, gm = (float(g) for g in jax.grad(f, argnums=(0, 1, 2))(k, gamma, 0.0))
    assert gk == pytest.approx(_central(lambda x: float(f(x, gamma, 0.0)), k), rel=1e-7)
    assert gg == pytest.approx(_central(lambda x: float(f(k, x, 0.0)), gamma), rel=1e-7)
    # one-sided in m (m < 0 is unphysical): forward differences, error O(h)
    h = 1e-7
    assert gm == pytest.approx((float(f(k, gamma, h)) - float(f(k, gamma, 0.0))) / h, rel=1e-5)


def test_plateau_and_psd_gradients_match_finite_differences():
    def plateau(k_cil):
        return float(st.msd_inf_active(k_cil, 15.5, 5.0, 5.89e-6, KBT))

    g = float(jax.grad(st.msd_inf_active)(0.7, 15.5, 5.0, 5.89e-6, KBT))
    assert g == pytest.approx(_central(plateau, 0.7), rel=1e-7)
    g = float(jax.grad(st.msd_overdamped, argnums=2)(3e-4, 16.0, 9.5e-3, KBT))
    assert g == pytest.approx(_central(lambda x: float(st.msd_overdamped(3e-4, 16.0, x, KBT)), 9.5e-3), rel=1e-7)
    g = float(jax.grad(st.psd_trapped, argnums=1)(30.0, 2.0, 0.7, 0.3, KBT))
    assert g == pytest.approx(_central(lambda x: float(st.psd_trapped(30.0, x, 0.7, 0.3, KBT)), 2.0), rel=1e-7)


def test_msd_jits_and_vmaps():
    t = jnp.linspace(0.0, 5.0, 11)
    eager = np.asarray(st.msd_trapped(t, 1.0, 1.0, 0.25, KBT))
    np.testing.assert_allclose(np.asarray(msd_jit(t, 1.0, 1.0, 0.25, KBT)), eager, rtol=1e-15)
    ks = jnp.array([0.5, 1.0, 2.0])
    batched = np.asarray(jax.jit(jax.vmap(lambda k: st.msd_trapped(t, k, 1.0, 0.25, KBT)))(ks))
    for row, k in zip(batched, ks):
        np.testing.assert_allclose(row, np.asarray(msd_jit(t, k, 1.0, 0.25, KBT)), rtol=1e-14)
