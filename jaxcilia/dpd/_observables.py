"""Observables of a DPD state (summed in float64) and of a run's series, with block errors.

Per state: temperature, the pressure tensor P = (K + W)/V (K = Σ m v ⊗ v, W the full virial
tensor `DPDState.stress`), momentum, `thermo` (the log's columns). Per run (NumPy, from the log or
from frames): `block_average`, `green_kubo_viscosity`, `cosine_shear_viscosity`,
`radial_distribution(_se)`, `self_diffusion(_se)`. Every error is the standard error of the mean
from contiguous block means (Flyvbjerg & Petersen 1989): blocks must be longer than the
series' correlation time, which the user's choice of n_blocks is a claim about.
"""

import math

import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

from ._integrator import DPDState, DPDSystem
from ._rigid import body_kinetic_temperature


_TENSOR_COMPONENTS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def _masses(system: DPDSystem):
    """Masses of the mobile particles, 0 for fixed ones and body beads."""
    inv_m = system.inv_mass
    return jnp.where(inv_m > 0, 1.0 / jnp.where(inv_m > 0, inv_m, 1.0), 0.0)


def _twice_kinetic(system: DPDSystem, state: DPDState):
    m = _masses(system)
    v2 = jnp.sum(state.velocity.astype(jnp.float64) ** 2, axis=1)
    return jnp.sum(m * v2)


def kinetic_temperature(system: DPDSystem, state: DPDState):
    """k_BT_kin = Σ m v² / dof over the mobile particles (dof from `DPDSystem.dof`)."""
    return _twice_kinetic(system, state) / system.dof


def kinetic_tensor(system: DPDSystem, state: DPDState):
    """K = Σ m v ⊗ v (3, 3) of the mobile particles, plus M V ⊗ V of the rigid body (its centre)."""
    m = _masses(system)
    v = state.velocity.astype(jnp.float64)
    k = (m[:, None] * v).T @ v
    if system.body is not None:
        vb = state.body.velocity.astype(jnp.float64)
        k = k + system.body.mass * jnp.outer(vb, vb)
    return k


def pressure_tensor(system: DPDSystem, state: DPDState):
    """P = (Σ m v ⊗ v + W)/V (3, 3), W = `state.stress` the full virial tensor Σ r ⊗ F.

    W holds the pair (C + D + R), bonded, tether, wall and rigid-body terms (`DPDState`); the
    external body force is not in it (`DPDSystem.external`).
    """
    return (kinetic_tensor(system, state) + state.stress.astype(jnp.float64)) / system.volume


def pressure(system: DPDSystem, state: DPDState):
    """Virial pressure P = tr P/3 = (Σ m v² + tr W)/(3V), every virial included (`pressure_tensor`)."""
    return jnp.trace(pressure_tensor(system, state)) / 3.0


def momentum(system: DPDSystem, state: DPDState):
    """Total momentum (3,) of the mobile particles plus the rigid body."""
    m = _masses(system)
    p = jnp.sum(m[:, None] * state.velocity.astype(jnp.float64), axis=0)
    if system.body is not None:
        p = p + system.body.mass * state.body.velocity.astype(jnp.float64)
    return p


def thermo(system: DPDSystem, state: DPDState):
    """Per-step observables: dict of float64 scalars (the thermodynamic log's columns).

    temperature, pressure, energy, the pressure tensor's six components pxx, pyy, pzz, pxy,
    pxz, pyz (logged every step, they are the series `green_kubo_viscosity` reads), and
    body_temperature when there is a body.
    """
    p = pressure_tensor(system, state)
    out = {
        "temperature": kinetic_temperature(system, state),
        "pressure": jnp.trace(p) / 3.0,
        "energy": state.energy.astype(jnp.float64),
    }
    out.update({f"p{'xyz'[a]}{'xyz'[b]}": p[a, b] for a, b in _TENSOR_COMPONENTS})
    if system.body is not None:
        out["body_temperature"] = body_kinetic_temperature(system.body, state.body).astype(jnp.float64)
    return out


