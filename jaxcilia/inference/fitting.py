"""`fit`: per-treatment posteriors, least squares and model comparison of a cohort.

`fit(cohort)` runs the paper's least-squares protocol (`lsq`), samples the numpyro model
(`model.cohort_model`) with NUTS, adds prior and posterior predictive draws and pointwise
log-likelihoods, and — unless `compare=False` — samples the other variants for a
PSIS-LOO comparison. The returned `Fit` holds everything needed to write and re-render the
outputs of docs/contract.md §5.1; `Fit.load(dir)` reads them back. What the fit answers — the
cilium's own stiffness per group and the contrasts — is `Fit.cilium_stiffness` and
`Fit.contrasts` (`quantities`).

The default likelihood is "se+extra" (each row's `msd_inf_se_um2` plus a learnt extra scatter,
`model`); a cohort without that column falls back, with a warning, to the multiplicative
"fraction" likelihood with σ = 0.1 (`DEFAULT_FRACTION`). Giving `msd_error` alone selects
"fraction" (the older behaviour).
"""

import dataclasses
import datetime
import functools
import io
import json
import pathlib
import platform
import sys
import warnings
from importlib import metadata

import arviz as az
import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import xarray as xr
from numpyro import handlers

from .. import params as P
from .. import sharding
from .._io import atomic_dir
from ..errors import InputError
from . import diagnostics, lsq, population, quantities
from . import model as M
from .cohort import MIN_PER_GROUP_FIT, Cohort, read_cohort
from .model import ModelSettings
from .sampler import (
    LENGTH_SITE, ModelKey, bound_model, constrain, initial_points, posterior_predictive, prior_predictive, run_nuts,
)

SUMMARY_COLUMNS = ("group", "parameter", "mean", "sd", "q05", "q50", "q95", "r_hat", "ess_bulk", "p_gt_1",
                   "reference_length_um")
"""`summary.csv` columns. `p_gt_1` = P(ratio > 1) on the `ratio_vs_<ref>:<name>` rows (empty
elsewhere); `reference_length_um` = the L_ref of the `cilium_*` rows and their ratios (empty
elsewhere)."""
DEFAULT_FRACTION = 0.1
"""σ of log MSD∞ of the "fraction" likelihood when `msd_error` is not given."""
CALIBRATION_COLUMNS = ("session", "k_T_pN_per_um", "k_T_se_pN_per_um")
PACKAGES = ("jaxcilia", "jax", "jaxlib", "numpyro", "arviz", "optimistix", "equinox", "numpy", "pandas", "matplotlib")
_BASE_PARTS = {
    "geometry": P.Geometry,
    "shell": P.ShellMaterial,
    "basal_body": P.BasalBody,
    "trap": P.Trap,
    "fluid": P.Fluid,
}


@dataclasses.dataclass(frozen=True)
class SamplerSettings:
    """NUTS settings: `chains` ≥ 1 (≥ 4 recommended; split over the devices, `sampler.run_nuts`),
    `warmup`/`samples` per chain, `seed`, `target_accept` (NUTS step-size target; 0.99 removes
    the rare divergences at the flat corners of the θ_bb–G/E_z posterior on the bundled
    cohort), `progress_bar`."""

    chains: int = 4
    warmup: int = 1000
    samples: int = 1000
    seed: int = 0
    target_accept: float = 0.99
    progress_bar: bool = True


def versions() -> dict[str, str]:
    """Installed versions of the packages a result depends on, plus Python."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def base_to_dict(base: P.Cilium) -> dict:
    """A JSON-able copy of the parameter tree's scalar settings (inverse: `base_from_dict`)."""
    out = {
        part: {f.name: (getattr(getattr(base, part), f.name) if f.name == "n_shells" else float(getattr(getattr(base, part), f.name)))
               for f in dataclasses.fields(cls)}
        for part, cls in _BASE_PARTS.items()
    }
    g = base.drag_per_length_pN_s_per_um2
    out["drag_per_length_pN_s_per_um2"] = None if g is None else float(g)
    return out


def base_from_dict(d: dict) -> P.Cilium:
    """Rebuild the `Cilium` written by `base_to_dict`."""
    parts = {part: cls(**d[part]) for part, cls in _BASE_PARTS.items()}
    return P.Cilium(**parts, drag_per_length_pN_s_per_um2=d["drag_per_length_pN_s_per_um2"])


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


