"""Closed-form mechanics: cantilever statics, orthotropic shells, hydrodynamics, trapped-object
statistics, and their composition on the parameter tree (`cilium`)."""

from . import cantilever, cilium, hydro, shell, stochastic