def block_average(x, n_blocks=10):
    """(mean, standard error) along axis 0 of a correlated series (T, ...) from n_blocks block means.

    The mean is over the T // n_blocks · n_blocks leading samples; the error is
    std(block means)/√n_blocks, valid when a block is much longer than the correlation time.
    """
    x = np.asarray(x, dtype=np.float64)
    size = x.shape[0] // n_blocks
    if n_blocks < 2 or size < 1:
        raise ValueError(f"block_average: need n_blocks ≥ 2 and ≥ 1 sample per block, "
                         f"got {x.shape[0]} samples in {n_blocks} blocks")
    b = x[: size * n_blocks].reshape(n_blocks, size, *x.shape[1:]).mean(axis=1)
    return b.mean(axis=0), b.std(axis=0, ddof=1) / math.sqrt(n_blocks)


def _blocks(x, n_blocks, min_len, what):
    size = x.shape[0] // n_blocks
    if n_blocks < 2 or size < min_len:
        raise ValueError(f"{what}: {x.shape[0]} samples make {n_blocks} blocks of {size}, "
                         f"each needs ≥ {min_len}")
    return [x[k * size:(k + 1) * size] for k in range(n_blocks)]


def autocorrelation(x, max_lag):
    """c(k) = ⟨δx(t) δx(t + k)⟩ for k = 0..max_lag of a series (T, C), averaged over t and C.

    δx is x minus its mean; the sum over the T − k origins is done by FFT.
    """
    x = np.asarray(x, dtype=np.float64)
    x = (x - x.mean(axis=0)).reshape(x.shape[0], -1)
    n = x.shape[0]
    f = np.fft.rfft(x, n=2 * n, axis=0)
    c = np.fft.irfft(f * np.conj(f), axis=0)[: max_lag + 1].mean(axis=1)
    return c / (n - np.arange(max_lag + 1))


def _green_kubo(p, dt, volume, kT, n_cut):
    c = autocorrelation(p, n_cut)
    running = dt * (np.cumsum(c) - 0.5 * c[0] - 0.5 * c)
    return volume / kT * running


def green_kubo_viscosity(p_offdiag, dt, volume, kT, t_cut, n_blocks=10):
    """Shear viscosity η = V/(k_BT) ∫₀^t_cut ⟨P_ab(0) P_ab(t)⟩ dt from the pressure-tensor log.

    Arguments:
        p_offdiag: (T,) or (T, C) per-step series of off-diagonal components (pxy, pxz, pyz
            from `thermo`, logged every step); their autocorrelations are averaged.
        dt: time between samples.
        volume, kT: V and k_BT of the run.
        t_cut: upper limit of the integral (the trapezoid rule on the sample grid, c(0) with
            weight ½: in DPD the random force makes c(t) a spike at 0 plus a smooth decay,
            and the spike's half-weight is its one-sided integral). Take it where the running
            integral has reached its plateau, a few decay times of c(t).
        n_blocks: the error is std/√n_blocks of η from each contiguous block's own
            autocorrelation (each block much longer than t_cut).

    Returns:
        (η, se, t, η(t)): η of the whole series, its block standard error, and the running
        integral η(t) on lags t = 0, dt, ..., t_cut (to judge the plateau).
    """
    p = np.asarray(p_offdiag, dtype=np.float64)
    p = p.reshape(p.shape[0], -1)
    n_cut = int(round(t_cut / dt))
    running = _green_kubo(p, dt, volume, kT, n_cut)
    per_block = [_green_kubo(b, dt, volume, kT, n_cut)[-1]
                 for b in _blocks(p, n_blocks, 10 * n_cut, "green_kubo_viscosity")]
    se = np.std(per_block, ddof=1) / math.sqrt(n_blocks)
    return running[-1], se, dt * np.arange(n_cut + 1), running


def cosine_shear_viscosity(positions, velocities, box, amplitude, n_blocks=10):
    """η of a periodic-shear run driven by `CosineForce(A, L)` (Hess 2002, J Chem Phys 116:209).

    The steady profile v_x(z) = v₀ cos(2πz/L) balances the drive, η (2π/L)² v₀ = n A, so
    η = n A L²/(4π² v₀), n = N/L³. v₀ = 2⟨v_x cos(2πz/L)⟩ over the particles of each frame.

    Arguments:
        positions, velocities: (F, N, 3) frames of the steady state (after the profile's
            build-up, a few ρL²/(4π²η)).
        box: L; amplitude: A, force per particle.
        n_blocks: blocks for the standard error of v₀ (η's follows to first order).

    Returns:
        (η, se, v₀, se of v₀).
    """
    x = np.asarray(positions, dtype=np.float64)
    v = np.asarray(velocities, dtype=np.float64)
    v0_frames = 2.0 * np.mean(v[..., 0] * np.cos(2.0 * np.pi * x[..., 2] / box), axis=1)
    v0, v0_se = block_average(v0_frames, n_blocks)
    eta = (x.shape[1] / box**3) * amplitude * box**2 / (4.0 * np.pi**2 * v0)
    return eta, eta * v0_se / abs(v0), v0, v0_se