def _model_inputs(cohort: Cohort, settings: ModelSettings, calibration: pd.DataFrame | None = None) -> dict:
    kw = dict(length_obs_um=jnp.asarray(cohort.length_um), group_index=jnp.asarray(cohort.group_index))
    if settings.likelihood == "se+extra":
        kw["msd_se_um2"] = jnp.asarray(cohort.msd_inf_se_um2)
        kw["msd_extra_scale_um2"] = jnp.asarray(M.EXTRA_SD_SCALE * float(np.median(cohort.msd_inf_um2)))
    elif settings.msd_error == "se":
        kw["msd_rel_se"] = jnp.asarray(cohort.msd_inf_se_um2 / cohort.msd_inf_um2)
    if settings.session_effect or settings.calibrated:
        kw["session_index"] = jnp.asarray(cohort.session_index)
    if settings.calibrated:
        k, se = calibration["k_T_pN_per_um"].to_numpy(float), calibration["k_T_se_pN_per_um"].to_numpy(float)
        kw["k_T_cal_log"], kw["k_T_cal_sd_log"] = jnp.asarray(np.log(k)), jnp.asarray(se / k)
    return kw


def _dims(variant: population.Variant, settings: ModelSettings) -> dict:
    dims = {"log_length_true_um": ["cilium"], "length_true_um": ["cilium"], "msd_inf_um2": ["cilium"],
            "length_obs_um": ["cilium"], "length_mu_log": ["group"], "length_sd_log": ["group"], "z_session": ["session"],
            "group_index": ["cilium"], "msd_inf_se_um2": ["cilium"], "session_index": ["cilium"],
            "k_T_cal_pN_per_um": ["session"], "k_T_cal_se_pN_per_um": ["session"]}
    for name in variant.parameters:
        dims[name] = dims[f"log_{name}"] = dims[f"z_{name}"] = dims[f"log10_{name}"] = ["group"]
    for name in ("k_T_session_pN_per_um", "log_k_T_session_pN_per_um", "log10_k_T_session_pN_per_um", "z_k_T_session"):
        dims[name] = ["session"]
    return dims


def summary_var_names(posterior) -> list[str]:
    """The posterior variables a summary shows: the physical parameters, their log10 sites, the
    learnt noise and random-effect scales; not the internal `z_*`/`log_*` sites nor the
    per-cilium latent lengths and their population (`length_*`)."""
    return [str(v) for v in posterior.data_vars if not str(v).startswith(("z_", "log_", "length_"))]


