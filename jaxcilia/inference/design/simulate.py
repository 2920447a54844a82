"""Cohort tables drawn from a planned study's generative story (SYNTHETIC; docs/contract.md §3)."""

import numpy as np
import pandas as pd

from ...params import Cilium
from .. import population
from .checks import validate
from .error_model import msd_rel_sigma, relaxation_time_s
from .study import Design


def simulate(design: Design, rng: np.random.Generator, base: Cilium | None = None) -> pd.DataFrame:
    """A cohort table (docs/contract.md §3) drawn from the design's generative story, SYNTHETIC.

    True lengths from the design's distribution; measured length L + N(0, σ_L) (at least
    0.5 µm); MSD∞ from eq 7 times exp(N(0, σᵢ)) with σᵢ of the error model;
    `msd_inf_se_um2` = σᵢ·MSD∞, what `analyze` would write (fit with `msd_error="se"`).
    """
    base = Cilium() if base is None else base
    validate(design, base)
    variant = population.get_variant(design.variant)
    frames = []
    for g, n in zip(design.group_names, design.counts()):
        n = int(round(n))
        a, b = design.length_um
        length = rng.uniform(a, b, n) if design.length_distribution == "uniform" else a * np.exp(b * rng.standard_normal(n))
        params = {p: design.groups[g][p] for p in variant.parameters}
        mean = np.asarray(population.msd_inf(variant, base, length, design.k_T_pN_per_um, params))
        tau = relaxation_time_s(variant, base, length, design.k_T_pN_per_um, params)
        sigma = np.asarray(msd_rel_sigma(tau, design.duration_s, design.msd_sigma_log)) * np.ones(n)
        observed = mean * np.exp(sigma * rng.standard_normal(n))
        frames.append(pd.DataFrame({
            "cilium_id": [f"{g}_{i:03d}" for i in range(n)], "treatment": g,
            "length_um": np.maximum(length + design.length_sigma_um * rng.standard_normal(n), 0.5),
            "msd_inf_um2": observed, "msd_inf_se_um2": sigma * observed,
        }))
    return pd.concat(frames, ignore_index=True)


