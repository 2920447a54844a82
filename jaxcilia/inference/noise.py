"""The likelihoods of a measured plateau as objects (docs/science.md §8; `model`'s docstring).

An `AbstractNoise` is a small equinox Module that knows everything that differs between the
likelihoods of MSD∞_obs,i given the model's mean m_i: what it needs from the cohort (`check`,
`inputs`), its numpyro sites and observation (`sigma`, `observe`), new observations at a typical row
(`replicate`, the report's predictive bands), the relative error of a typical row (`typical`,
for design advice), the learnt scale it adds (`scale_site`) and its names (`likelihood`,
`msd_error`, for the CLI, the stored settings and the report).

| class | MSD∞_obs,i | `--likelihood` / `--msd-error` |
|---|---|---|
| `FixedFraction(σ)` | log-normal, σ_log = σ | fraction / a number |
| `LearntFraction()` | log-normal, σ_log learnt (`msd_sigma_log`) | fraction / learn |
| `FractionFromSE()` | log-normal, σ_log,i = se_i/MSD∞_i | fraction / se |
| `SEPlusExtra()` | normal, σ_i² = se_i² + σ_extra² (`msd_extra_sd_um2`) | se+extra |

A fifth likelihood is one more final subclass here, named in `parse_noise`.
"""

import abc
import math
import warnings
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist

from ..errors import InputError

EXTRA_SD_SCALE = 0.5
"""σ_extra ~ HalfNormal(EXTRA_SD_SCALE × median measured MSD∞), µm² (`SEPlusExtra`)."""
MSD_ERROR_MAX = 2.0
"""Largest σ of log MSD∞ taken as meant (a factor e² per σ); 10 is a percentage typed for 0.1."""
DEFAULT_FRACTION = 0.1
"""σ of log MSD∞ of the "fraction" likelihood when `msd_error` is not given."""
LIKELIHOODS = ("se+extra", "fraction")
"""The `likelihood` names (`--likelihood`)."""


def _typical_relative_se(cohort) -> float:
    """The median relative standard error se/MSD∞ of the cohort's rows."""
    return float(np.median(cohort.msd_inf_se_um2 / cohort.msd_inf_um2))


def _median(posterior, name: str) -> float:
    return float(posterior[name].median())


class AbstractNoise(eqx.Module):
    """The likelihood of one measured plateau (module docstring)."""

    likelihood: ClassVar[str]
    needs_se: ClassVar[bool] = False
    scale_site: ClassVar[str | None] = None
    """The learnt noise-scale site (its prior is `ModelSettings.prior(scale_site)`), or None."""
    coverage_advice: ClassVar[str] = " The default --likelihood se+extra uses each row's own standard error."
    """What the report adds to a coverage warning."""

    @property
    def msd_error(self) -> float | str | None:
        """The `msd_error` argument of `fit` that selects this noise (None for se+extra)."""
        return None

    def check(self, cohort):
        """`InputError` when the cohort lacks what this likelihood needs (its `msd_inf_se_um2`)."""
        if self.needs_se and cohort.msd_inf_se_um2 is None:
            raise InputError(f"the cohort has no msd_inf_se_um2 column, which {self!r} needs", where="noise")

    def inputs(self, cohort) -> dict:
        """The model's keyword data this likelihood reads from the cohort."""
        return {}

    @abc.abstractmethod
    def sigma(self, prior, **inputs):
        """Inside the numpyro model: sample any noise site (its prior `prior(name)`) and return the
        per-row σ of `observe`."""

    def distribution(self, mean_um2, sigma):
        """The distribution of MSD∞_obs (µm²): log-normal around the mean, σ_log = `sigma`."""
        return dist.LogNormal(jnp.log(mean_um2), sigma)

    def observe(self, mean_um2, sigma, msd_obs_um2):
        """The observation site `msd_inf_um2` (`distribution`)."""
        numpyro.sample("msd_inf_um2", self.distribution(mean_um2, sigma), obs=msd_obs_um2)

    @abc.abstractmethod
    def typical(self, posterior, cohort) -> float:
        """The relative MSD∞ error of a typical row at the posterior median."""

    def replicate(self, mean_um2, eps, draws: dict, cohort):
        """New plateaus around the (draws, …) means for a typical row: mean·exp(σ·ε), with
        `draws` the thinned noise-scale draws broadcast like `mean_um2` and ε ~ N(0, 1)."""
        return mean_um2 * np.exp(self._replicate_sigma(draws, cohort) * eps)

    def _replicate_sigma(self, draws: dict, cohort):
        return self.typical(None, cohort)

    def prior_text(self, prior, cohort) -> str:
        """The report's text of the prior of `scale_site`."""
        return prior.text()


