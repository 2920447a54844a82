"""The spectral cohort model (docs/science.md §8.6): each cilium's blocked periodogram under its
exact Gamma likelihood, hierarchical over treatment groups.

What a fit is fitted to is an object (`observations`): `Spectra()` selects this model.

The spectral model shares the MSD∞ model's priors and structure (`model.trap_sites`,
`group_parameters`, `session_sites`, `true_lengths`: k_T shared, per session or calibrated; the
per-group parameters, with partial pooling if asked; the errors-in-variables lengths), with the
variant `variants.ShellSpectral` (G/E_z, γ₀, msd_bb, τ_bb per group) and, per block b of cilium i,

    P_b ~ Gamma(m_b, rate m_b/S_i(f_b)),   S_i = `ShellSpectral.spectrum` (`analysis.spectra.driven_tip_psd_hz`),

with θ_bb = msd_bb·τ_bb/γ₀ (eq 7's, µm⁴/pN) a deterministic site per group. NUTS runs through the
compiled functions of `sampler` (a `SpectralKey` binds this model).
"""

import dataclasses
import functools

import arviz as az
import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
import pandas as pd
from numpyro.infer import Predictive

from .. import params as P
from . import diagnostics
from . import model as M
from .cohort import Cohort
from .noise import FixedFraction
from .posterior import SamplerSettings
from .sampler import constrain, initial_points, run_nuts
from .variants import SPECTRAL

THETA_BB = "theta_bb_um4_per_pN"
"""The derived site θ_bb = msd_bb·τ_bb/γ₀ (eq 7's basal-body intensity per drag, µm⁴/pN)."""


def block_inputs(cohort: Cohort, spectra: dict) -> dict:
    """The model's per-block data from {cilium_id: `analysis.spectra.Spectrum`} in the cohort's order:
    `block_cilium` (the block's row), `f_hz`, `sample_rate_hz`, `f_diode_hz`, `alpha_diode`,
    `n_averaged` and the observed `psd_obs`."""
    own = [spectra[c] for c in cohort.cilium_ids]
    cat = lambda k: jnp.asarray(np.concatenate([getattr(s, k) for s in own]), dtype=jnp.float64)
    return dict(block_cilium=jnp.asarray(np.repeat(np.arange(len(own)), [s.f_hz.size for s in own])),
                f_hz=cat("f_hz"), sample_rate_hz=cat("sample_rate_hz"), f_diode_hz=cat("f_diode_hz"),
                alpha_diode=cat("alpha_diode"), n_averaged=cat("n_averaged"), psd_obs=cat("psd_um2_per_hz"))


def gamma_log_likelihood(psd_obs, n_averaged, model_psd):
    """log Gamma(P | m, rate m/S) of block means P of m exponential values of mean S (docs/science.md §7.7)."""
    return dist.Gamma(n_averaged, n_averaged / model_psd).log_prob(psd_obs)


def spectral_model(length_obs_um, group_index, n_groups: int, *, settings: M.ModelSettings, base: P.Cilium,
                   block_cilium, f_hz, sample_rate_hz, f_diode_hz, alpha_diode, n_averaged, psd_obs=None,
                   session_index=None, n_sessions: int = 0, k_T_cal_log=None, k_T_cal_sd_log=None):
    """numpyro model of the cohort's spectra (module docstring); the arguments as `model.cohort_model`'s
    and `block_inputs`' (`psd_obs` None: simulate the blocks)."""
    variant = settings.variant
    k_T, k_T_row = M.trap_sites(settings, session_index, n_sessions, k_T_cal_log, k_T_cal_sd_log)
    per_group = M.group_parameters(variant, n_groups, settings)
    k_T_row = M.session_sites(settings, k_T, k_T_row, session_index, n_sessions)
    with numpyro.plate("group", n_groups):
        numpyro.deterministic(THETA_BB, variant.theta_bb(per_group))
    rows = {name: value[group_index] for name, value in per_group.items()}
    length = M.true_lengths(settings, group_index, n_groups, length_obs_um, variant.log_drag_shift(rows))
    k_T_rows = jnp.broadcast_to(k_T_row, length.shape)
    psd = variant.spectrum(base, length, k_T_rows, rows, block_cilium, f_hz, sample_rate_hz, f_diode_hz, alpha_diode)
    with numpyro.plate("block", f_hz.shape[0]):
        numpyro.sample("psd_um2_per_hz", dist.Gamma(n_averaged, n_averaged / psd), obs=psd_obs)


