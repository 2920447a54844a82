"""Per-trace figures: MSD(τ) with the fitted eq 13/3 curve, and the PSD with its Lorentzian fit."""

import re

import numpy as np

from .cohort import AXES, TraceAnalysis
from .fit import model_msd
from .psd import aliased_psd_hz


def trace_figure(result: TraceAnalysis, model: str = "overdamped"):
    """A matplotlib Figure: left MSD per axis with fit and MSD∞ band, right PSD with fit."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, (ax_msd, ax_psd) = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
    for name, color in zip(AXES, ("C0", "C1")):
        fit = result.fits[name]
        if fit.lags_s.size:
            ax_msd.loglog(fit.lags_s, fit.msd_um2, "o", ms=3, color=color, label=f"{name} data")
        if fit.status == "ok":
            t = np.geomspace(fit.lags_s[0], fit.lags_s[-1], 200)
            ax_msd.loglog(t, np.asarray(model_msd(fit.theta, t, model)), "-", color=color, label=f"{name} fit")
            ax_msd.axhspan(fit.msd_inf_um2 - fit.msd_inf_se_um2, fit.msd_inf_um2 + fit.msd_inf_se_um2, color=color, alpha=0.2)
        if name in result.psd:
            psd, (f_hz, power, mask) = result.psd[name]
            ax_psd.loglog(f_hz, power, ".", ms=1, color=color, alpha=0.4)
            if psd.converged:
                sel = mask > 0
                curve = aliased_psd_hz(
                    f_hz[sel], psd.corner_hz, psd.diffusion_um2_per_s, result.trace.sample_rate_hz,
                    psd.f_diode_hz, psd.alpha_diode,
                )
                ax_psd.loglog(f_hz[sel], np.asarray(curve), "-", color=color, label=f"{name}: f_c = {psd.corner_hz:.0f} Hz")
    ax_msd.set(xlabel="lag τ (s)", ylabel="MSD per axis (µm²)", title=f"{result.trace.cilium_id}: MSD")
    ax_psd.set(xlabel="f (Hz)", ylabel="PSD (µm²/Hz)", title="PSD (aliased Lorentzian fit)")
    ax_msd.legend(fontsize=8)
    ax_psd.legend(fontsize=8)
    return fig


def write_trace_figures(results, directory, model: str = "overdamped"):
    """Save `trace_figure` of each result as `<directory>/<cilium_id>.png` (unsafe characters → _)."""
    import matplotlib.pyplot as plt

    for result in results:
        fig = trace_figure(result, model)
        name = re.sub(r"[^\w.-]", "_", result.trace.cilium_id)
        fig.savefig(f"{directory}/{name}.png", dpi=110)
        plt.close(fig)
