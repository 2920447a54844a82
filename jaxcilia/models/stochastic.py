"""A trapped Brownian object: PSD and MSD (eqs 3, 7, 12, 13).

Stiffness k in pN/µm, drag γ in pN·s/µm, mass m in pN·s²/µm, k_BT in pN·µm, time in s,
angular frequency ω in rad/s. MSD and variances are per axis (1-D), µm².
"""

import jax.numpy as jnp

from .. import _x64  # noqa: F401
from .._typing import Floats
from .shell import k_eff as _k_eff


def psd_trapped(
    omega_rad_per_s: Floats, k_pN_per_um: Floats, gamma_pN_s_per_um: Floats, mass_pN_s2_per_um: Floats, kbt_pN_um: Floats
) -> Floats:
    """Two-sided PSD of a trapped object, 2DΓ²/((ω₀² − ω²)² + Γ²ω²) (eq 12), µm²·s/rad.

    ω₀² = k/m, Γ = γ/m, D = k_BT/γ; written as 2k_BTγ/((k − mω²)² + γ²ω²) so m = 0 is
    the overdamped Lorentzian. Normalised so ∫ PSD dω/2π over all ω is the variance k_BT/k.
    """
    w = jnp.asarray(omega_rad_per_s)
    return 2.0 * kbt_pN_um * gamma_pN_s_per_um / (
        (k_pN_per_um - mass_pN_s2_per_um * w**2) ** 2 + (gamma_pN_s_per_um * w) ** 2
    )


def lorentzian_psd_hz(f_hz: Floats, corner_hz: Floats, diffusion_um2_per_s: Floats) -> Floats:
    """One-sided overdamped PSD in Hz, D/(π²(f_c² + f²)), µm²/Hz (eq 12 with m = 0).

    f_c = k/(2πγ) is the corner frequency, D = k_BT/γ. ∫₀^∞ df gives k_BT/k.
    """
    return diffusion_um2_per_s / (jnp.pi**2 * (corner_hz**2 + jnp.asarray(f_hz) ** 2))


def _phi(x):
    """(1 − e^{−x})/x for complex x, equal to 1 at x = 0 and 0 at x = +∞."""
    small = jnp.abs(x) < 1e-6
    x_safe = jnp.where(small, 1.0, x)
    return jnp.where(small, 1.0 - x / 2.0 + x**2 / 6.0, -jnp.expm1(-x_safe) / x_safe)


def _cosh_sqrt_and_sinhc_sqrt(z):
    """cosh √z and sinh √z/√z as power series in z (|z| < 0.1: 7 terms, error < 1e-18)."""
    cosh, sinhc, term = 1.0, 1.0, 1.0
    for n in range(1, 7):
        term = term * z / ((2 * n - 1) * (2 * n))
        cosh = cosh + term
        sinhc = sinhc + term / (2 * n + 1)
    return cosh, sinhc


def msd_trapped(
    t_s: Floats, k_pN_per_um: Floats, gamma_pN_s_per_um: Floats, mass_pN_s2_per_um: Floats, kbt_pN_um: Floats
) -> Floats:
    """MSD of a trapped object with inertia (eq 3), µm².

    MSD(t) = (2k_BT/k)(1 − e^{−Γt/2}(cosh Ωt + (Γ/2Ω) sinh Ωt)), Ω² = Γ²/4 − ω₀² (docs/science.md
    §4.1 fixes the paper's sign). Evaluated through the two relaxation rates
    λ∓ = (γ ∓ √(γ² − 4mk))/(2m) as e^{−λ₋t}(1 + λ₋t·φ((λ₊ − λ₋)t)), φ(x) = (1 − e^{−x})/x,
    in complex arithmetic, and for |Ωt|² < 0.1 by the power series of cosh Ωt and
    sinh(Ωt)/Ωt in (Ωt)²: finite and exact, values and gradients, when overdamped,
    critically damped (Ω = 0), underdamped (imaginary Ω) and at m = 0, where it is eq 13
    (with the one-sided derivative in m).
    """
    t = jnp.asarray(t_s, dtype=jnp.float64)
    m = jnp.asarray(mass_pN_s2_per_um, dtype=jnp.float64)
    k = jnp.asarray(k_pN_per_um, dtype=jnp.float64)
    g = jnp.asarray(gamma_pN_s_per_um, dtype=jnp.float64)
    has_mass = m > 0
    m_safe = jnp.where(has_mass, m, 1.0)
    disc = g**2 - 4.0 * m * k
    omega_t_sq = disc * (t / (2.0 * m_safe)) ** 2
    series = has_mass & (jnp.abs(omega_t_sq) < 0.1)

    c = lambda x: x.astype(jnp.complex128)
    root = jnp.sqrt(c(jnp.where(series, g**2, disc)))
    slow = c(2.0 * k) / (c(g) + root)
    t_phi = jnp.where(has_mass, c(t) * _phi(root * c(t / m_safe)), c(jnp.where(t > 0, m, 0.0)) / root)
    by_rates = jnp.real(jnp.exp(-slow * c(t)) * (1.0 + slow * t_phi))

    cosh, sinhc = _cosh_sqrt_and_sinhc_sqrt(jnp.where(series, omega_t_sq, 0.0))
    half_gamma_t = jnp.where(series, g * t / (2.0 * m_safe), 0.0)
    by_series = jnp.exp(-half_gamma_t) * (cosh + half_gamma_t * sinhc)

    decay = jnp.where(series, by_series, by_rates)
    return 2.0 * kbt_pN_um / k * (1.0 - decay)


def msd_overdamped(t_s: Floats, k_pN_per_um: Floats, gamma_pN_s_per_um: Floats, kbt_pN_um: Floats) -> Floats:
    """Overdamped MSD (2k_BT/k)(1 − e^{−kt/γ}) (eq 13; its "f_c" is f_T), µm²."""
    return -2.0 * kbt_pN_um / k_pN_per_um * jnp.expm1(-k_pN_per_um * jnp.asarray(t_s) / gamma_pN_s_per_um)


def msd_inf_passive(k_eff_pN_per_um: Floats, kbt_pN_um: Floats) -> Floats:
    """Thermal MSD plateau per axis, 2k_BT/k (limit of eqs 3 and 13), µm²."""
    return 2.0 * kbt_pN_um / k_eff_pN_per_um


def msd_inf_active(
    k_cilium_pN_per_um: Floats, k_T_pN_per_um: Floats, length_um: Floats, theta_bb_um4_per_pN: Floats, kbt_pN_um: Floats
) -> Floats:
    """MSD plateau with an active basal body (eq 7), µm².

    MSD∞ = 2k_BT/k_eff + k_cil²·MSD_bb/(k_eff·γ) with γ = γ₀L and θ_bb = MSD_bb/γ₀:
    MSD∞ = 2k_BT/k_eff + k_cil²·θ_bb/(k_eff·L), k_eff = k_cil + k_T.
    """
    k_eff = _k_eff(k_cilium_pN_per_um, k_T_pN_per_um)
    return 2.0 * kbt_pN_um / k_eff + k_cilium_pN_per_um**2 * theta_bb_um4_per_pN / (k_eff * length_um)
