"""Trace analysis: QPD volts → position → exact MSD → MSD∞ ± se, PSD and Allan cross-checks."""

from .io import Trace, read_manifest, read_trace, write_manifest, write_trace
from .qpd import detrend, normalised_signal, qpd_to_xy_um
