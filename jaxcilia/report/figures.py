"""Figures of a fit (matplotlib, Agg): per group MSD∞ and EI_eff against length with data and
posterior bands, prior-vs-posterior marginals and a pair plot; the group contrasts; the model
comparison. Curves come from `inference.population.msd_inf` (eq 7) and `EI_eff_classical` (eq 4a)."""

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..inference import population  # noqa: E402
from ..models.cantilever import EI_eff_classical  # noqa: E402

MAX_DRAWS = 400
GRID_POINTS = 60
LEVELS = (0.5, 0.9)


def _draws(fit, name, group=None, n=MAX_DRAWS):
    da = fit.idata.posterior[name]
    if group is not None:
        da = da.sel(group=group)
    x = da.values.reshape(-1)
    idx = np.linspace(0, x.size - 1, min(n, x.size)).astype(int)
    return x[idx]


def _sigma_draws(fit, n):
    mode = fit.settings.msd_error
    if mode == "learn":
        return _draws(fit, "msd_sigma_log", n=n)
    if mode == "se":
        return np.full(n, float(np.median(fit.cohort.msd_inf_se_um2 / fit.cohort.msd_inf_um2)))
    return np.full(n, float(mode))


def curve_draws(fit, group: str, grid_um: np.ndarray, seed: int = 0):
    """Posterior draws of the mean MSD∞(L) and of a new observation at each length on `grid_um`.

    One noise draw per posterior draw is shared along the grid, which leaves each length's
    predictive distribution unchanged and draws smooth bands.
    """
    variant = fit.variant
    k_T = _draws(fit, "k_T_pN_per_um")
    params = {name: _draws(fit, name, group)[:, None] for name in variant.parameters}
    mean = np.asarray(population.msd_inf(variant, fit.base, grid_um[None, :], k_T[:, None], params))
    sigma = _sigma_draws(fit, k_T.size)[:, None]
    noisy = mean * np.exp(sigma * np.random.default_rng(seed).standard_normal((mean.shape[0], 1)))
    return mean, noisy


def _band(ax, x, draws, color, label):
    for level, alpha in zip(LEVELS, (0.35, 0.18)):
        lo, hi = np.quantile(draws, [(1 - level) / 2, (1 + level) / 2], axis=0)
        ax.fill_between(x, lo, hi, color=color, alpha=alpha, lw=0, label=f"{label} {int(level * 100)} %")


def _data(fit, group):
    rows = fit.cohort.group_index == fit.cohort.groups.index(group)
    se = fit.cohort.msd_inf_se_um2[rows] if fit.cohort.msd_inf_se_um2 is not None else None
    return fit.cohort.length_um[rows], fit.cohort.msd_inf_um2[rows], se


def length_figures(fit, group: str):
    """MSD∞ vs L and EI_eff (eq 4a) vs L for one group: data, predictive band, mean-curve band."""
    L, msd, se = _data(fit, group)
    grid = np.linspace(max(0.5, L.min() - 0.5), L.max() + 0.5, GRID_POINTS)
    mean, noisy = curve_draws(fit, group, grid)
    kbt = float(fit.base.kbt_pN_um)
    sigma_L = fit.settings.length_sigma_um
    out = {}
    for key, transform, ylabel in (
        ("msd_vs_length", lambda m, l: m * 1e6, "MSD∞ per axis (nm²)"),
        ("EI_eff_vs_length", lambda m, l: np.asarray(EI_eff_classical(m, l, kbt)), "EI_eff, eq 4a (pN·µm²)"),
    ):
        fig, ax = plt.subplots(figsize=(5.6, 3.8))
        _band(ax, grid, transform(noisy, grid), "tab:blue", "predictive")
        _band(ax, grid, transform(mean, grid), "tab:orange", "mean curve")
        ax.plot(grid, np.median(transform(mean, grid), axis=0), color="tab:orange", lw=1.5, label="posterior median")
        y = transform(msd, L)
        yerr = None if se is None else np.abs(transform(msd - se, L) - transform(msd + se, L)) / 2
        ax.errorbar(L, y, xerr=sigma_L, yerr=yerr, fmt="o", ms=3.5, color="k", elinewidth=0.6, label="data (±σ_L, ±se)")
        ax.set_xlabel("cilium length L (µm)")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{group}: {fit.variant.name}")
        ax.legend(fontsize=7, frameon=False, loc="upper left")
        fig.tight_layout()
        out[f"{group}_{key}"] = fig
    return out


