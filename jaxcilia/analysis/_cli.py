"""`jaxcilia analyze`: trace files or a manifest → cohort CSV (INTERFACES.md)."""

import math
import pathlib
import sys
from typing import Annotated, Optional

import typer

from .._io import atomic_dir, atomic_file, refuse_existing
from ..errors import InputError

EXIT_NOT_CONVERGED = 3


def register(app: typer.Typer, simulate_app: typer.Typer) -> None:
    """Add `analyze` to the `jaxcilia` app."""

    @app.command("analyze")
    def analyze(
        traces: Annotated[
            Optional[list[pathlib.Path]],
            typer.Argument(help="Trace files (.h5, .npz, .csv, .tdms); CSV/TDMS need --manifest."),
        ] = None,
        manifest: Annotated[
            Optional[pathlib.Path],
            typer.Option(help="Manifest CSV: trace_file, cilium_id, treatment, length_um, sample_rate_hz[, ...]."),
        ] = None,
        output: Annotated[pathlib.Path, typer.Option("-o", "--output", help="Cohort CSV to write.")] = ...,
        plots: Annotated[
            Optional[pathlib.Path], typer.Option(help="Folder for per-trace MSD and PSD figures (PNG).")
        ] = None,
        axis: Annotated[
            Optional[str], typer.Option(help="Report MSD∞ of one axis (x or y) instead of the x/y mean.")
        ] = None,
        model: Annotated[str, typer.Option(help="MSD model: overdamped (eq 13) or inertial (eq 3).")] = "overdamped",
        se_method: Annotated[
            str, typer.Option(help="msd_inf_se_um2 from: bootstrap (block bootstrap) or subsets (paper).")
        ] = "bootstrap",
        window_tau: Annotated[float, typer.Option(help="Largest fitted lag, in units of the relaxation time τ.")] = 10.0,
        detrend: Annotated[
            Optional[int], typer.Option(help="Remove a polynomial drift of this degree (0: mean; 1: linear).")
        ] = None,
        f_diode_hz: Annotated[float, typer.Option(help="QPD diode low-pass corner for the PSD fit, Hz.")] = math.inf,
        alpha_diode: Annotated[float, typer.Option(help="Unfiltered fraction α of the diode response.")] = 1.0,
        fit_diode: Annotated[
            bool, typer.Option("--fit-diode", help="Fit f_diode and α in the PSD (start: the values above).")
        ] = False,
        seed: Annotated[int, typer.Option(help="Seed of the bootstrap resampling.")] = 0,
        force: Annotated[bool, typer.Option("--force", help="Overwrite existing outputs.")] = False,
    ):
        """Traces → MSD(τ) → MSD∞ ± se per trace (µm², per axis), with PSD and Allan cross-checks.

        Exit 0 when every fit converged; 3 when the cohort was written but some rows are
        flagged (status ≠ ok, MSD∞ NaN); 2 on bad input (nothing written).
        """
        from .cohort import PSDOptions, analyze_traces
        from .fit import FitOptions

        refuse_existing(output, force)
        if plots is not None:
            refuse_existing(plots, force)
        if not traces and manifest is None:
            raise InputError("analyze: give trace files or --manifest")
        options = FitOptions(model=model, se_method=se_method, window_tau=window_tau, seed=seed)
        psd = PSDOptions(f_diode_hz=f_diode_hz, alpha_diode=alpha_diode, fit_diode=fit_diode)
        kept = [] if plots is not None else None
        table = analyze_traces(
            traces or None, manifest=manifest, axis=axis, options=options, psd_options=psd,
            detrend_degree=detrend, progress=True, keep=kept,
        )
        if plots is not None:
            from .plots import write_trace_figures

            with atomic_dir(plots, force) as tmp:
                write_trace_figures(kept, tmp, model)
        with atomic_file(output) as fh:
            table.to_csv(fh, index=False)
        flagged = table[table["status"] != "ok"]
        for _, row in flagged.iterrows():
            print(f"jaxcilia: warning: {row['trace_file']}: {row['status']}", file=sys.stderr)
        if len(flagged):
            # SystemExit, not typer.Exit: click returns (not raises) Exit codes when not standalone.
            raise SystemExit(EXIT_NOT_CONVERGED)
