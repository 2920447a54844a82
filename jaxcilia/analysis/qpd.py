"""Deprecated: the detector conversion moved to `jaxcilia.traces` (this module re-exports its names)."""

import warnings

from ..traces import DEFAULT_QUADRANT_ORDER, normalised_signal, parse_quadrant_order, qpd_to_xy_um  # noqa: F401
from ._detrend import detrend  # noqa: F401

warnings.warn("jaxcilia.analysis.qpd is deprecated: use jaxcilia.traces (jaxcilia.analysis.detrend for drift removal)",
              DeprecationWarning, stacklevel=2)
