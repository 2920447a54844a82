"""Axonemal microtubules as orthotropic elastic shells (eqs 5, 6, 30, 31).

All functions take a `jaxcilia.params.ShellMaterial`; lengths in µm, k_BT in pN·µm.
"""

import jax.numpy as jnp

from .. import _x64  # noqa: F401
from .._typing import Floats
from ..params import ShellMaterial


def p_inf_um(shell: ShellMaterial, kbt_pN_um: Floats) -> Floats:
    """Long-filament persistence length p∞ = π² h R³ E_z (1 − µ_φ²) / (k_BT (1 − µ_z µ_φ)) (eq 31), µm."""
    mu_phi = shell.mu_phi
    return (
        jnp.pi**2 * shell.wall_thickness_um * shell.radius_um**3 * shell.E_z_pN_per_um2
        * (1.0 - mu_phi**2) / (kbt_pN_um * (1.0 - shell.mu_z * mu_phi))
    )


def persistence_length_um(shell: ShellMaterial, length_um: Floats, kbt_pN_um: Floats) -> Floats:
    """Length-dependent persistence length p(L) of one shell (eqs 5, 30), µm.

    p(L) = p∞ / [1 + (π²/α²)(E_z/G − 3µ_z/2) + π⁴E_z/(2α⁴E_φ)], α = L/R ≫ 1.
    """
    aspect = length_um / shell.radius_um
    shear = jnp.pi**2 / aspect**2 * (1.0 / shell.G_over_Ez - 1.5 * shell.mu_z)
    hoop = jnp.pi**4 / (2.0 * aspect**4 * shell.Ephi_over_Ez)
    return p_inf_um(shell, kbt_pN_um) / (1.0 + shear + hoop)


def EI_axoneme_pN_um2(shell: ShellMaterial, length_um: Floats, kbt_pN_um: Floats) -> Floats:
    """Bending modulus of the axoneme of n uncoupled shells, EI = n·p(L)·k_BT (WLC), pN·µm²."""
    return shell.n_shells * persistence_length_um(shell, length_um, kbt_pN_um) * kbt_pN_um


def k_cilium_shell(shell: ShellMaterial, length_um: Floats, kbt_pN_um: Floats) -> Floats:
    """Tip stiffness of the shell-model axoneme, k_cil = 3·n·p(L)·k_BT/L³ (eq 6), pN/µm."""
    return 3.0 * EI_axoneme_pN_um2(shell, length_um, kbt_pN_um) / length_um**3


def k_eff(k_cilium_pN_per_um: Floats, k_T_pN_per_um: Floats) -> Floats:
    """Effective stiffness at the trapped tip, k_eff = k_cil + k_T (eq 6), pN/µm."""
    return k_cilium_pN_per_um + k_T_pN_per_um
