"""Posterior reports: a self-contained HTML page per fit, with embedded figures."""

from .._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {".html": ["render", "write_report"]})  # on first use
