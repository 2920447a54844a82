"""Trace files: read and write HDF5, NumPy `.npz`, CSV and LabVIEW TDMS (docs/contract.md §1).

A trace file holds one trapped tip: raw QPD quadrant voltages `qpd` (N × 4, volts), or the
detector's X, Y and SUM outputs `xysum` (N × 3, volts; x = X/SUM, y = Y/SUM), either with
`qpd_sensitivity_um` (µm per unit of the sum-normalised signal; one value or one per axis,
or from a bead calibration, `read_trace(..., calibration=...)`), or positions `xy_um`
(N × 2, µm). Metadata keys:

- `sample_rate_hz` (required), `cilium_id` (default: the file's stem), `treatment`,
  `length_um`, `session`, `temperature_c` (default 39), `quadrant_order` (default
  `Q1,Q2,Q3,Q4`: the quadrant held in each `qpd` column), `qpd_sensitivity_um`,
  `recording` (repeated recordings of one cilium share its `cilium_id`; see `analyze_traces`).

Layouts:

- `.h5`/`.hdf5`: datasets `qpd`, `xysum` or `xy_um` (or those named by `channels`: dataset
  paths, one N × k dataset or k 1-D ones); metadata as attributes of the root group. A Lumicks
  Bluelake file (root attribute `Bluelake version`) is read through `lumicks.pylake`
  (`pip install 'jaxcilia[vendor]'`): `channels` names its `group/channel` series.
- `.npz`: arrays `qpd`, `xysum` or `xy_um`; each metadata key as its own 0-d (or 1-d) array.
- `.csv`: a header row, columns `qpd_1..qpd_4` (volts, quadrants in `quadrant_order`),
  `x_volts,y_volts,sum_volts` or `x_um,y_um`.
- `.tdms`: group `trace`, channels as in CSV; metadata also kept as
  root properties (per-axis sensitivity as `"bx;by"`); LabVIEW's waveform `wf_increment`
  (s) gives `sample_rate_hz` when nothing else does.

CSV and TDMS metadata come from a **manifest** CSV (`read_manifest`) with columns
`trace_file, cilium_id, treatment, length_um, sample_rate_hz[, qpd_sensitivity_um, session,
channels, temperature_c, quadrant_order]`. `trace_file` is relative to the manifest's folder;
`channels` names the data columns (TDMS: `channel` or `group/channel`; HDF5: dataset paths),
separated by `;` (names may then hold spaces, e.g. `"Dev1/ai 0;Dev1/ai 1;Dev1/ai 2"` in a
quoted CSV cell) or, without any `;`, by spaces: four are quadrant voltages in
`quadrant_order`, three are X, Y, SUM volts, two are x, y in µm. A non-empty manifest cell
overrides the file's own attribute. `recording` (optional) tells repeated recordings of one
`cilium_id` apart.
"""

import dataclasses
import math
import os
import pathlib
from collections.abc import Mapping

import numpy as np

from .. import _plausible as plausible
from .._io import atomic_file, refuse_existing
from ..errors import InputError
from ..units import EXPERIMENT_TEMPERATURE_C
from .qpd import DEFAULT_QUADRANT_ORDER, normalised_signal, parse_quadrant_order

SUFFIXES = (".h5", ".hdf5", ".npz", ".csv", ".tdms")
MANIFEST_REQUIRED = ("trace_file", "cilium_id", "treatment", "length_um", "sample_rate_hz")
METADATA_KEYS = (
    "sample_rate_hz",
    "cilium_id",
    "treatment",
    "length_um",
    "session",
    "temperature_c",
    "quadrant_order",
    "qpd_sensitivity_um",
    "recording",
)
_QPD_COLUMNS = ("qpd_1", "qpd_2", "qpd_3", "qpd_4")
_XYSUM_COLUMNS = ("x_volts", "y_volts", "sum_volts")
_XY_COLUMNS = ("x_um", "y_um")
_COLUMNS = {"qpd": _QPD_COLUMNS, "xysum": _XYSUM_COLUMNS, "xy_um": _XY_COLUMNS}
_KEY_OF_WIDTH = {4: "qpd", 3: "xysum", 2: "xy_um"}
VENDOR_EXTRA = "pip install 'jaxcilia[vendor]'"


