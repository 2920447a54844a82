"""The self-contained HTML report of a `Fit` (jinja2 template, figures embedded as PNG)."""

import base64
import dataclasses
import math
import pathlib

import jinja2
import numpy as np

from .._io import atomic_file, refuse_existing
from ..inference import diagnostics, quantities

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


def dominance_lines(fit) -> list[str]:
    """How much of k_eff is the trap, and how much of MSD∞ the basal body, at the posterior median
    (`Fit.shares`)."""
    lines = []
    for s in fit.shares():
        text = (f"{s.group}: the trap is {100 * s.trap_min:.0f}–{100 * s.trap_max:.0f} % of k_eff = k_T + k_cil "
                f"over the measured lengths ({s.length_min_um:.1f}–{s.length_max_um:.1f} µm)")
        if s.active_max is not None:
            text += f"; {fit.variant.active_words} is at most {s.active_max:.1e} of MSD∞"
        lines.append(text + ".")
    return lines


def _probability(p: float, n: int) -> str:
    """A posterior probability from n draws: two decimals, or a bound when every draw agrees."""
    if p >= 1.0:
        return f"> {1 - 1 / n:.3g}"
    if p <= 0.0:
        return f"< {1 / n:.3g}"
    for digits in (2, 3, 4):  # as many as it takes not to print 1.00 or 0.00
        text = f"{p:.{digits}f}"
        if 0 < float(text) < 1:
            return text
    return text


def _range(lo, hi) -> str:
    return f"{_sig2(lo)}–{_sig2(hi)}"


def _sig2(x) -> str:
    return f"{float(x):.2g}"


def stiffness_sentences(fit) -> list[str]:
    """One sentence per treatment: whether and how its cilia's own stiffness (k_cil at L_ref)
    differs from the reference group's, with the posterior probability (`Fit.contrasts`)."""
    n = fit.idata.posterior.sizes["chain"] * fit.idata.posterior.sizes["draw"]
    L = fit.reference_length_um
    lines = []
    for r in (r for r in fit.contrasts().rows() if r.parameter == "cilium_k_pN_per_um"):
        ref = r.reference
        numbers = f"median ratio {_sig2(r.q50)}, 90 % interval {_range(r.q05, r.q95)}"
        where = f"(the cilium's own tip stiffness k_cil at L = {L:.3g} µm, trap removed)"
        if r.direction == "unclear":
            lines.append(f"The data do not tell whether {r.group}-treated cilia are stiffer or softer than {ref}: "
                         f"{numbers}, probability stiffer {_probability(r.p_gt_1, n)} {where}.")
            continue
        softer = r.direction.endswith("lower")
        word = ("probably " if r.direction.startswith("probably") else "") + ("softer" if softer else "stiffer")
        prob = 1.0 - r.p_gt_1 if softer else r.p_gt_1
        lines.append(f"{r.group.capitalize()}-treated cilia are {word} than {ref}: {numbers}, "
                     f"probability {_probability(prob, n)} {where}.")
    return lines


def coverage_lines(fit) -> list[str]:
    """A warning per group whose posterior predictive coverage is outside its binomial band."""
    lines = []
    advice = fit.noise.coverage_advice
    for r in fit.predictive().itertuples():
        if r.coverage_flag:
            why = ("the assumed MSD∞ errors are larger than the data's scatter" if r.coverage_flag == "too high"
                   else "the data scatter more than the assumed MSD∞ errors")
            lines.append(f"Posterior predictive coverage in {r.group} is {r.posterior_coverage:.2f} (n = {r.n}), outside the "
                         f"{r.coverage_band_low:.2f}–{r.coverage_band_high:.2f} expected of a calibrated 90 % interval: "
                         f"{why}, so the intervals in this report are {'too wide' if r.coverage_flag == 'too high' else 'too narrow'}."
                         + advice)
    return lines


def plain_lines(fit) -> list[str]:
    """The report's plain-language summary (after the stiffness sentences)."""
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
    lines += coverage_lines(fit)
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
    own = {*fit.variant.parameters, *quantities.STIFFNESS}  # a group's own rows (not its contrasts)
    sections = []
    for i, g in enumerate(fit.cohort.groups):
        rows = []
        for r in summary.itertuples():
            if (r.group == g and r.parameter in own) or (r.group == "all" and r.parameter == "k_T_pN_per_um"):
                rows.append(dict(r._asdict(), verdict=verdicts.get((r.group, r.parameter), "")))
        keys = [f"{g}_msd_vs_length", f"{g}_EI_eff_vs_length", f"{g}_prior_posterior", f"{g}_pairs"]
        sections.append(dict(name=g, n=int(np.sum(fit.cohort.group_index == i)), rows=rows,
                             figures=[png_base64(pngs[k]) for k in keys if k in pngs]))
    return sections