def sample_posterior(cohort: Cohort, settings: ModelSettings, sampler: SamplerSettings, base: P.Cilium,
                     calibration: pd.DataFrame | None = None):
    """NUTS on `cohort_model` → ArviZ InferenceData with prior, predictive and log-likelihood groups.

    Every step runs a function of `sampler.py` (or `integrated_log_likelihood`) compiled once per
    model structure, with the cohort's arrays as arguments: a second fit of a same-shaped cohort
    in the same process compiles nothing. The chains start uniform in (−2, 2) on the
    unconstrained scale, their latent lengths at the measured ones, and are split over the
    processes of a multi-process run (`sharding.map_processes`) and, within a process, over as
    many devices as divide their number (`sharding.divisor_mesh`).
    """
    variant = population.get_variant(settings.variant)
    key = ModelKey(settings, len(cohort.groups), len(cohort.sessions))
    inputs = {**_model_inputs(cohort, settings, calibration), "base": base}
    observed = jnp.asarray(cohort.msd_inf_um2)
    data = {**inputs, "msd_obs_um2": observed}
    k_init, k_run, k_prior, k_post = jax.random.split(jax.random.PRNGKey(sampler.seed), 4)
    chains, n = sampler.chains, sampler.samples
    with jax.numpy_dtype_promotion("standard"):  # numpyro's NUTS divides float by int sums
        z0 = initial_points(k_init, data, key=key, chains=chains)
        keys = jax.random.split(k_run, chains)
        # the chains are split over the processes of a multi-process run and gathered (`sharding`)
        run = sharding.map_processes(
            lambda i: run_nuts(keys[i], jax.tree.map(lambda z: z[i], z0), data, key=key, warmup=sampler.warmup,
                               samples=n, target_accept=sampler.target_accept,
                               progress_bar=sampler.progress_bar and sharding.is_writer(),
                               label=f"{settings.variant} ({chains} chains)"), chains)
    flat_z = {k: v.reshape(chains * n, *v.shape[2:]) for k, v in run["z"].items()}
    flat = constrain(flat_z, data, key=key)
    posterior = {k: np.asarray(v).reshape(chains, n, *v.shape[1:]) for k, v in flat.items()}
    prior = prior_predictive(k_prior, inputs, key=key, num_samples=chains * n)
    post = posterior_predictive(k_post, flat, inputs, key=key)
    loglik = integrated_log_likelihood({k: flat[k] for k in flat_z}, data, key=key,
                                       nodes=_length_nodes(_grid_spacing(cohort, settings, flat)))
    stats = {
        "lp": -np.asarray(run["potential_energy"]), "energy": np.asarray(run["energy"]),
        "diverging": np.asarray(run["diverging"]), "n_steps": np.asarray(run["num_steps"]),
        "acceptance_rate": np.asarray(run["accept_prob"]),
    }
    by_chain = lambda d: {k: np.asarray(v).reshape(chains, n, *np.shape(v)[1:]) for k, v in d.items()}
    prior_np = {k: np.asarray(v)[None] for k, v in prior.items()}
    coords = {"group": list(cohort.groups), "cilium": list(cohort.cilium_ids), "session": list(cohort.sessions)}
    constant = {"length_obs_um": cohort.length_um, "group_index": cohort.group_index}
    if cohort.msd_inf_se_um2 is not None:
        constant["msd_inf_se_um2"] = cohort.msd_inf_se_um2
    if cohort.session_index is not None:
        constant["session_index"] = cohort.session_index
    if calibration is not None:
        constant["k_T_cal_pN_per_um"] = calibration["k_T_pN_per_um"].to_numpy(float)
        constant["k_T_cal_se_pN_per_um"] = calibration["k_T_se_pN_per_um"].to_numpy(float)
    dims = _dims(variant, settings)
    idata = az.from_dict(
        posterior=posterior,
        sample_stats=stats,
        log_likelihood=by_chain(loglik),
        posterior_predictive=by_chain(post),
        prior={k: v for k, v in prior_np.items() if k != "msd_inf_um2"},
        prior_predictive={"msd_inf_um2": prior_np["msd_inf_um2"]},
        observed_data={"msd_inf_um2": cohort.msd_inf_um2},
        constant_data=constant,
        coords={k: v for k, v in coords.items() if v},
        dims={k: v for k, v in dims.items() if v != ["session"] or cohort.sessions},
    )
    treatment = ("cilium", [cohort.groups[i] for i in cohort.group_index])
    for name in idata.groups():
        if "cilium" in idata[name].dims:
            setattr(idata, name, idata[name].assign_coords(treatment=treatment))
    idata.posterior.attrs["summary_var_names"] = " ".join(summary_var_names(idata.posterior))
    return idata


LENGTH_GRID_HALF_WIDTH = 7.0
"""The latent length is integrated over ±7 measurement sds of the measured length."""
MAX_LOG_SLOPE = 7.0
"""A bound on |d log MSD∞ / d log L| over the variants (3 for 2k_BT/k_eff, 7 for eq 7's active term)."""


def _grid_spacing(cohort: Cohort, settings: ModelSettings, samples: dict) -> float:
    """A u-spacing equal to the narrowest likelihood width w = σ/|d log MSD∞/du| in the cohort.

    The trapezoid rule on a smooth, Gaussian-like integrand of width w with step h errs by
    about 2·exp(−2π²w²/h²): 5e-9 relative at h = w.
    """
    if settings.likelihood == "se+extra":
        extra = float(np.min(samples["msd_extra_sd_um2"]))
        sigma = float(np.min(np.sqrt(cohort.msd_inf_se_um2**2 + extra**2) / cohort.msd_inf_um2))
    elif settings.msd_error == "se":
        sigma = float(np.min(cohort.msd_inf_se_um2 / cohort.msd_inf_um2))
    elif settings.msd_error == "learn":
        sigma = float(np.min(samples["msd_sigma_log"]))
    else:
        sigma = float(settings.msd_error)
    slope = MAX_LOG_SLOPE * settings.length_sigma_um / float(np.min(cohort.length_um))
    return float(np.clip(sigma / slope, 2e-3, 0.1))


