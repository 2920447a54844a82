"""Exact stationary statistics of the linearised implicit-solvent model (two temperatures).

Around its rest state the built cilium is a linear Langevin system: bead coordinates x
(mass mᵢ, friction ζᵢ at the bath's k_BT) and the basal body's translation u and rotation φ
(mass M, inertia I, frictions Γ_t, Γ_r at k_BT_bb), with the Hessian H of the bonded energy
(autodiff; body beads at X + u + exp([φ]×) b_k, exact to the second order that H needs). In phase space z = (q, q̇):

    ż = A z + noise,  A = [[0, 1], [−M⁻¹H, −M⁻¹Z]],  ⟨noise noiseᵀ⟩ = diag(0, 2 Z T M⁻²),

and the stationary covariance Σ solves the Lyapunov equation A Σ + Σ Aᵀ + Q = 0 (no sampling
noise, any temperatures). With one temperature Σ is k_BT·(H⁻¹ ⊕ M⁻¹) (equipartition, used
in the tests); with a hot body it gives the body's kinetic temperature, its configurational
variances and the tip MSD∞ exactly, to compare with runs of `langevin_step`. An overdamped
model (`CGConfig(dynamics="overdamped")`) has no masses: Z q̇ = −H q + noise, and Σ solves
the same equation with A = −Z⁻¹H, Q = 2 T Z⁻¹ (no kinetic temperature).

`modes(model)`: the overdamped normal modes H v = λ Z v of the same linearisation (rates,
Z-orthonormal shapes, tip projections): the exact relaxation spectrum of an overdamped run and
the overdamped limit of an inertial one (docs/science.md §5.5). `fastest_rate` is its largest
rate (power iteration, no dense Hessian), which sets the overdamped step.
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


def _linear_system(model: CGCilium):
    """(mobile bead indices, 3·M, dim, H, per-coordinate inverse mass, friction, temperature)."""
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
    return mobile, n, dim, H, inv_m, zeta, temp


def _tip_rows(model: CGCilium, mobile, dim):
    """(2, dim): the tip centroid's x and y as linear functionals of the coordinates q."""
    rows = np.searchsorted(mobile, np.asarray(model.tip))
    c = np.zeros((2, dim))
    for axis in (0, 1):
        c[axis, 3 * rows + axis] = 1.0 / rows.size
    return c


def linear_statistics(model: CGCilium) -> LinearStatistics:
    """The exact stationary statistics of `model` linearised about its rest state (module docstring)."""
    mobile, n, dim, H, inv_m, zeta, temp = _linear_system(model)
    body = model.system.body
    if model.dynamics == "overdamped":
        # y = Z^½ q: ẏ = −Z^-½HZ^-½ y + noise of covariance 2T
        w = 1.0 / np.sqrt(zeta)
        S = scipy.linalg.solve_continuous_lyapunov(-w[:, None] * H * w[None, :], -np.diag(2.0 * temp))
        S = w[:, None] * S * w[None, :]
    else:
        # mass-weighted coordinates y = M^½ q (better conditioned): ÿ = −M^-½HM^-½ y − (Z/M) ẏ + noise
        w = np.sqrt(inv_m)
        A = np.block([[np.zeros((dim, dim)), np.eye(dim)], [-w[:, None] * H * w[None, :], -np.diag(inv_m * zeta)]])
        Q = np.zeros((2 * dim, 2 * dim))
        Q[dim:, dim:] = np.diag(2.0 * zeta * temp * inv_m)
        S = scipy.linalg.solve_continuous_lyapunov(A, -Q)
        scale = np.concatenate([w, w])
        S = scale[:, None] * S * scale[None, :]
    c = _tip_rows(model, mobile, dim)
    H_inv = np.linalg.inv(H)
    tip_var = np.mean([c[a] @ S[:dim, :dim] @ c[a] for a in (0, 1)])
    tip_bath = np.mean([c[a] @ H_inv @ c[a] for a in (0, 1)])
    nan = float("nan")
    if body is None:
        return LinearStatistics(2.0 * float(tip_var), nan, nan, nan, 2.0 * float(tip_bath), nan, nan)
    kT = nan
    if model.dynamics != "overdamped":
        v = np.diag(S)[dim:]
        kT = (float(body.mass) * v[n:n + 3].sum() + float(body.inertia) * v[n + 3:n + 6].sum()) / 6.0
    d, d0 = np.diag(S), np.diag(H_inv)
    return LinearStatistics(2.0 * float(tip_var), float(kT), float(d[n:n + 2].mean()),
                            float(d[n + 3:n + 5].mean()), 2.0 * float(tip_bath), float(d0[n:n + 2].mean()),
                            float(d0[n + 3:n + 5].mean()))


