"""jaxcilia: cilium mechanics from the Brownian motion of an optically trapped tip, in JAX.

Every public name is imported on first use (PEP 562, through `lazy_loader`): `import jaxcilia` and the
CLI's `--help` load no JAX, jax-md, numpyro or ArviZ. Each module that computes turns on
float64 (`_x64`) before any array is made.

The top level holds what a user needs, each name meaning one thing: the parameter tree
(`Cilium` and its parts), the trace files (`read_trace`, `write_trace`), the analysis (`msd`,
`MSD`, `analyze_traces`, `calibrate`), the population fit (`read_cohort`, `fit`, `Fit`), the
simulations (`simulate_tip`, `simulate_beam`) and the subpackages. The closed forms live in
`jaxcilia.models.<module>` (e.g. `jaxcilia.models.stochastic.msd_inf_passive`); names the top level
exported before keep working there with a DeprecationWarning naming their home (`_MOVED`).
"""

import sys

import lazy_loader

if "jax" in sys.modules:  # JAX already running: float64 now, as the modules would on import
    from . import _x64  # noqa: F401

_exports, __dir__, __all__ = lazy_loader.attach(
    __name__,
    submod_attrs={
        "params": ["BasalBody", "Cilium", "Fluid", "Geometry", "ShellMaterial", "Trap"],
        "analysis": ["MSD", "analyze_traces", "calibrate", "msd"],
        "traces": ["read_trace", "write_trace"],
        "inference": ["Fit", "fit", "read_cohort"],
        "solvers": ["simulate_beam", "simulate_tip"],
    },
    submodules=["analysis", "cgmodel", "inference", "lammps", "models", "params", "report", "sharding", "solvers",
                "traces", "units"],
)

# Names the top level exported before issue 15, each kept working (with a DeprecationWarning) at its home.
_MOVED = {
    **dict.fromkeys(["check", "from_unconstrained", "to_unconstrained"], "params"),
    **dict.fromkeys(["EI_eff_classical", "EI_eff_rotary", "base_angle_rad", "deflection", "k_classical", "k_rotary",
                     "k_variable_EI", "tip_deflection"], "models.cantilever"),
    **dict.fromkeys(["added_mass_factor", "cantilever_psd_fluid", "cantilever_roots", "fluid_damping_rate", "omega_1",
                     "oseen_lamb_delta", "oseen_lamb_xi", "reynolds_number", "rft_drag_per_length"], "models.hydro"),
    **dict.fromkeys(["EI_axoneme_pN_um2", "k_cilium_shell", "k_eff", "p_inf_um", "persistence_length_um"],
                    "models.shell"),
    **dict.fromkeys(["lorentzian_psd_hz", "msd_inf_active", "msd_inf_passive", "msd_overdamped", "msd_trapped",
                     "psd_trapped"], "models.stochastic"),
    **dict.fromkeys(["fit_axis", "fit_psd", "msd_batch"], "analysis"),
    **dict.fromkeys(["read_manifest", "write_manifest"], "traces"),
    **dict.fromkeys(["Detector", "fit_msd_curve", "quadrant_voltages"], "solvers"),
}


def __getattr__(name):
    if name == "__version__":  # read on demand: importlib.metadata costs more than the rest of `import jaxcilia`
        from importlib.metadata import PackageNotFoundError, version

        try:
            return version("jaxcilia")
        except PackageNotFoundError:  # a source tree that was never installed
            return "0+unknown"
    if name in _MOVED:
        import importlib
        import warnings

        home = f"{__name__}.{_MOVED[name]}"
        warnings.warn(f"jaxcilia.{name} is deprecated: use {home}.{name}", DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module(home), name)
    return _exports(name)