@dataclasses.dataclass(frozen=True, eq=False)
class Trace:
    """One trapped-tip recording, validated, with positions in µm.

    Attributes:
        path: the file it came from.
        xy_um: tip position (N, 2), µm (from `qpd` × sensitivity when the file holds volts).
        sample_rate_hz: sampling rate, Hz.
        cilium_id, treatment, session: labels (`treatment`/`session` may be None).
        length_um: measured cilium length, µm, or None.
        temperature_c: bath temperature, °C.
        qpd: the raw quadrant voltages (N, 4) in file column order, or None.
        qpd_sensitivity_um: β per axis (x, y), µm per unit signal, or None.
        quadrant_order: the quadrant held in each `qpd` column.
    """

    path: str
    xy_um: np.ndarray
    sample_rate_hz: float
    cilium_id: str
    treatment: str | None = None
    length_um: float | None = None
    session: str | None = None
    temperature_c: float = EXPERIMENT_TEMPERATURE_C
    qpd: np.ndarray | None = None
    qpd_sensitivity_um: tuple[float, float] | None = None
    quadrant_order: tuple[str, ...] = DEFAULT_QUADRANT_ORDER
    recording: str | None = None
    xysum: np.ndarray | None = None

    @property
    def n_samples(self) -> int:
        return self.xy_um.shape[0]

    @property
    def dt_s(self) -> float:
        return 1.0 / self.sample_rate_hz

    def metadata(self) -> dict:
        """The metadata keys of this trace as plain Python values (None where absent; `recording` only when set)."""
        return {k: getattr(self, k) for k in METADATA_KEYS if k != "recording" or self.recording is not None}


def _missing(value) -> bool:
    if value is None:
        return True
    if isinstance(value, str):
        return value.strip() == ""
    return isinstance(value, float) and math.isnan(value)


def _float(where: str, field: str, value, *, positive: bool) -> float:
    try:
        x = float(np.asarray(value).item()) if not isinstance(value, str) else float(value)
    except (TypeError, ValueError):
        raise InputError(f"{where}: field {field}: not a number ({value!r})") from None
    if not math.isfinite(x) or (positive and x <= 0):
        raise InputError(f"{where}: field {field}: must be {'positive and ' if positive else ''}finite, got {x!r}")
    return x


def _sensitivity(where: str, value) -> tuple[float, float]:
    if isinstance(value, str):
        parts = value.replace(";", " ").split()
    else:
        parts = list(np.atleast_1d(np.asarray(value)))
    if len(parts) not in (1, 2):
        raise InputError(f"{where}: field qpd_sensitivity_um: need one value or one per axis, got {value!r}")
    beta = [_float(where, "qpd_sensitivity_um", p, positive=False) for p in parts]
    if any(b == 0 for b in beta):
        raise InputError(f"{where}: field qpd_sensitivity_um: must be nonzero, got {value!r}")
    return (beta[0], beta[-1])


def _text(value) -> str:
    if isinstance(value, bytes):
        return value.decode()
    return str(np.asarray(value).item()) if isinstance(value, np.ndarray) else str(value)


_GUARD = {"sample_rate_hz": plausible.sample_rate_hz, "length_um": plausible.length_um}


def _clean_metadata(where: str, raw: Mapping) -> dict:
    """Validate and coerce metadata; absent keys are dropped. Raises `InputError` naming the field."""
    meta = {}
    for key in METADATA_KEYS:
        value = raw.get(key)
        if _missing(value):
            continue
        if key in ("sample_rate_hz", "length_um"):
            meta[key] = _GUARD[key](where, f"field {key}", _float(where, key, value, positive=True))
        elif key == "temperature_c":
            meta[key] = plausible.temperature_c(where, f"field {key}", _float(where, key, value, positive=False))
        elif key == "qpd_sensitivity_um":
            meta[key] = _sensitivity(where, value)
        elif key == "quadrant_order":
            try:
                meta[key] = parse_quadrant_order(_text(value))
            except ValueError as err:
                raise InputError(f"{where}: field quadrant_order: {err}") from None
        else:
            meta[key] = _text(value)
    return meta


def _channels(value) -> tuple[str, ...] | None:
    """`"a;b c;d"` → ("a", "b c", "d") (names may hold spaces when `;` separates); else split on spaces."""
    if _missing(value):
        return None
    text = str(value)
    names = text.split(";") if ";" in text else text.split()
    return tuple(n.strip() for n in names if n.strip())


