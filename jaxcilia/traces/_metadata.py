"""A trace's metadata (docs/contract.md §1): its keys, validated and coerced, and the `channels` field."""

import math
from collections.abc import Mapping

import numpy as np

from .. import _plausible as plausible
from .. import _validate as validate
from ..errors import InputError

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


def missing(value) -> bool:
    """None, an empty or blank string, or NaN: a field that was not given."""
    if value is None:
        return True
    if isinstance(value, str):
        return value.strip() == ""
    return isinstance(value, float) and math.isnan(value)


def _float(where: str, field: str, value, *, positive: bool) -> float:
    return validate.number(where, f"field {field}", value, positive=positive, text=True)


def _sensitivity(where: str, value) -> tuple[float, float]:
    if isinstance(value, str):
        parts = value.replace(";", " ").split()
    else:
        parts = list(np.atleast_1d(np.asarray(value)))
    if len(parts) not in (1, 2):
        raise InputError(f"{where}: field qpd_sensitivity_um: need one value or one per axis, got {value!r}")
    beta = [validate.number(where, "field qpd_sensitivity_um", p, nonzero=True, text=True) for p in parts]
    return (beta[0], beta[-1])


def _text(value) -> str:
    if isinstance(value, bytes):
        return value.decode()
    return str(np.asarray(value).item()) if isinstance(value, np.ndarray) else str(value)


_GUARD = {"sample_rate_hz": plausible.sample_rate_hz, "length_um": plausible.length_um}


def clean_metadata(where: str, raw: Mapping) -> dict:
    """Validate and coerce metadata; absent keys are dropped. Raises `InputError` naming the field."""
    meta = {}
    for key in METADATA_KEYS:
        value = raw.get(key)
        if missing(value):
            continue
        if key in ("sample_rate_hz", "length_um"):
            meta[key] = _GUARD[key](where, f"field {key}", _float(where, key, value, positive=True))
        elif key == "temperature_c":
            meta[key] = plausible.temperature_c(where, f"field {key}", _float(where, key, value, positive=False))
        elif key == "qpd_sensitivity_um":
            meta[key] = _sensitivity(where, value)
        elif key == "quadrant_order":
            from ._qpd import parse_quadrant_order  # imports JAX: not before a refusal (issue 31)

            try:
                meta[key] = parse_quadrant_order(_text(value))
            except ValueError as err:
                raise InputError(f"{where}: field quadrant_order: {err}") from None
        else:
            meta[key] = _text(value)
    return meta


def channels(value) -> tuple[str, ...] | None:
    """`"a;b c;d"` → ("a", "b c", "d") (names may hold spaces when `;` separates); else split on
    spaces; a list or tuple of names is kept as given."""
    if isinstance(value, (list, tuple)):
        return tuple(str(n) for n in value)
    if missing(value):
        return None
    text = str(value)
    names = text.split(";") if ";" in text else text.split()
    return tuple(n.strip() for n in names if n.strip())
