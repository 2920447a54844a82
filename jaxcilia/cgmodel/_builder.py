"""Builder: the shared parameter tree `jaxcilia.params.Cilium` → a coarse-grained DPD cilium.

What is built (positions in µm, then mapped by `DPDUnits`; docs/science.md §5.2):

- **Axoneme**: `shell.n_shells` microtubule doublets (9 by default), each a bead chain of
  `n_segments` bonds of length b = L/n_segments, on a ring of radius a − R (the membrane radius
  `geometry.radius_um` minus one microtubule radius `shell.radius_um`). Bending: `CosineAngles`
  with K = `bending_stiffness(p, b)`·c_N, p the doublet's persistence length (the shell model's
  p(L), eqs 5 and 30, or a constant), and c_N = 3 S_N/N³, S_N = N(N+1)(2N+1)/6, the exact
  discretisation factor that makes a clamped chain of N joints as stiff at its tip as the
  continuum beam, 3EI/L³ (eq 1a; see `chain_tip_stiffness`). The doublets are "mechanically
  uncoupled" (docs/science.md §3.2): the links between doublets of one cross-section (first and second ring
  neighbours) are perpendicular to the axis, so they keep the ring's shape but resist
  inter-doublet sliding only at second order; the bundle then bends as n·p·k_BT (measured in
  the tests).
- **Basal body**: a `RigidSphere` of `n_body_beads` beads with its own Langevin thermostat at
  T_bb = `basal_body.temperature_K` and Stokes friction 6πηR, 8πηR³ of the bath. The first
  two beads of every doublet belong to the body, so the doublets are clamped into it.
- **Cytoplasmic microtubules**: `n_cytoplasmic_mt` (1, 2, 3 or 6) single-shell bead chains
  (persistence length p(ℓ) of one shell of their own length ℓ) clamped into the body's lower
  hemisphere and ending on a vertex of the cortex (the chain's last bead *is* that vertex).
  Their stiffness is that of their whole length `mt_length_um` (p(ℓ) of eq 30 depends on the
  filament's full length; only its last segment, to the cortex, is modelled).
- **Actin cortex**: a 2-D triangulated network (bonds, `TriangleAreas`, weak `Dihedrals`)
  `cortex_depth_um` below the bilayer; its outer rim is tethered (the rest of the cell).
- **Bilayer**: a triangulated elastic sheet (bonds, area elasticity, bending rigidity κ via
  `Dihedrals` with k = 2κ/√3 for a triangular lattice, Gompper & Kroll 1996) joined vertex by
  vertex to the cortex. Triangulated rather than particle-based: a particle bilayer needs
  explicit solvent to hold together (so it could not join the implicit-solvent option), about
  ten times the beads, and its κ is an output to calibrate, whereas here κ is a parameter.
- **Optical trap**: `Tethers` on the doublets' tip beads, k_T/n each (k_T on the tip centroid),
  anchored at their rest positions (the offset d of eq 2 drops out).
- **Solvent**: `"dpd"` fills the box with Groot–Warren water (ρ = 3, a = 25, γ = 4.5) that
  acts on every bead; `"implicit"` has no water: every bead has its own Langevin friction
  (the doublets' from the drag per length γ₀, `models.cilium.drag_per_length`; the cortex,
  bilayer and cytoplasmic-MT beads' from their own size, `cell_bead_drag`, independent of the
  cilium's length) and is integrated by `jaxcilia.cgmodel.langevin_step` (BAOAB, or Brownian
  dynamics with `dynamics="overdamped"`). A doublet bead carries the drag
  f_N·γ₀b/n of its segment, its tip bead half that (the tip bead ends the chain, so it stands
  for half a segment), with f_N = `chain_drag_factor`: the factor that makes the clamped
  chain's slowest relaxation time the continuum's ζL⁴/(EI·C₁⁴) exactly (1.32× with the full
  drag on every bead at 8 bonds); with a tip trap it stays within 1 % (measured in the tests).
  Bead masses are numerical
  (statics do not depend on them): implicit solvent picks them so the trapped tip mode is
  critically damped, and the step from the fastest bonded frequency; the overdamped dynamics
  has none (its step is 1/λ_max of the linearised model, `fastest_rate`).

`base="fixed"` replaces the whole cell by two fixed beads per doublet (an ideally clamped
cantilever, for the physics checks).
"""

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

