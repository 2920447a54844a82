"""`fit`: per-treatment posteriors, least squares and model comparison of a cohort.

`fit(cohort)` validates its settings, runs the paper's least-squares protocol (`lsq`), samples
the numpyro model (`model.cohort_model`) with NUTS (`posterior.sample_posterior`: prior and
posterior predictive draws, pointwise log-likelihoods) and — with `compare=True` — samples
the other variants for a PSIS-LOO comparison. The returned `Fit` (`result`) holds everything
needed to write and re-render the outputs of docs/contract.md §5.1 (`jaxcilia.report.save`;
`jaxcilia.report.load` reads them back). What the fit answers — the cilium's own stiffness per
group and the contrasts — is `Fit.cilium_stiffness` and `Fit.contrasts` (`quantities`).

The default likelihood is "se+extra" (each row's `msd_inf_se_um2` plus a learnt extra scatter,
`model`); a cohort without that column falls back, with a warning, to the multiplicative
"fraction" likelihood with σ = 0.1 (`DEFAULT_FRACTION`). Giving `msd_error` alone selects
"fraction" (the older behaviour).
"""

import dataclasses
import sys
import warnings

import pandas as pd

from .. import params as P
from .. import sharding
from ..errors import InputError
from . import diagnostics, lsq, population
from . import model as M
from .cohort import MIN_PER_GROUP_FIT, Cohort, read_cohort
from .model import ModelSettings
from .posterior import SamplerSettings, compare_variants, sample_posterior
from .result import Fit, _reference_length

DEFAULT_FRACTION = 0.1
"""σ of log MSD∞ of the "fraction" likelihood when `msd_error` is not given."""
CALIBRATION_COLUMNS = ("session", "k_T_pN_per_um", "k_T_se_pN_per_um")


def read_calibration(source, cohort: Cohort) -> pd.DataFrame:
    """The calibration table (`jaxcilia calibrate`): one row per session with `CALIBRATION_COLUMNS`
    (extra columns ignored), ordered as `cohort.sessions`.

    Raises `InputError` naming the file, line and field for a missing file or column, a bad
    number, a repeated session, or a cohort session the file does not calibrate.
    """
    from ..analysis.calibration import read_session_table

    name = "calibration" if isinstance(source, pd.DataFrame) else f"--calibration {source}"
    if not cohort.sessions:
        raise InputError(f"{name}: the cohort has no session column to link its rows to sessions")
    rows = read_session_table(source, CALIBRATION_COLUMNS[1:], name, positive=True)
    absent = [s for s in cohort.sessions if s not in rows]
    if absent:
        raise InputError(f"{name}: no calibration for session(s) {', '.join(map(repr, absent))} of the cohort")
    return pd.DataFrame([(s, *rows[s]) for s in cohort.sessions], columns=list(CALIBRATION_COLUMNS))



MSD_ERROR_MAX = 2.0
"""Largest σ of log MSD∞ taken as meant (a factor e² per σ); 10 is a percentage typed for 0.1."""
LENGTH_SIGMA_MAX_UM = 5.0
"""Largest length measurement error σ_L, µm (a primary cilium is ~1–15 µm long)."""
SAMPLER_RANGES = {
    "chains": (2, 1024, " (R̂ compares chains)"),
    "warmup": (1, 10**6, ""),
    "samples": (10, 10**6, " (the convergence checks need 10 draws per chain)"),
    "seed": (0, 2**32 - 1, ""),
}


def _validate(cohort: Cohort, settings: ModelSettings, sampler: SamplerSettings):
    if settings.variant not in population.VARIANTS:
        raise InputError(f"--model {settings.variant!r}: choose one of {', '.join(population.VARIANTS)}")
    if settings.likelihood not in M.LIKELIHOODS:
        raise InputError(f"--likelihood {settings.likelihood!r}: choose one of {', '.join(M.LIKELIHOODS)}")
    if settings.likelihood == "se+extra" and cohort.msd_inf_se_um2 is None:
        raise InputError("--likelihood se+extra: the cohort has no msd_inf_se_um2 column (give --likelihood fraction)")
    if settings.calibrated and settings.session_effect:
        raise InputError("--calibration and --session-effect both model the per-session trap stiffness: give one")
    if settings.msd_error == "se" and cohort.msd_inf_se_um2 is None:
        raise InputError("--msd-error se: the cohort has no msd_inf_se_um2 column")
    if isinstance(settings.msd_error, str) and settings.msd_error not in ("se", "learn"):
        raise InputError(f"--msd-error {settings.msd_error!r}: a positive number, 'learn' or 'se'")
    if not isinstance(settings.msd_error, str) and not settings.msd_error > 0:
        raise InputError(f"--msd-error {settings.msd_error!r}: must be positive")
    if settings.session_effect and not cohort.sessions:
        raise InputError("--session-effect: the cohort has no session column")
    if not isinstance(settings.msd_error, str) and not settings.msd_error <= MSD_ERROR_MAX:
        hint = f" (looks like a percentage: {settings.msd_error:g} % is {settings.msd_error / 100:g})" if settings.msd_error >= 5 else ""
        raise InputError(f"--msd-error {settings.msd_error!r}: σ of log MSD∞ above {MSD_ERROR_MAX:g} is implausible{hint}")
    if not 0 < settings.length_sigma_um <= LENGTH_SIGMA_MAX_UM:
        hint = " (looks like nm: give µm)" if settings.length_sigma_um > 50 else ""
        raise InputError(f"--length-sigma-um {settings.length_sigma_um!r}: must be in (0, {LENGTH_SIGMA_MAX_UM:g}] µm{hint}")
    for field, (lo, hi, why) in SAMPLER_RANGES.items():
        value = getattr(sampler, field)
        if not lo <= value <= hi:
            raise InputError(f"--{field} must be in {lo}–{hi:g}{why}, got {value}")


