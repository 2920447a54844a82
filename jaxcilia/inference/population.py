"""Population forward model: MSD∞ of a cohort as a function of cilium length, per model variant.

The variants are objects (`variants`: `Classical`, `Generalized`, `Shell`, `ShellBB` — the
default — and `ShellDrive`); this module finds one by name and evaluates its plateau. k_T
(`k_T_pN_per_um`) is shared by all groups (one optical trap). The shell settings the paper leaves
open — E_z, µ_z, E_φ/E_z, the number of shells n — come from the `jaxcilia.params.ShellMaterial`
of the base `Cilium` and are documented there.
"""

from collections.abc import Mapping

from ..params import Cilium
from .variants import DEFAULT_VARIANT, LITERATURE_G_OVER_EZ, VARIANTS, AbstractVariant

Variant = AbstractVariant
__all__ = ["DEFAULT_VARIANT", "LITERATURE_G_OVER_EZ", "VARIANTS", "Variant", "get_variant", "msd_inf"]


def get_variant(variant: str | AbstractVariant) -> AbstractVariant:
    """The variant called `variant` (`VARIANTS`), or `variant` itself when it is one already;
    `ValueError` listing the choices otherwise."""
    if isinstance(variant, AbstractVariant):
        return variant
    try:
        return VARIANTS[variant]
    except (KeyError, TypeError):
        raise ValueError(f"unknown model {variant!r}; choose one of {', '.join(VARIANTS)}") from None


def msd_inf(variant: AbstractVariant, base: Cilium, length_um, k_T_pN_per_um, params: Mapping):
    """Tip MSD plateau per axis, µm², for cilia of length `length_um` (`AbstractVariant.msd_inf`).

    Arguments:
        variant: the variant.
        base: parameter tree supplying k_BT and the fixed shell settings.
        length_um: lengths L, µm (any shape).
        k_T_pN_per_um: trap stiffness, broadcastable against `length_um`.
        params: {name: value} for `variant.parameters`, each broadcastable against `length_um`.
    """
    return variant.msd_inf(base, length_um, k_T_pN_per_um, params)
