"""Where JAX's persistent compilation cache lives, so that a second fit in a new process loads
its executables instead of compiling them (docs/contract.md §4, "Compilation cache").

`cache_dir()` is `$JAXCILIA_CACHE_DIR`, else `jaxcilia/jax` under the platform's user cache
folder (`$XDG_CACHE_HOME` or `~/.cache` on Linux, `~/Library/Caches` on macOS, `%LOCALAPPDATA%`
on Windows); `JAXCILIA_CACHE_DIR=""` turns the cache off. No JAX import here: the CLI reads it
before deciding whether a command needs JAX.
"""

import os
import sys
import weakref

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


EXPORT_FOLDER = "jaxcilia-exported"
"""Subfolder of the compilation cache that holds the serialized programs of `exported_jit`."""
TRACED_LIBRARIES = ("jax", "jaxlib", "numpyro", "equinox")
"""The libraries whose code a jaxcilia program traces: their versions are part of its key."""


class exported_jit:
    """`jax.jit(fn, static_argnames=..., donate_argnums=...)` whose traced and lowered program is
    kept between processes with `jax.export`, next to the persistent compilation cache
    (`<jax_compilation_cache_dir>/jaxcilia-exported/`), so that a new process neither traces nor
    lowers `fn` again: it reads the StableHLO, and the compilation cache gives its executable.

    A stored program is used only for the same `program_key`: the function, its static arguments
    (their `repr`), the shapes, dtypes and weak types of the array arguments and their pytree,
    the devices, every configuration value JAX traces under, the versions of jaxcilia and of
    `TRACED_LIBRARIES` and a hash of jaxcilia's whole source, so a changed model, setting or
    code exports afresh. An unreadable file is exported again and replaced (atomically). The
    traced jit stays `traced`; every eager call runs the exported program (bit-identical to
    it), a call under a trace (tracers) the traced one. Positional arguments are the arrays, keyword
    arguments the static ones; `donate_argnums` donates those positional arguments.
    """

    def __init__(self, fn=None, *, static_argnames=(), donate_argnums=()):
        import functools

        import jax

        self.traced = jax.jit(fn, static_argnames=static_argnames, donate_argnums=donate_argnums)
        self.static_argnames = frozenset(static_argnames)
        self.donate_argnums = (donate_argnums,) if isinstance(donate_argnums, int) else tuple(donate_argnums)
        self._programs = {}
        functools.update_wrapper(self, fn)

    def __call__(self, *args, **static):
        import jax

        if not self.static_argnames.issuperset(static):
            raise TypeError(f"{self.__qualname__}: keyword arguments are its static ones {sorted(self.static_argnames)}")
        leaves, in_tree = jax.tree.flatten(args)
        if any(isinstance(leaf, jax.core.Tracer) for leaf in leaves):
            return self.traced(*args, **static)
        avals = tuple(_aval(leaf) for leaf in leaves)
        memo = (in_tree, avals, tuple(sorted(static.items())), _trace_config())
        program = self._programs.get(memo)
        if program is None:
            program = self._programs[memo] = self._program(args, in_tree, avals, static)
        call, out_tree = program
        return jax.tree.unflatten(out_tree, call(*leaves))

    def _program(self, args, in_tree, avals, static):
        """(the jitted call of the exported program, its output pytree): read from the cache
        folder when stored there for this `program_key`, else exported (and stored)."""
        import pickle

        import jax
        import numpy as np

        path, stored = _export_path(program_key(f"{self.__module__}.{self.__qualname__}", in_tree, avals, static)), None
        if path is not None and os.path.exists(path):
            try:
                with open(path, "rb") as f:
                    blob, out_tree = pickle.load(f)
                stored = jax.export.deserialize(bytearray(blob))
                if [(tuple(a.shape), str(a.dtype)) for a in stored.in_avals] != [a[:2] for a in avals]:
                        stored = None  # (the key holds the weak types, which serialization drops)
            except Exception:  # noqa: BLE001 — unreadable or from another format: export again
                stored = None
        if stored is None:
            trees = []

            def flat(*leaves):
                out = self.traced(*jax.tree.unflatten(in_tree, leaves), **static)
                trees.append(jax.tree.structure(out))
                return jax.tree.leaves(out)

            stored = jax.export.export(jax.jit(flat))(*(jax.ShapeDtypeStruct(*a[:2], weak_type=a[2]) for a in avals))
            out_tree = trees[0]
            if path is not None:
                _write_atomic(path, pickle.dumps((bytes(stored.serialize()), out_tree)))
        starts = np.cumsum([0, *(len(jax.tree.leaves(a)) for a in args)])
        donated = tuple(j for i in self.donate_argnums for j in range(starts[i], starts[i + 1]))
        return _on_devices(jax.jit(stored.call, donate_argnums=donated), stored.nr_devices, donated), out_tree


