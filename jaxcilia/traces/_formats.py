"""One reader and one writer per trace format (the layouts of docs/contract.md §1).

A reader returns ({"qpd" | "xysum" | "xy_um": array}, the file's own metadata); a writer takes
the validated array and plain metadata. `_trace.read_trace` and `write_trace` dispatch on the suffix.
"""

import pathlib

import numpy as np

from .._io import atomic_file, csv_header, csv_text, distinct_columns
from ..errors import InputError
from ._metadata import METADATA_KEYS, _text

_QPD_COLUMNS = ("qpd_1", "qpd_2", "qpd_3", "qpd_4")
_XYSUM_COLUMNS = ("x_volts", "y_volts", "sum_volts")
_XY_COLUMNS = ("x_um", "y_um")
COLUMNS = {"qpd": _QPD_COLUMNS, "xysum": _XYSUM_COLUMNS, "xy_um": _XY_COLUMNS}
_KEY_OF_WIDTH = {4: "qpd", 3: "xysum", 2: "xy_um"}
VENDOR_EXTRA = "pip install 'jaxcilia[vendor]'"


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
            kinds = {c: _text(f[c].attrs.get("Kind", "")) for c in channels or () if isinstance(f.get(c), h5py.Dataset)}
            return _read_bluelake(path, channels, kinds)
        if channels is None:
            return {k: np.asarray(f[k][()]) for k in COLUMNS if k in f}, attrs
        absent = [c for c in channels if c not in f or not isinstance(f[c], h5py.Dataset)]
        if absent:
            found = []
            f.visititems(lambda name, obj: found.append(name) if isinstance(obj, h5py.Dataset) else None)
            raise InputError(f"{path}: field channels: no dataset {absent[0]!r} (found {', '.join(found[:20])})")
        return _stacked(str(path), channels, [f[c][()] for c in channels]), attrs


BLUELAKE_JITTER = 0.01
"""Largest spread of a Bluelake time series' sample intervals, as a fraction of their mean, read as regular sampling."""


def _bluelake_rate(path: pathlib.Path, name: str, kind: str, series) -> tuple[float, int]:
    """(sample rate Hz, first timestamp ns) of one Bluelake series: a `Continuous` channel's own
    rate, a `TimeSeries`' from its timestamps (regular within `BLUELAKE_JITTER`); time tags refused."""
    if kind == "TimeTags":
        raise InputError(f"{path}: field channels: {name!r} holds time tags (photon arrivals), not a sampled series")
    stamps = np.asarray(series.timestamps, dtype=np.int64)
    if len(stamps) < 2:
        raise InputError(f"{path}: field channels: Bluelake series {name!r} has {len(stamps)} sample(s)")
    if series.sample_rate is not None:
        return float(series.sample_rate), int(stamps[0])
    step = np.diff(stamps).astype(np.float64)
    if not step.min() > 0 or (step.max() - step.min()) > BLUELAKE_JITTER * step.mean():
        raise InputError(f"{path}: field channels: Bluelake series {name!r} is not regularly sampled (intervals "
                         f"{step.min():g}–{step.max():g} ns); the MSD needs a constant sample rate")
    return 1e9 / float(step.mean()), int(stamps[0])


def _read_bluelake(path: pathlib.Path, channels, kinds: dict):
    """A Lumicks Bluelake file, through `lumicks.pylake`: the `group/channel` series `channels` names,
    `Continuous` or regular `TimeSeries`, sampled alike (one rate and one start)."""
    try:
        from lumicks import pylake
    except ImportError:
        raise InputError(f"{path}: a Lumicks Bluelake file needs lumicks.pylake ({VENDOR_EXTRA})") from None
    if channels is None:
        raise InputError(f"{path}: field channels: name the Bluelake series to read, e.g. "
                         "'Bead position/Bead 1 X;Bead position/Bead 1 Y' (2: x, y µm; 3: X, Y, SUM volts; "
                         "4: quadrant volts)")
    f = pylake.File(str(path))
    try:
        series = []
        for c in channels:
            group, _, name = c.partition("/")
            try:
                series.append(f[group][name])
            except KeyError:
                raise InputError(f"{path}: field channels: no Bluelake series {c!r}") from None
        clocks = [_bluelake_rate(path, c, kinds.get(c, ""), s) for c, s in zip(channels, series)]
        if len(set(clocks)) != 1:
            listed = ", ".join(f"{c}: {r:g} Hz from {t} ns" for c, (r, t) in zip(channels, clocks))
            raise InputError(f"{path}: field channels: the series are not sampled together ({listed})")
        data = [np.asarray(s.data, np.float64) for s in series]
    finally:
        f.h5.close()  # pylake keeps its h5py file open otherwise
    return _stacked(str(path), channels, data), {"sample_rate_hz": clocks[0][0]}


def _read_npz(path: pathlib.Path, channels):
    with np.load(path, allow_pickle=False) as f:
        data = {k: np.asarray(f[k]) for k in COLUMNS if k in f.files}
        meta = {k: f[k] for k in METADATA_KEYS if k in f.files}
    return data, meta


def _pick(where: str, available: list[str], channels, joiner) -> dict:
    """Choose the data columns: the manifest's `channels`, else qpd_1..qpd_4, x/y/sum_volts or x_um, y_um."""
    if channels is None:
        for key, names in COLUMNS.items():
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
    import io

    import pandas as pd

    text = csv_text(path, str(path))
    distinct_columns(str(path), csv_header(text))
    table = pd.read_csv(io.StringIO(text), dtype=np.float64, engine="c", float_precision="round_trip")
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


def _write_h5(path: pathlib.Path, key: str, array: np.ndarray, meta: dict):
    import h5py

    with atomic_file(path, "wb") as fh, h5py.File(fh, "w") as f:
        f.create_dataset(key, data=array)
        for k, v in meta.items():
            f.attrs[k] = np.asarray(v) if isinstance(v, tuple) else v


def _write_npz(path: pathlib.Path, key: str, array: np.ndarray, meta: dict):
    with atomic_file(path, "wb") as fh:
        np.savez(fh, **{key: array}, **{k: np.asarray(v) for k, v in meta.items()})


def _write_csv(path: pathlib.Path, key: str, array: np.ndarray, meta: dict):
    with atomic_file(path, "w") as fh:
        np.savetxt(fh, array, fmt="%.17g", delimiter=",", header=",".join(COLUMNS[key]), comments="")


def _write_tdms(path: pathlib.Path, key: str, array: np.ndarray, meta: dict):
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    props = {k: (";".join(repr(b) for b in v) if isinstance(v, tuple) else v) for k, v in meta.items()}
    with atomic_file(path, "wb") as fh, TdmsWriter(fh) as writer:
        channels = [ChannelObject("trace", c, np.ascontiguousarray(array[:, j])) for j, c in enumerate(COLUMNS[key])]
        writer.write_segment([RootObject(properties=props), GroupObject("trace"), *channels])


READERS = {".h5": _read_h5, ".hdf5": _read_h5, ".npz": _read_npz, ".csv": _read_csv, ".tdms": _read_tdms}
WRITERS = {".h5": _write_h5, ".hdf5": _write_h5, ".npz": _write_npz, ".csv": _write_csv, ".tdms": _write_tdms}
