"""Drift removal: a least-squares polynomial in time subtracted from a trace's positions."""

import numpy as np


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
