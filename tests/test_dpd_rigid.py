"""Rigid sphere of beads: exact kinematics, and its own thermostat's temperature in a DPD bath."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.linalg import expm

import jaxcilia.dpd as D
from jaxcilia.dpd._rigid import rodrigues


def test_rodrigues_is_the_matrix_exponential():
    for phi in (np.array([0.3, -1.2, 2.0]), np.array([1e-9, 0.0, 2e-9])):
        k = np.array([[0, -phi[2], phi[1]], [phi[2], 0, -phi[0]], [-phi[1], phi[0], 0]])
        np.testing.assert_allclose(rodrigues(jnp.asarray(phi)), expm(k), atol=1e-14)


def test_sphere_of_beads_geometry():
    b = np.asarray(D.sphere_of_beads(60, 1.5))
    np.testing.assert_allclose(b.mean(axis=0), 0.0, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(b, axis=1), 1.5, atol=1e-2)
    inertia = np.sum(b * b) * np.eye(3) - b.T @ b
    assert np.ptp(np.linalg.eigvalsh(inertia)) < 0.03 * np.trace(inertia) / 3


@pytest.fixture(scope="module")
def sphere_run():
    """Body at k_BT_b = 2, pinned by a tether on one bead, in a k_BT = 1 bath it does not touch."""
    box = 4.0
    fluid, R = D.groot_warren_fluid(box, dt=0.02, seed=6)
    offsets = D.sphere_of_beads(30, 0.8)
    n = fluid.n + offsets.shape[0]
    members = jnp.arange(fluid.n, n)
    centre = jnp.full(3, box / 2)
    R = jnp.concatenate([R, centre[None, :] + offsets])
    species = jnp.concatenate([fluid.species, jnp.ones(offsets.shape[0], jnp.int32)])
    table = D.PairTable([[25.0, 0.0], [0.0, 25.0]], [[4.5, 0.0], [0.0, 4.5]])
    body = D.RigidSphere(members, offsets, jnp.asarray(1.0), jnp.asarray(2.0), jnp.asarray(20.0),
                         jnp.asarray(10.0))
    tether = D.Tethers(members[:1], (centre[None, :] + offsets)[:1], 5.0)
    inv_mass = jnp.where(jnp.arange(n) < fluid.n, 1.0, 0.0)
    system = D.DPDSystem(table, box=box, species=species, inv_mass=inv_mass, dt=0.02, body=body,
                         bonded=(tether,))
    sim = D.Simulation.start(system, jax.random.key(7), R, skin=0.6, body_centre=centre)
    sim.run(500, thermo_every=500)
    disp = system.space()[0]
    rows, energy = [], []
    for _ in range(150):
        rows += sim.run(20, thermo_every=20)
        energy.append(float(tether(sim.state.position, disp)))
    return sim, rows, offsets, np.array(energy)


def _block_se(x, n_blocks=10):
    b = np.asarray(x)[: len(x) // n_blocks * n_blocks].reshape(n_blocks, -1).mean(axis=1)
    return b.std(ddof=1) / np.sqrt(n_blocks)


def test_body_moves_rigidly(sphere_run):
    sim, _, offsets, _ = sphere_run
    x = sim.state.position[sim.system.body.members]
    disp = jax.vmap(jax.vmap(sim.system.space()[0], (None, 0)), (0, None))
    d = jnp.linalg.norm(disp(x, x), axis=-1)
    d0 = jnp.linalg.norm(offsets[:, None] - offsets[None], axis=-1)
    assert float(jnp.max(jnp.abs(d - d0))) < 1e-10
    q = sim.state.body.rotation
    np.testing.assert_allclose(q @ q.T, np.eye(3), atol=1e-12)


def test_body_temperature_is_its_own_thermostats(sphere_run):
    """Kinetic temperature = k_BT_b; the tether's energy obeys equipartition, ⟨U⟩ = (3/2)k_BT_b."""
    _, rows, _, energy = sphere_run
    Tb = np.array([r["body_temperature"] for r in rows])
    T = np.array([r["temperature"] for r in rows])
    assert abs(Tb.mean() - 2.0) < 4 * _block_se(Tb)
    assert abs(energy.mean() - 3.0) < 4 * _block_se(energy)
    assert abs(T.mean() - 1.0) < 0.03
