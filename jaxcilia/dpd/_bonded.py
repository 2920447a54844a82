"""Bonded and external energy terms; the engine adds −∇ of their sum to the pair forces.

Each term is an equinox Module called as `term(R, displacement_fn) -> energy` (a scalar), with
its particle indices as integer arrays, so terms compose by listing them and differentiate with
`jax.grad`. `internal` says whether a term conserves total momentum (it depends on
relative positions only). Energies are in the engine's units (k_BT = 1 in Groot–Warren reduced units).

Virial (`term_virial`): a term that reaches positions only through `displacement_fn` has the
virial tensor W = −(∂U/∂ε)ᵀ at ε = 0 under the homogeneous strain d → (I + ε)d of every
displacement it asks for (positions and box deformed together), by autodiff. For an internal term
that is Σ_k r_k ⊗ F_k over its (unwrapped) particles, for a bond r_ij ⊗ f_ij. For `Tethers` it
is Σ (r_i − anchor_i) ⊗ F_i: each trap acts as a pair between the bead and its anchor, LAMMPS's
convention for `fix spring/self`. Thompson, Plimpton & Mattson (2009, J Chem Phys 131:154107)
derive both forms for many-body terms under periodic boundaries, as LAMMPS tallies them. A term with
other position dependence supplies `virial(R, displacement_fn)` itself (`HarmonicWall`), or it
has none (it counts as zero).
"""

from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int


def _pairwise(displacement_fn, R, i, j):
    """Minimum-image vectors R_j − R_i for index arrays i, j."""
    return jax.vmap(displacement_fn)(R[j], R[i])


def _norm(x):
    return jnp.sqrt(jnp.sum(x * x, axis=-1))


def _f(x, R):
    return jnp.asarray(x, dtype=R.dtype)


def strained(displacement_fn, strain):
    """The displacement function of the strained system, d → (I + ε) d."""
    deform = jnp.eye(3, dtype=strain.dtype) + strain
    return lambda a, b: displacement_fn(a, b) @ deform.T


def term_virial(term, R, displacement_fn):
    """Virial tensor (3, 3) Σ r ⊗ F of one term (module docstring), in R's dtype.

    W_ab = −∂U/∂ε_ba of the strained system, or the term's own `virial` when it has one.
    """
    if hasattr(term, "virial"):
        return term.virial(R, displacement_fn)
    zero = jnp.zeros((3, 3), R.dtype)
    return -jax.grad(lambda e: term(R, strained(displacement_fn, e)))(zero).T


class HarmonicBonds(eqx.Module):
    """U = Σ ½ k (|r_ij| − r0)² over bonds (B, 2)."""

    internal: ClassVar[bool] = True

    pairs: Int[Array, "B 2"]
    k: Float[Array, ""]
    r0: Float[Array, ""]

    def __call__(self, R, displacement_fn):
        d = _norm(_pairwise(displacement_fn, R, self.pairs[:, 0], self.pairs[:, 1]))
        return 0.5 * _f(self.k, R) * jnp.sum((d - _f(self.r0, R)) ** 2)


class CosineAngles(eqx.Module):
    """Bead-chain bending U = Σ K (1 − cos θ), θ the angle between successive bonds (A, 3).

    K = k_BT·l_p/b for persistence length l_p and bond length b (`bending_stiffness`);
    the exact joint statistics are `mean_cos_bending`.
    """

    internal: ClassVar[bool] = True

    triples: Int[Array, "A 3"]
    K: Float[Array, ""]

    def __call__(self, R, displacement_fn):
        t = self.triples
        b1 = _pairwise(displacement_fn, R, t[:, 0], t[:, 1])
        b2 = _pairwise(displacement_fn, R, t[:, 1], t[:, 2])
        cos = jnp.sum(b1 * b2, axis=-1) / (_norm(b1) * _norm(b2))
        return _f(self.K, R) * jnp.sum(1.0 - cos)


def dihedral_angle(R, displacement_fn, quads):
    """Dihedral angle φ ∈ (−π, π] of each quadruple (i, j, k, l) about the bond j–k.

    φ is the angle between the normals of the planes (i, j, k) and (j, k, l), signed by the
    right-hand rule about j → k: φ = 0 when i and l are on the same side of j–k (cis), φ = π
    when a flat sheet's triangles i-j-k and j-k-l lie on opposite sides (trans).
    """
    b1 = _pairwise(displacement_fn, R, quads[:, 0], quads[:, 1])
    b2 = _pairwise(displacement_fn, R, quads[:, 1], quads[:, 2])
    b3 = _pairwise(displacement_fn, R, quads[:, 2], quads[:, 3])
    n1 = jnp.cross(b1, b2)
    n2 = jnp.cross(b2, b3)
    x = jnp.sum(n1 * n2, axis=-1)
    y = jnp.sum(jnp.cross(n1, n2) * b2, axis=-1) / _norm(b2)
    return jnp.arctan2(y, x)


