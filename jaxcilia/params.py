"""The shared parameter tree (docs/science.md §2–6).

One set of equinox Modules is the single source of physical truth: the closed forms
(`jaxcilia.models`), the diffrax solvers (`jaxcilia.solvers`), the DPD builder
(`jaxcilia.dpd`) and the numpyro models (`jaxcilia.inference`) all read a `Cilium`.
Every leaf is a float64 array, so `jax.grad`, `jax.vmap` and `eqx.tree_at` see through
the tree; integers that change shapes are static fields.

Values are checked twice: eagerly at construction (`__check_init__`, an `InputError`
naming the field) and under `jax.jit` by `check(tree)`, which attaches
`eqx.error_if` to every constrained leaf (its result must be used).
"""

import dataclasses
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from . import _defaults as D
from . import units
from ._typing import FloatLeaf
from .errors import InputError


def _f64(x):
    return jnp.asarray(x, dtype=jnp.float64)


_POSITIVE = "positive and finite"  # 0 < x < inf
_POSITIVE_OR_INF = "positive (+inf allowed)"  # 0 < x <= inf
_NONNEG = "nonnegative"  # >= 0
_FINITE = "finite"


def _constraints(module) -> dict[str, str]:
    return type(module).CONSTRAINTS


def _predicate(kind: str, value):
    if kind == _POSITIVE:
        return jnp.any(~jnp.isfinite(value) | (value <= 0))
    if kind == _POSITIVE_OR_INF:
        return jnp.any(jnp.isnan(value) | (value <= 0))
    if kind == _NONNEG:
        return jnp.any(~jnp.isfinite(value) | (value < 0))
    return jnp.any(~jnp.isfinite(value))


def _violation(kind: str, value) -> bool:
    return bool(_predicate(kind, value))


class _Checked(eqx.Module):
    """Base for parameter Modules: declares `CONSTRAINTS` {field: kind}, checked on init."""

    CONSTRAINTS = {}

    def __check_init__(self):
        for name, kind in _constraints(self).items():
            value = getattr(self, name)
            if isinstance(value, jax.core.Tracer):
                continue
            if _violation(kind, value):
                raise InputError(f"must be {kind}, got {value!r}", where=f"{type(self).__name__}.{name}")


def _checked_module(module):
    for name, kind in _constraints(module).items():
        value = getattr(module, name)
        message = f"{type(module).__name__}.{name} must be {kind}"
        module = eqx.tree_at(
            lambda m: getattr(m, name), module, eqx.error_if(value, _predicate(kind, value), message)
        )
    return module


def check(tree):
    """Return `tree` with a runtime check on every constrained leaf (works under jit).

    Raises (at run time, also inside `jax.jit`) an error naming the offending field.
    The returned tree must be used in place of the argument, or the checks vanish.
    """
    tree = jax.tree_util.tree_map(
        lambda m: _checked_module(m) if isinstance(m, _Checked) else m,
        tree,
        is_leaf=lambda m: isinstance(m, _Checked),
    )
    return jax.tree_util.tree_map(
        lambda m: _checked_drag(m) if isinstance(m, Cilium) else m,
        tree,
        is_leaf=lambda m: isinstance(m, Cilium),
    )


def _checked_drag(c):
    g = c.drag_per_length_pN_s_per_um2
    if g is None:
        return c
    message = "Cilium.drag_per_length_pN_s_per_um2 must be " + _POSITIVE
    return eqx.tree_at(
        lambda m: m.drag_per_length_pN_s_per_um2, c, eqx.error_if(g, _predicate(_POSITIVE, g), message)
    )