def _stacked(where: str, channels, arrays: list[np.ndarray]) -> dict:
    """The data of the named channels: one N × k array, or k 1-D arrays side by side."""
    if len(arrays) == 1 and np.ndim(arrays[0]) == 2:
        array = np.asarray(arrays[0])
    else:
        if any(np.ndim(a) != 1 for a in arrays) or len({len(a) for a in arrays}) != 1:
            raise InputError(f"{where}: field channels: {', '.join(channels)} must be 1-D series of one length "
                             "(or one name of an N×k dataset)")
        array = np.stack([np.asarray(a) for a in arrays], axis=-1)
    key = _KEY_OF_WIDTH.get(array.shape[1] if array.ndim == 2 else 0)
    if key is None:
        raise InputError(f"{where}: field channels: need 4 (quadrants), 3 (X, Y, SUM) or 2 (x, y µm) series, "
                         f"got shape {array.shape}")
    return {key: array}


def _read_h5(path: pathlib.Path, channels):
    import h5py

    with h5py.File(path, "r") as f:
        attrs = dict(f.attrs)
        if "Bluelake version" in attrs:
            return _read_bluelake(path, channels)
        if channels is None:
            return {k: np.asarray(f[k][()]) for k in _COLUMNS if k in f}, attrs
        absent = [c for c in channels if c not in f or not isinstance(f[c], h5py.Dataset)]
        if absent:
            found = []
            f.visititems(lambda name, obj: found.append(name) if isinstance(obj, h5py.Dataset) else None)
            raise InputError(f"{path}: field channels: no dataset {absent[0]!r} (found {', '.join(found[:20])})")
        return _stacked(str(path), channels, [f[c][()] for c in channels]), attrs


def _read_bluelake(path: pathlib.Path, channels):
    """A Lumicks Bluelake file, through `lumicks.pylake`: the `group/channel` series `channels` names."""
    try:
        from lumicks import pylake
    except ImportError:
        raise InputError(f"{path}: a Lumicks Bluelake file needs lumicks.pylake ({VENDOR_EXTRA})") from None
    if channels is None:
        raise InputError(f"{path}: field channels: name the Bluelake series to read, e.g. "
                         "'Force HF/Force 1x;Force HF/Force 1y' (2: x, y µm; 3: X, Y, SUM; 4: quadrants)")
    f = pylake.File(str(path))
    series = []
    for c in channels:
        group, _, name = c.partition("/")
        try:
            series.append(f[group][name])
        except KeyError:
            raise InputError(f"{path}: field channels: no Bluelake series {c!r}") from None
    meta = {"sample_rate_hz": float(series[0].sample_rate)}
    return _stacked(str(path), channels, [np.asarray(s.data, np.float64) for s in series]), meta


def _read_npz(path: pathlib.Path):
    with np.load(path, allow_pickle=False) as f:
        data = {k: np.asarray(f[k]) for k in _COLUMNS if k in f.files}
        meta = {k: f[k] for k in METADATA_KEYS if k in f.files}
    return data, meta


def _pick(where: str, available: list[str], channels, joiner) -> dict:
    """Choose the data columns: the manifest's `channels`, else qpd_1..qpd_4, x/y/sum_volts or x_um, y_um."""
    if channels is None:
        for key, names in _COLUMNS.items():
            if all(joiner(n) in available for n in names):
                return {key: [joiner(n) for n in names]}
        raise InputError(
            f"{where}: field channels: no qpd_1..qpd_4, x_volts, y_volts, sum_volts or x_um, y_um columns "
            f"(found {', '.join(available)}); name them in the manifest's channels column"
        )
    if len(channels) not in _KEY_OF_WIDTH:
        raise InputError(f"{where}: field channels: need 4 (quadrants), 3 (X, Y, SUM) or 2 (x, y) names, "
                         f"got {len(channels)}")
    resolved = [joiner(c) for c in channels]
    for c, r in zip(channels, resolved):
        if r not in available:
            raise InputError(f"{where}: field channels: no column {c!r} (found {', '.join(available)})")
    return {_KEY_OF_WIDTH[len(channels)]: resolved}


