"""The MSD∞ error of one cilium against its recording time (docs/science.md §9).

σᵢ² = σ_extra² + (a·√(τᵢ/T))², T the recording duration, τᵢ = γ₀Lᵢ/k_eff(Lᵢ) the tip's
relaxation time (eq 7's drag γ = γ₀L; γ₀ from `Cilium`), a = `MSD_REL_SE_PREFACTOR`, fitted by
`benchmarks/design.py --calibrate` to the scatter of `analysis.fit_axis` estimates on exact OU
traces (`tests/test_design.py` checks it on fresh traces); σ_extra (default 0.1, the fits'
default) is every error beyond the recording's statistics (drift, calibration, biology). A
recording shorter than the analysis' fit window needs (`analysis.fit.fit_window`: 2·20 blocks
of the largest lag, 10 τ or 8 samples) is refused.
"""

import jax.numpy as jnp
import numpy as np

from ...analysis.fit import MIN_BLOCKS
from ...models import hydro
from ...params import Cilium
from .. import population
from .study import Design, length_nodes

MSD_REL_SE_PREFACTOR = 1.61
"""a in σ_rec = a·√(τ/T): fitted to the scatter of fit_axis on 200 OU axes at each of T/τ = 1e3,
3e3, 1e4, 3e4 and τ = 4, 16 samples (benchmarks/design.py --calibrate: a = 1.605 ± 1.4 %; a free
power law gives the exponent −0.485; the sample variance's theory is √2)."""
FIT_WINDOW_TAU = 10.0
"""The analysis fits lags up to 10 τ (`analysis.fit.FitOptions.window_tau`)."""


def _drag_per_length(base: Cilium, length_um):
    g = base.drag_per_length_pN_s_per_um2
    if g is not None:
        return g
    return hydro.rft_drag_per_length(base.fluid.viscosity_pN_s_per_um2, length_um, base.geometry.radius_um)


def relaxation_time_s(variant: population.Variant, base: Cilium, length_um, k_T_pN_per_um, params):
    """τ = γ₀L/k_eff, s: the tip's relaxation time (eq 7's drag γ = γ₀L, k_eff = k_T + k_cil)."""
    k_eff = k_T_pN_per_um + variant.k_cilium(base, length_um, params)
    return _drag_per_length(base, length_um) * length_um / k_eff


def msd_rel_sigma(tau_s, duration_s, extra_sigma_log):
    """Relative MSD∞ error σ = √(σ_extra² + a²·τ/T) (module docstring)."""
    rec = 0.0 if duration_s is None else MSD_REL_SE_PREFACTOR**2 * tau_s / duration_s
    return jnp.sqrt(extra_sigma_log**2 + rec)


def minimum_duration_s(design: Design, base: Cilium | None = None) -> float:
    """The shortest recording the analysis can fit for every cilium of the design, s."""
    base = Cilium() if base is None else base
    variant = population.get_variant(design.variant)
    lengths, _ = length_nodes(design)
    lengths = np.concatenate([lengths, np.asarray(design.length_um if design.length_distribution == "uniform" else [])])
    dt = 1.0 / design.sample_rate_hz
    worst = 0.0
    for g in design.group_names:
        params = {p: design.groups[g][p] for p in variant.parameters}
        tau = np.asarray(relaxation_time_s(variant, base, lengths, design.k_T_pN_per_um, params))
        lag_max = np.maximum(np.ceil(FIT_WINDOW_TAU * tau / dt), 8)
        worst = max(worst, float(np.max(2 * MIN_BLOCKS * lag_max * dt)))
    return worst