with jax.numpy_dtype_promotion("standard"):
    from jax_md import space

from ..dpd import (CosineAngles, Dihedrals, DPDSystem, HarmonicBonds, PairTable, RigidSphere, Tethers,
                   TriangleAreas, bending_stiffness, sphere_of_beads)
from ..errors import InputError
from ..models import cilium as cilium_model
from ..models import hydro
from ..models import shell as shell_model
from ..params import Cilium
from . import _geometry as geo
from ._units import ETA_DPD_GROOT_WARREN, DPDUnits

TYPE_NAMES = ("water", "doublet", "mt", "body", "cortex", "membrane")
WATER, DOUBLET, MT, BODY, CORTEX, MEMBRANE = range(6)

IMPLICIT_BOX = 1.0e3
"""Box side (r_c) of an implicit-solvent system: large enough to be effectively open."""


class CGConfig(eqx.Module):
    """Numerical and structural choices of the coarse-grained model (ours, not the paper's).

    Fields (lengths µm; stiffnesses in k_BT/r_c², bending energies in k_BT):
        n_segments: bonds per doublet (the same for every length, so all lengths share one
            topology and vmap/shard together).
        solvent: "implicit" (Langevin beads) or "dpd" (explicit DPD water).
        base: "cell" (basal body, cytoplasmic MTs, cortex, bilayer) or "fixed".
        persistence_um: constant doublet persistence length, or None for the shell model p(L).
        length_unit_um: r_c in µm.
        eta_dpd: viscosity of the DPD fluid, k_BT·τ/r_c³ (sets τ).
        body_radius_um, n_body_beads: the basal body sphere.
        n_cytoplasmic_mt, mt_segments, mt_reach_spacings: cytoplasmic MTs and where they end
            (that many lattice spacings from the axis).
        mt_length_um: the cytoplasmic MTs' full length, which sets their p(ℓ).
        sheet_half_width_um, sheet_spacing_um, hole_radius_um, cortex_depth_um: the sheets.
        sheet_bond_k, area_k, membrane_kappa, cortex_kappa, coupling_k, rim_k: sheet mechanics.
        link_k_factor: doublet bonds and ring links as a multiple of the chain's fastest
            bending stiffness 16K/b² (so they limit the step no more than bending does).
        water_density, dt_dpd: DPD water number density (r_c⁻³) and step (τ).
        dynamics: "inertial" (BAOAB with the numerical bead masses) or "overdamped" (Brownian
            dynamics, no masses: the physical dynamics, docs/science.md §5.5); implicit solvent only.
        step_safety: ω_max·dt of the inertial implicit step, λ_max·dt of the overdamped one
            (λ_max the fastest rate of the linearised model; both are stable below 2 and exact
            for harmonic configurations).
        dpd_step_safety: ω_max·dt of the structure in DPD water (velocity Verlet samples
            stiff modes with an O((ω dt)²) bias, so smaller), met by raising the bead mass.
        body_friction_factor: the basal body's thermostat friction as a multiple of its Stokes
            friction 6πηR, 8πηR³ (both).
        body_mass_factor: the basal body's bead mass as a multiple of the numerical one.
        mt_stiffness_factor: the cytoplasmic MTs' bending and bond stiffnesses as a multiple of
            those of p(ℓ) (the body's coupling to the cortex; the cortex's own are the sheet fields).
    """

    n_segments: int = eqx.field(static=True, default=8)
    solvent: str = eqx.field(static=True, default="implicit")
    dynamics: str = eqx.field(static=True, default="inertial")
    base: str = eqx.field(static=True, default="cell")
    persistence_um: float | None = eqx.field(static=True, default=None)
    length_unit_um: float = eqx.field(static=True, default=0.5)
    eta_dpd: float = eqx.field(static=True, default=ETA_DPD_GROOT_WARREN)
    body_radius_um: float = eqx.field(static=True, default=0.2)
    n_body_beads: int = eqx.field(static=True, default=30)
    n_cytoplasmic_mt: int = eqx.field(static=True, default=6)
    mt_segments: int = eqx.field(static=True, default=4)
    mt_length_um: float = eqx.field(static=True, default=10.0)
    mt_reach_spacings: int = eqx.field(static=True, default=2)
    sheet_half_width_um: float = eqx.field(static=True, default=1.25)
    sheet_spacing_um: float = eqx.field(static=True, default=0.4)
    hole_radius_um: float = eqx.field(static=True, default=0.35)
    cortex_depth_um: float = eqx.field(static=True, default=0.2)
    sheet_bond_k: float = eqx.field(static=True, default=20000.0)
    area_k: float = eqx.field(static=True, default=2000.0)
    membrane_kappa: float = eqx.field(static=True, default=20.0)
    cortex_kappa: float = eqx.field(static=True, default=2.0)
    coupling_k: float = eqx.field(static=True, default=20000.0)
    rim_k: float = eqx.field(static=True, default=20000.0)
    link_k_factor: float = eqx.field(static=True, default=1.0)
    water_density: float = eqx.field(static=True, default=3.0)
    dt_dpd: float = eqx.field(static=True, default=0.01)
    step_safety: float = eqx.field(static=True, default=1.0)
    dpd_step_safety: float = eqx.field(static=True, default=0.3)
    body_friction_factor: float = eqx.field(static=True, default=1.0)
    body_mass_factor: float = eqx.field(static=True, default=1.0)
    mt_stiffness_factor: float = eqx.field(static=True, default=1.0)

    def __check_init__(self):
        if self.solvent not in ("implicit", "dpd"):
            raise InputError(f"solvent: expected 'implicit' or 'dpd', got {self.solvent!r}")
        if self.dynamics not in ("inertial", "overdamped"):
            raise InputError(f"dynamics: expected 'inertial' or 'overdamped', got {self.dynamics!r}")
        if self.dynamics == "overdamped" and self.solvent != "implicit":
            raise InputError("dynamics: 'overdamped' needs solvent='implicit' (DPD water is inertial)")
        if self.base not in ("cell", "fixed"):
            raise InputError(f"base: expected 'cell' or 'fixed', got {self.base!r}")
        if self.n_segments < 2:
            raise InputError(f"n_segments: need at least 2 bonds per doublet, got {self.n_segments}")
        if self.n_cytoplasmic_mt not in (1, 2, 3, 6):
            raise InputError(f"n_cytoplasmic_mt: must be 1, 2, 3 or 6, got {self.n_cytoplasmic_mt}")