def fit(
    cohort,
    model: str = population.DEFAULT_VARIANT,
    *,
    reference: str = "untreated",
    chains: int = 4,
    warmup: int = 1000,
    samples: int = 1000,
    seed: int = 0,
    msd_error: float | str | None = None,
    length_sigma_um: float = 0.3,
    session_effect: bool = False,
    pooling: bool = False,
    compare: bool = False,
    base: P.Cilium | None = None,
    target_accept: float = 0.99,
    progress_bar: bool = True,
    likelihood: str | None = None,
    priors=None,
    calibration=None,
    reference_length_um: float | None = None,
) -> Fit:
    """Fit the population model to a cohort, per treatment group.

    Arguments:
        cohort: `cohort.csv` path, a DataFrame with its columns, or a `Cohort`.
        model: `classical`, `generalized`, `shell`, `shell-bb` (default) or `shell-drive` (`population.VARIANTS`).
        reference: the group the contrasts are taken against.
        chains, warmup, samples, seed: NUTS settings (per chain).
        msd_error: for the "fraction" likelihood: σ of log MSD∞ (0.1 = 10 %), "learn" or "se"
            (σ = msd_inf_se_um2/MSD∞); giving it alone selects "fraction".
        length_sigma_um: σ of the length measurement, µm.
        session_effect: a per-session trap-stiffness random effect (needs a `session` column).
        pooling: partial pooling of per-group log parameters.
        compare: also fit the other four variants for the PSIS-LOO comparison (`Fit.comparison`;
            off by default: one variant, the chosen one, is fitted; docs/contract.md §4).
        base: the `Cilium` tree with the fixed physics (E_z, µ_z, n shells, temperature).
        target_accept, progress_bar: sampler details (`progress_bar` also prints a line per model on stderr).
        likelihood: "se+extra" (default: σ² = se² + σ_extra², `model`) or "fraction"; None picks
            "fraction" when `msd_error` is given, else "se+extra" (falling back, with a warning,
            to "fraction" at σ = 0.1 for a cohort without `msd_inf_se_um2`).
        priors: user priors, {name: "lognormal(median, sigma_log)" | prior} or ["NAME=DIST(...)", ...]
            (`model.parse_prior`).
        calibration: a `jaxcilia calibrate` table (path or DataFrame; `read_calibration`): each
            session's k_T gets its calibrated prior (needs the cohort's `session` column).
        reference_length_um: L_ref of `Fit.cilium_stiffness` (default: median measured length).

    Returns:
        a `Fit`; `Fit.converged` is False when the convergence gates fail.

    Raises:
        InputError: bad cohort rows or incompatible settings.
    """
    cohort = cohort if isinstance(cohort, Cohort) else read_cohort(cohort, reference, min_per_group=MIN_PER_GROUP_FIT)
    if likelihood is None:
        likelihood = "fraction" if msd_error is not None else "se+extra"
        if likelihood == "se+extra" and cohort.msd_inf_se_um2 is None:
            warnings.warn("the cohort has no msd_inf_se_um2 column: fitting with --likelihood fraction "
                          f"(σ of log MSD∞ = {DEFAULT_FRACTION:g})", stacklevel=2)
            likelihood = "fraction"
    elif likelihood == "se+extra" and msd_error is not None:
        raise InputError(f"--msd-error {msd_error!r} belongs to --likelihood fraction, not se+extra")
    msd_error = DEFAULT_FRACTION if msd_error is None else msd_error
    table = None
    settings = ModelSettings(model, msd_error, length_sigma_um, session_effect, pooling, likelihood,
                             M.prior_overrides(priors), calibration is not None)
    sampler = SamplerSettings(chains, warmup, samples, seed, target_accept, progress_bar)
    _validate(cohort, settings, sampler)
    if calibration is not None:
        table = read_calibration(calibration, cohort)
    L_ref = None if reference_length_um is None else _reference_length(reference_length_um)
    base = P.Cilium() if base is None else base
    variant = population.get_variant(model)
    lsq_table = lsq.to_frame(lsq.paper_protocol(variant, base, cohort))
    names = [model, *(n for n in population.VARIANTS if n != model and compare)]
    say = (lambda text: print(text, file=sys.stderr, flush=True)) if progress_bar and sharding.is_writer() else (lambda text: None)
    say(f"fitting {len(cohort.length_um)} cilia in {len(cohort.groups)} groups, likelihood {likelihood}")
    say(f"model 1/{len(names)}: {model}, {chains} chains × ({warmup} warmup + {samples} samples)")
    idata = sample_posterior(cohort, settings, sampler, base, table)
    comparison, others = None, {}
    if compare:
        idatas = {model: idata}
        for i, name in enumerate(names[1:], start=2):
            say(f"model {i}/{len(names)}: {name} (for the PSIS-LOO comparison)")
            idatas[name] = sample_posterior(cohort, dataclasses.replace(settings, variant=name), sampler, base, table)
            checks = diagnostics.convergence_checks(idatas[name])
            others[name] = {"converged": all(c.passed for c in checks), "checks": [c.text for c in checks]}
        say(f"PSIS-LOO comparison of {len(names)} models")
        comparison = compare_variants(idatas)
    return Fit(idata, cohort, settings, sampler, base, lsq_table, comparison, others, calibration=table,
               reference_length_um=L_ref)
