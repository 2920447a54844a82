"""Least squares, the paper's way (docs/science.md §1.4, §6, §8.4): Levenberg–Marquardt on log parameters.

Residuals are log MSD∞_model − log MSD∞_obs (the multiplicative error of the Bayesian model),
with the measured lengths taken as exact. Stages, for the shell variants:

1. `reference`: the reference group alone, free k_T and θ_bb, G/E_z fixed at 4.28e-6;
2. `per-group`: each other group alone, free G/E_z and θ_bb, k_T fixed from stage 1;
3. `joint`: all groups at once, k_T shared, the same parameters free.

Other variants free all their per-group parameters (there is no literature value to fix).
Standard errors come from the Jacobian J at the optimum, cov = s²(JᵀJ)⁻¹ with
s² = RSS/(n − p). A parameter whose direction lies in the near-null space of J (singular
values at most 1e-5 of the largest, `_lsq.null_loading`) is not identifiable: its se is +inf.
A stage is `converged` by the rule of `jaxcilia._lsq` (docs/science.md §7.6), `identifiable`
when every free parameter is.
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from .. import _lsq
from ..params import Cilium
from .cohort import Cohort
from .model import PRIORS
from .variants import AbstractVariant

MAX_CONDITION = 1e10
COLUMNS = (
    "stage", "group", "parameter", "estimate", "se", "se_log", "fixed", "converged", "identifiable", "rss", "n_obs",
)
Slot = tuple[str, str]  # (group or "all", parameter name)
K_T: Slot = ("all", "k_T_pN_per_um")


@dataclasses.dataclass(frozen=True)
class StageResult:
    """One least-squares stage: estimates and log-scale standard errors of its free slots."""

    stage: str
    free: dict[Slot, tuple[float, float]]  # slot → (estimate, se_log)
    fixed: dict[Slot, float]
    converged: bool
    identifiable: bool
    rss: float
    n_obs: int


def _layout(variant: AbstractVariant, groups) -> list[Slot]:
    """Order of the full log-parameter vector: k_T, then each parameter for each group."""
    return [K_T, *[(g, n) for n in variant.parameters for g in groups]]


@functools.cache
def _residual_fn(variant: AbstractVariant, n_groups: int):
    """Residuals on all rows; args = (base, z_fixed, free mask, length, msd, group index, row weight).

    Cached, and the data (with the `Cilium` tree) passed as arguments, so that every fit of the
    same variant and group count reuses one compiled solver."""

    def residuals(z, args):
        base, z_fixed, free, length, msd, group_index, weight = args
        zf = jnp.where(free, z, z_fixed)
        logs = zf[1:].reshape(len(variant.parameters), n_groups)
        per_group = {n: jnp.exp(logs[j])[group_index] for j, n in enumerate(variant.parameters)}
        model = variant.msd_inf(base, length, jnp.exp(zf[0]), per_group)
        return (jnp.log(model) - jnp.log(msd)) * weight

    return residuals


@functools.cache
def _solve(fn, max_steps: int):
    """The jitted Levenberg–Marquardt fit of `fn` (z0, args) → `_lsq.Solution`, cached per residual function."""
    return jax.jit(lambda z0, args: _lsq.least_squares(fn, z0, args, rtol=1e-10, atol=1e-12, max_steps=max_steps))


def fit_stage(stage: str, fn, layout: list[Slot], base: Cilium, cohort: Cohort, groups, free_slots, fixed,
              max_steps: int = 400):
    """Fit `free_slots` on the rows of `groups`, holding `fixed` ({slot: value}) constant.

    `fn` and `layout` come from `_residual_fn` and `_layout`.
    """
    rows = np.isin(np.asarray(cohort.groups)[cohort.group_index], groups).astype(np.float64)
    z_fixed = np.array([np.log(fixed[s]) if s in fixed else PRIORS[s[1]].loc for s in layout])
    free = np.array([s in free_slots for s in layout])
    args = (cohort.physics(base), *(
        jnp.asarray(a)
        for a in (z_fixed, free, cohort.length_um, cohort.msd_inf_um2, cohort.group_index, rows)
    ))
    idx = [layout.index(s) for s in free_slots]
    sol = _solve(fn, max_steps)(jnp.asarray(z_fixed), args)
    z, r = np.asarray(sol.value), np.asarray(sol.residual)
    jac = np.asarray(sol.jacobian)[:, idx]
    n, p = int(rows.sum()), len(idx)
    rss = float(r @ r)
    cov = rss / max(n - p, 1) * _lsq.covariance(jac, rcond=1.0 / MAX_CONDITION)
    loading = _lsq.null_loading(jac, MAX_CONDITION**-0.5)
    se_log = np.where(loading < 0.01, np.sqrt(np.clip(np.diag(cov), 0.0, None)), np.inf)
    return StageResult(
        stage=stage,
        free={slot: (float(np.exp(z[i])), float(se_log[k])) for k, (slot, i) in enumerate(zip(free_slots, idx))},
        fixed=dict(fixed),
        converged=bool(sol.status == _lsq.Status.successful),
        identifiable=bool(np.all(np.isfinite(se_log))),
        rss=rss,
        n_obs=n,
    )


def paper_protocol(variant: AbstractVariant, base: Cilium, cohort: Cohort) -> list[StageResult]:
    """The reference, per-group and joint stages described in the module docstring."""
    ref, others = cohort.reference, cohort.groups[1:]
    ref_fixed = {(ref, n): v for n, v in variant.reference_fixed.items()}
    ref_free = [(ref, n) for n in variant.parameters if n not in variant.reference_fixed]
    fn, layout = _residual_fn(variant, len(cohort.groups)), _layout(variant, cohort.groups)
    first = fit_stage("reference", fn, layout, base, cohort, [ref], [K_T, *ref_free], ref_fixed)
    stages = [first]
    k_T = {K_T: first.free[K_T][0]}
    for g in others:
        stages.append(fit_stage("per-group", fn, layout, base, cohort, [g], [(g, n) for n in variant.parameters], k_T))
    joint_free = [K_T, *ref_free, *[(g, n) for g in others for n in variant.parameters]]
    stages.append(fit_stage("joint", fn, layout, base, cohort, list(cohort.groups), joint_free, ref_fixed))
    return stages


def to_frame(stages: list[StageResult]) -> pd.DataFrame:
    """The `lsq.csv` table: one row per (stage, group, parameter); se = estimate·se_log (delta method)."""
    rows = []
    for s in stages:
        common = dict(stage=s.stage, converged=s.converged, identifiable=s.identifiable, rss=s.rss, n_obs=s.n_obs)
        for (group, name), (value, se_log) in s.free.items():
            rows.append(dict(group=group, parameter=name, estimate=value, se=value * se_log, se_log=se_log, fixed=False, **common))
        for (group, name), value in s.fixed.items():
            rows.append(dict(group=group, parameter=name, estimate=value, se=np.nan, se_log=np.nan, fixed=True, **common))
    return pd.DataFrame(rows, columns=list(COLUMNS))
