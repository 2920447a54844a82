"""`jaxcilia fit` and `jaxcilia demo` (docs/contract.md §4).

Progress (one line per model, a bar per sampler run), warnings and NOT CONVERGED go to stderr;
the lines naming what was written, and the answer sentences, to stdout.
"""

import contextlib
import pathlib
import sys
import warnings

import typing

import typer

from ..data import path as bundled_data
from ..errors import EXIT_NOT_CONVERGED
from ._options import at_options, option_error

DATA_DIR = bundled_data()
MODELS = ("classical", "generalized", "shell", "shell-bb", "shell-drive")  # = tuple(population.VARIANTS), without importing jax
"""`population.VARIANTS` (not imported here: `--help` must not import JAX; a test checks they agree)."""
LIKELIHOODS = ("se+extra", "fraction")
"""`noise.LIKELIHOODS` (likewise)."""
DATA = ("msd", "spectra")
"""`inference.observations.DATA` (likewise)."""
LENGTHS = ("integrate", "sample")
"""`inference.model.LENGTH_MODES` (likewise)."""
FIT_OPTIONS = {"data": "--data", "spectra": "--spectra", "model": "--model", "noise": "--likelihood", "likelihood": "--likelihood", "msd_error": "--msd-error",
               "length_sigma_um": "--length-sigma-um", "session_effect": "--session-effect",
               "reference_length_um": "--reference-length-um", "chains": "--chains", "warmup": "--warmup",
               "samples": "--samples", "seed": "--seed", "lengths": "--lengths"}
"""`fit`'s arguments (`InputError.where`) → the option that sets each (`at_options`)."""


