"""The full virial tensor: bonded, tether, wall and rigid-body terms against direct sums Σ r ⊗ F."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcilia.dpd as D
from jaxcilia.dpd._rng import step_key
from jaxcilia.dpd._run import _flat_state

BOX = 5.0
NO_PAIRS = D.PairTable(0.0, 0.0)  # a = γ = 0: the pair forces (and their virial) vanish exactly


def system_with(bonded=(), n=None, body=None, inv_mass=None, table=NO_PAIRS, external=None):
    return D.DPDSystem(table, box=BOX, species=jnp.zeros(n, jnp.int32),
                       inv_mass=jnp.ones(n) if inv_mass is None else inv_mass, dt=0.01,
                       bonded=bonded, body=body, external=external)


def stress_of(system, R, body_centre=None):
    idx, _ = D.host_neighbor_idx(R, BOX, 1.3)
    init_fn, _ = D.dpd(system)
    return jax.jit(init_fn)(jax.random.key(0), jnp.asarray(R), idx, body_centre=body_centre)


def minimum_image(d):
    return d - BOX * np.round(d / BOX)


def test_bonded_dimers_against_direct_bond_sum():
    """30 dimers, some across the periodic boundary: W = Σ_bonds r_ij ⊗ f_ij."""
    rng = np.random.default_rng(0)
    m = 30
    a = rng.uniform(0, BOX, (m, 3))
    b = np.mod(a + rng.normal(scale=0.5, size=(m, 3)), BOX)
    R = np.concatenate([a, b])
    pairs = np.stack([np.arange(m), np.arange(m, 2 * m)], axis=1)
    k, r0 = 40.0, 0.6
    state = stress_of(system_with((D.HarmonicBonds(jnp.asarray(pairs), k, r0),), 2 * m), R)
    d = minimum_image(R[pairs[:, 1]] - R[pairs[:, 0]])  # r_j − r_i
    r = np.linalg.norm(d, axis=1)
    f_j = -k * (r - r0)[:, None] * d / r[:, None]  # force on j
    assert np.any(np.abs(b - a) > BOX / 2)
    np.testing.assert_allclose(state.stress, d.T @ f_j, rtol=1e-12, atol=1e-12)
    assert float(state.virial) == pytest.approx(float(np.sum(d * f_j)), rel=1e-12)


def test_chain_with_angles_dihedrals_areas_against_unwrapped_atomic_virial():
    """A chain crossing the box: strain derivative = Σ_k x_k ⊗ F_k over the unwrapped chain."""
    rng = np.random.default_rng(1)
    n = 12
    steps = rng.normal(size=(n - 1, 3))
    x = np.cumsum(np.concatenate([[[4.5, 4.6, 0.3]], 0.55 * steps / np.linalg.norm(
        steps, axis=1, keepdims=True)]), axis=0)
    terms = (D.HarmonicBonds(jnp.asarray(np.stack([np.arange(n - 1), np.arange(1, n)], 1)), 80.0, 0.5),
             D.CosineAngles(jnp.asarray(np.stack([np.arange(n - 2), np.arange(1, n - 1),
                                                  np.arange(2, n)], 1)), 3.0),
             D.Dihedrals(jnp.asarray(np.stack([np.arange(n - 3) + s for s in range(4)], 1)), 1.5, 0.4),
             D.TriangleAreas(jnp.asarray(np.stack([np.arange(n - 2) + s for s in range(3)], 1)),
                             5.0, 0.1))
    state = stress_of(system_with(terms, n), np.mod(x, BOX))
    free = lambda a, b: a - b  # noqa: E731
    F = -jax.grad(lambda y: sum(t(y, free) for t in terms))(jnp.asarray(x))
    assert np.ptp(np.floor(x / BOX)) > 0  # the chain does cross the boundary
    expected = x.T @ np.asarray(F)
    np.testing.assert_allclose(state.stress, expected, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(state.stress, state.stress.T, atol=1e-11)  # no net torque


def test_tether_and_wall_virials_follow_the_anchor_convention():
    R = np.array([[0.2, 0.3, 0.2], [3.0, 3.0, 1.0], [1.0, 2.0, 0.1]])
    anchors = np.array([[4.9, 0.5, 0.0], [3.2, 2.9, 1.1]])
    tether = D.Tethers(jnp.array([0, 1]), jnp.asarray(anchors), 4.0)
    wall = D.HarmonicWall(jnp.array([0, 1, 2]), jnp.array([0.0, 0.0, 2.0]), 0.5, 10.0)
    d = minimum_image(R[:2] - anchors)
    np.testing.assert_allclose(stress_of(system_with((tether,), 3), R).stress,
                               d.T @ (-4.0 * d), atol=1e-12)
    depth = np.maximum(0.5 - R[:, 2], 0.0)  # 0.3, 0, 0.4
    W = stress_of(system_with((wall,), 3), R).stress
    np.testing.assert_allclose(W, np.diag([0.0, 0.0, -10.0 * np.sum(depth**2)]), atol=1e-12)


@pytest.fixture(scope="module")
def fluid_state():
    system, R = D.groot_warren_fluid(4.0, seed=3)
    idx, _ = D.host_neighbor_idx(R, 4.0, 1.3)
    return system, jax.jit(D.dpd(system)[0])(jax.random.key(1), R, idx), idx


def test_pure_fluid_stress_trace_is_the_pair_virial(fluid_state):
    system, state, idx = fluid_state
    pair = D.dpd_pair_forces(system.table, system.box, state.position, state.velocity,
                             system.species, idx, step_key(state.seed, state.step), system.dt)
    np.testing.assert_allclose(state.stress, pair.stress, rtol=1e-13)  # jit vs eager sum order
    assert float(jnp.trace(pair.stress)) == pytest.approx(float(pair.virial), rel=1e-13)
    np.testing.assert_allclose(pair.stress, pair.stress.T, atol=1e-12 * float(pair.virial))
    P = D.pressure_tensor(system, state)
    v = np.asarray(state.velocity)
    np.testing.assert_allclose(P, (v.T @ v + np.asarray(pair.stress)) / system.volume, rtol=1e-12)
    old = (np.sum(v * v) + float(pair.virial)) / (3 * system.volume)
    assert float(D.pressure(system, state)) == pytest.approx(old, rel=1e-13)
    obs = D.thermo(system, state)
    for name, (a, b) in zip(("pxx", "pyy", "pzz", "pxy", "pxz", "pyz"),
                            ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))):
        assert float(obs[name]) == float(P[a, b])


def test_rigid_body_internal_forces_leave_no_virial():
    """A body of mutually repelling beads: its internal pair virial is cancelled by the body term
    (and a body force, outside the virial, adds none); a tether on one bead then acts at the
    centre: W = (X − anchor) ⊗ F."""
    offsets = D.sphere_of_beads(20, 0.6)
    n = 20
    body = D.RigidSphere(jnp.arange(n), offsets, jnp.asarray(1.0), jnp.asarray(1.0),
                         jnp.asarray(1.0), jnp.asarray(1.0))
    centre = jnp.array([4.8, 0.1, 2.5])  # beads wrap across the boundary
    R = np.mod(np.asarray(centre[None, :] + offsets), BOX)
    table = D.PairTable(25.0, 4.5)
    plain = system_with(n=n, body=body, inv_mass=jnp.zeros(n), table=table,
                        external=D.ConstantForce([0.3, -2.0, 1.0]))
    state = stress_of(plain, R, body_centre=centre)
    idx, _ = D.host_neighbor_idx(R, BOX, 1.3)
    pair = D.dpd_pair_forces(table, BOX, state.position, state.velocity, plain.species, idx,
                             step_key(state.seed, state.step), plain.dt)
    assert float(jnp.max(jnp.abs(pair.stress))) > 1.0
    np.testing.assert_allclose(state.stress, 0.0, atol=1e-11 * float(jnp.max(jnp.abs(pair.stress))))
    anchor = np.array([[0.4, 0.5, 2.2]])
    tether = D.Tethers(jnp.array([3]), jnp.asarray(anchor), 7.0)
    state = stress_of(system_with((tether,), n, body, jnp.zeros(n), table), R, centre)
    f = -7.0 * minimum_image(R[3] - anchor[0])
    arm_x = minimum_image(np.asarray(centre) - anchor[0])
    np.testing.assert_allclose(state.stress, np.outer(arm_x, f), atol=1e-10)


def test_checkpoint_without_stress_still_loads(tmp_path):
    system, R = D.groot_warren_fluid(4.0, seed=8)
    straight = D.Simulation.start(system, jax.random.key(9), R, skin=0.5)
    first = D.Simulation.start(system, jax.random.key(9), R, skin=0.5)
    straight.run(20, thermo_every=10)
    first.run(10, thermo_every=10)
    first.save(tmp_path / "new.npz")
    z = dict(np.load(tmp_path / "new.npz"))
    assert "state.stress" in z and set(_flat_state(first.state)) >= {"stress", "virial"}
    del z["state.stress"]
    np.savez(tmp_path / "old.npz", **z)
    old = D.Simulation.load(tmp_path / "old.npz", system)
    assert bool(jnp.all(jnp.isnan(old.state.stress)))
    old.run(10, thermo_every=10)
    assert np.array_equal(old.state.position, straight.state.position)
    assert np.array_equal(old.state.stress, straight.state.stress)


def test_ideal_gas_of_dimers_has_the_molecular_pressure():
    """100 harmonic dimers with a = 0 (DPD thermostat only): the bond virial theorem
    ⟨r·∇U⟩ = 3k_BT per bond gives P = (dof − 3·n_bonds)k_BT/(3V) ≈ n_mol k_BT — half the
    pressure without the bond virial. dt = 0.01 and ω dt = 0.06 keep the Verlet bias ≪ 1 %."""
    box, m = 4.0, 100
    rng = np.random.default_rng(0)
    a = rng.uniform(0, box, (m, 3))
    R = jnp.asarray(np.concatenate([a, np.mod(a + 0.3 * rng.normal(size=(m, 3)), box)]))
    bonds = D.HarmonicBonds(jnp.asarray(np.stack([np.arange(m), np.arange(m, 2 * m)], 1)), 20.0, 0.5)
    system = D.DPDSystem(D.PairTable(0.0, 4.5), box=box, species=jnp.zeros(2 * m, jnp.int32),
                         inv_mass=jnp.ones(2 * m), dt=0.01, bonded=(bonds,))
    sim = D.Simulation.start(system, jax.random.key(1), R, skin=0.5)
    sim.run(500, thermo_every=50)
    rows = sim.run(4000, thermo_every=10)
    P, se = D.block_average([r["pressure"] for r in rows])
    T = np.mean([r["temperature"] for r in rows])
    expected = (system.dof - 3 * m) * T / (3 * box**3)
    assert abs(P - expected) < 4 * se + 0.01 * expected
    assert se < 0.05 * expected
