"""The stochastic Euler–Bernoulli beam (eq 8): an overdamped, trapped, basally driven cilium.

ζ ∂Y/∂t = −EI ∂⁴Y/∂s⁴ + √(2k_BTζ) ξ(s, t)   on 0 < s < L,

with a harmonic trap k_T at the tip (boundary condition 2 of eq 9 with F_T = −k_T Y(L)),
a free moment at the tip, and at the base Y(0) = u(t), the basal-body displacement of eq 7
(⟨u(t)u(t')⟩ = MSD_bb δ(t − t')), and either a clamp Y′(0) = 0 or a rotary spring with
torque Jθ + αθ² and damper c (eq 10; the overdamped beam ignores I_m and µ: a cilium's
inertial time µ/(ζk²) is nanoseconds). ζ is the drag per length γ₀ of the tree
(resistive-force theory unless set; `with_explicit_drag(c, "oseen-lamb")` gives the
Oseen–Lamb coefficient of eqs 14–15). EI is the shell-model modulus of the tree (eqs 5, 30).

The base displacement u enters as the force −K_{f,w₀}u on the free degrees of freedom; the
drag of the moving base node, D_{f,w₀}u̇, is dropped (O(ωζh⁴/EI) relative to the elastic
coupling at the frequencies that reach the tip). With white u the tip statistics converge
as the mesh is refined but slopes next to the base do not (their variance grows with
1/h), so the nonlinear base (α ≠ 0) is refused together with basal-body noise.

**Discretisation.** Cubic Hermite finite elements (displacement and slope at each node):
stiffness K and the consistent drag matrix D = ζ∫NᵢNⱼ ds. The noise force projected on
the shape functions has covariance 2k_BT·D, so equilibrium is exact at any mesh:
Σ = k_BT·K⁻¹, and Hermite elements reproduce the static tip compliance L³/(3EI) (+ L²/J)
exactly, so the tip variance k_BT/(k_cil + k_T) holds for any number of nodes.

**Stepping.** The rates span EI/(ζh⁴) down to EI·C₁⁴/(ζL⁴): far too stiff for an explicit
scheme at the QPD interval. The linear beam is solved in its modes (K v = λ D v): each
mode is an exact Ornstein–Uhlenbeck update over the sample interval (`_linear`), stable
and exact for every mode whatever Δ. The nonlinear base torque αθ² is added by
exponential Euler (ETD1: the linear part stays exact, the αθ² force is held over the
interval), which is stable while 2α|θ| ≪ J, the regime where a quadratic correction
to a linear spring is meaningful.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _x64  # noqa: F401
from ..models import cilium as cm
from ..params import Cilium
from . import _linear


def _element_matrices(h):
    """Hermite cubic element (w₀, θ₀, w₁, θ₁): bending stiffness /EI and drag /ζ."""
    k = jnp.array(
        [[12.0, 6 * h, -12.0, 6 * h], [6 * h, 4 * h**2, -6 * h, 2 * h**2], [-12.0, -6 * h, 12.0, -6 * h], [6 * h, 2 * h**2, -6 * h, 4 * h**2]]
    ) / h**3
    d = jnp.array(
        [[156.0, 22 * h, 54.0, -13 * h], [22 * h, 4 * h**2, 13 * h, -3 * h**2], [54.0, 13 * h, 156.0, -22 * h], [-13 * h, -3 * h**2, -22 * h, 4 * h**2]]
    ) * h / 420.0
    return k, d


def _assemble(element, n_nodes: int):
    """Global 2n × 2n matrix from identical elements on a uniform mesh."""
    n_el = n_nodes - 1
    idx = 2 * np.arange(n_el)[:, None] + np.arange(4)[None, :]
    rows = np.repeat(idx, 4, axis=1).reshape(-1)
    cols = np.tile(idx, (1, 4)).reshape(-1)
    values = jnp.tile(element.reshape(-1), n_el)
    return jnp.zeros((2 * n_nodes, 2 * n_nodes)).at[rows, cols].add(values)


def is_clamped(c: Cilium, clamped: bool | None = None) -> bool:
    """Whether the base is a clamp: `clamped` if given, else J = ∞ (needs a concrete J)."""
    if clamped is not None:
        return clamped
    j = c.basal_body.J_pN_um_per_rad
    if isinstance(j, jax.core.Tracer):
        raise ValueError("beam: J_pN_um_per_rad is traced; pass clamped=True/False explicitly")
    return not math.isfinite(float(j))


class BeamMatrices(eqx.Module):
    """The discretised beam on its free degrees of freedom (µm and rad).

    Fields:
        stiffness: K (pN/µm, pN, pN·µm blocks), trap and rotary spring included.
        drag: D, consistent drag matrix ζ∫NᵢNⱼ ds plus the base damper c.
        base_coupling: force on the free DOFs per unit base displacement u, −K_{f,w₀}, pN/µm.
        tip: index of the tip displacement; base_slope: index of θ₀ (−1 when clamped).
    """

    stiffness: jax.Array
    drag: jax.Array
    base_coupling: jax.Array
    tip: int = eqx.field(static=True)
    base_slope: int = eqx.field(static=True)


def beam_matrices(c: Cilium, n_nodes: int, clamped: bool | None = None) -> BeamMatrices:
    """K, D and the basal coupling of eq 8 on `n_nodes` nodes (base node included, ≥ 2)."""
    if n_nodes < 2:
        raise ValueError(f"beam: n_nodes must be >= 2, got {n_nodes}")
    clamp = is_clamped(c, clamped)
    length = c.geometry.length_um
    h = length / (n_nodes - 1)
    k_el, d_el = _element_matrices(h)
    k = cm.EI_pN_um2(c) * _assemble(k_el, n_nodes)
    d = cm.drag_per_length(c) * _assemble(d_el, n_nodes)
    tip = 2 * (n_nodes - 1)
    k = k.at[tip, tip].add(c.trap.k_T_pN_per_um)
    if not clamp:
        k = k.at[1, 1].add(c.basal_body.J_pN_um_per_rad)
        d = d.at[1, 1].add(c.basal_body.damping_pN_um_s_per_rad)
    free = np.arange(2 if clamp else 1, 2 * n_nodes)
    return BeamMatrices(
        stiffness=k[np.ix_(free, free)],
        drag=d[np.ix_(free, free)],
        base_coupling=-k[free, 0],
        tip=int(tip - free[0]),
        base_slope=-1 if clamp else 0,
    )


class BeamModes(eqx.Module):
    """Modes of K v = λ D v, normalised so PᵀDP = I and PᵀKP = diag(λ); y = P z.

    Fields:
        rates: λ, 1/s, ascending (λ₁ → EI·C₁⁴/(ζL⁴) without trap, clamped).
        shapes: P, (n, n): column i is mode i; y = P z (z in √(pN·µm·s)-scaled units).
        matrices: the `BeamMatrices`.
    """

    rates: jax.Array
    shapes: jax.Array
    matrices: BeamMatrices


def beam_modes(c: Cilium, n_nodes: int, clamped: bool | None = None) -> BeamModes:
    """Generalised eigenproblem by Cholesky D = LLᵀ and `eigh` of L⁻¹KL⁻ᵀ (differentiable)."""
    mats = beam_matrices(c, n_nodes, clamped)
    chol = jnp.linalg.cholesky(mats.drag)
    left = jax.scipy.linalg.solve_triangular(chol, mats.stiffness, lower=True)
    sym = jax.scipy.linalg.solve_triangular(chol, left.T, lower=True)
    rates, w = jnp.linalg.eigh(0.5 * (sym + sym.T))
    shapes = jax.scipy.linalg.solve_triangular(chol.T, w, lower=False)
    return BeamModes(rates=rates, shapes=shapes, matrices=mats)


def beam_system(c: Cilium, n_nodes: int = 32, clamped: bool | None = None, basal_body: bool = True):
    """The linear beam in modal coordinates and its tip observable.

    Noise covariance in the modes: R = 2k_BT·I (thermal, fluctuation–dissipation) plus
    MSD_bb·g gᵀ with g = Pᵀ·(−K_{f,w₀}) (the basal-body displacement of eq 7).

    Returns:
        (`ModalLinearSDE`, c_tip, `BeamModes`): y_tip = c_tipᵀ z, µm.
    """
    return _beam_system(c, n_nodes, is_clamped(c, clamped), basal_body)


@eqx.filter_jit
def _beam_system(c: Cilium, n_nodes: int, clamped: bool, basal_body: bool):
    modes = beam_modes(c, n_nodes, clamped)
    p = modes.shapes
    n = p.shape[0]
    noise = 2.0 * c.kbt_pN_um * jnp.eye(n)
    if basal_body:
        g = p.T @ modes.matrices.base_coupling
        noise = noise + cm.msd_bb_um2_s(c) * jnp.outer(g, g)
    return _linear.ModalLinearSDE(rates=modes.rates, noise_covariance=noise), p[modes.matrices.tip], modes


def beam_msd(c: Cilium, lags_s, n_nodes: int = 32, clamped: bool | None = None, basal_body: bool = True):
    """Exact per-axis tip MSD(τ) of the linear beam (Lyapunov covariance, modal exponentials), µm²."""
    system, tip, _ = beam_system(c, n_nodes, clamped, basal_body)
    return _linear.msd(system, lags_s, tip)


def tip_variance(c: Cilium, n_nodes: int = 32, clamped: bool | None = None, basal_body: bool = True):
    """Stationary tip variance of the discretised beam, µm² (half the per-axis MSD∞)."""
    system, tip, _ = beam_system(c, n_nodes, clamped, basal_body)
    return tip @ system.stationary_covariance() @ tip


class _BaseTorque(eqx.Module):
    """ETD1 increment of the nonlinear base torque −αθ₀² held over one interval."""

    alpha: jax.Array
    slope: jax.Array
    gain: jax.Array

    def __call__(self, z):
        theta = z @ self.slope
        return -self.alpha * theta[..., None] ** 2 * self.gain[None, :]


def simulate_beam(
    c: Cilium,
    key,
    n_samples: int,
    sample_rate_hz: float = 1e4,
    n_traces: int = 1,
    n_nodes: int = 32,
    clamped: bool | None = None,
    basal_body: bool = True,
    progress=None,
):
    """Tip trajectories of the stochastic beam in two independent planes (x, y), µm.

    Exact modal Ornstein–Uhlenbeck steps at the sample interval; with a rotary base and
    α ≠ 0, the αθ² torque by exponential Euler (module docstring). Starts from the
    stationary distribution of the linear beam.

    Arguments:
        c: the parameter tree (EI from the shell model, γ₀, k_T, J, α, c, θ_bb, k_BT).
        key: JAX PRNG key.
        n_samples: samples per trace; sample_rate_hz: Hz.
        n_traces: independent cilia.
        n_nodes: finite-element nodes including the base.
        clamped: force a clamp (True) or the rotary spring (False); default from J.
        basal_body: include the basal-body displacement noise.
        progress: optional callable(samples_done).

    Returns:
        (n_traces, n_samples, 2) tip positions, µm.
    """
    system, tip, modes = beam_system(c, n_nodes, clamped, basal_body)
    dt = 1.0 / sample_rate_hz
    forcing = None
    alpha = c.basal_body.alpha_pN_um_per_rad2
    if modes.matrices.base_slope >= 0 and (isinstance(alpha, jax.core.Tracer) or float(alpha) != 0.0):
        if basal_body:
            raise ValueError("beam: a nonlinear base (alpha_pN_um_per_rad2 != 0) needs basal_body=False (module docstring)")
        slope = modes.shapes[modes.matrices.base_slope]
        gain = -jnp.expm1(-modes.rates * dt) / modes.rates * slope
        forcing = _BaseTorque(alpha=alpha, slope=slope, gain=gain)
    paths = _linear.simulate(system, key, n_samples, dt, 2 * n_traces, tip, progress=progress, forcing=forcing)
    return paths.reshape(n_traces, 2, n_samples).transpose(0, 2, 1)
