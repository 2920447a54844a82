"""Where JAX's persistent compilation cache lives, so that a second fit in a new process loads
its executables instead of compiling them (docs/contract.md §4, "Compilation cache").

`cache_dir()` is `$JAXCILIA_CACHE_DIR`, else `jaxcilia/jax` under the platform's user cache
folder (`$XDG_CACHE_HOME` or `~/.cache` on Linux, `~/Library/Caches` on macOS, `%LOCALAPPDATA%`
on Windows); `JAXCILIA_CACHE_DIR=""` turns the cache off. No JAX import here: the CLI reads it
before deciding whether a command needs JAX.
"""

import os
import sys

MIN_COMPILE_S = 0.5
"""Executables that took less than this to compile are not cached (loading them costs as much)."""


def cache_dir() -> str | None:
    """The cache folder (module docstring); None when `JAXCILIA_CACHE_DIR` is set empty."""
    override = os.environ.get("JAXCILIA_CACHE_DIR")
    if override is not None:
        return override or None
    home = os.path.expanduser("~")
    if sys.platform == "darwin":
        base = os.path.join(home, "Library", "Caches")
    elif os.name == "nt":
        base = os.environ.get("LOCALAPPDATA") or os.path.join(home, "AppData", "Local")
    else:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(home, ".cache")
    return os.path.join(base, "jaxcilia", "jax")


def use_persistent_cache() -> None:
    """Point JAX's persistent compilation cache at `cache_dir()`, unless the program chose a
    cache already (and `JAXCILIA_CACHE_DIR` does not override it) or the cache is turned off."""
    import jax

    if os.environ.get("JAXCILIA_CACHE_DIR") is None and jax.config.jax_compilation_cache_dir:
        return  # the embedding program (e.g. the test suite) chose a cache
    folder = cache_dir()
    if folder is None or folder == jax.config.jax_compilation_cache_dir:
        return
    from jax.experimental.compilation_cache import compilation_cache

    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)
    compilation_cache.reset_cache()  # JAX decides once whether to use a cache: ask it again
