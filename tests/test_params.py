"""The shared parameter tree (docs/science.md §2–6): defaults, validation (eager and under jit),
log-space helpers, and transformations (jit, grad, vmap) through the tree."""

import dataclasses
import math
import re

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcilia as jc
from jaxcilia import params
from jaxcilia.models import cilium as cm

MODULES = (params.Fluid, params.Trap, params.ShellMaterial, params.Geometry, params.BasalBody, params.Cilium)


def _field_docs(cls) -> dict[str, str]:
    """{field: its entry} from the "Fields:" section of a class docstring."""
    section = cls.__doc__.split("Fields:", 1)[1]
    entries = re.split(r"\n\s+(?=\w+: )", section.strip())
    return dict(entry.split(": ", 1) for entry in entries)


@pytest.mark.parametrize("cls", MODULES)
def test_every_field_is_documented_with_its_default(cls):
    docs = _field_docs(cls)
    for field in dataclasses.fields(cls):
        assert field.name in docs, f"{cls.__name__}.{field.name} undocumented"
        if isinstance(field.type, type) and issubclass(field.type, eqx.Module):
            continue  # a sub-tree: its own fields carry the defaults
        assert re.search(r"default", docs[field.name], re.I), f"{cls.__name__}.{field.name}: no default"


def test_defaults_are_the_papers_values():
    c = params.Cilium()
    # docs/science.md §3.2 and §6: the paper's untreated values and its shell geometry.
    assert float(c.trap.k_T_pN_per_um) == 15.5
    assert float(c.basal_body.theta_bb_um4_per_pN) == 5.89e-6
    assert float(c.shell.G_over_Ez) == 4.28e-6
    assert float(c.shell.Ephi_over_Ez) == 1.42e-3
    assert float(c.shell.wall_thickness_um) == pytest.approx(2.7e-3, rel=1e-15)
    assert float(c.shell.radius_um) == pytest.approx(12.5e-3, rel=1e-15)
    assert float(c.basal_body.J_pN_um_per_rad) == math.inf  # paper: J = ∞
    assert float(c.fluid.temperature_K) == pytest.approx(312.15, rel=1e-15)  # 39 °C
    assert float(c.kbt_pN_um) == pytest.approx(4.3097e-3, abs=0.5e-7)
    assert float(c.geometry.radius_um) == pytest.approx(0.1, rel=1e-15)  # 0.2 µm diameter


def test_default_fluid_is_water_at_the_default_temperature():
    default, water = params.Fluid(), params.Fluid.water(39.0)
    for name in ("temperature_K", "viscosity_pN_s_per_um2", "density_pN_s2_per_um4"):
        assert float(getattr(default, name)) == pytest.approx(float(getattr(water, name)), rel=1e-14)


def test_mass_per_length_is_rho_pi_a_squared():
    g = params.Geometry(radius_um=0.12, density_pN_s2_per_um4=1.1e-9)
    assert float(g.mass_per_length_pN_s2_per_um2) == pytest.approx(1.1e-9 * math.pi * 0.12**2, rel=1e-15)


def test_every_leaf_is_float64():
    leaves = jax.tree_util.tree_leaves(params.Cilium(drag_per_length_pN_s_per_um2=2e-3))
    assert leaves and all(leaf.dtype == jnp.float64 for leaf in leaves)
    assert params.Geometry(length_um=3).length_um.dtype == jnp.float64  # ints are converted


def test_reciprocity_of_poisson_ratios():
    s = params.ShellMaterial(mu_z=0.37, Ephi_over_Ez=2.5e-3)
    e_z = float(s.E_z_pN_per_um2)
    e_phi = float(s.Ephi_over_Ez) * e_z
    assert e_z * float(s.mu_phi) == pytest.approx(e_phi * 0.37, rel=1e-15)  # E_z µ_φ = E_φ µ_z


BAD_VALUES = [
    (params.Geometry, "length_um", 0.0),
    (params.Geometry, "length_um", -2.0),
    (params.Geometry, "length_um", math.nan),
    (params.Geometry, "length_um", math.inf),
    (params.Geometry, "radius_um", 0.0),
    (params.Geometry, "density_pN_s2_per_um4", -1.0),
    (params.ShellMaterial, "E_z_pN_per_um2", 0.0),
    (params.ShellMaterial, "E_z_pN_per_um2", -1e9),
    (params.ShellMaterial, "G_over_Ez", 0.0),
    (params.ShellMaterial, "Ephi_over_Ez", -1e-3),
    (params.ShellMaterial, "mu_z", -0.1),
    (params.ShellMaterial, "wall_thickness_um", 0.0),
    (params.ShellMaterial, "radius_um", math.nan),
    (params.Trap, "k_T_pN_per_um", -1.0),
    (params.Trap, "k_T_pN_per_um", math.nan),
    (params.Trap, "k_T_pN_per_um", math.inf),
    (params.BasalBody, "J_pN_um_per_rad", 0.0),
    (params.BasalBody, "J_pN_um_per_rad", -5.0),
    (params.BasalBody, "J_pN_um_per_rad", math.nan),
    (params.BasalBody, "alpha_pN_um_per_rad2", math.nan),
    (params.BasalBody, "damping_pN_um_s_per_rad", -1.0),
    (params.BasalBody, "inertia_pN_um_s2", -1.0),
    (params.BasalBody, "theta_bb_um4_per_pN", -1e-6),
    (params.BasalBody, "temperature_K", 0.0),
    (params.Fluid, "temperature_K", -1.0),
    (params.Fluid, "viscosity_pN_s_per_um2", 0.0),
    (params.Fluid, "density_pN_s2_per_um4", math.nan),
]


