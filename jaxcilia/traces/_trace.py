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
import os
import pathlib
from collections.abc import Mapping, Sequence

import numpy as np

from .. import _plausible as plausible
from .. import _validate as validate
from .._io import refuse_existing
from ..errors import InputError
from ..units import EXPERIMENT_TEMPERATURE_C
from . import SUFFIXES
from ._formats import COLUMNS, READERS, WRITERS
from ._metadata import METADATA_KEYS, clean_metadata, missing
from ._metadata import channels as parse_channels
from ._qpd import DEFAULT_QUADRANT_ORDER, volts_to_xy_um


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


def _validate_data(where: str, data: dict) -> tuple[str, np.ndarray]:
    if len(data) != 1:
        raise InputError(f"{where}: field qpd/xysum/xy_um: need exactly one of qpd (N×4 volts), xysum (N×3 volts: "
                         "X, Y, SUM) or xy_um (N×2 µm)")
    (key, array), = data.items()
    return key, validate.samples(where, f"field {key}", array, width=len(COLUMNS[key]))


def read_trace(path: str | os.PathLike, manifest_row: Mapping | None = None, *,
               channels: str | Sequence[str] | None = None,
               calibration: Mapping[str, tuple[float, float]] | None = None) -> Trace:
    """Read and validate one trace file; convert QPD (or X/Y/SUM) volts to µm.

    Arguments:
        path: a `.h5`/`.hdf5`, `.npz`, `.csv` or `.tdms` file.
        manifest_row: a mapping from `read_manifest` (or any dict of metadata keys plus
            optional `channels`); its non-empty values override the file's attributes.
        channels: the data columns or datasets to read (docs/contract.md §1): names, or one
            string as a manifest's `channels` ("a;b;c;d" or "a b c d"); in place of the
            manifest row's.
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
        names = parse_channels(row.get("channels") if channels is None else channels)
        data, file_meta = READERS[suffix](path, names)
    except InputError:
        raise
    except Exception as err:
        raise InputError(f"{where}: unreadable {suffix} file ({type(err).__name__}: {err})") from None
    merged = {**file_meta, **{k: v for k, v in row.items() if not missing(v)}}
    meta = clean_metadata(where, merged)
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
        xy_um = volts_to_xy_um(array, beta, key, order, where)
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


def _check_write(path: pathlib.Path, qpd, xysum, xy_um, metadata: Mapping):
    if path.suffix.lower() not in SUFFIXES:
        raise InputError(f"{path}: unknown trace format {path.suffix!r}; use one of {', '.join(SUFFIXES)}")
    given = {k: v for k, v in (("qpd", qpd), ("xysum", xysum), ("xy_um", xy_um)) if v is not None}
    if len(given) != 1:
        raise InputError(f"{path}: give exactly one of qpd, xysum or xy_um")
    data = given
    key, array = _validate_data(str(path), data)
    meta = clean_metadata(str(path), metadata)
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
    WRITERS[path.suffix.lower()](path, key, array, _plain(meta))
    return path
