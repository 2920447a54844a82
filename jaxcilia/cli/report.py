"""`jaxcilia report DIR`: re-render a report from a saved posterior."""

import pathlib
import sys

import typer

from ..errors import EXIT_NOT_CONVERGED
from ._options import at_options


def register(app: typer.Typer, simulate_app: typer.Typer) -> None:
    @app.command("report")
    def report_command(
        directory: pathlib.Path = typer.Argument(..., help="a `jaxcilia fit` output directory (posterior.nc, lsq.csv)"),
        output: pathlib.Path = typer.Option(None, "-o", "--output", help="HTML file to write (default DIR/report.html)"),
        reference_length_um: float = typer.Option(
            None, "--reference-length-um", help="length at which the cilium's k_cil, EI and L_p are reported, µm (default: the fit's)"),
        force: bool = typer.Option(False, "--force", help="overwrite an existing report"),
    ):
        """Re-render report.html from DIR/posterior.nc and DIR/lsq.csv (exit 3 if that fit had not converged)."""
        import dataclasses

        from .._io import hold
        from ..report._files import fit_files, is_own_report

        inputs = fit_files(directory)  # the checks first, before JAX
        target = output or directory / "report.html"
        in_place = output is None and is_own_report(target)  # re-rendering its own report needs no --force
        hold(target, force or in_place, inputs=inputs)
        from ..report.html import stiffness_sentences, write_report
        from ..report.outputs import load

        fit = load(directory)
        if reference_length_um is not None:
            with at_options("report", {"reference_length_um": "--reference-length-um"}):
                fit = dataclasses.replace(fit, reference_length_um=reference_length_um)
        path = write_report(fit, target, force=True)
        for line in stiffness_sentences(fit):
            print(line)
        print(f"wrote {path}")
        if not fit.converged:
            print("NOT CONVERGED: see the report's Diagnostics", file=sys.stderr)
            raise SystemExit(EXIT_NOT_CONVERGED)  # click returns, not raises, typer.Exit when not standalone