@pytest.mark.parametrize("cls, field, value", BAD_VALUES)
def test_impossible_values_are_refused_eagerly_naming_the_field(cls, field, value):
    with pytest.raises(ValueError, match=rf"{cls.__name__}\.{field}"):
        cls(**{field: value})


def test_impossible_values_in_arrays_are_refused():
    with pytest.raises(ValueError, match=r"Geometry\.length_um"):
        params.Geometry(length_um=np.array([2.0, -1.0, 5.0]))


@pytest.mark.parametrize("value", [0, -1e-3, math.nan])
def test_impossible_drag_is_refused_eagerly(value):
    with pytest.raises(ValueError, match=r"Cilium\.drag_per_length_pN_s_per_um2"):
        params.Cilium(drag_per_length_pN_s_per_um2=value)


@pytest.mark.parametrize("n", [0, -3, 2.5])
def test_shell_count_must_be_a_positive_integer(n):
    with pytest.raises(ValueError, match=r"ShellMaterial\.n_shells"):
        params.ShellMaterial(n_shells=n)


def test_boundary_values_that_are_physical_are_accepted():
    assert float(params.Trap(k_T_pN_per_um=0.0).k_T_pN_per_um) == 0.0  # no trap
    bb = params.BasalBody(J_pN_um_per_rad=math.inf, alpha_pN_um_per_rad2=-3.0, theta_bb_um4_per_pN=0.0)
    assert math.isinf(float(bb.J_pN_um_per_rad)) and float(bb.alpha_pN_um_per_rad2) == -3.0
    assert params.ShellMaterial(mu_z=0.0, n_shells=1).n_shells == 1


def _msd_inf_of_length(length_um):
    c = params.Cilium(geometry=params.Geometry(length_um=length_um))
    return cm.msd_inf(params.check(c))


def test_check_refuses_bad_values_under_jit_naming_the_field():
    f = jax.jit(_msd_inf_of_length)
    assert np.isfinite(float(f(4.0)))
    with pytest.raises(Exception, match=r"Geometry\.length_um"):
        jax.block_until_ready(f(-4.0))
    with pytest.raises(Exception, match=r"Geometry\.length_um"):
        jax.block_until_ready(f(jnp.nan))


def test_check_names_each_module_under_jit():
    def f(k_T, e_z, j):
        c = params.Cilium(
            trap=params.Trap(k_T_pN_per_um=k_T),
            shell=params.ShellMaterial(E_z_pN_per_um2=e_z),
            basal_body=params.BasalBody(J_pN_um_per_rad=j),
        )
        return cm.k_eff(params.check(c))

    f = jax.jit(f)
    assert np.isfinite(float(f(10.0, 1e9, 50.0)))
    for args, name in [
        ((-1.0, 1e9, 50.0), r"Trap\.k_T_pN_per_um"),
        ((10.0, -1e9, 50.0), r"ShellMaterial\.E_z_pN_per_um2"),
        ((10.0, 1e9, 0.0), r"BasalBody\.J_pN_um_per_rad"),
    ]:
        with pytest.raises(Exception, match=name):
            jax.block_until_ready(f(*args))


def test_check_refuses_bad_drag_under_jit():
    f = jax.jit(lambda g: cm.drag(params.check(params.Cilium(drag_per_length_pN_s_per_um2=g))))
    assert float(f(2e-3)) == pytest.approx(2e-3 * 5.0, rel=1e-15)
    with pytest.raises(Exception, match=r"Cilium\.drag_per_length_pN_s_per_um2"):
        jax.block_until_ready(f(-2e-3))


def test_check_refuses_one_bad_member_of_a_vmapped_batch():
    f = jax.jit(jax.vmap(_msd_inf_of_length))
    assert np.all(np.isfinite(np.asarray(f(jnp.array([2.0, 5.0, 9.0])))))
    with pytest.raises(Exception, match=r"Geometry\.length_um"):
        jax.block_until_ready(f(jnp.array([2.0, -5.0, 9.0])))


