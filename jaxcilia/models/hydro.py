"""Hydrodynamics and dynamics of a cantilever in a viscous fluid (eqs 14–16, SI).

Viscosity η in pN·s/µm², density ρ in pN·s²/µm⁴, radius a and length L in µm, linear mass
density µ in pN·s²/µm², EI in pN·µm², angular frequency ω in rad/s.
"""

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .. import _x64  # noqa: F401
from .._typing import Floats


def reynolds_number(omega_rad_per_s: Floats, radius_um: Floats, density_pN_s2_per_um4: Floats, viscosity_pN_s_per_um2: Floats) -> Floats:
    """Oscillatory Reynolds number Re = ω a² ρ/η (eq 14), dimensionless."""
    return omega_rad_per_s * radius_um**2 * density_pN_s2_per_um4 / viscosity_pN_s_per_um2


def oseen_lamb_delta(reynolds: Floats) -> Floats:
    """Δ = [1/2 − γ_E − ln(Re/4)]⁻¹ (eq 15), γ_E Euler's constant."""
    return 1.0 / (0.5 - np.euler_gamma - jnp.log(reynolds / 4.0))


def oseen_lamb_xi(reynolds: Floats) -> Floats:
    """Oseen–Lamb drag coefficient of a cylinder, Ξ(Re) = (4π/Re)[Δ − 0.87Δ³] (eq 15)."""
    delta = oseen_lamb_delta(reynolds)
    return 4.0 * jnp.pi / reynolds * (delta - 0.87 * delta**3)


def added_mass_factor(
    omega_rad_per_s: Floats, radius_um: Floats, density_pN_s2_per_um4: Floats, viscosity_pN_s_per_um2: Floats,
    mass_per_length_pN_s2_per_um2: Floats,
) -> Floats:
    """α_h = 1 + πρa²Ξ(Re)/(4µ) (SI, after eq 16): the fluid's loading on the beam's inertia."""
    re = reynolds_number(omega_rad_per_s, radius_um, density_pN_s2_per_um4, viscosity_pN_s_per_um2)
    return 1.0 + jnp.pi * density_pN_s2_per_um4 * radius_um**2 * oseen_lamb_xi(re) / (4.0 * mass_per_length_pN_s2_per_um2)


def cantilever_roots(n_modes: int) -> Float[Array, " n_modes"]:
    """First `n_modes` roots C_n of cos C·cosh C = −1 (clamped–free beam), by Newton's method.

    1.8751, 4.6941, 7.8548, 10.9955, … Starts from (n − ½)π and iterates, in NumPy (the
    roots are constants, also under jit), on f(C) = cos C + sech C, which has the same
    roots, with f′(C) = −sin C − tanh C·sech C; sech C = 2e^{−C}/(1 + e^{−2C}) never overflows.
    """
    c = (np.arange(1, n_modes + 1, dtype=np.float64) - 0.5) * np.pi
    for _ in range(30):
        sech = 2.0 * np.exp(-c) / (1.0 + np.exp(-2.0 * c))
        c = c - (np.cos(c) + sech) / (-np.sin(c) - np.tanh(c) * sech)
    return jnp.asarray(c)


def omega_1(EI_pN_um2: Floats, mass_per_length_pN_s2_per_um2: Floats, length_um: Floats) -> Floats:
    """Lowest bending eigenfrequency in vacuum, ω₁ = C₁²√(EI/(µL⁴)) ≈ 3.516√(EI/(µL⁴)), rad/s."""
    c1 = cantilever_roots(1)[0]
    return c1**2 * jnp.sqrt(EI_pN_um2 / (mass_per_length_pN_s2_per_um2 * length_um**4))


def fluid_damping_rate(viscosity_pN_s_per_um2: Floats, mass_per_length_pN_s2_per_um2: Floats, added_mass: Floats) -> Floats:
    """Γ' = 3πη/(µα_h) (SI, after eq 16), 1/s."""
    return 3.0 * jnp.pi * viscosity_pN_s_per_um2 / (mass_per_length_pN_s2_per_um2 * added_mass)


