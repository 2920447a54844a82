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
  shrink a noisy measurement towards the lengths typical of its group. With
  `lengths="integrate"` the model has no per-cilium site: each cilium's length is integrated
  out of its likelihood by adaptive Gauss–Hermite quadrature (`lengths`), a factor
  `cilium_marginal`; with "sample" (the default of the model and of `fit`; `design` traces it)
  the log length is the site `log_length_true_um`. Without the data (simulation, predictive draws)
  both sample the lengths.
- the measured plateau, by the settings' `noise` (`noise`: one class per likelihood):
  - `SEPlusExtra` (what `fit` uses by default): MSD∞_obs,i ~ N(MSD∞(L_i; k_T, x_g(i)), σ_i²) with
    σ_i² = se_i² + σ_extra²: each row's own standard error from trace analysis plus one learnt
    extra scatter σ_extra (`msd_extra_sd_um2`, µm²) for what the recording statistics do not
    hold (cilium-to-cilium variation, length and calibration errors). Its prior is weakly
    informative, σ_extra ~ HalfNormal(`EXTRA_SD_SCALE` × the median measured MSD∞): an extra
    scatter up to about the plateau itself.
  - the "fraction" likelihoods: log MSD∞_obs,i ~ N(log MSD∞(L_i; ...), σ_i), a multiplicative
    error with σ_i fixed (`FixedFraction`, default 0.1 = 10 %), learnt (`LearntFraction`,
    `msd_sigma_log`) or from the per-row standard error (`FractionFromSE`, σ_i = se_i/MSD∞_i).
- with `calibrated`, each session s has its own trap stiffness with the calibrated prior
  log k_T,s ~ N(log k_cal,s, se_cal,s/k_cal,s) (`jaxcilia calibrate`); `k_T_pN_per_um` is then
  the geometric mean of the session stiffnesses over the cilia, a cohort-typical value.
- every prior can be replaced (`ModelSettings.priors`, `parse_prior`).

Every positive parameter x also appears as `log10_x` (a deterministic site) for plots and
summaries on a log scale.

The physical parameters are sampled standardised (non-centred, `z_*` ~ N(0, 1)) and mapped to
their scale by a `deterministic` site, which suits NUTS and makes a uniform initialisation in
(−2, 2) a draw within two prior sds of the prior median. The log lengths are sampled centred
(`log_length_true_um`) and start at the measured lengths: each is pinned by its own
measurement, where centring is the better geometry.

The physics is the variant's `msd_inf` (`variants`); this module only states distributions.
"""

import dataclasses
import functools
import math
import re

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist

from ..errors import InputError
from ..params import Cilium
from . import lengths as LQ
from .noise import EXTRA_SD_SCALE, AbstractNoise, FixedFraction, noise_from_dict
from .variants import DEFAULT_VARIANT, VARIANTS, AbstractVariant


@dataclasses.dataclass(frozen=True)
class LogNormalPrior:
    """log x ~ N(log median, sigma_log); `why` says where the scale comes from."""

    median: float
    sigma_log: float
    why: str

    @property
    def loc(self) -> float:
        return math.log(self.median)

    def text(self) -> str:
        return f"lognormal(median {self.median:.3g}, σ_log {self.sigma_log:.3g})"


@dataclasses.dataclass(frozen=True)
class HalfNormalPrior:
    """x ~ HalfNormal(scale) for a scale parameter (units of x); `why` says where it comes from."""

    scale: float
    why: str

    def text(self) -> str:
        return f"halfnormal(scale {self.scale:.3g})"


PRIORS: dict[str, LogNormalPrior] = {
    "k_T_pN_per_um": LogNormalPrior(
        10.0, 1.5, "optical traps on a sub-µm tip: 1–100 pN/µm (95 % prior mass 0.5–190)"
    ),
    "theta_bb_um4_per_pN": LogNormalPrior(
        1e-6, 3.0, "basal-body noise: paper's fits 3e-7–2e-5 µm⁴/pN; 95 % prior mass 3e-9–4e-4"
    ),
    "msd_bb_um2": LogNormalPrior(
        1e-4, 3.0, "slow basal-body jitter 2⟨u²⟩ (unmeasured; 7 nm rms at the median); 95 % prior mass 3e-7–4e-2"
    ),
    "gamma0_pN_s_per_um2": LogNormalPrior(
        2e-3, 1.0, "drag per length: resistive-force theory gives 1–3e-3 pN·s/µm² in water; 95 % mass 3e-4–1.4e-2"
    ),
    "tau_bb_s": LogNormalPrior(
        1e-3, 2.5, "basal-body correlation time (unmeasured); 95 % prior mass 7e-6–0.13 s"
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
SCALE_PRIORS: dict[str, HalfNormalPrior] = {
    "msd_extra_sd_um2": HalfNormalPrior(
        float("nan"), f"extra MSD∞ scatter, µm²: HalfNormal({EXTRA_SD_SCALE:g} × the cohort's median MSD∞) unless set"),
    "session_sd_log_k_T": HalfNormalPrior(0.1, "session spread of log k_T (a 10 % calibration spread)"),
}
LENGTH_MODES = ("integrate", "sample")
"""How the model treats each cilium's latent length (`ModelSettings.lengths`)."""
POOLING_TAU_SCALE = 1.0
"""Half-normal scale of the between-group spread of a log parameter under partial pooling."""