@dataclasses.dataclass(frozen=True)
class SpectralKey:
    """The static structure of a spectral model (as `sampler.ModelKey`)."""

    settings: M.ModelSettings
    n_groups: int
    n_sessions: int = 0
    dense_mass = True
    """A dense mass matrix: the spectra pin k_eff and γ of every cilium, so k_T, G/E_z, γ₀ and
    the lengths are correlated (94 leapfrog steps per iteration with a diagonal one, 12 cilia)."""
    warm_start = False
    """Warmup from the random start with the identity metric (the warm start of `warmstart` is
    not measured on the spectral model)."""

    def bind(self):
        return functools.partial(spectral_model, settings=self.settings, n_groups=self.n_groups,
                                 n_sessions=self.n_sessions)


def summary_names() -> list[str]:
    """The physical parameters a spectral fit reports: k_T, the variant's per-group ones and θ_bb."""
    return ["k_T_pN_per_um", *SPECTRAL.parameters, THETA_BB]


@functools.partial(jax.jit, static_argnames=("key", "num_samples"))
def _prior_draws(rng, data: dict, *, key: SpectralKey, num_samples: int) -> dict:
    """Prior draws of the reported parameters (the blocks themselves are not kept)."""
    return Predictive(key.bind(), num_samples=num_samples, return_sites=summary_names())(rng, **data)


@dataclasses.dataclass(frozen=True, eq=False)
class SpectralFit:
    """A spectral cohort fit: the posterior (`idata`: posterior, prior, sample_stats), its cohort
    and settings. `identification()` and `summary()` are what it answers."""

    idata: az.InferenceData
    cohort: Cohort
    settings: M.ModelSettings
    sampler: SamplerSettings

    @functools.cached_property
    def checks(self) -> list:
        return diagnostics.convergence_checks(self.idata)

    @property
    def converged(self) -> bool:
        return all(c.passed for c in self.checks)

    def identification(self) -> pd.DataFrame:
        """`diagnostics.contraction_table` of every reported parameter: contraction and verdict."""
        return diagnostics.contraction_table(self.idata, summary_names())

    def summary(self) -> pd.DataFrame:
        """Per group and parameter: median, 5 % and 95 % quantiles, posterior sd of log x, verdict."""
        table = self.identification()
        rows = []
        for rec in table.to_dict("records"):
            x = self.idata.posterior[rec["parameter"]]
            x = x.sel(group=rec["group"]) if "group" in x.dims else x
            q = np.quantile(x.values, [0.05, 0.5, 0.95])
            rows.append(dict(group=rec["group"], parameter=rec["parameter"], median=q[1], q05=q[0], q95=q[2],
                             posterior_sd_log=rec["posterior_sd_log"], verdict=rec["verdict"]))
        return pd.DataFrame(rows)


