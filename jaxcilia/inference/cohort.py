"""The cohort table (docs/contract.md §3): read, validate and index it for the fits.

One row per cilium: `cilium_id`, `treatment`, `length_um`, `msd_inf_um2`, optionally
`msd_inf_se_um2`, `session`, `trace_file`, `temperature_c` (the schema and its row checks:
`jaxcilia.traces.check_cohort_row`). Every problem raises `InputError` naming the source, the
line (header = line 1) and the field. Rows that `analyze` flagged (a `status` column, value
≠ "ok", NaN plateaus) are skipped with one warning that names them.
"""

import dataclasses
import os
import typing
import warnings

import numpy as np
import pandas as pd

from .. import _plausible as plausible
from .._io import read_csv_table
from ..errors import InputError
from ..traces import COHORT_OPTIONAL as OPTIONAL  # noqa: F401  (the schema, kept under its old names here)
from ..traces import COHORT_REQUIRED as REQUIRED
from ..traces import PLAUSIBLE_MSD_UM2, check_cohort_row  # noqa: F401

if typing.TYPE_CHECKING:
    from ..params import Cilium

MIN_PER_GROUP_FIT = 3
"""Fewest cilia per group for a fit: a group's two own parameters (θ_bb, G/E_z) need more rows."""


@dataclasses.dataclass(frozen=True, eq=False)
class Cohort:
    """A validated cohort, groups ordered with the reference first.

    Fields:
        table: the rows (a copy), columns as in docs/contract.md §3.
        groups: group labels, `groups[0]` the reference.
        group_index: (N,) int, row → index into `groups`.
        length_um: (N,) measured lengths, µm.
        msd_inf_um2: (N,) measured plateaus per axis, µm².
        msd_inf_se_um2: (N,) their standard errors, µm², or None when the column is absent.
        sessions: session labels (empty when the column is absent).
        session_index: (N,) int, or None.
        temperature_c: (N,) each cilium's bath temperature, °C, or None when the column is absent.
    """

    table: pd.DataFrame
    groups: tuple[str, ...]
    group_index: np.ndarray
    length_um: np.ndarray
    msd_inf_um2: np.ndarray
    msd_inf_se_um2: np.ndarray | None
    sessions: tuple[str, ...]
    session_index: np.ndarray | None
    temperature_c: np.ndarray | None = None

    @property
    def reference(self) -> str:
        return self.groups[0]

    @property
    def cilium_ids(self) -> tuple[str, ...]:
        return tuple(self.table["cilium_id"])

    def physics(self, base: "Cilium") -> "Cilium":
        """`base` at each cilium's own temperature: `fluid.temperature_K` an (N,) leaf, so that its
        k_BT (eq 7: MSD∞ = 2k_BT/k_eff + …) is per cilium; `base` itself without `temperature_c`."""
        if self.temperature_c is None:
            return base
        import equinox as eqx  # here, not at module level: reading a cohort loads no JAX (a refusal in a second)

        from .. import units

        return eqx.tree_at(lambda c: c.fluid.temperature_K, base, units.celsius_to_kelvin(self.temperature_c))


