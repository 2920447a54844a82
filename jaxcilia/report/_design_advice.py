"""Design advice for a fit report: what study would identify a weakly or not identified parameter.

At the fit's own values (posterior medians), measured length range, σ_L and MSD∞ error,
`inference.design` scans trap stiffness × cilia per group (`K_T_PN_PER_UM` × `N_PER_GROUP`)
and names, per weak or unidentified parameter, the smallest cohort (then the k_T nearest the
fitted one) whose expected contraction reaches the identified mark. The scan uses the Laplace
approximation (`method="laplace"`, fast enough for a report); it is optimistic where a
likelihood flattens, so the advice is a lower bound on the cohort needed — check the named
design with `jaxcilia design` (grid method).
"""

import dataclasses

import numpy as np
import pandas as pd

from ..inference import design as D
from ..inference import diagnostics

K_T_PN_PER_UM = (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)
N_PER_GROUP = (10, 25, 50, 100, 200)


def _median(fit, name, group=None):
    da = fit.idata.posterior[name]
    return float((da.sel(group=group) if group is not None else da).median())


def fitted_design(fit) -> D.Design:
    """The fit's own study as a `Design` at its posterior medians."""
    variant = fit.variant
    groups = {g: {p: _median(fit, p, g) for p in variant.parameters} for g in fit.cohort.groups}
    counts = {g: float(np.sum(fit.cohort.group_index == i)) for i, g in enumerate(fit.cohort.groups)}
    sigma = fit.typical_msd_sigma_log()
    L = fit.cohort.length_um
    return D.Design(groups=groups, n_per_group=counts, k_T_pN_per_um=_median(fit, "k_T_pN_per_um"),
                    length_um=(float(L.min()), float(L.max())), length_sigma_um=fit.settings.length_sigma_um,
                    msd_sigma_log=sigma, variant=variant.name, reference=fit.reference)


def advice(fit) -> tuple[list[str], list[dict]]:
    """(sentences, table rows) for every weakly or not identified parameter of `fit` (`diagnostics.needs_design`:
    never one its prior already pins down)."""
    weak = fit.contraction()
    weak = weak[weak.verdict.map(diagnostics.needs_design)]
    if not len(weak):
        return [], []
    d0 = fitted_design(fit)
    grid = [(k, n) for n in N_PER_GROUP for k in sorted(K_T_PN_PER_UM, key=lambda k: abs(np.log(k / d0.k_T_pN_per_um)))]
    designs = [dataclasses.replace(d0, k_T_pN_per_um=k, n_per_group=float(n)) for k, n in grid]
    tables = [t.set_index(["group", "parameter"]).contraction for t in D.evaluate_many(designs, fit.base, method="laplace")]
    lines, rows = [], []
    for r in weak.itertuples():
        hit = next(((k, n, t[(r.group, r.parameter)]) for (k, n), t in zip(grid, tables)
                    if t[(r.group, r.parameter)] >= diagnostics.IDENTIFIED), None)
        if hit is None:
            lines.append(f"No design with k_T {min(K_T_PN_PER_UM):g}–{max(K_T_PN_PER_UM):g} pN/µm and "
                         f"{min(N_PER_GROUP)}–{max(N_PER_GROUP)} cilia per group would identify {r.parameter} ({r.group}) "
                         "at the fitted values: MSD∞ alone cannot measure it.")
            rows.append(dict(group=r.group, parameter=r.parameter, contraction=r.contraction, k_T_pN_per_um=np.nan,
                             n_per_group=np.nan, expected_contraction=np.nan))
        else:
            k, n, c = hit
            lines.append(f"To identify {r.parameter} ({r.group}) at the fitted values, trap {n} cilia per group at "
                         f"k_T = {k:g} pN/µm (expected contraction {c:.2f}; lengths, errors as in these data).")
            rows.append(dict(group=r.group, parameter=r.parameter, contraction=r.contraction, k_T_pN_per_um=k,
                             n_per_group=n, expected_contraction=c))
    return lines, rows


def advice_frame(fit) -> pd.DataFrame:
    """The advice table as a DataFrame."""
    return pd.DataFrame(advice(fit)[1])
