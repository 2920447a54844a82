"""PSD cross-check: blocked periodogram, aliased + diode-filtered Lorentzian (eq 12), Whittle fit.

The continuous one-sided overdamped PSD is `lorentzian_psd_hz` = D/(π²(f_c² + f²)) (eq 12,
m = 0). Sampling at f_s folds every image f + n·f_s onto [0, f_s/2] (Berg-Sørensen &
Flyvbjerg, Rev. Sci. Instrum. 75, 594, 2004), and the QPD diode acts as a low-pass
H²(f) = α² + (1 − α²)/(1 + f²/f_d²). Both are summed in closed form with

    Σ_n 1/(a² + (f + n f_s)²) = (π/(a f_s))·(1 − c²)/(1 + c² − 2c cos(2πf/f_s)),  c = e^{−2πa/f_s},

after splitting the filtered Lorentzian into partial fractions over f_c and f_d.

A bead calibrated with the hydrodynamically correct model (`HydroBead`; Berg-Sørensen &
Flyvbjerg 2004, eq D2) has the one-sided PSD `hydro_psd_hz`

    P(f) = (D/π²)·Re g / [(f_c + f·Im g − f²/f_m)² + (f·Re g)²],   g = γ(f)/γ₀,

(`models.hydro.sphere_drag_ratio`; f_m = γ₀/(2πm) with the bead's own mass m, the fluid's added
mass being in Im g), which is the Lorentzian when f_ν, f_m → ∞. Its images are summed for
|n| ≤ M = `HYDRO_IMAGES`, and the farther ones, where f + n f_s ≈ n f_s, as the integral
(2/f_s)∫_{(M+½)f_s}^∞ P(F)H²(F) dF (tested against 40× as many images to 1e-5, and against the
Lorentzian's closed form in its limit).
The fit maximises the Whittle (Gamma) likelihood of the segment-averaged periodogram;
standard errors come from its Fisher information (periodogram ordinates are independent).
"""

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import _lsq, _x64  # noqa: F401
from ..models.hydro import sphere_drag_ratio
from ..models.stochastic import msd_inf_passive

HYDRO_IMAGES = 100


def _image_sum(f_hz, a_hz, fs_hz):
    """Σ_n 1/(a² + (f + n f_s)²) over all integers n, Hz⁻² (stable for a/f_s large or small)."""
    c = jnp.exp(-2.0 * jnp.pi * a_hz / fs_hz)
    return (jnp.pi / (a_hz * fs_hz)) * (1.0 - c**2) / (1.0 + c**2 - 2.0 * c * jnp.cos(2.0 * jnp.pi * f_hz / fs_hz))


def aliased_psd_hz(f_hz, corner_hz, diffusion_um2_per_s, sample_rate_hz, f_diode_hz=jnp.inf, alpha_diode=1.0):
    """One-sided PSD of the sampled, diode-filtered overdamped trap, µm²/Hz, 0 ≤ f ≤ f_s/2.

    Σ_n `lorentzian_psd_hz`(f + n f_s)·H²(f + n f_s) with H² the diode filter (module
    docstring). f_d = ∞ or α = 1 is no filter; f_d must differ from f_c.
    """
    fc, fd = corner_hz, f_diode_hz
    lowpass = (1.0 - alpha_diode**2) / (1.0 - (fc / fd) ** 2)
    images = _image_sum(f_hz, fc, sample_rate_hz)
    filtered = jnp.where(jnp.isinf(fd), 0.0, _image_sum(f_hz, jnp.where(jnp.isinf(fd), 1.0, fd), sample_rate_hz))
    return diffusion_um2_per_s / jnp.pi**2 * (alpha_diode**2 * images + lowpass * (images - filtered))


class HydroBead(NamedTuple):
    """The bead of a hydrodynamically correct spectrum: f_ν = η/(πρ_fluid R²) and f_m = γ₀/(2πm)
    (Hz), and the centre height over the radius ℓ/R (None: bulk)."""

    f_nu_hz: float
    f_m_hz: float
    height_over_radius: float | None = None


def hydro_psd_hz(f_hz, corner_hz, diffusion_um2_per_s, bead: HydroBead):
    """One-sided PSD of a trapped bead with frequency-dependent drag and inertia, µm²/Hz (module docstring)."""
    f = jnp.abs(f_hz)
    g = sphere_drag_ratio(f, bead.f_nu_hz, bead.height_over_radius)
    den = (corner_hz + f * g.imag - f**2 / bead.f_m_hz) ** 2 + (f * g.real) ** 2
    return diffusion_um2_per_s / jnp.pi**2 * g.real / den


