"""Population forward model: each variant against an independent route or an exact limit."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

from jaxcilia.inference import population
from jaxcilia.models import cantilever, cilium
from jaxcilia.params import Cilium

L = jnp.array([2.0, 3.5, 6.0, 10.0])
KBT = float(Cilium().kbt_pN_um)


def test_shell_bb_equals_tree_level_eq7():
    """Vectorised population route == the tree-level `models.cilium.msd_inf`, one cilium at a time."""
    v = population.get_variant("shell-bb")
    params = {"G_over_Ez": 4.04e-7, "theta_bb_um4_per_pN": 1.88e-5}
    got = population.msd_inf(v, Cilium(), L, 15.5, params)
    for i, length in enumerate(L):
        tree = eqx.tree_at(
            lambda c: (c.geometry.length_um, c.shell.G_over_Ez, c.basal_body.theta_bb_um4_per_pN, c.trap.k_T_pN_per_um),
            Cilium(), (length, jnp.asarray(4.04e-7), jnp.asarray(1.88e-5), jnp.asarray(15.5)),
        )
        np.testing.assert_allclose(got[i], cilium.msd_inf(tree), rtol=1e-13)


def test_shell_is_shell_bb_without_basal_body_and_passive_plateau():
    shell, bb = population.get_variant("shell"), population.get_variant("shell-bb")
    a = population.msd_inf(shell, Cilium(), L, 15.5, {"G_over_Ez": 1e-6})
    b = population.msd_inf(bb, Cilium(), L, 15.5, {"G_over_Ez": 1e-6, "theta_bb_um4_per_pN": 0.0})
    np.testing.assert_allclose(a, b, rtol=1e-14)
    k_cil = shell.k_cilium(Cilium(), L, {"G_over_Ez": 1e-6})
    np.testing.assert_allclose(a, 2 * KBT / (15.5 + k_cil), rtol=1e-14)


def test_classical_without_trap_inverts_eq_4a():
    """k_T = 0: MSD∞ = 2k_BT L³/(3EI), so eq 4a returns EI at every length."""
    v = population.get_variant("classical")
    msd = population.msd_inf(v, Cilium(), L, 0.0, {"EI_pN_um2": 42.0})
    np.testing.assert_allclose(cantilever.EI_eff_classical(msd, L, KBT), 42.0, rtol=1e-13)


@pytest.mark.parametrize("ei", [5.0, 300.0])
def test_generalized_limits(ei):
    """J → ∞ is the classical cantilever; EI → ∞ leaves the rotary spring, k = J/L²."""
    g, c = population.get_variant("generalized"), population.get_variant("classical")
    stiff = population.msd_inf(g, Cilium(), L, 15.5, {"EI_pN_um2": ei, "J_pN_um_per_rad": 1e14})
    np.testing.assert_allclose(stiff, population.msd_inf(c, Cilium(), L, 15.5, {"EI_pN_um2": ei}), rtol=1e-10)
    rigid = population.msd_inf(g, Cilium(), L, 0.0, {"EI_pN_um2": 1e15, "J_pN_um_per_rad": 7.0})
    np.testing.assert_allclose(rigid, 2 * KBT * L**2 / 7.0, rtol=1e-10)


def test_broadcasts_per_row_parameters():
    v = population.get_variant("shell-bb")
    g = jnp.array([4.28e-6, 4.04e-7, 1.39e-6, 4.28e-6])
    th = jnp.array([5.89e-6, 1.88e-5, 3.192e-7, 0.0])
    rows = population.msd_inf(v, Cilium(), L, 15.5, {"G_over_Ez": g, "theta_bb_um4_per_pN": th})
    one = [population.msd_inf(v, Cilium(), L[i], 15.5, {"G_over_Ez": g[i], "theta_bb_um4_per_pN": th[i]}) for i in range(4)]
    np.testing.assert_allclose(rows, jnp.stack(one), rtol=1e-14)


def test_unknown_variant_names_choices():
    with pytest.raises(ValueError, match="shell-bb"):
        population.get_variant("beam")