class Dihedrals(eqx.Module):
    """Network bending U = Σ k (1 − cos(φ − φ0)) over quadruples (D, 4) of adjacent triangles.

    φ from `dihedral_angle`; a sheet that is flat at rest has φ0 = π.
    """

    internal: ClassVar[bool] = True

    quads: Int[Array, "D 4"]
    k: Float[Array, ""]
    phi0: Float[Array, ""]

    def __call__(self, R, displacement_fn):
        phi = dihedral_angle(R, displacement_fn, self.quads)
        return _f(self.k, R) * jnp.sum(1.0 - jnp.cos(phi - _f(self.phi0, R)))


def triangle_area(R, displacement_fn, triangles):
    """Area of each triangle (T, 3), ½|r_ij × r_ik|."""
    e1 = _pairwise(displacement_fn, R, triangles[:, 0], triangles[:, 1])
    e2 = _pairwise(displacement_fn, R, triangles[:, 0], triangles[:, 2])
    return 0.5 * _norm(jnp.cross(e1, e2))


class TriangleAreas(eqx.Module):
    """Local area elasticity U = Σ ½ k (A − A0)²/A0 over triangles (T, 3)."""

    internal: ClassVar[bool] = True

    triangles: Int[Array, "T 3"]
    k: Float[Array, ""]
    area0: Float[Array, ""]

    def __call__(self, R, displacement_fn):
        a = triangle_area(R, displacement_fn, self.triangles)
        a0 = _f(self.area0, R)
        return 0.5 * _f(self.k, R) * jnp.sum((a - a0) ** 2) / a0


class Tethers(eqx.Module):
    """Harmonic traps U = Σ ½ k |r_i − anchor_i|² on selected beads (an optical trap, a pin)."""

    internal: ClassVar[bool] = False

    indices: Int[Array, " K"]
    anchors: Float[Array, "K 3"]
    k: Float[Array, ""]

    def __call__(self, R, displacement_fn):
        d = jax.vmap(displacement_fn)(R[self.indices], self.anchors.astype(R.dtype))
        return 0.5 * _f(self.k, R) * jnp.sum(d * d)


class HarmonicWall(eqx.Module):
    """Soft planar wall U = Σ ½ k max(0, offset − n̂·r_i)²: keeps particles where n̂·r ≥ offset.

    Two walls with opposite normals make a slit channel inside the periodic box; `indices`
    selects the particles that feel the wall.
    """

    internal: ClassVar[bool] = False

    indices: Int[Array, " K"]
    normal: Float[Array, "3"]
    offset: Float[Array, ""]
    k: Float[Array, ""]

    def _depth(self, R):
        n = self.normal.astype(R.dtype) / _norm(self.normal.astype(R.dtype))
        return jnp.maximum(_f(self.offset, R) - R[self.indices] @ n, 0.0), n

    def __call__(self, R, displacement_fn):
        depth, _ = self._depth(R)
        return 0.5 * _f(self.k, R) * jnp.sum(depth * depth)

    def virial(self, R, displacement_fn):
        """Σ (r_i − p_i) ⊗ F_i = −k Σ depth² n̂ ⊗ n̂, p_i the foot of r_i on the wall plane.

        The wall acts as a pair between the particle and its nearest point on the plane
        n̂·r = offset, as LAMMPS's `fix wall/harmonic` tallies it (force times the signed
        particle–wall distance).
        """
        depth, n = self._depth(R)
        return -_f(self.k, R) * jnp.sum(depth * depth) * jnp.outer(n, n)


def bending_stiffness(persistence_length, bond_length, kT=1.0):
    """Bead-chain bending constant K = k_BT·l_p/b (energy), for `CosineAngles`."""
    return kT * jnp.asarray(persistence_length) / jnp.asarray(bond_length)


def mean_cos_bending(K, kT=1.0):
    """Exact ⟨cos θ⟩ = coth κ − 1/κ, κ = K/k_BT, of one joint with U = K(1 − cos θ) in 3-D.

    Joints are independent, so the tangent correlation is ⟨t_i·t_{i+s}⟩ = ⟨cos θ⟩^s
    = exp(−s·b/l_eff) with l_eff = −b/ln⟨cos θ⟩, which tends to l_p = K·b/k_BT for κ ≫ 1.
    """
    kappa = jnp.asarray(K) / jnp.asarray(kT)
    return 1.0 / jnp.tanh(kappa) - 1.0 / kappa
