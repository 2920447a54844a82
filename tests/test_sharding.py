"""Scale-out through jax.sharding: two forced host devices give the single-device numbers (issue 8)."""

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent

SCRIPT = r"""
import json, sys
import jax
jax.config.update("jax_compilation_cache_dir", sys.argv[1])
import numpy as np
import jaxcilia as jc
rng = np.random.default_rng(0)
traces = [rng.standard_normal((n, 2)) for n in (300, 451, 512, 1000, 77, 640)]
msd = [m.tolist() for m in jc.analysis.msd_batch(traces)]
paths = jc.simulate_tip(jc.Cilium(), jax.random.PRNGKey(1), 2000, n_traces=4)
f = jc.fit(sys.argv[2], chains=4, warmup=60, samples=60, compare=False, progress_bar=False)
events = []
record = lambda name, *_, **__: events.append(name)
jax.monitoring.register_event_listener(record)
jax.monitoring.register_event_duration_secs_listener(record)
jc.analysis.msd_batch(traces)
jc.simulate_tip(jc.Cilium(), jax.random.PRNGKey(2), 2000, n_traces=4)
jc.fit(sys.argv[2], chains=4, warmup=60, samples=60, compare=False, progress_bar=False, seed=1)
repeat = [e for e in events if "compil" in e or "trace" in e]  # before the summary's own first calls
print(json.dumps({"devices": jax.device_count(), "msd": msd, "paths": np.asarray(paths).tolist(),
                  "summary_csv": f.summary().to_csv(index=False),
                  "repeat_compiles": repeat,
                  "divisor_mesh": [jc.sharding.divisor_mesh(n).devices.size for n in (1, 3, 4, 6)]}))
"""


def _run(devices: int) -> dict:
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}")
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(ROOT / ".jax_cache"), str(ROOT / "data" / "synthetic_cohort.csv")],
        env=env, capture_output=True, text=True, check=True, timeout=900,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def one_and_two():
    return _run(1), _run(2)


def test_two_devices_are_used(one_and_two):
    one, two = one_and_two
    assert (one["devices"], two["devices"]) == (1, 2)
    # a batch (e.g. 3 chains) goes over as many devices as divide it
    assert (one["divisor_mesh"], two["divisor_mesh"]) == ([1, 1, 1, 1], [1, 1, 2, 2])


def test_repeated_calls_compile_nothing_on_any_device_count(one_and_two):
    """A second MSD batch, simulation and fit of the same shapes trace and compile nothing, on one
    device or split over two (an eager `shard_map` would compile again at every call)."""
    for run in one_and_two:
        assert run["repeat_compiles"] == [], run["devices"]


def test_batch_msd_identical_across_device_counts(one_and_two):
    one, two = one_and_two
    for a, b in zip(one["msd"], two["msd"], strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-15)


def test_simulated_paths_identical_across_device_counts(one_and_two):
    one, two = one_and_two
    # each path draws from its own key, so the split over devices cannot change a number
    np.testing.assert_array_equal(np.array(two["paths"]), np.array(one["paths"]))


def test_summary_csv_identical_across_device_counts(one_and_two):
    """Issue 8 item 4: the same seed and cohort give the same summary.csv, byte for byte, on one
    device and on two (the four chains spread two per device)."""
    one, two = one_and_two
    assert "k_T_pN_per_um" in one["summary_csv"]
    assert two["summary_csv"] == one["summary_csv"]


def test_shard_batch_rejects_a_ragged_axis():
    import jax.numpy as jnp

    from jaxcilia.sharding import batch_mesh, shard_batch

    mesh = batch_mesh()
    assert shard_batch(jnp.ones((3, 2)), mesh).shape == (3, 2)
    if mesh.devices.size > 1:
        with pytest.raises(ValueError, match="multiple"):
            shard_batch(jnp.ones((mesh.devices.size + 1, 2)), mesh)



def test_importing_jaxcilia_leaves_the_device_count_open():
    """`import jaxcilia` starts no JAX backend, so a user can still choose the host device count
    afterwards; the console entry point (`__main__.run`) gives one host device per core before
    the CLI starts, unless XLA_FLAGS sets the count."""
    script = (
        "import jaxcilia, numpyro, jax; numpyro.set_host_device_count(3); print(jax.device_count());"
        "import jaxcilia.__main__ as m; print(m.host_cores())"
    )
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"} | {"JAX_PLATFORMS": "cpu"}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split()[0] == "3"
    cores = int(out.stdout.split()[1])
    # the CLI replaced by a stub that reports the device count it finds
    entry = (
        "import sys, types, jax; import jaxcilia.__main__ as m;"
        "sys.modules['jaxcilia.cli'] = types.SimpleNamespace(main=lambda: print(jax.device_count()) or 0);"
        "sys.exit(m.run())"
    )
    out = subprocess.run([sys.executable, "-c", entry], env=env, capture_output=True, text=True, check=True)
    assert int(out.stdout) == cores
    env["XLA_FLAGS"] = "--xla_force_host_platform_device_count=1"
    out = subprocess.run([sys.executable, "-c", entry], env=env, capture_output=True, text=True, check=True)
    assert int(out.stdout) == 1
