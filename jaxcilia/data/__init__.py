"""The bundled SYNTHETIC demo data (see README.md in this folder), shipped inside the package.

Found through `importlib.resources`, so a source checkout, an editable install and an installed
wheel give the same answer: `jaxcilia demo` works from any folder.
"""

import importlib.resources
import pathlib


def path(*parts: str) -> pathlib.Path:
    """The bundled file or folder `parts`: `path("traces")`, `path("synthetic_cohort.csv")`, `path()`.

    Raises:
        RuntimeError: the package is not on the file system (imported from a zip archive).
    """
    root = importlib.resources.files(__name__)
    if not isinstance(root, pathlib.Path):
        raise RuntimeError(f"jaxcilia's bundled data are inside {root}, not on the file system; install the package unzipped")
    return root.joinpath(*parts)
