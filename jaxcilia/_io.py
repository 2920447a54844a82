"""Output hygiene shared by every writer: refuse to overwrite without force, write atomically;
in a multi-process run only process 0 writes (the others write to scratch, then delete it)."""

import contextlib
import os
import pathlib
import shutil
import tempfile

from . import sharding
from .errors import InputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def refuse_existing(path: str | os.PathLike, force: bool) -> pathlib.Path:
    """Return `path` as a Path; raise `InputError` if it exists and `force` is false.

    In a multi-process run every process must call it alike: process 0 (the writer) looks and
    every process raises or not by its verdict (`sharding.from_writer`)."""
    path = pathlib.Path(path)
    if not force and sharding.from_writer(path.exists()):
        raise InputError(f"{path}: output exists; pass --force to overwrite")
    return path


@contextlib.contextmanager
def _scratch(path: pathlib.Path, directory: bool):
    """What a process other than the writer of a multi-process run writes into: a scratch file
    or directory outside `path`'s folder, deleted afterwards (`sharding.is_writer`)."""
    with tempfile.TemporaryDirectory(prefix="jaxcilia-scratch-") as scratch:
        yield pathlib.Path(scratch) / path.name if not directory else pathlib.Path(scratch)


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, mode: str = "w"):
    """Open a temporary file beside `path`; rename it onto `path` only if the block succeeds."""
    path = pathlib.Path(path)
    if not sharding.is_writer():
        with _scratch(path, False) as scratch, open(scratch, mode) as fh:
            yield fh
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        with open(tmp, mode) as fh:
            yield fh
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the user's usual mode
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike, force: bool):
    """Yield a temporary directory beside `path`; it replaces `path` only if the block succeeds.

    Refuses an existing `path` unless `force` (checked before any work is done).
    """
    path = refuse_existing(path, force)
    if not sharding.is_writer():
        with _scratch(path, True) as scratch:
            yield scratch
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = pathlib.Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700
        if path.exists():
            shutil.rmtree(path) if path.is_dir() else path.unlink()
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