class CGCilium(eqx.Module):
    """A built coarse-grained cilium: the engine system plus what the drivers need.

    Fields:
        system: the `jaxcilia.dpd.DPDSystem` (DPD units).
        positions: (N, 3) initial positions, r_c.
        tip: (n,) indices of the doublets' tip beads (the trapped beads).
        friction: (N,) Langevin friction per bead, k_BT·τ/r_c² (implicit solvent; 0 with water).
        dt: integration step, τ.
        units: the `DPDUnits`.
        length_um: cilium length L, µm.
        k_cilium: the model's clamped tip stiffness 3·n·p·k_BT/L³ (eq 6), k_BT/r_c².
        k_trap: trap stiffness k_T, k_BT/r_c².
        kT_body: basal-body temperature T_bb/T_bath.
        solvent: "implicit" or "dpd".
        dynamics: "inertial" or "overdamped" (`CGConfig.dynamics`).
        bending_term, trap_term: positions in `system.bonded` of the doublets' `CosineAngles`
            and of the trap's `Tethers`.
    """

    system: DPDSystem
    positions: jax.Array
    tip: jax.Array
    friction: jax.Array
    dt: jax.Array
    units: DPDUnits
    length_um: jax.Array
    k_cilium: jax.Array
    k_trap: jax.Array
    kT_body: jax.Array
    solvent: str = eqx.field(static=True)
    dynamics: str = eqx.field(static=True, default="inertial")
    bending_term: int = eqx.field(static=True, default=1)
    trap_term: int = eqx.field(static=True, default=-1)

    @property
    def n(self) -> int:
        return self.positions.shape[0]


