"""Output safety shared by every writer (docs/contract.md §7: `--force` replaces only jaxcilia's own files).

- `claim(path, force, inputs=...)`, held by a command from its first check to its last write:
  refuses an output that is or holds one of the run's inputs, takes the output's lock (a
  second run into it gets "output in use"), removes temporaries left by a killed run, and
  refuses an existing output without `force` (a folder even with it, unless jaxcilia wrote it).
- `atomic_file`, `atomic_dir`: write a temporary beside the target and rename it on success;
  the temporary is removed on every failure, SIGINT and SIGTERM included (`signals_raise`).

A folder jaxcilia writes holds `MARKER`, listing the files it wrote there; `--force` replaces
or removes only those, never the folder's other contents.

In a multi-process run (`sharding`) only process 0 writes: it alone takes locks and looks at
the targets, every process refuses or not by its verdict, and the others write into scratch
space that is deleted afterwards.
"""

import contextlib
import errno
import fcntl
import json
import os
import pathlib
import re
import shutil
import signal
import socket
import sys
import tempfile
import threading

from .errors import InputError


def read_csv_table(source, name: str, what: str = "file", **options):
    """A CSV file as a table of strings (or a DataFrame, copied); one-line `InputError`s naming `name`.

    Every value stays a string (`keep_default_na=False`), so the caller validates and names each
    field. The file is decoded by `csv_text` and its header checked by `distinct_columns`;
    `options` go to `pandas.read_csv`.
    """
    import io

    import pandas as pd

    if isinstance(source, pd.DataFrame):
        distinct_columns(name, [str(c) for c in source.columns])
        return source.copy()
    if not pathlib.Path(os.fspath(source)).is_file():
        raise InputError(f"{name}: no such {what}")
    text = csv_text(source, name)
    distinct_columns(name, csv_header(text))
    try:
        return pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False, **options)
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        raise InputError(f"{name}: not a readable CSV table ({err})") from None


def csv_text(path, name: str, max_bytes: int | None = None) -> str:
    """A CSV file's text as labs save it: UTF-8 with or without Excel's byte-order mark, UTF-16 with
    its mark, else Windows-1252/Latin-1 (Excel's Western "CSV"); CR, LF and CRLF line ends alike.

    `max_bytes`: decode only the file's start (enough for its header). Raises `InputError`
    naming `name` and the encoding for a file that is none of these.
    """
    import codecs

    with open(os.fspath(path), "rb") as fh:
        raw = fh.read(-1 if max_bytes is None else max_bytes)
    if raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        try:
            return raw.decode("utf-16")
        except UnicodeDecodeError as err:
            raise InputError(f"{name}: starts with a UTF-16 byte-order mark but is not UTF-16 (byte {err.start}); "
                             "save it as CSV UTF-8") from None
    if raw.startswith(codecs.BOM_UTF8):
        try:
            return raw[len(codecs.BOM_UTF8):].decode("utf-8")
        except UnicodeDecodeError as err:
            raise InputError(f"{name}: starts with a UTF-8 byte-order mark but is not UTF-8 (byte {err.start + 3}); "
                             "save it as CSV UTF-8") from None
    if b"\x00" in raw:
        raise InputError(f"{name}: holds NUL bytes (UTF-16 or UTF-32 without a byte-order mark, or not a text "
                         "file); save it as CSV UTF-8")
    for encoding in ("utf-8", "cp1252"):
        try:
            return raw.decode(encoding)
        except UnicodeDecodeError:
            pass
    return raw.decode("latin-1")  # every byte is a Latin-1 character


def csv_header(text: str) -> list[str]:
    """The column names of a CSV text's first row, stripped."""
    import csv

    return [c.strip() for c in next(csv.reader(text.splitlines()[:1]), [])]


def distinct_columns(name: str, columns) -> None:
    """Refuse a table whose header names one column twice (blank names, Excel's trailing empty columns, aside)."""
    seen: dict[str, int] = {}
    for i, c in enumerate(columns, start=1):
        c = str(c).strip()
        if c and c in seen:
            raise InputError(f"{name}: column {c!r} appears twice in the header (columns {seen[c]} and {i}); "
                             "keep one")
        seen.setdefault(c, i)


def _sharding():
    """`jaxcilia.sharding`, or None while JAX is not imported (no multi-process run without it)."""
    if "jax" not in sys.modules:
        return None
    from . import sharding

    return sharding


def _is_writer() -> bool:
    return (s := _sharding()) is None or s.is_writer()

