"""Units and constants (docs/science.md §2) against CODATA, SI arithmetic and reference tables."""

import math

import numpy as np
import pytest
import scipy.optimize

from jaxcilia import units

# SI → the public units, from base-unit arithmetic alone: 1 pN = 1e-12 N, 1 µm = 1e-6 m.
PN_PER_N = 1e12
UM_PER_M = 1e6

# Viscosity of liquid water, mPa·s, to 3 significant digits (CRC Handbook of Chemistry and
# Physics, "Viscosity of liquid water"; IAPWS 2008 gives 1.0016 at 20 °C, 0.6527 at 40 °C).
VISCOSITY_TABLE_MPA_S = {
    0.0: 1.793,
    10.0: 1.307,
    20.0: 1.002,
    25.0: 0.890,
    30.0: 0.798,
    40.0: 0.653,
    50.0: 0.547,
    60.0: 0.467,
    70.0: 0.404,
    80.0: 0.355,
    90.0: 0.315,
    100.0: 0.282,
}

# Density of air-free water at 1 atm, kg/m³ (CRC Handbook, "Properties of water in the
# range 0–100 °C", from Kell 1975 and the ITS-90 revision).
DENSITY_TABLE_KG_M3 = {
    0.0: 999.84,
    4.0: 999.97,
    10.0: 999.70,
    20.0: 998.21,
    25.0: 997.05,
    30.0: 995.65,
    40.0: 992.22,
    50.0: 988.04,
    60.0: 983.20,
    70.0: 977.76,
    80.0: 971.79,
    90.0: 965.31,
    100.0: 958.35,
}


def test_boltzmann_constant_is_the_exact_si_value_in_pn_um():
    # CODATA 2018 (exact): k_B = 1.380649e-23 J/K; 1 J = 1 N·m = 1e12 pN × 1e6 µm.
    assert units.K_B_PN_UM_PER_K == pytest.approx(1.380649e-23 * PN_PER_N * UM_PER_M, rel=1e-15)


def test_kbt_at_39_celsius_is_the_spec_value():
    kbt = float(units.kbt_pN_um(units.celsius_to_kelvin(units.EXPERIMENT_TEMPERATURE_C)))
    assert kbt == pytest.approx(4.3097e-3, abs=0.5e-7)  # docs/science.md §2, 5 significant digits
    assert kbt == pytest.approx(1.380649e-23 * 312.15 * 1e18, rel=1e-14)


def test_celsius_to_kelvin_fixed_points():
    assert float(units.celsius_to_kelvin(0.0)) == 273.15
    assert float(units.celsius_to_kelvin(-273.15)) == 0.0
    assert float(units.celsius_to_kelvin(100.0)) == pytest.approx(373.15, rel=1e-15)


def test_conversion_factors_follow_from_si_base_units():
    kg = PN_PER_N / UM_PER_M  # 1 kg = 1 N·s²/m, in pN·s²/µm
    assert units.KG_TO_PN_S2_PER_UM == pytest.approx(kg, rel=1e-15)
    assert units.KG_PER_M3_TO_PN_S2_PER_UM4 == pytest.approx(kg / UM_PER_M**3, rel=1e-15)
    assert units.PA_S_TO_PN_S_PER_UM2 == pytest.approx(PN_PER_N / UM_PER_M**2, rel=1e-15)
    assert units.NM_TO_UM == pytest.approx(UM_PER_M / 1e9, rel=1e-15)


def test_stokes_drag_and_mass_of_a_bead_agree_between_si_and_public_units():
    eta_si, rho_si, radius_m = 0.89e-3, 997.0, 0.5e-6
    drag_si = 6 * math.pi * eta_si * radius_m  # N·s/m
    mass_si = rho_si * 4 / 3 * math.pi * radius_m**3  # kg
    radius_um = radius_m * UM_PER_M
    drag = 6 * math.pi * eta_si * units.PA_S_TO_PN_S_PER_UM2 * radius_um  # pN·s/µm
    mass = rho_si * units.KG_PER_M3_TO_PN_S2_PER_UM4 * 4 / 3 * math.pi * radius_um**3
    assert drag == pytest.approx(drag_si * PN_PER_N / UM_PER_M, rel=1e-14)
    assert mass == pytest.approx(mass_si * units.KG_TO_PN_S2_PER_UM, rel=1e-14)
    # the relaxation time m/γ is unit-free in seconds either way
    assert mass / drag == pytest.approx(mass_si / drag_si, rel=1e-14)


@pytest.mark.parametrize("temperature_c, table_mpa_s", VISCOSITY_TABLE_MPA_S.items())
def test_water_viscosity_matches_iapws_table_within_stated_accuracy(temperature_c, table_mpa_s):
    eta = float(units.water_viscosity_pN_s_per_um2(temperature_c + 273.15))
    assert eta == pytest.approx(table_mpa_s * 1e-3, rel=0.025)  # docstring: within 2.5 %


def test_water_viscosity_is_tight_at_body_temperatures():
    # Between the 30 and 40 °C table values the VFT fit is within 0.5 %.
    for temperature_c in (30.0, 40.0):
        eta = float(units.water_viscosity_pN_s_per_um2(temperature_c + 273.15))
        assert eta == pytest.approx(VISCOSITY_TABLE_MPA_S[temperature_c] * 1e-3, rel=5e-3)
    at_39 = float(units.water_viscosity_pN_s_per_um2(312.15))
    assert VISCOSITY_TABLE_MPA_S[40.0] * 1e-3 < at_39 < VISCOSITY_TABLE_MPA_S[30.0] * 1e-3


@pytest.mark.parametrize("temperature_c, table_kg_m3", DENSITY_TABLE_KG_M3.items())
def test_water_density_matches_table(temperature_c, table_kg_m3):
    rho = float(units.water_density_pN_s2_per_um4(temperature_c + 273.15))
    # ITS-90 vs IPTS-68 and rounding differences are below 0.05 kg/m³.
    assert rho / units.KG_PER_M3_TO_PN_S2_PER_UM4 == pytest.approx(table_kg_m3, abs=0.05)


def test_water_density_maximum_is_near_4_celsius():
    result = scipy.optimize.minimize_scalar(
        lambda c: -float(units.water_density_pN_s2_per_um4(c + 273.15)),
        bounds=(0.0, 10.0),
        method="bounded",
        options={"xatol": 1e-6},
    )
    assert result.x == pytest.approx(3.98, abs=0.03)


def test_unit_functions_accept_arrays_and_stay_float64():
    t = np.array([280.0, 300.0, 320.0])
    for f in (units.kbt_pN_um, units.water_viscosity_pN_s_per_um2, units.water_density_pN_s2_per_um4):
        out = f(t)
        assert out.dtype == np.float64 and out.shape == (3,)
    assert np.all(np.diff(np.asarray(units.water_viscosity_pN_s_per_um2(t))) < 0)
