"""Groot–Warren DPD pair forces on a dense jax-md neighbour list (Groot & Warren 1997, eqs 2–5).

For each pair within the cut-off r_c, with w(r) = 1 − r/r_c and r̂ = r_ij/r:

    F^C = a_ij w r̂,   F^D = −γ_ij w² (r̂·v_ij) r̂,   F^R = σ_ij w θ_ij r̂ / √dt,   σ_ij² = 2γ_ij k_BT.

Each pair is evaluated once from each side of a full (dense) list. Every pair quantity is exactly
odd or even under i ↔ j (the minimum image d − L·round(d/L) is exactly odd, θ_ij = θ_ji by
construction), so F_ij = −F_ji bit for bit and total momentum is conserved to the round-off
of the row sums.
"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._rng import pair_noise


class PairTable(eqx.Module):
    """Per-type DPD parameters, in the engine's units (energy k_BT, length r_c, mass m).

    Arguments:
        a: (T, T) symmetric conservative amplitudes a_ij, energy/length.
        gamma: (T, T) symmetric friction coefficients γ_ij, mass/time.
        kT: bath temperature k_BT, energy; σ_ij = √(2γ_ij k_BT).
        r_cut: cut-off radius r_c, length (one for all pairs).
    """

    a: Float[Array, "T T"]
    gamma: Float[Array, "T T"]
    kT: Float[Array, ""]
    r_cut: Float[Array, ""]

    def __init__(self, a, gamma, kT=1.0, r_cut=1.0):
        self.a = jnp.atleast_2d(jnp.asarray(a, dtype=jnp.float64))
        self.gamma = jnp.atleast_2d(jnp.asarray(gamma, dtype=jnp.float64))
        self.kT = jnp.asarray(kT, dtype=jnp.float64)
        self.r_cut = jnp.asarray(r_cut, dtype=jnp.float64)

    def __check_init__(self):
        a, gamma = np.asarray(self.a), np.asarray(self.gamma)
        for name, m in (("a", a), ("gamma", gamma)):
            if m.ndim != 2 or m.shape[0] != m.shape[1]:
                raise ValueError(f"PairTable.{name}: must be a square (T, T) table, got {m.shape}")
            if not np.array_equal(m, m.T):
                raise ValueError(f"PairTable.{name}: must be symmetric (a_ij = a_ji)")
        if a.shape != gamma.shape:
            raise ValueError("PairTable: a and gamma must have the same (T, T) shape")
        if np.any(gamma < 0) or not float(self.kT) > 0 or not float(self.r_cut) > 0:
            raise ValueError("PairTable: gamma ≥ 0, kT > 0 and r_cut > 0 are required")

    @property
    def n_types(self) -> int:
        return self.a.shape[0]

    def astype(self, dtype):
        """The same table with its arrays cast to `dtype` (for the float32 option)."""
        return eqx.tree_at(lambda t: (t.a, t.gamma, t.kT, t.r_cut), self,
                           (self.a.astype(dtype), self.gamma.astype(dtype),
                            self.kT.astype(dtype), self.r_cut.astype(dtype)))


class PairResult(eqx.Module):
    """Per-particle pair force (N, 3), pair virial Σ_pairs r_ij·F_ij, its tensor and energy.

    `stress` is the pair virial tensor Σ_pairs r_ij ⊗ F_ij (r_ij = r_i − r_j minimum image,
    F_ij the C + D + R force on i from j), symmetric since pair forces are central;
    trace(stress) = virial to round-off. Both are summed in the acc dtype.
    """

    force: Float[Array, "N 3"]
    virial: Float[Array, ""]
    energy: Float[Array, ""]
    stress: Float[Array, "3 3"]


def _per_pair(table, s_i, s_j):
    """Gather a per-type table at the pair types; a scalar when there is one type."""
    if table.shape[0] == 1:
        return table[0, 0]
    return table.reshape(-1)[s_i * table.shape[0] + s_j]


def minimum_image(d, box):
    """d − L·round(d/L): the periodic minimum image, exactly odd in d (so F_ij = −F_ji bitwise).

    The division is a multiplication by 1/L (several times cheaper on CPU; still exactly odd).
    """
    return d - box * jnp.round(d * (1 / box))


def dpd_pair_forces(table: PairTable, box, R, V, species, idx, key, dt,
                    acc_dtype=jnp.float64) -> PairResult:
    """Conservative + dissipative + random DPD forces from a dense neighbour list.

    Works component by component (structure of arrays: six scalar gathers), which XLA runs
    about three times faster on CPU than gathering (N, M, 3) blocks.

    Arguments:
        table: the `PairTable`.
        box: side of the cubic periodic box.
        R, V: (N, 3) positions and velocities (V is the predicted ṽ in the modified Verlet).
        species: (N,) int type indices into the table.
        idx: (N, M) neighbour indices, padded with N (`jax_md.partition` Dense format).
        key: uint32 step key from `_rng.step_key` (the noise of this force evaluation).
        dt: time step (the random force scales as 1/√dt).
        acc_dtype: dtype of the virial and energy sums.

    Returns:
        A `PairResult`.
    """
    n = R.shape[0]
    i = jnp.arange(n, dtype=idx.dtype)[:, None]
    valid = idx < n
    j = jnp.where(valid, idx, i)
    dr = [minimum_image(x[:, None] - x[j], box) for x in R.T]
    dv = [v[:, None] - v[j] for v in V.T]
    r2 = dr[0] * dr[0] + dr[1] * dr[1] + dr[2] * dr[2]
    rc = table.r_cut
    inside = valid & (r2 < rc * rc) & (j != i)
    r = jnp.sqrt(jnp.where(inside, r2, rc * rc))
    w = jnp.where(inside, 1.0 - r / rc, 0.0)
    theta = pair_noise(key, i, j, R.dtype)
    rdotv = (dr[0] * dv[0] + dr[1] * dv[1] + dr[2] * dv[2]) / r
    f_mag, e_pair = pair_force_magnitude(table, species[:, None], species[j], w, rdotv, theta, dt)
    f_over_r = f_mag / r
    f = [f_over_r * d for d in dr]
    force = jnp.stack([jnp.sum(fa, axis=1) for fa in f], axis=1)
    virial = 0.5 * jnp.sum((f_mag * r).astype(acc_dtype))
    energy = 0.5 * jnp.sum(e_pair.astype(acc_dtype))
    return PairResult(force, virial, energy, pair_stress(dr, f, acc_dtype, 0.5))


def pair_force_magnitude(table: PairTable, s_i, s_j, w, rdotv, theta, dt):
    """F_ij·r̂ = a w − γ w² (r̂·v_ij) + σ w θ/√dt and the pair energy ½ a r_c w² (eqs 2–5).

    `w` = 1 − r/r_c (0 outside the cut-off), `rdotv` = r̂·v_ij, `theta` the symmetric noise.
    """
    a = _per_pair(table.a, s_i, s_j)
    gamma = _per_pair(table.gamma, s_i, s_j)
    sigma = jnp.sqrt(2.0 * gamma * table.kT)
    f_mag = a * w - gamma * w * w * rdotv + sigma * w * theta / jnp.sqrt(dt)
    return f_mag, 0.5 * a * table.r_cut * w * w


def pair_stress(dr, f, acc_dtype, weight):
    """weight · Σ r_ij ⊗ F_ij (3, 3) from the components dr[a], f[b] over the pairs of a list
    (weight ½ for a full list, which holds each pair twice; rows summed first, as the forces)."""
    def total(x):
        return jnp.sum(jnp.sum(x.astype(acc_dtype), axis=-1)) if x.ndim > 1 else jnp.sum(x.astype(acc_dtype))

    w_ab = {(a, b): weight * total(dr[a] * f[b]) for a in range(3) for b in range(a, 3)}
    return jnp.stack([jnp.stack([w_ab[min(a, b), max(a, b)] for b in range(3)]) for a in range(3)])