def _msd_error(text):
    """A numeric `--msd-error` checked without JAX (a refusal in a second); its names are parsed,
    like the number again, by `fit` (`inference.noise.parse_noise`)."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        return text
    if not value > 0:
        raise option_error("fit", "--msd-error", f"{text!r}: must be positive")
    return value


@contextlib.contextmanager
def warnings_to_stderr():
    """Python warnings as one line `jaxcilia: warning: …` on stderr (`_progress.warn`, not the file:line form)."""
    from .._progress import warn

    previous = warnings.showwarning
    warnings.showwarning = lambda message, *args, **kwargs: warn(str(message))
    try:
        yield
    finally:
        warnings.showwarning = previous


def finish(fit, out: pathlib.Path, files=("report.html", "summary.csv", "posterior.nc", "lsq.csv", "figures/")):
    """The answer sentences and the written files on stdout; NOT CONVERGED on stderr (exit 3)."""
    from ..report.html import stiffness_sentences

    for line in stiffness_sentences(fit):
        print(line)
    for name in files:
        print(f"wrote {out / name}")
    if not fit.converged:
        failed = "; ".join(c.text for c in fit.checks if not c.passed)
        print(f"NOT CONVERGED: {failed}", file=sys.stderr)
        raise SystemExit(EXIT_NOT_CONVERGED)  # click returns, not raises, typer.Exit when not standalone


def register(app: typer.Typer, simulate_app: typer.Typer) -> None:
    @app.command("fit")
    def fit_command(
        cohort: pathlib.Path = typer.Argument(..., help="cohort.csv: cilium_id, treatment, length_um (µm), msd_inf_um2 (µm², per axis), msd_inf_se_um2, session, ..."),
        output: pathlib.Path = typer.Option(..., "-o", "--output", help="output directory"),
        model: typing.Literal[MODELS] = typer.Option("shell-bb", "--model", help="structural model (eqs 1a, 1b, 5–6, 5–7; shell-drive: docs/basal_body.md)"),
        reference: str = typer.Option("untreated", "--reference", help="group the contrasts are taken against"),
        chains: int = typer.Option(4, "--chains", help="NUTS chains"),
        warmup: int = typer.Option(1000, "--warmup", help="warmup iterations per chain"),
        samples: int = typer.Option(1000, "--samples", help="posterior draws per chain"),
        seed: int = typer.Option(0, "--seed", help="random seed"),
        likelihood: typing.Literal[LIKELIHOODS] = typer.Option(
            None, "--likelihood",
            help="se+extra (default: each row's msd_inf_se_um2 plus a learnt extra scatter σ_extra, µm²) | "
                 "fraction (log-normal, σ from --msd-error)"),
        msd_error: str = typer.Option(
            None, "--msd-error",
            help="with --likelihood fraction (implied when given alone): σ of log MSD∞ (0.1 = 10 %), 'learn', or 'se'"),
        prior: list[str] = typer.Option(
            None, "--prior",
            help="replace a prior, repeatable: NAME=lognormal(median,sigma_log) for k_T_pN_per_um, G_over_Ez, "
                 "theta_bb_um4_per_pN, msd_bb_um2, EI_pN_um2, J_pN_um_per_rad, msd_sigma_log (and, with --data spectra, "
                 "gamma0_pN_s_per_um2, tau_bb_s); NAME=halfnormal(scale) for "
                 "msd_extra_sd_um2 (µm²), session_sd_log_k_T"),
        calibration: pathlib.Path = typer.Option(
            None, "--calibration",
            help="calibration.csv from `jaxcilia calibrate` (session, k_T_pN_per_um, k_T_se_pN_per_um): a prior on k_T per session"),
        reference_length_um: float = typer.Option(
            None, "--reference-length-um", help="length at which the cilium's k_cil, EI and L_p are reported, µm (default: median length)"),
        length_sigma_um: float = typer.Option(0.3, "--length-sigma-um", help="length measurement error σ_L, µm"),
        session_effect: bool = typer.Option(False, "--session-effect", help="per-session trap-stiffness random effect"),
        pooling: bool = typer.Option(False, "--pooling", help="partial pooling of per-group log parameters"),
        compare: bool = typer.Option(False, "--compare/--no-compare", help="also fit the other four variants for the PSIS-LOO comparison (default: the chosen --model only)"),
        progress: bool = typer.Option(True, "--progress/--quiet", help="progress lines and bars on stderr"),
        force: bool = typer.Option(False, "--force", help="overwrite an existing output directory"),
        data: typing.Literal[DATA] = typer.Option(
            "msd", "--data", help="msd: each cilium's MSD∞ | spectra: each cilium's spectrum (the sidecar of analyze; "
                                  "docs/science.md §8.6)"),
        spectra: pathlib.Path = typer.Option(
            None, "--spectra", help="with --data spectra: the sidecar (default COHORT.spectra.h5 beside the cohort)"),
        lengths: typing.Literal[LENGTHS] = typer.Option(
            "sample", "--lengths", help="sample: each cilium's true length sampled by NUTS | integrate: integrated out "
                                        "of the sampler by quadrature, drawn afterwards (docs/science.md §8.2)"),
    ):
        """Per-group posteriors of the cilium's stiffness (k_cil, EI, L_p at a reference length), of
        k_T (pN/µm), θ_bb (µm⁴/pN), G/E_z; contrasts vs the reference; least squares; report.

        Exit 0 when converged, 3 when the run finished but failed its convergence checks.
        """
        from .._io import hold

        # jax-free checks first (a refusal in about a second): the output, then the cohort's rows and --reference
        hold(output, force, inputs=[cohort, *([calibration] if calibration else [])], folder=True)
        msd_error = _msd_error(msd_error)
        from ..inference.cohort import MIN_PER_GROUP_FIT, read_cohort  # pandas, no JAX

        table = read_cohort(cohort, reference, min_per_group=MIN_PER_GROUP_FIT)
        from ..inference.observations import parse_data  # h5py, no JAX

        with at_options("fit", FIT_OPTIONS):
            kind = parse_data(data)
            sidecar = kind.spectra(cohort, spectra, table.cilium_ids)
        if sidecar is not None:
            return _fit_spectra(table, kind, sidecar, output, force, progress, reference=reference, chains=chains,
                                warmup=warmup, samples=samples, seed=seed, msd_error=msd_error, model=model,
                                length_sigma_um=length_sigma_um, session_effect=session_effect, pooling=pooling,
                                compare=compare, likelihood=likelihood, priors=prior or None, calibration=calibration,
                                reference_length_um=reference_length_um)
        from ..inference.fitting import fit
        from ..report import save

        with warnings_to_stderr(), at_options("fit", FIT_OPTIONS):
            result = fit(
                table, model, reference=reference, chains=chains, warmup=warmup, samples=samples, seed=seed,
                msd_error=msd_error, length_sigma_um=length_sigma_um, session_effect=session_effect,
                pooling=pooling, compare=compare, likelihood=likelihood, priors=prior or None, calibration=calibration,
                reference_length_um=reference_length_um, progress_bar=progress, lengths=lengths,
            )
            if progress:
                print(f"writing {output} (report, figures, posterior.nc)", file=sys.stderr, flush=True)
            save(result, output, force=force)
        finish(result, output)

    def _fit_spectra(table, kind, sidecar, output, force, progress, *, model, **options):
        """`fit --data spectra`: the spectral fit, its folder (docs/contract.md §5.1.1) and sentences."""
        from ..inference.fitting import fit
        from ..report.spectral import save_spectral, spectral_sentences

        with warnings_to_stderr(), at_options("fit", FIT_OPTIONS):
            result = fit(table, model, data=kind, spectra=sidecar, progress_bar=progress, **options)
            written = save_spectral(result, output, force=force)
        for line in spectral_sentences(result):
            print(line)
        for path in written:
            print(f"wrote {path}")
        if not result.converged:
            print(f"NOT CONVERGED: {'; '.join(c.text for c in result.checks if not c.passed)}", file=sys.stderr)
            raise SystemExit(EXIT_NOT_CONVERGED)

    @app.command("demo")
    def demo_command(
        output: pathlib.Path = typer.Option(pathlib.Path("demo_out"), "-o", "--output", help="output directory"),
        data: pathlib.Path = typer.Option(DATA_DIR / "traces", "--data", help="folder of raw trace files (.h5)"),
        warmup: int = typer.Option(1000, "--warmup", help="warmup iterations per chain"),
        samples: int = typer.Option(1000, "--samples", help="posterior draws per chain"),
        chains: int = typer.Option(4, "--chains", help="NUTS chains"),
        seed: int = typer.Option(0, "--seed", help="random seed"),
        compare: bool = typer.Option(False, "--compare/--no-compare", help="also fit the other four variants for the PSIS-LOO comparison (default: shell-bb only)"),
        force: bool = typer.Option(False, "--force", help="overwrite an existing output directory"),
    ):
        """The main job on the bundled SYNTHETIC data: raw QPD traces → cohort → fit → report."""
        from .._io import hold

        hold(output, force, inputs=[data], folder=True)  # before JAX; `run_demo` holds it again (reentrant)
        from ..pipeline import run_demo

        with warnings_to_stderr():
            result = run_demo(output, data, warmup=warmup, samples=samples, chains=chains, seed=seed, compare=compare,
                              force=force)
        finish(result, output, files=("cohort.csv", "report.html", "summary.csv", "posterior.nc", "lsq.csv", "figures/"))