def _on_devices(call, count: int, donated: tuple):
    """`call` with every argument not already on this process's first `count` devices copied
    there, replicated: an exported program runs in a context of as many devices as it was
    exported for (a traced jit takes them from its `shard_map` mesh, `sharding.divisor_mesh`).
    The copy of a live array is kept for its next call, unless its position is `donated`."""
    import jax
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    if count == 1:
        return call
    devices = jax.local_devices()[:count]
    everywhere, wanted = NamedSharding(Mesh(devices, ("devices",)), PartitionSpec()), set(devices)

    def place(leaf, keep: bool):
        if getattr(leaf, "sharding", None) is not None and leaf.sharding.device_set == wanted:
            return leaf
        held = _PLACED.get((id(leaf), count))
        if held is not None and held[0]() is leaf:
            return held[1]
        copy = jax.device_put(leaf, everywhere)
        if keep and isinstance(leaf, jax.Array):  # the same data (a fit's cohort) is passed at every NUTS block
            _PLACED[id(leaf), count] = (weakref.ref(leaf, lambda _, k=(id(leaf), count): _PLACED.pop(k, None)), copy)
        return copy

    return lambda *leaves: call(*(place(leaf, i not in donated) for i, leaf in enumerate(leaves)))


_PLACED = {}
"""(id(array), device count) → (a weak reference to it, its copy on an exported program's devices), while it lives."""


def _aval(leaf) -> tuple:
    import jax

    aval = jax.typeof(leaf)
    return tuple(aval.shape), str(aval.dtype), bool(aval.weak_type)


def _trace_config() -> str:
    """Every JAX configuration value that tracing depends on (its trace context), by name."""
    from jax._src import config

    return repr(sorted((name, repr(value)) for name, value in zip(config.trace_context_names(), config.trace_context())
                       if name.startswith("jax_")))


def program_key(name: str, in_tree, avals: tuple, static: dict) -> str:
    """The sha256 of everything that changes an exported program (`exported_jit`)."""
    import hashlib

    import jax

    devices = [(d.platform, d.device_kind) for d in jax.local_devices()]
    text = repr((name, str(in_tree), avals, sorted((k, repr(v)) for k, v in static.items()), devices,
                 jax.process_count(), _trace_config(), _source_identity()))
    return hashlib.sha256(text.encode()).hexdigest()


_SOURCE = []


def _source_identity() -> str:
    """jaxcilia's and `TRACED_LIBRARIES`' versions and a hash of every jaxcilia source file (once
    per process)."""
    if not _SOURCE:
        import hashlib
        import importlib.metadata
        import pathlib

        root = pathlib.Path(__file__).resolve().parent
        digest = hashlib.sha256()
        for path in sorted(root.rglob("*.py")):
            digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
        versions = []
        for lib in ("jaxcilia", *TRACED_LIBRARIES):
            try:
                versions.append((lib, importlib.metadata.version(lib)))
            except importlib.metadata.PackageNotFoundError:
                versions.append((lib, None))
        _SOURCE.append(f"{versions}:{digest.hexdigest()}")
    return _SOURCE[0]


def _export_path(key: str) -> str | None:
    """Where the program of `key` is kept: beside JAX's compilation cache, or None without one."""
    import jax

    folder = jax.config.jax_compilation_cache_dir
    return os.path.join(folder, EXPORT_FOLDER, f"{key}.export") if folder else None


def _write_atomic(path: str, blob: bytes) -> None:
    """Write `blob` to `path` through a temporary file in its folder, so that a reader never sees
    part of it; concurrent writers of one key write the same program and the last rename wins.
    Unlike `_io.atomic_file` (an output's, locked) a cache that cannot be written is skipped."""
    import tempfile

    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), suffix=".tmp")
    except OSError:
        return
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(blob)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; the cache's other files have the user's usual mode
        os.replace(tmp, path)
    except OSError:
        os.unlink(tmp)
