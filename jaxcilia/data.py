"""The bundled SYNTHETIC demo data (see data/README.md), found wherever jaxcilia runs from.

One source in git, the repository's top-level `data/`; the wheel ships it inside the package as
`jaxcilia/_data/` (pyproject.toml maps the package `jaxcilia._data` onto `data/`). `path` looks in
the installed package first, then in the checkout beside it, so a source checkout, an editable
install and an installed wheel give the same files: `jaxcilia demo` works from any folder.
"""

import importlib.util
import pathlib

_CHECKOUT = pathlib.Path(__file__).resolve().parent.parent / "data"
"""The top-level `data/` of a source checkout (the one copy in git)."""


def _root() -> pathlib.Path:
    spec = importlib.util.find_spec("jaxcilia._data")  # a wheel or an editable install (a namespace package)
    if spec is None:
        return _CHECKOUT  # a source checkout on sys.path
    folders = [pathlib.Path(p) for p in spec.submodule_search_locations or ()]
    if not any(p.is_dir() for p in folders):
        raise RuntimeError(f"jaxcilia's bundled data are inside {folders}, not on the file system; install the package unzipped")
    return next(p for p in folders if p.is_dir())


def path(*parts: str) -> pathlib.Path:
    """The bundled file or folder `parts`: `path("traces")`, `path("synthetic_cohort.csv")`, `path()`.

    Raises:
        RuntimeError: the package is not on the file system (imported from a zip archive).
    """
    return _root().joinpath(*parts)
