"""The coarse-grained basal body moved by an imposed OU displacement (`cgmodel.drive_body`)."""

import jax
import numpy as np
import pytest

import jaxcilia as jc
from jaxcilia.cgmodel import CGConfig, build, drive_body, init_state, langevin_step, linear_tip_msd_inf
from jaxcilia.cgmodel._builder import DOUBLET
from jaxcilia.cgmodel._langevin import bonded_energy, bonded_forces
from jaxcilia.errors import InputError
from jaxcilia.models import cilium as cm

SMALL = CGConfig(n_segments=3, n_cytoplasmic_mt=1, sheet_half_width_um=0.8)


@pytest.fixture(scope="module")
def model():
    return build(jc.Cilium(geometry=jc.Geometry(length_um=2.0), trap=jc.Trap(15.5)), SMALL)


@pytest.mark.slow
def test_driven_body_has_the_imposed_variance_and_correlation(model):
    dt_s = float(model.units.time_s_of(model.dt))
    var_um2, tau_steps = 0.01, 20.0
    driven = drive_body(model, var_um2, tau_steps * dt_s)
    anchor = np.asarray(driven.system.body.anchor)

    @jax.jit
    def run(state):
        def one(s, _):
            s = langevin_step(driven, s)
            return s, s.body.position
        return jax.lax.scan(one, state, None, length=8000)[1]

    x = (np.asarray(run(init_state(driven, jax.random.key(0)))) - anchor) * float(model.units.length_um)
    assert np.all(x[:, 2] == 0.0)  # lateral drive only
    u = x[400:, :2]
    blocks = (u**2).reshape(20, -1, 2).mean(axis=(1, 2))
    se = blocks.std(ddof=1) / np.sqrt(blocks.size)
    assert abs(blocks.mean() - var_um2) < 4 * se
    lag = 10
    rho = np.mean(u[lag:] * u[:-lag]) / np.mean(u**2)
    assert abs(rho - np.exp(-lag / tau_steps)) < 0.08


@pytest.mark.slow
def test_quasi_static_linear_response_is_the_beam_limit(model):
    """τ_bb → ∞: the chains' exact statics give 2k_BT/k_eff + 2⟨u²⟩(k_cil/k_eff)², inertial or not."""
    c = jc.Cilium(geometry=jc.Geometry(length_um=2.0), trap=jc.Trap(15.5))
    var = 0.01
    r = float(cm.k_cilium(c) / cm.k_eff(c))
    want = 2 * float(c.kbt_pN_um / cm.k_eff(c)) + 2 * var * r**2
    driven = drive_body(model, var, 1e3)
    for overdamped in (True, False):
        np.testing.assert_allclose(linear_tip_msd_inf(driven, var, 1e3, overdamped), want, rtol=1e-5)


def test_drive_body_refuses_a_model_without_body_and_bad_values(model):
    fixed = build(jc.Cilium(geometry=jc.Geometry(length_um=2.0)), CGConfig(n_segments=3, base="fixed"))
    with pytest.raises(InputError, match="no basal body"):
        drive_body(fixed, 0.01, 1e-3)
    with pytest.raises(InputError, match="tau_bb_s"):
        drive_body(model, 0.01, 0.0)
    with pytest.raises(InputError, match="var_u_um2"):
        drive_body(model, -1.0, 1e-3)


def test_driven_model_keeps_the_doublet_forces_holds_the_cell_and_steps_at_the_doublets_rate():
    """The driven model drops only what cannot reach the doublets (exact force identity) and an
    overdamped one steps at step_safety/λ_max of the doublets alone (dense, from the full model)."""
    c = jc.Cilium(geometry=jc.Geometry(length_um=2.0), trap=jc.Trap(15.5))
    over = build(c, CGConfig(n_segments=3, n_cytoplasmic_mt=1, sheet_half_width_um=0.8, dynamics="overdamped",
                             step_safety=0.5))
    driven = drive_body(over, 0.01, 1e-3)
    species, inv_m = np.asarray(over.system.species), np.asarray(over.system.inv_mass)
    free = np.flatnonzero((species == DOUBLET) & (inv_m > 0))
    assert np.array_equal(np.flatnonzero(np.asarray(driven.system.inv_mass) > 0), free)
    assert len(driven.system.bonded) < len(over.system.bonded)
    np.testing.assert_array_equal(driven.system.bonded[driven.trap_term].indices, over.tip)
    x = over.positions + 0.02 * jax.random.normal(jax.random.key(1), over.positions.shape)
    np.testing.assert_allclose(np.asarray(bonded_forces(driven, x)[0])[free],
                               np.asarray(bonded_forces(over, x)[0])[free], rtol=1e-12, atol=1e-9)
    dof = (3 * free[:, None] + np.arange(3)).ravel()
    h = np.asarray(jax.hessian(lambda y: bonded_energy(over, y))(over.positions)).reshape(over.n * 3, -1)
    w = 1.0 / np.sqrt(np.repeat(np.asarray(over.friction)[free], 3))
    lam = np.linalg.eigvalsh(w[:, None] * h[np.ix_(dof, dof)] * w[None, :])[-1]
    np.testing.assert_allclose(float(driven.dt) * lam, 0.5, rtol=1e-9)
    assert float(driven.dt) > 10 * float(over.dt)  # the cell's sheets no longer set the step
    state = init_state(driven, jax.random.key(0))
    for _ in range(20):
        state = langevin_step(driven, state)
    held = np.setdiff1d(np.arange(over.n), np.concatenate([free, np.asarray(over.system.body.members)]))
    np.testing.assert_array_equal(np.asarray(state.position)[held], np.asarray(over.positions)[held])
    assert np.all(np.isfinite(np.asarray(state.position)))
    inertial = build(c, SMALL)
    assert float(drive_body(inertial, 0.01, 1e-3).dt) == float(inertial.dt)