class Fluid(_Checked):
    """The bath around the cilium.

    The three fields are independent: changing `temperature_K` alone keeps the 39 °C
    viscosity and density. `Fluid.water(temperature_c)` sets all three consistently.

    Fields:
        temperature_K: bath temperature, K. Default 39 °C (the paper's experiments).
        viscosity_pN_s_per_um2: dynamic viscosity η, pN·s/µm² (= Pa·s). Default water at
            39 °C, `units.water_viscosity_pN_s_per_um2`.
        density_pN_s2_per_um4: mass density ρ, pN·s²/µm⁴ (1 kg/m³ = 1e-12). Default water
            at 39 °C, `units.water_density_pN_s2_per_um4`.
    """

    temperature_K: FloatLeaf = eqx.field(
        converter=_f64, default=units.ZERO_CELSIUS_K + D.EXPERIMENT_TEMPERATURE_C
    )
    viscosity_pN_s_per_um2: FloatLeaf = eqx.field(
        converter=_f64,
        default=float(units.water_viscosity_pN_s_per_um2(units.ZERO_CELSIUS_K + D.EXPERIMENT_TEMPERATURE_C)),
    )
    density_pN_s2_per_um4: FloatLeaf = eqx.field(
        converter=_f64,
        default=float(units.water_density_pN_s2_per_um4(units.ZERO_CELSIUS_K + D.EXPERIMENT_TEMPERATURE_C)),
    )

    CONSTRAINTS = {
        "temperature_K": _POSITIVE,
        "viscosity_pN_s_per_um2": _POSITIVE,
        "density_pN_s2_per_um4": _POSITIVE,
    }

    @property
    def kbt_pN_um(self):
        """k_B·T of the bath, pN·µm."""
        return units.kbt_pN_um(self.temperature_K)

    @classmethod
    def water(cls, temperature_c: float = D.EXPERIMENT_TEMPERATURE_C) -> "Fluid":
        """Water at `temperature_c` °C, viscosity and density from `jaxcilia.units`."""
        t = units.celsius_to_kelvin(temperature_c)
        return cls(t, units.water_viscosity_pN_s_per_um2(t), units.water_density_pN_s2_per_um4(t))


class Trap(_Checked):
    """The optical trap holding the tip.

    Fields:
        k_T_pN_per_um: trap stiffness, pN/µm. Default 15.5 (paper's untreated fit, docs/science.md §6).
    """

    k_T_pN_per_um: FloatLeaf = eqx.field(converter=_f64, default=D.K_T_PN_PER_UM)

    CONSTRAINTS = {"k_T_pN_per_um": _NONNEG}


class ShellMaterial(_Checked):
    """One axonemal microtubule as an orthotropic elastic shell (eqs 5, 30, 31).

    Fields:
        E_z_pN_per_um2: axial Young's modulus E_z, pN/µm² (1 GPa = 1e9). Default 1e9: our
            choice (not in the paper), consistent with the ratios of its ref 18.
        G_over_Ez: shear modulus over E_z. Default 4.28e-6 (untreated, paper's ref 18).
        Ephi_over_Ez: circumferential modulus over E_z. Default 1.42e-3 (ref 18).
        mu_z: axial Poisson ratio µ_z. Default 0.3: our choice. µ_φ follows from
            reciprocity E_z µ_φ = E_φ µ_z.
        wall_thickness_um: effective wall thickness h, µm. Default 2.7e-3 (paper).
        radius_um: middle radius R, µm. Default 12.5e-3 (paper).
        n_shells: number of mechanically uncoupled shells in the axoneme
            (EI_axoneme = n·p(L)·k_BT). Default 9, one per outer doublet: our choice,
            following the paper's "mechanically uncoupled" microtubules (its ref 21).
    """

    E_z_pN_per_um2: FloatLeaf = eqx.field(converter=_f64, default=D.E_Z_PN_PER_UM2)
    G_over_Ez: FloatLeaf = eqx.field(converter=_f64, default=D.G_OVER_EZ)
    Ephi_over_Ez: FloatLeaf = eqx.field(converter=_f64, default=D.EPHI_OVER_EZ)
    mu_z: FloatLeaf = eqx.field(converter=_f64, default=D.MU_Z)
    wall_thickness_um: FloatLeaf = eqx.field(converter=_f64, default=D.WALL_THICKNESS_UM)
    radius_um: FloatLeaf = eqx.field(converter=_f64, default=D.SHELL_RADIUS_UM)
    n_shells: int = eqx.field(static=True, default=D.N_SHELLS)

    CONSTRAINTS = {
        "E_z_pN_per_um2": _POSITIVE,
        "G_over_Ez": _POSITIVE,
        "Ephi_over_Ez": _POSITIVE,
        "mu_z": _NONNEG,
        "wall_thickness_um": _POSITIVE,
        "radius_um": _POSITIVE,
    }

    def __check_init__(self):
        super().__check_init__()
        if not (isinstance(self.n_shells, int) and self.n_shells >= 1):
            raise InputError(f"must be an integer >= 1, got {self.n_shells!r}", where="ShellMaterial.n_shells")

    @property
    def mu_phi(self):
        """Circumferential Poisson ratio µ_φ = µ_z E_φ/E_z (reciprocity, docs/science.md §3.2)."""
        return self.mu_z * self.Ephi_over_Ez