@dataclasses.dataclass(frozen=True)
class ModelSettings:
    """Options of `cohort_model` (all documented in the module docstring).

    Fields:
        variant: the model variant (`variants`, default `ShellBB`).
        noise: the likelihood (`noise`); the model's default is `FixedFraction(0.1)`, `fit`'s
            `SEPlusExtra`.
        length_sigma_um: σ_L of the length measurement, µm (default 0.3, depth of focus).
        session_effect: per-session trap-stiffness random effect.
        pooling: partial pooling of the per-group log parameters.
        priors: ((name, `LogNormalPrior` | `HalfNormalPrior`), ...) replacing the defaults.
        calibrated: per-session k_T with calibrated priors (data `k_T_cal_log`, `k_T_cal_sd_log`).
        lengths: "sample" (each latent log length a site) or "integrate" (integrated out by
            quadrature, `lengths`); default "sample".
    """

    variant: AbstractVariant = VARIANTS[DEFAULT_VARIANT]
    noise: AbstractNoise = FixedFraction()
    length_sigma_um: float = 0.3
    session_effect: bool = False
    pooling: bool = False
    priors: tuple = ()
    calibrated: bool = False
    lengths: str = "sample"

    def __post_init__(self):
        if self.lengths not in LENGTH_MODES:
            raise InputError(f"{self.lengths!r}: choose one of {', '.join(LENGTH_MODES)}", where="lengths")

    def prior(self, name: str):
        """The prior of `name`: the user's (`priors`) or the default."""
        return dict(self.priors).get(name) or {**PRIORS, "msd_sigma_log": MSD_SIGMA_PRIOR, **SCALE_PRIORS}[name]

    def as_dict(self) -> dict:
        """A JSON-able form (variant and likelihood by name; inverse: `from_dict`)."""
        return dict(variant=self.variant.name, msd_error=self.noise.msd_error, length_sigma_um=self.length_sigma_um,
                    session_effect=self.session_effect, pooling=self.pooling, likelihood=self.noise.likelihood,
                    priors=[[name, type(p).__name__, dataclasses.asdict(p)] for name, p in self.priors],
                    calibrated=self.calibrated, lengths=self.lengths)

    @classmethod
    def from_dict(cls, d: dict) -> "ModelSettings":
        """The settings `as_dict` wrote (or an older release, `noise.noise_from_dict`)."""
        kinds = {k.__name__: k for k in (LogNormalPrior, HalfNormalPrior)}
        return cls(VARIANTS[d["variant"]], noise_from_dict(d), d["length_sigma_um"], d["session_effect"], d["pooling"],
                   tuple((name, kinds[kind](**fields)) for name, kind, fields in d.get("priors", [])),
                   d.get("calibrated", False), d.get("lengths", "sample"))


@functools.partial(jax.jit, static_argnums=0)
def _mean_msd_um2(variant: AbstractVariant, base: Cilium, length_um, k_T_pN_per_um, params):
    """`variant.msd_inf`, jitted so that numpyro's eager model runs compile it once."""
    return variant.msd_inf(base, length_um, k_T_pN_per_um, params)


def _log_normal(name: str, prior: LogNormalPrior):
    """Non-centred log-normal site: z ~ N(0, 1), log x = log median + σ·z; returns log x."""
    z = numpyro.sample(f"z_{name}", dist.Normal(0.0, 1.0))
    return numpyro.deterministic(f"log_{name}", prior.loc + prior.sigma_log * z)


