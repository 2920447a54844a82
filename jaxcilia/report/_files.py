"""The files of a fit's folder (docs/contract.md §5.1) that `report` checks before it loads
anything: jax-free, so that `jaxcilia report` refuses a wrong folder or output at once."""

import pathlib

from ..errors import InputError


def fit_files(directory) -> tuple[pathlib.Path, pathlib.Path]:
    """`directory`'s posterior.nc and lsq.csv; `InputError` naming the one that is missing."""
    directory = pathlib.Path(directory)
    nc, lsq_csv = directory / "posterior.nc", directory / "lsq.csv"
    for p in (nc, lsq_csv):
        if not p.is_file():
            raise InputError(f"{p}: missing; is {directory} a `jaxcilia fit` output directory?")
    return nc, lsq_csv


def is_own_report(path) -> bool:
    """Whether `path` is a report jaxcilia rendered (its title starts "jaxcilia report")."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    return b"<title>jaxcilia report" in head
