"""Closed forms evaluated on the whole parameter tree `jaxcilia.params.Cilium`.

These compose the scalar formulas of `cantilever`, `shell`, `hydro` and `stochastic`; they are
what the solvers, the DPD builder and the inference models call.
"""

import jax.numpy as jnp

from .._typing import Floats
from ..params import Cilium
from . import cantilever, hydro, shell, stochastic


def EI_pN_um2(c: Cilium) -> Floats:
    """Bending modulus of the axoneme, n·p(L)·k_BT (eqs 5, 30), pN·µm²."""
    return shell.EI_axoneme_pN_um2(c.shell, c.geometry.length_um, c.kbt_pN_um)


def k_cilium(c: Cilium) -> Floats:
    """Tip stiffness of the cilium, shell-model EI with the rotary base J (eqs 1b, 6), pN/µm.

    J = ∞ (the default) is the clamped base of eq 6.
    """
    return cantilever.k_rotary(EI_pN_um2(c), c.geometry.length_um, c.basal_body.J_pN_um_per_rad)


def k_eff(c: Cilium) -> Floats:
    """k_eff = k_cil + k_T (eq 6), pN/µm."""
    return shell.k_eff(k_cilium(c), c.trap.k_T_pN_per_um)


def drag_per_length(c: Cilium) -> Floats:
    """γ₀, pN·s/µm²: the tree's value, or resistive-force theory when it is `None`."""
    if c.drag_per_length_pN_s_per_um2 is not None:
        return c.drag_per_length_pN_s_per_um2
    return hydro.rft_drag_per_length(c.fluid.viscosity_pN_s_per_um2, c.geometry.length_um, c.geometry.radius_um)


def drag(c: Cilium) -> Floats:
    """Total drag on the tip coordinate, γ = γ₀L (eq 7), pN·s/µm."""
    return drag_per_length(c) * c.geometry.length_um


def msd_bb_um2_s(c: Cilium) -> Floats:
    """Basal-body noise intensity MSD_bb = θ_bb·γ₀ (eq 7), µm²·s."""
    return c.basal_body.theta_bb_um4_per_pN * drag_per_length(c)


def msd_inf(c: Cilium) -> Floats:
    """Tip MSD plateau per axis with the active basal body (eq 7), µm²."""
    return stochastic.msd_inf_active(
        k_cilium(c), c.trap.k_T_pN_per_um, c.geometry.length_um, c.basal_body.theta_bb_um4_per_pN, c.kbt_pN_um
    )


def relaxation_time_s(c: Cilium) -> Floats:
    """Overdamped relaxation time τ = γ/k_eff (eq 13), s."""
    return drag(c) / k_eff(c)


def msd(c: Cilium, t_s: Floats, mass_pN_s2_per_um: Floats = 0.0) -> Floats:
    """Tip MSD(t) per axis (eq 3; eq 13 when the mass is 0), scaled to the eq 7 plateau, µm².

    With basal-body noise the Langevin eq 7 is still linear with white forcing, so the
    shape in t is that of eq 3 and only the plateau changes.
    """
    shape = stochastic.msd_trapped(t_s, k_eff(c), drag(c), mass_pN_s2_per_um, c.kbt_pN_um)
    return shape / stochastic.msd_inf_passive(k_eff(c), c.kbt_pN_um) * msd_inf(c)


def corner_frequency_hz(c: Cilium):
    """Tip corner frequency f_c = k_eff/(2πγ) = 1/(2πτ) with the tree's drag (eqs 12, 13;
    docs/science.md §4.1), Hz."""
    return k_eff(c) / (2.0 * jnp.pi * drag(c))


def oseen_lamb_drag_per_length(c: Cilium, frequency_hz):
    """γ₀ = η·Re·Ξ(Re) = 4πη(Δ − 0.87Δ³) at ω = 2πf (eqs 14, 15; docs/science.md §4.4), pN·s/µm².

    Eq 14's force per length on the axoneme is fηReΞ(Re)·Ỹ, a drag coefficient ηReΞ(Re) that
    depends (logarithmically) on frequency; a time-domain solver needs one constant, so it is
    evaluated at `frequency_hz` (Hz; e.g. the tip's `corner_frequency_hz`).
    """
    f = c.fluid
    re = hydro.reynolds_number(2.0 * jnp.pi * frequency_hz, c.geometry.radius_um, f.density_pN_s2_per_um4, f.viscosity_pN_s_per_um2)
    return f.viscosity_pN_s_per_um2 * re * hydro.oseen_lamb_xi(re)
