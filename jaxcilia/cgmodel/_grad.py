"""Gradients of a short-run tip statistic through the integration step (fixed noise).

The noise of a run is a deterministic function of its seed (counter-based for the DPD pair
forces, `fold_in(seed, step)` for the Langevin beads and the body), so a run from a fixed state
is a differentiable function of the model's parameters: `jax.grad` goes straight through the
steps, the bonded terms and the rigid body. The statistic is the run-mean squared transverse tip
displacement, (1/n) Σ_t |δr_tip,xy(t)|² (r_c²) — over a long run 2× the per-axis MSD∞ of eq 7;
over a short one a smooth function of the bending stiffness K and the trap stiffness k_T.

Implicit solvent steps with `langevin_step`; DPD water with the engine's `dpd` apply_fn on an
all-pairs neighbour list (tiny systems only: it is N × (N − 1)).
"""

import equinox as eqx
import jax
import jax.numpy as jnp

from ..dpd import dpd
from ._builder import CGCilium
from ._langevin import langevin_step
from ._run import tip_displacement


def _all_pairs(n):
    i = jnp.arange(n)
    k = jnp.arange(n - 1)[None, :]
    j = k + (k >= i[:, None]).astype(k.dtype)
    return j.astype(jnp.int32)


def bending_K(model: CGCilium):
    """The doublets' joint bending stiffness K, k_BT."""
    return model.system.bonded[model.bending_term].K


def trap_k(model: CGCilium):
    """The trap stiffness per tip bead, k_BT/r_c² (k_T/n)."""
    return model.system.bonded[model.trap_term].k


def with_parameters(model: CGCilium, K, k_trap_bead):
    """A copy of `model` with doublet bending K and per-tip-bead trap stiffness replaced."""
    a, t = model.bending_term, model.trap_term
    return eqx.tree_at(lambda m: (m.system.bonded[a].K, m.system.bonded[t].k), model, (K, k_trap_bead))


def tip_statistic(model: CGCilium, state, n_steps: int):
    """(1/n) Σ_t |δr_tip,xy(t)|² over `n_steps` steps from `state`, r_c² (module docstring)."""
    if model.solvent == "implicit":
        def step(s):
            return langevin_step(model, s)
    else:
        idx = _all_pairs(model.n)
        _, apply_fn = dpd(model.system)

        def step(s):
            return apply_fn(s, idx)

    def one(s, _):
        s = step(s)
        d = tip_displacement(model, s.position)
        return s, d[0] ** 2 + d[1] ** 2

    _, values = jax.lax.scan(one, state, None, length=n_steps)
    return jnp.mean(values)


def tip_statistic_grad(model: CGCilium, state, n_steps: int):
    """The statistic and its gradient with respect to (K, trap stiffness per tip bead).

    Returns:
        (value, (d/dK, d/dk_trap_bead)).
    """

    def f(params):
        return tip_statistic(with_parameters(model, *params), state, n_steps)

    return jax.value_and_grad(f)((bending_K(model), trap_k(model)))
