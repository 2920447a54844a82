"""DPD unit mapping: exact dimensional identities and round trips (cgmodel._units)."""

import numpy as np
import pytest

from jaxcilia import params, units
from jaxcilia.cgmodel import DPDUnits


@pytest.fixture(scope="module")
def u():
    return DPDUnits.from_fluid(params.Fluid(), length_um=0.5, eta_dpd=0.86)


def test_energy_unit_is_bath_kT(u):
    assert float(u.energy(units.kbt_pN_um(312.15))) == pytest.approx(1.0, rel=1e-15)
    assert float(u.energy_pN_um) == pytest.approx(4.3097e-3, rel=1e-4)  # docs/science.md §2 value at 39 °C


def test_time_unit_matches_viscosity(u):
    """η_phys = η_DPD · k_BT τ / r_c³ (the defining identity)."""
    eta = params.Fluid().viscosity_pN_s_per_um2
    assert float(0.86 * u.energy_pN_um * u.time_s / u.length_um**3) == pytest.approx(float(eta), rel=1e-14)


def test_equipartition_is_unit_free(u):
    """⟨x²⟩ = k_BT/k computed in DPD units and mapped back equals the physical value."""
    k = 15.5
    var_dpd = 1.0 / u.stiffness(k)
    assert float(var_dpd * u.length_um**2) == pytest.approx(float(u.energy_pN_um / k), rel=1e-14)


def test_relaxation_time_is_unit_free(u):
    """τ = γ/k in DPD units maps back to the physical γ/k (friction and stiffness consistent)."""
    gamma, k = 7.3e-3, 15.5
    assert float(u.time_s_of(u.friction(gamma) / u.stiffness(k))) == pytest.approx(gamma / k, rel=1e-14)
    rot = 2.0e-6
    assert float(u.time_s_of(u.rot_friction(rot) / u.energy(1.0))) == pytest.approx(rot / 1.0, rel=1e-14)


def test_round_trips_and_mass(u):
    x = np.linspace(0.1, 10.0, 5)
    np.testing.assert_allclose(u.length_um_of(u.length(x)), x, rtol=1e-15)
    np.testing.assert_allclose(u.time_s_of(u.time(x)), x, rtol=1e-15)
    np.testing.assert_allclose(u.stiffness_pN_per_um_of(u.stiffness(x)), x, rtol=1e-15)
    # mass unit: energy = mass·length²/time²
    assert float(u.mass_pN_s2_per_um * u.length_um**2 / u.time_s**2) == pytest.approx(float(u.energy_pN_um), rel=1e-14)
    assert float(u.temperature(400.0, 312.15)) == pytest.approx(400.0 / 312.15)
