"""`Fit`: the result of `fit` — posterior, least squares, diagnostics, model comparison — and
what it answers (`quantities`: the cilium's own stiffness, typed contrasts, the trap and active
shares of MSD∞), so that a report only formats.

Writing a fit's folder and reading it back are `jaxcilia.report.save` / `load`; the
`Fit.save`, `Fit.report` and `Fit.load` of earlier releases forward to them with a
DeprecationWarning.
"""

import dataclasses
import datetime
import functools
import platform
import warnings
from importlib import metadata

import arviz as az
import numpy as np
import pandas as pd
import xarray as xr

from .. import params as P
from ..errors import InputError
from . import diagnostics, population, quantities
from .cohort import Cohort
from .model import ModelSettings
from .posterior import SamplerSettings, summary_var_names
from .summary import summarize

PACKAGES = ("jaxcilia", "jax", "jaxlib", "numpyro", "arviz", "optimistix", "equinox", "numpy", "pandas", "matplotlib")


def versions() -> dict[str, str]:
    """Installed versions of the packages a result depends on, plus Python."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _reference_length(value) -> float:
    try:
        L = float(value)
    except (TypeError, ValueError):
        L = float("nan")
    if not (np.isfinite(L) and 0.2 <= L <= 100.0):
        raise InputError(f"--reference-length-um {value!r}: a cilium length in µm, 0.2–100")
    return L


@dataclasses.dataclass(frozen=True, eq=False)
class Fit:
    """The result of `fit`: posterior, least squares, diagnostics and model comparison (frozen:
    another reference length is `dataclasses.replace(fit, reference_length_um=...)`).

    Fields:
        idata: ArviZ InferenceData (posterior, prior, predictive, log-likelihood, data).
        cohort: the validated `Cohort`.
        settings: `ModelSettings`; sampler: `SamplerSettings`; base: the `Cilium` tree used.
        lsq: the `lsq.csv` table; comparison: PSIS-LOO table of the variants (or None).
        others: {variant: {"converged": bool, "checks": [...]}} for the comparison fits ({} if None).
        info: {"versions": `versions()`, "created": ISO time} (now, if None).
        calibration: the per-session calibration table (`fitting.read_calibration`) or None.
        reference_length_um: L_ref of the cilium-stiffness quantities, µm (None: the cohort's
            median measured length; else checked to be 0.2–100 µm).
    """

    idata: az.InferenceData
    cohort: Cohort
    settings: ModelSettings
    sampler: SamplerSettings
    base: P.Cilium
    lsq: pd.DataFrame
    comparison: pd.DataFrame | None = None
    others: dict | None = None
    info: dict | None = None
    calibration: pd.DataFrame | None = None
    reference_length_um: float | None = None

    def __post_init__(self):
        L = self.reference_length_um
        set_ = functools.partial(object.__setattr__, self)  # the frozen dataclass's own defaults
        set_("reference_length_um", float(np.median(self.cohort.length_um)) if L is None else _reference_length(L))
        set_("others", self.others or {})
        set_("info", self.info or {"versions": versions(),
                                   "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")})

    @property
    def variant(self) -> population.Variant:
        return population.get_variant(self.settings.variant)

    @property
    def reference(self) -> str:
        return self.cohort.reference

    @functools.cached_property
    def checks(self) -> list[diagnostics.Check]:
        """Convergence gates (`diagnostics.convergence_checks`)."""
        return diagnostics.convergence_checks(self.idata)

    @property
    def converged(self) -> bool:
        return all(c.passed for c in self.checks)

    def summary(self, reference_length_um: float | None = None) -> pd.DataFrame:
        """The `summary.csv` table as a DataFrame (`summarize`), stiffness at `reference_length_um`
        (default `self.reference_length_um`)."""
        return summarize(self.idata, self.variant, self.reference, self.cilium_stiffness(reference_length_um))

    def cilium_stiffness(self, reference_length_um: float | None = None) -> quantities.CiliumStiffness:
        """Posterior draws of each group's k_cil, EI and L_p = EI/k_BT at `reference_length_um`
        (default `self.reference_length_um`): the cilium's own part, without the trap."""
        L = self.reference_length_um if reference_length_um is None else _reference_length(reference_length_um)
        return quantities.cilium_stiffness(self.idata.posterior, self.variant, self.base, L)

    def contrasts(self, reference_length_um: float | None = None) -> quantities.Contrasts:
        """Ratios vs the reference group of every model parameter and of the cilium stiffness
        (`cilium_stiffness`); `.table()` gives the median ratio, 90 % interval and P(ratio > 1)."""
        stiffness = self.cilium_stiffness(reference_length_um)
        names = [*self.variant.parameters, *quantities.STIFFNESS]
        merged = xr.merge([self.idata.posterior[list(self.variant.parameters)], stiffness.draws], compat="override")
        return quantities.contrasts(merged, names, self.reference)

    def stiffness_curves(self, group: str, grid_um, n: int = 400) -> np.ndarray:
        """(draws, len(grid_um)) posterior draws of `group`'s k_cil(L), pN/µm (no trap)."""
        return quantities.stiffness_curves(self.idata.posterior, self.variant, self.base, group, np.asarray(grid_um), n)

    def measured_stiffness(self) -> pd.DataFrame:
        """Each cilium's own k_cil implied by its MSD∞, with a 90 % interval (`quantities.measured_stiffness`)."""
        return quantities.measured_stiffness(self.idata, self.variant, self.base, self.cohort)

    @property
    def var_names(self) -> list[str]:
        """The posterior variables worth summarising (no internal `z_*`/`log_*` sites); also stored
        as the posterior attribute `summary_var_names`: `az.summary(idata, var_names=...split())`."""
        return summary_var_names(self.idata.posterior)

    def az_summary(self, digits: int = 3, **kwargs) -> pd.DataFrame:
        """`arviz.summary` of `var_names`, every number rounded to `digits` significant figures
        (ArviZ rounds to decimals, which prints parameters of order 1e-6 as 0.000)."""
        table = az.summary(self.idata, var_names=kwargs.pop("var_names", self.var_names), round_to="none", **kwargs)
        return table.map(lambda x: float(f"{x:.{digits}g}") if np.isfinite(x) else x)

    def noise_draws(self, n: int) -> dict:
        """`n` thinned draws of the MSD∞ noise scales (`msd_extra_sd_um2` or `msd_sigma_log`),
        thinned like `quantities.thin`; {} for a fixed-fraction likelihood."""
        post = self.idata.posterior
        return {k: quantities.thin(post[k].values.reshape(-1), n) for k in ("msd_extra_sd_um2", "msd_sigma_log") if k in post}

    @property
    def _typical_relative_se(self) -> float:
        """The median relative standard error se/MSD∞ of the cohort's rows."""
        return float(np.median(self.cohort.msd_inf_se_um2 / self.cohort.msd_inf_um2))

    def replicate_msd(self, mean_um2: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """New observations around (draws, …) mean plateaus, µm², with the fit's likelihood at a
        typical row (the median se of the cohort); one noise draw per posterior draw."""
        n = mean_um2.shape[0]
        eps = rng.standard_normal((n,) + (1,) * (mean_um2.ndim - 1))
        noise = {k: v.reshape((n,) + (1,) * (mean_um2.ndim - 1)) for k, v in self.noise_draws(n).items()}
        if self.settings.likelihood == "se+extra":
            return mean_um2 + np.sqrt((self._typical_relative_se * mean_um2) ** 2 + noise["msd_extra_sd_um2"] ** 2) * eps
        if self.settings.msd_error == "learn":
            sigma = noise["msd_sigma_log"]
        elif self.settings.msd_error == "se":
            sigma = self._typical_relative_se
        else:
            sigma = float(self.settings.msd_error)
        return mean_um2 * np.exp(sigma * eps)

    def typical_msd_sigma_log(self) -> float:
        """The relative MSD∞ error of a typical row (posterior median noise), for design advice."""
        post = self.idata.posterior
        if self.settings.likelihood == "se+extra":
            extra = float(post["msd_extra_sd_um2"].median())
            return float(np.median(np.sqrt(self.cohort.msd_inf_se_um2**2 + extra**2) / self.cohort.msd_inf_um2))
        if self.settings.msd_error == "learn":
            return float(post["msd_sigma_log"].median())
        if self.settings.msd_error == "se":
            return self._typical_relative_se
        return float(self.settings.msd_error)

    def contraction(self) -> pd.DataFrame:
        """Prior-vs-posterior contraction of every physical parameter."""
        return diagnostics.contraction_table(self.idata, ["k_T_pN_per_um", *self.variant.parameters])

    def predictive(self) -> pd.DataFrame:
        """Prior and posterior predictive coverage per group."""
        return diagnostics.predictive_checks(self.idata)

    def shares(self) -> tuple[quantities.Shares, ...]:
        """Per group, the trap's share of k_eff and the active term's of MSD∞ at the posterior
        medians (`quantities.shares`)."""
        return quantities.shares(self.idata.posterior, self.variant, self.base, self.cohort)

    def msd_curves(self, group: str, grid_um, n: int = 400, session: str | None = None) -> np.ndarray:
        """(draws, len(grid_um)) posterior draws of `group`'s mean MSD∞(L), µm², at the shared k_T or
        at `session`'s (`quantities.msd_curves`)."""
        return quantities.msd_curves(self.idata.posterior, self.variant, self.base, group, np.asarray(grid_um), n,
                                     session)

    def report(self, path, force: bool = False):
        """Deprecated: `jaxcilia.report.write_report(fit, path, force=...)`."""
        from ..report import write_report

        _deprecated("Fit.report(path)", "jaxcilia.report.write_report(fit, path, force=...)")
        return write_report(self, path, force=force)

    def save(self, directory, force: bool = False):
        """Deprecated: `jaxcilia.report.save(fit, directory, force=...)`."""
        from ..report import save

        _deprecated("Fit.save(directory)", "jaxcilia.report.save(fit, directory, force=...)")
        return save(self, directory, force=force)

    @classmethod
    def load(cls, directory) -> "Fit":
        """Deprecated: `jaxcilia.report.load(directory)`."""
        from ..report import load

        _deprecated("Fit.load(directory)", "jaxcilia.report.load(directory)")
        return load(directory)


def _deprecated(old: str, new: str):
    warnings.warn(f"{old} is deprecated: use {new}", DeprecationWarning, stacklevel=3)
