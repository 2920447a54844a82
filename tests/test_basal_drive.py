"""The basal body as an imposed OU displacement of the clamp (issue 21, item 3).

References: scipy's Bartels–Stewart Lyapunov solver and matrix exponential on the nodal
(not modal) matrices; the continuum transmissibility (`models.basal_drive`, mesh-free)
against the finite elements; the limits τ_bb → ∞ (quasi-static translation) and τ_bb → 0
at fixed MSD_bb (the white basal-body noise of `_beam`); a diffrax simulation.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import jaxcilia as jc
from jaxcilia import solvers
from jaxcilia.inference import population
from jaxcilia.models import basal_drive as bd
from jaxcilia.models import cilium as cm
from jaxcilia.models import stochastic
from jaxcilia.solvers import _basal_drive as drive


def _tree(L=5.0, k_T=15.5):
    return jc.Cilium(geometry=jc.Geometry(length_um=L), trap=jc.Trap(k_T))


def _nodal(c, var, tau, n):
    """Augmented drift and noise in nodal coordinates: D ẏ = −K y + b u + F, du = −u/τ + …"""
    m = solvers.beam_matrices(c, n)
    k, d, b = (np.asarray(x) for x in (m.stiffness, m.drag, m.base_coupling))
    inv_d = np.linalg.inv(d)
    size = k.shape[0]
    a = np.zeros((size + 1, size + 1))
    a[:size, :size], a[:size, size], a[size, size] = -inv_d @ k, inv_d @ b, -1.0 / tau
    q = np.zeros_like(a)
    q[:size, :size], q[size, size] = 2.0 * float(c.kbt_pN_um) * inv_d, 2.0 * var / tau
    return a, q, m.tip


@pytest.mark.parametrize("tau", [1e-6, 1e-3, 1.0])
def test_modal_closed_form_is_the_nodal_lyapunov_solution(tau):
    c = _tree()
    a, q, tip = _nodal(c, 1e-3, tau, 8)
    want = scipy.linalg.solve_continuous_lyapunov(a, -q)[tip, tip]
    np.testing.assert_allclose(drive.driven_tip_variance(c, 1e-3, tau, 8), want, rtol=1e-9)


def test_propagator_is_the_matrix_exponential():
    c = _tree()
    system, _ = drive.driven_beam_system(c, 1e-3, 2e-4, 6)
    for t in (1e-5, 2e-4, 3e-3):
        want = scipy.linalg.expm(np.asarray(system.drift) * t)
        np.testing.assert_allclose(system.propagator(t), want, rtol=1e-8, atol=1e-12)


def test_msd_rises_from_zero_to_twice_the_variance():
    c = _tree()
    lags = jnp.array([0.0, 1e-6, 1e-4, 1.0])
    msd = solvers.driven_beam_msd(c, lags, 1e-3, 1e-4, 8)
    var = solvers.driven_tip_variance(c, 1e-3, 1e-4, 8)
    np.testing.assert_allclose(msd[0], 0.0, atol=1e-18)
    assert np.all(np.diff(np.asarray(msd)) > 0)
    np.testing.assert_allclose(msd[-1], 2 * var, rtol=1e-10)


def test_slow_drive_is_rigid_translation_with_the_trap_share():
    """τ_bb → ∞: Var = k_BT/k_eff + ⟨u²⟩(k_cil/k_eff)² (the clamp's static translation)."""
    c, var = _tree(), 2e-3
    r = cm.k_cilium(c) / cm.k_eff(c)
    want = c.kbt_pN_um / cm.k_eff(c) + var * r**2
    np.testing.assert_allclose(drive.driven_tip_variance(c, var, 1e6, 16), want, rtol=1e-6)
    np.testing.assert_allclose(bd.active_variance_beam(var, 1e6, cm.EI_pN_um2(c), cm.drag_per_length(c),
                                                       5.0, 15.5), var * r**2, rtol=1e-6)


def test_fast_drive_at_fixed_intensity_is_the_white_basal_body():
    """τ_bb → 0 with MSD_bb = 2⟨u²⟩τ_bb fixed: `_beam`'s white basal-body noise, same mesh."""
    c = _tree()
    white = solvers.tip_variance(c, 8, basal_body=True)
    msd_bb = cm.msd_bb_um2_s(c)
    tau = 1e-15  # far faster than the fastest mode of 8 nodes (≈ 1e10/s)
    np.testing.assert_allclose(drive.driven_tip_variance(c, msd_bb / (2 * tau), tau, 8), white, rtol=1e-4)


@pytest.mark.parametrize("L", [2.0, 8.0])
@pytest.mark.parametrize("tau", [1e-2, 1e-4, 1e-6])
def test_continuum_closed_form_against_finite_elements(L, tau):
    """Mesh-free ∫|H|²S_u dω/2π vs the 64-node beam's active variance (the FE converge as h³)."""
    c = _tree(L)
    var = 1.0
    fe = drive.driven_tip_variance(c, var, tau, 64) - c.kbt_pN_um / cm.k_eff(c)
    cont = bd.active_variance_beam(var, tau, cm.EI_pN_um2(c), cm.drag_per_length(c), L, 15.5)
    np.testing.assert_allclose(cont, fe, rtol=1e-4)


def test_transmissibility_branches_agree_and_start_at_the_static_share():
    kappa = jnp.asarray(7.0 + 0j)
    for omega in (1.0, 0.3, 2.0):
        big = jnp.asarray(omega + 0j)
        np.testing.assert_allclose(bd._h_series(big, kappa), bd._h_waves(big, kappa), rtol=1e-11)
    np.testing.assert_allclose(bd.transmissibility(1e-9, 1.0, 1.0, 1.0, 7.0), 3.0 / (3.0 + 7.0), rtol=1e-9)


def test_cutoff_white_drive_limits():
    """ω_c → ∞: the FE beam's white basal-body noise (64 nodes) and the OU white limit;
    ω_c → 0: MSD_bb(k_cil/k_eff)²ω_c/π (only the static share passes)."""
    c = _tree()
    args = (cm.EI_pN_um2(c), cm.drag_per_length(c), 5.0, 15.5)
    msd_bb = cm.msd_bb_um2_s(c)
    wide = bd.active_variance_beam_cutoff(msd_bb, 1e13, *args)
    fe_white = solvers.tip_variance(c, 64, basal_body=True) - solvers.tip_variance(c, 64, basal_body=False)
    np.testing.assert_allclose(wide, fe_white, rtol=1e-3)
    np.testing.assert_allclose(wide, bd.active_variance_beam(msd_bb / 2e-12, 1e-12, *args), rtol=1e-3)
    r2 = float(cm.k_cilium(c) / cm.k_eff(c)) ** 2
    np.testing.assert_allclose(bd.active_variance_beam_cutoff(msd_bb, 1.0, *args), msd_bb * r2 / np.pi, rtol=1e-4)
    lumped = bd.active_variance_lumped_cutoff(msd_bb, 1e13, cm.k_cilium(c), 15.5, cm.drag(c))
    np.testing.assert_allclose(lumped, bd.active_variance_lumped(msd_bb / 2e-12, 1e-12, cm.k_cilium(c), 15.5, cm.drag(c)),
                               rtol=1e-6)


def test_lumped_white_limit_is_eq_7():
    k_cil, k_T, L, theta, gamma0 = 0.4, 15.5, 5.0, 5.89e-6, 2e-3
    msd_bb = theta * gamma0
    tau = 1e-12
    eq7 = stochastic.msd_inf_active(k_cil, k_T, L, theta, 0.0043) - stochastic.msd_inf_passive(k_cil + k_T, 0.0043)
    got = 2.0 * bd.active_variance_lumped(msd_bb / (2 * tau), tau, k_cil, k_T, gamma0 * L)
    np.testing.assert_allclose(got, eq7, rtol=1e-6)


@pytest.mark.slow
def test_diffrax_simulation_matches_the_lyapunov_variance():
    c = _tree(k_T=1.0)
    n, var = 2, 0.01
    rates = solvers.beam_modes(c, n).rates
    tau = 2.0 / float(rates[0])
    want = float(drive.driven_tip_variance(c, var, tau, n))
    dt = 0.03 / float(rates[-1])
    span = 150 * tau
    ts = jnp.linspace(0.1 * span, span, 1000)
    paths = jax.jit(jax.vmap(lambda k: drive.solve_driven_beam(c, k, ts, dt, var, tau, n)))(
        jax.random.split(jax.random.key(1), 8))
    per_path = np.asarray(paths).var(axis=1)
    se = per_path.std(ddof=1) / np.sqrt(per_path.size)
    assert se / want < 0.03
    assert abs(per_path.mean() - want) < 4 * se + 0.01 * want  # + Euler–Maruyama's O(λ dt) bias


@pytest.mark.parametrize("L", [3.0, 7.0])
def test_slow_drive_variant_is_the_beam_limit(L):
    """`shell-drive`'s MSD∞ = twice the driven beam's tip variance at τ_bb → ∞ (FE, 16 nodes)."""
    c = _tree(L)
    msd_bb = 4e-3
    variant = population.get_variant("shell-drive")
    got = population.msd_inf(variant, c, L, 15.5, {"G_over_Ez": c.shell.G_over_Ez, "msd_bb_um2": msd_bb})
    np.testing.assert_allclose(got, 2.0 * drive.driven_tip_variance(c, msd_bb / 2, 1e7, 16), rtol=1e-6)
    full = bd.msd_inf_driven(cm.k_cilium(c), 15.5, L, cm.drag_per_length(c), msd_bb, 1e7, c.kbt_pN_um)
    np.testing.assert_allclose(full, got, rtol=1e-6)
