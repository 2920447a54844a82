"""Test settings: CPU, float64, strict dtype and rank promotion, checked array shapes, persistent compilation cache,
compiled executables released after each test file.

The jaxtyping annotations of the science core (`CHECKED`) are checked at every call by beartype,
installed as an import hook before any test imports jaxcilia (under jit/vmap: once, at trace time);
`JAXCILIA_TYPECHECK=0` leaves them unchecked.
"""

import gc
import os
import pathlib

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")

import jaxtyping  # noqa: E402
import pytest  # noqa: E402

# Not `jaxcilia.params`: its fields pass through converters (unchecked by jaxtyping) and a bad value must reach
# `__check_init__`, which gives the user's ValueError naming the field.
CHECKED = ["jaxcilia.models", "jaxcilia.analysis._msd", "jaxcilia.solvers._linear"]
if os.environ.get("JAXCILIA_TYPECHECK", "1") != "0":  # JAXCILIA_TYPECHECK=0: unchecked (to time the checks)
    jaxtyping.install_import_hook(CHECKED, "beartype.beartype(conf=beartype.BeartypeConf(is_pep484_tower=True))")
jax.config.update(
    "jax_compilation_cache_dir", str(pathlib.Path(__file__).resolve().parent.parent / ".jax_cache")
)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)


@pytest.fixture(autouse=True, scope="module")
def _release_executables():
    """Drop JAX's compiled executables after each test file. Every XLA:CPU executable holds about
    six memory mappings until it is freed, and a pytest-xdist worker that keeps the executables of
    hundreds of files reaches Linux's `vm.max_map_count` (65,530): LLVM then aborts the worker
    mid-compile (`Fatal Python error: Aborted` in `executable.serialize()`). Executables a later
    file needs again come back from the persistent cache."""
    yield
    jax.clear_caches()
    gc.collect()


def pytest_unconfigure(config):
    """Drop hypothesis's garbage-collection timer from `gc.callbacks` when the session ends. Left
    there, it runs while the interpreter shuts down, after its module's globals have been cleared,
    and each collection then prints `TypeError: 'NoneType' object is not callable` from
    `gc_callback`: the traceback that ended the `make test` log."""
    import gc

    gc.callbacks[:] = [cb for cb in gc.callbacks if not getattr(cb, "__module__", "").startswith("hypothesis.")]
