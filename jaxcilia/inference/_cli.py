"""`jaxcilia fit` and `jaxcilia demo` (docs/contract.md §4)."""

import pathlib

import typer

from ..data import path as bundled_data
from ..errors import InputError

NOT_CONVERGED_EXIT = 3
DATA_DIR = bundled_data()


def _msd_error(text: str):
    if text in ("learn", "se"):
        return text
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"--msd-error {text!r}: a positive number (σ of log MSD∞), 'learn' or 'se'") from None
    if not value > 0:
        raise InputError(f"--msd-error {text!r}: must be positive")
    return value


def _finish(fit, out: pathlib.Path):
    print(f"wrote {out}/report.html, summary.csv, posterior.nc, lsq.csv, figures/")
    if not fit.converged:
        failed = "; ".join(c.text for c in fit.checks if not c.passed)
        print(f"NOT CONVERGED: {failed}")
        raise SystemExit(NOT_CONVERGED_EXIT)  # click returns, not raises, typer.Exit when not standalone


def register(app: typer.Typer, simulate_app: typer.Typer) -> None:
    @app.command("fit")
    def fit_command(
        cohort: pathlib.Path = typer.Argument(..., help="cohort.csv: cilium_id, treatment, length_um (µm), msd_inf_um2 (µm², per axis), ..."),
        output: pathlib.Path = typer.Option(..., "-o", "--output", help="output directory"),
        model: str = typer.Option("shell-bb", "--model", help="classical | generalized | shell | shell-bb"),
        reference: str = typer.Option("untreated", "--reference", help="group the contrasts are taken against"),
        chains: int = typer.Option(4, "--chains", help="NUTS chains"),
        warmup: int = typer.Option(1000, "--warmup", help="warmup iterations per chain"),
        samples: int = typer.Option(1000, "--samples", help="posterior draws per chain"),
        seed: int = typer.Option(0, "--seed", help="random seed"),
        msd_error: str = typer.Option("0.1", "--msd-error", help="σ of log MSD∞ (0.1 = 10 %), 'learn', or 'se' (per-row msd_inf_se_um2)"),
        length_sigma_um: float = typer.Option(0.3, "--length-sigma-um", help="length measurement error σ_L, µm"),
        session_effect: bool = typer.Option(False, "--session-effect", help="per-session trap-stiffness random effect"),
        pooling: bool = typer.Option(False, "--pooling", help="partial pooling of per-group log parameters"),
        compare: bool = typer.Option(True, "--compare/--no-compare", help="also fit the other variants for PSIS-LOO"),
        force: bool = typer.Option(False, "--force", help="overwrite an existing output directory"),
    ):
        """Per-group posteriors of k_T (pN/µm), θ_bb (µm⁴/pN), G/E_z + least squares + report.

        Exit 0 when converged, 3 when the run finished but failed its convergence checks.
        """
        from .._io import hold
        from .fitting import fit

        hold(output, force, inputs=[cohort], folder=True)
        result = fit(
            cohort, model, reference=reference, chains=chains, warmup=warmup, samples=samples, seed=seed,
            msd_error=_msd_error(msd_error), length_sigma_um=length_sigma_um, session_effect=session_effect,
            pooling=pooling, compare=compare,
        )
        result.save(output, force=force)
        _finish(result, output)

    @app.command("demo")
    def demo_command(
        output: pathlib.Path = typer.Option(pathlib.Path("demo_out"), "-o", "--output", help="output directory"),
        data: pathlib.Path = typer.Option(DATA_DIR / "traces", "--data", help="folder of raw trace files (.h5)"),
        warmup: int = typer.Option(500, "--warmup", help="warmup iterations per chain"),
        samples: int = typer.Option(500, "--samples", help="posterior draws per chain"),
        chains: int = typer.Option(4, "--chains", help="NUTS chains"),
        seed: int = typer.Option(0, "--seed", help="random seed"),
        compare: bool = typer.Option(True, "--compare/--no-compare", help="also fit the other variants for PSIS-LOO"),
        force: bool = typer.Option(False, "--force", help="overwrite an existing output directory"),
    ):
        """The main job on the bundled SYNTHETIC data: raw QPD traces → cohort → fit → report."""
        from .demo import run_demo

        result = run_demo(output, data, warmup=warmup, samples=samples, chains=chains, seed=seed, compare=compare, force=force)
        _finish(result, output)
