"""The numpyro model of a cohort: a plain function of the data (numpyro's style).

Generative story, per cilium i in group g(i):

- k_T (pN/µm) is one trap stiffness shared by every group; with `session_effect` each
  calibration session s scales it, k_T,s = k_T·exp(τ_s·η_s), η_s ~ N(0, 1).
- each per-group parameter x of the variant (θ_bb, G/E_z, EI, J) has a log-normal prior
  (`PRIORS`); with `pooling` the group logs share a normal population instead,
  log x_g = µ_x + τ_x·z_g.
- the true length is latent, with classical measurement error (errors in variables): each
  group's true lengths are log-normal, log L_i ~ N(µ_L,g, τ_L,g) with `LENGTH_PRIORS` on
  µ_L and τ_L, and the measured length is L_obs,i ~ N(L_i, σ_L). This is how a length
  measurement arises; it lets each group's length distribution (which a drug may change)
  shrink a noisy measurement towards the lengths typical of its group.
- log MSD∞_obs,i ~ N(log MSD∞(L_i; k_T, x_g(i)), σ_i): multiplicative (log-normal) error,
  σ_i fixed (default 10 %), learnt (`msd_sigma_log`), or from the per-row standard error,
  σ_i = se_i/MSD∞_i.

The physical parameters are sampled standardised (non-centred, `z_*` ~ N(0, 1)) and mapped to
their scale by a `deterministic` site, which suits NUTS and makes a uniform initialisation in
(−2, 2) a draw within two prior sds of the prior median. The log lengths are sampled centred
(`log_length_true_um`) and start at the measured lengths: each is pinned by its own
measurement, where centring is the better geometry.

The physics is `population.msd_inf`; this module only states distributions.
"""

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpyro
import numpyro.distributions as dist

from ..params import Cilium
from . import population



@dataclasses.dataclass(frozen=True)
class LogNormalPrior:
    """log x ~ N(log median, sigma_log); `why` says where the scale comes from."""

    median: float
    sigma_log: float
    why: str

    @property
    def loc(self) -> float:
        return math.log(self.median)


PRIORS: dict[str, LogNormalPrior] = {
    "k_T_pN_per_um": LogNormalPrior(
        10.0, 1.5, "optical traps on a sub-µm tip: 1–100 pN/µm (95 % prior mass 0.5–190)"
    ),
    "theta_bb_um4_per_pN": LogNormalPrior(
        1e-6, 3.0, "basal-body noise: paper's fits 3e-7–2e-5 µm⁴/pN; 95 % prior mass 3e-9–4e-4"
    ),
    "G_over_Ez": LogNormalPrior(
        1e-6, 2.0, "microtubule shear anisotropy: ref 18 gives 4.3e-6, Taxol fits 4e-7; 95 % mass 2e-8–5e-5"
    ),
    "EI_pN_um2": LogNormalPrior(
        30.0, 1.5, "ciliary bending modulus: reported 10–300 pN·µm² (paper's intro); 95 % mass 1.6–570"
    ),
    "J_pN_um_per_rad": LogNormalPrior(10.0, 3.0, "basal rotary stiffness: unmeasured, deliberately broad"),
}
LENGTH_PRIORS = {
    "length_mu_log": (math.log(5.0), 0.75),
    "length_sd_log": 0.5,
}
"""Per-group population of true lengths: µ_L ~ N(log 5 µm, 0.75) (primary cilia 1–20 µm), τ_L ~
HalfNormal(0.5) (a group's lengths spread up to a few-fold)."""
MSD_SIGMA_PRIOR = LogNormalPrior(0.1, 0.5, "multiplicative MSD∞ error: the paper's ~10 %, learnable")
SESSION_TAU_SCALE = 0.1
"""Half-normal scale of the session spread of log k_T (a 10 % calibration spread)."""
POOLING_TAU_SCALE = 1.0
"""Half-normal scale of the between-group spread of a log parameter under partial pooling."""


@dataclasses.dataclass(frozen=True)
class ModelSettings:
    """Options of `cohort_model` (all documented in the module docstring).

    Fields:
        variant: model variant name (`population.VARIANTS`).
        msd_error: a float (fixed σ of log MSD∞, default 0.1), "learn", or "se".
        length_sigma_um: σ_L of the length measurement, µm (default 0.3, depth of focus).
        session_effect: per-session trap-stiffness random effect.
        pooling: partial pooling of the per-group log parameters.
    """

    variant: str = population.DEFAULT_VARIANT
    msd_error: float | str = 0.1
    length_sigma_um: float = 0.3
    session_effect: bool = False
    pooling: bool = False


