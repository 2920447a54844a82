"""`fit`: per-treatment posteriors, least squares and model comparison of a cohort.

`fit(cohort)` runs the paper's least-squares protocol (`lsq`), samples the numpyro model
(`model.cohort_model`) with NUTS, adds prior and posterior predictive draws and pointwise
log-likelihoods, and — unless `compare=False` — samples the other three variants for a
PSIS-LOO comparison. The returned `Fit` holds everything needed to write and re-render the
outputs of docs/contract.md §5.1; `Fit.load(dir)` reads them back.
"""

import dataclasses
import datetime
import functools
import io
import json
import pathlib
import platform
import warnings
from importlib import metadata

import arviz as az
import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
from numpyro import handlers

from .. import params as P
from .. import sharding
from .._io import atomic_dir
from ..errors import InputError
from . import diagnostics, lsq, population
from .cohort import MIN_PER_GROUP_FIT, Cohort, read_cohort
from .model import ModelSettings
from .sampler import (
    LENGTH_SITE, ModelKey, bound_model, constrain, initial_points, posterior_predictive, prior_predictive, run_nuts,
)

SUMMARY_COLUMNS = ("group", "parameter", "mean", "sd", "q05", "q50", "q95", "r_hat", "ess_bulk")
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


def _model_inputs(cohort: Cohort, settings: ModelSettings) -> dict:
    kw = dict(length_obs_um=jnp.asarray(cohort.length_um), group_index=jnp.asarray(cohort.group_index))
    if settings.msd_error == "se":
        kw["msd_rel_se"] = jnp.asarray(cohort.msd_inf_se_um2 / cohort.msd_inf_um2)
    if settings.session_effect:
        kw["session_index"] = jnp.asarray(cohort.session_index)
    return kw


def _dims(variant: population.Variant, settings: ModelSettings) -> dict:
    dims = {"log_length_true_um": ["cilium"], "length_true_um": ["cilium"], "msd_inf_um2": ["cilium"],
            "length_obs_um": ["cilium"], "length_mu_log": ["group"], "length_sd_log": ["group"], "z_session": ["session"]}
    for name in variant.parameters:
        dims[name] = dims[f"log_{name}"] = dims[f"z_{name}"] = ["group"]
    return dims


def sample_posterior(cohort: Cohort, settings: ModelSettings, sampler: SamplerSettings, base: P.Cilium):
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
    inputs = {**_model_inputs(cohort, settings), "base": base}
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
                               progress_bar=sampler.progress_bar and sharding.is_writer()), chains)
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
    dims = _dims(variant, settings)
    return az.from_dict(
        posterior=posterior,
        sample_stats=stats,
        log_likelihood=by_chain(loglik),
        posterior_predictive=by_chain(post),
        prior={k: v for k, v in prior_np.items() if k != "msd_inf_um2"},
        prior_predictive={"msd_inf_um2": prior_np["msd_inf_um2"]},
        observed_data={"msd_inf_um2": cohort.msd_inf_um2},
        constant_data=constant,
        coords={k: v for k, v in coords.items() if v},
        dims=dims,
    )


LENGTH_GRID_HALF_WIDTH = 7.0
"""The latent length is integrated over ±7 measurement sds of the measured length."""
MAX_LOG_SLOPE = 7.0
"""A bound on |d log MSD∞ / d log L| over the variants (3 for 2k_BT/k_eff, 7 for eq 7's active term)."""


def _grid_spacing(cohort: Cohort, settings: ModelSettings, samples: dict) -> float:
    """A u-spacing equal to the narrowest likelihood width w = σ/|d log MSD∞/du| in the cohort.

    The trapezoid rule on a smooth, Gaussian-like integrand of width w with step h errs by
    about 2·exp(−2π²w²/h²): 5e-9 relative at h = w.
    """
    if settings.msd_error == "se":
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


def summarize(idata, variant: population.Variant, reference: str) -> pd.DataFrame:
    """The `summary.csv` table: k_T (group `all`), per-group parameters, `ratio_vs_<ref>:<p>` contrasts,
    and any learnt noise or random-effect scales (group `all`)."""
    post = idata.posterior
    rows = [_row("all", "k_T_pN_per_um", post["k_T_pN_per_um"])]
    groups = list(post.coords["group"].values)
    for name in variant.parameters:
        rows += [_row(g, name, post[name].sel(group=g)) for g in groups]
    for name in variant.parameters:
        rows += [
            _row(g, f"ratio_vs_{reference}:{name}", post[name].sel(group=g) / post[name].sel(group=reference))
            for g in groups if g != reference
        ]
    for extra in ("msd_sigma_log", "session_sd_log_k_T"):
        if extra in post:
            rows.append(_row("all", extra, post[extra]))
    return pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))


def contrast_probabilities(idata, variant: population.Variant, reference: str) -> pd.DataFrame:
    """P(ratio > 1) of each group's parameter over the reference group's."""
    post = idata.posterior
    rows = []
    for name in variant.parameters:
        for g in post.coords["group"].values:
            if g != reference:
                ratio = post[name].sel(group=g) / post[name].sel(group=reference)
                rows.append(dict(group=g, parameter=name, p_ratio_gt_1=float((ratio > 1).mean())))
    return pd.DataFrame(rows)


