"""Posterior reports and a fit's folder: a self-contained HTML page per fit, with embedded
figures (`html`, `figures`), and the saved outputs that `load` reads back (`outputs`). `report`
imports `inference`, never the reverse."""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(  # on first use
    __name__,
    submod_attrs={"html": ["render", "write_report"], "outputs": ["load", "rerender", "save", "write_outputs"]},
)
