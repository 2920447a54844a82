"""Per-trace figures: MSD(τ) with the fitted eq 13/3 curve, and the PSD with its Lorentzian fit;
per-bead calibration spectra with the fit and its residuals."""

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


def bead_figure(bead):
    """A matplotlib Figure of one `calibration.BeadCalibration`: per axis the periodogram (blocked
    into ~100 log-spaced bins for the eye), the fitted model over the fitted band, and below the
    residual ratio data/model − 1 of each bin, with the ±1/√(bins·segments) band of pure noise."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, (ax, res) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, height_ratios=(3, 1.3), layout="constrained")
    for i, (name, color) in enumerate(zip("xy", ("C0", "C1"))):
        f_hz, power, mask, model = bead.spectra[i]
        edges = np.unique(np.geomspace(1, f_hz.size, 101).astype(int)) - 1
        count = np.diff(np.append(edges, f_hz.size))
        sums = lambda v: np.add.reduceat(v, edges)
        f_bin, p_bin, m_bin = sums(f_hz) / count, sums(power) / count, sums(model) / count
        fitted = np.add.reduceat(mask, edges) == count
        ax.loglog(f_bin, p_bin, ".", ms=3, color=color, alpha=0.6, label=f"{name} data")
        ax.loglog(f_hz[mask > 0], model[mask > 0], "-", color=color,
                  label=f"{name}: f_c = {bead.corner_hz[i]:.0f} Hz, k_T = {bead.k_T_pN_per_um[i]:.3g} pN/µm")
        res.semilogx(f_bin[fitted], p_bin[fitted] / m_bin[fitted] - 1.0, ".", ms=3, color=color)
    n_seg = bead.n_segments
    res.semilogx(f_bin, 1.0 / np.sqrt(count * n_seg), ":", color="0.5", lw=0.8)
    res.semilogx(f_bin, -1.0 / np.sqrt(count * n_seg), ":", color="0.5", lw=0.8)
    res.axhline(0.0, color="0.3", lw=0.8)
    title = "hydrodynamically correct" if bead.model == "hydro" else "aliased Lorentzian"
    ax.set(ylabel="PSD (signal²/Hz)", title=f"{bead.path.rsplit('/', 1)[-1]} ({bead.session}): {title} fit")
    res.set(xlabel="f (Hz)", ylabel="data/model − 1", ylim=(-0.5, 0.5))
    ax.legend(fontsize=8)
    return fig


def write_bead_figures(beads, directory) -> list[str]:
    """Save `bead_figure` of each bead as `<directory>/<file stem>.png`; returns the names written."""
    import matplotlib.pyplot as plt

    names = []
    for bead in beads:
        fig = bead_figure(bead)
        stem = re.sub(r"[^\w.-]", "_", bead.path.rsplit("/", 1)[-1].rsplit(".", 1)[0])
        name = f"{stem}.png" if f"{stem}.png" not in names else f"{stem}_{len(names)}.png"
        fig.savefig(f"{directory}/{name}", dpi=110)
        plt.close(fig)
        names.append(name)
    return names
