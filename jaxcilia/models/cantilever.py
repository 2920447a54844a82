"""Static cantilever mechanics: tip stiffness and shape (eqs 1a, 1b, 4a, 4b; SI eq 11).

Units: EI in pN·µm², lengths in µm, forces in pN, rotary stiffness J in pN·µm/rad,
stiffness k in pN/µm, k_BT in pN·µm, MSD in µm².
"""

from collections.abc import Callable

import jax.numpy as jnp
import numpy as np

from .. import _x64  # noqa: F401
from .._typing import Floats, Scalar


def k_classical(EI_pN_um2: Floats, length_um: Floats) -> Floats:
    """Tip stiffness of a clamped homogeneous cantilever, k = 3EI/L³ (eq 1a), pN/µm."""
    return 3.0 * EI_pN_um2 / length_um**3


def k_rotary(EI_pN_um2: Floats, length_um: Floats, J_pN_um_per_rad: Floats) -> Floats:
    """Tip stiffness with a linear rotary spring J at the base (eq 1b), pN/µm.

    1/k = L³/(3EI) + L²/J: the series combination of 3EI/L³ and J/L². J = ∞ gives (1a).
    J is a torque stiffness here; the paper's J is the coefficient of a force law whose
    torque is L·F(θ) (its eq 10), so J_paper = J/L and its printed
    3EI·J_paper/(3EI·L + J_paper·L³) is this same k.
    """
    compliance = length_um**3 / (3.0 * EI_pN_um2) + length_um**2 / J_pN_um_per_rad
    return 1.0 / compliance


def base_angle_rad(force_pN: Floats, length_um: Floats, J_pN_um_per_rad: Floats, alpha_pN_um_per_rad2: Floats = 0.0) -> Floats:
    """Base rotation θ of a nonlinear rotary spring Jθ + αθ² = F·L (SI eqs 10, 11), rad.

    The root θ = 2FL / (J + √(J² + 4αFL)) is the paper's (√(J² + 4F_Tα) − J)/(2α) written
    so that α → 0 (θ → FL/J) and J → ∞ (θ → 0) are exact. The lever L appears because J and
    α are torque coefficients here: the paper's are J/L and α/L (see `k_rotary`).
    """
    torque = force_pN * length_um
    root = jnp.sqrt(J_pN_um_per_rad**2 + 4.0 * alpha_pN_um_per_rad2 * torque)
    return 2.0 * torque / (J_pN_um_per_rad + root)


def deflection(
    s_um: Floats, force_pN: Floats, EI_pN_um2: Floats, length_um: Floats, J_pN_um_per_rad: Floats = jnp.inf,
    alpha_pN_um_per_rad2: Floats = 0.0,
) -> Floats:
    """Static shape Y(s) under a tip load F, µm (eq 1a; SI eq 11 with a rotary base).

    Y(s) = F s²(3L − s)/(6EI) + θ s, with θ from `base_angle_rad` (0 when clamped).
    """
    theta = base_angle_rad(force_pN, length_um, J_pN_um_per_rad, alpha_pN_um_per_rad2)
    return force_pN * s_um**2 * (3.0 * length_um - s_um) / (6.0 * EI_pN_um2) + theta * s_um


def tip_deflection(
    force_pN: Floats, EI_pN_um2: Floats, length_um: Floats, J_pN_um_per_rad: Floats = jnp.inf, alpha_pN_um_per_rad2: Floats = 0.0
) -> Floats:
    """Tip displacement Y(L) under a tip load F (SI eq 11), µm."""
    return deflection(length_um, force_pN, EI_pN_um2, length_um, J_pN_um_per_rad, alpha_pN_um_per_rad2)


def EI_eff_classical(msd_inf_um2: Floats, length_um: Floats, kbt_pN_um: Floats) -> Floats:
    """Effective bending modulus from a plateau, EI_eff = (2k_BT/MSD∞)·L³/3 (eq 4a), pN·µm²."""
    return 2.0 * kbt_pN_um / msd_inf_um2 * length_um**3 / 3.0


def EI_eff_rotary(msd_inf_um2: Floats, length_um: Floats, kbt_pN_um: Floats, J_pN_um_per_rad: Floats) -> Floats:
    """Effective bending modulus with a rotary base J, the exact inverse of (1b) (eq 4b), pN·µm².

    EI_eff = (L³/3) / (MSD∞/(2k_BT) − L²/J) = 2k_BT·J·L³ / (3(MSD∞·J − 2k_BT·L²)); J = ∞
    gives (4a). With the paper's J_paper = J/L (see `k_rotary`) this is its printed
    2k_BT·J_paper·L³ / (3(MSD∞·J_paper − 2k_BT·L)). Non-positive when MSD∞ ≤ 2k_BT·L²/J
    (the base alone is softer than measured).
    """
    return length_um**3 / (3.0 * (msd_inf_um2 / (2.0 * kbt_pN_um) - length_um**2 / J_pN_um_per_rad))


_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(64)


def k_variable_EI(EI_of_s: Callable[[Floats], Floats], length_um: Scalar) -> Scalar:
    """Tip stiffness of a clamped cantilever with bending modulus EI(s), pN/µm.

    From (EI(s) Y″)″ = w(s) with a tip load, M(s) = F(L − s), so
    k = 1 / ∫₀ᴸ (L − s)²/EI(s) ds (docs/science.md §3.1, replacing the paper's garbled SI expression);
    64-point Gauss–Legendre quadrature (exact for polynomial 1/EI up to degree 125).

    Arguments:
        EI_of_s: callable s_um → EI in pN·µm² (vectorised over s).
        length_um: L, µm.
    """
    s = 0.5 * length_um * (jnp.asarray(_GL_NODES) + 1.0)
    w = 0.5 * length_um * jnp.asarray(_GL_WEIGHTS)
    return 1.0 / jnp.sum(w * (length_um - s) ** 2 / EI_of_s(s))