MARKER = ".jaxcilia-output.json"
_TMP = ".jaxcilia-tmp"
_LOCK = ".jaxcilia-lock"
_held: dict[str, list] = {}  # realpath → [fd, depth]: locks this process holds (reentrant)
_signal: list[int] = []  # the signal that interrupted this run, if any


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived (`signals_raise`); not an `Exception`, so nothing swallows it."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _raise(signum, frame):
    _signal.append(signum)
    if not _holding:
        raise Interrupted(signum)


_holding: list[None] = []  # one entry per `_signals_held` block being run


@contextlib.contextmanager
def _signals_held():
    """Hold SIGINT/SIGTERM's `Interrupted` for the block, one that makes a file and records it
    for its cleanup: a signal in between would leave the file behind. The signal is remembered;
    `check_interrupt`, once the cleanup is in place, raises it."""
    _holding.append(None)
    try:
        yield
    finally:
        _holding.pop()


@contextlib.contextmanager
def signals_raise():
    """Turn SIGINT/SIGTERM into `Interrupted` for the block, so cleanups run (main thread only).

    An `Interrupted` that Python swallows (raised in a gc or weakref callback) is not printed:
    the signal is remembered and `check_interrupt` raises it again before the next commit.
    """
    _signal.clear()
    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread may set handlers; an embedding program keeps its own
        return
    old = {s: signal.signal(s, _raise) for s in (signal.SIGINT, signal.SIGTERM)}
    hook = sys.unraisablehook
    sys.unraisablehook = lambda u: None if isinstance(u.exc_value, Interrupted) else hook(u)
    try:
        yield
    finally:
        sys.unraisablehook = hook
        for s, handler in old.items():
            signal.signal(s, handler)


def check_interrupt():
    """Raise `Interrupted` if a signal came, even one whose exception was swallowed (a gc callback)."""
    if _signal:
        raise Interrupted(_signal[0])


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _real(path) -> pathlib.Path:
    return pathlib.Path(os.path.realpath(os.path.abspath(path)))


def _same(a: pathlib.Path, b: pathlib.Path) -> bool:
    if _real(a) == _real(b):
        return True
    try:
        return os.path.samefile(a, b)  # hard links
    except OSError:
        return False


def same_or_inside(item, folder) -> bool:
    """Whether `item` is `folder` (links and other spellings included) or lies inside it."""
    return _same(pathlib.Path(item), pathlib.Path(folder)) or _real(folder) in _real(item).parents


def refuse_inputs(output, inputs, what: str = "output") -> None:
    """Raise `InputError` if `output` is one of `inputs` or a folder holding one."""
    for item in inputs:
        if item is None:
            continue
        if _same(pathlib.Path(output), pathlib.Path(item)):
            raise InputError(f"{output}: {what} is the input {item}; choose another path")
        if same_or_inside(item, output):
            raise InputError(f"{output}: {what} folder holds the input {item}; choose another folder")


def _make_parents(folder: pathlib.Path) -> list[pathlib.Path]:
    """Create `folder` and its missing parents; return those created (outermost first)."""
    missing = []
    while not folder.exists():
        missing.append(folder)
        folder = folder.parent
    made = []
    try:
        for f in reversed(missing):
            f.mkdir()
            made.append(f)
    except BaseException:
        _remove_empty(made)
        raise
    return made


def _remove_empty(folders):
    for f in reversed(folders):
        with contextlib.suppress(OSError):
            f.rmdir()


def _stale(path: pathlib.Path) -> list[pathlib.Path]:
    """Temporaries of `path` left by a killed run, by our own suffix. Older releases'
    `.NAME.xxxxxxxx.tmp` are left alone: nothing proves that a file so named is ours."""
    pattern = re.compile(rf"\.{re.escape(path.name)}\.[A-Za-z0-9_]{{8}}\.jaxcilia-tmp\Z")
    try:
        names = os.listdir(path.parent)
    except OSError:
        return []
    return [path.parent / n for n in names if pattern.match(n)]


def _clean_stale(path: pathlib.Path):
    for tmp in _stale(path):
        if tmp.is_dir() and not tmp.is_symlink():
            if (tmp / MARKER).is_file():
                shutil.rmtree(tmp, ignore_errors=True)
        else:
            tmp.unlink(missing_ok=True)


_NO_FLOCK = (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL)
"""`flock` errors of a file system that has no such locks (some network and FUSE mounts)."""


def _record() -> str:
    """What a lock file holds: who holds it, so that a stale one can be recognised."""
    return f"jaxcilia-lock pid={os.getpid()} host={socket.gethostname()}\n"