def _positive(name: str, log_x):
    """The deterministic sites `name` = exp(log x) and `log10_<name>`; returns x."""
    numpyro.deterministic(f"log10_{name}", log_x / math.log(10.0))
    return numpyro.deterministic(name, jnp.exp(log_x))


def _group_parameter(name: str, n_groups: int, pooling: bool, prior: LogNormalPrior):
    if pooling:
        mu = _log_normal(f"mu_{name}", prior)
        tau = numpyro.sample(f"tau_log_{name}", dist.HalfNormal(POOLING_TAU_SCALE))
        with numpyro.plate("group", n_groups):
            z = numpyro.sample(f"z_{name}", dist.Normal(0.0, 1.0))
        log_x = numpyro.deterministic(f"log_{name}", mu + tau * z)
    else:
        with numpyro.plate("group", n_groups):
            log_x = _log_normal(name, prior)
    return _positive(name, log_x)


def cohort_model(
    length_obs_um,
    group_index,
    n_groups: int,
    msd_obs_um2=None,
    *,
    settings: ModelSettings,
    base: Cilium,
    msd_rel_se=None,
    msd_se_um2=None,
    msd_extra_scale_um2=None,
    session_index=None,
    n_sessions: int = 0,
    k_T_cal_log=None,
    k_T_cal_sd_log=None,
):
    """numpyro model of MSD∞ and L across a cohort (see the module docstring).

    Arguments:
        length_obs_um: (N,) measured lengths, µm, or None to simulate them.
        group_index: (N,) int group of each cilium.
        n_groups: number of groups.
        msd_obs_um2: (N,) observed MSD∞, µm², or None to simulate.
        settings: `ModelSettings`.
        base: parameter tree with the fixed physics (k_BT, shell settings).
        msd_rel_se: (N,) per-row relative standard errors se/MSD∞ (`FractionFromSE`).
        msd_se_um2: (N,) per-row standard errors, µm² (`SEPlusExtra`).
        msd_extra_scale_um2: the default HalfNormal scale of σ_extra, µm² (`SEPlusExtra`).
        session_index: (N,) int session of each cilium (needed with session_effect or calibrated).
        n_sessions: number of sessions.
        k_T_cal_log, k_T_cal_sd_log: (n_sessions,) log calibrated k_T and its sd (calibrated).
    """
    variant = settings.variant
    k_T, k_T_row = trap_sites(settings, session_index, n_sessions, k_T_cal_log, k_T_cal_sd_log)
    per_group = group_parameters(variant, n_groups, settings)
    k_T_row = session_sites(settings, k_T, k_T_row, session_index, n_sessions)
    sigma = settings.noise.sigma(settings.prior, msd_rel_se=msd_rel_se, msd_se_um2=msd_se_um2,
                                 msd_extra_scale_um2=msd_extra_scale_um2)
    rows = {name: value[group_index] for name, value in per_group.items()}
    mean = lambda length: _mean_msd_um2(variant, base, length, k_T_row, rows)
    if settings.lengths == "integrate" and msd_obs_um2 is not None and length_obs_um is not None:
        log_lik = lambda length: settings.noise.distribution(mean(length), sigma).log_prob(msd_obs_um2)
        integrated_lengths(settings, group_index, n_groups, length_obs_um, log_lik)
        return
    length = true_lengths(settings, group_index, n_groups, length_obs_um)
    with numpyro.plate("cilium", group_index.shape[0]):
        settings.noise.observe(mean(length), sigma, msd_obs_um2)


def trap_sites(settings: ModelSettings, session_index, n_sessions: int, k_T_cal_log, k_T_cal_sd_log):
    """The k_T sites before the per-group ones: (shared k_T, None), or (None, each cilium's
    calibrated k_T), pN/µm (module docstring)."""
    if settings.calibrated:
        with numpyro.plate("session", n_sessions):
            z = numpyro.sample("z_k_T_session", dist.Normal(0.0, 1.0))
            log_k_s = numpyro.deterministic("log_k_T_session_pN_per_um", k_T_cal_log + k_T_cal_sd_log * z)
            k_T_s = _positive("k_T_session_pN_per_um", log_k_s)
        _positive("k_T_pN_per_um", jnp.mean(log_k_s[session_index]))
        return None, k_T_s[session_index]
    return _positive("k_T_pN_per_um", _log_normal("k_T_pN_per_um", settings.prior("k_T_pN_per_um"))), None


