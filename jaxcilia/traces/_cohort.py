"""The cohort table's schema (docs/contract.md §3): what `analysis` writes and `inference` reads.

One row per cilium. Required columns: `cilium_id` and `treatment` (labels, non-empty),
`length_um` (µm, positive, plausible) and `msd_inf_um2` (the tip plateau per axis, µm², within
`PLAUSIBLE_MSD_UM2`); optional: `msd_inf_se_um2` (µm², positive), `session` (label),
`trace_file` (text, may be empty) and `temperature_c` (the bath's, °C, within
`_plausible.TEMPERATURE_C`: `fit` takes each cilium's k_BT from it). `analyze` writes these first and then its cross-checks and
diagnostics, `COHORT_COLUMNS`; a reader ignores columns it does not know.
"""

import math
from collections.abc import Mapping

from .. import _plausible as plausible
from .. import _validate as validate
from ..errors import InputError

COHORT_REQUIRED = ("cilium_id", "treatment", "length_um", "msd_inf_um2")
COHORT_OPTIONAL = ("msd_inf_se_um2", "session", "trace_file", "temperature_c")
COHORT_COLUMNS = (
    *COHORT_REQUIRED,
    *COHORT_OPTIONAL,
    "k_eff_pN_per_um",
    "tau_s",
    "method",
    "status",
    "axis",
    "msd_inf_x_um2",
    "msd_inf_se_x_um2",
    "msd_inf_y_um2",
    "msd_inf_se_y_um2",
    "tau_x_s",
    "tau_y_s",
    "msd_inf_bootstrap_se_um2",
    "msd_inf_subsets_um2",
    "msd_inf_subsets_se_um2",
    "msd_inf_equipartition_um2",
    "msd_inf_equipartition_se_um2",
    "psd_corner_hz",
    "psd_k_pN_per_um",
    "psd_msd_inf_um2",
    "psd_msd_inf_se_um2",
    "allan_corner_hz",
    "allan_k_pN_per_um",
    "fit_lag_max_s",
    "n_blocks",
    "rms_rel_residual",
    "n_samples",
    "sample_rate_hz",
    "duration_s",
    "n_recordings",
)
"""Every column `analyze` writes, in order: the schema's own columns first."""
PLAUSIBLE_MSD_UM2 = (1e-7, 1e-1)
"""A tip plateau per axis outside this range (0.3 nm–0.3 µm rms; the trap's linear range is
~0.3 µm) is taken as a unit mistake (nm², m²) and refused."""


def positive_number(where: str, field: str, value) -> float:
    """`value` as a finite positive float; else `InputError` "{where}: {field} must be a positive number"."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{where}: {field} must be a positive number, got {value!r}") from None
    if not (math.isfinite(x) and x > 0):
        raise InputError(f"{where}: {field} must be a positive number, got {value!r}")
    return x


def _label(where: str, field: str, value) -> str:
    text = "" if value is None or (isinstance(value, float) and math.isnan(value)) else str(value).strip()
    if not text:
        raise InputError(f"{where}: {field} is empty")
    return text


def _plausible_msd(where: str, msd_um2: float) -> float:
    lo, hi = PLAUSIBLE_MSD_UM2
    if not lo <= msd_um2 <= hi:
        hint = " (looks like nm²: divide by 1e6)" if msd_um2 > hi else ""
        raise InputError(
            f"{where}: msd_inf_um2 = {msd_um2:g} is implausible for a trapped tip in µm² "
            f"(expected {lo:g}–{hi:g}){hint}"
        )
    return msd_um2


def check_cohort_row(where: str, record: Mapping, columns) -> dict:
    """One cohort row, validated and coerced: the required fields and those optional ones in `columns`.

    Arguments:
        where: how to name the row in messages (source and line).
        record: the row's raw values by column.
        columns: the table's columns (which optional fields it has).

    Raises:
        InputError: an empty label, a number that is not positive, an implausible length,
            plateau or temperature (kelvin for °C), naming `where` and the field.
    """
    row = {
        "cilium_id": _label(where, "cilium_id", record["cilium_id"]),
        "treatment": _label(where, "treatment", record["treatment"]),
        "length_um": plausible.length_um(where, "length_um", positive_number(where, "length_um", record["length_um"])),
        "msd_inf_um2": _plausible_msd(where, positive_number(where, "msd_inf_um2", record["msd_inf_um2"])),
    }
    if "msd_inf_se_um2" in columns:
        row["msd_inf_se_um2"] = positive_number(where, "msd_inf_se_um2", record["msd_inf_se_um2"])
    if "session" in columns:
        row["session"] = _label(where, "session", record["session"])
    if "trace_file" in columns:
        row["trace_file"] = "" if record["trace_file"] is None else str(record["trace_file"])
    if "temperature_c" in columns:
        row["temperature_c"] = plausible.temperature_c(
            where, "temperature_c", validate.number(where, "temperature_c", record["temperature_c"], text=True))
    return row