def _holder(lock: pathlib.Path) -> tuple[int, str] | None:
    """(pid, host) of a jaxcilia lock file, or None (not one of ours, unreadable, or an empty one)."""
    try:
        m = re.fullmatch(r"jaxcilia-lock pid=(\d+) host=(\S*)\n", lock.read_text())
    except (OSError, UnicodeDecodeError):
        return None
    return (int(m.group(1)), m.group(2)) if m else None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


def _in_use(path: pathlib.Path, lock: pathlib.Path) -> InputError:
    who = _holder(lock)
    by = f"pid {who[0]} on {who[1]}, " if who else ""
    return InputError(f"{path}: output in use by another jaxcilia run ({by}lock {lock.name})")


def _take_exclusive(path: pathlib.Path, lock: pathlib.Path) -> int:
    """The lock without `flock`: create `lock` exclusively, taking over one whose holder (this
    host, by pid) is gone; a holder on another host is trusted to be alive."""
    for _ in range(3):
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            who = _holder(lock)
            if who is None or who[1] != socket.gethostname() or _alive(who[0]):
                raise _in_use(path, lock) from None
            lock.unlink(missing_ok=True)  # stale: its run was killed
            continue
        return _with_record(fd, lock)
    raise _in_use(path, lock)


def _with_record(fd: int, lock: pathlib.Path) -> int:
    """`fd` of the held, empty `lock` with this run's record written; on a failed write (a full
    disk) the lock is released and its file removed."""
    try:
        os.write(fd, _record().encode())
    except OSError:
        with contextlib.suppress(OSError):
            lock.unlink()
        os.close(fd)
        raise
    return fd


def _take(path: pathlib.Path, lock: pathlib.Path) -> int:
    """An open descriptor of `lock`, held with `flock` (released by the system however the run ends)."""
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise _in_use(path, lock) from None
        except OSError as err:
            os.close(fd)
            if err.errno not in _NO_FLOCK:
                raise
            if os.stat(lock).st_size == 0:  # the empty file we just created
                lock.unlink(missing_ok=True)
            return _take_exclusive(path, lock)
        try:
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            return _with_record(fd, lock)
        os.close(fd)  # the holder removed the lock file as we opened it: take a fresh one


@contextlib.contextmanager
def _locked(path: pathlib.Path):
    """Hold the lock of output `path` (`.NAME.jaxcilia-lock` beside it; reentrant in a process).

    The lock file records its holder's pid and host; one left by a killed run blocks nothing
    (the system released its `flock`; without `flock`, a dead pid on this host marks it stale).
    The parent folders are created if missing and removed again if the block fails.
    """
    if not _is_writer():  # only the writer of a multi-process run touches the target
        yield
        return
    key = str(_real(path))
    if key in _held:
        _held[key][1] += 1
        try:
            yield
        finally:
            _held[key][1] -= 1
        return
    with _signals_held():
        made = _make_parents(path.parent)
    lock = path.parent / f".{path.name}{_LOCK}"
    try:
        try:
            with _signals_held():  # the lock file made and held as one step
                fd = _take(path, lock)
                _held[key] = [fd, 1]
        except OSError as err:  # read-only, no permission, a full disk: name the output, not our lock
            raise type(err)(err.errno, err.strerror, str(path)) from None
        try:
            check_interrupt()
            _clean_stale(path)
            yield
        finally:
            with _signals_held():  # released and removed as one step
                del _held[key]
                with contextlib.suppress(OSError):
                    if _holder(lock) == (os.getpid(), socket.gethostname()):  # never remove a user's file
                        lock.unlink()
                os.close(fd)
            check_interrupt()
    except BaseException:
        _remove_empty(made)
        raise


