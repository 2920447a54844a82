"""Trace analysis: QPD volts → position → exact MSD → MSD∞ ± se, PSD and Allan cross-checks."""

from .io import Trace, read_manifest, read_trace, write_manifest, write_trace
from .qpd import detrend, normalised_signal, qpd_to_xy_um
from .cohort import COHORT_COLUMNS, PSDOptions, TraceAnalysis, analyze_trace, analyze_traces
from .fit import AxisFit, FitOptions, fit_axis
from ._msd import log_lags, msd, msd_batch
from .psd import PSDFit, aliased_psd_hz, allan_variance, allan_variance_ou, fit_allan, fit_psd, periodogram
