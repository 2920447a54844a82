"""The compact half list (built inside jit) against a periodic k-d tree and the O(N²) pair loop."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial import cKDTree

import jaxcilia.dpd as D
from jaxcilia.dpd import _pairlist
from jaxcilia.dpd._rng import step_key

from test_dpd_pair import brute_force

build = jax.jit(_pairlist.build, static_argnums=(0, 1))


def complete_list(box, cutoff, R):
    grid = _pairlist.Grid.make(box, cutoff)
    cap = _pairlist.estimate_capacity(grid, R.shape[0])
    nl = build(grid, cap, R)
    while bool(nl.overflow):
        cap = cap.grown(int(nl.need_candidates), int(nl.need_pairs), 1.05)
        nl = build(grid, cap, R)
    return grid, nl


@pytest.mark.parametrize("n, box, cutoff", [
    (60, 2.5, 1.2),     # one column, one slab: all pairs
    (200, 4.0, 1.4),    # one column, slabs
    (375, 5.0, 1.6),    # 3 x 3 columns
    (1500, 8.0, 1.3),   # 6 x 6 columns, 12 slabs
])
def test_list_holds_every_pair_once(n, box, cutoff):
    R = np.random.default_rng(n).uniform(0, box, (n, 3))
    R[:5] = [0.0, box * (1 - 1e-12), 0.5 * box]  # on the box faces
    grid, nl = complete_list(box, cutoff, jnp.asarray(R))
    m = int(nl.n_pairs)
    perm, i, j = np.asarray(nl.perm), np.asarray(nl.i), np.asarray(nl.j)
    assert np.all(i[m:] == n) and np.all(j[m:] == n) and np.all(np.diff(i) >= 0)
    a, b = perm[i[:m]], perm[j[:m]]
    got = np.unique(np.stack([np.minimum(a, b), np.maximum(a, b)], 1), axis=0)
    assert len(got) == m  # no pair twice
    tree = cKDTree(np.mod(R, box), boxsize=box)
    inner, outer = (set(map(tuple, tree.query_pairs(c, output_type="ndarray")))
                    for c in (cutoff, cutoff + 2e-3))
    # every pair within the cut-off; float32 distances and a 1e-3 allowance may add a few beyond
    assert inner <= set(map(tuple, got)) <= outer
    assert np.array_equal(perm[np.asarray(nl.inv)], np.arange(n))


def test_overflow_is_flagged_not_truncated():
    R = jnp.asarray(np.random.default_rng(0).uniform(0, 6.0, (600, 3)))
    grid = _pairlist.Grid.make(6.0, 1.3)
    few_candidates = build(grid, _pairlist.Capacity(16, 10**6), R)
    assert bool(few_candidates.overflow) and int(few_candidates.need_candidates) > 16
    full = _pairlist.Capacity(_pairlist.Capacity.fitted(int(few_candidates.need_candidates), 1, 1.0).candidates, 100)
    few_pairs = build(grid, full, R)
    assert bool(few_pairs.overflow) and int(few_pairs.need_pairs) > 100
    assert int(few_pairs.need_candidates) == int(few_candidates.need_candidates)
    roomy = build(grid, _pairlist.Capacity.fitted(int(few_pairs.need_candidates), int(few_pairs.need_pairs), 1.0), R)
    assert not bool(roomy.overflow) and int(roomy.n_pairs) == int(few_pairs.need_pairs)


def test_grid_stencil_covers_the_half_sphere():
    """Finer columns where the box allows, a spherical reach in z, and no column twice."""
    grid = _pairlist.Grid.make(14.7, 1.3)
    assert grid.n_col == 22 and grid.n_slab == 22
    offsets = [(dx, dy) for dx, dy, _ in grid.stencil]
    assert len(set(offsets)) == len(offsets) == 13 and offsets[0] == (0, 0)
    # with the mirror images, every column within the cut-off once
    full = set(offsets) | {(-dx, -dy) for dx, dy in offsets}
    assert full == {(dx, dy) for dx in range(-2, 3) for dy in range(-2, 3)
                    if (max(abs(dx) - 1, 0) ** 2 + max(abs(dy) - 1, 0) ** 2) * (14.7 / 22) ** 2 < 1.3**2}
    w = h = 14.7 / 22
    for dx, dy, k in grid.stencil:  # each column's slab reach: enough, and no more
        z = (1.3**2 - (max(abs(dx) - 1, 0) ** 2 + max(abs(dy) - 1, 0) ** 2) * w * w) ** 0.5
        assert (k - 1) * h < z <= k * h
    assert _pairlist.Grid.make(3.2, 1.3).n_col == 1  # too small for five half-width columns
    assert _pairlist.Grid.make(2.5, 1.2).stencil == ((0, 0, 0),)  # one column, one slab


@pytest.mark.parametrize("box", [4.0, 6.5])
def test_half_list_forces_match_the_pair_loop(box):
    rng = np.random.default_rng(int(box))
    n = int(3 * box**3) // 2
    R = jnp.asarray(rng.uniform(0, box, (n, 3)))
    V = jnp.asarray(rng.normal(size=(n, 3)))
    species = jnp.asarray(rng.integers(0, 2, n), jnp.int32)
    table = D.PairTable([[25.0, 40.0], [40.0, 15.0]], [[4.5, 2.0], [2.0, 6.0]], kT=1.3, r_cut=1.1)
    _, nl = complete_list(box, 1.1 + 0.3, R)
    key = step_key(7, 11)
    got = jax.jit(_pairlist.pair_forces)(table, jnp.asarray(box), R, V, species, nl, key, 0.04)
    F, virial, energy, stress = brute_force(table, R, V, species, key, 0.04, box=box)
    np.testing.assert_allclose(got.force, F, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(float(got.virial), virial, rtol=1e-12)
    np.testing.assert_allclose(float(got.energy), energy, rtol=1e-12)
    np.testing.assert_allclose(got.stress, stress, rtol=1e-11, atol=1e-12 * abs(virial))
    np.testing.assert_allclose(float(jnp.trace(got.stress)), virial, rtol=1e-12)
    scale = float(jnp.max(jnp.abs(got.force)))
    assert float(jnp.max(jnp.abs(jnp.sum(got.force, axis=0)))) < 1e-13 * scale * n


def test_overflow_mid_run_is_redone_bit_identically():
    """Particles pulled together by a trap: the pair count grows until the list overflows."""
    fluid, R = D.groot_warren_fluid(5.0, dt=0.04, seed=3)
    n = fluid.n
    trap = D.Tethers(jnp.arange(n), jnp.full((n, 3), 2.5), jnp.asarray(8.0))
    system = D.DPDSystem(fluid.table, fluid.box, fluid.species, fluid.inv_mass, fluid.dt,
                         bonded=(trap,))
    ref = D.Simulation.start(system, jax.random.key(1), R, skin=0.3, capacity=2.5)
    tight = D.Simulation.start(system, jax.random.key(1), R, skin=0.3, capacity=1.0)
    first, roomy = tight._cap, ref._cap
    ref.run(60, thermo_every=20)
    tight.run(60, thermo_every=20)
    assert tight._cap.pairs > first.pairs and tight._cap.candidates > first.candidates
    assert ref._cap == roomy  # the reference never overflowed
    for name in ("position", "velocity", "force"):
        assert np.array_equal(getattr(tight.state, name), getattr(ref.state, name)), name