def _length_nodes(spacing: float) -> np.ndarray:
    """A uniform u-grid over ±`LENGTH_GRID_HALF_WIDTH` with step ≤ `spacing` and 2^k + 1 nodes, so
    that cohorts with similar spacings share one compiled integral."""
    n = 2 ** int(np.ceil(np.log2(2 * LENGTH_GRID_HALF_WIDTH / spacing))) + 1
    return np.linspace(-LENGTH_GRID_HALF_WIDTH, LENGTH_GRID_HALF_WIDTH, n)


@functools.partial(jax.jit, static_argnames=("key",))
def integrated_log_likelihood(latent: dict, data: dict, *, key: ModelKey, nodes) -> dict:
    """Pointwise log p(MSD∞_i | θ, L_obs,i) with cilium i's true length integrated out, per draw.

    PSIS-LOO on the likelihood conditional on the per-cilium latent length is unreliable —
    leaving cilium i out leaves its length latent with nothing but its measurement, so the
    importance weights are heavy-tailed (Pareto k > 0.7). Instead each draw's marginal
    ∫ p(MSD∞_i | L) p(L | L_obs,i, µ_L, τ_L) dL is computed on the uniform grid `nodes` in
    u = (log L − log L_obs,i)·L_obs,i/σ_L (`_length_nodes`) by the trapezoid rule: the weights
    are the model's own log-length population and measurement densities, read from its trace,
    and two log-sum-exps are streamed over the nodes.

    Arguments:
        latent: posterior draws of the model's latent sample sites, leading axis = draws.
        data: the model's keyword data, `msd_obs_um2` included.
        key: the model's structure (σ_L from its settings); nodes: the u-grid.

    Returns:
        {"msd_inf_um2": (draws, N)} log-likelihoods.
    """
    model = bound_model(key)
    names = (LENGTH_SITE, "length_obs_um", "msd_inf_um2")

    def log_probs(point):
        trace = handlers.trace(handlers.substitute(model, data=point)).get_trace(**data)
        return tuple(trace[n]["fn"].log_prob(trace[n]["value"]) for n in names)

    log_obs = jnp.log(data["length_obs_um"])
    scale = key.settings.length_sigma_um / data["length_obs_um"]
    shape = latent[LENGTH_SITE].shape

    def add(carry, u):
        point = {**latent, LENGTH_SITE: jnp.broadcast_to(log_obs + u * scale, shape)}
        pop, meas, ll = jax.vmap(log_probs)(point)
        w = pop + meas
        return (_lse_add(carry[0], w), _lse_add(carry[1], w + ll)), None

    empty = (jnp.full(shape, -jnp.inf), jnp.zeros(shape))
    (weights, joint), _ = jax.lax.scan(add, (empty, empty), nodes)
    return {"msd_inf_um2": _lse_value(joint) - _lse_value(weights)}


def _lse_add(state, term):
    """Streaming log-sum-exp: fold `term` into (running max, sum of exp(x − max))."""
    peak, total = state
    new = jnp.maximum(peak, term)
    return new, total * jnp.exp(peak - new) + jnp.exp(term - new)


def _lse_value(state):
    peak, total = state
    return peak + jnp.log(total)


def _stats(da, rhat, ess) -> dict:
    x = da.values.reshape(-1)
    q05, q50, q95 = np.quantile(x, [0.05, 0.5, 0.95])
    return dict(mean=float(x.mean()), sd=float(x.std(ddof=1)), q05=q05, q50=q50, q95=q95, r_hat=float(rhat), ess_bulk=float(ess))


def _row(group: str, parameter: str, da) -> dict:
    ds = da.to_dataset(name="x")
    return dict(group=group, parameter=parameter,
                **_stats(da, az.rhat(ds, method="rank")["x"].values, az.ess(ds, method="bulk")["x"].values))