@dataclasses.dataclass(frozen=True)
class Modes:
    """Overdamped normal modes H v = λ Z v of the linearised model (module docstring).

    Attributes:
        rates_per_s: (k,) relaxation rates λ, ascending, 1/s.
        shapes: (k, dim) shapes v over the coordinates q (3 per mobile bead, in `mobile` order,
            r_c; then, with a body, its translation r_c and rotation vector rad), Z-orthonormal
            (vᵀ Z v = 1 in k_BT·τ/r_c² units).
        mobile: (M,) indices of the mobile beads.
        tip_um: (k, 2) each shape's tip-centroid x and y, µm per unit modal amplitude
            (amplitude a_k of q = Σ a_k v_k in (k_BT·τ)^½ units).
        kbt_pN_um: the bath k_BT; length_um: r_c in µm; time_s: τ in s.
    """

    rates_per_s: np.ndarray
    shapes: np.ndarray
    mobile: np.ndarray
    tip_um: np.ndarray
    kbt_pN_um: float
    length_um: float
    time_s: float

    @property
    def relaxation_times_s(self):
        """1/λ, s."""
        return 1.0 / self.rates_per_s

    def bead_shapes(self):
        """(k, M, 3) the shapes' bead displacements, r_c (the body's six coordinates dropped)."""
        return self.shapes[:, :3 * self.mobile.size].reshape(len(self.rates_per_s), -1, 3)

    def tip_autocorrelation_um2(self, t_s):
        """⟨δx(0) δx(t)⟩ of the tip centroid per axis (x and y averaged) at the bath temperature, µm²:
        Σ_k k_BT (c·v_k)²/λ_k e^{−λ_k t} over the modes kept (all of them give the exact
        overdamped answer; its t = 0 value is k_BT·cᵀH⁻¹c, the static tip variance)."""
        t = np.asarray(t_s, dtype=np.float64)[..., None]
        lam = self.rates_per_s * self.time_s  # 1/τ, k_BT = 1
        weight = np.mean(self.tip_um**2, axis=1) / lam
        return np.sum(weight * np.exp(-self.rates_per_s * t), axis=-1)


def modes(model: CGCilium, n_modes: int | None = None) -> Modes:
    """The `n_modes` slowest (default all) overdamped modes of `model` linearised at rest.

    Dense generalised eigenproblem of the bonded Hessian (autodiff, as `linear_statistics`)
    against the diagonal Langevin drag Z (beads; the body's Γ_t, Γ_r); scipy `eigh`.
    """
    mobile, _, dim, H, _, zeta, _ = _linear_system(model)
    subset = None if n_modes is None else (0, min(int(n_modes), dim) - 1)
    lam, v = scipy.linalg.eigh(H, np.diag(zeta), subset_by_index=subset)
    units = model.units
    tip = (_tip_rows(model, mobile, dim) @ v).T * float(units.length_um)
    return Modes(rates_per_s=lam / float(units.time_s), shapes=v.T, mobile=mobile, tip_um=tip,
                 kbt_pN_um=float(units.energy_pN_um), length_um=float(units.length_um),
                 time_s=float(units.time_s))


@eqx.filter_jit
def _power_iteration(model: CGCilium, mobile: tuple, dim: int, w, iterations: int):
    _, positions = _coordinates(model, mobile)
    zero = jnp.zeros(dim)
    with jax.numpy_dtype_promotion("standard"):
        grad = jax.grad(lambda q: bonded_energy(model, positions(q)))

        def body(_, carry):
            v, _ = carry
            u = w * jax.jvp(grad, (zero,), (w * v,))[1]
            norm = jnp.linalg.norm(u)
            return u / norm, norm

        v = jax.random.normal(jax.random.key(0), (dim,), jnp.float64)
        return jax.lax.fori_loop(0, iterations, body, (v / jnp.linalg.norm(v), jnp.zeros(())))[1]


def fastest_rate(model: CGCilium, iterations: int = 60) -> float:
    """Largest overdamped rate λ_max of Z^-½ H Z^-½ (power iteration on Hessian–vector products), 1/τ."""
    mobile = np.flatnonzero(np.asarray(model.system.inv_mass) > 0)
    body = model.system.body
    zeta = np.repeat(np.asarray(model.friction)[mobile], 3)
    if body is not None:
        zeta = np.concatenate([zeta, np.full(3, float(body.friction)), np.full(3, float(body.rot_friction))])
    w = jnp.asarray(1.0 / np.sqrt(zeta))
    return float(_power_iteration(model, tuple(mobile.tolist()), zeta.size, w, iterations))
