"""`jaxcilia design`: what a planned study can identify, or with `--from` which cilium to trap next (`inference.design`)."""

import dataclasses
import math
import pathlib
from typing import Literal, Optional

import typer

from .. import _defaults as D
from .. import _progress
from ._options import K_TRAP, option_error

OPTION = {"groups": "--groups", "reference": "--reference", "n_per_group": "--n-per-group", "k_T_pN_per_um": K_TRAP[0],
          "length_um": "--length-range-um", "length_sigma_um": "--length-sigma-um", "msd_sigma_log": "--msd-sigma-log",
          "duration_s": "--duration-s", "sample_rate_hz": "--sample-rate-hz", "variant": "--model",
          "k_T_calibration_sd_log": "--k-trap-calibration-sd-log", "length_distribution": "--length-range-um"}
"""The option of each `Design` field: a refusal of `inference.design.validate` names the option."""


def _option_name(field: str) -> str:
    return f"option {OPTION[field]}"


def _pair(field: str, text: str) -> tuple[float, float]:
    try:
        a, b = (float(x) for x in text.split(","))
    except ValueError:
        raise option_error("design", f"--{field}", f"{text!r}: two numbers separated by a comma") from None
    return a, b


def _number(option: str, text: str, value: str) -> float:
    try:
        x = float(value)
    except ValueError:
        raise option_error("design", option, f"{text!r}: {value!r} is not a number") from None
    if not (x > 0 and math.isfinite(x)):
        raise option_error("design", option, f"{text!r}: {value} must be positive and finite")
    return x


def _split(option: str, text: str, sep: str, n: int, form: str) -> list[str]:
    parts = text.split(sep)
    if len(parts) != n or not all(p.strip() for p in parts):
        raise option_error("design", option, f"{text!r}: write {form}")
    return [p.strip() for p in parts]


def _check(option: str, text: str, groups: dict, g: str, p: str) -> None:
    if g not in groups:
        raise option_error("design", option, f"{text!r}: no group {g!r} (have {', '.join(groups)})")
    if p not in groups[g]:
        raise option_error("design", option, f"{text!r}: no parameter {p!r} (have {', '.join(groups[g])})")


def true_values(names: list[str], reference: str, parameters, defaults, truths: list[str], effects: list[str]) -> dict:
    """Each group's true values: `defaults(group, parameter)`, then `--truth GROUP:NAME=VALUE`, then
    `--effect GROUP:PARAMETER:FACTOR` (truth = the reference's value × FACTOR)."""
    out = {g: {p: defaults(g, p) for p in parameters} for g in names}
    for text in truths:
        where, value = _split("--truth", text, "=", 2, "GROUP:NAME=VALUE, e.g. untreated:theta_bb_um4_per_pN=1e-3")
        g, p = _split("--truth", where, ":", 2, "GROUP:NAME=VALUE, e.g. untreated:theta_bb_um4_per_pN=1e-3")
        _check("--truth", text, out, g, p)
        out[g][p] = _number("--truth", text, value)
    for text in effects:
        g, p, f = _split("--effect", text, ":", 3, "GROUP:PARAMETER:FACTOR, e.g. taxol:G_over_Ez:0.5")
        _check("--effect", text, out, g, p)
        out[g][p] = out[reference][p] * _number("--effect", text, f)
    return out


def _groups(text: str, reference: Optional[str]) -> tuple[list[str], str]:
    from .. import _plausible

    names = [g.strip() for g in text.split(",") if g.strip()]
    if not names:
        raise option_error("design", "--groups", "at least one group")
    if len(set(names)) < len(names):
        dup = next(g for g in names if names.count(g) > 1)
        raise option_error("design", "--groups", f"group {dup!r} is named twice")
    _plausible.distinct_labels("design: option --groups", "group", names)
    if reference is not None and reference not in names:
        raise option_error("design", "--reference", f"{reference!r} is not one of --groups ({', '.join(names)})")
    return names, reference or names[0]


def _counts(text: str) -> list[int]:
    try:
        counts = [int(x) for x in text.split(",")]
    except ValueError:
        raise option_error("design", "--sweep-n-per-group", f"{text!r}: whole numbers separated by commas") from None
    if len(set(counts)) < len(counts):
        raise option_error("design", "--sweep-n-per-group", f"{text!r}: a count is named twice")
    return sorted(counts)


def _targets(texts: list[str]) -> list[tuple[str, str]]:
    if not texts:
        raise option_error("design", "--target", "name at least one, e.g. --target taxol:G_over_Ez")
    return [tuple(_split("--target", t, ":", 2, "GROUP:PARAMETER (all:k_T_pN_per_um for the trap)")) for t in texts]


