"""The detector conversion, quadrant-photodiode volts ↔ tip position in µm (docs/science.md §1.1).

x = ((Q1 + Q4) − (Q2 + Q3))/ΣQ and y = ((Q1 + Q2) − (Q3 + Q4))/ΣQ are sum-normalised
difference signals (dimensionless); a detector's X, Y, SUM outputs give x = X/SUM, y = Y/SUM.
Times the detector sensitivity β (`qpd_sensitivity_um`, µm per unit signal) they are the tip
displacement in µm. The inverse (`xy_um_to_qpd`, the forward model of `solvers.quadrant_voltages`):
with sx = x/β, sy = y/β and total ΣQ = S, Q1 = S(1 + sx + sy)/4, Q2 = S(1 − sx + sy)/4,
Q3 = S(1 − sx − sy)/4 and Q4 = S(1 + sx − sy)/4.
"""

import jax.numpy as jnp
import numpy as np

from .. import _x64  # noqa: F401
from ..errors import InputError

DEFAULT_QUADRANT_ORDER = ("Q1", "Q2", "Q3", "Q4")


def parse_quadrant_order(order) -> tuple[str, ...]:
    """`"Q2,Q1,Q4,Q3"` (or a sequence) → a tuple naming the quadrant held in each column.

    Raises `ValueError` unless it is a permutation of Q1..Q4.
    """
    names = tuple(s.strip().upper() for s in (order.split(",") if isinstance(order, str) else order))
    if sorted(names) != list(DEFAULT_QUADRANT_ORDER):
        raise ValueError(f"quadrant_order must be a permutation of Q1,Q2,Q3,Q4, got {','.join(names)!r}")
    return names


def normalised_signal(qpd_volts, quadrant_order=DEFAULT_QUADRANT_ORDER):
    """Sum-normalised x, y difference signals (N, 2), dimensionless, from (N, 4) volts.

    Column j of `qpd_volts` holds quadrant `quadrant_order[j]`.
    """
    order = parse_quadrant_order(quadrant_order)
    q = jnp.asarray(qpd_volts, dtype=jnp.float64)
    q1, q2, q3, q4 = (q[:, order.index(f"Q{i}")] for i in range(1, 5))
    total = q1 + q2 + q3 + q4
    return jnp.stack([(q1 + q4 - q2 - q3) / total, (q1 + q2 - q3 - q4) / total], axis=-1)


def xysum_signal(xysum_volts):
    """x = X/SUM, y = Y/SUM (N, 2), dimensionless, from a detector's (N, 3) X, Y, SUM volts."""
    v = np.asarray(xysum_volts, dtype=np.float64)
    return v[:, :2] / v[:, 2:3]


def qpd_to_xy_um(qpd_volts, qpd_sensitivity_um, quadrant_order=DEFAULT_QUADRANT_ORDER):
    """Tip position (N, 2) in µm: the normalised signal times β (µm per unit signal).

    `qpd_sensitivity_um` is one value or one per axis (x, y).
    """
    beta = jnp.broadcast_to(jnp.asarray(qpd_sensitivity_um, dtype=jnp.float64), (2,))
    return normalised_signal(qpd_volts, quadrant_order) * beta[None, :]


def volts_to_xy_um(volts, qpd_sensitivity_um, layout: str = "qpd", quadrant_order=DEFAULT_QUADRANT_ORDER,
                   where: str = "volts") -> np.ndarray:
    """Tip position (N, 2), µm, from a trace's detector volts: what `read_trace` returns as `xy_um`.

    Arguments:
        volts: (N, 4) quadrant voltages (`layout="qpd"`, columns in `quadrant_order`) or
            (N, 3) X, Y, SUM outputs (`layout="xysum"`), V.
        qpd_sensitivity_um: β, one value or one per axis (x, y), µm per unit signal.
        where: how to name the data in messages (the file).

    Raises:
        InputError: the quadrant sum (or SUM) is zero at some sample (names the first).
    """
    array = np.asarray(volts, dtype=np.float64)
    total = array.sum(axis=1) if layout == "qpd" else array[:, 2]
    zero = np.flatnonzero(total == 0)
    if zero.size:
        what = "quadrant sum" if layout == "qpd" else "SUM"
        raise InputError(f"{where}: field {layout}: {what} is zero at {zero.size} sample(s), first at {zero[0]}")
    signal = normalised_signal(array, quadrant_order) if layout == "qpd" else xysum_signal(array)
    return np.asarray(signal) * np.asarray(qpd_sensitivity_um)


def xy_um_to_qpd(xy_um, qpd_sensitivity_um, sum_volts):
    """Ideal quadrant voltages (N, 4), V, in order Q1..Q4, from tip positions (N, 2), µm.

    The inverse of `qpd_to_xy_um` (module docstring) for a detector of sensitivity β
    (µm per unit signal) and total signal `sum_volts` (V).
    """
    s = jnp.asarray(xy_um, dtype=jnp.float64) / qpd_sensitivity_um
    sx, sy = s[..., 0], s[..., 1]
    q = jnp.stack([1 + sx + sy, 1 - sx + sy, 1 - sx - sy, 1 + sx - sy], axis=-1)
    return 0.25 * sum_volts * q
