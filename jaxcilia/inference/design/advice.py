"""Design advice for a fit: which study would identify a weakly or not identified parameter (docs/science.md §9.2).

At the fit's own values (`sequential.fitted_design`: posterior medians, measured length range,
σ_L and MSD∞ error), trap stiffness × cilia per group (`K_T_PN_PER_UM` × `N_PER_GROUP`) are
scanned and, per weak or unidentified parameter, the smallest cohort (then the k_T nearest the
fitted one) whose expected contraction reaches the identified mark is named. A parameter the
fit's prior already pins down (`diagnostics.verdict`: its prior draws' contraction against the
default prior ≥ `diagnostics.IDENTIFIED`, e.g. a calibrated k_T) is "known from the prior": more cilia would
not help, and no design is offered. The scan uses the Laplace approximation (fast enough for a
report); it is optimistic where a likelihood flattens, so the advice is a lower bound on the
cohort needed — check the named design with `jaxcilia design` (grid method).
"""

import dataclasses

import numpy as np
import pandas as pd

from .. import diagnostics
from .sequential import fitted_design
from .table import evaluate_many
from .verdict import KNOWN

K_T_PN_PER_UM = (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)
N_PER_GROUP = (10, 25, 50, 100, 200)


def advice(fit) -> pd.DataFrame:
    """One row per weakly or not identified parameter of `fit`: group, parameter, contraction (now),
    status ("known from the prior", "design", "no design"), k_T_pN_per_um, n_per_group and the
    expected_contraction of the smallest identifying design (NaN where none or not needed)."""
    weak = fit.contraction()
    weak = weak[weak.contraction < diagnostics.IDENTIFIED]
    columns = ["group", "parameter", "contraction", "status", "k_T_pN_per_um", "n_per_group", "expected_contraction"]
    if not len(weak):
        return pd.DataFrame(columns=columns)
    d0 = fitted_design(fit)
    grid = [(k, n) for n in N_PER_GROUP for k in sorted(K_T_PN_PER_UM, key=lambda k: abs(np.log(k / d0.k_T_pN_per_um)))]
    designs = [dataclasses.replace(d0, k_T_pN_per_um=k, n_per_group=float(n)) for k, n in grid]
    tables = [t.set_index(["group", "parameter"]).contraction for t in evaluate_many(designs, fit.base, method="laplace")]
    rows = []
    for r in weak.itertuples():
        row = dict(group=r.group, parameter=r.parameter, contraction=r.contraction, status="no design",
                   k_T_pN_per_um=np.nan, n_per_group=np.nan, expected_contraction=np.nan)
        if not diagnostics.needs_design(r.verdict):  # known from the fit's prior (`diagnostics.verdict`)
            row["status"] = KNOWN
        else:
            hit = next(((k, n, t[(r.group, r.parameter)]) for (k, n), t in zip(grid, tables)
                        if t[(r.group, r.parameter)] >= diagnostics.IDENTIFIED), None)
            if hit is not None:
                row.update(status="design", k_T_pN_per_um=hit[0], n_per_group=hit[1], expected_contraction=hit[2])
        rows.append(row)
    return pd.DataFrame(rows, columns=columns)
