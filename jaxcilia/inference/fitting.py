"""`fit`: per-treatment posteriors, least squares and model comparison of a cohort.

`fit(cohort)` validates its settings, runs the paper's least-squares protocol (`lsq`, in a
thread beside the sampler: it is traced and solved while NUTS runs), samples the numpyro model
(`model.cohort_model`) with NUTS (`posterior.sample_posterior`: prior and posterior predictive
draws, pointwise log-likelihoods) and — with `compare=True` — samples
the other variants for a PSIS-LOO comparison. The returned `Fit` (`result`) holds everything
needed to write and re-render the outputs of docs/contract.md §5.1 (`jaxcilia.report.save`;
`jaxcilia.report.load` reads them back). What the fit answers — the cilium's own stiffness per
group and the contrasts — is `Fit.cilium_stiffness` and `Fit.contrasts` (`quantities`).

`fit` takes objects — a variant (`variants`), a noise model (`noise`), `SamplerSettings` — and
still accepts their names and the flat keywords of earlier releases, parsed once at its entry
(`settings`). The default likelihood is `SEPlusExtra` (each row's `msd_inf_se_um2` plus a learnt
extra scatter); a cohort without that column falls back, with a warning, to `FixedFraction(0.1)`.
Giving `msd_error` alone selects a "fraction" likelihood (the older behaviour). Errors name the
Python argument (`InputError.where`); the CLI places them at its options.
"""

import concurrent.futures
import dataclasses
import math
import sys

import pandas as pd

from .. import _cache
from .. import _validate as V
from .. import params as P
from .. import sharding
from ..errors import InputError
from . import diagnostics, lsq, observations, population, spectral
from . import model as M
from . import noise as N
from .cohort import MIN_PER_GROUP_FIT, Cohort, read_cohort
from .model import ModelSettings
from .posterior import SamplerSettings, compare_variants, sample_posterior
from .result import Fit, _reference_length
from .variants import SPECTRAL, AbstractVariant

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



LENGTH_SIGMA_MAX_UM = 5.0
"""Largest length measurement error σ_L, µm (a primary cilium is ~1–15 µm long)."""
SAMPLER_RANGES = {
    "chains": (2, 1024, " (R̂ compares chains)"),
    "warmup": (1, 10**6, ""),
    "samples": (10, 10**6, " (the convergence checks need 10 draws per chain)"),
    "seed": (0, 2**32 - 1, ""),
}


def _validate(cohort: Cohort, settings: ModelSettings, sampler: SamplerSettings) -> SamplerSettings:
    """Refuse settings a fit cannot use (`InputError.where` names the argument); returns `sampler`
    with its counts as ints (`_validate.integer`, `_validate.within`: the CLI's checks)."""
    settings.noise.check(cohort)
    if settings.calibrated and settings.session_effect:
        raise InputError("calibration and session_effect both model the per-session trap stiffness: give one",
                         where="session_effect")
    if settings.session_effect and not cohort.sessions:
        raise InputError("the cohort has no session column", where="session_effect")
    sigma = V.within(None, "length_sigma_um", settings.length_sigma_um, 0.0, math.inf, "µm", open_lo=True)
    if sigma > LENGTH_SIGMA_MAX_UM:
        hint = " (looks like nm: give µm)" if sigma > 50 else ""
        raise InputError(f"{sigma!r}: must be in (0, {LENGTH_SIGMA_MAX_UM:g}] µm{hint}", where="length_sigma_um")
    counts = {field: V.integer(None, field, getattr(sampler, field), lo, hi, why)
              for field, (lo, hi, why) in SAMPLER_RANGES.items()}
    return dataclasses.replace(
        sampler, **counts, target_accept=V.within(None, "target_accept", sampler.target_accept, 0.0, 1.0,
                                                  "(the NUTS acceptance target)", open_lo=True, open_hi=True),
        progress_bar=V.flag(None, "progress_bar", sampler.progress_bar))


def _noise(cohort: Cohort, noise, likelihood, msd_error) -> N.AbstractNoise:
    """`noise` itself, or the one `likelihood` and `msd_error` name (module docstring)."""
    if noise is not None:
        if likelihood is not None or msd_error is not None:
            raise InputError("give noise or likelihood/msd_error, not both", where="noise")
        if not isinstance(noise, N.AbstractNoise):
            raise InputError(f"{noise!r} is not a noise model (jaxcilia.inference.noise)", where="noise")
        return noise
    return N.parse_noise(likelihood, msd_error, has_se=cohort.msd_inf_se_um2 is not None)