def _read_csv(path: pathlib.Path, channels):
    import pandas as pd

    table = pd.read_csv(path, dtype=np.float64, engine="c", float_precision="round_trip")
    table.columns = [str(c).strip() for c in table.columns]
    chosen = _pick(str(path), list(table.columns), channels, lambda n: n)
    return {k: table[cols].to_numpy(np.float64) for k, cols in chosen.items()}, {}


def _read_tdms(path: pathlib.Path, channels):
    from nptdms import TdmsFile

    tdms = TdmsFile.read(path)
    groups = tdms.groups()
    if not groups:
        raise InputError(f"{path}: field channels: the TDMS file has no groups")
    available = [f"{g.name}/{c.name}" for g in groups for c in g.channels()]
    first = groups[0].name
    chosen = _pick(str(path), available, channels, lambda n: n if "/" in n else f"{first}/{n}")
    channels = {k: [tdms[c.split("/", 1)[0]][c.split("/", 1)[1]] for c in cols] for k, cols in chosen.items()}
    data = {k: np.stack([np.asarray(ch[:], np.float64) for ch in chs], -1) for k, chs in channels.items()}
    meta = dict(tdms.properties)
    increment = next(iter(channels.values()))[0].properties.get("wf_increment")
    if "sample_rate_hz" not in meta and increment:
        meta["sample_rate_hz"] = 1.0 / float(increment)
    return data, meta


def _validate_data(where: str, data: dict) -> tuple[str, np.ndarray]:
    if len(data) != 1:
        raise InputError(f"{where}: field qpd/xysum/xy_um: need exactly one of qpd (N×4 volts), xysum (N×3 volts: "
                         "X, Y, SUM) or xy_um (N×2 µm)")
    (key, array), = data.items()
    array = np.asarray(array)
    width = len(_COLUMNS[key])
    if array.ndim != 2 or array.shape[1] != width or not np.issubdtype(array.dtype, np.number):
        raise InputError(f"{where}: field {key}: expected a numeric N×{width} array, got shape {array.shape}")
    array = array.astype(np.float64)
    if array.shape[0] < 2:
        raise InputError(f"{where}: field {key}: needs at least 2 samples, has {array.shape[0]}")
    bad = ~np.isfinite(array)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise InputError(
            f"{where}: field {key}: {int(bad.sum())} non-finite sample(s) (NaN/inf), first at sample {row}, column {col}"
        )
    return key, array


