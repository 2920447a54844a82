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
