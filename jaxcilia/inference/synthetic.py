"""Synthetic cohorts drawn from the closed-form population model (for tests, calibration, data).

The paper's values (docs/science.md §6) are `PAPER_VALUES`; its raw data are not public, so anything
generated here is synthetic and must be labelled so.
"""

import numpy as np
import pandas as pd

from .. import _defaults
from ..params import Cilium
from . import population
from .variants import AbstractVariant

PAPER_K_T_PN_PER_UM = _defaults.K_T_PN_PER_UM
PAPER_VALUES: dict[str, dict[str, float]] = _defaults.PAPER_GROUP_VALUES
"""Per-group least-squares values of the paper (docs/science.md §6), for the `shell-bb` variant."""


def simulate_cohort(
    rng: np.random.Generator,
    groups: dict[str, dict[str, float]] = PAPER_VALUES,
    *,
    k_T_pN_per_um: float = PAPER_K_T_PN_PER_UM,
    n_per_group: int = 25,
    length_range_um: tuple[float, float] = (2.0, 10.0),
    length_sigma_um: float = 0.3,
    msd_sigma_log: float = 0.1,
    variant: str | AbstractVariant = population.DEFAULT_VARIANT,
    base: Cilium | None = None,
) -> pd.DataFrame:
    """A cohort table (docs/contract.md §3 columns) drawn from the population model.

    True lengths are uniform on `length_range_um`; the measured length adds N(0, σ_L); the
    measured MSD∞ is the model's (eq 7) times exp(N(0, σ)). `msd_inf_se_um2` is σ·MSD∞ (the
    column is left out when σ = 0).
    """
    base = Cilium() if base is None else base
    v = population.get_variant(variant)
    frames = []
    for label, params in groups.items():
        length = rng.uniform(*length_range_um, size=n_per_group)
        msd = np.asarray(v.msd_inf(base, length, k_T_pN_per_um, {k: params[k] for k in v.parameters}))
        observed = msd * np.exp(msd_sigma_log * rng.standard_normal(n_per_group))
        frames.append(
            pd.DataFrame(
                {
                    "cilium_id": [f"{label}_{i:02d}" for i in range(n_per_group)],
                    "treatment": label,
                    "length_um": np.maximum(length + length_sigma_um * rng.standard_normal(n_per_group), 0.5),
                    "msd_inf_um2": observed,
                    "msd_inf_se_um2": msd_sigma_log * observed,
                }
            )
        )
    table = pd.concat(frames, ignore_index=True)
    return table if msd_sigma_log > 0 else table.drop(columns="msd_inf_se_um2")
