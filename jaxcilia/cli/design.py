"""`jaxcilia design`: what a planned study can identify (`inference.design`)."""

import pathlib
from typing import Literal

import typer

from .. import _defaults as D
from .. import _progress
from ._options import K_TRAP, option_error


def _pair(field: str, text: str) -> tuple[float, float]:
    try:
        a, b = (float(x) for x in text.split(","))
    except ValueError:
        raise option_error("design", f"--{field}", f"{text!r}: two numbers separated by a comma") from None
    return a, b


def _effects(groups: dict, reference: str, effects: list[str]) -> dict:
    """Apply GROUP:PARAMETER:FACTOR (truth = reference's value × factor) to the true values."""
    out = {g: dict(v) for g, v in groups.items()}
    for text in effects:
        parts = text.split(":")
        if len(parts) != 3:
            raise option_error("design", "--effect", f"{text!r}: write GROUP:PARAMETER:FACTOR, e.g. taxol:G_over_Ez:0.5")
        g, p, f = parts
        if g not in out:
            raise option_error("design", "--effect", f"{text!r}: no group {g!r} (have {', '.join(out)})")
        if p not in out[reference]:
            raise option_error("design", "--effect", f"{text!r}: no parameter {p!r} (have {', '.join(out[reference])})")
        try:
            factor = float(f)
        except ValueError:
            raise option_error("design", "--effect", f"{text!r}: FACTOR must be a number") from None
        out[g][p] = out[reference][p] * factor
    return out


def register(app: typer.Typer, simulate_app: typer.Typer) -> None:
    @app.command("design")
    def design_command(
        output: pathlib.Path = typer.Option(..., "-o", "--output", help="output CSV (one row per parameter and contrast)"),
        groups: str = typer.Option("untreated,taxol,hif_inhibitor", "--groups", help="groups, reference first (true values: the paper's, docs/science.md §6)"),
        n_per_group: int = typer.Option(25, "--n-per-group", help="cilia per group"),
        k_T: float = typer.Option(D.K_T_PN_PER_UM, *K_TRAP, help="trap stiffness k_T, pN/µm"),
        length_range: str = typer.Option("2,10", "--length-range-um", help="uniform length range LOW,HIGH, µm"),
        length_sigma_um: float = typer.Option(0.3, "--length-sigma-um", help="length measurement error σ_L, µm"),
        msd_sigma_log: float = typer.Option(0.1, "--msd-sigma-log", help="relative MSD∞ error beyond the recording statistics"),
        duration_s: float = typer.Option(None, "--duration-s", help="recording time per cilium, s (adds the analysis' error model)"),
        sample_rate_hz: float = typer.Option(1e4, "--sample-rate-hz", help="samples per second"),
        model: Literal["classical", "generalized", "shell", "shell-bb"] = typer.Option("shell-bb", "--model", help="model variant"),
        effect: list[str] = typer.Option([], "--effect", help="GROUP:PARAMETER:FACTOR, the treated truth = reference × FACTOR (repeatable)"),
        k_T_calibration_sd_log: float = typer.Option(None, "--k-trap-calibration-sd-log", "--k-T-calibration-sd-log", help="sd of log k_T from a bead calibration"),
        method: Literal["grid", "laplace"] = typer.Option("grid", "--method", help="grid (validated against NUTS) or laplace (fast, optimistic)"),
        force: bool = typer.Option(False, "--force", help="overwrite an existing output file"),
    ):
        """Expected posterior sd (log), contraction and verdict per parameter, and P(detect) per contrast, of a planned study."""
        from .._io import atomic_file, refuse_existing

        refuse_existing(output, force)  # before JAX
        from ..inference import design as D
        from ..inference import population
        from ..inference.synthetic import PAPER_VALUES

        names = [g.strip() for g in groups.split(",") if g.strip()]
        if not names:
            raise option_error("design", "--groups", "at least one group")
        unknown = [g for g in names if g not in PAPER_VALUES]
        if unknown and set(population.get_variant(model).parameters) <= {p for v in PAPER_VALUES.values() for p in v}:
            raise option_error("design", "--groups", f"no assumed true values for {unknown[0]!r}; known: {', '.join(PAPER_VALUES)} "
                             "(use jc.design in Python for other groups)")
        truth = _effects({g: PAPER_VALUES[g] for g in names}, names[0], effect)
        d = D.Design(groups=truth, n_per_group=n_per_group, k_T_pN_per_um=k_T, length_um=_pair("length-range-um", length_range),
                     length_sigma_um=length_sigma_um, msd_sigma_log=msd_sigma_log, duration_s=duration_s,
                     sample_rate_hz=sample_rate_hz, variant=model, reference=names[0], k_T_calibration_sd_log=k_T_calibration_sd_log)
        with _progress.bar(None, f"design ({method})", unit="step") as b:
            b.set_postfix_str(f"{len(names)} groups × {n_per_group} cilia, {model}")
            table = D.design(d, method=method)
        with atomic_file(output, "w") as fh:
            table.to_csv(fh, index=False)
        params = table[~table.parameter.str.startswith("ratio_vs_")]
        counts = params.verdict.str.split(":").str[0].value_counts()
        _progress.wrote(f"{output}: {len(params)} parameters, " + ", ".join(f"{n} {v}" for v, n in counts.items()))
