"""Posterior reports: a self-contained HTML page per fit, with embedded figures."""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(__name__, submod_attrs={"html": ["render", "write_report"]})  # on first use