def summarize(idata, variant: population.Variant, reference: str, stiffness: quantities.CiliumStiffness | None = None) -> pd.DataFrame:
    """The `summary.csv` table: k_T (group `all`; per session `session:<label>` when calibrated),
    per-group parameters, the cilium's own stiffness at L_ref (`cilium_k_pN_per_um`,
    `cilium_EI_pN_um2`, `cilium_persistence_length_um`), `ratio_vs_<ref>:<name>` contrasts of all
    of these with `p_gt_1`, and any learnt noise or random-effect scales (group `all`)."""
    post = idata.posterior
    rows = [_row("all", "k_T_pN_per_um", post["k_T_pN_per_um"])]
    if "k_T_session_pN_per_um" in post:
        rows += [_row(f"session:{s}", "k_T_pN_per_um", post["k_T_session_pN_per_um"].sel(session=s))
                 for s in post.coords["session"].values]
    groups = list(post.coords["group"].values)
    for name in variant.parameters:
        rows += [_row(g, name, post[name].sel(group=g)) for g in groups]
    L_ref = np.nan
    if stiffness is not None:
        L_ref = stiffness.reference_length_um
        for name in quantities.STIFFNESS:
            rows += [dict(_row(g, name, stiffness.draws[name].sel(group=g)), reference_length_um=L_ref) for g in groups]
    names = list(variant.parameters)
    source = post
    if stiffness is not None:
        source = xr.merge([post[names], stiffness.draws], compat="override")
        names += list(quantities.STIFFNESS)
    ratios = quantities.contrasts(source, names, reference).draws
    for name in names:
        for g in ratios.coords["group"].values:
            da = ratios[name].sel(group=g)
            rows.append(dict(_row(str(g), f"ratio_vs_{reference}:{name}", da), p_gt_1=float((da.values > 1).mean()),
                             reference_length_um=L_ref if name in quantities.STIFFNESS else np.nan))
    for extra in ("msd_extra_sd_um2", "msd_sigma_log", "session_sd_log_k_T"):
        if extra in post:
            rows.append(_row("all", extra, post[extra]))
    return pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))


