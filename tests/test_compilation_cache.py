"""The persistent compilation cache of `jaxcilia.fit` and the CLI (`jaxcilia._cache`, docs/contract.md §8)."""

import os
import pathlib
import subprocess
import sys

from jaxcilia import _cache

ROOT = pathlib.Path(__file__).resolve().parent.parent


def test_cache_dir_override_off_and_platform_default(monkeypatch, tmp_path):
    monkeypatch.setenv("JAXCILIA_CACHE_DIR", str(tmp_path))
    assert _cache.cache_dir() == str(tmp_path)
    monkeypatch.setenv("JAXCILIA_CACHE_DIR", "")
    assert _cache.cache_dir() is None
    monkeypatch.delenv("JAXCILIA_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setattr(sys, "platform", "linux")
    assert _cache.cache_dir() == str(tmp_path / "xdg" / "jaxcilia" / "jax")
    monkeypatch.setattr(sys, "platform", "darwin")
    assert _cache.cache_dir() == os.path.join(os.path.expanduser("~"), "Library", "Caches", "jaxcilia", "jax")


CHILD = """
import sys, jax, jax.numpy as jnp
jax.jit(jnp.sin)(1.0)  # JAX decides here, without a cache folder, whether to use one
from jaxcilia import _cache
_cache.use_persistent_cache()
assert jax.config.jax_compilation_cache_dir == sys.argv[1], jax.config.jax_compilation_cache_dir
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)  # keep even this small executable
jax.jit(lambda x: jnp.cos(x) * 3.0)(2.0)
"""


def test_a_fit_process_keeps_its_executables_even_after_an_earlier_compile(tmp_path):
    """`use_persistent_cache` (called by `fit`) turns the cache on in a plain Python session, after
    JAX has already compiled without one: the executable lands in the folder."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION")}
    env.update(JAXCILIA_CACHE_DIR=str(tmp_path / "c"), PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu")
    subprocess.run([sys.executable, "-c", CHILD, str(tmp_path / "c")], env=env, check=True, timeout=120)
    assert any((tmp_path / "c").iterdir())


def test_the_embedding_programs_cache_is_kept(monkeypatch):
    """Without `JAXCILIA_CACHE_DIR` a cache the program chose (here the test suite's) stays."""
    import jax

    monkeypatch.delenv("JAXCILIA_CACHE_DIR", raising=False)
    chosen = jax.config.jax_compilation_cache_dir
    assert chosen
    _cache.use_persistent_cache()
    assert jax.config.jax_compilation_cache_dir == chosen


EXPORT_CHILD = """
import functools, sys, jax, jax.numpy as jnp, numpy as np
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", sys.argv[1])
from jaxcilia import _cache
exports = []
export = jax.export.export
jax.export.export = lambda *a, **k: exports.append(1) or export(*a, **k)

@functools.partial(_cache.exported_jit, static_argnames=("power",))
def step(state, x, *, power):
    return {"sum": state["sum"] + jnp.sin(x) ** power, "n": state["n"] + 1}, jnp.cumsum(x)

x = jnp.linspace(0.0, 3.0, 7)
out = step({"sum": jnp.zeros(7), "n": jnp.asarray(0)}, x, power=int(sys.argv[2]))
ref = step.traced({"sum": jnp.zeros(7), "n": jnp.asarray(0)}, x, power=int(sys.argv[2]))
assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(out), jax.tree.leaves(ref)))
print(len(exports), np.asarray(out[0]["sum"]).tobytes().hex())
"""


def _export_child(folder, power: int) -> tuple[int, str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", EXPORT_CHILD, str(folder), str(power)], env=env, check=True,
                         timeout=120, capture_output=True, text=True).stdout.split()
    return int(out[0]), out[1]


def test_an_exported_program_is_stored_reused_by_a_new_process_and_replaced_when_unreadable(tmp_path):
    """`exported_jit` stores the program beside the compilation cache: a new process reads it
    (exports nothing) and gets the traced jit's bits; another static argument exports its own
    program; a corrupt file is exported again and replaced."""
    folder = tmp_path / "c"
    first = _export_child(folder, 2)
    assert first[0] == 1
    stored = list((folder / _cache.EXPORT_FOLDER).iterdir())
    assert len(stored) == 1
    assert _export_child(folder, 2) == (0, first[1])
    assert _export_child(folder, 3)[0] == 1
    assert len(list((folder / _cache.EXPORT_FOLDER).iterdir())) == 2
    stored[0].write_bytes(b"not a program")
    assert _export_child(folder, 2) == (1, first[1])
    assert _export_child(folder, 2) == (0, first[1])


def test_the_program_key_changes_with_everything_that_changes_the_program(monkeypatch):
    """Function, static settings (a model's `dense_mass` too), shapes, dtypes, weak types, the
    pytree, the trace configuration and the source each change `program_key`."""
    import jax

    from jaxcilia.inference import sampler
    from jaxcilia.inference.model import ModelSettings
    from jaxcilia.inference.noise import FixedFraction

    tree = jax.tree.structure(({"a": 0},))
    avals = (((3,), "float64", False),)
    key = sampler.ModelKey(ModelSettings(), 2)
    base = _cache.program_key("f", tree, avals, {"key": key})
    changed = [
        _cache.program_key("g", tree, avals, {"key": key}),
        _cache.program_key("f", jax.tree.structure(({"b": 0},)), avals, {"key": key}),
        _cache.program_key("f", tree, (((4,), "float64", False),), {"key": key}),
        _cache.program_key("f", tree, (((3,), "float32", False),), {"key": key}),
        _cache.program_key("f", tree, (((3,), "float64", True),), {"key": key}),
        _cache.program_key("f", tree, avals, {"key": sampler.ModelKey(ModelSettings(), 3)}),
        _cache.program_key("f", tree, avals, {"key": sampler.ModelKey(ModelSettings(noise=FixedFraction(0.2)), 2)}),
    ]
    with jax.numpy_dtype_promotion("standard"):
        changed.append(_cache.program_key("f", tree, avals, {"key": key}))
    monkeypatch.setattr(sampler.ModelKey, "dense_mass", True)
    changed.append(_cache.program_key("f", tree, avals, {"key": key}))
    monkeypatch.setattr(sampler.ModelKey, "dense_mass", False)
    monkeypatch.setattr(_cache, "_SOURCE", ["another source"])
    changed.append(_cache.program_key("f", tree, avals, {"key": key}))
    monkeypatch.undo()
    assert _cache.program_key("f", tree, avals, {"key": key}) == base
    assert len({base, *changed}) == len(changed) + 1


def test_the_exported_sampler_draws_the_traced_samplers_bits():
    """NUTS's exported steps (initial points, init, a block of iterations) give the same bits as
    the traced jit on the bundled cohort."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxcilia import Cilium
    from jaxcilia.inference import posterior, sampler
    from jaxcilia.inference.cohort import MIN_PER_GROUP_FIT, read_cohort
    from jaxcilia.inference.model import ModelSettings

    cohort = read_cohort(ROOT / "data" / "synthetic_cohort.csv", "untreated", min_per_group=MIN_PER_GROUP_FIT)
    settings = ModelSettings()
    key = sampler.ModelKey(settings, len(cohort.groups))
    data = {**posterior._model_inputs(cohort, settings), "base": cohort.physics(Cilium()),
            "msd_obs_um2": jnp.asarray(cohort.msd_inf_um2)}
    static = dict(key=key, warmup=20, target_accept=0.9)
    rng, keys = jax.random.PRNGKey(3), jax.random.split(jax.random.PRNGKey(4), 2)
    same = lambda a, b: all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True))
    with jax.numpy_dtype_promotion("standard"):
        z0 = sampler.initial_points(rng, data, key=key, chains=2)
        assert same(z0, sampler.initial_points.traced(rng, data, key=key, chains=2))
        one = jax.tree.map(lambda v: v[0], z0)
        assert same(sampler._warm_start(one, data, key=key), sampler._warm_start.traced(one, data, key=key))
        z0, inverse_mass = sampler.warm_starts(z0, data, key=key)
        state = sampler._init(keys, z0, inverse_mass, data, **static)
        assert same(state, sampler._init.traced(keys, z0, inverse_mass, data, **static))
        copy = jax.tree.map(jnp.copy, state)
        exported, traced = sampler._advance(state, data, **static), sampler._advance.traced(copy, data, **static)
    assert same(exported, traced)