def session_sites(settings: ModelSettings, k_T, k_T_row, session_index, n_sessions: int):
    """The session effect's sites after the per-group ones → each cilium's k_T (or the shared
    one), pN/µm."""
    if settings.session_effect and not settings.calibrated:
        tau_s = numpyro.sample("session_sd_log_k_T", dist.HalfNormal(settings.prior("session_sd_log_k_T").scale))
        with numpyro.plate("session", n_sessions):
            eta = numpyro.sample("z_session", dist.Normal(0.0, 1.0))
        return k_T * jnp.exp(tau_s * eta[session_index])
    return k_T_row if settings.calibrated else k_T


def group_parameters(variant: AbstractVariant, n_groups: int, settings: ModelSettings) -> dict:
    """{name: (n_groups,) value} of the variant's per-group parameters, sampled by their priors."""
    return {name: _group_parameter(name, n_groups, settings.pooling, settings.prior(name)) for name in variant.parameters}


def length_population(n_groups: int):
    """The sites µ_L, τ_L of each group's log-normal population of true lengths (log µm)."""
    loc, scale = LENGTH_PRIORS["length_mu_log"]
    with numpyro.plate("group", n_groups):
        mu_L = numpyro.sample("length_mu_log", dist.Normal(loc, scale))
        tau_L = numpyro.sample("length_sd_log", dist.HalfNormal(LENGTH_PRIORS["length_sd_log"]))
    return mu_L, tau_L


def true_lengths(settings: ModelSettings, group_index, n_groups: int, length_obs_um, log_shift=0.0):
    """The errors-in-variables lengths: per-group log-normal populations, each cilium's true
    length (`length_true_um`, µm) measured with sd σ_L (`length_obs_um`); returns the true lengths.
    The sampled site is log L + `log_shift` (a per-cilium offset; the same density, a better
    geometry where the data pin a product such as γ₀L, `spectral`)."""
    mu_L, tau_L = length_population(n_groups)
    with numpyro.plate("cilium", group_index.shape[0]):
        shifted = numpyro.sample("log_length_true_um", dist.Normal(mu_L[group_index] + log_shift, tau_L[group_index]))
        length = numpyro.deterministic("length_true_um", jnp.exp(shifted - log_shift))
        numpyro.sample("length_obs_um", dist.Normal(length, settings.length_sigma_um), obs=length_obs_um)
    return length


def length_log_integrand(settings: ModelSettings, mu_log, tau_log, length_obs_um, log_lik):
    """f(t) of `lengths` for each cilium: the log densities of `true_lengths`' two sites at the
    log length t (log µm) plus `log_lik`(eᵗ), the plateau's log likelihood at length eᵗ (µm)."""
    return lambda t: (dist.Normal(mu_log, tau_log).log_prob(t)
                      + dist.Normal(jnp.exp(t), settings.length_sigma_um).log_prob(length_obs_um) + log_lik(jnp.exp(t)))


def integrated_lengths(settings: ModelSettings, group_index, n_groups: int, length_obs_um, log_lik):
    """`true_lengths` and the plateau's observation with each length integrated out: the factor
    `cilium_marginal` = log ∫ p(MSD∞_obs,i | L) p(L_obs,i | L) p(log L | µ_L, τ_L) d log L per
    cilium (`lengths.log_integral`); `log_lik`(L) is the plateau's (N,) log likelihood at lengths L (µm)."""
    mu_L, tau_L = length_population(n_groups)
    mu, tau = mu_L[group_index], tau_L[group_index]
    f = length_log_integrand(settings, mu, tau, length_obs_um, log_lik)
    centre, scale = LQ.laplace(f, *LQ.start(mu, tau, length_obs_um, settings.length_sigma_um))
    with numpyro.plate("cilium", group_index.shape[0]):
        numpyro.factor("cilium_marginal", LQ.log_integral(f, centre, scale))


SITE_DIMS = {
    "log_length_true_um": ["cilium"], "length_true_um": ["cilium"], "msd_inf_um2": ["cilium"], "length_obs_um": ["cilium"],
    "length_mu_log": ["group"], "length_sd_log": ["group"], "z_session": ["session"],
    **{f.format("k_T_session_pN_per_um"): ["session"] for f in ("{}", "log_{}", "log10_{}")}, "z_k_T_session": ["session"],
}
"""ArviZ dims of the model's own sites (a variant's per-group sites: `AbstractVariant.dims`)."""