def _variant(model) -> AbstractVariant:
    try:
        return population.get_variant(model)
    except ValueError as err:
        raise InputError(str(err), where="model") from None


def _sampler(sampler: SamplerSettings | None, given: dict) -> SamplerSettings:
    """`sampler`, or `SamplerSettings` from the flat keywords `given` (None: the default)."""
    flat = {k: v for k, v in given.items() if v is not None}
    if sampler is None:
        return SamplerSettings(**flat)
    if flat:
        raise InputError(f"give sampler or {', '.join(flat)}, not both", where="sampler")
    return sampler


def _fit_spectra(cohort: Cohort, spectra: dict, length_sigma_um, session_effect, pooling, priors, calibration,
                 sampler: SamplerSettings, base):
    """`fit(..., data="spectra")`: `spectral.fit_spectra` with the settings checked as `fit` checks its own."""
    settings = ModelSettings(SPECTRAL, N.FixedFraction(), length_sigma_um, session_effect, pooling,
                             M.prior_overrides(priors), calibration is not None)
    _validate(cohort, settings, sampler)
    table = None if calibration is None else read_calibration(calibration, cohort)
    return spectral.fit_spectra(cohort, spectra, settings, sampler, P.Cilium() if base is None else base, table)


def fit(
    cohort,
    model: str | AbstractVariant = population.DEFAULT_VARIANT,
    *,
    noise: N.AbstractNoise | None = None,
    sampler: SamplerSettings | None = None,
    reference: str = "untreated",
    length_sigma_um: float = 0.3,
    session_effect: bool = False,
    pooling: bool = False,
    compare: bool = False,
    base: P.Cilium | None = None,
    priors=None,
    calibration=None,
    reference_length_um: float | None = None,
    likelihood: str | None = None,
    msd_error: float | str | None = None,
    chains: int | None = None,
    warmup: int | None = None,
    samples: int | None = None,
    seed: int | None = None,
    target_accept: float | None = None,
    progress_bar: bool | None = None,
    data="msd",
    spectra=None,
    lengths: str = "sample",
):
    """Fit the population model to a cohort, per treatment group.

    Arguments:
        cohort: `cohort.csv` path, a DataFrame with its columns, or a `Cohort`.
        model: a variant (`variants.ShellBB()`, the default, …) or its name (`population.VARIANTS`).
        noise: the likelihood (`noise.SEPlusExtra()`, …); None: from `likelihood`/`msd_error`.
        sampler: `SamplerSettings`; None: from `chains`, `warmup`, `samples`, `seed`,
            `target_accept`, `progress_bar` (each None: its default).
        reference: the group the contrasts are taken against.
        length_sigma_um: σ of the length measurement, µm.
        session_effect: a per-session trap-stiffness random effect (needs a `session` column).
        pooling: partial pooling of per-group log parameters.
        compare: also fit the other four variants for the PSIS-LOO comparison (`Fit.comparison`;
            off by default: one variant, the chosen one, is fitted; docs/contract.md §4).
        base: the `Cilium` tree with the fixed physics (E_z, µ_z, n shells, temperature).
        priors: user priors, {name: "lognormal(median, sigma_log)" | prior} or ["NAME=DIST(...)", ...]
            (`model.parse_prior`).
        calibration: a `jaxcilia calibrate` table (path or DataFrame; `read_calibration`): each
            session's k_T gets its calibrated prior (needs the cohort's `session` column).
        reference_length_um: L_ref of `Fit.cilium_stiffness` (default: median measured length).
        likelihood, msd_error: the names of `noise` (`noise.parse_noise`): "se+extra" or
            "fraction" with σ of log MSD∞ (0.1 = 10 %), "learn" or "se"; `msd_error` alone selects
            "fraction"; neither gives "se+extra" (falling back, with a warning, to "fraction" at
            σ = 0.1 for a cohort without `msd_inf_se_um2`).
        chains, warmup, samples, seed, target_accept, progress_bar: the fields of `sampler`
            (`progress_bar` also prints a line per model on stderr).
        data: what the fit uses, "msd" (each cilium's MSD∞) or "spectra" (each cilium's spectrum,
            the `spectral` model of docs/science.md §8.6; `model` must be left at its default,
            and `noise`, `likelihood`, `msd_error`, `compare` and `reference_length_um` are not
            taken), or an
            `observations.AbstractData`.
        lengths: each cilium's latent true length "sample"d by NUTS (the default) or
            "integrate"d out of NUTS by quadrature and drawn afterwards from its conditional
            (`model.ModelSettings.lengths`, docs/science.md §8.2).
        spectra: with data "spectra", the sidecar (path, or {cilium_id: `analysis.spectra.Spectrum`});
            default `COHORT.spectra.h5` beside a cohort path.

    Returns:
        a `Fit` (data "spectra": a `spectral.SpectralFit`); `.converged` is False when the
        convergence gates fail.

    Raises:
        InputError: bad cohort rows or incompatible settings (`where` names the argument).
    """
    _cache.use_persistent_cache()  # a second fit in a new process compiles nothing (docs/contract.md §8)
    session_effect, pooling, compare = (V.flag(None, name, value) for name, value in
                                        (("session_effect", session_effect), ("pooling", pooling), ("compare", compare)))
    if base is not None and not isinstance(base, P.Cilium):
        raise InputError(f"{type(base).__name__}: a jaxcilia.params.Cilium expected", where="base")
    kind = observations.parse_data(data)
    source, cohort = cohort, cohort if isinstance(cohort, Cohort) else read_cohort(cohort, reference,
                                                                                   min_per_group=MIN_PER_GROUP_FIT)
    variant = _variant(model)
    spectra = kind.spectra(source, spectra, cohort.cilium_ids)
    if spectra is not None:
        given = dict(noise=noise, likelihood=likelihood, msd_error=msd_error, reference_length_um=reference_length_um)
        if variant != population.VARIANTS[population.DEFAULT_VARIANT] or compare or any(v is not None for v in given.values()):
            raise InputError("the spectral fit has its own model and likelihood: leave model, noise, likelihood, "
                             "msd_error, compare and reference_length_um at their defaults", where="data")
        return _fit_spectra(cohort, spectra, length_sigma_um, session_effect, pooling, priors, calibration,
                            _sampler(sampler, dict(chains=chains, warmup=warmup, samples=samples, seed=seed,
                                                   target_accept=target_accept, progress_bar=progress_bar)), base)
    settings = ModelSettings(variant, _noise(cohort, noise, likelihood, msd_error), length_sigma_um, session_effect,
                             pooling, M.prior_overrides(priors), calibration is not None, lengths)
    sampler = _sampler(sampler, dict(chains=chains, warmup=warmup, samples=samples, seed=seed,
                                     target_accept=target_accept, progress_bar=progress_bar))
    sampler = _validate(cohort, settings, sampler)
    table = None if calibration is None else read_calibration(calibration, cohort)
    L_ref = None if reference_length_um is None else _reference_length(reference_length_um)
    base = P.Cilium() if base is None else base
    names = [variant, *(v for v in population.VARIANTS.values() if v != variant and compare)]
    say = (lambda text: print(text, file=sys.stderr, flush=True)) if sampler.progress_bar and sharding.is_writer() else (lambda text: None)
    say(f"fitting {len(cohort.length_um)} cilia in {len(cohort.groups)} groups, likelihood {settings.noise.likelihood}")
    say(f"model 1/{len(names)}: {variant.name}, {sampler.chains} chains × ({sampler.warmup} warmup + {sampler.samples} samples)")
    with concurrent.futures.ThreadPoolExecutor(1) as pool:  # the least squares run beside the sampler
        lsq_table = pool.submit(lambda: lsq.to_frame(lsq.paper_protocol(variant, base, cohort)))
        idata = sample_posterior(cohort, settings, sampler, base, table)
        lsq_table = lsq_table.result()
    comparison, others = None, {}
    if compare:
        idatas = {variant.name: idata}
        for i, other in enumerate(names[1:], start=2):
            say(f"model {i}/{len(names)}: {other.name} (for the PSIS-LOO comparison)")
            idatas[other.name] = sample_posterior(cohort, dataclasses.replace(settings, variant=other), sampler, base, table)
            checks = diagnostics.convergence_checks(idatas[other.name])
            others[other.name] = {"converged": all(c.passed for c in checks), "checks": [c.text for c in checks]}
        say(f"PSIS-LOO comparison of {len(names)} models")
        comparison = compare_variants(idatas)
    return Fit(idata, cohort, settings, sampler, base, lsq_table, comparison, others, calibration=table,
               reference_length_um=L_ref)
