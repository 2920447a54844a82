"""Units and physical constants (docs/science.md §2).

The public API works in pN, µm, s and K. Derived units:

- energy        pN·µm      = 1e-18 J
- pressure      pN/µm²     = 1 Pa
- viscosity     pN·s/µm²   = 1 Pa·s
- mass          pN·s²/µm   = 1e-6 kg
- mass density  pN·s²/µm⁴  = 1e12 kg/m³

The conversion functions return float64: JAX arrays for JAX input (differentiable, jit-safe),
NumPy otherwise.
"""

import jax
import jax.numpy as jnp
import numpy as np

from . import _defaults, _x64  # noqa: F401

K_B_PN_UM_PER_K = 1.380649e-5
"""Boltzmann constant in pN·µm/K (exact SI value 1.380649e-23 J/K)."""

ZERO_CELSIUS_K = 273.15
EXPERIMENT_TEMPERATURE_C = _defaults.EXPERIMENT_TEMPERATURE_C
"""Temperature of the paper's experiments, °C."""

PA_S_TO_PN_S_PER_UM2 = 1.0
KG_PER_M3_TO_PN_S2_PER_UM4 = 1e-12
KG_TO_PN_S2_PER_UM = 1e6
NM_TO_UM = 1e-3


def _float64(x):
    """`x` as float64: a JAX array (or tracer) stays JAX, anything else becomes NumPy. The unit
    functions thus touch no JAX device for plain numbers, and `params` can take its defaults
    from them at import without starting a JAX backend."""
    return x.astype(jnp.float64) if isinstance(x, jax.Array) else np.asarray(x, dtype=np.float64)


def celsius_to_kelvin(temperature_c):
    """°C → K."""
    return _float64(temperature_c) + ZERO_CELSIUS_K


def kbt_pN_um(temperature_K):
    """Thermal energy k_B·T in pN·µm for a temperature in K (4.3097e-3 at 39 °C)."""
    return K_B_PN_UM_PER_K * _float64(temperature_K)


def water_viscosity_pN_s_per_um2(temperature_K):
    """Dynamic viscosity of liquid water, pN·s/µm² (= Pa·s), 0–100 °C.

    Vogel–Fulcher–Tammann fit η = A·10^(B/(T − C)), A = 2.414e-5 Pa·s, B = 247.8 K,
    C = 140 K (Seeton, Lubr. Sci. 18, 2006; within 2.5 % of IAPWS data 0–370 °C).
    0.664e-3 Pa·s at 39 °C.
    """
    return 2.414e-5 * 10.0 ** (247.8 / (_float64(temperature_K) - 140.0)) * PA_S_TO_PN_S_PER_UM2


def water_density_pN_s2_per_um4(temperature_K):
    """Density of air-free water at 1 atm, pN·s²/µm⁴, 0–150 °C.

    Kell's polynomial (Kell, J. Chem. Eng. Data 20, 97, 1975); 992.6 kg/m³ at 39 °C.
    """
    t = _float64(temperature_K) - ZERO_CELSIUS_K
    num = (
        999.83952
        + 16.945176 * t
        - 7.9870401e-3 * t**2
        - 46.170461e-6 * t**3
        + 105.56302e-9 * t**4
        - 280.54253e-12 * t**5
    )
    return num / (1.0 + 16.879850e-3 * t) * KG_PER_M3_TO_PN_S2_PER_UM4
