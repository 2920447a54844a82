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
        redraw: bool = typer.Option(False, "--redraw", help="draw the figures again even when DIR/figures holds those drawn for this fit"),
        force: bool = typer.Option(False, "--force", help="overwrite an existing report"),
    ):
        """Re-render report.html from DIR/posterior.nc and DIR/lsq.csv, with DIR/figures as saved when they are
        those drawn for this fit at this reference length (exit 3 if that fit had not converged)."""
        from .._io import hold
        from ..report._files import fit_files, is_own_report

        inputs = fit_files(directory)  # the checks first, before JAX
        target = output or directory / "report.html"
        in_place = output is None and is_own_report(target)  # re-rendering its own report needs no --force
        hold(target, force or in_place, inputs=inputs)
        from ..report.html import stiffness_sentences
        from ..report.outputs import rerender

        with at_options("report", {"reference_length_um": "--reference-length-um"}):
            fit = rerender(directory, target, reference_length_um=reference_length_um, redraw=redraw)
        for line in stiffness_sentences(fit):
            print(line)
        print(f"wrote {target}")
        if not fit.converged:
            print("NOT CONVERGED: see the report's Diagnostics", file=sys.stderr)
            raise SystemExit(EXIT_NOT_CONVERGED)  # click returns, not raises, typer.Exit when not standalone
