"""Tip response to an imposed basal-body displacement (base excitation of the trapped beam).

The basal body moves the clamp laterally by u(t), an Ornstein–Uhlenbeck process with
per-axis variance ⟨u²⟩ and correlation time τ_bb: ⟨u(t)u(t')⟩ = ⟨u²⟩e^{−|t−t'|/τ_bb},
spectrum S_u(ω) = 2⟨u²⟩τ_bb/(1 + ω²τ_bb²). The body's own per-axis MSD plateau is
msd_bb = 2⟨u²⟩ (µm²), and at τ_bb → 0 with msd_bb·τ_bb fixed u is white with eq 7's
intensity MSD_bb = msd_bb·τ_bb (µm²·s).

The continuum beam of eq 8 (ζ ∂Y/∂t = −EI ∂⁴Y/∂s⁴, Y(0) = u, Y′(0) = 0, Y″(L) = 0,
EI Y‴(L) = k_T Y(L)) answers u = e^{iωt} with a tip motion H(ω)e^{iωt}, the
transmissibility (`transmissibility`): H(0) = k_cil/k_eff (quasi-static rigid translation,
the trap holding back its share), |H| → 0 as e^{−(ωζ/EI)^{1/4}L sin(π/8)} at high ω. The
active part of the tip variance (lab = trap frame, per axis) is

    Var_bb = ∫ |H(ω)|² S_u(ω) dω/2π   (`active_variance_beam`; MSD∞ adds 2 Var_bb).

Its limits: τ_bb → ∞: ⟨u²⟩(k_cil/k_eff)² (`active_variance_quasi_static`); τ_bb → 0 at fixed
MSD_bb: MSD_bb∫|H|²dω/2π, which is not eq 7's k_cil²MSD_bb/(2k_eff γ₀L): eq 7 is the same
calculation for a single mode, H = k_cil/(k_eff + iωγ₀L) (`active_variance_lumped`), while the
beam passes base motion to ω ≈ 10³·EI/(ζL⁴).

A sharp cut-off instead (white S_u = MSD_bb up to ω_c, `active_variance_beam_cutoff`, and
`active_variance_lumped_cutoff` for eq 7's single mode) is the other spectrum of issue 21.

Units: EI pN·µm², ζ pN·s/µm², L µm, k pN/µm, u µm, τ s, ω rad/s.
"""

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Complex

from .. import _x64  # noqa: F401
from .._typing import Floats
from .shell import k_eff as _k_eff

_SERIES_BELOW = 1.0
"""Ω = ωζL⁴/EI below which the Krylov functions are summed as power series (exact there)."""
_SERIES_TERMS = 12


def _krylov(p):
    """Krylov functions at x = 1 for y'''' = p·y: (S, T, U, V), S⁽ᵏ⁾(0) = δ_k0, T' = S etc.

    S = Σ p^k/(4k)!, T = Σ p^k/(4k+1)!, U = Σ p^k/(4k+2)!, V = Σ p^k/(4k+3)!; derivatives
    S' = pV, T' = S, U' = T, V' = U.
    """
    out = []
    for shift in range(4):
        term = jnp.ones_like(p) / float(np.prod(np.arange(1, shift + 1)))
        total = term
        for k in range(1, _SERIES_TERMS):
            term = term * p / float(np.prod(np.arange(4 * k - 3 + shift, 4 * k + shift + 1)))
            total = total + term
        out.append(total)
    return out


def _h_series(big_omega, kappa):
    """H for small Ω: y = S + C·U + D·V (y(0) = 1, y'(0) = 0); y''(1) = 0, y'''(1) = κy(1)."""
    p = -1j * big_omega
    s, t, u, v = _krylov(p)
    # y'' = pU + C·S + D·T = 0;  y''' − κy = pT + C·pV + D·S − κ(S + C·U + D·V) = 0
    a11, a12, b1 = s, t, -p * u
    a21, a22, b2 = p * v - kappa * u, s - kappa * v, -(p * t - kappa * s)
    det = a11 * a22 - a12 * a21
    c = (b1 * a22 - a12 * b2) / det
    d = (a11 * b2 - a21 * b1) / det
    return s + c * u + d * v