def owned_files(folder: pathlib.Path) -> list[str] | None:
    """The files jaxcilia wrote in `folder` (its `MARKER`), or None if it is not a jaxcilia folder."""
    try:
        files = json.loads((pathlib.Path(folder) / MARKER).read_text())["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        return None
    return [f for f in files if not pathlib.PurePosixPath(f).is_absolute() and ".." not in f.split("/")]


def _target_problem(path: pathlib.Path, force: bool, folder: bool) -> str | None:
    if not (path.exists() or path.is_symlink()):
        return None
    if folder:
        if not path.is_dir():
            return f"{path}: exists and is not a folder; choose another output folder"
        if not force:
            return f"{path}: output exists; pass --force to overwrite"
        if owned_files(path) is None and any(path.iterdir()):
            return (f"{path}: folder was not written by jaxcilia (no {MARKER}); --force replaces "
                    "only jaxcilia's own outputs: choose a new folder")
        return None
    if path.is_dir():
        return f"{path}: is a folder; give a file name"
    if not force:
        return f"{path}: output exists; pass --force to overwrite"
    return None


def _check_target(path: pathlib.Path, force: bool, folder: bool, agree: bool):
    """Raise the writer's verdict on `path`. With `agree`, every process of a multi-process run
    must call it alike and raises by process 0's verdict; otherwise only the writer looks."""
    problem = _target_problem(path, force, folder) if _is_writer() else None
    if agree and (s := _sharding()) is not None and s.process_count() > 1:
        problem = s.from_writer(problem)
    if problem:
        raise InputError(problem)


def refuse_existing(path: str | os.PathLike, force: bool, folder: bool = False) -> pathlib.Path:
    """Return `path` as a Path; raise `InputError` if it exists and `force` is false, or if it
    is of the wrong kind (a folder for a file, a file or a foreign folder for a folder)."""
    path = pathlib.Path(path)
    _check_target(path, force, folder, agree=not force)  # without force, every process calls it
    return path


@contextlib.contextmanager
def claim(path, force: bool, *, inputs=(), folder: bool = False, what: str = "output"):
    """Hold output `path` for a whole command (see the module docstring); yields it as a Path."""
    path = pathlib.Path(path)
    refuse_inputs(path, inputs, what)
    with _locked(path):
        _check_target(path, force, folder, agree=True)
        yield path


def _side_record(path: pathlib.Path) -> pathlib.Path:
    return path.parent / f".{path.name}.jaxcilia-side.json"


def owned_side_files(path) -> set[str]:
    """Names of the files beside `path` that jaxcilia wrote as its side files (its record), possibly none."""
    try:
        names = json.loads(_side_record(pathlib.Path(path)).read_text())["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return set()
    return {n for n in names if isinstance(n, str) and "/" not in n}


def claim_side_files(path, existing, force: bool, resume: bool = False):
    """Refuse the side files of output `path` (checkpoint data, logs, samples) that are in the way:
    any that jaxcilia did not write (by the record beside `path`), and, unless `force` or
    `resume`, any at all. Call it before writing anything."""
    path, owned = pathlib.Path(path), owned_side_files(path)
    for f in map(pathlib.Path, existing):
        if f.name not in owned or f.is_symlink():
            raise InputError(f"{f}: exists and was not written by jaxcilia; move it away (nothing written)")
        if not (force or resume):
            raise InputError(f"{f}: output exists; pass --force to start afresh (nothing written)")


def record_side_files(path, names) -> None:
    """Add `names` (files beside `path`) to its record of side files, before they are written."""
    path = pathlib.Path(path)
    names = sorted(owned_side_files(path) | {pathlib.Path(n).name for n in names})
    with atomic_file(_side_record(path)) as fh:
        json.dump({"written_by": "jaxcilia", "files": names}, fh, indent=1)


def temporary_beside(path) -> pathlib.Path:
    """A fresh, empty temporary file beside `path`, named as `atomic_file` names its own (so that
    `claim` removes it if a killed run leaves it), for a program that writes the file itself."""
    path = pathlib.Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=_TMP)
    os.close(fd)
    return pathlib.Path(tmp)


def _write_marker(folder: pathlib.Path, files):
    text = json.dumps({"written_by": "jaxcilia", "files": sorted(set(files))}, indent=1)
    tmp = folder / f"{MARKER}.{os.getpid()}{_TMP}"
    tmp.write_text(text + "\n")
    os.replace(tmp, folder / MARKER)


def _named(err: OSError, path: pathlib.Path) -> OSError:
    """`err` naming the output `path` when the failed write did not say which file it was."""
    if (err.filename is None or _TMP in str(err.filename)) and err.errno is not None:
        return type(err)(err.errno, err.strerror or os.strerror(err.errno), str(path))
    return err


@contextlib.contextmanager
def _scratch():
    """Where a process other than the writer of a multi-process run writes: deleted afterwards."""
    with tempfile.TemporaryDirectory(prefix="jaxcilia-scratch-") as scratch:
        yield pathlib.Path(scratch)


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, mode: str = "w"):
    """Open a temporary file beside `path`; rename it onto `path` only if the block succeeds."""
    path = pathlib.Path(path)
    if not _is_writer():
        with _scratch() as scratch, open(scratch / path.name, mode) as fh:
            yield fh
        return
    with _locked(path):
        with _signals_held():
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=_TMP)
            os.close(fd)
        try:
            check_interrupt()
            with open(tmp, mode) as fh:
                yield fh
            os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the user's usual mode
            check_interrupt()
            os.replace(tmp, path)
        except OSError as err:
            pathlib.Path(tmp).unlink(missing_ok=True)
            raise _named(err, path) from None
        except BaseException:
            pathlib.Path(tmp).unlink(missing_ok=True)
            raise


