"""Manifests (docs/contract.md §1): one CSV row of metadata per trace file, and the files,
folders and manifests a command is given, expanded into (trace file, manifest row) pairs."""

import os
import pathlib
from collections.abc import Mapping

import numpy as np

from .._io import atomic_file, csv_header, csv_text, read_csv_table, refuse_existing
from ..errors import InputError
from . import SUFFIXES
from ._metadata import clean_metadata, missing

MANIFEST_REQUIRED = ("trace_file", "cilium_id", "treatment", "length_um", "sample_rate_hz")
BEAD_MANIFEST_REQUIRED = ("trace_file",)
"""A bead manifest (`calibrate`) needs no cilium columns; the sample rate may come from the file or an option."""


def read_manifest(path: str | os.PathLike, required=MANIFEST_REQUIRED) -> list[dict]:
    """Read a manifest CSV into one dict per row, `trace_file` made absolute.

    Required columns (`required`): `trace_file, cilium_id, treatment, length_um, sample_rate_hz`
    (a bead manifest: `BEAD_MANIFEST_REQUIRED`);
    optional: `qpd_sensitivity_um, session, channels, temperature_c, quadrant_order,
    recording`. Empty cells are dropped; fields are CSV (quote a cell holding commas); the file
    may be saved as Excel saves it (`_io.csv_text`: a byte-order mark, CRLF, Windows-1252).
    Raises `InputError` naming the manifest, row (1 = first data row) and field for a missing
    column or cell, a column named twice, a bad value or a repeated `cilium_id` (allowed once
    per `recording`).
    """
    path = pathlib.Path(path)
    table = read_csv_table(path, str(path), "manifest", skipinitialspace=True)
    table.columns = [str(c).strip() for c in table.columns]
    absent = [c for c in required if c not in table.columns]
    if absent:
        raise InputError(f"{path}: missing manifest column(s) {', '.join(absent)}")
    if table.empty:
        raise InputError(f"{path}: manifest has no rows")
    rows, seen = [], {}
    for i, record in enumerate(table.to_dict("records"), start=1):
        where = f"{path} row {i}"
        record = {k: v.strip() for k, v in record.items() if not missing(v)}
        for c in required:
            if c not in record:
                raise InputError(f"{where}: field {c}: empty")
        clean_metadata(where, record)
        cid = record.get("cilium_id"), record.get("recording")
        if cid[0] is not None and cid in seen:
            again = "" if cid[1] is None else f" with recording {cid[1]!r}"
            hint = "" if cid[1] is not None else " (a repeated recording of one cilium needs a recording column)"
            raise InputError(f"{where}: field cilium_id: {cid[0]!r}{again} repeats row {seen[cid]}{hint}")
        seen[cid] = i
        record["trace_file"] = str((path.parent / record["trace_file"]).resolve())
        rows.append(record)
    return rows


def _is_manifest(path) -> bool:
    """Whether `path` is a manifest CSV: a `.csv` file whose header names a `trace_file` column."""
    path = pathlib.Path(path)
    if path.suffix.lower() != ".csv" or not path.is_file():
        return False
    return "trace_file" in csv_header(csv_text(path, str(path), max_bytes=1 << 16))


def _folder(path: pathlib.Path, required=MANIFEST_REQUIRED) -> list[tuple[str, dict | None]]:
    """A folder's traces: its `manifest.csv` when it has one (what `simulate` writes), else every trace file in it."""
    if _is_manifest(path / "manifest.csv"):
        return [(row["trace_file"], row) for row in read_manifest(path / "manifest.csv", required)]
    files = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in SUFFIXES and not _is_manifest(p))
    if not files:
        raise InputError(f"{path}: folder holds no trace files ({', '.join(SUFFIXES)}) and no manifest.csv")
    return [(str(p), None) for p in files]


def expand_sources(sources, manifest=None, channels: str | None = None,
                   required=MANIFEST_REQUIRED) -> list[tuple[str, dict | None]]:
    """(path, manifest row or None) of every trace: files, folders and manifests, in order.

    `sources` is a path or an iterable of them: trace files, folders (their `manifest.csv`,
    else every trace file in them) and manifest CSVs (recognised by their `trace_file`
    column); `manifest` is one more manifest, read first. `channels` (as the manifest
    column) applies to every trace whose row names none; `required`: the manifests' required
    columns (`read_manifest`). What `analyze` and `calibrate` read.

    Raises:
        InputError: nothing given, a missing file, a folder without traces, or a bad manifest (`read_manifest`).
    """
    items: list[tuple[str, dict | None]] = []
    if manifest is not None:
        items += [(row["trace_file"], row) for row in read_manifest(manifest, required)]
    if sources is not None:
        if isinstance(sources, (str, os.PathLike)):
            sources = [sources]
        for p in sources:
            path = pathlib.Path(p)
            if path.is_dir():
                items += _folder(path, required)
            elif _is_manifest(path):
                items += [(row["trace_file"], row) for row in read_manifest(path, required)]
            elif not path.exists():  # refused here, before a command imports JAX to read the others
                raise InputError(f"{p}: no such file")
            else:
                items.append((str(p), None))
    if not items:
        raise InputError("no traces given: pass trace files, a folder or a manifest")
    if channels is not None:
        items = [(p, row if row and row.get("channels") else {**(row or {}), "channels": channels}) for p, row in items]
    return items


def write_manifest(path: str | os.PathLike, rows: list[Mapping], *, force: bool = False) -> pathlib.Path:
    """Write a manifest CSV (see `read_manifest`) from dicts of metadata plus `trace_file`.

    Per-axis sensitivities are written `"bx;by"`. Refuses an existing file unless `force`.
    """
    import pandas as pd

    path = refuse_existing(path, force)
    table = pd.DataFrame([dict(r) for r in rows])
    absent = [c for c in MANIFEST_REQUIRED if c not in table.columns]
    if absent:
        raise InputError(f"{path}: missing manifest column(s) {', '.join(absent)}")
    if "qpd_sensitivity_um" in table.columns:
        table["qpd_sensitivity_um"] = [
            ";".join(repr(float(b)) for b in np.atleast_1d(v)) if not missing(v) else "" for v in table["qpd_sensitivity_um"]
        ]
    if "quadrant_order" in table.columns:
        table["quadrant_order"] = [v if isinstance(v, str) else ",".join(v) for v in table["quadrant_order"]]
    ordered = [*MANIFEST_REQUIRED, *[c for c in table.columns if c not in MANIFEST_REQUIRED]]
    with atomic_file(path, "w") as fh:
        table[ordered].to_csv(fh, index=False)
    return path