def _h_waves(big_omega, kappa):
    """H by the four waves e^{q_j x}, q_j⁴ = −iΩ, each scaled to be ≤ 1 on [0, 1] (any Ω ≥ 1)."""
    angles = (-np.pi / 8 + np.arange(4) * np.pi / 2).reshape((1,) * big_omega.ndim + (4,))
    q = big_omega[..., None] ** 0.25 * jnp.exp(1j * angles)  # (..., 4)
    grows = np.cos(angles) > 0
    at0 = jnp.where(grows, jnp.exp(-q), 1.0)  # e^{q(0 − 1)} or e^{0}
    at1 = jnp.where(grows, 1.0, jnp.exp(q))
    rows = jnp.stack([at0, q * at0, q**2 * at1, (q**3 - kappa[..., None]) * at1], axis=-2)
    rhs = jnp.zeros(rows.shape[:-1], rows.dtype).at[..., 0].set(1.0)
    amp = jnp.linalg.solve(rows, rhs[..., None])[..., 0]
    return jnp.sum(amp * at1, axis=-1)


def transmissibility(
    omega_rad_per_s: Floats, EI_pN_um2: Floats, zeta_pN_s_per_um2: Floats, length_um: Floats, k_T_pN_per_um: Floats
) -> Complex[Array, "*batch"]:
    """H(ω): tip displacement per unit base displacement at angular frequency ω (complex).

    Exact for the continuum clamped beam with a trap spring at the tip (module docstring):
    power series of the Krylov functions for Ω = ωζL⁴/EI < 1, decaying-wave basis above.
    """
    big = jnp.asarray(omega_rad_per_s) * zeta_pN_s_per_um2 * length_um**4 / EI_pN_um2
    kappa = jnp.broadcast_to(k_T_pN_per_um * length_um**3 / EI_pN_um2, big.shape).astype(jnp.complex128)
    small = big < _SERIES_BELOW
    series = _h_series(jnp.where(small, big, 0.5).astype(jnp.complex128), kappa)
    waves = _h_waves(jnp.where(small, 2.0, big).astype(jnp.complex128), kappa)
    return jnp.where(small, series, waves)


def _broadcast(*arrays):
    arrays = [jnp.asarray(a, jnp.float64) for a in arrays]
    shape = jnp.broadcast_shapes(*(a.shape for a in arrays))
    return [jnp.broadcast_to(a, shape) for a in arrays]


_PANELS, _NODES = 96, 16
_X_NODES, _X_WEIGHTS = np.polynomial.legendre.leggauss(_NODES)
_LOG_OMEGA_MAX = np.log(1e10)
"""Upper end of the Ω = ωζL⁴/EI integral: |H|² < e^{−240} beyond it."""


def _h2_in_log_omega(log_lo, log_hi, EI, zeta, length, k_T):
    """Composite Gauss–Legendre nodes x = log Ω on [log_lo, log_hi]: (Ω, weights·Ω, |H(Ω)|²)."""
    edges = log_lo[..., None] + (log_hi - log_lo)[..., None] * jnp.linspace(0.0, 1.0, _PANELS + 1).reshape((1,) * log_lo.ndim + (-1,))
    half = 0.5 * (edges[..., 1:] - edges[..., :-1])
    mid = 0.5 * (edges[..., 1:] + edges[..., :-1])
    x = (mid[..., None] + half[..., None] * _X_NODES.reshape((1,) * mid.ndim + (-1,))).reshape(*mid.shape[:-1], -1)
    w = (half[..., None] * _X_WEIGHTS.reshape((1,) * half.ndim + (-1,))).reshape(x.shape)
    big = jnp.exp(x)
    scale = (zeta * length**4 / EI)[..., None]
    h = transmissibility(big / scale, EI[..., None], zeta[..., None], length[..., None], k_T[..., None])
    return big, w * big, jnp.abs(h) ** 2


