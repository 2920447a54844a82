"""Stochastic Euler–Bernoulli beam against the cantilever closed forms (eqs 1a, 1b, 8)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcilia as jc
from jaxcilia import solvers
from jaxcilia.analysis import msd_batch
from jaxcilia.models import cilium as cm
from jaxcilia.models import cantilever, hydro

RATE_HZ = 1e4
DT_S = 1.0 / RATE_HZ


def _tree(k_T=1.0, J=jnp.inf, theta_bb=0.0, drag=None):
    c = jc.Cilium(trap=jc.Trap(k_T), drag_per_length_pN_s_per_um2=drag)
    return eqx.tree_at(
        lambda t: (t.basal_body.J_pN_um_per_rad, t.basal_body.theta_bb_um4_per_pN), c, (J, theta_bb)
    )


@pytest.mark.parametrize("n_nodes", [2, 5, 16])
@pytest.mark.parametrize("J", [jnp.inf, 20.0])
def test_equilibrium_tip_variance_is_exact(n_nodes, J):
    """k_BT/(k_cil + k_T), k_cil from eq 1a (clamped) or eq 1b (series L³/3EI + L²/J), any mesh."""
    c = _tree(J=J)
    want = c.kbt_pN_um / (cantilever.k_rotary(cm.EI_pN_um2(c), c.geometry.length_um, J) + c.trap.k_T_pN_per_um)
    np.testing.assert_allclose(solvers.tip_variance(c, n_nodes, basal_body=False), want, rtol=1e-9)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_mode_relaxation_times(n):
    """Without trap, clamped: τ_n = ζL⁴/(EI·C_n⁴) (here within 0.1 %, asked 5 %)."""
    c = _tree(k_T=0.0)
    rates = solvers.beam_modes(c, 16).rates
    c_n = hydro.cantilever_roots(3)[n - 1]
    tau = cm.drag_per_length(c) * c.geometry.length_um**4 / (cm.EI_pN_um2(c) * c_n**4)
    assert abs(1.0 / rates[n - 1] / tau - 1) < 1e-3


def test_simulated_tip_variance_and_msd():
    """Sampled tip: variance k_BT/(k_cil + k_T) and the exact Lyapunov MSD(τ), within 4 se."""
    c = _tree(k_T=1.0)
    xy = np.asarray(solvers.simulate_beam(c, jax.random.key(0), 6000, RATE_HZ, 12, 8, basal_body=False))
    series = [xy[i, :, a] for i in range(xy.shape[0]) for a in range(2)]
    var = np.array([s.var() for s in series])
    want = float(c.kbt_pN_um / (cm.k_cilium(c) + c.trap.k_T_pN_per_um))
    se = var.std(ddof=1) / np.sqrt(var.size)
    assert abs(var.mean() - want) < 4 * se < 0.1 * want
    lags = np.array([1, 3, 10, 30])
    curves = np.stack(msd_batch(series, max_lag=30))[:, lags]
    exact = np.asarray(solvers.beam_msd(c, lags * DT_S, 8, basal_body=False))
    mean, se = curves.mean(axis=0), curves.std(axis=0, ddof=1) / np.sqrt(len(series))
    assert np.all(np.abs(mean - exact) < 4 * se)


def test_first_mode_relaxation_from_simulated_tip():
    """Untrapped tip autocovariance C(2τ₁)/C(τ₁) = e^{−1}: τ₁ = ζL⁴/(EI·C₁⁴) within 5 %."""
    c = _tree(k_T=0.0)
    tau = float(cm.drag_per_length(c) * c.geometry.length_um**4 / (cm.EI_pN_um2(c) * hydro.cantilever_roots(1)[0] ** 4))
    dt = tau / 4
    xy = np.asarray(solvers.simulate_beam(c, jax.random.key(1), 4000, 1.0 / dt, 16, 8, basal_body=False))
    x = xy.transpose(0, 2, 1).reshape(-1, xy.shape[1])
    x = x - x.mean(axis=1, keepdims=True)
    cov = lambda lag: np.mean(x[:, lag:] * x[:, :-lag], axis=1)
    c1, c2 = cov(4), cov(8)
    estimate = 4 * dt / np.log(c1.mean() / c2.mean())
    assert abs(estimate / tau - 1) < 0.05


def test_drag_changes_rise_not_plateau():
    """The paper's claim, exact for the beam: MSD(τ; sζ) = MSD(τ/s; ζ), the same MSD∞."""
    slow = _tree(drag=3 * 1.9e-3, theta_bb=1e-4)
    fast = _tree(drag=1.9e-3, theta_bb=1e-4)
    lags = jnp.geomspace(1e-5, 1e1, 30)
    m_slow = solvers.beam_msd(slow, lags, 8)
    m_fast = solvers.beam_msd(fast, lags, 8)
    np.testing.assert_allclose(m_slow, solvers.beam_msd(fast, lags / 3, 8), rtol=1e-8)
    np.testing.assert_allclose(m_slow[-1], m_fast[-1], rtol=1e-10)
    assert float(jnp.min(m_slow / m_fast)) < 0.5