@functools.partial(jax.jit, static_argnums=0)
def _mean_msd_um2(variant_name: str, base: Cilium, length_um, k_T_pN_per_um, params):
    """`population.msd_inf`, jitted so that numpyro's eager model runs compile it once."""
    return population.msd_inf(population.get_variant(variant_name), base, length_um, k_T_pN_per_um, params)


def _log_normal(name: str, prior: LogNormalPrior):
    """Non-centred log-normal site: z ~ N(0, 1), log x = log median + σ·z; returns log x."""
    z = numpyro.sample(f"z_{name}", dist.Normal(0.0, 1.0))
    return numpyro.deterministic(f"log_{name}", prior.loc + prior.sigma_log * z)


def _group_parameter(name: str, n_groups: int, pooling: bool):
    prior = PRIORS[name]
    if pooling:
        mu = _log_normal(f"mu_{name}", prior)
        tau = numpyro.sample(f"tau_log_{name}", dist.HalfNormal(POOLING_TAU_SCALE))
        with numpyro.plate("group", n_groups):
            z = numpyro.sample(f"z_{name}", dist.Normal(0.0, 1.0))
        log_x = numpyro.deterministic(f"log_{name}", mu + tau * z)
    else:
        with numpyro.plate("group", n_groups):
            log_x = _log_normal(name, prior)
    return numpyro.deterministic(name, jnp.exp(log_x))


def cohort_model(
    length_obs_um,
    group_index,
    n_groups: int,
    msd_obs_um2=None,
    *,
    settings: ModelSettings,
    base: Cilium,
    msd_rel_se=None,
    session_index=None,
    n_sessions: int = 0,
):
    """numpyro model of MSD∞ and L across a cohort (see the module docstring).

    Arguments:
        length_obs_um: (N,) measured lengths, µm, or None to simulate them.
        group_index: (N,) int group of each cilium.
        n_groups: number of groups.
        msd_obs_um2: (N,) observed MSD∞, µm², or None to simulate.
        settings: `ModelSettings`.
        base: parameter tree with the fixed physics (k_BT, shell settings).
        msd_rel_se: (N,) per-row relative standard errors se/MSD∞ (needed when msd_error = "se").
        session_index: (N,) int session of each cilium (needed with session_effect).
        n_sessions: number of sessions.
    """
    variant = population.get_variant(settings.variant)
    k_T = numpyro.deterministic("k_T_pN_per_um", jnp.exp(_log_normal("k_T_pN_per_um", PRIORS["k_T_pN_per_um"])))
    per_group = {name: _group_parameter(name, n_groups, settings.pooling) for name in variant.parameters}
    if settings.session_effect:
        tau_s = numpyro.sample("session_sd_log_k_T", dist.HalfNormal(SESSION_TAU_SCALE))
        with numpyro.plate("session", n_sessions):
            eta = numpyro.sample("z_session", dist.Normal(0.0, 1.0))
        k_T_row = k_T * jnp.exp(tau_s * eta[session_index])
    else:
        k_T_row = k_T
    if settings.msd_error == "learn":
        sigma = numpyro.deterministic("msd_sigma_log", jnp.exp(_log_normal("msd_sigma_log", MSD_SIGMA_PRIOR)))
    elif settings.msd_error == "se":
        sigma = msd_rel_se
    else:
        sigma = float(settings.msd_error)
    loc, scale = LENGTH_PRIORS["length_mu_log"]
    with numpyro.plate("group", n_groups):
        mu_L = numpyro.sample("length_mu_log", dist.Normal(loc, scale))
        tau_L = numpyro.sample("length_sd_log", dist.HalfNormal(LENGTH_PRIORS["length_sd_log"]))
    with numpyro.plate("cilium", group_index.shape[0]):
        log_length = numpyro.sample("log_length_true_um", dist.Normal(mu_L[group_index], tau_L[group_index]))
        length = numpyro.deterministic("length_true_um", jnp.exp(log_length))
        numpyro.sample("length_obs_um", dist.Normal(length, settings.length_sigma_um), obs=length_obs_um)
        rows = {name: value[group_index] for name, value in per_group.items()}
        mean = _mean_msd_um2(variant.name, base, length, k_T_row, rows)
        numpyro.sample("msd_inf_um2", dist.LogNormal(jnp.log(mean), sigma), obs=msd_obs_um2)