def _log_values(fit, source, name, group):
    da = getattr(fit.idata, source)[name]
    if "group" in da.dims:
        da = da.sel(group=group)
    return np.log10(da.values.reshape(-1))


def _parameters(fit):
    return ["k_T_pN_per_um", *fit.variant.parameters]


def marginal_figure(fit, group: str):
    """Prior vs posterior histograms of log10 of each parameter for one group."""
    names = _parameters(fit)
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 2.8))
    for ax, name in zip(np.atleast_1d(axes), names):
        prior, post = _log_values(fit, "prior", name, group), _log_values(fit, "posterior", name, group)
        bins = np.linspace(min(prior.min(), post.min()), max(prior.max(), post.max()), 60)
        ax.hist(prior, bins=bins, density=True, color="0.6", alpha=0.6, label="prior")
        ax.hist(post, bins=bins, density=True, color="tab:blue", alpha=0.7, label="posterior")
        ax.set_xlabel(f"log10 {name}")
        ax.set_yticks([])
    np.atleast_1d(axes)[0].legend(fontsize=7, frameon=False, loc="upper left")
    fig.suptitle(f"{group}: prior vs posterior", fontsize=10)
    fig.tight_layout()
    return fig


def pair_figure(fit, group: str):
    """Pairwise posterior scatter of log10 parameters for one group."""
    names = _parameters(fit)
    vals = [_log_values(fit, "posterior", n, group) for n in names]
    k = len(names)
    fig, axes = plt.subplots(k, k, figsize=(2.3 * k, 2.3 * k), squeeze=False)
    for i in range(k):
        for j in range(k):
            ax = axes[i, j]
            if i == j:
                ax.hist(vals[i], bins=40, color="tab:blue", alpha=0.7)
                ax.set_yticks([])
            elif i > j:
                ax.plot(vals[j], vals[i], ".", ms=1.5, alpha=0.3, color="tab:blue")
            else:
                ax.axis("off")
            if i == k - 1:
                ax.set_xlabel(f"log10 {names[j]}", fontsize=7)
            if j == 0 and i > 0:
                ax.set_ylabel(f"log10 {names[i]}", fontsize=7)
            ax.tick_params(labelsize=6)
    fig.suptitle(f"{group}: posterior pairs", fontsize=10)
    fig.tight_layout()
    return fig


def contrast_figure(fit):
    """Posterior of each group's parameter over the reference group's (log10 ratio)."""
    post, ref = fit.idata.posterior, fit.reference
    others = [g for g in fit.cohort.groups if g != ref]
    names = fit.variant.parameters
    fig, axes = plt.subplots(1, len(names), figsize=(4.0 * len(names), 2.8), squeeze=False)
    for ax, name in zip(axes[0], names):
        for g in others:
            r = np.log10((post[name].sel(group=g) / post[name].sel(group=ref)).values.reshape(-1))
            ax.hist(r, bins=60, density=True, alpha=0.5, label=g)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlabel(f"log10 {name} ratio vs {ref}")
        ax.set_yticks([])
        ax.legend(fontsize=7, frameon=False, loc="upper left")
    fig.tight_layout()
    return fig


def comparison_figure(fit):
    """ELPD-LOO ± se of the fitted variants."""
    table = fit.comparison
    fig, ax = plt.subplots(figsize=(5.0, 0.5 + 0.5 * len(table)))
    y = np.arange(len(table))[::-1]
    ax.errorbar(table["elpd_loo"], y, xerr=table["se"], fmt="o", color="k")
    ax.set_yticks(y, table.index)
    ax.set_xlabel("ELPD (PSIS-LOO), higher is better")
    fig.tight_layout()
    return fig


def all_figures(fit) -> dict:
    """Every figure of the report, keyed by file stem (see `render_png`)."""
    figs = {}
    for g in fit.cohort.groups:
        figs.update(length_figures(fit, g))
        figs[f"{g}_prior_posterior"] = marginal_figure(fit, g)
        figs[f"{g}_pairs"] = pair_figure(fit, g)
    if len(fit.cohort.groups) > 1:
        figs["contrasts"] = contrast_figure(fit)
    if fit.comparison is not None:
        figs["model_comparison"] = comparison_figure(fit)
    return figs


def render_png(fit, dpi: int = 110) -> dict[str, bytes]:
    """Every figure of `all_figures` as PNG bytes; the figures are closed."""
    out = {}
    for name, fig in all_figures(fit).items():
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
        plt.close(fig)
        out[name] = buf.getvalue()
    return out
