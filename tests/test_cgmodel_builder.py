"""Builder: exact discrete-chain statics vs eq 1a, the uncoupled bundle vs n·p·k_BT, rest state."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxcilia import params
from jaxcilia.cgmodel import CGConfig, build, chain_tip_stiffness, discretisation_factor
from jaxcilia.cgmodel._langevin import bonded_energy, bonded_forces
from jaxcilia.errors import InputError
from jaxcilia.models import cantilever, shell


def _cilium(L, n_shells, k_T=0.0):
    return params.Cilium(geometry=params.Geometry(length_um=L), shell=params.ShellMaterial(n_shells=n_shells),
                         trap=params.Trap(k_T_pN_per_um=k_T))


def _static_tip_stiffness(model):
    """Tip-centroid stiffness from the Hessian of the bonded energy (linear response), pN/µm."""
    mobile = np.flatnonzero(np.asarray(model.system.inv_mass) > 0)
    R0 = model.positions

    def energy(x):
        R = R0.at[mobile].set(x.reshape(-1, 3))
        return bonded_energy(model, R)

    with jax.numpy_dtype_promotion("standard"):
        H = jax.hessian(energy)(R0[mobile].ravel())
    f = np.zeros((len(mobile), 3))
    tip_rows = np.searchsorted(mobile, np.asarray(model.tip))
    f[tip_rows, 0] = 1.0 / len(tip_rows)
    u = np.linalg.solve(np.asarray(H), f.ravel()).reshape(-1, 3)
    k = 1.0 / np.mean(u[tip_rows, 0])
    return float(model.units.stiffness_pN_per_um_of(k))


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