def _edges(box, r_max, n_bins, edges):
    if edges is None:
        edges = np.linspace(0.0, r_max, n_bins + 1)
    edges = np.asarray(edges, dtype=np.float64)
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0) or edges[0] < 0:
        raise ValueError("radial_distribution: bin edges must be increasing and ≥ 0")
    if edges[-1] > box / 2:
        raise ValueError(f"radial_distribution: r_max {edges[-1]} exceeds half the box {box / 2}")
    return edges


def _rdf_frames(positions, box, edges):
    """g(r) of each frame (F, bins) for bin edges, and the bin centres."""
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim == 2:
        positions = positions[None]
    n = positions.shape[1]
    shell = 4.0 / 3.0 * np.pi * (edges[1:] ** 3 - edges[:-1] ** 3)
    g = []
    for frame in positions:
        tree = cKDTree(np.mod(frame, box), boxsize=box)
        d = tree.sparse_distance_matrix(tree, edges[-1], output_type="ndarray")["v"]
        g.append(np.histogram(d[d > 0], bins=edges)[0] / (n * (n / box**3) * shell))
    return 0.5 * (edges[1:] + edges[:-1]), np.array(g)


def radial_distribution(positions, box, r_max=None, n_bins=None, *, edges=None):
    """g(r) of one or more frames (F, N, 3) in a cubic periodic box; returns (r_mid, g).

    Bins are n_bins equal bins on [0, r_max], or the user's `edges` (any increasing array,
    r_max ≤ L/2). Pairs come from a periodic k-d tree; the ideal-gas shell count uses the
    number density.
    """
    r, g = _rdf_frames(positions, box, _edges(box, r_max, n_bins, edges))
    return r, g.mean(axis=0)


def radial_distribution_se(frames, box, r_max=None, n_bins=None, *, edges=None, n_blocks=10):
    """g(r) of frames (F, N, 3) with its block standard error per bin: (r_mid, g, se)."""
    r, g = _rdf_frames(frames, box, _edges(box, r_max, n_bins, edges))
    mean, se = block_average(g, n_blocks)
    return r, mean, se
def unwrap(frames, box):
    """Unwrap periodic frames (F, N, 3) by the minimum image of each frame-to-frame step.

    Valid while no particle moves more than box/2 between frames.
    """
    frames = np.asarray(frames, dtype=np.float64)
    steps = np.diff(frames, axis=0)
    steps -= box * np.round(steps / box)
    return np.concatenate([frames[:1], frames[:1] + np.cumsum(steps, axis=0)], axis=0)


def mean_square_displacement(frames, box, max_lag):
    """MSD(k) for lags k = 0..max_lag frames, averaged over particles and time origins."""
    x = unwrap(frames, box)
    return np.array([0.0] + [np.mean(np.sum((x[k:] - x[:-k]) ** 2, axis=-1))
                             for k in range(1, max_lag + 1)])


def self_diffusion(frames, box, frame_dt, lag_range):
    """D from the slope of MSD(t) = 6Dt + c over frame lags `lag_range = (k0, k1)`."""
    k0, k1 = lag_range
    msd = mean_square_displacement(frames, box, k1)
    t = np.arange(k0, k1 + 1) * frame_dt
    return np.polyfit(t, msd[k0:k1 + 1], 1)[0] / 6.0


def self_diffusion_se(frames, box, frame_dt, lag_range, n_blocks=4):
    """(D, se): D of all frames by `self_diffusion` over the fit window `lag_range = (k0, k1)`
    (frame lags: k0 past the ballistic regime, k1 well below the run), and the standard error
    from D of each of n_blocks contiguous blocks of frames (each longer than 2·k1 frames)."""
    frames = np.asarray(frames, dtype=np.float64)
    d = [self_diffusion(b, box, frame_dt, lag_range)
         for b in _blocks(frames, n_blocks, 2 * lag_range[1], "self_diffusion_se")]
    return (self_diffusion(frames, box, frame_dt, lag_range),
            np.std(d, ddof=1) / math.sqrt(n_blocks))