def fit_spectra(cohort: Cohort, spectra: dict, settings: M.ModelSettings, sampler: SamplerSettings, base: P.Cilium,
                calibration: pd.DataFrame | None = None) -> SpectralFit:
    """NUTS on `spectral_model` (module docstring) → `SpectralFit`. `settings.variant` must be
    `variants.SPECTRAL`; its noise is not used (the blocks' likelihood is Gamma)."""
    from .posterior import _model_inputs

    key = SpectralKey(settings, len(cohort.groups), len(cohort.sessions))
    inputs = _model_inputs(cohort, dataclasses.replace(settings, noise=FixedFraction()), calibration)
    data = {**inputs, **block_inputs(cohort, spectra), "base": cohort.physics(base)}
    k_init, k_run, k_prior = jax.random.split(jax.random.PRNGKey(sampler.seed), 3)
    chains, n = sampler.chains, sampler.samples
    with jax.numpy_dtype_promotion("standard"):
        z0 = initial_points(k_init, data, key=key, chains=chains)
        run = run_nuts(jax.random.split(k_run, chains), z0, data, key=key, warmup=sampler.warmup, samples=n,
                       target_accept=sampler.target_accept, progress_bar=sampler.progress_bar,
                       label=f"{SPECTRAL.name} ({chains} chains)")
        flat = constrain({k: v.reshape(chains * n, *v.shape[2:]) for k, v in run["z"].items()}, data, key=key)
        prior = _prior_draws(k_prior, {k: v for k, v in data.items() if k != "psd_obs"}, key=key,
                             num_samples=chains * n)
    posterior = {k: np.asarray(v).reshape(chains, n, *v.shape[1:]) for k, v in flat.items()}
    stats = {"lp": -np.asarray(run["potential_energy"]), "energy": np.asarray(run["energy"]),
             "diverging": np.asarray(run["diverging"]), "n_steps": np.asarray(run["num_steps"]),
             "acceptance_rate": np.asarray(run["accept_prob"])}
    dims = {**M.SITE_DIMS, **SPECTRAL.dims(), THETA_BB: ["group"]}
    coords = {"group": list(cohort.groups), "cilium": list(cohort.cilium_ids), "session": list(cohort.sessions)}
    idata = az.from_dict(posterior=posterior, sample_stats=stats, prior={k: np.asarray(v)[None] for k, v in prior.items()},
                         coords={k: v for k, v in coords.items() if v},
                         dims={k: v for k, v in dims.items() if v != ["session"] or cohort.sessions})
    return SpectralFit(idata, cohort, settings, sampler)


def simulate_spectra(rng: np.random.Generator, cohort: Cohort, truth: dict, k_T_pN_per_um: float, base: P.Cilium,
                     *, sample_rate_hz: float = 1e4, duration_s: float = 30.0, n_segments: int = 8,
                     f_diode_hz: float = np.inf, alpha_diode: float = 1.0, length_um=None) -> dict:
    """Synthetic sidecar spectra of `cohort`'s cilia: the exact model PSD at each cilium's true
    length (`length_um`, default the measured one) and its group's `truth` ({group: {parameter:
    value}}), blocked as `analyze` blocks a `duration_s` recording (its fitted bins) and drawn from
    the blocks' Gamma law. Returns {cilium_id: `analysis.spectra.Spectrum`}."""
    from ..analysis.spectra import block_spectrum

    n_bins = int(duration_s * sample_rate_hz) // n_segments
    f = np.arange(1, (n_bins + 1) // 2) * sample_rate_hz / n_bins
    f = f[(f >= f[1]) & (f <= 0.45 * sample_rate_hz)]
    template = block_spectrum(f, np.ones_like(f), n_segments * 2, sample_rate_hz, f_diode_hz, alpha_diode)
    n, nb = len(cohort.cilium_ids), template.f_hz.size
    lengths = cohort.length_um if length_um is None else np.asarray(length_um, dtype=np.float64)
    params = {name: np.asarray([truth[cohort.groups[g]][name] for g in cohort.group_index]) for name in SPECTRAL.parameters}
    tile = lambda x: np.tile(x, n)
    s = np.asarray(SPECTRAL.spectrum(cohort.physics(base), lengths, np.full(n, k_T_pN_per_um), params,
                                     np.repeat(np.arange(n), nb), tile(template.f_hz), tile(template.sample_rate_hz),
                                     tile(template.f_diode_hz), tile(template.alpha_diode))).reshape(n, nb)
    m = template.n_averaged
    return {cid: dataclasses.replace(template, psd_um2_per_hz=rng.gamma(m, s[i] / m))
            for i, cid in enumerate(cohort.cilium_ids)}