def chain_tip_stiffness(K, bond, n_joints, n_chains=1):
    """Exact small-deflection tip stiffness of clamped bead chains with U = K(1 − cos θ) per joint.

    A tip force F bends joint m (counted from the tip) by θ = F·m·b/K, so the tip moves
    F b²/K · S_N, S_N = Σ m² = N(N+1)(2N+1)/6, and k = n·K/(b² S_N); → 3nKb/L³ (eq 1a with
    EI = K·b) as N → ∞.
    """
    s = n_joints * (n_joints + 1) * (2 * n_joints + 1) / 6.0
    return n_chains * K / (bond**2 * s)


def discretisation_factor(n_joints):
    """c_N = 3 S_N/N³: K = c_N·EI/b makes `chain_tip_stiffness` equal 3EI/L³ exactly."""
    s = n_joints * (n_joints + 1) * (2 * n_joints + 1) / 6.0
    return 3.0 * s / n_joints**3


def _chain_joint_matrix(n_joints):
    """θ = D y: the small joint angles of a clamped chain of unit bonds from its N free beads' offsets."""
    d = np.zeros((n_joints, n_joints))
    for j in range(n_joints):
        for k, w in ((j + 1, 1.0), (j, -2.0), (j - 1, 1.0)):
            if k >= 1 and not (j == 0 and k == 0):
                d[j, k - 1] += w
    return d


def chain_drag_factor(n_joints):
    """f_N: drag ζb·f_N per bead (ζb·f_N/2 at the tip) gives a clamped chain the continuum's slowest rate.

    The chain has N joints with K = c_N·EI/b (`discretisation_factor`), so its statics are
    eq 1a; its planar small-deflection Hessian is (K/b²)·DᵀD (`_chain_joint_matrix`). With drag ζb
    (tip ζb/2) its slowest rate is λ_N·EI/(ζL⁴), and f_N = λ_N/C₁⁴ (C₁ = 1.8751, cos C·cosh C = −1)
    makes it EI·C₁⁴/(ζL⁴). f_N → 1 as N → ∞ (0.934 at N = 8).
    """
    d = _chain_joint_matrix(n_joints)
    b = 1.0 / n_joints
    hess = discretisation_factor(n_joints) / b**3 * (d.T @ d)
    drag = np.full(n_joints, b)
    drag[-1] = 0.5 * b
    w = 1.0 / np.sqrt(drag)
    lam = np.linalg.eigvalsh(w[:, None] * hess * w[None, :])[0]
    return float(lam / float(hydro.cantilever_roots(1)[0]) ** 4)


def cell_bead_drag(cilium: Cilium, config: CGConfig, mt_segment_um):
    """Langevin drag of each cell bead type from its own size and the fluid, pN·s/µm (docs/science.md §5.5).

    Cortex and bilayer vertices: Stokes spheres of diameter the lattice spacing a, 3πηa.
    Cytoplasmic-MT beads: a segment of a rod of the MT's full length ℓ (`mt_length_um`) and
    radius R (`shell.radius_um`), ζ⊥(η, ℓ, R)·`mt_segment_um` (resistive-force theory,
    `hydro.rft_drag_per_length`; the segment is the modelled chain's, body to cortex). None
    depends on the cilium's length. Returns {type: drag}.
    """
    eta = cilium.fluid.viscosity_pN_s_per_um2
    sheet = 3.0 * jnp.pi * eta * config.sheet_spacing_um
    mt = hydro.rft_drag_per_length(eta, config.mt_length_um, cilium.shell.radius_um) * mt_segment_um
    return {CORTEX: sheet, MEMBRANE: sheet, MT: mt}


