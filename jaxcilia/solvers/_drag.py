"""Drag per length γ₀ for the solvers: the tree's value (resistive-force theory by default) or the
Oseen–Lamb coefficient of eqs 14–15 at one frequency."""

import equinox as eqx
import jax.numpy as jnp

from .. import _x64  # noqa: F401
from ..models import cilium as cm
from ..models import hydro
from ..params import Cilium

DRAG_MODELS = ("rft", "oseen-lamb")


def oseen_lamb_drag_per_length(c: Cilium, frequency_hz):
    """γ₀ = η·Re·Ξ(Re) = 4πη(Δ − 0.87Δ³) at ω = 2πf (eqs 14, 15), pN·s/µm².

    Eq 14's force per length on the axoneme is fηReΞ(Re)·Ỹ, a drag coefficient ηReΞ(Re) that
    depends (logarithmically) on frequency; a time-domain solver needs one constant, so it is
    evaluated at `frequency_hz` (e.g. the tip's corner frequency k_eff/(2πγ)).
    """
    f = c.fluid
    re = hydro.reynolds_number(2.0 * jnp.pi * frequency_hz, c.geometry.radius_um, f.density_pN_s2_per_um4, f.viscosity_pN_s_per_um2)
    return f.viscosity_pN_s_per_um2 * re * hydro.oseen_lamb_xi(re)


def corner_frequency_hz(c: Cilium):
    """Tip corner frequency k_eff/(2πγ) with the tree's drag (eq 13), Hz."""
    return cm.k_eff(c) / (2.0 * jnp.pi * cm.drag(c))


def with_explicit_drag(c: Cilium, model: str = "rft", frequency_hz=None) -> Cilium:
    """`c` with γ₀ stored as a leaf, so it can be fitted or reported.

    Arguments:
        c: the tree; its `drag_per_length_pN_s_per_um2` (resistive-force theory when `None`)
            is kept for model "rft".
        model: "rft" or "oseen-lamb" (`oseen_lamb_drag_per_length`).
        frequency_hz: the Oseen–Lamb frequency, Hz; default `corner_frequency_hz(c)`.
    """
    if model not in DRAG_MODELS:
        raise ValueError(f"drag model must be one of {', '.join(DRAG_MODELS)}, got {model!r}")
    if model == "rft":
        value = cm.drag_per_length(c)
    else:
        value = oseen_lamb_drag_per_length(c, corner_frequency_hz(c) if frequency_hz is None else frequency_hz)
    return eqx.tree_at(lambda t: t.drag_per_length_pN_s_per_um2, c, value, is_leaf=lambda x: x is None)
