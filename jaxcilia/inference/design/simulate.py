"""Cohort tables drawn from a planned study's generative story (SYNTHETIC; docs/contract.md §3)."""

import numpy as np
import pandas as pd

from ...params import Cilium
from .. import population
from .checks import validate
from .error_model import msd_rel_sigma, relaxation_time_s
from .study import Design


def draw_cohort(design: Design, rng: np.random.Generator, base: Cilium | None = None) -> dict:
    """The random draws of one cohort per group, in `simulate`'s order: {group: dict(length_um (n,)
    true lengths µm, sigma (n,) relative MSD∞ errors, eps_msd (n,) and eps_length (n,) standard normal
    noise of log MSD∞ and of the measured length)}."""
    base = Cilium() if base is None else base
    validate(design, base)
    variant = population.get_variant(design.variant)
    out = {}
    for g, n in zip(design.group_names, design.counts()):
        n = int(round(n))
        a, b = design.length_um
        length = rng.uniform(a, b, n) if design.length_distribution == "uniform" else a * np.exp(b * rng.standard_normal(n))
        params = {p: design.groups[g][p] for p in variant.parameters}
        tau = relaxation_time_s(variant, base, length, design.k_T_pN_per_um, params)
        sigma = np.asarray(msd_rel_sigma(tau, design.duration_s, design.msd_sigma_log)) * np.ones(n)
        out[g] = dict(length_um=length, sigma=sigma, eps_msd=rng.standard_normal(n), eps_length=rng.standard_normal(n))
    return out


def simulate(design: Design, rng: np.random.Generator, base: Cilium | None = None) -> pd.DataFrame:
    """A cohort table (docs/contract.md §3) drawn from the design's generative story, SYNTHETIC.

    True lengths from the design's distribution; measured length L + N(0, σ_L) (at least
    0.5 µm); MSD∞ from eq 7 times exp(N(0, σᵢ)) with σᵢ of the error model;
    `msd_inf_se_um2` = σᵢ·MSD∞, what `analyze` would write (fit with `msd_error="se"`).
    The draws themselves are `draw_cohort`'s.
    """
    base = Cilium() if base is None else base
    variant = population.get_variant(design.variant)
    frames = []
    for g, c in draw_cohort(design, rng, base).items():
        params = {p: design.groups[g][p] for p in variant.parameters}
        mean = np.asarray(population.msd_inf(variant, base, c["length_um"], design.k_T_pN_per_um, params))
        observed = mean * np.exp(c["sigma"] * c["eps_msd"])
        frames.append(pd.DataFrame({
            "cilium_id": [f"{g}_{i:03d}" for i in range(len(observed))], "treatment": g,
            "length_um": np.maximum(c["length_um"] + design.length_sigma_um * c["eps_length"], 0.5),
            "msd_inf_um2": observed, "msd_inf_se_um2": c["sigma"] * observed,
        }))
    return pd.concat(frames, ignore_index=True)