def read_cohort(source, reference: str = "untreated", name: str | None = None, min_per_group: int = 1) -> Cohort:
    """Validate a cohort table and order its groups with `reference` first.

    Arguments:
        source: a path to `cohort.csv` or a `pandas.DataFrame` with the docs/contract.md §3 columns.
        reference: the group the contrasts are taken against; must be present.
        name: how to name the source in messages (default: the path, or "cohort").
        min_per_group: refuse a group with fewer cilia (fits use `MIN_PER_GROUP_FIT`).

    Raises:
        InputError: missing file/column, a bad value (naming its line and field), a repeated
            `cilium_id`, or an absent reference group.
    """
    name = name or ("cohort" if isinstance(source, pd.DataFrame) else os.fspath(source))
    raw = read_csv_table(source, name, "cohort file")
    missing = [c for c in REQUIRED if c not in raw.columns]
    if missing:
        raise InputError(f"{name}: missing column(s) {', '.join(missing)}")
    if len(raw) == 0:
        raise InputError(f"{name}: no rows")
    raw = _without_flagged(raw, name)
    if "session" in raw.columns and raw["session"].map(_blank).all():  # `analyze` of traces without a session
        raw = raw.drop(columns="session")
    has_se = "msd_inf_se_um2" in raw.columns
    rows = [check_cohort_row(f"{name} line {i + 2}", rec, raw.columns) for i, rec in zip(raw.index, raw.to_dict("records"))]
    table = pd.DataFrame(rows, index=raw.index)
    dup = table["cilium_id"][table["cilium_id"].duplicated()]
    if len(dup):
        line = int(dup.index[0]) + 2
        raise InputError(f"{name} line {line}: cilium_id {dup.iloc[0]!r} is repeated")
    if "trace_file" in table:
        files = table["trace_file"][table["trace_file"] != ""]
        dup = files[files.duplicated()]
        if len(dup):
            raise InputError(f"{name} line {int(dup.index[0]) + 2}: trace_file {dup.iloc[0]!r} is listed twice")
    present = list(dict.fromkeys(table["treatment"]))
    plausible.distinct_labels(name, "treatment", present)
    if reference not in present:
        near = [g for g in present if " ".join(g.split()).casefold() == " ".join(reference.split()).casefold()]
        hint = f"; did you mean --reference {near[0]!r}?" if near else ""
        raise InputError(f"{name}: reference group {reference!r} not in treatment column (have {', '.join(present)}){hint}")
    counts = table["treatment"].value_counts()
    small = counts[counts < min_per_group]
    if len(small):
        raise InputError(
            f"{name}: treatment {small.index[0]!r} has {int(small.iloc[0])} cilium/cilia; "
            f"each group needs at least {min_per_group} to fit its own parameters"
        )
    table = table.reset_index(drop=True)
    groups = (reference, *[g for g in present if g != reference])
    sessions = tuple(dict.fromkeys(table["session"])) if "session" in table else ()
    return Cohort(
        table=table,
        groups=groups,
        group_index=np.array([groups.index(g) for g in table["treatment"]], dtype=np.int64),
        length_um=table["length_um"].to_numpy(np.float64),
        msd_inf_um2=table["msd_inf_um2"].to_numpy(np.float64),
        msd_inf_se_um2=table["msd_inf_se_um2"].to_numpy(np.float64) if has_se else None,
        sessions=sessions,
        session_index=np.array([sessions.index(s) for s in table["session"]], dtype=np.int64) if sessions else None,
        temperature_c=table["temperature_c"].to_numpy(np.float64) if "temperature_c" in table else None,
    )


def _without_flagged(raw: pd.DataFrame, name: str) -> pd.DataFrame:
    """The rows `analyze` did not flag (`status` empty or "ok"); one warning names the others.

    Raises `InputError` when every row is flagged.
    """
    if "status" not in raw.columns:
        return raw
    status = raw["status"].fillna("").astype(str).str.strip()
    flagged = ~status.isin(["", "ok"])
    if not flagged.any():
        return raw
    listed = "; ".join(f"line {i + 2} {raw.at[i, 'cilium_id']!s}: {status[i]}" for i in raw.index[flagged])
    if flagged.all():
        raise InputError(f"{name}: every row is flagged by analyze (status ≠ ok), nothing to fit: {listed}")
    warnings.warn(f"{name}: skipped {int(flagged.sum())} row(s) flagged by analyze (status ≠ ok; re-analyse them "
                  f"to include them): {listed}", stacklevel=3)
    return raw[~flagged]


def _blank(value) -> bool:
    return value is None or (isinstance(value, float) and np.isnan(value)) or not str(value).strip()