class Fit:
    """The result of `fit`: posterior, least squares, diagnostics and model comparison.

    Attributes:
        idata: ArviZ InferenceData (posterior, prior, predictive, log-likelihood, data).
        cohort: the validated `Cohort`.
        settings: `ModelSettings`; sampler: `SamplerSettings`; base: the `Cilium` tree used.
        lsq: the `lsq.csv` table; comparison: PSIS-LOO table of the variants (or None).
        others: {variant: {"converged": bool, "checks": [...]}} for the comparison fits.
    """

    def __init__(self, idata, cohort, settings, sampler, base, lsq_table, comparison=None, others=None, info=None):
        self.idata = idata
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

    def summary(self) -> pd.DataFrame:
        """The `summary.csv` table as a DataFrame."""
        return summarize(self.idata, self.variant, self.reference)

    def contraction(self) -> pd.DataFrame:
        """Prior-vs-posterior contraction of every physical parameter."""
        return diagnostics.contraction_table(self.idata, ["k_T_pN_per_um", *self.variant.parameters])

    def predictive(self) -> pd.DataFrame:
        """Prior and posterior predictive coverage per group."""
        return diagnostics.predictive_checks(self.idata)

    def contrasts(self) -> pd.DataFrame:
        """P(ratio > 1) per group and parameter against the reference."""
        return contrast_probabilities(self.idata, self.variant, self.reference)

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
        (directory / "posterior.nc").write_bytes(_netcdf_bytes(self._attach_attrs()))
        pngs = figures.render_png(self)
        (directory / "figures").mkdir()
        for name, png in pngs.items():
            (directory / "figures" / f"{name}.png").write_bytes(png)
        write_report(self, directory / "report.html", force=True, pngs=pngs)

    def _attach_attrs(self):
        meta = {
            "settings": dataclasses.asdict(self.settings),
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
            settings, sampler = ModelSettings(**meta["settings"]), _sampler_settings(meta["sampler"])
            base, others, info = base_from_dict(meta["base"]), meta["others"], meta["info"]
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
        return cls(idata, cohort, settings, sampler, base, lsq_table, comparison, others, info)


def _netcdf_bytes(idata) -> bytes:
    """`idata` as the netCDF-4 file `InferenceData.to_netcdf` writes (zlib-compressed numbers),
    built in memory: HDF5 writing straight to a full disk crashes the process (issue 14)."""
    tree = idata.to_datatree()
    encoding = {
        node.path: {name: {"zlib": True} for name, v in node.variables.items() if v.dtype.kind in "biufc"}
        for node in tree.subtree if node.variables
    }
    return bytes(tree.to_netcdf(engine="h5netcdf", encoding=encoding))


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
    msd_error: float | str = 0.1,
    length_sigma_um: float = 0.3,
    session_effect: bool = False,
    pooling: bool = False,
    compare: bool = True,
    base: P.Cilium | None = None,
    target_accept: float = 0.99,
    progress_bar: bool = True,
) -> Fit:
    """Fit the population model to a cohort, per treatment group.

    Arguments:
        cohort: `cohort.csv` path, a DataFrame with its columns, or a `Cohort`.
        model: `classical`, `generalized`, `shell` or `shell-bb` (default).
        reference: the group the contrasts are taken against.
        chains, warmup, samples, seed: NUTS settings (per chain).
        msd_error: σ of log MSD∞ (default 0.1 = 10 %), "learn" or "se" (per-row msd_inf_se_um2).
        length_sigma_um: σ of the length measurement, µm.
        session_effect: a per-session trap-stiffness random effect (needs a `session` column).
        pooling: partial pooling of per-group log parameters.
        compare: also fit the other three variants for the PSIS-LOO comparison.
        base: the `Cilium` tree with the fixed physics (E_z, µ_z, n shells, temperature).
        target_accept, progress_bar: sampler details.

    Returns:
        a `Fit`; `Fit.converged` is False when the convergence gates fail.

    Raises:
        InputError: bad cohort rows or incompatible settings.
    """
    cohort = cohort if isinstance(cohort, Cohort) else read_cohort(cohort, reference, min_per_group=MIN_PER_GROUP_FIT)
    settings = ModelSettings(model, msd_error, length_sigma_um, session_effect, pooling)
    sampler = SamplerSettings(chains, warmup, samples, seed, target_accept, progress_bar)
    _validate(cohort, settings, sampler)
    base = P.Cilium() if base is None else base
    variant = population.get_variant(model)
    lsq_table = lsq.to_frame(lsq.paper_protocol(variant, base, cohort))
    idata = sample_posterior(cohort, settings, sampler, base)
    comparison, others = None, {}
    if compare:
        idatas = {model: idata}
        for name in population.VARIANTS:
            if name != model:
                idatas[name] = sample_posterior(cohort, dataclasses.replace(settings, variant=name), sampler, base)
                checks = diagnostics.convergence_checks(idatas[name])
                others[name] = {"converged": all(c.passed for c in checks), "checks": [c.text for c in checks]}
        comparison = compare_variants(idatas)
    return Fit(idata, cohort, settings, sampler, base, lsq_table, comparison, others)
