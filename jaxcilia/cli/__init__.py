"""The `jaxcilia` command line (docs/contract.md §4): one module per command, registered below.

Start-up is cheap: the command modules import only typer, the standard library and jax-free
jaxcilia modules (`errors`, `_io`, `_progress`, `_plausible`, `_defaults`, `cli._options`); each
command imports what it runs (JAX, numpyro, ArviZ, jax-md) inside its function, so `--help`,
`--version` and a command's own `--help` load none of them.
"""

import errno
import os
import sys
from typing import Annotated

import typer

from .. import _cache, _io
from ..errors import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, EXIT_SIGNAL_BASE, InputError, ProgramFailed
from ..errors import one_line as _one_line
from . import analyze, calibrate, design, dpd, fit, report, simulate

app = typer.Typer(
    name="jaxcilia",
    help="Cilium mechanics from optically trapped tip fluctuations (units: pN, µm, s).",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
simulate_app = typer.Typer(help="Synthetic traces and trajectories from the forward models.", no_args_is_help=True)
app.add_typer(simulate_app, name="simulate")


def _show_version(value: bool):
    if value:
        from .. import __version__

        typer.echo(f"jaxcilia {__version__}")
        raise typer.Exit()


@app.callback()
def _top_level(
    version: Annotated[bool, typer.Option("--version", callback=_show_version, is_eager=True,
                                          help="Print the jaxcilia version and exit.")] = False,
):
    """Cilium mechanics from optically trapped tip fluctuations (units: pN, µm, s)."""


for _module in (analyze, calibrate, fit, design, report, simulate, dpd):
    _module.register(app, simulate_app)  # each defines `register(app, simulate_app)`


def _setup_jax():
    """float64 and the persistent compilation cache (`_cache`), for the JAX a command will import.

    Before JAX is imported this only sets its environment (`JAX_*` variables, read when JAX
    starts), so that a command that needs no JAX never loads it.
    """
    if "jax" not in sys.modules:
        os.environ["JAX_ENABLE_X64"] = "1"
        folder = _cache.cache_dir()
        if folder is not None and ("JAXCILIA_CACHE_DIR" in os.environ or not os.environ.get("JAX_COMPILATION_CACHE_DIR")):
            os.environ["JAX_COMPILATION_CACHE_DIR"] = folder
            os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", str(_cache.MIN_COMPILE_S))
        return
    import jax

    jax.config.update("jax_enable_x64", True)
    _cache.use_persistent_cache()


_SYSTEM_ERRNOS = {errno.ENOSPC: "disk full", errno.EROFS: "read-only", errno.EACCES: "permission denied",
                  errno.EPERM: "permission denied", errno.EDQUOT: "disk quota exceeded",
                  errno.ENOTDIR: "a parent is not a folder", errno.ENAMETOOLONG: "file name too long",
                  errno.ELOOP: "too many levels of links", errno.EISDIR: "is a folder", errno.EFBIG: "file too large"}


def _system_error(err: OSError) -> str | None:
    """One line for a refused write (full disk, read-only, no permission, a path the system cannot
    hold: a parent that is a file, a name too long), or None for other errors."""
    text = _one_line(err)
    if err.errno in _SYSTEM_ERRNOS:
        where = err.filename or "output"
        return f"cannot write {where}: {err.strerror or _SYSTEM_ERRNOS[err.errno]}; nothing written"
    for code, words in ((errno.ENOSPC, "No space left"), (errno.EROFS, "Read-only file system")):
        if words in text:  # HDF5 reports errno only in its message
            return f"cannot write output: {words.lower()} ({text[:200]}); nothing written"
    return None


def _untyped(option):
    if option is not None and getattr(option, "is_flag", False) and option.metavar is None:
        option.metavar = ""
    return option


def _command():
    """`app` as its click command, with plain flags (`--force`, `--help`) shown in --help without
    typer's `<bool>` type."""
    command = typer.main.get_command(app)
    todo = [command]
    while todo:
        cmd = todo.pop()
        todo += getattr(cmd, "commands", {}).values()
        for param in cmd.params:
            _untyped(param)
        cmd.get_help_option = lambda ctx, make=cmd.get_help_option: _untyped(make(ctx))
    return command


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; every failure is one line on stderr (`jaxcilia: error: ...`).

    Exit 2: bad input or option (`InputError`, usage errors); 1: the system refused a write
    (full disk, read-only, no permission), an external program is missing or failed in this
    process (`ProgramFailed`), or an unexpected error (JAXCILIA_DEBUG=1 shows the traceback);
    4: a multi-process run (an mpiexec LAMMPS run included) failed after it started; 130/143:
    interrupted by SIGINT/SIGTERM. Nothing is written on any of these.
    """
    _setup_jax()
    try:
        with _io.signals_raise(), _io.command_scope():
            code = _command()(args=argv, standalone_mode=False)
            _io.check_interrupt()  # a Ctrl-C whose exception a callback swallowed
    except InputError as err:
        print(f"jaxcilia: error: {_one_line(err)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except _io.Interrupted as err:
        print(f"jaxcilia: interrupted ({err}); nothing written", file=sys.stderr)
        return EXIT_SIGNAL_BASE + err.signum
    except ProgramFailed as err:  # LAMMPS or its launcher (exit 1, or 4 once a multi-process run started)
        print(f"jaxcilia: error: {_one_line(err)}", file=sys.stderr)
        return err.exit_code
    except typer.Exit as err:
        return err.exit_code
    except SystemExit as err:
        return err.code if isinstance(err.code, int) else EXIT_FAILED
    except OSError as err:
        line = _system_error(err)
        if line is None or os.environ.get("JAXCILIA_DEBUG"):
            raise
        print(f"jaxcilia: error: {_one_line(line)}", file=sys.stderr)
        return EXIT_FAILED
    except Exception as err:
        code = getattr(err, "exit_code", None)
        if code is not None and hasattr(err, "format_message"):  # click usage errors
            if type(err).__name__ == "NoArgsIsHelpError":
                err.show()
            else:
                print(f"jaxcilia: error: {_one_line(err.format_message())} (see --help)", file=sys.stderr)
            return code
        if code is not None or os.environ.get("JAXCILIA_DEBUG"):
            raise
        print(f"jaxcilia: error: unexpected {type(err).__name__}: {_one_line(err)[:300]} "
              "(JAXCILIA_DEBUG=1 shows the traceback; please report it)", file=sys.stderr)
        return EXIT_FAILED
    return code if isinstance(code, int) else EXIT_OK


if __name__ == "__main__":
    sys.exit(main())  # one device; `python -m jaxcilia` (`__main__.run`) gives one per core