class Geometry(_Checked):
    """Shape and mass of the cilium as a slender cylinder.

    Fields:
        length_um: contour length L, µm. Default 5 (paper's range 2–10).
        radius_um: outer radius a of the cilium (membrane), µm. Default 0.1 (0.2 µm wide).
        density_pN_s2_per_um4: mass density of the cilium, pN·s²/µm⁴. Default 1.05e-9
            (1050 kg/m³, a protein–lipid mean): our choice.
    """

    length_um: FloatLeaf = eqx.field(converter=_f64, default=D.LENGTH_UM)
    radius_um: FloatLeaf = eqx.field(converter=_f64, default=D.CILIUM_RADIUS_UM)
    density_pN_s2_per_um4: FloatLeaf = eqx.field(converter=_f64, default=D.CILIUM_DENSITY_PN_S2_PER_UM4)

    CONSTRAINTS = {
        "length_um": _POSITIVE,
        "radius_um": _POSITIVE,
        "density_pN_s2_per_um4": _POSITIVE,
    }

    @property
    def mass_per_length_pN_s2_per_um2(self):
        """Linear mass density µ = ρ π a², pN·s²/µm²."""
        return self.density_pN_s2_per_um4 * jnp.pi * self.radius_um**2


class BasalBody(_Checked):
    """The basal end: rotary spring, damping, inertia and active noise (eqs 1b, 7, 10, 11).

    Fields:
        J_pN_um_per_rad: linear rotary stiffness J (torque per angle), pN·µm/rad. The
            paper's J is J/L (its eq 10 multiplies the spring law by L). Default +inf
            (clamped; the paper sets J = ∞ since axonemal bending dominates).
        alpha_pN_um_per_rad2: nonlinear coefficient α of the base torque Jθ + αθ² = F·L,
            pN·µm/rad² (SI eqs 10, 11; the paper's α is α/L). Default 0.
        damping_pN_um_s_per_rad: linear torsional damper c, pN·µm·s/rad (SI eq 10). Default 0.
        inertia_pN_um_s2: rotational inertia I_m, pN·µm·s² (SI eq 10). Default 0.
        theta_bb_um4_per_pN: active basal-body noise θ_bb = MSD_bb/γ₀, µm⁴/pN (eq 7).
            Default 5.89e-6 (paper's untreated fit, docs/science.md §6).
        temperature_K: basal-body temperature T_bb for the DPD model, K. Default 39 °C
            (equal to the bath: passive).
    """

    J_pN_um_per_rad: FloatLeaf = eqx.field(converter=_f64, default=D.J_PN_UM_PER_RAD)
    alpha_pN_um_per_rad2: FloatLeaf = eqx.field(converter=_f64, default=D.ALPHA_PN_UM_PER_RAD2)
    damping_pN_um_s_per_rad: FloatLeaf = eqx.field(converter=_f64, default=D.DAMPING_PN_UM_S_PER_RAD)
    inertia_pN_um_s2: FloatLeaf = eqx.field(converter=_f64, default=D.INERTIA_PN_UM_S2)
    theta_bb_um4_per_pN: FloatLeaf = eqx.field(converter=_f64, default=D.THETA_BB_UM4_PER_PN)
    temperature_K: FloatLeaf = eqx.field(
        converter=_f64, default=units.ZERO_CELSIUS_K + D.EXPERIMENT_TEMPERATURE_C
    )

    CONSTRAINTS = {
        "J_pN_um_per_rad": _POSITIVE_OR_INF,
        "alpha_pN_um_per_rad2": _FINITE,
        "damping_pN_um_s_per_rad": _NONNEG,
        "inertia_pN_um_s2": _NONNEG,
        "theta_bb_um4_per_pN": _NONNEG,
        "temperature_K": _POSITIVE,
    }