def read_trace(path: str | os.PathLike, manifest_row: Mapping | None = None, *,
               calibration: Mapping[str, tuple[float, float]] | None = None) -> Trace:
    """Read and validate one trace file; convert QPD (or X/Y/SUM) volts to µm.

    Arguments:
        path: a `.h5`/`.hdf5`, `.npz`, `.csv` or `.tdms` file.
        manifest_row: a mapping from `read_manifest` (or any dict of metadata keys plus
            optional `channels`); its non-empty values override the file's attributes.
        calibration: {session: (β_x, β_y)} (`calibration.read_calibration`): β of the trace's
            session, in place of its `qpd_sensitivity_um`; a session absent from it is refused.

    Returns:
        a `Trace` with `xy_um` in µm.

    Raises:
        InputError: unreadable file, unknown suffix, missing `sample_rate_hz`, a QPD file
            without `qpd_sensitivity_um`, NaN/inf samples, a zero quadrant sum, a bad field.
    """
    path = pathlib.Path(path)
    where = str(path)
    row = dict(manifest_row or {})
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise InputError(f"{where}: unknown trace format {suffix!r}; use one of {', '.join(SUFFIXES)}")
    if not path.is_file():
        raise InputError(f"{where}: no such file")
    try:
        if suffix in (".h5", ".hdf5"):
            data, file_meta = _read_h5(path, _channels(row.get("channels")))
        elif suffix == ".npz":
            data, file_meta = _read_npz(path)
        elif suffix == ".csv":
            data, file_meta = _read_csv(path, _channels(row.get("channels")))
        else:
            data, file_meta = _read_tdms(path, _channels(row.get("channels")))
    except InputError:
        raise
    except Exception as err:
        raise InputError(f"{where}: unreadable {suffix} file ({type(err).__name__}: {err})") from None
    merged = {**file_meta, **{k: v for k, v in row.items() if not _missing(v)}}
    meta = _clean_metadata(where, merged)
    key, array = _validate_data(where, data)
    if "sample_rate_hz" not in meta:
        hint = "; CSV/TDMS traces take it from a manifest row" if suffix in (".csv", ".tdms") else ""
        raise InputError(f"{where}: field sample_rate_hz: missing{hint}")
    order = meta.get("quadrant_order", DEFAULT_QUADRANT_ORDER)
    beta = meta.get("qpd_sensitivity_um")
    if key != "xy_um" and calibration is not None:
        session = meta.get("session")
        if session not in calibration:
            raise InputError(f"{where}: field session: {session!r} is not in the calibration "
                             f"(it has {', '.join(map(repr, calibration)) or 'no sessions'})")
        beta = tuple(calibration[session])
    if key != "xy_um":
        if beta is None:
            raise InputError(f"{where}: field qpd_sensitivity_um: required to convert {key} volts to µm "
                             "(or give a bead calibration: analyze --calibration)")
        total = array.sum(axis=1) if key == "qpd" else array[:, 2]
        zero = np.flatnonzero(total == 0)
        if zero.size:
            what = "quadrant sum" if key == "qpd" else "SUM"
            raise InputError(f"{where}: field {key}: {what} is zero at {zero.size} sample(s), first at {zero[0]}")
        signal = normalised_signal(array, order) if key == "qpd" else array[:, :2] / array[:, 2:3]
        xy_um = np.asarray(signal) * np.asarray(beta)
    else:
        xy_um = array
    plausible.positions_um(where, key, xy_um, from_volts=key != "xy_um")
    return Trace(
        path=where,
        xy_um=xy_um,
        sample_rate_hz=meta["sample_rate_hz"],
        cilium_id=meta.get("cilium_id", path.stem),
        treatment=meta.get("treatment"),
        length_um=meta.get("length_um"),
        session=meta.get("session"),
        temperature_c=meta.get("temperature_c", EXPERIMENT_TEMPERATURE_C),
        qpd=array if key == "qpd" else None,
        qpd_sensitivity_um=beta,
        quadrant_order=order,
        recording=meta.get("recording"),
        xysum=array if key == "xysum" else None,
    )


def read_manifest(path: str | os.PathLike) -> list[dict]:
    """Read a manifest CSV into one dict per row, `trace_file` made absolute.

    Required columns: `trace_file, cilium_id, treatment, length_um, sample_rate_hz`;
    optional: `qpd_sensitivity_um, session, channels, temperature_c, quadrant_order,
    recording`. Empty cells are dropped; fields are CSV (quote a cell holding commas).
    Raises `InputError` naming the manifest, row (1 = first data row) and field for a missing
    column or cell, a bad value or a repeated `cilium_id` (allowed once per `recording`).
    """
    import pandas as pd

    path = pathlib.Path(path)
    try:
        table = pd.read_csv(path, dtype=str, keep_default_na=False, skipinitialspace=True)
    except Exception as err:
        raise InputError(f"{path}: unreadable manifest ({type(err).__name__}: {err})") from None
    table.columns = [str(c).strip() for c in table.columns]
    absent = [c for c in MANIFEST_REQUIRED if c not in table.columns]
    if absent:
        raise InputError(f"{path}: missing manifest column(s) {', '.join(absent)}")
    if table.empty:
        raise InputError(f"{path}: manifest has no rows")
    rows, seen = [], {}
    for i, record in enumerate(table.to_dict("records"), start=1):
        where = f"{path} row {i}"
        record = {k: v.strip() for k, v in record.items() if not _missing(v)}
        for c in MANIFEST_REQUIRED:
            if c not in record:
                raise InputError(f"{where}: field {c}: empty")
        _clean_metadata(where, record)
        cid = record["cilium_id"], record.get("recording")
        if cid in seen:
            again = "" if cid[1] is None else f" with recording {cid[1]!r}"
            hint = "" if cid[1] is not None else " (a repeated recording of one cilium needs a recording column)"
            raise InputError(f"{where}: field cilium_id: {cid[0]!r}{again} repeats row {seen[cid]}{hint}")
        seen[cid] = i
        record["trace_file"] = str((path.parent / record["trace_file"]).resolve())
        rows.append(record)
    return rows


