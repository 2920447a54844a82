"""The solvers' choice of drag per length γ₀ (`--drag-model`): the tree's value (resistive-force
theory by default) or the Oseen–Lamb coefficient of eqs 14–15 at one frequency (docs/science.md
§4.4). The closed forms live in `models.cilium`."""

import equinox as eqx

from .. import _x64  # noqa: F401
from ..models import cilium as cm
from ..params import Cilium

DRAG_MODELS = ("rft", "oseen-lamb")


def with_explicit_drag(c: Cilium, model: str = "rft", frequency_hz=None) -> Cilium:
    """`c` with γ₀ stored as a leaf, so it can be fitted or reported.

    Arguments:
        c: the tree; its `drag_per_length_pN_s_per_um2` (resistive-force theory when `None`)
            is kept for model "rft".
        model: "rft" or "oseen-lamb" (`models.cilium.oseen_lamb_drag_per_length`).
        frequency_hz: the Oseen–Lamb frequency, Hz; default `models.cilium.corner_frequency_hz(c)`.
    """
    if model not in DRAG_MODELS:
        raise ValueError(f"drag model must be one of {', '.join(DRAG_MODELS)}, got {model!r}")
    if model == "rft":
        value = cm.drag_per_length(c)
    else:
        value = cm.oseen_lamb_drag_per_length(c, cm.corner_frequency_hz(c) if frequency_hz is None else frequency_hz)
    return eqx.tree_at(lambda t: t.drag_per_length_pN_s_per_um2, c, value, is_leaf=lambda x: x is None)
