"""Chain dynamics: the slowest relaxation rate of the built bead chains vs the continuum beam.

Exact: the overdamped generalised eigenproblem H v = λ Z v (`cgmodel.modes`: H the Hessian of
the model's bonded energy, straight configuration, mobile beads; Z the beads' Langevin drag), against
the clamped–free continuum EI·C₁⁴/(ζL⁴) and, with the tip trap, the Hermite beam solver's
exact slowest rate (an independent discretisation). Simulated: the tip MSD rise time of a short
implicit-solvent run, fitted with eq 3, against the same fit of the continuum's exact MSD.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxcilia import params
from jaxcilia.analysis import fit as tipfit
from jaxcilia.cgmodel import CGConfig, TipRun, build, chain_drag_factor, linear_statistics, modes
from jaxcilia.models import cilium as cm
from jaxcilia.models import hydro, stochastic
from jaxcilia.solvers._beam import beam_modes


def _cilium(L, n_shells, k_T):
    return params.Cilium(geometry=params.Geometry(length_um=L), shell=params.ShellMaterial(n_shells=n_shells),
                         trap=params.Trap(k_T_pN_per_um=k_T))


def _slowest_rate_per_s(model, friction=None):
    """Smallest λ of H v = λ Z v over the mobile beads (`cgmodel.modes`), 1/s."""
    if friction is not None:
        model = eqx.tree_at(lambda m: m.friction, model, jnp.asarray(friction))
    return float(modes(model, 1).rates_per_s[0])


def _bending_rates(model, k=4):
    """The k slowest distinct bending rates (transverse shapes, x/y pairs merged), 1/s."""
    m = modes(model, 4 * k + 4)
    shapes = m.bead_shapes()
    transverse = np.sum(shapes[..., :2] ** 2, axis=(1, 2)) / np.sum(shapes**2, axis=(1, 2))
    rates = m.rates_per_s[transverse > 0.999]
    distinct = [rates[0]]
    for r in rates[1:]:
        if r > distinct[-1] * (1 + 1e-6):
            distinct.append(r)
    return np.asarray(distinct[:k])


def test_drag_factor_tends_to_one_and_fixes_the_unit_chain():
    assert chain_drag_factor(400) == pytest.approx(1.0, abs=2e-3)
    assert 0.9 < chain_drag_factor(8) < chain_drag_factor(20) < 1.0


@pytest.mark.parametrize("L", [2.0, 7.0])
def test_free_tip_slowest_rate_is_continuum_at_default_resolution(L):
    """k_T = 0: λ₁ = EI·C₁⁴/(ζL⁴) within 2 % at the default 8 bonds (the 9-doublet bundle)."""
    c = _cilium(L, 9, 0.0)
    model = build(c, CGConfig(base="fixed"))
    assert CGConfig().n_segments == 8
    C1 = float(hydro.cantilever_roots(1)[0])
    continuum = float(cm.EI_pN_um2(c)) * C1**4 / (float(cm.drag_per_length(c)) * L**4)
    assert _slowest_rate_per_s(model) == pytest.approx(continuum, rel=0.02)
    # the old discretisation (drag ζb/n on every bead) is 1.32× too slow: this check tells them apart
    b = L / 8
    old = np.full(model.n, float(model.units.friction(cm.drag_per_length(c))) * b / 9)
    assert continuum / _slowest_rate_per_s(model, old) == pytest.approx(1.32, abs=0.01)


@pytest.mark.parametrize("L, k_T", [(2.0, 15.5), (4.0, 15.5), (2.0, 1.0)])
def test_trapped_slowest_rate_is_the_beam_solvers(L, k_T):
    """With the tip trap: λ₁ within 2 % of the Hermite beam (64 nodes, exact to ≪ 1e-4)."""
    c = _cilium(L, 9, k_T)
    model = build(c, CGConfig(base="fixed"))
    beam = float(beam_modes(c, 64, clamped=True).rates[0])
    assert _slowest_rate_per_s(model) == pytest.approx(beam, rel=0.02)


def test_simulated_tip_rise_time_is_the_continuum_beams():
    """Implicit-solvent run of one chain (8 bonds, trap k_T = k_cil): eq-3 fit of the tip MSD rise
    time τ = γ/k vs the same fit of the continuum beam's exact MSD (its modes, each with the chain's
    uniform momentum time m/ζ). The old discretisation's τ (1.32× and 2.6×) is > 4σ away."""
    L = 2.0
    c0 = _cilium(L, 1, 0.0)
    kT = float(c0.kbt_pN_um)
    c = _cilium(L, 1, 3.0 * float(cm.EI_pN_um2(c0)) / L**3)
    model = build(c, CGConfig(base="fixed"))
    mobile = np.asarray(model.system.inv_mass) > 0
    ratio = 1.0 / (np.asarray(model.system.inv_mass) * np.asarray(model.friction))[mobile]
    assert np.ptp(ratio) < 1e-12 * ratio[0]  # m/ζ uniform: the chain's modes are the overdamped ones
    every = 10
    tips, _ = TipRun(model, jax.random.key(1)).sample(30_200, every, chunk=30_200)
    x_um = np.asarray(model.units.length_um_of(tips[200:]))
    dt_s = float(model.units.time_s * model.dt) * every
    options = tipfit.FitOptions(model="inertial", se_method="subsets")
    fits = [tipfit.fit_axis(x_um[:, a], dt_s, options) for a in (0, 1)]
    assert all(f.status == "ok" for f in fits)
    tau = np.mean([f.tau_s for f in fits])
    se = np.hypot(*[f.tau_se_s for f in fits]) / 2.0
    modes = beam_modes(c, 64, clamped=True)
    lam, tip = np.asarray(modes.rates), np.asarray(modes.shapes)[modes.matrices.tip]
    r_s = float(ratio[0] * model.units.time_s)
    lags, weight, _, _ = tipfit.fit_window(x_um[:, 0], dt_s, options)
    t_s = lags * dt_s
    exact = sum(np.asarray(stochastic.msd_trapped(t_s, lam[k] / tip[k] ** 2, 1.0 / tip[k] ** 2, r_s / tip[k] ** 2, kT))
                for k in range(lam.size))
    theta, ok, _, _ = tipfit._fit(t_s, exact, weight, "inertial", dt_s)
    tau_exact = float(np.exp(theta[0][1]))
    assert ok[0] and tau_exact == pytest.approx(1.0 / lam[0], rel=0.02)
    assert se < 0.05 * tau_exact and 4.0 * se < 0.3 * tau_exact
    assert abs(tau - tau_exact) < 4.0 * se


