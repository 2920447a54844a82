"""The self-contained HTML report of a `Fit` (jinja2 template, figures embedded as PNG)."""

import base64
import dataclasses
import math
import pathlib

import jinja2
import numpy as np

from .._io import atomic_file, refuse_existing
from ..inference import model as M
from ..inference import population

_ENV = jinja2.Environment(
    loader=jinja2.PackageLoader("jaxcilia.report", "templates"), autoescape=jinja2.select_autoescape(["html"])
)


def _sig(x) -> str:
    if isinstance(x, (bool, np.bool_)) or x is None:
        return str(x)
    x = float(x)
    if math.isnan(x):
        return "—"
    if math.isinf(x):
        return "inf" if x > 0 else "−inf"
    return f"{x:.3g}"


_ENV.filters["sig"] = _sig


def png_base64(png: bytes) -> str:
    """PNG bytes as a base64 string (for a data: URL)."""
    return base64.b64encode(png).decode("ascii")


def _median(fit, name, group=None):
    da = fit.idata.posterior[name]
    return float((da.sel(group=group) if group is not None else da).median())


def dominance_lines(fit) -> list[str]:
    """How much of k_eff is the trap, and how much of MSD∞ the basal body, at the posterior median."""
    variant, base = fit.variant, fit.base
    k_T = _median(fit, "k_T_pN_per_um")
    lines = []
    for i, g in enumerate(fit.cohort.groups):
        L = fit.cohort.length_um[fit.cohort.group_index == i]
        params = {n: _median(fit, n, g) for n in variant.parameters}
        k_cil = np.asarray(variant.k_cilium(base, L, params))
        trap_share = k_T / (k_T + k_cil)
        text = (f"{g}: the trap is {100 * trap_share.min():.0f}–{100 * trap_share.max():.0f} % of k_eff = k_T + k_cil "
                f"over the measured lengths ({L.min():.1f}–{L.max():.1f} µm)")
        if variant.active:
            total = np.asarray(population.msd_inf(variant, base, L, k_T, params))
            passive = np.asarray(population.msd_inf(variant, base, L, k_T, {**params, "theta_bb_um4_per_pN": 0.0}))
            text += f"; the active basal-body term of eq 7 is at most {(total - passive).max() / total.max():.1e} of MSD∞"
        lines.append(text + ".")
    return lines


def plain_lines(fit) -> list[str]:
    """The report's plain-language summary."""
    lines = []
    if fit.converged:
        lines.append("The sampler converged: the numbers below can be read as posteriors.")
    else:
        failed = ", ".join(c.name for c in fit.checks if not c.passed)
        lines.append(f"The sampler did NOT converge ({failed}): rerun with more warmup/samples before using any number.")
    table = fit.contraction()
    for verdict in ("not identified: the posterior is the prior", "weakly identified"):
        hit = table[table["verdict"] == verdict]
        if len(hit):
            items = ", ".join(f"{r.parameter} ({r.group})" for r in hit.itertuples())
            lines.append(f"{verdict.split(':')[0].capitalize()} by these data: {items}. "
                         + ("Their intervals mostly restate the prior; do not read treatment effects into them."
                            if verdict.startswith("not") else "The prior still holds part of their posterior (contraction < 0.9): "
                               "their medians are pulled towards the prior's, so read the intervals as "
                               "prior-dependent bounds."))
    lines += dominance_lines(fit)
    lines.append("When k_T dominates k_eff, MSD∞ ≈ 2k_BT/k_T mostly measures the trap, and the cilium's own parameters "
                 "are constrained only through the small length dependence of MSD∞ (docs/science.md §6).")
    if fit.comparison is not None:
        best = fit.comparison.index[0]
        second = fit.comparison.iloc[1] if len(fit.comparison) > 1 else None
        if second is not None and second["elpd_diff"] < 2 * max(second["dse"], 1e-12):
            lines.append(f"Model comparison (PSIS-LOO) ranks {best} first, but the next model ({fit.comparison.index[1]}) "
                         "is within two standard errors: the data do not distinguish them.")
        else:
            lines.append(f"Model comparison (PSIS-LOO) prefers {best}.")
    return lines


