"""Trace files and the cohort table: the data between a lab's recordings and the fits.

Reading and writing one trapped tip's recording (`read_trace`, `write_trace`; HDF5 with Lumicks
Bluelake through `lumicks.pylake`, NumPy `.npz`, CSV, LabVIEW TDMS; docs/contract.md §1),
manifests (`read_manifest`, `write_manifest`) and the files, folders and manifests a command
is given (`expand_sources`); the detector conversion, QPD quadrant or X/Y/SUM volts ↔ tip
position in µm (`normalised_signal`, `volts_to_xy_um`, `qpd_to_xy_um`, `xy_um_to_qpd`;
docs/science.md §1.1); and the cohort table's schema, which `analysis` writes and `inference`
reads (`COHORT_COLUMNS`, `COHORT_REQUIRED`, `COHORT_OPTIONAL`, `check_cohort_row`;
docs/contract.md §3). Names are imported on first use (`lazy_loader`, PEP 562).
"""

import lazy_loader

SUFFIXES = (".h5", ".hdf5", ".npz", ".csv", ".tdms")
"""The trace file suffixes `read_trace` and `write_trace` know (lower case)."""

__getattr__, _, _names = lazy_loader.attach(
    __name__,
    submod_attrs={
        "_cohort": ["COHORT_COLUMNS", "COHORT_OPTIONAL", "COHORT_REQUIRED", "PLAUSIBLE_MSD_UM2", "check_cohort_row",
                    "positive_number"],
        "_manifest": ["BEAD_MANIFEST_REQUIRED", "MANIFEST_REQUIRED", "expand_sources", "read_manifest", "write_manifest"],
        "_metadata": ["METADATA_KEYS"],
        "_qpd": ["DEFAULT_QUADRANT_ORDER", "normalised_signal", "parse_quadrant_order", "qpd_to_xy_um",
                 "volts_to_xy_um", "xy_um_to_qpd", "xysum_signal"],
        "_trace": ["Trace", "read_trace", "write_trace"],
    },
)
__all__ = sorted([*_names, "SUFFIXES"])


def __dir__():
    return list(__all__)
