"""Trace analysis: QPD volts → position → exact MSD → MSD∞ ± se, PSD and Allan cross-checks.

Stable entry points (docs/contract.md §8): `read_trace`, `write_trace`, `read_manifest`,
`write_manifest` (trace files), `msd` (per-axis MSD with its lag times, exported as `jc.msd`;
`exact_msd` is the bare-array kernel), `msd_batch`, `fit_axis` (MSD∞ of one axis), `fit_psd`,
`fit_allan`, `analyze_traces` (files, a folder or a manifest → cohort DataFrame, what
`jaxcilia analyze` writes) and `calibrate` (bead power spectra → β and k_T per session, what
`jaxcilia calibrate` writes). Names are imported on first use (`lazy_loader`, PEP 562).
"""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(
    __name__,
    submod_attrs={
        "_msd": ["MSD", "exact_msd", "log_lags", "msd", "msd_batch"],
        "calibration": ["BeadCalibration", "calibrate", "calibrate_bead", "read_calibration"],
        "cohort": ["COHORT_COLUMNS", "PSDOptions", "TraceAnalysis", "analyze_trace", "analyze_traces"],
        "fit": ["AxisFit", "FitOptions", "fit_axis"],
        "io": ["Trace", "read_manifest", "read_trace", "write_manifest", "write_trace"],
        "psd": ["PSDFit", "aliased_psd_hz", "allan_variance", "allan_variance_ou", "fit_allan", "fit_psd",
                 "periodogram"],
        "qpd": ["detrend", "normalised_signal", "qpd_to_xy_um"],
    },
)