def _group_sections(fit, pngs):
    summary = fit.summary()
    verdicts = {(r.group, r.parameter): r.verdict for r in fit.contraction().itertuples()}
    sections = []
    for i, g in enumerate(fit.cohort.groups):
        rows = []
        for r in summary.itertuples():
            if (r.group == g and ":" not in r.parameter) or (r.group == "all" and r.parameter == "k_T_pN_per_um"):
                rows.append(dict(r._asdict(), verdict=verdicts.get((r.group, r.parameter), "")))
        keys = [f"{g}_msd_vs_length", f"{g}_EI_eff_vs_length", f"{g}_prior_posterior", f"{g}_pairs"]
        sections.append(dict(name=g, n=int(np.sum(fit.cohort.group_index == i)), rows=rows,
                             figures=[png_base64(pngs[k]) for k in keys if k in pngs]))
    return sections


def _contrast_rows(fit):
    summary = fit.summary()
    p = {(r.group, r.parameter): r.p_ratio_gt_1 for r in fit.contrasts().itertuples()}
    return [
        dict(r._asdict(), p=p[(r.group, r.parameter.split(":", 1)[1])])
        for r in summary.itertuples() if r.parameter.startswith("ratio_vs_")
    ]


def _comparison_rows(fit):
    if fit.comparison is None:
        return None
    conv = {fit.variant.name: fit.converged, **{k: v["converged"] for k, v in fit.others.items()}}
    return [dict(model=name, **row, converged="yes" if conv.get(name) else "NO") for name, row in fit.comparison.to_dict("index").items()]


def _settings_rows(fit):
    rows = [(f"model.{k}", v) for k, v in dataclasses.asdict(fit.settings).items()]
    rows += [(f"sampler.{k}", v) for k, v in dataclasses.asdict(fit.sampler).items()]
    shell = fit.base.shell
    rows += [
        ("shell.E_z_pN_per_um2", _sig(shell.E_z_pN_per_um2)), ("shell.mu_z", _sig(shell.mu_z)),
        ("shell.Ephi_over_Ez", _sig(shell.Ephi_over_Ez)), ("shell.n_shells", shell.n_shells),
        ("shell.wall_thickness_um", _sig(shell.wall_thickness_um)), ("shell.radius_um", _sig(shell.radius_um)),
        ("basal_body.J_pN_um_per_rad", _sig(fit.base.basal_body.J_pN_um_per_rad)),
        ("fluid.temperature_K", _sig(fit.base.fluid.temperature_K)), ("k_BT_pN_um", _sig(fit.base.kbt_pN_um)),
    ]
    return rows


def render(fit, pngs: dict[str, bytes] | None = None) -> str:
    """The report as an HTML string; `pngs` from `figures.render_png` (made here when None)."""
    from . import figures

    from ._design_advice import advice

    pngs = figures.render_png(fit) if pngs is None else pngs
    design_lines, design_rows = advice(fit)
    context = dict(
        design_lines=design_lines,
        design_rows=design_rows,
        converged=fit.converged,
        variant=fit.variant,
        groups=fit.cohort.groups,
        reference=fit.reference,
        n_cilia=len(fit.cohort.length_um),
        plain=plain_lines(fit),
        group_sections=_group_sections(fit, pngs),
        contrasts=_contrast_rows(fit),
        contrast_figure=png_base64(pngs["contrasts"]) if "contrasts" in pngs else None,
        lsq=fit.lsq.to_dict("records"),
        comparison=_comparison_rows(fit),
        comparison_figure=png_base64(pngs["model_comparison"]) if "model_comparison" in pngs else None,
        checks=fit.checks,
        contraction=fit.contraction().to_dict("records"),
        predictive=fit.predictive().to_dict("records"),
        priors=[dict(name=k, **dataclasses.asdict(v)) for k, v in
                {**M.PRIORS, "msd_sigma_log": M.MSD_SIGMA_PRIOR}.items()],
        settings=_settings_rows(fit),
        versions=fit.info["versions"],
        created=fit.info["created"],
    )
    return _ENV.get_template("report.html").render(**context)


def is_own_report(path) -> bool:
    """Whether `path` is a report jaxcilia rendered (its title starts "jaxcilia report")."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    return b"<title>jaxcilia report" in head


def write_report(fit, path, force: bool = False, pngs: dict[str, bytes] | None = None) -> pathlib.Path:
    """Render the report of `fit` to `path` atomically; refuses an existing file unless `force`."""
    path = refuse_existing(path, force)
    html = render(fit, pngs)
    with atomic_file(path, "w") as fh:
        fh.write(html)
    return path
