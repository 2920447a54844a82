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

from .. import _defaults, _x64  # noqa: F401
from ..models import basal_drive, cantilever, cilium, shell, stochastic
from ..params import Cilium

LITERATURE_G_OVER_EZ = _defaults.G_OVER_EZ
"""Untreated G/E_z of the paper's ref 18, held fixed in the paper's reference-group fit."""


def _k_classical(base: Cilium, length_um, p: Mapping):
    return cantilever.k_classical(p["EI_pN_um2"], length_um)


def _EI_constant(base: Cilium, length_um, p: Mapping):
    return p["EI_pN_um2"] * jnp.ones_like(jnp.asarray(length_um, dtype=float))


def _EI_shell(base: Cilium, length_um, p: Mapping):
    material = eqx.tree_at(lambda s: s.G_over_Ez, base.shell, p["G_over_Ez"])
    return shell.EI_axoneme_pN_um2(material, length_um, base.kbt_pN_um)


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
        bending_modulus: (base, length µm, {name: value}) → the cilium's EI, pN·µm² (the
            constant EI of eqs 1a/1b; n·p(L)·k_BT of eqs 5, 6 for the shells).
        msd_inf_um2: (k_cil, k_T, length µm, {name: value}, k_BT) → MSD∞ µm², or None for eq 7.
    """

    name: str
    parameters: tuple[str, ...]
    k_cilium: Callable
    reference_fixed: Mapping[str, float]
    description: str
    bending_modulus: Callable = _EI_constant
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
            _EI_shell,
        ),
        Variant(
            "shell-bb",
            ("G_over_Ez", "theta_bb_um4_per_pN"),
            _k_shell,
            {"G_over_Ez": LITERATURE_G_OVER_EZ},
            "orthotropic shells plus an active basal body (eqs 5–7)",
            _EI_shell,
        ),
        Variant(
            "shell-drive",
            ("G_over_Ez", "msd_bb_um2"),
            _k_shell,
            {"G_over_Ez": LITERATURE_G_OVER_EZ},
            "orthotropic shells on a slowly moving basal body, imposed displacement (base excitation of eq 8)",
            _EI_shell,
            _msd_slow_drive,
        ),
    )
}
DEFAULT_VARIANT = "shell-bb"
MEANING: dict[str, str] = {
    "k_T_pN_per_um": "trap stiffness: higher means a stiffer optical trap (not a property of the cilium).",
    "G_over_Ez": ("shear-to-axial modulus ratio of the microtubule shells: higher G/E_z means the shells resist "
                  "shear better, so p(L) comes closer to p∞ and the cilium is stiffer, most of all when it is short "
                  "(eqs 5, 6)."),
    "theta_bb_um4_per_pN": ("basal-body noise intensity: higher θ_bb means stronger active forcing at the base, so the "
                            "tip fluctuates more (a larger MSD∞, eq 7); it is activity, not stiffness."),
    "EI_pN_um2": "bending modulus: higher EI means a stiffer cilium (k_cil = 3EI/L³, eq 1a).",
    "J_pN_um_per_rad": "rotary stiffness of the base: higher J means a stiffer anchoring (eq 1b).",
    "cilium_k_pN_per_um": "the cilium's own tip stiffness at the reference length: higher means stiffer.",
    "cilium_EI_pN_um2": "the cilium's bending modulus at the reference length: higher means stiffer.",
    "cilium_persistence_length_um": "persistence length L_p = EI/k_BT at the reference length: higher means stiffer.",
}
"""What a higher value of each per-group quantity means physically (for reports)."""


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


def k_cilium_from_msd(msd_inf_um2, length_um, k_T_pN_per_um, theta_bb_um4_per_pN, kbt_pN_um):
    """The cilium's tip stiffness that gives a measured plateau: eq 7 solved for k_cil, pN/µm.

    MSD∞·(k_cil + k_T)·L = 2k_BT·L + k_cil²·θ_bb is a quadratic in k_cil; its root that tends to
    the passive k_cil = 2k_BT/MSD∞ − k_T as θ_bb → 0 is 2c/(b + √(b² − 4θ_bb·c)) with b = MSD∞·L
    and c = L(2k_BT − MSD∞·k_T) (NaN where no stiffness gives the plateau). Negative where the
    plateau is above the free trap's 2k_BT/k_T: the measurement is within noise of the trap alone.
    """
    b = msd_inf_um2 * length_um
    c = length_um * (2.0 * kbt_pN_um - msd_inf_um2 * k_T_pN_per_um)
    return 2.0 * c / (b + jnp.sqrt(b**2 - 4.0 * theta_bb_um4_per_pN * c))