def _static_share_sq(EI, length, k_T):
    k_cil = 3.0 * EI / length**3
    return (k_cil / _k_eff(k_cil, k_T)) ** 2


def active_variance_beam(
    var_u_um2: Floats, tau_bb_s: Floats, EI_pN_um2: Floats, zeta_pN_s_per_um2: Floats, length_um: Floats, k_T_pN_per_um: Floats
) -> Floats:
    """Var_bb = ∫|H|²S_u dω/2π for the OU base drive (module docstring), µm² per axis.

    In Ω = ωζL⁴/EI, b = ζL⁴/(EI τ_bb): Var_bb = ⟨u²⟩(2/π)∫₀^∞|H(Ω)|² b/(b² + Ω²) dΩ,
    by composite Gauss–Legendre in log Ω from Ω_lo = min(10⁻⁶, 10⁻⁴b) to 10¹⁰, plus
    ⟨u²⟩(k_cil/k_eff)²(2/π)arctan(Ω_lo/b) below Ω_lo (|H|² = H(0)² + O(Ω) there).
    Differentiable in every argument; broadcasts.
    """
    var_u, tau, EI, zeta, length, k_T = _broadcast(var_u_um2, tau_bb_s, EI_pN_um2, zeta_pN_s_per_um2, length_um,
                                                   k_T_pN_per_um)
    b = zeta * length**4 / (EI * tau)
    log_lo = jnp.minimum(np.log(1e-6), jnp.log(b) + np.log(1e-4))
    big, w, h2 = _h2_in_log_omega(log_lo, jnp.full_like(log_lo, _LOG_OMEGA_MAX), EI, zeta, length, k_T)
    inside = jnp.sum(w * h2 * b[..., None] / (b[..., None] ** 2 + big**2), axis=-1)
    below = _static_share_sq(EI, length, k_T) * jnp.arctan(jnp.exp(log_lo) / b)
    return var_u * (2.0 / jnp.pi) * (inside + below)


def active_variance_beam_cutoff(
    msd_bb_um2_s: Floats, omega_c_rad_per_s: Floats, EI_pN_um2: Floats, zeta_pN_s_per_um2: Floats, length_um: Floats,
    k_T_pN_per_um: Floats,
) -> Floats:
    """Var_bb for white base motion of intensity MSD_bb (µm²·s) cut off sharply at ω_c, µm² per axis.

    S_u = MSD_bb for |ω| < ω_c, 0 above: Var_bb = (MSD_bb/π)∫₀^{ω_c}|H|²dω, in Ω as in
    `active_variance_beam` (Gauss–Legendre in log Ω from min(10⁻⁶, 10⁻⁴Ω_c) to Ω_c, and
    (k_cil/k_eff)²Ω_lo below). ω_c → ∞ is the white limit of the OU drive.
    """
    msd_bb, omega_c, EI, zeta, length, k_T = _broadcast(msd_bb_um2_s, omega_c_rad_per_s, EI_pN_um2, zeta_pN_s_per_um2,
                                                        length_um, k_T_pN_per_um)
    scale = zeta * length**4 / EI
    log_hi = jnp.minimum(jnp.log(omega_c * scale), _LOG_OMEGA_MAX)
    log_lo = jnp.minimum(np.log(1e-6), log_hi + np.log(1e-4))
    _, w, h2 = _h2_in_log_omega(log_lo, log_hi, EI, zeta, length, k_T)
    inside = jnp.sum(w * h2, axis=-1) + _static_share_sq(EI, length, k_T) * jnp.exp(log_lo)
    return msd_bb / (jnp.pi * scale) * inside


