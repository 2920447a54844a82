"""Quadrant-photodiode voltages → tip position (docs/science.md §1.1) and drift removal.

x = ((Q1 + Q4) − (Q2 + Q3))/ΣQ and y = ((Q1 + Q2) − (Q3 + Q4))/ΣQ are sum-normalised
difference signals (dimensionless); times the detector sensitivity β
(`qpd_sensitivity_um`, µm per unit signal) they are the tip displacement in µm.
"""

import jax.numpy as jnp
import numpy as np

from .. import _x64  # noqa: F401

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


def qpd_to_xy_um(qpd_volts, qpd_sensitivity_um, quadrant_order=DEFAULT_QUADRANT_ORDER):
    """Tip position (N, 2) in µm: the normalised signal times β (µm per unit signal).

    `qpd_sensitivity_um` is one value or one per axis (x, y).
    """
    beta = jnp.broadcast_to(jnp.asarray(qpd_sensitivity_um, dtype=jnp.float64), (2,))
    return normalised_signal(qpd_volts, quadrant_order) * beta[None, :]


def detrend(xy_um, degree: int = 1):
    """Subtract a least-squares polynomial of `degree` in time from each axis (drift removal).

    degree 0 removes the mean only. Works on (N,) or (N, d); returns the same shape, µm.
    """
    r = np.asarray(xy_um, dtype=np.float64)
    flat = r.reshape(r.shape[0], -1)
    t = np.linspace(-1.0, 1.0, r.shape[0])
    basis = np.polynomial.legendre.legvander(t, degree)
    coef, *_ = np.linalg.lstsq(basis, flat, rcond=None)
    return (flat - basis @ coef).reshape(r.shape)