def doublet_persistence_um(cilium: Cilium, config: CGConfig):
    """Persistence length of one doublet: the constant, or the shell model's p(L) (eqs 5, 30), µm."""
    if config.persistence_um is not None:
        return jnp.asarray(config.persistence_um, jnp.float64)
    return shell_model.persistence_length_um(cilium.shell, cilium.geometry.length_um, cilium.kbt_pN_um)


class _Parts:
    """Accumulates particles (µm positions) and their types."""

    def __init__(self):
        self.R, self.types = [], []

    def add(self, positions, kind):
        start = sum(len(r) for r in self.R)
        self.R.append(np.atleast_2d(np.asarray(positions, dtype=np.float64)))
        self.types.append(np.full(len(self.R[-1]), kind))
        return np.arange(start, start + len(self.R[-1]))


def _axoneme(parts, n_d, ring_um, z0_um, b_um, n_seg, clamp_um):
    """Doublet chains: [clamp bead, base bead, n_seg free beads] each; returns (n_d, n_seg + 2)."""
    xy = geo.ring_points(n_d, ring_um)
    z = np.concatenate([[z0_um - clamp_um], z0_um + b_um * np.arange(n_seg + 1)])
    chains = [parts.add(np.column_stack([np.full(z.size, x), np.full(z.size, y), z]), DOUBLET)
              for x, y in xy]
    return np.asarray(chains)


def _body_centre_z_um(config):
    """The basal body's centre: its top 0.05 µm under the cortex."""
    return -config.cortex_depth_um - 0.05 - config.body_radius_um


def _sheet_terms(sheet, idx, spacing, config, kappa):
    """Bonds, area elasticity and bending of one sheet. `dihedral_angle` of a flat quadruple
    whose outer beads lie on opposite sides of the hinge is π (the IUPAC trans angle), so φ0 = π."""
    tri, quads, edges = (jnp.asarray(idx[sheet[k]]) for k in ("triangles", "quads", "edges"))
    return [HarmonicBonds(edges, config.sheet_bond_k, spacing),
            TriangleAreas(tri, config.area_k, math.sqrt(3.0) / 4.0 * spacing**2),
            Dihedrals(quads, 2.0 * kappa / math.sqrt(3.0), math.pi)]


