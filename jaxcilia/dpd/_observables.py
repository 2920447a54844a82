"""Thermodynamic observables of a DPD state, summed in float64."""

import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

from ._integrator import DPDState, DPDSystem
from ._rigid import body_kinetic_temperature


def _twice_kinetic(system: DPDSystem, state: DPDState):
    inv_m = system.inv_mass
    m = jnp.where(inv_m > 0, 1.0 / jnp.where(inv_m > 0, inv_m, 1.0), 0.0)
    v2 = jnp.sum(state.velocity.astype(jnp.float64) ** 2, axis=1)
    return jnp.sum(m * v2)


def kinetic_temperature(system: DPDSystem, state: DPDState):
    """k_BT_kin = Σ m v² / dof over the mobile particles (dof from `DPDSystem.dof`)."""
    return _twice_kinetic(system, state) / system.dof


def pressure(system: DPDSystem, state: DPDState):
    """Virial pressure P = (Σ m v² + Σ_pairs r_ij·F_ij)/(3V) with the full (C + D + R) pair virial.

    Bonded and body forces are not in the virial: this is the pressure of the fluid.
    """
    return (_twice_kinetic(system, state) + state.virial.astype(jnp.float64)) / (3.0 * system.volume)


def momentum(system: DPDSystem, state: DPDState):
    """Total momentum (3,) of the mobile particles plus the rigid body."""
    inv_m = system.inv_mass
    m = jnp.where(inv_m > 0, 1.0 / jnp.where(inv_m > 0, inv_m, 1.0), 0.0)
    p = jnp.sum(m[:, None] * state.velocity.astype(jnp.float64), axis=0)
    if system.body is not None:
        p = p + system.body.mass * state.body.velocity.astype(jnp.float64)
    return p


def thermo(system: DPDSystem, state: DPDState):
    """Per-step observables: dict of float64 scalars (the thermodynamic log's columns)."""
    out = {
        "temperature": kinetic_temperature(system, state),
        "pressure": pressure(system, state),
        "energy": state.energy.astype(jnp.float64),
    }
    if system.body is not None:
        out["body_temperature"] = body_kinetic_temperature(system.body, state.body).astype(jnp.float64)
    return out


def radial_distribution(positions, box, r_max, n_bins):
    """g(r) of one or more frames (F, N, 3) in a cubic periodic box; returns (r_mid, g).

    Pairs come from a periodic k-d tree; the ideal-gas shell count uses the number density.
    """
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim == 2:
        positions = positions[None]
    edges = np.linspace(0.0, r_max, n_bins + 1)
    counts = np.zeros(n_bins)
    n = positions.shape[1]
    for frame in positions:
        tree = cKDTree(np.mod(frame, box), boxsize=box)
        d = tree.sparse_distance_matrix(tree, r_max, output_type="ndarray")["v"]
        counts += np.histogram(d[d > 0], bins=edges)[0]
    shell = 4.0 / 3.0 * np.pi * (edges[1:] ** 3 - edges[:-1] ** 3)
    g = counts / (positions.shape[0] * n * (n / box**3) * shell)
    return 0.5 * (edges[1:] + edges[:-1]), g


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