def test_drag_changes_rise_not_plateau_trapped_tip_simulation():
    """Eq 7 at fixed θ_bb: a 3× drag leaves the sampled plateau and slows the rise."""
    lags = np.array([2, 600])
    means, ses = [], []
    for drag, key in ((1.9e-3, 2), (5.7e-3, 3)):
        c = _tree(k_T=2.0, theta_bb=0.1, drag=drag)
        xy = np.asarray(solvers.simulate_tip(c, jax.random.key(key), 8000, RATE_HZ, 16))
        curves = np.stack(msd_batch([xy[i, :, a] for i in range(16) for a in range(2)], max_lag=600))[:, lags]
        means.append(curves.mean(axis=0))
        ses.append(curves.std(axis=0, ddof=1) / np.sqrt(32))
    (fast, slow), (se_fast, se_slow) = means, ses
    assert abs(fast[1] - slow[1]) < 4 * np.hypot(se_fast[1], se_slow[1])
    assert fast[0] - slow[0] > 8 * np.hypot(se_fast[0], se_slow[0])


def test_basal_body_variance_by_wiener_khinchin():
    """Lyapunov tip variance with basal-body noise equals ∫ PSD dω/2π from (K − iωD)⁻¹ directly."""
    c = _tree(J=20.0, theta_bb=1e-2)
    mats = solvers.beam_matrices(c, 6)
    k, d, b = (np.asarray(m) for m in (mats.stiffness, mats.drag, mats.base_coupling))
    forcing = 2 * float(c.kbt_pN_um) * d + float(cm.msd_bb_um2_s(c)) * np.outer(b, b)
    omega = np.geomspace(1e-3, 1e13, 6000)
    e = np.zeros(k.shape[0])
    e[mats.tip] = 1.0
    h = np.linalg.solve(k[None] + 1j * omega[:, None, None] * d[None], np.broadcast_to(e, (omega.size, e.size))[..., None])[..., 0]
    psd = np.real(np.einsum("wi,ij,wj->w", np.conj(h), forcing, h))
    direct = 2 * np.trapezoid(psd * omega, np.log(omega)) / (2 * np.pi)
    np.testing.assert_allclose(solvers.tip_variance(c, 6), direct, rtol=1e-4)


def test_nonlinear_base():
    """α → 0 recovers the linear beam path for path; α ≠ 0 with basal-body noise is refused."""
    c = _tree(J=20.0)
    tiny = eqx.tree_at(lambda t: t.basal_body.alpha_pN_um_per_rad2, c, 1e-9)
    a = solvers.simulate_beam(c, jax.random.key(4), 500, RATE_HZ, 2, 6, basal_body=False)
    b = solvers.simulate_beam(tiny, jax.random.key(4), 500, RATE_HZ, 2, 6, basal_body=False)
    np.testing.assert_allclose(a, b, atol=1e-12)
    assert not np.array_equal(a, b)
    with pytest.raises(ValueError, match="alpha"):
        solvers.simulate_beam(tiny, jax.random.key(4), 10, RATE_HZ, 1, 6, basal_body=True)


def test_clamp_needs_concrete_J():
    with pytest.raises(ValueError, match="clamped"):
        jax.jit(lambda j: solvers.beam_msd(_tree(J=j), jnp.ones(1), 4))(20.0)
    got = jax.jit(lambda j: solvers.tip_variance(_tree(J=j), 4, clamped=False, basal_body=False))(20.0)
    np.testing.assert_allclose(got, solvers.tip_variance(_tree(J=20.0), 4, basal_body=False), rtol=1e-12)


def test_oseen_lamb_drag():
    """η·Re·Ξ(Re) = 4πη(Δ − 0.87Δ³) (eqs 14, 15), with Re = ωa²ρ/η at the corner frequency by default."""
    c = jc.Cilium()
    f_c = float(cm.k_eff(c) / (2 * np.pi * cm.drag(c)))
    np.testing.assert_allclose(cm.corner_frequency_hz(c), f_c, rtol=1e-14)
    fl = c.fluid
    re = 2 * np.pi * f_c * c.geometry.radius_um**2 * fl.density_pN_s2_per_um4 / fl.viscosity_pN_s_per_um2
    delta = 1.0 / (0.5 - np.euler_gamma - np.log(re / 4))
    want = 4 * np.pi * fl.viscosity_pN_s_per_um2 * (delta - 0.87 * delta**3)
    np.testing.assert_allclose(cm.oseen_lamb_drag_per_length(c, f_c), want, rtol=1e-12)
    got = solvers.with_explicit_drag(c, "oseen-lamb").drag_per_length_pN_s_per_um2
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert solvers.with_explicit_drag(c).drag_per_length_pN_s_per_um2 == cm.drag_per_length(c)
    with pytest.raises(ValueError, match="drag model"):
        solvers.with_explicit_drag(c, "stokes")
