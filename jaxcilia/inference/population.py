"""Population forward model: MSD∞ as a function of cilium length for five model variants.

Each variant is a tip stiffness k_cil(L) built from the closed forms in `jaxcilia.models`
(eqs 1a, 1b, 5, 6, 30, 31) combined with the trap by eq 7 (`stochastic.msd_inf_active`,
with θ_bb = 0 for the passive variants). Nothing here re-derives a formula.

| variant | k_cil(L) | per-group parameters |
|---|---|---|
| `classical` | 3EI/L³, constant EI (eq 1a) | `EI_pN_um2` |
| `generalized` | rotary base J in series (eq 1b) | `EI_pN_um2`, `J_pN_um_per_rad` |
| `shell` | 3·n·p(L)·k_BT/L³, orthotropic shells (eqs 5, 6) | `G_over_Ez` |
| `shell-bb` | shell + active basal body (eqs 5–7), the default | `G_over_Ez`, `theta_bb_um4_per_pN` |
| `shell-drive` | shell + a slowly moving clamp (`models.basal_drive.msd_inf_slow_drive`) | `G_over_Ez`, `msd_bb_um2` |

k_T (`k_T_pN_per_um`) is shared by all groups (one optical trap). The shell settings that the
paper leaves open — E_z, µ_z, E_φ/E_z, the number of shells n — come from the
`jaxcilia.params.ShellMaterial` of the base `Cilium` and are documented there.
"""

import dataclasses
from collections.abc import Callable, Mapping

import equinox as eqx
import jax.numpy as jnp

from .. import _x64  # noqa: F401
from ..models import basal_drive, cantilever, cilium, stochastic
from ..params import Cilium

LITERATURE_G_OVER_EZ = 4.28e-6
"""Untreated G/E_z of the paper's ref 18, held fixed in the paper's reference-group fit."""


def _k_classical(base: Cilium, length_um, p: Mapping):
    return cantilever.k_classical(p["EI_pN_um2"], length_um)


def _k_generalized(base: Cilium, length_um, p: Mapping):
    return cantilever.k_rotary(p["EI_pN_um2"], length_um, p["J_pN_um_per_rad"])


def _k_shell(base: Cilium, length_um, p: Mapping):
    tree = eqx.tree_at(
        lambda c: (c.geometry.length_um, c.shell.G_over_Ez), base, (length_um, p["G_over_Ez"])
    )
    return cilium.k_cilium(tree)


def _msd_slow_drive(k_cil, k_T_pN_per_um, length_um, p: Mapping, kbt_pN_um):
    return basal_drive.msd_inf_slow_drive(k_cil, k_T_pN_per_um, p["msd_bb_um2"], kbt_pN_um)


@dataclasses.dataclass(frozen=True)
class Variant:
    """One structural + stochastic model of MSD∞(L).

    Fields:
        name: the CLI name (`--model`).
        parameters: names of the per-group free parameters (units in the names).
        k_cilium: (base `Cilium`, length µm, {name: value}) → tip stiffness, pN/µm.
        reference_fixed: per-group parameters the paper holds fixed in the reference-group
            least-squares fit (G/E_z at the literature value for the shell variants).
        description: one line for reports.
        msd_inf_um2: (k_cil, k_T, length µm, {name: value}, k_BT) → MSD∞ µm², or None for eq 7.
    """

    name: str
    parameters: tuple[str, ...]
    k_cilium: Callable
    reference_fixed: Mapping[str, float]
    description: str
    msd_inf_um2: Callable | None = None

    @property
    def active(self) -> bool:
        """Whether the variant has the active basal-body term of eq 7."""
        return "theta_bb_um4_per_pN" in self.parameters


VARIANTS: dict[str, Variant] = {
    v.name: v
    for v in (
        Variant("classical", ("EI_pN_um2",), _k_classical, {}, "homogeneous clamped cantilever, constant EI (eq 1a)"),
        Variant(
            "generalized",
            ("EI_pN_um2", "J_pN_um_per_rad"),
            _k_generalized,
            {},
            "homogeneous cantilever on a linear rotary spring J (eq 1b)",
        ),
        Variant(
            "shell",
            ("G_over_Ez",),
            _k_shell,
            {"G_over_Ez": LITERATURE_G_OVER_EZ},
            "axoneme of n orthotropic shells, length-dependent p(L), passive (eqs 5, 6)",
        ),
        Variant(
            "shell-bb",
            ("G_over_Ez", "theta_bb_um4_per_pN"),
            _k_shell,
            {"G_over_Ez": LITERATURE_G_OVER_EZ},
            "orthotropic shells plus an active basal body (eqs 5–7)",
        ),
        Variant(
            "shell-drive",
            ("G_over_Ez", "msd_bb_um2"),
            _k_shell,
            {"G_over_Ez": LITERATURE_G_OVER_EZ},
            "orthotropic shells on a slowly moving basal body, imposed displacement (base excitation of eq 8)",
            _msd_slow_drive,
        ),
    )
}
DEFAULT_VARIANT = "shell-bb"


def get_variant(name: str) -> Variant:
    """The `Variant` called `name`; `ValueError` listing the choices otherwise."""
    try:
        return VARIANTS[name]
    except KeyError:
        raise ValueError(f"unknown model {name!r}; choose one of {', '.join(VARIANTS)}") from None


def msd_inf(variant: Variant, base: Cilium, length_um, k_T_pN_per_um, params: Mapping):
    """Tip MSD plateau per axis, µm², for cilia of length `length_um` (eq 7 on eqs 1a/1b/5/6).

    Arguments:
        variant: the `Variant`.
        base: parameter tree supplying k_BT and the fixed shell settings.
        length_um: lengths L, µm (any shape).
        k_T_pN_per_um: trap stiffness, broadcastable against `length_um`.
        params: {name: value} for `variant.parameters`, each broadcastable against `length_um`.

    Returns:
        MSD∞ = 2k_BT/k_eff + k_cil²·θ_bb/(k_eff·L) (θ_bb = 0 for passive variants).
    """
    k_cil = variant.k_cilium(base, length_um, params)
    if variant.msd_inf_um2 is not None:
        return variant.msd_inf_um2(k_cil, k_T_pN_per_um, length_um, params, base.kbt_pN_um)
    theta = params["theta_bb_um4_per_pN"] if variant.active else jnp.zeros_like(k_cil)
    return stochastic.msd_inf_active(k_cil, k_T_pN_per_um, length_um, theta, base.kbt_pN_um)