def active_variance_lumped_cutoff(
    msd_bb_um2_s: Floats, omega_c_rad_per_s: Floats, k_cilium_pN_per_um: Floats, k_T_pN_per_um: Floats, drag_pN_s_per_um: Floats
) -> Floats:
    """Eq 7's single mode under the same cut-off white drive: k_cil²MSD_bb·arctan(γω_c/k_eff)/(πk_eff γ), µm².

    ω_c → ∞ is eq 7's k_cil²MSD_bb/(2k_eff γ), γ = γ₀L.
    """
    k = _k_eff(k_cilium_pN_per_um, k_T_pN_per_um)
    return (k_cilium_pN_per_um**2 * msd_bb_um2_s * jnp.arctan(drag_pN_s_per_um * omega_c_rad_per_s / k)
            / (jnp.pi * k * drag_pN_s_per_um))


def active_variance_quasi_static(var_u_um2: Floats, k_cilium_pN_per_um: Floats, k_T_pN_per_um: Floats) -> Floats:
    """τ_bb → ∞ limit: the clamp's slow translation reaches the tip as ⟨u²⟩(k_cil/k_eff)², µm²."""
    return var_u_um2 * (k_cilium_pN_per_um / _k_eff(k_cilium_pN_per_um, k_T_pN_per_um)) ** 2


def active_variance_lumped(
    var_u_um2: Floats, tau_bb_s: Floats, k_cilium_pN_per_um: Floats, k_T_pN_per_um: Floats, drag_pN_s_per_um: Floats
) -> Floats:
    """Eq 7's one-mode picture driven by OU u: ⟨u²⟩(k_cil/k_eff)²·κτ_bb/(1 + κτ_bb), κ = k_eff/γ, µm².

    γ = γ₀L. At τ_bb → 0 with MSD_bb = 2⟨u²⟩τ_bb fixed this is eq 7's k_cil²MSD_bb/(2k_eff γ).
    """
    k = _k_eff(k_cilium_pN_per_um, k_T_pN_per_um)
    kt = k / drag_pN_s_per_um * tau_bb_s
    return active_variance_quasi_static(var_u_um2, k_cilium_pN_per_um, k_T_pN_per_um) * kt / (1.0 + kt)


def msd_inf_driven(
    k_cilium_pN_per_um: Floats, k_T_pN_per_um: Floats, length_um: Floats, zeta_pN_s_per_um2: Floats, msd_bb_um2: Floats, tau_bb_s: Floats,
    kbt_pN_um: Floats,
) -> Floats:
    """Tip MSD plateau per axis with an OU-driven clamp on the continuum beam, µm².

    MSD∞ = 2k_BT/k_eff + 2·Var_bb with ⟨u²⟩ = msd_bb/2 (msd_bb: the basal body's own per-axis
    MSD plateau, µm²) and EI = k_cil·L³/3 (the clamped beam of the same tip stiffness).
    """
    EI = k_cilium_pN_per_um * length_um**3 / 3.0
    var = active_variance_beam(0.5 * msd_bb_um2, tau_bb_s, EI, zeta_pN_s_per_um2, length_um, k_T_pN_per_um)
    return 2.0 * kbt_pN_um / _k_eff(k_cilium_pN_per_um, k_T_pN_per_um) + 2.0 * var


def msd_inf_slow_drive(k_cilium_pN_per_um: Floats, k_T_pN_per_um: Floats, msd_bb_um2: Floats, kbt_pN_um: Floats) -> Floats:
    """Tip MSD plateau per axis for a slow (τ_bb ≫ γ₀L/k_eff and ≫ the beam's slowest time) basal drive, µm².

    MSD∞ = 2k_BT/k_eff + msd_bb·(k_cil/k_eff)², msd_bb = 2⟨u²⟩ the body's own per-axis MSD
    plateau, µm²: the τ_bb → ∞ limit of `msd_inf_driven` (no drag, no τ_bb).
    """
    k_eff = _k_eff(k_cilium_pN_per_um, k_T_pN_per_um)
    return 2.0 * kbt_pN_um / k_eff + 2.0 * active_variance_quasi_static(0.5 * msd_bb_um2, k_cilium_pN_per_um, k_T_pN_per_um)
