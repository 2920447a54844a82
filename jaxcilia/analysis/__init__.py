"""Trace analysis: QPD volts → position → exact MSD → MSD∞ ± se, PSD and Allan cross-checks.

Stable entry points (docs/contract.md §8): `read_trace`, `write_trace`, `read_manifest`,
`write_manifest` (trace files), `msd` (exact MSD at every lag, exported as `jc.msd`),
`msd_batch`, `fit_axis` (MSD∞ of one axis), `fit_psd`, `fit_allan`, and
`analyze_traces` (files or a manifest → cohort DataFrame, what `jaxcilia analyze` writes).
"""

from ._msd import log_lags, msd, msd_batch
from .cohort import COHORT_COLUMNS, PSDOptions, TraceAnalysis, analyze_trace, analyze_traces
from .fit import AxisFit, FitOptions, fit_axis
from .io import Trace, read_manifest, read_trace, write_manifest, write_trace
from .psd import PSDFit, aliased_psd_hz, allan_variance, allan_variance_ou, fit_allan, fit_psd, periodogram
from .qpd import detrend, normalised_signal, qpd_to_xy_um