def test_check_leaves_values_unchanged():
    c = params.Cilium(drag_per_length_pN_s_per_um2=1e-3)
    for a, b in zip(jax.tree_util.tree_leaves(c), jax.tree_util.tree_leaves(jax.jit(params.check)(c))):
        assert float(a) == float(b)


FIT_PATHS = ["trap.k_T_pN_per_um", "basal_body.theta_bb_um4_per_pN", ("shell", "G_over_Ez")]


def test_to_unconstrained_is_the_log_of_the_named_leaves():
    c = params.Cilium()
    z = params.to_unconstrained(c, FIT_PATHS)
    assert z.shape == (3,) and z.dtype == jnp.float64
    np.testing.assert_allclose(np.asarray(z), np.log([15.5, 5.89e-6, 4.28e-6]), rtol=1e-15)


def test_log_space_round_trips():
    c = params.Cilium()
    back = params.from_unconstrained(c, FIT_PATHS, params.to_unconstrained(c, FIT_PATHS))
    for a, b in zip(jax.tree_util.tree_leaves(c), jax.tree_util.tree_leaves(back)):
        assert float(b) == pytest.approx(float(a), rel=1e-15)
    z = jnp.array([1.3, -9.0, -14.2])
    moved = params.from_unconstrained(c, FIT_PATHS, z)
    np.testing.assert_allclose(np.asarray(params.to_unconstrained(moved, FIT_PATHS)), np.asarray(z), rtol=1e-15)
    assert float(moved.trap.k_T_pN_per_um) == pytest.approx(math.exp(1.3), rel=1e-15)
    # untouched leaves stay put
    assert float(moved.geometry.length_um) == float(c.geometry.length_um)


def test_grad_through_log_space_matches_finite_differences():
    c = params.Cilium(geometry=params.Geometry(length_um=3.0))

    @jax.jit
    def f(z):
        return cm.msd_inf(params.from_unconstrained(c, FIT_PATHS, z))

    z0 = np.asarray(params.to_unconstrained(c, FIT_PATHS))
    g = np.asarray(jax.grad(f)(jnp.asarray(z0)))
    h = 1e-5
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        fd = (float(f(jnp.asarray(z0 + e))) - float(f(jnp.asarray(z0 - e)))) / (2 * h)
        assert g[i] == pytest.approx(fd, rel=1e-6, abs=1e-14)
    assert np.all(np.isfinite(g)) and g[0] < 0 < g[1]  # stiffer trap → smaller plateau


def test_grad_with_respect_to_the_whole_tree():
    c = params.Cilium(basal_body=params.BasalBody(J_pN_um_per_rad=40.0))
    grads = eqx.filter_grad(cm.msd_inf)(c)
    leaves = jax.tree_util.tree_leaves(grads)
    assert leaves and all(np.all(np.isfinite(np.asarray(x))) for x in leaves)
    # d MSD∞/d θ_bb = k_cil²/(k_eff·L) (eq 7 is linear in θ_bb)
    k_cil, k_eff = float(cm.k_cilium(c)), float(cm.k_eff(c))
    assert float(grads.basal_body.theta_bb_um4_per_pN) == pytest.approx(k_cil**2 / (k_eff * 5.0), rel=1e-12)


def test_vmap_over_lengths_matches_a_python_loop():
    lengths = jnp.linspace(2.0, 10.0, 9)
    batched = np.asarray(jax.vmap(_msd_inf_of_length)(lengths))
    one = jax.jit(_msd_inf_of_length)
    looped = [float(one(L)) for L in lengths]
    np.testing.assert_allclose(batched, looped, rtol=1e-14)


def test_vmap_over_a_batched_tree():
    lengths = jnp.array([2.0, 4.0, 8.0])
    batch = jax.vmap(lambda L: eqx.tree_at(lambda c: c.geometry.length_um, params.Cilium(), L))(lengths)
    assert batch.trap.k_T_pN_per_um.shape == (3,)  # a stacked tree: every leaf batched
    out = np.asarray(jax.vmap(cm.k_eff)(batch))
    for L, k in zip(lengths, out):
        assert k == pytest.approx(float(cm.k_eff(params.Cilium(geometry=params.Geometry(length_um=float(L))))), rel=1e-14)


def test_tree_passes_through_jit():
    c = params.Cilium(basal_body=params.BasalBody(J_pN_um_per_rad=30.0))
    assert float(jax.jit(cm.msd_inf)(c)) == pytest.approx(float(cm.msd_inf(c)), rel=1e-15)


def test_public_names_are_exported():
    for name in ("Cilium", "Fluid", "Trap", "ShellMaterial", "Geometry", "BasalBody"):
        assert getattr(jc, name) is getattr(params, name)