def _diode(f_hz, f_diode_hz, alpha_diode):
    """H²(f) = α² + (1 − α²)/(1 + f²/f_d²) (1 for f_d = ∞)."""
    return alpha_diode**2 + (1.0 - alpha_diode**2) / (1.0 + (f_hz / f_diode_hz) ** 2)


def aliased_hydro_psd_hz(f_hz, corner_hz, diffusion_um2_per_s, sample_rate_hz, bead: HydroBead,
                         f_diode_hz=jnp.inf, alpha_diode=1.0):
    """`hydro_psd_hz`·H² summed over its images (module docstring), µm²/Hz, 0 ≤ f ≤ f_s/2."""
    f_hz = jnp.asarray(f_hz)
    n = jnp.arange(-HYDRO_IMAGES, HYDRO_IMAGES + 1, dtype=jnp.float64).reshape((1,) * f_hz.ndim + (-1,))
    f = f_hz[..., None] + n * sample_rate_hz
    near = jnp.sum(hydro_psd_hz(f, corner_hz, diffusion_um2_per_s, bead) * _diode(f, f_diode_hz, alpha_diode), axis=-1)
    # the images beyond: (2/f_s)∫ P·H² dF from (M + ½)f_s, a log-spaced trapezoid over 8 decades
    u = jnp.linspace(0.0, jnp.log(1e8), 400) + jnp.log((HYDRO_IMAGES + 0.5) * sample_rate_hz)
    far = jnp.exp(u) * hydro_psd_hz(jnp.exp(u), corner_hz, diffusion_um2_per_s, bead) * _diode(jnp.exp(u), f_diode_hz, alpha_diode)
    return near + 2.0 / sample_rate_hz * jnp.trapezoid(far, u)