class Cilium(eqx.Module):
    """A trapped primary cilium: the whole parameter tree.

    Fields:
        geometry: `Geometry` (length, radius, density).
        shell: `ShellMaterial` of each axonemal microtubule.
        basal_body: `BasalBody`.
        trap: `Trap`.
        fluid: `Fluid`.
        drag_per_length_pN_s_per_um2: γ₀ = γ/L, pN·s/µm². `None` (default) means computed
            from the fluid by slender-body resistive-force theory,
            `jaxcilia.models.hydro.rft_drag_per_length`.
    """

    geometry: Geometry = eqx.field(default_factory=Geometry)
    shell: ShellMaterial = eqx.field(default_factory=ShellMaterial)
    basal_body: BasalBody = eqx.field(default_factory=BasalBody)
    trap: Trap = eqx.field(default_factory=Trap)
    fluid: Fluid = eqx.field(default_factory=Fluid)
    drag_per_length_pN_s_per_um2: FloatLeaf | None = eqx.field(
        default=None, converter=lambda x: None if x is None else _f64(x)
    )

    def __check_init__(self):
        g = self.drag_per_length_pN_s_per_um2
        if g is not None and not isinstance(g, jax.core.Tracer) and _violation(_POSITIVE, g):
            raise InputError(f"must be {_POSITIVE}, got {g!r}", where="Cilium.drag_per_length_pN_s_per_um2")

    @property
    def kbt_pN_um(self):
        """k_B·T of the bath, pN·µm."""
        return self.fluid.kbt_pN_um


# ---------------------------------------------------------------------------------------
# Free parameters of a fit ↔ unconstrained (log) space


Path = tuple[str, ...]


def _get(tree, path: Path):
    for name in path:
        tree = getattr(tree, name)
    return tree


def _parse(path: str | Path) -> Path:
    return tuple(path.split(".")) if isinstance(path, str) else tuple(path)


def to_unconstrained(tree, paths: Sequence[str | Path]) -> Float[Array, " n_paths"]:
    """Log of the leaves at `paths` (e.g. ``"trap.k_T_pN_per_um"``), stacked, shape (len(paths),).

    Each named leaf must be a positive scalar.
    """
    return jnp.stack([jnp.log(_get(tree, _parse(p))) for p in paths])


def with_leaves(tree, paths: Sequence[str | Path], values):
    """A copy of `tree` with the leaves at `paths` (e.g. ``"shell.G_over_Ez"``) set to `values`.

    Each path must name an existing array leaf (not a `None` field such as a drag left to
    resistive-force theory: set it first). Values may be arrays (a batch of trees).
    """
    parsed = [_parse(p) for p in paths]
    return eqx.tree_at(lambda t: [_get(t, p) for p in parsed], tree, list(values))


def from_unconstrained(tree, paths: Sequence[str | Path], z: Float[ArrayLike, " n_paths"]):
    """Inverse of `to_unconstrained`: a copy of `tree` with the leaves at `paths` set to exp(z)
    (`with_leaves`)."""
    return with_leaves(tree, paths, [jnp.exp(z[i]) for i in range(len(paths))])


# ---------------------------------------------------------------------------------------
# The tree ↔ a JSON-able dict


def to_dict(tree: eqx.Module) -> dict:
    """The tree's fields as nested dicts of Python numbers (its Modules as dicts, array leaves as
    floats, static integers and `None` as they are); inverse: `from_dict`."""
    def value(v):
        if isinstance(v, eqx.Module):
            return to_dict(v)
        return v if v is None or isinstance(v, int) else float(v)

    return {f.name: value(getattr(tree, f.name)) for f in dataclasses.fields(tree)}


def from_dict(cls: type, d: dict):
    """The `cls` tree (e.g. `Cilium`) that `to_dict` wrote; each Module field is rebuilt as the
    type of `cls()`'s part of that name."""
    default = cls()
    parts = {name: from_dict(type(getattr(default, name)), v) if isinstance(v, dict) else v for name, v in d.items()}
    return cls(**parts)