def _contrast_rows(fit):
    n = fit.idata.posterior.sizes["chain"] * fit.idata.posterior.sizes["draw"]
    order = {name: i for i, name in enumerate([*quantities.STIFFNESS, *fit.variant.parameters])}
    groups = {g: i for i, g in enumerate(fit.cohort.groups)}
    rows = sorted(fit.contrasts().rows(), key=lambda r: (groups[r.group], order[r.parameter]))
    return [dict(dataclasses.asdict(r), p=_probability(r.p_gt_1, n)) for r in rows]


def _stiffness_rows(fit):
    table = fit.cilium_stiffness().table()
    return [dict(group=g, **{r.quantity: r for r in rows.itertuples()}) for g, rows in table.groupby("group", sort=False)]


def _meaning_rows(fit):
    meaning = {**quantities.MEANING, **fit.variant.meaning()}
    return [(name, meaning[name]) for name in [*quantities.STIFFNESS, "k_T_pN_per_um", *fit.variant.parameters]]


def _comparison_rows(fit):
    if fit.comparison is None:
        return None
    conv = {fit.variant.name: fit.converged, **{k: v["converged"] for k, v in fit.others.items()}}
    return [dict(model=name, **row, converged="yes" if conv.get(name) else "NO") for name, row in fit.comparison.to_dict("index").items()]


def _prior_rows(fit):
    names = ["k_T_pN_per_um", *fit.variant.parameters, *filter(None, [fit.noise.scale_site])]
    if fit.settings.session_effect:
        names.append("session_sd_log_k_T")
    rows = []
    for name in names:
        prior = fit.settings.prior(name)
        text, why = prior.text(), prior.why
        if name == fit.noise.scale_site:
            text = fit.noise.prior_text(prior, fit.cohort)
        if name == "k_T_pN_per_um" and fit.settings.calibrated:
            text, why = "lognormal per session, from the calibration", "k_T_se_pN_per_um/k_T_pN_per_um as σ_log (--calibration)"
        rows.append(dict(name=name, text=text, why=why))
    return rows


def _settings_rows(fit):
    rows = [(f"model.{k}", v) for k, v in fit.settings.as_dict().items() if k != "priors"]
    rows.append(("reference_length_um", f"{fit.reference_length_um:.4g}"))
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
        answers=stiffness_sentences(fit),
        reference_length_um=fit.reference_length_um,
        stiffness=_stiffness_rows(fit),
        stiffness_figure=png_base64(pngs["cilium_stiffness_vs_length"]) if "cilium_stiffness_vs_length" in pngs else None,
        hidden_points=int((fit.measured_stiffness().k_q50 <= 0).sum()),
        meanings=_meaning_rows(fit),
        coverage_band_percent=f"{100 * diagnostics.COVERAGE_BAND:g}",
        group_sections=_group_sections(fit, pngs),
        contrasts=_contrast_rows(fit),
        contrast_figure=png_base64(pngs["contrasts"]) if "contrasts" in pngs else None,
        lsq=fit.lsq.to_dict("records"),
        comparison=_comparison_rows(fit),
        comparison_figure=png_base64(pngs["model_comparison"]) if "model_comparison" in pngs else None,
        checks=fit.checks,
        contraction=fit.contraction().to_dict("records"),
        predictive=fit.predictive().to_dict("records"),
        priors=_prior_rows(fit),
        settings=_settings_rows(fit),
        versions=fit.info["versions"],
        created=fit.info["created"],
    )
    return _ENV.get_template("report.html").render(**context)


def write_report(fit, path, force: bool = False, pngs: dict[str, bytes] | None = None) -> pathlib.Path:
    """Render the report of `fit` to `path` atomically; refuses an existing file unless `force`."""
    path = refuse_existing(path, force)
    html = render(fit, pngs)
    with atomic_file(path, "w") as fh:
        fh.write(html)
    return path
