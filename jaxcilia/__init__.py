"""jaxcilia: cilium mechanics from the Brownian motion of an optically trapped tip, in JAX."""

from . import _x64  # noqa: F401
from . import units
from .params import (
    BasalBody,
    Cilium,
    Fluid,
    Geometry,
    ShellMaterial,
    Trap,
    check,
    from_unconstrained,
    to_unconstrained,
)