def _files(folder: pathlib.Path) -> list[str]:
    return sorted(
        p.relative_to(folder).as_posix() for p in folder.rglob("*")
        if not p.is_dir() and p.name != MARKER and not p.name.endswith((_TMP, _LOCK))
    )


def _link_in(folder: pathlib.Path, name: str) -> pathlib.Path | None:
    """The first symbolic link on the way from `folder` to `folder/name` (`name` itself included), or None."""
    here = folder
    for part in pathlib.PurePosixPath(name).parts:
        here = here / part
        if here.is_symlink():
            return here
    return None


def _commit_into(tmp: pathlib.Path, path: pathlib.Path, files: list[str]):
    """Move `files` from `tmp` into the existing jaxcilia folder `path`, removing only the files
    it listed before; a file there that jaxcilia did not write refuses the whole commit."""
    old = owned_files(path) or []
    for f in files:
        target = path / f
        if (link := _link_in(path, f)) is not None:
            raise InputError(f"{link}: a link in the way of output {f}, not written by jaxcilia; nothing written")
        parent = target.parent
        while parent != path:
            if parent.exists() and not parent.is_dir():
                raise InputError(f"{parent}: in the way of output {f} and not written by jaxcilia; nothing written")
            parent = parent.parent
        if target.exists() and f not in old:
            raise InputError(f"{target}: exists and was not written by jaxcilia; move it away (nothing written)")
    _write_marker(path, [*old, *files])  # a crash mid-commit leaves every file listed as ours
    for f in files:
        (path / f).parent.mkdir(parents=True, exist_ok=True)
        os.replace(tmp / f, path / f)
    for f in set(old) - set(files):
        target = path / f
        if _link_in(path, f) is None and target.is_file():  # never through, nor of, a link: jaxcilia writes none
            target.unlink()
        parent = target.parent
        while parent != path:  # folders emptied of our files (figures/)
            with contextlib.suppress(OSError):
                parent.rmdir()
            parent = parent.parent
    _write_marker(path, files)


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike, force: bool):
    """Yield a temporary folder beside `path`; its files land in `path` only if the block succeeds.

    A new `path` is the renamed temporary folder; an existing one (with `force`, and only a
    jaxcilia folder) gets the new files and loses the ones jaxcilia wrote there before, nothing
    else. Refused as in `refuse_existing(path, force, folder=True)`, checked before any work.
    """
    path = pathlib.Path(path)
    if not _is_writer():
        _check_target(path, force, True, agree=not force)
        with _scratch() as scratch:
            yield scratch
        return
    with _locked(path):
        _check_target(path, force, True, agree=not force)
        with _signals_held():
            tmp = pathlib.Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=_TMP))
        try:  # a write that fails anywhere in here (the commit too) is reported against `path`
            check_interrupt()
            _write_marker(tmp, [])  # marks the temporary as ours for `_clean_stale`
            yield tmp
            check_interrupt()
            files = _files(tmp)
            problem = _target_problem(path, force, folder=True)  # again, writer only: no collective
            if problem:
                raise InputError(problem)
            if path.exists():
                _commit_into(tmp, path, files)
            else:
                _write_marker(tmp, files)
                os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700
                os.rename(tmp, path)
        except OSError as err:
            raise _named(err, path) from None
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


_scope: list[contextlib.ExitStack] = []


@contextlib.contextmanager
def command_scope():
    """The CLI's scope for `hold`: outputs claimed in it stay locked until the command ends."""
    with contextlib.ExitStack() as stack:
        _scope.append(stack)
        try:
            yield
        finally:
            _scope.pop()


def hold(path, force: bool, *, inputs=(), folder: bool = False, what: str = "output") -> pathlib.Path:
    """`claim(path, ...)` until the end of the current `command_scope` (just its checks outside one)."""
    if not _scope:
        path = pathlib.Path(path)
        refuse_inputs(path, inputs, what)
        return refuse_existing(path, force, folder)
    return _scope[-1].enter_context(claim(path, force, inputs=inputs, folder=folder, what=what))