class FixedFraction(AbstractNoise):
    """A fixed multiplicative error: log MSD∞_obs ~ N(log m, σ_log), σ_log = `sigma_log` (0.1 = 10 %)."""

    sigma_log: float = DEFAULT_FRACTION
    likelihood: ClassVar[str] = "fraction"

    def __check_init__(self):
        s = self.sigma_log
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not s > 0:
            raise InputError(f"{s!r}: a positive number (σ of log MSD∞), 'learn' or 'se'", where="msd_error")
        if not s <= MSD_ERROR_MAX:
            hint = f" (looks like a percentage: {s:g} % is {s / 100:g})" if s >= 5 else ""
            raise InputError(f"{s!r}: σ of log MSD∞ above {MSD_ERROR_MAX:g} is implausible{hint}", where="msd_error")

    @property
    def msd_error(self):
        return self.sigma_log

    def sigma(self, prior, **inputs):
        return float(self.sigma_log)

    def typical(self, posterior, cohort):
        return float(self.sigma_log)


class LearntFraction(AbstractNoise):
    """A learnt multiplicative error: σ_log = `msd_sigma_log` ~ its log-normal prior."""

    likelihood: ClassVar[str] = "fraction"
    scale_site: ClassVar[str | None] = "msd_sigma_log"

    @property
    def msd_error(self):
        return "learn"

    def sigma(self, prior, **inputs):
        from .model import _log_normal, _positive

        return _positive("msd_sigma_log", _log_normal("msd_sigma_log", prior("msd_sigma_log")))

    def typical(self, posterior, cohort):
        return _median(posterior, "msd_sigma_log")

    def _replicate_sigma(self, draws, cohort):
        return draws["msd_sigma_log"]


class FractionFromSE(AbstractNoise):
    """Each row's own relative error: σ_log,i = se_i/MSD∞_i (the cohort's `msd_inf_se_um2`)."""

    likelihood: ClassVar[str] = "fraction"
    needs_se: ClassVar[bool] = True

    @property
    def msd_error(self):
        return "se"

    def inputs(self, cohort):
        return {"msd_rel_se": jnp.asarray(cohort.msd_inf_se_um2 / cohort.msd_inf_um2)}

    def sigma(self, prior, msd_rel_se=None, **inputs):
        return msd_rel_se

    def typical(self, posterior, cohort):
        return _typical_relative_se(cohort)


