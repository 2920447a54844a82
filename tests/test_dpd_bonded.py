"""Bonded and external terms: exact geometry, conservation laws, and a bead chain's statistics."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcilia.dpd as D


def free(a, b):
    return a - b


def test_dihedral_angle_of_known_geometry():
    for phi in (0.3, 1.7, -2.5, np.pi):
        R = jnp.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0],
                       [1.0, np.cos(phi), np.sin(phi)]])
        got = float(D.dihedral_angle(R, free, jnp.array([[0, 1, 2, 3]]))[0])
        assert np.isclose(np.cos(got), np.cos(phi), atol=1e-14)
        assert np.isclose(np.sin(got), np.sin(phi), atol=1e-14)


def test_triangle_area_of_known_triangle():
    R = jnp.array([[1.0, 1.0, 1.0], [3.0, 1.0, 1.0], [1.0, 4.0, 1.0]])
    assert float(D.triangle_area(R, free, jnp.array([[0, 1, 2]]))[0]) == pytest.approx(3.0, rel=1e-15)


@pytest.mark.parametrize("term", [
    D.HarmonicBonds(jnp.array([[0, 1], [1, 2], [2, 3]]), 50.0, 0.7),
    D.CosineAngles(jnp.array([[0, 1, 2], [1, 2, 3]]), 3.0),
    D.Dihedrals(jnp.array([[0, 1, 2, 3]]), 2.0, np.pi),
    D.TriangleAreas(jnp.array([[0, 1, 2], [1, 2, 3]]), 10.0, 0.3),
])
def test_internal_terms_exert_no_net_force_or_torque(term):
    R = jnp.asarray(np.random.default_rng(1).normal(size=(4, 3)))
    F = -jax.grad(lambda x: term(x, free))(R)
    scale = float(jnp.max(jnp.abs(F)))
    assert scale > 0
    assert float(jnp.max(jnp.abs(F.sum(0)))) < 1e-12 * scale
    assert float(jnp.max(jnp.abs(jnp.cross(R, F).sum(0)))) < 1e-12 * scale
    assert term.internal


def test_tether_and_wall_forces():
    box = 6.0
    disp, _ = D.DPDSystem(D.PairTable(25.0, 4.5), box=box, species=jnp.zeros(2, jnp.int32),
                          inv_mass=jnp.ones(2), dt=0.01).space()
    R = jnp.array([[0.2, 0.3, 0.2], [3.0, 3.0, 1.0]])
    anchor = jnp.array([[5.9, 0.5, 0.0]])
    tether = D.Tethers(jnp.array([0]), anchor, 4.0)
    F = -jax.grad(lambda x: tether(x, disp))(R)
    np.testing.assert_allclose(F[0], -4.0 * np.array([0.3, -0.2, 0.2]), atol=1e-12)
    wall = D.HarmonicWall(jnp.array([0, 1]), jnp.array([0.0, 0.0, 2.0]), 0.5, 10.0)
    F = -jax.grad(lambda x: wall(x, disp))(R)
    np.testing.assert_allclose(F, [[0, 0, 10.0 * 0.3], [0, 0, 0]], atol=1e-12)
    assert not tether.internal and not wall.internal


def test_mean_cos_bending_limits():
    assert float(D.mean_cos_bending(1e-3)) == pytest.approx(1e-3 / 3, rel=1e-6)
    for lp in (20.0, 200.0):
        K = D.bending_stiffness(lp, 0.5)
        l_eff = -0.5 / np.log(float(D.mean_cos_bending(K)))
        assert l_eff == pytest.approx(lp, rel=1.0 / float(K))


def test_fixed_layer_does_not_move():
    system, R = D.groot_warren_fluid(3.0, dt=0.04)
    inv_mass = jnp.where(jnp.arange(system.n) < 20, 0.0, 1.0)
    system = D.DPDSystem(system.table, box=system.box, species=system.species, inv_mass=inv_mass,
                         dt=0.04)
    sim = D.Simulation.start(system, jax.random.key(0), R, skin=0.4)
    R0 = sim.state.position[:20]
    sim.run(40, thermo_every=40)
    assert bool(jnp.all(sim.state.position[:20] == R0))
    assert bool(jnp.all(sim.state.velocity[:20] == 0.0))
    assert system.dof == 3 * (system.n - 20)


@pytest.fixture(scope="module")
def chain_run():
    """A 12-bead chain (bond 0.5, K = 2.5 k_BT) in DPD solvent that sees it only through γ."""
    box, n_chain, b = 4.0, 12, 0.5
    fluid, R = D.groot_warren_fluid(box, dt=0.02, seed=4)
    n = fluid.n + n_chain
    chain = np.arange(fluid.n, n)
    start = np.array([0.5, 2.0, 2.0])
    R = jnp.concatenate([R, jnp.asarray(start + np.outer(np.arange(n_chain), [0.45 * b / 0.5, 0, 0]) * 1.0)])
    species = jnp.concatenate([fluid.species, jnp.ones(n_chain, jnp.int32)])
    table = D.PairTable([[25.0, 0.0], [0.0, 0.0]], [[4.5, 4.5], [4.5, 4.5]])
    K = 2.5
    bonded = (D.HarmonicBonds(jnp.asarray(np.stack([chain[:-1], chain[1:]], 1)), 200.0, b),
              D.CosineAngles(jnp.asarray(np.stack([chain[:-2], chain[1:-1], chain[2:]], 1)), K))
    system = D.DPDSystem(table, box=box, species=species, inv_mass=jnp.ones(n), dt=0.02,
                         bonded=bonded)
    sim = D.Simulation.start(system, jax.random.key(5), R, skin=0.6)
    sim.run(500, thermo_every=500)
    disp = jax.jit(jax.vmap(system.space()[0]))
    tangents = []
    for _ in range(250):
        sim.run(10, thermo_every=10)
        x = sim.state.position[chain]
        t = disp(x[1:], x[:-1])
        tangents.append(np.asarray(t / jnp.linalg.norm(t, axis=1, keepdims=True)))
    return K, np.array(tangents)


def _block_se(x, n_blocks=10):
    b = np.asarray(x)[: len(x) // n_blocks * n_blocks].reshape(n_blocks, -1).mean(axis=1)
    return b.std(ddof=1) / np.sqrt(n_blocks)


def test_chain_mean_cos_matches_exact_discrete_relation(chain_run):
    K, t = chain_run
    cos = np.sum(t[:, 1:] * t[:, :-1], axis=-1).mean(axis=1)
    expected = float(D.mean_cos_bending(K))
    assert abs(cos.mean() - expected) < 4 * _block_se(cos)


def test_chain_tangent_correlation_decays_exponentially(chain_run):
    K, t = chain_run
    l_eff = -1.0 / np.log(float(D.mean_cos_bending(K)))
    for s in (2, 3):
        c = np.sum(t[:, s:] * t[:, :-s], axis=-1).mean(axis=1)
        assert abs(c.mean() - np.exp(-s / l_eff)) < 4 * _block_se(c)
