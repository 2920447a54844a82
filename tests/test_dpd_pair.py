"""DPD pair forces against an independent O(N²) loop, exact identities and noise statistics."""

import itertools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcilia.dpd as D  # imports jax_md under standard promotion (its import breaks strict)
from jax_md import space  # noqa: E402  (isort: skip)
from jaxcilia.dpd._pair import minimum_image
from jaxcilia.dpd._rng import pair_noise, step_key

BOX = 4.0
pair_forces = eqx.filter_jit(D.dpd_pair_forces)


@pytest.fixture(scope="module")
def two_type():
    rng = np.random.default_rng(3)
    n = 80
    R = jnp.asarray(rng.uniform(0, BOX, (n, 3)))
    V = jnp.asarray(rng.normal(size=(n, 3)))
    species = jnp.asarray(rng.integers(0, 2, n), jnp.int32)
    table = D.PairTable([[25.0, 40.0], [40.0, 15.0]], [[4.5, 2.0], [2.0, 6.0]], kT=1.3, r_cut=1.1)
    idx, _ = D.host_neighbor_idx(R, BOX, 1.1 + 0.4)
    return table, R, V, species, idx


def brute_force(table, R, V, species, key, dt, box=BOX):
    """Every pair i < j of the box (no neighbour list), with jax_md's own periodic displacement."""
    disp, _ = space.periodic(box)
    n = R.shape[0]
    i, j = (np.asarray(x) for x in zip(*itertools.combinations(range(n), 2)))
    with jax.numpy_dtype_promotion("standard"):
        d = np.asarray(jax.vmap(disp)(R[i], R[j]))
    theta = np.asarray(pair_noise(key, jnp.asarray(i), jnp.asarray(j)))
    r = np.linalg.norm(d, axis=1)
    rc, kT = float(table.r_cut), float(table.kT)
    near = r < rc
    i, j, d, r, theta = i[near], j[near], d[near], r[near], theta[near]
    s = np.asarray(species)
    a, g = np.asarray(table.a)[s[i], s[j]], np.asarray(table.gamma)[s[i], s[j]]
    e, w = d / r[:, None], 1.0 - r / rc
    dv = np.asarray(V)[i] - np.asarray(V)[j]
    mag = a * w - g * w**2 * np.sum(e * dv, axis=1) + np.sqrt(2 * g * kT) * w * theta / np.sqrt(dt)
    f = mag[:, None] * e
    F = np.zeros((n, 3))
    np.add.at(F, i, f)
    np.add.at(F, j, -f)
    return F, np.sum(mag * r), np.sum(0.5 * a * rc * w**2), d.T @ f


def test_forces_match_independent_pair_loop(two_type):
    table, R, V, species, idx = two_type
    key = step_key(7, 11)
    got = pair_forces(table, BOX, R, V, species, idx, key, 0.04)
    F, virial, energy, stress = brute_force(table, R, V, species, key, 0.04)
    np.testing.assert_allclose(got.force, F, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(float(got.virial), virial, rtol=1e-12)
    np.testing.assert_allclose(float(got.energy), energy, rtol=1e-12)
    np.testing.assert_allclose(got.stress, stress, rtol=1e-12, atol=1e-12 * abs(virial))
    assert got.stress.dtype == jnp.float64
    assert float(jnp.trace(got.stress)) == pytest.approx(float(got.virial), rel=1e-13)


def test_net_force_is_zero_to_round_off(two_type):
    table, R, V, species, idx = two_type
    F = pair_forces(table, BOX, R, V, species, idx, step_key(1, 2), 0.01).force
    scale = float(jnp.max(jnp.abs(F)))
    assert float(jnp.max(jnp.abs(jnp.sum(F, axis=0)))) < 1e-13 * scale * F.shape[0]


def test_conservative_force_is_minus_gradient_of_energy(two_type):
    table, R, V, species, idx = two_type
    cons = D.PairTable(table.a, jnp.zeros((2, 2)), table.kT, table.r_cut)

    def energy(x):
        return pair_forces(cons, BOX, x, V, species, idx, step_key(0, 0), 0.04).energy

    F = pair_forces(cons, BOX, R, V, species, idx, step_key(0, 0), 0.04).force
    np.testing.assert_allclose(F, -jax.grad(energy)(R), rtol=1e-10, atol=1e-10)


def test_minimum_image_agrees_with_jax_md_and_is_odd():
    d = jnp.asarray(np.random.default_rng(0).uniform(-2 * BOX, 2 * BOX, (1000, 3)))
    disp, _ = space.periodic(BOX)
    with jax.numpy_dtype_promotion("standard"):
        ref = jax.vmap(disp)(d, jnp.zeros_like(d))
    np.testing.assert_allclose(minimum_image(d, BOX), ref, atol=1e-12)
    assert bool(jnp.all(minimum_image(-d, BOX) == -minimum_image(d, BOX)))


def test_pair_noise_symmetric_unit_variance_uncorrelated():
    n = 400
    i, j = jnp.meshgrid(jnp.arange(n), jnp.arange(n), indexing="ij")
    a = pair_noise(step_key(5, 0), i, j)
    b = pair_noise(step_key(5, 1), i, j)
    assert bool(jnp.all(a == a.T))
    upper = np.triu_indices(n, 1)
    x, y = np.asarray(a)[upper], np.asarray(b)[upper]
    se = 1.0 / np.sqrt(x.size)
    assert abs(x.mean()) < 4 * se
    assert abs(x.var() - 1.0) < 4 * np.sqrt(0.8) * se  # var of θ² for uniform θ is 4/5
    assert abs(np.mean(x * y)) < 4 * se
    assert abs(np.mean(x[1:] * x[:-1])) < 4 * se
    assert np.max(np.abs(x)) <= np.sqrt(3.0)


def test_table_validation():
    with pytest.raises(ValueError, match="symmetric"):
        D.PairTable([[25.0, 30.0], [31.0, 25.0]], [[4.5, 4.5], [4.5, 4.5]])
    with pytest.raises(ValueError, match="same"):
        D.PairTable([[25.0]], [[4.5, 4.5], [4.5, 4.5]])
