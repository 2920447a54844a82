"""The stochastic beam (eq 8) with its clamp moved by an Ornstein–Uhlenbeck basal body.

The base displacement u(t) (per axis, µm) is a state of the linear SDE instead of white noise:

    du = −u/τ_bb dt + √(2⟨u²⟩/τ_bb) dW_u,
    dz = (−Λz + g u) dt + √(2k_BT) dW      (beam modes, `_beam.beam_modes`, g = Pᵀ(−K_{f,w₀})),

so the augmented drift is A = [[−Λ, g], [0, −1/τ_bb]]: the exact Lyapunov covariance is closed
form in the modes (`DrivenBeamSDE.stationary_covariance`, β = 1/τ_bb):

    Σ_uu = ⟨u²⟩,  Σ_zu,n = g_n⟨u²⟩/(λ_n + β),
    Σ_zz,nm = [2k_BT δ_nm + g_n g_m⟨u²⟩(1/(λ_n + β) + 1/(λ_m + β))]/(λ_n + λ_m).

As in `_beam`, y is the lab (= trap) frame displacement and the drag of the moving base node
is dropped; with u an OU process, β → 0 gives the quasi-static tip variance
k_BT/k_eff + ⟨u²⟩(k_cil/k_eff)², and β → ∞ at fixed MSD_bb = 2⟨u²⟩/β gives `_beam`'s white
basal-body noise. `jaxcilia.models.basal_drive` is the continuum (mesh-free) form of the same
tip variance; `solve_driven_beam` integrates the SDE with diffrax in the nodal coordinates
(an independent route for the tests).
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from .. import _x64  # noqa: F401
from ..params import Cilium
from . import _beam, _linear


class DrivenBeamSDE(_linear.AbstractLinearSDE):
    """Beam modes z (n) and the OU base displacement u, state X = (z, u).

    Fields:
        rates: λ, (n,), 1/s; coupling: g, (n,), modal force per µm of base displacement.
        kbt: k_BT, pN·µm; var_u: ⟨u²⟩, µm²; beta: 1/τ_bb, 1/s.
    """

    rates: jax.Array
    coupling: jax.Array
    kbt: jax.Array
    var_u: jax.Array
    beta: jax.Array

    @property
    def drift(self):
        n = self.rates.shape[0]
        top = jnp.concatenate([-jnp.diag(self.rates), self.coupling[:, None]], axis=1)
        bottom = jnp.concatenate([jnp.zeros((1, n)), -self.beta[None, None]], axis=1)
        return jnp.concatenate([top, bottom], axis=0)

    @property
    def noise_covariance(self):
        n = self.rates.shape[0]
        q = jnp.zeros((n + 1, n + 1)).at[:n, :n].set(2.0 * self.kbt * jnp.eye(n))
        return q.at[n, n].set(2.0 * self.var_u * self.beta)

    def stationary_covariance(self):
        lam, g, v = self.rates, self.coupling, self.var_u
        zu = g * v / (lam + self.beta)
        zz = (2.0 * self.kbt * jnp.eye(lam.shape[0]) + jnp.outer(g, zu) + jnp.outer(zu, g)) / (lam[:, None] + lam[None, :])
        top = jnp.concatenate([zz, zu[:, None]], axis=1)
        return jnp.concatenate([top, jnp.concatenate([zu, v[None]])[None, :]], axis=0)

    def propagator(self, t_s):
        lam, beta = self.rates, self.beta
        decay = jnp.exp(-lam * t_s)
        d = lam - beta
        close = jnp.abs(d * t_s) < 1e-6
        d_safe = jnp.where(close, 1.0, d)
        # ∫₀ᵗ e^{−λ(t−s)} e^{−βs} ds = (e^{−βt} − e^{−λt})/(λ − β), → t e^{−λt} as λ → β
        cross = jnp.where(close, t_s * decay * (1.0 + 0.5 * d * t_s), (jnp.exp(-beta * t_s) - decay) / d_safe)
        n = lam.shape[0]
        top = jnp.concatenate([jnp.diag(decay), (self.coupling * cross)[:, None]], axis=1)
        bottom = jnp.concatenate([jnp.zeros((1, n)), jnp.exp(-beta * t_s)[None, None]], axis=1)
        return jnp.concatenate([top, bottom], axis=0)


def driven_beam_system(c: Cilium, var_u_um2, tau_bb_s, n_nodes: int = 32, clamped: bool | None = None):
    """The beam of `c` (thermal noise, no white basal-body noise) with an OU-driven clamp.

    Arguments:
        c: the parameter tree (EI, γ₀, k_T, k_BT; θ_bb is not used).
        var_u_um2: ⟨u²⟩ of the base displacement per axis, µm².
        tau_bb_s: its correlation time τ_bb, s.
        n_nodes, clamped: as in `_beam.beam_matrices`.

    Returns:
        (`DrivenBeamSDE`, c_tip): y_tip = c_tipᵀX, µm (lab frame).
    """
    return _driven_beam_system(c, jnp.asarray(var_u_um2, jnp.float64), jnp.asarray(tau_bb_s, jnp.float64), n_nodes,
                               _beam.is_clamped(c, clamped))


@eqx.filter_jit
def _driven_beam_system(c, var_u, tau, n_nodes: int, clamped: bool):
    modes = _beam.beam_modes(c, n_nodes, clamped)
    g = modes.shapes.T @ modes.matrices.base_coupling
    system = DrivenBeamSDE(rates=modes.rates, coupling=g, kbt=jnp.asarray(c.kbt_pN_um), var_u=var_u, beta=1.0 / tau)
    return system, jnp.concatenate([modes.shapes[modes.matrices.tip], jnp.zeros(1)])


def driven_tip_variance(c: Cilium, var_u_um2, tau_bb_s, n_nodes: int = 32, clamped: bool | None = None):
    """Stationary tip variance per axis (thermal + driven base), µm²; MSD∞ is twice it."""
    system, tip = driven_beam_system(c, var_u_um2, tau_bb_s, n_nodes, clamped)
    return tip @ system.stationary_covariance() @ tip


def driven_beam_msd(c: Cilium, lags_s, var_u_um2, tau_bb_s, n_nodes: int = 32, clamped: bool | None = None):
    """Exact per-axis tip MSD(τ) with the OU-driven clamp (Lyapunov covariance, exact propagator), µm²."""
    system, tip = driven_beam_system(c, var_u_um2, tau_bb_s, n_nodes, clamped)
    return _linear.msd(system, lags_s, tip)


def solve_driven_beam(c: Cilium, key, ts_s, dt0_s, var_u_um2, tau_bb_s, n_nodes: int = 4, clamped: bool | None = None):
    """Tip displacement of the driven beam at `ts_s` by diffrax (Euler–Maruyama, nodal coordinates).

    D ẏ = −K y − K_{f,w₀}u + √(2k_BT) D^{1/2}ξ and the OU u, integrated from y = 0, u = 0 with
    fixed steps `dt0_s` (must resolve the fastest beam rate; Euler–Maruyama's stationary bias
    is O(λ dt) per mode). Uses the matrices only (not the modes), an independent route.

    Returns:
        y_tip at `ts_s`, µm (vmap over keys for independent paths).
    """
    mats = _beam.beam_matrices(c, n_nodes, clamped)
    n = mats.stiffness.shape[0]
    inv_d = jnp.linalg.inv(mats.drag)
    beta = 1.0 / jnp.asarray(tau_bb_s, jnp.float64)
    drift = jnp.zeros((n + 1, n + 1)).at[:n, :n].set(-inv_d @ mats.stiffness)
    drift = drift.at[:n, n].set(inv_d @ mats.base_coupling).at[n, n].set(-beta)
    noise = jnp.zeros((n + 1, n + 1)).at[:n, :n].set(jnp.linalg.cholesky(2.0 * c.kbt_pN_um * inv_d))
    noise = noise.at[n, n].set(jnp.sqrt(2.0 * var_u_um2 * beta))
    ts = jnp.asarray(ts_s, jnp.float64)
    brownian = diffrax.UnsafeBrownianPath(shape=(n + 1,), key=key)
    terms = diffrax.MultiTerm(diffrax.ODETerm(lambda t, x, a: a @ x), diffrax.ControlTerm(lambda t, x, a: noise, brownian))
    sol = diffrax.diffeqsolve(terms, diffrax.Euler(), ts[0], ts[-1], dt0_s, jnp.zeros(n + 1), args=drift,
                              saveat=diffrax.SaveAt(ts=ts), max_steps=None, adjoint=diffrax.ForwardMode())
    return sol.ys[:, mats.tip]