class Fit:
    """The result of `fit`: posterior, least squares, diagnostics and model comparison.

    Attributes:
        idata: ArviZ InferenceData (posterior, prior, predictive, log-likelihood, data).
        cohort: the validated `Cohort`.
        settings: `ModelSettings`; sampler: `SamplerSettings`; base: the `Cilium` tree used.
        lsq: the `lsq.csv` table; comparison: PSIS-LOO table of the variants (or None).
        others: {variant: {"converged": bool, "checks": [...]}} for the comparison fits.
        calibration: the per-session calibration table (`read_calibration`) or None.
        reference_length_um: L_ref of the cilium-stiffness quantities, µm (default: the cohort's
            median measured length).
    """

    def __init__(self, idata, cohort, settings, sampler, base, lsq_table, comparison=None, others=None, info=None,
                 calibration=None, reference_length_um=None):
        self.idata = idata
        self.calibration = calibration
        self.reference_length_um = (float(np.median(cohort.length_um)) if reference_length_um is None
                                    else _reference_length(reference_length_um))
        self.cohort = cohort
        self.settings = settings
        self.sampler = sampler
        self.base = base
        self.lsq = lsq_table
        self.comparison = comparison
        self.others = others or {}
        self.info = info or {"versions": versions(), "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")}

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

    def replicate_msd(self, mean_um2: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """New observations around (draws, …) mean plateaus, µm², with the fit's likelihood at a
        typical row (the median se of the cohort); one noise draw per posterior draw."""
        n = mean_um2.shape[0]
        eps = rng.standard_normal((n,) + (1,) * (mean_um2.ndim - 1))
        noise = {k: v.reshape((n,) + (1,) * (mean_um2.ndim - 1)) for k, v in self.noise_draws(n).items()}
        if self.settings.likelihood == "se+extra":
            rel_se = float(np.median(self.cohort.msd_inf_se_um2 / self.cohort.msd_inf_um2))
            return mean_um2 + np.sqrt((rel_se * mean_um2) ** 2 + noise["msd_extra_sd_um2"] ** 2) * eps
        if self.settings.msd_error == "learn":
            sigma = noise["msd_sigma_log"]
        elif self.settings.msd_error == "se":
            sigma = float(np.median(self.cohort.msd_inf_se_um2 / self.cohort.msd_inf_um2))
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
            return float(np.median(self.cohort.msd_inf_se_um2 / self.cohort.msd_inf_um2))
        return float(self.settings.msd_error)

    def contraction(self) -> pd.DataFrame:
        """Prior-vs-posterior contraction of every physical parameter."""
        return diagnostics.contraction_table(self.idata, ["k_T_pN_per_um", *self.variant.parameters])

    def predictive(self) -> pd.DataFrame:
        """Prior and posterior predictive coverage per group."""
        return diagnostics.predictive_checks(self.idata)

    def report(self, path, force: bool = False) -> pathlib.Path:
        """Write the self-contained HTML report to `path` (refuses to overwrite unless `force`)."""
        from ..report import write_report

        return write_report(self, path, force=force)

    def save(self, directory, force: bool = False) -> pathlib.Path:
        """Write `report.html`, `summary.csv`, `posterior.nc`, `lsq.csv` and `figures/` atomically
        to `directory` (refused if it exists, unless `force`; `force` replaces only the files
        jaxcilia wrote there, and only in a folder it made: `jaxcilia._io.atomic_dir`)."""
        with atomic_dir(directory, force) as tmp:
            self.write_outputs(tmp)
        return pathlib.Path(directory)

    def write_outputs(self, directory: pathlib.Path):
        """Write the output files into the existing (temporary) `directory`; see `save`. Only
        process 0 of a multi-process run writes (the others' `directory` is scratch)."""
        from ..report import figures, write_report

        if not sharding.is_writer():
            return

        self.summary().to_csv(directory / "summary.csv", index=False)
        self.lsq.to_csv(directory / "lsq.csv", index=False)
        (directory / "posterior.nc").write_bytes(_netcdf_bytes(self._with_answers(self._attach_attrs())))
        pngs = figures.render_png(self)
        (directory / "figures").mkdir()
        for name, png in pngs.items():
            (directory / "figures" / f"{name}.png").write_bytes(png)
        write_report(self, directory / "report.html", force=True, pngs=pngs)

    def _with_answers(self, idata):
        """A copy of `idata` with the groups `cilium_stiffness` and `contrasts` (draws, dims
        (chain, draw, group); attrs `reference_length_um`, `reference`)."""
        out = idata.copy()
        with warnings.catch_warnings():  # ArviZ warns that these groups are not in its scheme
            warnings.simplefilter("ignore", UserWarning)
            for name in ("cilium_stiffness", "contrasts"):
                if name in out.groups():
                    delattr(out, name)
            out.add_groups(cilium_stiffness=self.cilium_stiffness().draws, contrasts=self.contrasts().draws)
        return out

    def _attach_attrs(self):
        meta = {
            "settings": _settings_to_dict(self.settings),
            "reference_length_um": self.reference_length_um,
            "calibration_csv": None if self.calibration is None else self.calibration.to_csv(index=False),
            "sampler": dataclasses.asdict(self.sampler),
            "base": base_to_dict(self.base),
            "cohort_csv": self.cohort.table.to_csv(index=False),
            "reference": self.reference,
            "comparison": None if self.comparison is None else self.comparison.to_json(orient="split"),
            "others": self.others,
            "info": self.info,
        }
        self.idata.posterior.attrs["jaxcilia"] = json.dumps(meta)
        return self.idata

    @classmethod
    def load(cls, directory) -> "Fit":
        """Read a `Fit` back from the directory `save` wrote (needs posterior.nc and lsq.csv).

        Raises `InputError` naming the file for a missing, truncated or foreign side file.
        """
        directory = pathlib.Path(directory)
        nc, lsq_csv = directory / "posterior.nc", directory / "lsq.csv"
        for p in (nc, lsq_csv):
            if not p.is_file():
                raise InputError(f"{p}: missing; is {directory} a `jaxcilia fit` output directory?")
        try:
            idata = az.from_netcdf(str(nc), engine="h5netcdf")
            meta = json.loads(idata.posterior.attrs["jaxcilia"])
            cohort = read_cohort(pd.read_csv(io.StringIO(meta["cohort_csv"]), dtype=str, keep_default_na=False),
                                 reference=meta["reference"], name=str(nc))
            comparison = None if meta["comparison"] is None else pd.read_json(io.StringIO(meta["comparison"]), orient="split")
            settings, sampler = _settings_from_dict(meta["settings"]), _sampler_settings(meta["sampler"])
            base, others, info = base_from_dict(meta["base"]), meta["others"], meta["info"]
            calibration = (None if meta.get("calibration_csv") is None
                           else pd.read_csv(io.StringIO(meta["calibration_csv"]), dtype={"session": str}))
            reference_length_um = meta.get("reference_length_um")
            for name in ("cilium_stiffness", "contrasts"):  # recomputed from the posterior
                if name in idata.groups():
                    delattr(idata, name)
        except InputError:
            raise
        except Exception as err:  # h5py/netCDF/JSON errors of a truncated or foreign file
            raise InputError(f"{nc}: not a readable jaxcilia posterior ({type(err).__name__}: {err})") from None
        try:
            lsq_table = pd.read_csv(lsq_csv)
        except Exception as err:
            raise InputError(f"{lsq_csv}: not a readable CSV table ({type(err).__name__}: {err})") from None
        absent = [c for c in lsq.COLUMNS if c not in lsq_table.columns]
        if absent:
            raise InputError(f"{lsq_csv}: missing column(s) {', '.join(absent)}; is it a `jaxcilia fit` lsq.csv?")
        return cls(idata, cohort, settings, sampler, base, lsq_table, comparison, others, info, calibration,
                   reference_length_um)


def _netcdf_bytes(idata) -> bytes:
    """`idata` as the netCDF-4 file `InferenceData.to_netcdf` writes (zlib-compressed numbers),
    built in memory: HDF5 writing straight to a full disk crashes the process (issue 14)."""
    tree = idata.to_datatree()
    encoding = {
        node.path: {name: {"zlib": True} for name, v in node.variables.items() if v.dtype.kind in "biufc"}
        for node in tree.subtree if node.variables
    }
    return bytes(tree.to_netcdf(engine="h5netcdf", encoding=encoding))


def _settings_to_dict(settings: ModelSettings) -> dict:
    d = dataclasses.asdict(settings)
    d["priors"] = [[name, type(prior).__name__, dataclasses.asdict(prior)] for name, prior in settings.priors]
    return d


def _settings_from_dict(d: dict) -> ModelSettings:
    """`ModelSettings` from a saved dict; a file of an older release (no `likelihood`) was "fraction"."""
    kinds = {"LogNormalPrior": M.LogNormalPrior, "HalfNormalPrior": M.HalfNormalPrior}
    priors = tuple((name, kinds[kind](**fields)) for name, kind, fields in d.get("priors", []))
    return ModelSettings(**{**d, "priors": priors})


def _reference_length(value) -> float:
    try:
        L = float(value)
    except (TypeError, ValueError):
        L = float("nan")
    if not (np.isfinite(L) and 0.2 <= L <= 100.0):
        raise InputError(f"--reference-length-um {value!r}: a cilium length in µm, 0.2–100")
    return L


def _sampler_settings(d: dict) -> SamplerSettings:
    """`SamplerSettings` from a saved dict; keys of older releases (`chain_method`) are dropped."""
    return SamplerSettings(**{f.name: d[f.name] for f in dataclasses.fields(SamplerSettings) if f.name in d})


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


def compare_variants(idatas: dict) -> pd.DataFrame:
    """PSIS-LOO comparison (`arviz.compare`, stacking weights) of fitted variants, best first."""
    with warnings.catch_warnings():  # high Pareto k is reported in the table, not warned about
        warnings.simplefilter("ignore", UserWarning)
        table = az.compare(idatas, ic="loo")
        worst_k = {name: float(np.max(az.loo(d, pointwise=True).pareto_k.values)) for name, d in idatas.items()}
    table["max_pareto_k"] = [worst_k[n] for n in table.index]
    return table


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
    compare: bool = True,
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
        compare: also fit the other variants for the PSIS-LOO comparison.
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
        comparison = compare_variants(idatas)
    return Fit(idata, cohort, settings, sampler, base, lsq_table, comparison, others, calibration=table,
               reference_length_um=L_ref)
