"""Exact stationary statistics of the linearised implicit-solvent model (two temperatures).

Around its rest state the built cilium is a linear Langevin system: bead coordinates x
(mass mᵢ, friction ζᵢ at the bath's k_BT) and the basal body's translation u and rotation φ
(mass M, inertia I, frictions Γ_t, Γ_r at k_BT_bb), with the Hessian H of the bonded energy
(autodiff; body beads at X + u + exp([φ]×) b_k, exact to the second order that H needs). In phase space z = (q, q̇):

    ż = A z + noise,  A = [[0, 1], [−M⁻¹H, −M⁻¹Z]],  ⟨noise noiseᵀ⟩ = diag(0, 2 Z T M⁻²),

and the stationary covariance Σ solves the Lyapunov equation A Σ + Σ Aᵀ + Q = 0 (no sampling
noise, any temperatures). With one temperature Σ is k_BT·(H⁻¹ ⊕ M⁻¹) (equipartition, used
in the tests); with a hot body it gives the body's kinetic temperature, its configurational
variances and the tip MSD∞ exactly, to compare with runs of `langevin_step`.
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from ._builder import CGCilium
from ._langevin import bonded_energy


@dataclasses.dataclass(frozen=True)
class LinearStatistics:
    """Exact stationary statistics (DPD units: r_c, rad, bath k_BT = 1).

    Attributes:
        tip_msd_inf: per-axis tip MSD∞ 2⟨δx²⟩ of the tip centroid (x and y averaged), r_c².
        body_kT: body kinetic temperature (M⟨V²⟩ + I⟨ω²⟩)/6, bath units (nan without a body).
        body_position_var, body_rotation_var: ⟨u_x²⟩ (r_c²) and ⟨φ_x²⟩ (rad²) averaged over x and y.
        tip_msd_inf_bath, body_position_var_bath, body_rotation_var_bath: the same with the body
            at the bath's temperature, k_BT·H⁻¹ (equipartition).
    """

    tip_msd_inf: float
    body_kT: float
    body_position_var: float
    body_rotation_var: float
    tip_msd_inf_bath: float
    body_position_var_bath: float
    body_rotation_var_bath: float


def _cross_matrix(phi):
    z = jnp.zeros((), phi.dtype)
    return jnp.array([[z, -phi[2], phi[1]], [phi[2], z, -phi[0]], [-phi[1], phi[0], z]])


def _coordinates(model: CGCilium, mobile):
    mobile = np.asarray(mobile)
    body = model.system.body
    R0 = model.positions
    n = 3 * mobile.size

    def positions(q):
        R = R0.at[mobile].set(R0[mobile] + q[:n].reshape(-1, 3))
        if body is None:
            return R
        members = body.members
        centre = jnp.mean(R0[members], axis=0)
        k = _cross_matrix(q[n + 3:n + 6])
        arms = (R0[members] - centre[None, :]) @ (jnp.eye(3) + k + 0.5 * k @ k).T  # exp([φ]×) to 2nd order
        return R.at[members].set((centre + q[n:n + 3])[None, :] + arms)

    return n, positions


@eqx.filter_jit
def _hessian(model: CGCilium, mobile: tuple, dim: int):
    _, positions = _coordinates(model, mobile)
    with jax.numpy_dtype_promotion("standard"):
        return jax.hessian(lambda q: bonded_energy(model, positions(q)))(jnp.zeros(dim))


def linear_statistics(model: CGCilium) -> LinearStatistics:
    """The exact stationary statistics of `model` linearised about its rest state (module docstring)."""
    mobile = np.flatnonzero(np.asarray(model.system.inv_mass) > 0)
    n = 3 * mobile.size
    body = model.system.body
    dim = n + (6 if body is not None else 0)
    H = np.asarray(_hessian(model, tuple(mobile.tolist()), dim))
    inv_m = np.repeat(np.asarray(model.system.inv_mass)[mobile], 3)
    zeta = np.repeat(np.asarray(model.friction)[mobile], 3)
    temp = np.ones(n)
    if body is not None:
        inv_m = np.concatenate([inv_m, np.full(3, 1.0 / float(body.mass)), np.full(3, 1.0 / float(body.inertia))])
        zeta = np.concatenate([zeta, np.full(3, float(body.friction)), np.full(3, float(body.rot_friction))])
        temp = np.concatenate([temp, np.full(6, float(body.kT))])
    # mass-weighted coordinates y = M^½ q (better conditioned): ÿ = −M^-½HM^-½ y − (Z/M) ẏ + noise
    w = np.sqrt(inv_m)
    A = np.block([[np.zeros((dim, dim)), np.eye(dim)], [-w[:, None] * H * w[None, :], -np.diag(inv_m * zeta)]])
    Q = np.zeros((2 * dim, 2 * dim))
    Q[dim:, dim:] = np.diag(2.0 * zeta * temp * inv_m)
    S = scipy.linalg.solve_continuous_lyapunov(A, -Q)
    scale = np.concatenate([w, w])
    S = scale[:, None] * S * scale[None, :]
    rows = np.searchsorted(mobile, np.asarray(model.tip))
    H_inv = np.linalg.inv(H)
    tip_var, tip_bath = [], []
    for axis in (0, 1):
        c = np.zeros(dim)
        c[3 * rows + axis] = 1.0 / rows.size
        tip_var.append(c @ S[:dim, :dim] @ c)
        tip_bath.append(c @ H_inv @ c)
    nan = float("nan")
    if body is None:
        return LinearStatistics(2.0 * float(np.mean(tip_var)), nan, nan, nan, 2.0 * float(np.mean(tip_bath)), nan, nan)
    v = np.diag(S)[dim:]
    kT = (float(body.mass) * v[n:n + 3].sum() + float(body.inertia) * v[n + 3:n + 6].sum()) / 6.0
    d, d0 = np.diag(S), np.diag(H_inv)
    return LinearStatistics(2.0 * float(np.mean(tip_var)), float(kT), float(d[n:n + 2].mean()),
                            float(d[n + 3:n + 5].mean()), 2.0 * float(np.mean(tip_bath)), float(d0[n:n + 2].mean()),
                            float(d0[n + 3:n + 5].mean()))