def session_k_T(posterior):
    """Posterior draws of each session's trap stiffness, pN/µm, dims (chain, draw, session): the
    calibrated `k_T_session_pN_per_um`, or k_T·exp(τ·η_s) of the session effect (docs/science.md
    §8.2); None for a fit with one k_T."""
    if "k_T_session_pN_per_um" in posterior:
        return posterior["k_T_session_pN_per_um"]
    if "z_session" in posterior:
        return posterior["k_T_pN_per_um"] * np.exp(posterior["session_sd_log_k_T"] * posterior["z_session"])
    return None


def k_T_per_cilium(posterior, session_index, n_cilia: int) -> np.ndarray:
    """(draws, N) trap stiffness of each cilium, pN/µm, from the posterior's k_T sites (chains
    flattened): its session's k_T (`session_k_T`), else the shared k_T — the model's k_T_row."""
    n = posterior.sizes["chain"] * posterior.sizes["draw"]
    k_s = session_k_T(posterior)
    if k_s is not None:
        return k_s.transpose("chain", "draw", "session").values.reshape(n, -1)[:, session_index]
    return posterior["k_T_pN_per_um"].values.reshape(n, 1) * np.ones((1, n_cilia))


PRIOR_NAMES = (*PRIORS, "msd_sigma_log", *SCALE_PRIORS)
"""Every parameter whose prior `--prior NAME=DIST(...)` may set."""
_PRIOR_TEXT = re.compile(r"^\s*([A-Za-z0-9_]+)\s*=\s*([a-z]+)\s*\(([^()]*)\)\s*$")


def parse_prior(text: str, option: str = "--prior"):
    """`NAME=lognormal(median, sigma_log)` or `NAME=halfnormal(scale)` → (name, prior).

    lognormal is for the positive physical parameters (k_T, θ_bb, G/E_z, EI, J, msd_sigma_log),
    median in the parameter's units; halfnormal for the scales (`msd_extra_sd_um2` in µm²,
    `session_sd_log_k_T`). Raises `InputError` (one line naming `option`) otherwise.
    """
    match = _PRIOR_TEXT.match(str(text))
    if not match:
        raise InputError(f"{option} {text!r}: write NAME=lognormal(median, sigma_log) or NAME=halfnormal(scale)")
    name, family, args = match.groups()
    if name not in PRIOR_NAMES:
        raise InputError(f"{option} {text!r}: unknown parameter {name!r}; choose one of {', '.join(PRIOR_NAMES)}")
    want = "halfnormal" if name in SCALE_PRIORS else "lognormal"
    if family != want:
        raise InputError(f"{option} {text!r}: {name} takes {want}(...), not {family!r}")
    try:
        values = [float(a) for a in args.split(",")]
    except ValueError:
        raise InputError(f"{option} {text!r}: the arguments must be numbers") from None
    if len(values) != (1 if want == "halfnormal" else 2) or not all(math.isfinite(v) and v > 0 for v in values):
        shape = "halfnormal(scale > 0)" if want == "halfnormal" else "lognormal(median > 0, sigma_log > 0)"
        raise InputError(f"{option} {text!r}: expected {shape}")
    why = f"set by the user ({option} {text.strip()})"
    return name, (HalfNormalPrior(values[0], why) if want == "halfnormal" else LogNormalPrior(values[0], values[1], why))


def prior_overrides(priors) -> tuple:
    """User priors — a {name: text or prior}, or an iterable of "NAME=DIST(...)" texts — as the
    `ModelSettings.priors` tuple (later entries win)."""
    if not priors:
        return ()
    items = priors.items() if isinstance(priors, dict) else [(None, p) for p in priors]
    out = {}
    for name, value in items:
        if isinstance(value, (LogNormalPrior, HalfNormalPrior)):
            want = HalfNormalPrior if name in SCALE_PRIORS else LogNormalPrior
            if name not in PRIOR_NAMES or not isinstance(value, want):
                raise InputError(f"priors= {name!r}: give a {want.__name__} for one of {', '.join(PRIOR_NAMES)}")
            out[name] = value
        else:
            key, prior = parse_prior(value if name is None else f"{name}={value}", "--prior" if name is None else "priors=")
            out[key] = prior
    return tuple(out.items())
