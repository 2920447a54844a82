"""A trapped Brownian object: PSD and MSD (eqs 3, 7, 12, 13).

Stiffness k in pN/µm, drag γ in pN·s/µm, mass m in pN·s²/µm, k_BT in pN·µm, time in s,
angular frequency ω in rad/s. MSD and variances are per axis (1-D), µm².
"""

import jax.numpy as jnp

from .. import _x64  # noqa: F401


def psd_trapped(omega_rad_per_s, k_pN_per_um, gamma_pN_s_per_um, mass_pN_s2_per_um, kbt_pN_um):
    """Two-sided PSD of a trapped object, 2DΓ²/((ω₀² − ω²)² + Γ²ω²) (eq 12), µm²·s/rad.

    ω₀² = k/m, Γ = γ/m, D = k_BT/γ; written as 2k_BTγ/((k − mω²)² + γ²ω²) so m = 0 is
    the overdamped Lorentzian. Normalised so ∫ PSD dω/2π over all ω is the variance k_BT/k.
    """
    w = jnp.asarray(omega_rad_per_s)
    return 2.0 * kbt_pN_um * gamma_pN_s_per_um / (
        (k_pN_per_um - mass_pN_s2_per_um * w**2) ** 2 + (gamma_pN_s_per_um * w) ** 2
    )


def lorentzian_psd_hz(f_hz, corner_hz, diffusion_um2_per_s):
    """One-sided overdamped PSD in Hz, D/(π²(f_c² + f²)), µm²/Hz (eq 12 with m = 0).

    f_c = k/(2πγ) is the corner frequency, D = k_BT/γ. ∫₀^∞ df gives k_BT/k.
    """
    return diffusion_um2_per_s / (jnp.pi**2 * (corner_hz**2 + jnp.asarray(f_hz) ** 2))


def _phi(x):
    """(1 − e^{−x})/x for complex x, equal to 1 at x = 0 and 0 at x = +∞."""
    small = jnp.abs(x) < 1e-6
    x_safe = jnp.where(small, 1.0, x)
    return jnp.where(small, 1.0 - x / 2.0 + x**2 / 6.0, -jnp.expm1(-x_safe) / x_safe)


def msd_trapped(t_s, k_pN_per_um, gamma_pN_s_per_um, mass_pN_s2_per_um, kbt_pN_um):
    """MSD of a trapped object with inertia (eq 3), µm².

    MSD(t) = (2k_BT/k)(1 − e^{−Γt/2}(cosh Ωt + (Γ/2Ω) sinh Ωt)), Ω² = Γ²/4 − ω₀² (SPEC
    fixes the paper's sign). Evaluated through the two relaxation rates
    λ∓ = (γ ∓ √(γ² − 4mk))/(2m) as e^{−λ₋t}(1 + λ₋t·φ((λ₊ − λ₋)t)), φ(x) = (1 − e^{−x})/x,
    in complex arithmetic: finite and exact when overdamped, critically damped (Ω = 0),
    underdamped (imaginary Ω) and at m = 0, where it is eq 13.
    """
    t = jnp.asarray(t_s, dtype=jnp.float64)
    m = jnp.asarray(mass_pN_s2_per_um, dtype=jnp.float64)
    k = jnp.asarray(k_pN_per_um, dtype=jnp.float64)
    g = jnp.asarray(gamma_pN_s_per_um, dtype=jnp.float64)
    c = lambda x: x.astype(jnp.complex128)
    root = jnp.sqrt(c(g**2 - 4.0 * m * k))
    slow = c(2.0 * k) / (c(g) + root)
    has_mass = m > 0
    gap_t = jnp.where(has_mass, root * c(t / jnp.where(has_mass, m, 1.0)), c(jnp.asarray(jnp.inf)))
    decay = jnp.exp(-slow * c(t)) * (1.0 + slow * c(t) * _phi(gap_t))
    return 2.0 * kbt_pN_um / k * (1.0 - jnp.real(decay))


def msd_overdamped(t_s, k_pN_per_um, gamma_pN_s_per_um, kbt_pN_um):
    """Overdamped MSD (2k_BT/k)(1 − e^{−kt/γ}) (eq 13; its "f_c" is f_T), µm²."""
    return -2.0 * kbt_pN_um / k_pN_per_um * jnp.expm1(-k_pN_per_um * jnp.asarray(t_s) / gamma_pN_s_per_um)


def msd_inf_passive(k_eff_pN_per_um, kbt_pN_um):
    """Thermal MSD plateau per axis, 2k_BT/k (limit of eqs 3 and 13), µm²."""
    return 2.0 * kbt_pN_um / k_eff_pN_per_um


def msd_inf_active(k_cilium_pN_per_um, k_T_pN_per_um, length_um, theta_bb_um4_per_pN, kbt_pN_um):
    """MSD plateau with an active basal body (eq 7), µm².

    MSD∞ = 2k_BT/k_eff + k_cil²·MSD_bb/(k_eff·γ) with γ = γ₀L and θ_bb = MSD_bb/γ₀:
    MSD∞ = 2k_BT/k_eff + k_cil²·θ_bb/(k_eff·L), k_eff = k_cil + k_T.
    """
    k_eff = k_cilium_pN_per_um + k_T_pN_per_um
    return 2.0 * kbt_pN_um / k_eff + k_cilium_pN_per_um**2 * theta_bb_um4_per_pN / (k_eff * length_um)