def register(app: typer.Typer, simulate_app: typer.Typer) -> None:
    @app.command("design")
    def design_command(
        output: pathlib.Path = typer.Option(..., "-o", "--output", help="output CSV (one row per parameter and contrast, or per candidate with --from)"),
        groups: str = typer.Option("untreated,taxol,hif_inhibitor", "--groups", help="groups, any names (the paper's take its values, docs/science.md §6; others the untreated ones)"),
        reference: Optional[str] = typer.Option(None, "--reference", help="the contrasts' reference group (default: the first)"),
        truth: list[str] = typer.Option([], "--truth", help="GROUP:NAME=VALUE, a group's true value of a parameter, any group (repeatable)"),
        n_per_group: int = typer.Option(25, "--n-per-group", help="cilia per group (at least 3, as fit)"),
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
        from_fit: Optional[pathlib.Path] = typer.Option(None, "--from", help="a fit's folder: rank the next cilium to trap (sequential design)"),
        target: list[str] = typer.Option([], "--target", help="with --from: GROUP:PARAMETER to learn about (repeatable)"),
        candidate_k_T: list[float] = typer.Option([], "--candidate-k-trap-pn-per-um", help="with --from: trap stiffnesses to consider, pN/µm (default: the fit's)"),
        candidate_duration: list[float] = typer.Option([], "--candidate-duration-s", help="with --from: recording times to consider, s"),
        overhead_s: float = typer.Option(300.0, "--overhead-s", help="with --from: lab time to find and trap a cilium, s"),
        sweep: Optional[str] = typer.Option(None, "--sweep-n-per-group", help="N1,N2,…: the table at each cilia-per-group count (one call)"),
        figure: Optional[pathlib.Path] = typer.Option(None, "--figure", help="with --sweep-n-per-group: a PNG of contraction and P(detect) against the count"),
        force: bool = typer.Option(False, "--force", help="overwrite an existing output file"),
    ):
        """Expected posterior sd (log), contraction and verdict per parameter, and P(detect) per contrast, of a planned study."""
        from .._io import atomic_file, refuse_existing

        refuse_existing(output, force)
        counts = _counts(sweep) if sweep is not None else None
        if figure is not None:
            if counts is None:
                raise option_error("design", "--figure", "needs --sweep-n-per-group")
            refuse_existing(figure, force)
        if from_fit is not None:
            return _next(output, from_fit, _targets(target), candidate_k_T, candidate_duration, overhead_s,
                         k_T_calibration_sd_log)
        names, ref = _groups(groups, reference)
        lengths = _pair("length-range-um", length_range)

        from ..inference import design as DS
        from ..inference import population
        from ..inference.model import PRIORS
        from ..inference.synthetic import PAPER_VALUES

        variant = population.get_variant(model)

        def default(g, p):
            return PAPER_VALUES.get(g, PAPER_VALUES["untreated"]).get(p, PRIORS[p].median)

        truths = true_values(names, ref, variant.parameters, default, truth, effect)
        d = DS.Design(groups=truths, n_per_group=n_per_group, k_T_pN_per_um=k_T, length_um=lengths,
                      length_sigma_um=length_sigma_um, msd_sigma_log=msd_sigma_log, duration_s=duration_s,
                      sample_rate_hz=sample_rate_hz, variant=model, reference=ref, k_T_calibration_sd_log=k_T_calibration_sd_log)
        for n in counts or (n_per_group,):
            DS.validate(dataclasses.replace(d, n_per_group=n), name=lambda f: _option_name(f) if counts is None or
                        f != "n_per_group" else "option --sweep-n-per-group")
        with _progress.bar(None, f"design ({method})", unit="step") as b:
            b.set_postfix_str(f"{len(names)} groups × {','.join(map(str, counts or (n_per_group,)))} cilia, {model}")
            table = DS.design(d, method=method) if counts is None else DS.sweep(d, counts, method=method)
        with atomic_file(output, "w") as fh:
            table.to_csv(fh, index=False)
        if figure is not None:
            from ..report.figures import design_sweep_figure

            with atomic_file(figure, "wb") as fh:
                design_sweep_figure(table).savefig(fh, format="png", dpi=110)
            _progress.wrote(str(figure))
        params = table[~table.parameter.str.startswith("ratio_vs_")]
        verdicts = params.verdict.str.split(":").str[0].value_counts()
        _progress.wrote(f"{output}: {len(params)} parameter rows, " + ", ".join(f"{n} {v}" for v, n in verdicts.items()))


def _next(output, folder, targets, ks, durations, overhead_s, sd_cal) -> None:
    """`design --from FIT_DIR`: the candidates ranked by expected gain on the targets, and the stop rule."""
    from .._io import atomic_file
    from ..errors import InputError
    from ..inference.design import next_measurement
    from ..report import load

    for k in ks:
        _number("--candidate-k-trap-pn-per-um", str(k), str(k))
    if ks and sd_cal is None:
        raise option_error("design", "--candidate-k-trap-pn-per-um", "needs --k-trap-calibration-sd-log (another "
                           "trap stiffness is a new k_T, known only through its calibration)")
    for T in durations:
        _number("--candidate-duration-s", str(T), str(T))
    if not (overhead_s >= 0 and math.isfinite(overhead_s)):
        raise option_error("design", "--overhead-s", f"{overhead_s:g}: must be ≥ 0 s")
    fit = load(folder)
    try:
        table, stop = next_measurement(fit, targets, k_T_pN_per_um=ks or None, durations_s=durations or (None,),
                                       overhead_s=overhead_s, k_T_calibration_sd_log=sd_cal)
    except InputError as err:
        if "target" in err.message:
            raise option_error("design", "--target", err.message) from None
        raise
    with atomic_file(output, "w") as fh:
        table.to_csv(fh, index=False)
    _progress.wrote(f"{output}: {len(table)} candidates; {stop['message']}")
