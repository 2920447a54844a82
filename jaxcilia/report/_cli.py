"""`jaxcilia report DIR`: re-render a report from a saved posterior."""

import pathlib

import typer


def register(app: typer.Typer, simulate_app: typer.Typer) -> None:
    @app.command("report")
    def report_command(
        directory: pathlib.Path = typer.Argument(..., help="a `jaxcilia fit` output directory (posterior.nc, lsq.csv)"),
        output: pathlib.Path = typer.Option(None, "-o", "--output", help="HTML file to write (default DIR/report.html)"),
        force: bool = typer.Option(False, "--force", help="overwrite an existing report"),
    ):
        """Re-render report.html from DIR/posterior.nc and DIR/lsq.csv (exit 3 if that fit had not converged)."""
        from .._io import hold
        from ..inference.fitting import Fit
        from .html import is_own_report

        fit = Fit.load(directory)
        target = output or directory / "report.html"
        in_place = output is None and is_own_report(target)  # re-rendering its own report needs no --force
        hold(target, force or in_place, inputs=[directory / "posterior.nc", directory / "lsq.csv"])
        path = fit.report(target, force=True)
        print(f"wrote {path}")
        if not fit.converged:
            print("NOT CONVERGED: see the report's Diagnostics")
            raise SystemExit(3)  # click returns, not raises, typer.Exit when not standalone