class SEPlusExtra(AbstractNoise):
    """Normal with σ_i² = se_i² + σ_extra²: each row's standard error plus one learnt extra scatter
    σ_extra (`msd_extra_sd_um2`, µm²) ~ HalfNormal(its prior's scale, or `EXTRA_SD_SCALE` × the
    cohort's median MSD∞)."""

    likelihood: ClassVar[str] = "se+extra"
    needs_se: ClassVar[bool] = True
    scale_site: ClassVar[str | None] = "msd_extra_sd_um2"
    coverage_advice: ClassVar[str] = ""

    def inputs(self, cohort):
        return {"msd_se_um2": jnp.asarray(cohort.msd_inf_se_um2),
                "msd_extra_scale_um2": jnp.asarray(self.default_scale_um2(cohort))}

    @staticmethod
    def default_scale_um2(cohort) -> float:
        """`EXTRA_SD_SCALE` × the cohort's median MSD∞, µm²."""
        return EXTRA_SD_SCALE * float(np.median(cohort.msd_inf_um2))

    def sigma(self, prior, msd_se_um2=None, msd_extra_scale_um2=None, **inputs):
        p = prior("msd_extra_sd_um2")
        scale = msd_extra_scale_um2 if math.isnan(p.scale) else p.scale
        z = numpyro.sample("z_msd_extra_sd", dist.HalfNormal(1.0))  # non-centred: unit scale for NUTS
        extra = numpyro.deterministic("msd_extra_sd_um2", scale * z)
        return jnp.sqrt(msd_se_um2**2 + extra**2)

    def distribution(self, mean_um2, sigma):
        """Normal around the mean with the per-row σ."""
        return dist.Normal(mean_um2, sigma)

    def typical(self, posterior, cohort):
        extra = _median(posterior, "msd_extra_sd_um2")
        return float(np.median(np.sqrt(cohort.msd_inf_se_um2**2 + extra**2) / cohort.msd_inf_um2))

    def prior_text(self, prior, cohort):
        """The HalfNormal's scale, the cohort's default (`default_scale_um2`) unless the user set one."""
        return f"halfnormal(scale {self.default_scale_um2(cohort):.3g} µm²)" if math.isnan(prior.scale) else prior.text()

    def replicate(self, mean_um2, eps, draws, cohort):
        """mean + √((se·mean)² + σ_extra²)·ε at the typical relative se."""
        return mean_um2 + np.sqrt((_typical_relative_se(cohort) * mean_um2) ** 2 + draws["msd_extra_sd_um2"] ** 2) * eps


def parse_noise(likelihood: str | None, msd_error: float | str | None, has_se: bool = True) -> AbstractNoise:
    """The noise of `fit`'s `likelihood` ("se+extra" | "fraction") and `msd_error` (a number or
    its text, "learn" or "se"; with "fraction" only, default `DEFAULT_FRACTION`). `InputError` naming the
    argument otherwise. `likelihood` None: "fraction" when `msd_error` is given, else "se+extra" —
    or, with a warning, `FixedFraction()` for a cohort without standard errors (`has_se` False)."""
    if likelihood is None:
        likelihood = "fraction" if msd_error is not None or not has_se else "se+extra"
        if msd_error is None and not has_se:
            warnings.warn("the cohort has no msd_inf_se_um2 column: fitting with likelihood 'fraction' "
                          f"(σ of log MSD∞ = {DEFAULT_FRACTION:g})", stacklevel=4)
    if likelihood not in LIKELIHOODS:
        raise InputError(f"{likelihood!r}: choose one of {', '.join(LIKELIHOODS)}", where="likelihood")
    if likelihood == "se+extra":
        if msd_error is not None:
            raise InputError(f"{msd_error!r} belongs to likelihood 'fraction', not 'se+extra'", where="msd_error")
        return SEPlusExtra()
    named = {"learn": LearntFraction, "se": FractionFromSE}
    if isinstance(msd_error, str) and msd_error in named:
        return named[msd_error]()
    if isinstance(msd_error, str):
        try:
            msd_error = float(msd_error)
        except ValueError:
            raise InputError(f"{msd_error!r}: a positive number (σ of log MSD∞), 'learn' or 'se'",
                             where="msd_error") from None
    return FixedFraction(DEFAULT_FRACTION if msd_error is None else msd_error)


def noise_from_dict(d: dict) -> AbstractNoise:
    """The noise of a stored settings dict (`ModelSettings.as_dict`): its `likelihood` (absent in
    files of older releases: "fraction") and `msd_error` (ignored by "se+extra", which older
    releases stored with the unused 0.1)."""
    likelihood = d.get("likelihood", "fraction")
    return SEPlusExtra() if likelihood == SEPlusExtra.likelihood else parse_noise(likelihood, d.get("msd_error"))
