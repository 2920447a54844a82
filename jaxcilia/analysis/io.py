"""Deprecated: trace files moved to `jaxcilia.traces` (this module re-exports its names)."""

import warnings

from ..traces import (  # noqa: F401
    MANIFEST_REQUIRED,
    METADATA_KEYS,
    SUFFIXES,
    Trace,
    read_manifest,
    read_trace,
    write_manifest,
    write_trace,
)

warnings.warn("jaxcilia.analysis.io is deprecated: use jaxcilia.traces", DeprecationWarning, stacklevel=2)