def _cell(parts, c, config, units, chains):
    """Basal body beads, cytoplasmic MTs, cortex and bilayer; returns (body members, terms, rim,
    MT segment length µm)."""
    R_bb = config.body_radius_um
    centre = np.array([0.0, 0.0, _body_centre_z_um(config)])
    a = config.sheet_spacing_um
    sheet = geo.triangular_sheet(config.sheet_half_width_um, a, config.hole_radius_um)
    xy = sheet["xy"]
    d = config.cortex_depth_um
    cortex = parts.add(np.column_stack([xy, np.full(len(xy), -d)]), CORTEX)
    membrane = parts.add(np.column_stack([xy, np.zeros(len(xy))]), MEMBRANE)
    a_dpd = units.length(a)
    terms = (_sheet_terms(sheet, cortex, a_dpd, config, config.cortex_kappa)
             + _sheet_terms(sheet, membrane, a_dpd, config, config.membrane_kappa)
             + [HarmonicBonds(jnp.asarray(np.stack([cortex, membrane], axis=1)), config.coupling_k,
                              units.length(d))])
    sphere = parts.add(centre + np.asarray(sphere_of_beads(config.n_body_beads, R_bb)), BODY)
    ends = geo.hexagon_vertices(sheet, config.mt_reach_spacings)[:: 6 // config.n_cytoplasmic_mt]
    polar = np.deg2rad(110.0)
    mt_chains, clamps = [], []
    for q in ends:
        phi = math.atan2(xy[q, 1], xy[q, 0])
        u = np.array([math.sin(polar) * math.cos(phi), math.sin(polar) * math.sin(phi), math.cos(polar)])
        start = centre + R_bb * u
        target = np.array([xy[q, 0], xy[q, 1], -d])
        k = np.arange(1, config.mt_segments)[:, None] / config.mt_segments
        along = (target - start) / np.linalg.norm(target - start)
        base = parts.add(np.stack([start - 0.5 * R_bb * along, start]), MT)
        inner = parts.add(start + k * (target - start), MT)
        clamps.append(base)
        mt_chains.append(np.concatenate([base, inner, [cortex[q]]]))
    mt_len_um = float(np.linalg.norm(target - start))
    b_mt = units.length(mt_len_um / config.mt_segments)
    p_mt = units.length(shell_model.persistence_length_um(c.shell, config.mt_length_um, c.kbt_pN_um))
    K_mt = bending_stiffness(p_mt, b_mt) * config.mt_stiffness_factor
    terms += [HarmonicBonds(jnp.asarray(np.concatenate([geo.chain_pairs(m[1:]) for m in mt_chains])),
                            16.0 * K_mt / b_mt**2 * config.link_k_factor, b_mt),
              CosineAngles(jnp.asarray(np.concatenate([geo.chain_triples(m) for m in mt_chains])), K_mt)]
    members = np.concatenate([sphere, chains[:, :2].ravel(), np.concatenate(clamps)])
    rim = np.concatenate([cortex[sheet["outer"]], membrane[sheet["outer"]]])
    return members, terms, rim, mt_len_um / config.mt_segments


def _pair_table():
    """Groot–Warren a_ij = 25, γ_ij = 4.5 with water; no pair forces between structure beads."""
    n = len(TYPE_NAMES)
    water = np.zeros((n, n), dtype=bool)
    water[WATER, :] = water[:, WATER] = True
    return PairTable(np.where(water, 25.0, 0.0), np.where(water, 4.5, 0.0))


@functools.partial(jax.jit, static_argnums=(3, 4))
def _power_iteration(terms, R, mask, box, iterations):
    disp, _ = space.periodic(box)

    def energy(x):
        return sum(t(x, disp) for t in terms)

    def hvp(v):
        return mask * jax.jvp(jax.grad(energy), (R,), (mask * v,))[1]

    def body(_, carry):
        v, _lam = carry
        w = hvp(v)
        return w / jnp.linalg.norm(w), jnp.linalg.norm(w) / jnp.linalg.norm(v)

    v = mask * jax.random.normal(jax.random.key(0), R.shape, jnp.float64)
    return jax.lax.fori_loop(0, iterations, body, (v / jnp.linalg.norm(v), jnp.zeros(())))[1]


def _max_eigenvalue(terms, R, mobile, box, inv_mass=1.0, iterations=40):
    """Largest eigenvalue of M^{-1/2} H M^{-1/2} over the `mobile` beads (power iteration).

    H is the bonded Hessian (k_BT/r_c²); with unit masses this is H's own largest eigenvalue,
    so ω_max = √λ sets the step.
    """
    w = jnp.asarray(np.asarray(mobile) * np.sqrt(inv_mass), jnp.float64)[:, None]
    with jax.numpy_dtype_promotion("standard"):
        return float(_power_iteration(tuple(terms), R, w, float(box), iterations))


def _stokes(units, fluid, radius_um):
    eta = fluid.viscosity_pN_s_per_um2
    return (units.friction(6.0 * jnp.pi * eta * radius_um),
            units.rot_friction(8.0 * jnp.pi * eta * radius_um**3))


def build(cilium: Cilium, config: CGConfig = CGConfig(), external=None) -> CGCilium:
    """Build the coarse-grained cilium of `cilium` (see the module docstring).

    Arguments:
        cilium: the shared parameter tree (length, shell material, basal-body temperature,
            trap stiffness, fluid, drag per length).
        config: a `CGConfig`.
        external: an optional body force `f(R, t) → (N, 3)` in DPD units (`DPDSystem.external`:
            e.g. `jaxcilia.dpd.ConstantForce`), added to every step's force in either solvent.

    Returns:
        A `CGCilium`.

    Raises:
        InputError: for a finite base stiffness J (the model's base is the basal body) or a
            doublet ring radius a − R ≤ 0.
    """
    c = cilium
    if bool(c.basal_body.J_pN_um_per_rad != math.inf):
        raise InputError("basal_body.J_pN_um_per_rad: the DPD model's base is the basal body "
                         "itself; leave J = inf")
    units = DPDUnits.from_fluid(c.fluid, config.length_unit_um, config.eta_dpd)
    L_um = float(c.geometry.length_um)
    n_d, n_seg = c.shell.n_shells, config.n_segments
    b_um = L_um / n_seg
    b = units.length(b_um)
    p = units.length(doublet_persistence_um(c, config))
    K = bending_stiffness(p, b) * discretisation_factor(n_seg)
    k_bond = config.link_k_factor * 16.0 * K / b**2
    ring_um = float(c.geometry.radius_um - c.shell.radius_um)
    if ring_um <= 0:
        raise InputError("geometry.radius_um must exceed shell.radius_um (doublet ring radius a − R)")

    parts = _Parts()
    if config.base == "fixed":
        chains = _axoneme(parts, n_d, ring_um, 0.0, b_um, n_seg, 0.5 * b_um)
    else:
        z0 = _body_centre_z_um(config) + math.sqrt(config.body_radius_um**2 - ring_um**2)
        chains = _axoneme(parts, n_d, ring_um, z0, b_um, n_seg, 0.5 * config.body_radius_um)
    terms = [HarmonicBonds(jnp.asarray(np.concatenate([geo.chain_pairs(ch[1:]) for ch in chains])), k_bond, b),
             CosineAngles(jnp.asarray(np.concatenate([geo.chain_triples(ch) for ch in chains])), K)]
    for hop in (range(1, min(2, n_d // 2) + 1) if n_d >= 3 else ()):
        links = np.concatenate([geo.ring_neighbour_pairs(chains[:, k], hop) for k in range(2, n_seg + 2)])
        links = np.unique(np.sort(links, axis=1), axis=0)
        chord = units.length(2.0 * ring_um * math.sin(math.pi * hop / n_d))
        terms.append(HarmonicBonds(jnp.asarray(links), k_bond, chord))
    members, rim, mt_segment_um = None, np.zeros(0, dtype=np.int64), None
    if config.base == "cell":
        members, cell_terms, rim, mt_segment_um = _cell(parts, c, config, units, chains)
        terms += cell_terms
    fixed = members if members is not None else chains[:, :2].ravel()

    R = np.concatenate(parts.R) / config.length_unit_um
    types = np.concatenate(parts.types)
    n_struct = len(types)
    if config.solvent == "implicit":
        box = IMPLICIT_BOX
        R = R - 0.5 * (R.min(axis=0) + R.max(axis=0)) + 0.5 * box
    else:
        margin = 2.0
        box = float(np.max(R.max(axis=0) - R.min(axis=0))) + 2.0 * margin
        R = R - R.min(axis=0) + margin
    R = jnp.asarray(R)
    tip = chains[:, -1]
    k_T = units.stiffness(c.trap.k_T_pN_per_um)
    trap_term = len(terms)
    terms.append(Tethers(jnp.asarray(tip), R[tip], k_T / n_d))
    if rim.size:
        terms.append(Tethers(jnp.asarray(rim), R[rim], config.rim_k))
    mobile = np.ones(n_struct, dtype=bool)
    mobile[fixed] = False
    is_doublet = mobile & (types == DOUBLET)
    lam_d = _max_eigenvalue(terms, R, is_doublet, box)
    lam_c = _max_eigenvalue(terms, R, mobile & ~is_doublet, box) if np.any(mobile & ~is_doublet) else 0.0
    k_cil = chain_tip_stiffness(K, b, n_seg, n_d)
    gamma_bead = units.friction(cilium_model.drag_per_length(c) * b_um) / n_d  # ζ·b in pN·s/µm
    if config.solvent == "implicit":
        m_d = (n_d * n_seg / 4.0) * float(gamma_bead) ** 2 / (4.0 * float(k_cil + k_T))
        dt_d = config.step_safety / math.sqrt(lam_d / m_d)
        masses = np.where(is_doublet, m_d, max(m_d, lam_c * (dt_d / config.step_safety) ** 2))
        friction = np.full(n_struct, float(gamma_bead))
        friction[is_doublet] *= chain_drag_factor(n_seg)
        if config.base == "cell":
            for kind, zeta in cell_bead_drag(c, config, mt_segment_um).items():
                friction[types == kind] = float(units.friction(zeta))
        # the tip bead is half a segment: half the drag, and half the mass (m/ζ stays uniform
        # along the chain, so the chain's modes stay those of the overdamped problem)
        friction[tip], masses[tip] = 0.5 * friction[tip], 0.5 * masses[tip]
        dt = config.step_safety / math.sqrt(_max_eigenvalue(terms, R, mobile, box, 1.0 / masses))
        inv_mass = 1.0 / masses
    else:
        dt = config.dt_dpd
        scale = (dt / config.dpd_step_safety) ** 2
        masses = np.where(is_doublet, max(1.0, lam_d * scale), max(1.0, lam_c * scale))
        n_water = max(int(round(config.water_density * box**3)) - n_struct, 0)
        water = jnp.asarray(np.random.default_rng(0).uniform(0.0, box, size=(n_water, 3)))
        R = jnp.concatenate([R, water])
        types = np.concatenate([types, np.full(n_water, WATER)])
        friction = np.zeros(n_struct + n_water)
        inv_mass = np.concatenate([1.0 / masses, np.ones(n_water)])
    mass = float(np.max(masses))
    inv_mass[fixed] = 0.0
    body = None
    if members is not None:
        gt, gr = (config.body_friction_factor * g for g in _stokes(units, c.fluid, config.body_radius_um))
        Rb = R[members]
        body = RigidSphere(members=jnp.asarray(members), offsets=Rb - jnp.mean(Rb, axis=0)[None, :],
                           bead_mass=jnp.asarray(mass * config.body_mass_factor),
                           kT=units.temperature(c.basal_body.temperature_K, c.fluid.temperature_K),
                           friction=gt, rot_friction=gr)
    system = DPDSystem(_pair_table(), box=box, species=jnp.asarray(types), inv_mass=jnp.asarray(inv_mass),
                       dt=dt if config.solvent == "dpd" else 1.0, bonded=tuple(terms), body=body,
                       external=external)
    model = CGCilium(system=system, positions=R, tip=jnp.asarray(tip), friction=jnp.asarray(friction),
                     dt=jnp.asarray(dt), units=units, length_um=jnp.asarray(L_um), k_cilium=jnp.asarray(k_cil),
                     k_trap=jnp.asarray(k_T),
                     kT_body=units.temperature(c.basal_body.temperature_K, c.fluid.temperature_K),
                     solvent=config.solvent, dynamics=config.dynamics, bending_term=1, trap_term=trap_term)
    if config.dynamics == "overdamped":
        from ._linear import fastest_rate  # the linearised model needs the built one

        model = eqx.tree_at(lambda m: m.dt, model, jnp.asarray(config.step_safety / fastest_rate(model)))
    return model