def cantilever_psd_fluid(
    omega_rad_per_s: Floats, EI_pN_um2: Floats, length_um: Floats, radius_um: Floats, mass_per_length_pN_s2_per_um2: Floats,
    viscosity_pN_s_per_um2: Floats, density_pN_s2_per_um4: Floats, kbt_pN_um: Floats,
) -> Floats:
    """First-mode tip PSD of a cantilever in a viscous fluid (eq 16, corrected), µm²·s/rad.

    PSD(ω) = 2DΓ'²/((ω_c² − ω²)² + ω²Γ'²), ω_c² = ω₁²/α_h, Γ' = 3πη/(µα_h),
    γ = mΓ' = 3πLη/α_h with m = µL, D = k_BT/γ; α_h and Γ' depend on ω through Re.
    docs/science.md §3.3 fixes the paper's doubly squared denominator (PSD = |Y|², one squared bracket).
    Same normalisation as `stochastic.psd_trapped`. Limitation of the paper's model: α_h
    grows like 1/(Re ln Re) as ω → 0, so this PSD falls only like 1/ω there and its integral
    is not k_BT/k (no equipartition); use it to compare spectral shapes at the measured
    frequencies, not to integrate.
    """
    w = jnp.asarray(omega_rad_per_s)
    alpha = added_mass_factor(w, radius_um, density_pN_s2_per_um4, viscosity_pN_s_per_um2, mass_per_length_pN_s2_per_um2)
    gamma_rate = fluid_damping_rate(viscosity_pN_s_per_um2, mass_per_length_pN_s2_per_um2, alpha)
    wc2 = omega_1(EI_pN_um2, mass_per_length_pN_s2_per_um2, length_um) ** 2 / alpha
    drag = mass_per_length_pN_s2_per_um2 * length_um * gamma_rate
    diffusion = kbt_pN_um / drag
    return 2.0 * diffusion * gamma_rate**2 / ((wc2 - w**2) ** 2 + (w * gamma_rate) ** 2)


def rft_drag_per_length(viscosity_pN_s_per_um2: Floats, length_um: Floats, radius_um: Floats) -> Floats:
    """Perpendicular drag per length of a slender rod, ζ⊥ = 4πη/(ln(L/a) + 1/2), pN·s/µm².

    Resistive-force theory at leading slender-body order (Cox, J. Fluid Mech. 44, 1970);
    our choice for γ₀ = γ/L when the tree does not fix it.
    """
    return 4.0 * jnp.pi * viscosity_pN_s_per_um2 / (jnp.log(length_um / radius_um) + 0.5)


def sphere_drag_ratio(f_hz: Floats, f_nu_hz: Floats, height_over_radius: Floats | None = None):
    """Complex γ(f)/γ₀ of a sphere (radius R) oscillating at f in a viscous fluid (docs/science.md §7.5).

    Bulk (Stokes 1851; Berg-Sørensen & Flyvbjerg 2004, eq D4):
    1 + (1 − i)√(f/f_ν) − (2i/9)(f/f_ν), f_ν = η/(πρR²) (the penetration depth equals R). With the
    centre at height ℓ = `height_over_radius`·R above a wall, it is divided by the frequency-
    dependent first-order Faxén factor (Berg-Sørensen & Flyvbjerg 2004, App. D; Tolić-Nørrelykke
    et al., Rev. Sci. Instrum. 77, 103101, 2006, eq D6)
    1 − (9/16)(R/ℓ)[1 − ((1 − i)/3)√(f/f_ν) + (2i/9)(f/f_ν) − (4/3)(1 − e^{−(1−i)(2ℓ−R)/δ})],
    δ = R/√(f/f_ν), which is 1 − 9R/(16ℓ) at f = 0. Re is the dissipative part; Im < 0 carries
    the added mass (half the displaced fluid) and the Basset force.
    """
    ratio = jnp.asarray(f_hz / f_nu_hz, dtype=jnp.complex128)
    root = jnp.sqrt(ratio)
    stokes = 1.0 + (1.0 - 1j) * root - (2j / 9.0) * ratio
    if height_over_radius is None:
        return stokes
    depth = (2.0 * height_over_radius - 1.0) * root
    wall = 1.0 - (1.0 - 1j) / 3.0 * root + (2j / 9.0) * ratio - 4.0 / 3.0 * (1.0 - jnp.exp(-(1.0 - 1j) * depth))
    return stokes / (1.0 - 9.0 / 16.0 / height_over_radius * wall)
