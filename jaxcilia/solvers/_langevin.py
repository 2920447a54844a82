"""The trapped-tip Langevin equation (eqs 2 and 7): exact sampler, diffrax solver, exact MSD.

m ẍ + γ ẋ + k_eff x = √(2k_BTγ) ζ₂(t) + k_cil √MSD_bb ζ₁(t)   (eq 7; eq 2 without ζ₁)

with k_eff = k_T + k_cil and γ = γ₀L from the parameter tree (`models.cilium`); the static
offset k_cil·d of eq 2 only shifts the mean and is dropped. m = 0 is the overdamped form.
Both white forces add, so the total force noise intensity is 2k_BTγ + k_cil²·MSD_bb.
Each axis (x, y) is an independent copy (one trap stiffness in the tree).
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from .. import _x64  # noqa: F401
from ..models import cilium as cm
from ..params import Cilium
from . import _linear


def force_noise_intensity(c: Cilium, basal_body: bool = True):
    """2k_BTγ + k_cil²·MSD_bb, pN²·s: ⟨F(t)F(t')⟩ of the total white force (eq 7)."""
    thermal = 2.0 * c.kbt_pN_um * cm.drag(c)
    if not basal_body:
        return thermal
    return thermal + cm.k_cilium(c) ** 2 * cm.msd_bb_um2_s(c)


def tip_system(c: Cilium, mass_pN_s2_per_um=0.0, basal_body: bool = True) -> _linear.DenseLinearSDE:
    """The tip as a linear SDE: state (x,) when m = 0 (overdamped), (x, v) otherwise.

    Arguments:
        c: the parameter tree.
        mass_pN_s2_per_um: effective tip mass m, pN·s²/µm; a Python 0 selects the
            overdamped form (the state size is a Python decision).
        basal_body: include the active basal-body noise of eq 7.

    Returns:
        A `DenseLinearSDE` (x in µm, v in µm/s); the observable is `tip_observable(m)`.
    """
    k = cm.k_eff(c)
    gamma = cm.drag(c)
    noise = force_noise_intensity(c, basal_body)
    if _is_overdamped(mass_pN_s2_per_um):
        return _linear.DenseLinearSDE(
            drift=jnp.reshape(-k / gamma, (1, 1)),
            noise_covariance=jnp.reshape(noise / gamma**2, (1, 1)),
            scale=jnp.ones(1),
        )
    m = jnp.asarray(mass_pN_s2_per_um, dtype=jnp.float64)
    zero = jnp.zeros(())
    drift = jnp.stack([jnp.stack([zero, jnp.ones(())]), jnp.stack([-k / m, -gamma / m])])
    q = jnp.stack([jnp.stack([zero, zero]), jnp.stack([zero, noise / m**2])])
    # Stationary x and v scale as √(1/k) and √(1/m): rescaling makes Σ̃ ≈ O(1).
    scale = jnp.stack([jnp.ones(()), jnp.sqrt(k / m)])
    return _linear.DenseLinearSDE(drift=drift, noise_covariance=q, scale=scale)


_jit_tip_system = eqx.filter_jit(tip_system)


def tip_observable(mass_pN_s2_per_um=0.0):
    """c with cᵀX = x for the state of `tip_system`."""
    return jnp.ones(1) if _is_overdamped(mass_pN_s2_per_um) else jnp.array([1.0, 0.0])


def _is_overdamped(mass):
    return isinstance(mass, (int, float)) and mass == 0


def tip_msd(c: Cilium, lags_s, mass_pN_s2_per_um=0.0, basal_body: bool = True):
    """Exact per-axis tip MSD(τ) by Lyapunov covariance and matrix exponential, µm².

    An independent route to eq 3 / eq 13 with the plateau of eq 7 (`models.cilium.msd`);
    differentiable in every leaf of `c`.
    """
    system = tip_system(c, mass_pN_s2_per_um, basal_body)
    return _linear.msd(system, lags_s, tip_observable(mass_pN_s2_per_um))


def simulate_tip(
    c: Cilium,
    key,
    n_samples: int,
    sample_rate_hz: float = 1e4,
    n_traces: int = 1,
    mass_pN_s2_per_um=0.0,
    basal_body: bool = True,
    progress=None,
):
    """Trapped-tip trajectories x(t), y(t) sampled at the QPD rate (eqs 2, 7), µm.

    Stepping: the exact Ornstein–Uhlenbeck update over each sample interval
    (`_linear.simulate`), not an SDE discretisation. Eq 7 is linear with additive white
    noise, so this is exact in distribution at any sample rate, and it stays exact for
    the very stiff inertial form (m/γ ~ 10 ns for a real cilium against a 100 µs sample
    interval, where an explicit scheme would need ~10⁵ sub-steps per sample). The
    Brownian increments are drawn block by block and discarded, so tens of seconds at
    10 kHz for many traces need only the output in memory. Paths start stationary.

    Arguments:
        c: the parameter tree (k_eff, γ = γ₀L, k_cil, θ_bb, k_BT are read from it).
        key: JAX PRNG key (same key, same traces).
        n_samples: samples per trace.
        sample_rate_hz: QPD sample rate, Hz (10 kHz in the paper).
        n_traces: number of independent trapped tips.
        mass_pN_s2_per_um: effective mass m, pN·s²/µm; 0 (default) is overdamped.
        basal_body: include the active basal-body noise of eq 7.
        progress: optional callable(samples_done) for progress bars.

    Returns:
        (n_traces, n_samples, 2) tip positions (x, y) relative to the mean, µm; the
        per-axis MSD plateau is `models.cilium.msd_inf(c)` (eq 7) with basal-body
        noise, 2k_BT/k_eff without.
    """
    system = _jit_tip_system(c, mass_pN_s2_per_um, basal_body)
    paths = _linear.simulate(
        system,
        key,
        n_samples,
        1.0 / sample_rate_hz,
        2 * n_traces,
        tip_observable(mass_pN_s2_per_um),
        progress=progress,
    )
    return paths.reshape(n_traces, 2, n_samples).transpose(0, 2, 1)


def solve_tip_sde(c: Cilium, key, ts_s, dt0_s, mass_pN_s2_per_um=0.0, basal_body: bool = True, solver=None):
    """One axis of eq 7 integrated by diffrax, saved at `ts_s` (an independent route).

    A general SDE solve (for the linear tip prefer `simulate_tip`, which is exact):
    `diffrax.VirtualBrownianTree` (space–time Lévy area) regenerates the Brownian path
    on demand, so memory does not grow with the record length; `SaveAt(ts=ts_s)`
    returns the QPD samples. Default solver `diffrax.ShARK` (additive noise, strong
    order 1.5). The start is drawn from the stationary distribution. Step size `dt0_s`
    must resolve the fastest rate (γ/m, or k_eff/γ when overdamped).

    Returns:
        x at `ts_s`, µm (vmap over keys for many traces).
    """
    system = tip_system(c, mass_pN_s2_per_um, basal_body)
    n = system.drift.shape[0]
    noise = _linear.sqrt_psd(system.noise_covariance)
    start_key, path_key = jax.random.split(key)
    x0 = _linear.sqrt_psd(system.stationary_covariance()) @ jax.random.normal(start_key, (n,), jnp.float64)
    ts = jnp.asarray(ts_s, dtype=jnp.float64)
    brownian = diffrax.VirtualBrownianTree(
        ts[0], ts[-1], tol=dt0_s / 4.0, shape=(n,), key=path_key, levy_area=diffrax.SpaceTimeLevyArea
    )
    terms = diffrax.MultiTerm(
        diffrax.ODETerm(lambda t, x, a: a @ x),
        diffrax.ControlTerm(lambda t, x, a: noise, brownian),
    )
    sol = diffrax.diffeqsolve(
        terms,
        diffrax.ShARK() if solver is None else solver,
        ts[0],
        ts[-1],
        dt0_s,
        x0,
        args=system.drift,
        saveat=diffrax.SaveAt(ts=ts),
        max_steps=None,
    )
    return sol.ys @ tip_observable(mass_pN_s2_per_um)
