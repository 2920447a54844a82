"""The `jaxcilia` command line (INTERFACES.md). Each subpackage registers its own commands."""

import importlib
import os
import sys

import typer

from .errors import InputError

app = typer.Typer(
    name="jaxcilia",
    help="Cilium mechanics from optically trapped tip fluctuations (units: pN, µm, s).",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
simulate_app = typer.Typer(help="Synthetic traces and trajectories from the forward models.", no_args_is_help=True)
app.add_typer(simulate_app, name="simulate")

# Modules that define `register(app, simulate_app)`.
_COMMAND_MODULES: list[str] = ["jaxcilia.analysis._cli", "jaxcilia.inference._cli", "jaxcilia.inference._design_cli", "jaxcilia.report._cli", "jaxcilia.solvers._cli", "jaxcilia.cgmodel._cli"]


def _setup_jax():
    import jax

    jax.config.update("jax_enable_x64", True)
    cache = os.environ.get("JAXCILIA_CACHE_DIR")
    if cache is None and jax.config.jax_compilation_cache_dir:
        return  # the embedding program (e.g. the test suite) chose a cache already
    cache = cache or os.path.join(os.path.expanduser("~"), ".cache", "jaxcilia", "jax")
    jax.config.update("jax_compilation_cache_dir", cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


for _name in _COMMAND_MODULES:
    importlib.import_module(_name).register(app, simulate_app)


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; an `InputError` becomes one line on stderr and exit status 2."""
    _setup_jax()
    try:
        code = app(args=argv, standalone_mode=False)
    except InputError as err:
        print(f"jaxcilia: error: {err}", file=sys.stderr)
        return 2
    except typer.Exit as err:
        return err.exit_code
    except SystemExit as err:
        return err.code if isinstance(err.code, int) else 1
    except Exception as err:  # click usage errors carry their own exit code
        code = getattr(err, "exit_code", None)
        if code is None:
            raise
        if hasattr(err, "show"):
            err.show()
        return code
    return code if isinstance(code, int) else 0


if __name__ == "__main__":
    sys.exit(main())  # one device; `python -m jaxcilia` (`__main__.run`) gives one per core