def periodogram(x_um, sample_rate_hz: float, n_segments: int = 8):
    """Segment-averaged one-sided periodogram, rectangular windows, no overlap.

    Returns (f_hz, psd_um2_per_hz, n_segments) at the bins 0 < f < f_s/2 of segments of
    N // n_segments samples; ⟨psd⟩ → the aliased PSD, each value ~ Gamma(n_segments).
    """
    x = np.asarray(x_um, dtype=np.float64)
    length = x.shape[0] // n_segments
    segs = x[: length * n_segments].reshape(n_segments, length)
    spectrum = np.fft.rfft(segs - segs.mean(axis=1, keepdims=True), axis=1)[:, 1 : (length + 1) // 2]
    power = 2.0 / (sample_rate_hz * length) * np.mean(spectrum.real**2 + spectrum.imag**2, axis=0)
    f_hz = np.arange(1, power.size + 1) * sample_rate_hz / length
    return f_hz, power, n_segments


@dataclasses.dataclass(frozen=True)
class PSDFit:
    """Lorentzian fit of one axis. Frequencies Hz, D µm²/s, k pN/µm, MSD∞ µm².

    `k_pN_per_um` = 2π f_c k_BT/D and `msd_inf_um2` = D/(π f_c) (= 2k_BT/k); `*_se` from the
    Fisher information; `converged`: the rule of `jaxcilia._lsq` (docs/science.md §7.6; the
    Newton step with the Fisher information), and f_min/100 < f_c < f_s (numbers NaN otherwise). `f_diode_hz`, `alpha_diode`: the diode filter used
    (fitted when `fit_psd(..., fit_diode=True)`).
    """

    corner_hz: float
    corner_se_hz: float
    diffusion_um2_per_s: float
    diffusion_se_um2_per_s: float
    k_pN_per_um: float
    k_se_pN_per_um: float
    msd_inf_um2: float
    msd_inf_se_um2: float
    converged: bool
    f_min_hz: float
    f_max_hz: float
    f_diode_hz: float
    alpha_diode: float


def _spectrum(f_hz, corner_hz, diffusion, fs_hz, f_diode_hz, alpha_diode, bead: HydroBead | None):
    """The aliased, diode-filtered model: Lorentzian (`bead` None) or hydrodynamically correct."""
    if bead is None:
        return aliased_psd_hz(f_hz, corner_hz, diffusion, fs_hz, f_diode_hz, alpha_diode)
    return aliased_hydro_psd_hz(f_hz, corner_hz, diffusion, fs_hz, bead, f_diode_hz, alpha_diode)


def psd_model_hz(fit: "PSDFit", f_hz, sample_rate_hz: float, bead: HydroBead | None = None):
    """The fitted model of `fit_psd` at f_hz (µm²/Hz, or signal²/Hz): for plots and residuals."""
    return np.asarray(_spectrum(jnp.asarray(f_hz), fit.corner_hz, fit.diffusion_um2_per_s, sample_rate_hz,
                                fit.f_diode_hz, fit.alpha_diode, bead))


def _model(theta, f_hz, fs_hz, f_diode_hz, alpha_diode, bead):
    """θ = (ln f_c, ln D) with a fixed diode, or (ln f_c, ln D, ln f_d, logit α) fitting it."""
    if theta.shape[0] == 4:
        f_diode_hz, alpha_diode = jnp.exp(theta[2]), jax.nn.sigmoid(theta[3])
    return _spectrum(f_hz, jnp.exp(theta[0]), jnp.exp(theta[1]), fs_hz, f_diode_hz, alpha_diode, bead)


@jax.jit
def _whittle_fit(f_hz, power, mask, n_avg, fs_hz, f_diode_hz, alpha_diode, theta0, bead):
    """Minimise Σ n (P/S + ln S) over masked bins; θ, converged, Fisher covariance of θ."""

    def nll(theta, _):
        s = _model(theta, f_hz, fs_hz, f_diode_hz, alpha_diode, bead)
        return n_avg * jnp.sum(mask * (power / s + jnp.log(s)))

    def fisher(theta):
        jac = jax.jacfwd(lambda th: jnp.log(_model(th, f_hz, fs_hz, f_diode_hz, alpha_diode, bead)))(theta)
        return n_avg * (jac * mask[:, None]).T @ jac

    sol = _lsq.minimise(nll, theta0, rtol=1e-10, atol=1e-12, max_steps=500, information=fisher)
    return sol.value, sol.converged, sol.covariance


def _lorentzian_start(f_hz, power, mask, sample_rate_hz):
    """f_c, D from 1/P = π²(f_c² + f²)/D, linear in f², on the fitted bins below f_s/4
    (weights P², as var(1/P) ∝ 1/S²); a crude half-power guess if that fails."""
    sel = (mask > 0) & (f_hz <= sample_rate_hz / 4)
    design = np.stack([np.ones(sel.sum()), f_hz[sel] ** 2], axis=1) * power[sel, None]
    (a, b), *_ = np.linalg.lstsq(design, np.ones(sel.sum()), rcond=None)
    if a > 0 and b > 0:
        return math.sqrt(a / b), math.pi**2 / b
    plateau = np.mean(power[: max(3, power.size // 100)])
    half = np.flatnonzero(power < plateau / 2)
    fc0 = f_hz[half[0]] if half.size else f_hz[-1] / 10
    return fc0, plateau * math.pi**2 * fc0**2


def fit_psd(
    x_um,
    sample_rate_hz: float,
    kbt_pN_um: float,
    *,
    n_segments: int = 8,
    f_min_hz: float | None = None,
    f_max_hz: float | None = None,
    f_diode_hz: float = math.inf,
    alpha_diode: float = 1.0,
    fit_diode: bool = False,
    bead: HydroBead | None = None,
) -> tuple[PSDFit, tuple]:
    """Fit the aliased (and optionally diode-filtered) Lorentzian to one axis, or with `bead` the
    hydrodynamically correct spectrum (module docstring).

    Arguments:
        x_um: positions, µm. sample_rate_hz: Hz. kbt_pN_um: k_BT, pN·µm.
        n_segments: periodogram segments (more: smoother, coarser in f).
        f_min_hz, f_max_hz: fitted band; default from the 2nd bin to 0.9·f_s/2.
        f_diode_hz, alpha_diode: diode low-pass H² = α² + (1 − α²)/(1 + f²/f_d²); fixed
            (∞, 1: none), or the starting point when `fit_diode`.
        fit_diode: fit f_d and α too (needs f_c well below f_d and a long trace).
        bead: a `HydroBead` for the hydrodynamically correct model (None: the Lorentzian).

    Returns:
        (PSDFit, (f_hz, psd_um2_per_hz, mask)) — the periodogram is kept for plots.
    """
    f_hz, power, n_avg = periodogram(x_um, sample_rate_hz, n_segments)
    lo = f_hz[1] if f_min_hz is None else f_min_hz
    hi = 0.45 * sample_rate_hz if f_max_hz is None else f_max_hz
    mask = ((f_hz >= lo) & (f_hz <= hi)).astype(np.float64)
    fc0, d0 = _lorentzian_start(f_hz, power, mask, sample_rate_hz)
    theta0 = [math.log(fc0), math.log(d0)]
    if fit_diode:
        fd0 = f_diode_hz if math.isfinite(f_diode_hz) else 0.25 * sample_rate_hz
        a0 = min(max(alpha_diode, 0.05), 0.95)
        theta0 += [math.log(fd0), math.log(a0 / (1.0 - a0))]
    band = mask > 0  # only the fitted bins are evaluated
    theta, ok, cov = _whittle_fit(
        jnp.asarray(f_hz[band]), jnp.asarray(power[band]), jnp.asarray(mask[band]), float(n_avg), float(sample_rate_hz),
        float(f_diode_hz), float(alpha_diode), jnp.asarray(theta0),
        None if bead is None else HydroBead(*(None if v is None else float(v) for v in bead)),
    )
    theta, cov = np.asarray(theta), np.asarray(cov)
    fc, d = np.exp(theta[:2])
    ok = bool(ok) and bool(lo / 100 < fc < sample_rate_hz)
    if fit_diode:
        f_diode_hz, alpha_diode = float(np.exp(theta[2])), float(1.0 / (1.0 + np.exp(-theta[3])))
    k = 2.0 * math.pi * fc * kbt_pN_um / d
    msd_inf = float(msd_inf_passive(k, kbt_pN_um))
    # k ∝ f_c/D and MSD∞ ∝ D/f_c: both have relative variance var(ln f_c − ln D).
    rel = math.sqrt(max(cov[0, 0] + cov[1, 1] - 2.0 * cov[0, 1], 0.0))
    nan = float("nan")
    vals = (
        (fc, fc * math.sqrt(cov[0, 0]), d, d * math.sqrt(cov[1, 1]), k, k * rel, msd_inf, msd_inf * rel)
        if ok
        else (nan,) * 8
    )
    fit = PSDFit(*map(float, vals), ok, float(lo), float(hi), float(f_diode_hz), float(alpha_diode))
    return fit, (f_hz, power, mask)


def allan_variance(x_um, m_samples):
    """Overlapping Allan variance ½⟨(x̄_{t+m} − x̄_t)²⟩ of m-sample means, µm², per m."""
    x = np.asarray(x_um, dtype=np.float64)
    c = np.concatenate([[0.0], np.cumsum(x - x.mean())])
    out = []
    for m in np.atleast_1d(np.asarray(m_samples, dtype=np.int64)):
        means = (c[m:] - c[:-m]) / m
        out.append(0.5 * np.mean((means[m:] - means[:-m]) ** 2))
    return np.asarray(out).reshape(np.shape(m_samples))


def allan_variance_ou(m_samples, dt_s, k_pN_per_um, gamma_pN_s_per_um, kbt_pN_um):
    """Allan variance of an overdamped trapped object sampled every dt, µm² (exact, discrete).

    With σ² = k_BT/k and c = e^{−k dt/γ}: Var(x̄_m) = (σ²/m²)[m(1+c)/(1−c) − 2c(1−c^m)/(1−c)²],
    Cov(x̄_m, next x̄_m) = (σ²/m²)c(1−c^m)²/(1−c)²; AVAR = Var − Cov. As dt → 0 with
    τ = m·dt fixed it is Czerwinski et al.'s (Opt. Express 17, 13255, 2009)
    (2k_BTγ/(k²τ))[1 + 2(γ/kτ)e^{−kτ/γ} − (γ/2kτ)e^{−2kτ/γ} − 3γ/(2kτ)].
    """
    m = jnp.asarray(m_samples, dtype=jnp.float64)
    var = kbt_pN_um / k_pN_per_um
    c = jnp.exp(-k_pN_per_um * dt_s / gamma_pN_s_per_um)
    cm = c**m
    one = (1.0 - c) ** 2
    return var / m**2 * (m * (1.0 + c) / (1.0 - c) - 2.0 * c * (1.0 - cm) / one - c * (1.0 - cm) ** 2 / one)


@jax.jit
def _allan_fit(m, avar, dt_s, theta0):
    def residuals(theta, _):
        k = 1.0 / jnp.exp(theta[0])
        return jnp.log(allan_variance_ou(m, dt_s, k, k * jnp.exp(theta[1]), 1.0)) - jnp.log(avar)

    sol = _lsq.least_squares(residuals, theta0, rtol=1e-8, atol=1e-10, max_steps=100)
    return sol.value, sol.converged


def fit_allan(x_um, dt_s: float, kbt_pN_um: float, n_points: int = 32):
    """k (pN/µm) and corner frequency k/(2πγ) (Hz) from the Allan variance; NaN if unconverged.

    Fits ln AVAR at log-spaced m from 1 to N/10 samples (parameters ln σ², ln γ/k).
    Returns (k_pN_per_um, corner_hz, m_samples, avar_um2).
    """
    x = np.asarray(x_um, dtype=np.float64)
    m = np.unique(np.round(np.geomspace(1, max(x.shape[0] // 10, 2), n_points)).astype(np.int64))
    avar = allan_variance(x, m)
    var0 = np.var(x)
    theta, ok = _allan_fit(jnp.asarray(m), jnp.asarray(avar), dt_s, jnp.log(jnp.asarray([var0, 10 * dt_s])))
    if not bool(ok):
        return float("nan"), float("nan"), m, avar
    var, tau = np.exp(np.asarray(theta))
    return float(kbt_pN_um / var), float(1.0 / (2.0 * math.pi * tau)), m, avar