def _check_write(path: pathlib.Path, qpd, xysum, xy_um, metadata: Mapping):
    if path.suffix.lower() not in SUFFIXES:
        raise InputError(f"{path}: unknown trace format {path.suffix!r}; use one of {', '.join(SUFFIXES)}")
    given = {k: v for k, v in (("qpd", qpd), ("xysum", xysum), ("xy_um", xy_um)) if v is not None}
    if len(given) != 1:
        raise InputError(f"{path}: give exactly one of qpd, xysum or xy_um")
    data = given
    key, array = _validate_data(str(path), data)
    meta = _clean_metadata(str(path), metadata)
    unknown = sorted(set(metadata) - set(METADATA_KEYS))
    if unknown:
        raise InputError(f"{path}: unknown metadata field(s) {', '.join(unknown)}")
    if "sample_rate_hz" not in meta:
        raise InputError(f"{path}: field sample_rate_hz: missing")
    if key == "qpd" and "qpd_sensitivity_um" not in meta:
        raise InputError(f"{path}: field qpd_sensitivity_um: required with qpd")  # xysum: may come from a calibration
    return key, array, meta


def _plain(meta: dict) -> dict:
    """Metadata as scalars/strings: tuples of quadrants joined by commas, sensitivities kept."""
    out = dict(meta)
    if "quadrant_order" in out:
        out["quadrant_order"] = ",".join(out["quadrant_order"])
    return out


def write_trace(
    path: str | os.PathLike,
    *,
    qpd=None,
    xy_um=None,
    metadata: Mapping,
    force: bool = False,
    xysum=None,
) -> pathlib.Path:
    """Write one trace file in the layout its suffix names (see the module docstring).

    Arguments:
        path: destination `.h5`/`.hdf5`, `.npz`, `.csv` or `.tdms`.
        qpd: quadrant voltages (N, 4), volts, columns in `metadata["quadrant_order"]`; or
        xysum: detector X, Y, SUM outputs (N, 3), volts; or
        xy_um: positions (N, 2), µm. Exactly one of the three.
        metadata: `sample_rate_hz` (required), and any of `cilium_id, treatment, length_um,
            session, temperature_c, quadrant_order, qpd_sensitivity_um` (required with qpd).
            CSV files keep no metadata: pair them with a manifest (`write_manifest`).
        force: overwrite an existing file.

    Returns:
        the path written (atomically: nothing partial is left on failure).
    """
    path = refuse_existing(path, force)
    key, array, meta = _check_write(path, qpd, xysum, xy_um, metadata)
    meta = _plain(meta)
    suffix = path.suffix.lower()
    columns = _COLUMNS[key]
    if suffix in (".h5", ".hdf5"):
        import h5py

        with atomic_file(path, "wb") as fh, h5py.File(fh, "w") as f:
            f.create_dataset(key, data=array)
            for k, v in meta.items():
                f.attrs[k] = np.asarray(v) if isinstance(v, tuple) else v
    elif suffix == ".npz":
        with atomic_file(path, "wb") as fh:
            np.savez(fh, **{key: array}, **{k: np.asarray(v) for k, v in meta.items()})
    elif suffix == ".csv":
        with atomic_file(path, "w") as fh:
            np.savetxt(fh, array, fmt="%.17g", delimiter=",", header=",".join(columns), comments="")
    else:
        from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

        props = {k: (";".join(repr(b) for b in v) if isinstance(v, tuple) else v) for k, v in meta.items()}
        with atomic_file(path, "wb") as fh, TdmsWriter(fh) as writer:
            channels = [ChannelObject("trace", c, np.ascontiguousarray(array[:, j])) for j, c in enumerate(columns)]
            writer.write_segment([RootObject(properties=props), GroupObject("trace"), *channels])
    return path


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
            ";".join(repr(float(b)) for b in np.atleast_1d(v)) if not _missing(v) else "" for v in table["qpd_sensitivity_um"]
        ]
    if "quadrant_order" in table.columns:
        table["quadrant_order"] = [v if isinstance(v, str) else ",".join(v) for v in table["quadrant_order"]]
    ordered = [*MANIFEST_REQUIRED, *[c for c in table.columns if c not in MANIFEST_REQUIRED]]
    with atomic_file(path, "w") as fh:
        table[ordered].to_csv(fh, index=False)
    return path
