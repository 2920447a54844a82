"""Physical (µm, pN, s, K) ↔ DPD (r_c, k_BT, τ) units.

Three base units fix the mapping:

- length: r_c = `length_um` µm (our choice; the default 0.5 µm makes one DPD water bead of
  volume r_c³/ρ a coarse parcel of water, as mesoscale cell models do);
- energy: k_BT of the bath, `energy_pN_um` = k_B·T_bath in pN·µm (39 °C: 4.3097e-3);
- time: τ = `time_s` s, fixed by matching the DPD fluid's viscosity η_DPD (in k_BT·τ/r_c³) to
  the bath's η (pN·s/µm²): η = η_DPD·k_BT·τ/r_c³, so τ = η·r_c³/(η_DPD·k_BT).

Derived: mass unit k_BT·τ²/r_c² (pN·s²/µm), force k_BT/r_c, stiffness k_BT/r_c², friction
k_BT·τ/r_c², torque friction k_BT·τ, temperature ratio T/T_bath. Matching viscosity (not mass)
is the usual mesoscale choice: statics and overdamped dynamics come out in physical units while
the (irrelevant, Re ≪ 1) inertia is not physical.
"""

import equinox as eqx
import jax
import jax.numpy as jnp

from ..params import Fluid

ETA_DPD_GROOT_WARREN = 0.86
"""Viscosity of Groot–Warren water (ρ = 3, a = 25, γ = 4.5, k_BT = 1), k_BT·τ/r_c³.

An approximate literature value (Groot & Warren 1997 measure η of order 1 at σ = 3, ρ = 3);
it only sets the time unit τ (linearly), never a static quantity. Pass a measured value to
`DPDUnits.from_fluid` for quantitative dynamics.
"""


def _f64(x):
    return jnp.asarray(x, dtype=jnp.float64)


class DPDUnits(eqx.Module):
    """The three base units of the DPD model, in physical units.

    Fields:
        length_um: r_c, µm.
        energy_pN_um: k_BT of the bath, pN·µm.
        time_s: τ, s.
    """

    length_um: jax.Array = eqx.field(converter=_f64)
    energy_pN_um: jax.Array = eqx.field(converter=_f64)
    time_s: jax.Array = eqx.field(converter=_f64)

    @classmethod
    def from_fluid(cls, fluid: Fluid, length_um=0.5, eta_dpd=ETA_DPD_GROOT_WARREN) -> "DPDUnits":
        """Units for `fluid` with r_c = `length_um` and τ from viscosity matching (module doc)."""
        kT = fluid.kbt_pN_um
        tau = fluid.viscosity_pN_s_per_um2 * jnp.asarray(length_um) ** 3 / (eta_dpd * kT)
        return cls(length_um, kT, tau)

    @property
    def mass_pN_s2_per_um(self):
        """DPD mass unit k_BT·τ²/r_c², pN·s²/µm."""
        return self.energy_pN_um * self.time_s**2 / self.length_um**2

    def length(self, x_um):
        """µm → r_c."""
        return x_um / self.length_um

    def length_um_of(self, x):
        """r_c → µm."""
        return x * self.length_um

    def time(self, t_s):
        """s → τ."""
        return t_s / self.time_s

    def time_s_of(self, t):
        """τ → s."""
        return t * self.time_s

    def energy(self, e_pN_um):
        """pN·µm → k_BT."""
        return e_pN_um / self.energy_pN_um

    def stiffness(self, k_pN_per_um):
        """pN/µm → k_BT/r_c²."""
        return k_pN_per_um * self.length_um**2 / self.energy_pN_um

    def stiffness_pN_per_um_of(self, k):
        """k_BT/r_c² → pN/µm."""
        return k * self.energy_pN_um / self.length_um**2

    def friction(self, g_pN_s_per_um):
        """Translational friction pN·s/µm → k_BT·τ/r_c²."""
        return g_pN_s_per_um * self.length_um**2 / (self.energy_pN_um * self.time_s)

    def rot_friction(self, g_pN_um_s):
        """Rotational friction pN·µm·s → k_BT·τ."""
        return g_pN_um_s / (self.energy_pN_um * self.time_s)

    def temperature(self, temperature_K, bath_K):
        """k_BT of a thermostat at `temperature_K` in units of the bath's k_BT (T/T_bath)."""
        return temperature_K / bath_K
