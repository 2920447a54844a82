"""An imposed basal-body displacement in the coarse-grained cilium (`dpd._rigid.DrivenSphere`).

`drive_body(model, var_u_um2, tau_bb_s)` replaces the model's thermostatted basal body by
the same beads moved as a prescribed, unrotated body: its centre at its built position plus
(u_x, u_y, 0), u an Ornstein–Uhlenbeck process with ⟨u²⟩ per axis and correlation time
τ_bb, advanced exactly every step. The doublets are clamped into the body, so the cilium sees
the base excitation of `jaxcilia.solvers.driven_beam_system`. The cell below (cytoplasmic MTs,
cortex, bilayer) is held at rest and its bonded terms are dropped: with the body prescribed
it cannot reach the doublets (no bonded term joins them), its sheets are most of the force
evaluation, and their stiff bonds with their own small drag (docs/science.md §5.5) would set
the overdamped step (λ_max 74× and 256× the doublets' at 4 bonds, L = 2 and 4 µm). An
overdamped model's step is set again from the doublets alone, at the model's λ_max·dt
(`CGConfig.step_safety`); an inertial model keeps its step (its cell beads' masses were raised
so that they do not limit it). Implicit solvent only: an OU path has no velocity, and DPD
water's dissipative forces would see Δx/dt of every step.
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from ..dpd._rigid import DrivenSphere
from ..errors import InputError
from ._builder import DOUBLET, CGCilium
from ._langevin import bonded_energy
from ._linear import fastest_rate


def drive_body(model: CGCilium, var_u_um2: float, tau_bb_s: float) -> CGCilium:
    """`model` with its basal body driven by an OU displacement (module docstring).

    Arguments:
        model: a built cilium with `base="cell"` and `solvent="implicit"`.
        var_u_um2: ⟨u²⟩ per lateral axis, µm² (≥ 0).
        tau_bb_s: correlation time τ_bb, s (> 0).

    Raises:
        InputError: no basal body (`base="fixed"`), DPD water, or a bad variance or time.
    """
    body = model.system.body
    if body is None:
        raise InputError("drive_body: the model has no basal body (build it with base='cell')")
    if model.solvent != "implicit":
        raise InputError(f"drive_body: solvent must be 'implicit', got {model.solvent!r} (module docstring)")
    if not var_u_um2 >= 0.0:
        raise InputError(f"drive_body: var_u_um2 must be >= 0, got {var_u_um2!r}")
    if not tau_bb_s > 0.0:
        raise InputError(f"drive_body: tau_bb_s must be > 0, got {tau_bb_s!r}")
    units = model.units
    driven_model = _doublets_only(model)
    if model.dynamics == "overdamped":
        safety = float(model.dt) * fastest_rate(model)
        driven_model = eqx.tree_at(lambda m: m.dt, driven_model, jnp.asarray(safety / _doublet_rate(driven_model)))
    driven = DrivenSphere(members=body.members, offsets=body.offsets, bead_mass=body.bead_mass, kT=body.kT,
                          friction=body.friction, rot_friction=body.rot_friction,
                          anchor=jnp.mean(model.positions[body.members], axis=0),
                          var_u=jnp.asarray(units.length(units.length(var_u_um2)), jnp.float64),
                          tau_u=jnp.asarray(units.time(tau_bb_s), jnp.float64))
    return eqx.tree_at(lambda m: m.system.body, driven_model, driven)


@eqx.filter_jit
def _hessian(model: CGCilium):
    """Bonded Hessian at the built positions, (N, 3, N, 3), k_BT/r_c²."""
    return jax.hessian(lambda x: bonded_energy(model, x))(model.positions)


def _doublets_only(model: CGCilium) -> CGCilium:
    """`model` with every bead but the mobile doublets' held (inv_mass 0) and the bonded terms
    that touch none of those dropped; the forces on the mobile doublets are unchanged."""
    system = model.system
    species, inv_mass = np.asarray(system.species), np.asarray(system.inv_mass)
    mobile = np.flatnonzero((species == DOUBLET) & (inv_mass > 0))

    def touches(term):
        return any(np.isin(np.asarray(x), mobile).any() for x in jax.tree.leaves(term)
                   if jnp.issubdtype(getattr(x, "dtype", float), jnp.integer))

    keep = [k for k, term in enumerate(system.bonded) if touches(term)]
    held = eqx.tree_at(lambda m: (m.system.inv_mass, m.system.bonded), model,
                       (jnp.asarray(np.where(species == DOUBLET, inv_mass, 0.0)),
                        tuple(system.bonded[k] for k in keep)))
    return dataclasses.replace(held, bending_term=keep.index(model.bending_term),
                               trap_term=keep.index(model.trap_term % len(system.bonded)))


def _doublet_block(model: CGCilium):
    """(mobile doublet beads, their bonded Hessian (3M, 3M), its coupling to a unit x-shift of the
    body's beads (3M,), their friction (3M,)), k_BT/r_c² and k_BT·τ/r_c²."""
    system = model.system
    free = np.flatnonzero((np.asarray(system.species) == DOUBLET) & (np.asarray(system.inv_mass) > 0))
    body = np.asarray(system.body.members)
    hess = np.asarray(_hessian(model)).reshape(model.n * 3, model.n * 3)
    dof = (3 * free[:, None] + np.arange(3)).ravel()
    couple = hess[np.ix_(dof, 3 * body)].sum(axis=1)  # force per unit x-displacement of the whole body
    return free, hess[np.ix_(dof, dof)], couple, np.repeat(np.asarray(model.friction)[free], 3)


def _doublet_rate(model: CGCilium) -> float:
    """Largest overdamped rate of the mobile doublet beads with the body held, λ_max of Γ^-½ H Γ^-½, 1/τ
    (dense: the driven model's step bound, module docstring)."""
    _, h, _, gamma = _doublet_block(model)
    w = 1.0 / np.sqrt(gamma)
    return float(np.linalg.eigvalsh(w[:, None] * h * w[None, :])[-1])


def linear_tip_msd_inf(model: CGCilium, var_u_um2: float, tau_bb_s: float, overdamped: bool = False):
    """Exact per-axis tip MSD∞ of the driven model's doublets linearised at rest, µm² (x axis).

    The mobile doublet beads obey M ẍ = −H x − H_b u e_x − Γẋ + √(2k_BTΓ) ξ (H the bonded
    Hessian at the built positions, H_b its coupling to the body's beads, each moved by u along
    x), u the OU drive; `overdamped=True` drops M (Γẋ = …), the limit the beam of eq 8 takes.
    The Lyapunov equation of (x, ẋ, u) or (x, u) is solved by Bartels–Stewart (scipy). The
    cell's beads do not reach the doublets except through the prescribed body, so they drop out.
    """
    inv_m = np.asarray(model.system.inv_mass)
    free, h, couple, gamma = _doublet_block(model)
    n = gamma.size
    beta = 1.0 / float(model.units.time(tau_bb_s))
    var = float(model.units.length(model.units.length(var_u_um2)))
    if overdamped:
        a = np.zeros((n + 1, n + 1))
        a[:n, :n] = -h / gamma[:, None]
        a[:n, n] = -couple / gamma
        q = np.zeros_like(a)
        q[:n, :n] = np.diag(2.0 / gamma)
        pos = np.arange(n)
    else:
        m = np.repeat(1.0 / inv_m[free], 3)
        a = np.zeros((2 * n + 1, 2 * n + 1))
        a[:n, n:2 * n] = np.eye(n)
        a[n:2 * n, :n] = -h / m[:, None]
        a[n:2 * n, n:2 * n] = -np.diag(gamma / m)
        a[n:2 * n, 2 * n] = -couple / m
        q = np.zeros_like(a)
        q[n:2 * n, n:2 * n] = np.diag(2.0 * gamma / m**2)
        pos = np.arange(n)
    a[-1, -1] = -beta
    q[-1, -1] = 2.0 * var * beta
    sigma = scipy.linalg.solve_continuous_lyapunov(a, -q)
    tip = np.zeros(a.shape[0])
    tip_rows = np.searchsorted(free, np.asarray(model.tip))
    tip[pos[3 * tip_rows]] = 1.0 / tip_rows.size
    return 2.0 * float(tip @ sigma @ tip) * float(model.units.length_um) ** 2
