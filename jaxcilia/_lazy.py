"""Lazy package namespaces (PEP 562): a public name is imported from its module on first use.

`import jaxcilia` (and the CLI's `--help`) then costs no JAX, jax-md, numpyro or ArviZ import;
`jc.fit`, `from jaxcilia import msd` and `dir(jc)` work as before.
"""

import importlib


def attach(package: str, modules: dict[str, list[str]], submodules: tuple[str, ...] = ()):
    """`(__getattr__, __dir__, __all__)` for `package`.

    Arguments:
        package: the package's `__name__`.
        modules: relative module path (".params") → the names it defines that the package exports.
        submodules: subpackages/modules exported as attributes (`jc.analysis`).
    """
    where = {name: module for module, names in modules.items() for name in names}
    public = sorted([*where, *submodules])

    def __getattr__(name):
        if name in where:
            value = getattr(importlib.import_module(where[name], package), name)
        elif name in submodules:
            value = importlib.import_module(f".{name}", package)
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(importlib.import_module(package), name, value)  # later look-ups skip __getattr__
        return value

    def __dir__():
        return sorted({*public, *vars(importlib.import_module(package))})

    return __getattr__, __dir__, public
