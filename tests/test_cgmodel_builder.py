"""Builder: exact discrete-chain statics vs eq 1a, the uncoupled bundle vs n·p·k_BT, rest state."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxcilia import params
from jaxcilia.cgmodel import CGConfig, build, chain_tip_stiffness, discretisation_factor, modes
from jaxcilia.cgmodel._langevin import bonded_forces
from jaxcilia.errors import InputError
from jaxcilia.models import cantilever, shell


def _cilium(L, n_shells, k_T=0.0):
    return params.Cilium(geometry=params.Geometry(length_um=L), shell=params.ShellMaterial(n_shells=n_shells),
                         trap=params.Trap(k_T_pN_per_um=k_T))


def _static_tip_stiffness(model):
    """Tip-centroid stiffness k_BT/⟨δx²⟩ (linear response: ⟨δx²⟩ = k_BT·cᵀH⁻¹c, the overdamped
    modes' tip autocorrelation at t = 0), pN/µm."""
    m = modes(model)
    return float(m.kbt_pN_um / m.tip_autocorrelation_um2(0.0))


def test_discretisation_factor_gives_eq1a_and_tends_to_one():
    for n in (2, 5, 40):
        EI, b = 3.7, 0.25
        assert chain_tip_stiffness(discretisation_factor(n) * EI / b, b, n) == pytest.approx(
            float(cantilever.k_classical(EI, n * b)), rel=1e-13)
    assert discretisation_factor(10_000) == pytest.approx(1.0, abs=2e-4)  # 1 + 3/(2N)


@pytest.mark.parametrize("persistence", [None, 300.0])
def test_single_chain_static_stiffness_is_eq1a(persistence):
    """Linear response of the built chain = 3EI/L³ with EI = p k_BT (p(L) of eq 30, or constant)."""
    L = 3.0
    c = _cilium(L, 1)
    model = build(c, CGConfig(base="fixed", n_segments=6, persistence_um=persistence))
    p = persistence if persistence is not None else float(shell.persistence_length_um(c.shell, L, c.kbt_pN_um))
    expected = float(cantilever.k_classical(p * c.kbt_pN_um, L))
    assert _static_tip_stiffness(model) == pytest.approx(expected, rel=1e-8)


def test_bundle_is_uncoupled_n_p_kT():
    """The 9-doublet bundle with its ring links bends as EI_eff = n·p·k_BT (docs/science.md §3.2: uncoupled shells)."""
    L = 4.0
    c = _cilium(L, 9)
    model = build(c, CGConfig(base="fixed", n_segments=4))
    EI_eff = _static_tip_stiffness(model) * L**3 / 3.0
    n_p_kT = 9 * float(shell.persistence_length_um(c.shell, L, c.kbt_pN_um)) * float(c.kbt_pN_um)
    assert EI_eff == pytest.approx(n_p_kT, rel=1e-8)


def test_cell_rest_state_is_force_free_and_structured():
    model = build(_cilium(2.0, 9, 15.5), CGConfig(n_segments=3))
    F, _ = bonded_forces(model, model.positions)
    mobile = np.asarray(model.system.inv_mass) > 0
    scale = float(jnp.max(jnp.abs(model.system.bonded[0].k)))
    assert float(jnp.max(jnp.abs(F[mobile]))) < 1e-9 * scale
    body = model.system.body
    assert float(jnp.max(jnp.abs(jnp.sum(F[body.members], axis=0)))) < 1e-9 * scale
    # 9 doublets clamped in the body (two beads each), 6 cytoplasmic MTs (two each), 30 sphere beads
    assert body.members.shape == (30 + 9 * 2 + 6 * 2,)
    assert model.tip.shape == (9,)
    assert np.all(np.asarray(model.system.inv_mass)[np.asarray(body.members)] == 0)


def test_bad_configuration_is_refused():
    with pytest.raises(InputError, match="solvent"):
        CGConfig(solvent="vacuum")
    with pytest.raises(InputError, match="J_pN_um_per_rad"):
        build(params.Cilium(basal_body=params.BasalBody(J_pN_um_per_rad=10.0)))


def test_cell_bead_drag_is_the_cells_own_and_length_independent():
    """Cortex/bilayer vertices 3πηa, cytoplasmic-MT beads ζ⊥(η, ℓ, R)·ℓ_seg (docs/science.md §5.5):
    the same at L = 2 and 10 µm, while the doublet beads' drag follows γ₀(L)·b/n."""
    from jaxcilia.cgmodel import TYPE_NAMES, cell_bead_drag
    from jaxcilia.models import hydro

    config = CGConfig(n_segments=3)
    built = [build(_cilium(L, 9, 15.5), config) for L in (2.0, 10.0)]
    species = np.asarray(built[0].system.species)
    mobile = np.asarray(built[0].system.inv_mass) > 0
    c = _cilium(2.0, 9, 15.5)
    eta = float(c.fluid.viscosity_pN_s_per_um2)
    for name in ("cortex", "membrane", "mt"):
        sel = mobile & (species == TYPE_NAMES.index(name))
        drags = [np.asarray(m.friction)[sel] for m in built]  # k_BT·τ/r_c²: the units follow the fluid only
        assert sel.any() and np.ptp(drags[0]) == 0.0
        np.testing.assert_allclose(drags[0], drags[1], rtol=1e-12)
    sheet = np.asarray(built[0].friction)[species == TYPE_NAMES.index("cortex")]
    assert sheet[0] == pytest.approx(float(built[0].units.friction(3.0 * np.pi * eta * config.sheet_spacing_um)),
                                     rel=1e-12)
    mt_segment = 0.3  # any segment: the MT drag is linear in it
    assert float(cell_bead_drag(c, config, mt_segment)[TYPE_NAMES.index("mt")]) == pytest.approx(
        float(hydro.rft_drag_per_length(eta, config.mt_length_um, c.shell.radius_um)) * mt_segment, rel=1e-12)
    doublet = mobile & (species == TYPE_NAMES.index("doublet"))
    ratio = np.asarray(built[1].friction)[doublet][0] / np.asarray(built[0].friction)[doublet][0]
    assert ratio > 3.0  # γ₀(L)·b/n: b grows 5×, γ₀ falls with ln L
