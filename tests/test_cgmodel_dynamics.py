"""Chain dynamics: the slowest relaxation rate of the built bead chains vs the continuum beam.

Exact: the overdamped generalised eigenproblem H v = λ Z v, H the Hessian of the model's bonded
energy (autodiff, straight configuration, mobile beads), Z the beads' Langevin drag, against
the clamped–free continuum EI·C₁⁴/(ζL⁴) and, with the tip trap, the Hermite beam solver's
exact slowest rate (an independent discretisation). Simulated: the tip MSD rise time of a short
implicit-solvent run, fitted with eq 3, against the same fit of the continuum's exact MSD.
"""

import jax
import numpy as np
import pytest
import scipy.linalg

from jaxcilia import params
from jaxcilia.analysis import fit as tipfit
from jaxcilia.cgmodel import CGConfig, TipRun, build, chain_drag_factor
from jaxcilia.cgmodel._langevin import bonded_energy
from jaxcilia.models import cilium as cm
from jaxcilia.models import hydro, stochastic
from jaxcilia.solvers._beam import beam_modes


def _cilium(L, n_shells, k_T):
    return params.Cilium(geometry=params.Geometry(length_um=L), shell=params.ShellMaterial(n_shells=n_shells),
                         trap=params.Trap(k_T_pN_per_um=k_T))


def _slowest_rate_per_s(model, friction=None):
    """Smallest λ of H v = λ Z v over the mobile beads (bonded Hessian by autodiff), 1/s."""
    mobile = np.flatnonzero(np.asarray(model.system.inv_mass) > 0)
    R0 = model.positions

    def energy(x):
        return bonded_energy(model, R0.at[mobile].set(x.reshape(-1, 3)))

    with jax.numpy_dtype_promotion("standard"):
        H = np.asarray(jax.hessian(energy)(R0[mobile].ravel()))
    z = np.repeat(np.asarray(model.friction if friction is None else friction)[mobile], 3)
    lam = scipy.linalg.eigh(H, np.diag(z), eigvals_only=True, subset_by_index=(0, 0))[0]
    return float(lam / model.units.time_s)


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
