"""Run management: bit-identical resume, neighbour policies and overflow, outputs, float32."""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcilia.dpd as D
from jaxcilia.dpd._rng import step_key
from jaxcilia.errors import InputError

BOX = 4.0


def start(policy="cells", dtype=jnp.float64, capacity=1.2):
    system, R = D.groot_warren_fluid(BOX, dt=0.04, dtype=dtype, seed=8)
    return D.Simulation.start(system, jax.random.key(9), R, skin=0.5, policy=policy, capacity=capacity)


def test_checkpoint_resume_is_bit_identical(tmp_path):
    straight = start()
    straight.run(60, thermo_every=20)
    first = start()
    first.run(40, thermo_every=20)
    first.save(tmp_path / "ckpt.npz")
    with pytest.raises(InputError, match="exists"):
        first.save(tmp_path / "ckpt.npz")
    resumed = D.Simulation.load(tmp_path / "ckpt.npz", first.system)
    resumed.run(20, thermo_every=20)
    for name in ("position", "velocity", "force", "virial", "step"):
        assert np.array_equal(getattr(resumed.state, name), getattr(straight.state, name)), name


def test_load_rejects_a_mismatched_checkpoint(tmp_path):
    sim = start()
    sim.save(tmp_path / "c.npz")
    other, _ = D.groot_warren_fluid(5.0)
    with pytest.raises(InputError, match="particles"):
        D.Simulation.load(tmp_path / "c.npz", other)
    (tmp_path / "bad.npz").write_text("not a checkpoint")
    with pytest.raises(InputError, match="not a DPD checkpoint"):
        D.Simulation.load(tmp_path / "bad.npz", sim.system)


def test_host_neighbor_list_is_complete_and_widens():
    R = np.random.default_rng(2).uniform(0, BOX, (200, 3))
    idx, width = D.host_neighbor_idx(R, BOX, 1.4, width=3)
    assert width > 3
    d = R[:, None] - R[None]
    d -= BOX * np.round(d / BOX)
    near = (np.linalg.norm(d, axis=-1) < 1.4) & ~np.eye(200, dtype=bool)
    got = np.zeros_like(near)
    rows = np.repeat(np.arange(200), width)
    cols = np.asarray(idx).reshape(-1)
    got[rows[cols < 200], cols[cols < 200]] = True
    assert np.array_equal(got, near)


def test_jax_md_policy_with_overflow_matches_cells_policy():
    """jax_md.partition inside the loop; a list made too narrow overflows and is reallocated."""
    host = start()
    device = start(policy="jax-md")
    nb = device._neighbors
    device._neighbors = dataclasses.replace(nb, idx=nb.idx[:, :5], max_occupancy=5)
    host.run(10, thermo_every=10)
    device.run(10, thermo_every=10)
    assert device._neighbors.idx.shape[1] > 5
    np.testing.assert_allclose(device.state.position, host.state.position, atol=1e-8)


def test_trajectory_and_log_outputs(tmp_path):
    sim = start()
    path = tmp_path / "traj.xyz"
    sim.run(40, thermo_every=20, trajectory=path, type_names=["W"])
    frames = D.read_extxyz(path)
    assert [f["step"] for f in frames] == [20, 40]
    np.testing.assert_allclose(frames[-1]["pos"], sim.state.position, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(frames[-1]["lattice"], BOX * np.eye(3))
    assert set(frames[0]["species"]) == {"W"}
    with pytest.raises(InputError, match="exists"):
        sim.run(20, thermo_every=20, trajectory=path)
    sim.write_log(tmp_path / "thermo.csv")
    head = (tmp_path / "thermo.csv").read_text().splitlines()
    assert head[0].split(",") == ["step", "time", "temperature", "pressure", "energy", "pxx", "pyy",
                                  "pzz", "pxy", "pxz", "pyz", "momentum", "rebuilds"]
    assert len(head) == 1 + len(sim.log)
    with pytest.raises(InputError, match="multiple"):
        sim.run(30, thermo_every=20)


def test_float32_forces_and_run():
    system, R = D.groot_warren_fluid(BOX, seed=8)
    V = jax.random.normal(jax.random.key(0), R.shape)
    idx, _ = D.host_neighbor_idx(R, BOX, 1.5)
    pair_forces = eqx.filter_jit(D.dpd_pair_forces)
    f64 = pair_forces(system.table, BOX, R, V, system.species, idx, step_key(3, 4), 0.04)
    f32 = pair_forces(system.table.astype(jnp.float32), jnp.float32(BOX), R.astype(jnp.float32),
                            V.astype(jnp.float32), system.species, idx, step_key(3, 4), 0.04)
    assert f32.force.dtype == jnp.float32 and f32.virial.dtype == jnp.float64
    scale = float(jnp.max(jnp.abs(f64.force)))
    np.testing.assert_allclose(f32.force, f64.force, atol=1e-5 * scale)
    np.testing.assert_allclose(float(f32.virial), float(f64.virial), rtol=1e-5)
    sim, ref = start(dtype=jnp.float32), start()
    rows, ref_rows = sim.run(40, thermo_every=40), ref.run(40, thermo_every=40)
    assert sim.state.position.dtype == jnp.float32
    assert abs(rows[-1]["temperature"] - ref_rows[-1]["temperature"]) < 0.05
    assert rows[-1]["momentum"] < 1e-3


def test_record_keeps_frames_in_memory_like_run():
    rec, ref = start(), start()
    frames = rec.record(3, every=10)
    assert frames["position"].shape == (3, rec.system.n, 3)
    assert list(frames["step"]) == [10, 20, 30]
    np.testing.assert_allclose(frames["time"], [0.4, 0.8, 1.2])
    ref.run(30, thermo_every=10)
    assert np.array_equal(frames["position"][-1], ref.state.position)
    assert np.array_equal(frames["velocity"][-1], ref.state.velocity)
    assert [r["step"] for r in rec.log] == [10, 20, 30]


def test_record_keeps_every_step_observables_inside_the_compiled_loop():
    """keep=: the per-step series equals a Python loop over run(1) read from the state, and its
    block means are the log's; a user's callable comes back too; unknown names are refused."""
    rec, ref = start(), start()
    names = ("pxy", "pxz", "pyz")
    frames = rec.record(3, every=5, keep=names)
    assert all(frames[k].shape == (15,) for k in names)
    obs = jax.jit(lambda s: jnp.stack([D.thermo(ref.system, s)[k] for k in names]))
    loop = []
    for _ in range(15):
        ref.run(1, thermo_every=1)
        loop.append(np.asarray(obs(ref.state)))
    np.testing.assert_allclose(np.stack([frames[k] for k in names], axis=1), np.array(loop), rtol=1e-10, atol=1e-12)
    assert np.array_equal(frames["position"][-1], ref.state.position)
    for f, row in enumerate(rec.log):
        assert row["pxy"] == pytest.approx(frames["pxy"][5 * f:5 * f + 5].mean(), rel=1e-12)
    custom = start().record(2, every=4, keep={"vx0": lambda system, state: state.velocity[0, 0],
                                               "com": lambda system, state: jnp.mean(state.position, axis=0)})
    assert custom["vx0"].shape == (8,) and custom["com"].shape == (8, 3)
    assert custom["vx0"][-1] == custom["velocity"][-1, 0, 0]
    with pytest.raises(InputError, match="thermo columns"):
        start().record(1, every=2, keep=("no_such_column",))
    with pytest.raises(InputError, match="frame key"):
        start().record(1, every=2, keep={"position": lambda system, state: state.position})
