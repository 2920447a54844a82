"""The design that best identifies named parameters within a time budget (docs/science.md §9)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from ...errors import InputError
from ...params import Cilium
from .checks import validate
from .error_model import minimum_duration_s
from .laplace import inputs
from .study import Design, labels as _labels
from .table import _expected


def recommend(design: Design, budget_s: float, *, overhead_s: float = 300.0, targets: list[tuple[str, str]] | None = None,
              n_grid=(5, 10, 15, 20, 30, 40, 60, 80, 100, 150, 200), k_T_bounds=(0.5, 50.0), length_bounds_um=(1.0, 15.0),
              steps: int = 150, base: Cilium | None = None) -> tuple[Design, pd.DataFrame]:
    """The design that best identifies `targets` within a total time budget (optax Adam + integer grid).

    Every cilium costs `overhead_s` (finding and trapping it) plus its recording; for each
    cilia-per-group count n on `n_grid` the recording time is what the budget leaves,
    T = budget/(groups·n) − overhead (counts whose T falls below the analysis' minimum are
    skipped), and Adam optimises log k_T and the uniform length range within their bounds
    (sigmoid-mapped) to minimise Σ log var of the targets' Laplace posteriors (default: every
    per-group parameter). The best (n, k_T, range) is re-evaluated with `design`.

    Returns (the recommended `Design`, the table of every n tried with its optimum and score).
    """
    import optax

    base = Cilium() if base is None else base
    validate(design, base)
    labels = _labels(design)
    targets = targets or [lab for lab in labels if lab[0] != "all"]
    idx = jnp.array([labels.index(t) for t in targets])
    G = len(design.group_names)
    (k_lo, k_hi), (l_lo, l_hi) = np.log(k_T_bounds), length_bounds_um

    def settings(u):
        k = jnp.exp(k_lo + (k_hi - k_lo) * jax.nn.sigmoid(u[0]))
        lo = l_lo + (l_hi - l_lo) * jax.nn.sigmoid(u[1])
        hi = lo + (l_hi - lo) * jax.nn.sigmoid(u[2])
        return k, lo, hi

    def loss(u, n, T):
        k, lo, hi = settings(u)
        x = inputs(design, base, k_T=k, spread=(lo, hi), duration_s=T, n=jnp.full(G, n))
        S = _expected(x, base, variant_name=design.variant, length_sigma_um=float(design.length_sigma_um), grid=False)["S"]
        return jnp.sum(jnp.log(jnp.diag(S)[idx]))

    opt = optax.adam(0.1)

    @jax.jit
    def optimise(n, T):
        def step(carry, _):
            u, state = carry
            value, grad = jax.value_and_grad(loss)(u, n, T)
            updates, state = opt.update(grad, state)
            return (optax.apply_updates(u, updates), state), value

        u0 = jnp.zeros(3)
        with jax.numpy_dtype_promotion("standard"):  # optax's step count is int32 (a caller may run strict)
            (u, _), _ = jax.lax.scan(step, (u0, opt.init(u0)), None, length=steps)
        return u, loss(u, n, T)

    rows = []
    for n in n_grid:
        T = budget_s / (G * n) - overhead_s
        if T <= 0:
            continue
        with jax.numpy_dtype_promotion("standard"):  # optax's Adam mixes Python floats and int32 counts
            u, score = optimise(float(n), float(T))
        k, lo, hi = (float(v) for v in settings(u))
        trial = dataclasses.replace(design, n_per_group=n, k_T_pN_per_um=k, length_um=(lo, hi), duration_s=T,
                                    length_distribution="uniform")
        if T < minimum_duration_s(trial, base):
            continue
        rows.append(dict(n_per_group=n, duration_s=T, k_T_pN_per_um=k, length_low_um=lo, length_high_um=hi, score=float(score)))
    if not rows:
        raise InputError(f"budget_s: {budget_s:g} s leaves no cilium of any count on the grid a recording after the "
                         f"{overhead_s:g} s overhead")
    table = pd.DataFrame(rows)
    best = table.loc[table.score.idxmin()]
    chosen = dataclasses.replace(design, n_per_group=int(best.n_per_group), k_T_pN_per_um=float(best.k_T_pN_per_um),
                                 length_um=(float(best.length_low_um), float(best.length_high_um)),
                                 duration_s=float(best.duration_s), length_distribution="uniform")
    return chosen, table