@pytest.mark.parametrize("k_T", [0.0, 15.5])
def test_four_slowest_bending_modes_are_the_continuum_beams_within_2pct(k_T):
    """Modes 1–4 of a doublet chain at 32 bonds within 2 % of the continuum: the clamped–free
    EI·C_k⁴/(ζL⁴) without a trap, the Hermite beam solver (64 nodes) with it. At the default 8
    bonds modes 2–4 are 5–24 % slow (discretisation, not masses: these are overdamped rates)."""
    L = 2.0
    c = _cilium(L, 1, k_T)
    if k_T == 0.0:
        C = np.asarray(hydro.cantilever_roots(4))
        continuum = float(cm.EI_pN_um2(c)) * C**4 / (float(cm.drag_per_length(c)) * L**4)
    else:
        continuum = np.asarray(beam_modes(c, 64, clamped=True).rates[:4])
    fine = _bending_rates(build(c, CGConfig(base="fixed", n_segments=32)))
    np.testing.assert_allclose(fine / continuum, 1.0, atol=0.02)
    coarse = _bending_rates(build(c, CGConfig(base="fixed", n_segments=8))) / continuum
    assert abs(coarse[0] - 1.0) < 0.02 and np.all(coarse[1:] < 0.975) and coarse[3] < 0.8


def test_modes_give_the_static_tip_variance_and_are_drag_orthonormal():
    """Σ_k (c·v_k)²/λ_k = k_BT/(k_cil + k_T) (the chain's exact statics, eq 6 with the trap);
    Vᵀ Z V = I; an overdamped single-temperature Lyapunov solve gives the same variance."""
    c = _cilium(3.0, 1, 4.0)
    model = build(c, CGConfig(base="fixed", n_segments=6, dynamics="overdamped"))
    m = modes(model)
    k = float(model.units.stiffness_pN_per_um_of(model.k_cilium + model.k_trap))
    assert float(m.tip_autocorrelation_um2(0.0)) == pytest.approx(float(c.kbt_pN_um) / k, rel=1e-9)
    z = np.repeat(np.asarray(model.friction)[m.mobile], 3)
    np.testing.assert_allclose((m.shapes * z) @ m.shapes.T, np.eye(len(m.rates_per_s)), atol=1e-9)
    s = linear_statistics(model)
    assert s.tip_msd_inf == pytest.approx(s.tip_msd_inf_bath, rel=1e-9)
    assert np.isnan(s.body_kT)


@pytest.mark.parametrize("k_T", [0.0, 4.0])
def test_overdamped_run_relaxes_at_the_modes_rates(k_T):
    """Brownian dynamics of one chain (4 bonds: the step grows as N⁴): over 1000 slowest relaxation
    times τ₁ the simulated tip autocorrelation C(t)/C(0) at t = ½τ₁ and τ₁ is `modes`' exact
    overdamped one within 4 block se (se < 0.03, so a decay 1.8× too fast — e^-1.8 against e^-1
    at τ₁ — would be > 6 se away), and C(0) is the exact static variance."""
    c = _cilium(2.0, 1, k_T)
    model = build(c, CGConfig(base="fixed", n_segments=4, dynamics="overdamped"))
    m = modes(model)
    tau1 = float(m.relaxation_times_s[0])
    dt_s = float(model.units.time_s_of(model.dt))
    every = max(1, int(round(0.1 * tau1 / dt_s)))
    lags = np.array([5, 10])
    n_blocks, per_block = 20, 500
    tips, temps = TipRun(model, jax.random.key(3)).sample(n_blocks * per_block + 50, every, chunk=2000)
    assert np.all(temps == 0.0)  # no body
    blocks = np.asarray(model.units.length_um_of(tips[50:, :2])).reshape(n_blocks, per_block, 2)
    c0 = np.mean(blocks**2, axis=(1, 2))
    rho = np.array([[np.mean(b[k:] * b[:-k]) for k in lags] for b in blocks]) / c0[:, None]
    exact = m.tip_autocorrelation_um2(lags * every * dt_s) / m.tip_autocorrelation_um2(0.0)
    se = rho.std(axis=0, ddof=1) / np.sqrt(n_blocks)
    assert np.all(se < 0.03), se
    assert np.all(np.abs(rho.mean(axis=0) - exact) < 4.0 * se), (rho.mean(axis=0), exact, se)
    c0_exact = float(m.tip_autocorrelation_um2(0.0))
    assert abs(c0.mean() - c0_exact) < 4.0 * c0.std(ddof=1) / np.sqrt(n_blocks)
