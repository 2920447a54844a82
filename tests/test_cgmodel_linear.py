"""Exact linearised statistics: equipartition at one temperature, eq 6 with a fixed base, and the
hot body's limits (its own thermostat dominating → T_bb; Stokes friction → cooled)."""

import numpy as np
import pytest

from jaxcilia import params
from jaxcilia.cgmodel import CGConfig, build, chain_tip_stiffness, linear_statistics

SOFT = dict(mt_length_um=1.0, sheet_bond_k=400.0, coupling_k=400.0, rim_k=400.0, area_k=200.0)


def test_fixed_base_tip_msd_is_2kT_over_k_cil_plus_k_T():
    c = params.Cilium(geometry=params.Geometry(length_um=3.0), shell=params.ShellMaterial(n_shells=1),
                      trap=params.Trap(k_T_pN_per_um=0.3))
    model = build(c, CGConfig(base="fixed", n_segments=4))
    s = linear_statistics(model)
    expected = 2.0 / (float(model.k_cilium) + float(model.k_trap))  # k_BT = 1 in DPD units
    assert s.tip_msd_inf == pytest.approx(expected, rel=1e-6)
    assert s.tip_msd_inf_bath == pytest.approx(expected, rel=1e-9)


def test_one_temperature_is_equipartition_and_a_hot_body_is_bounded_by_its_thermostat():
    c = params.Cilium(geometry=params.Geometry(length_um=2.0))
    cold = linear_statistics(build(c, CGConfig(n_segments=3, **SOFT)))
    assert cold.body_kT == pytest.approx(1.0, rel=1e-3)
    assert cold.tip_msd_inf == pytest.approx(cold.tip_msd_inf_bath, rel=1e-3)
    assert cold.body_position_var == pytest.approx(cold.body_position_var_bath, rel=1e-3)
    hot_c = params.Cilium(geometry=params.Geometry(length_um=2.0), basal_body=params.BasalBody(temperature_K=3 * 312.15))
    stokes = linear_statistics(build(hot_c, CGConfig(n_segments=3, **SOFT)))
    strong = linear_statistics(build(hot_c, CGConfig(n_segments=3, body_friction_factor=1e4, **SOFT)))
    assert 1.0 < stokes.body_kT < strong.body_kT < 3.0
    assert strong.body_kT == pytest.approx(3.0, rel=0.02)  # its thermostat dominates every other friction
    assert stokes.tip_msd_inf > stokes.tip_msd_inf_bath


def test_body_factors_scale_the_thermostat_and_mass():
    c = params.Cilium(geometry=params.Geometry(length_um=2.0))
    a = build(c, CGConfig(n_segments=3, **SOFT)).system.body
    b = build(c, CGConfig(n_segments=3, body_friction_factor=7.0, body_mass_factor=0.5, **SOFT)).system.body
    np.testing.assert_allclose([float(b.friction), float(b.rot_friction), float(b.bead_mass)],
                               [7 * float(a.friction), 7 * float(a.rot_friction), 0.5 * float(a.bead_mass)], rtol=1e-12)
