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
from . import models
from .models.cantilever import (
    EI_eff_classical,
    EI_eff_rotary,
    base_angle_rad,
    deflection,
    k_classical,
    k_rotary,
    k_variable_EI,
    tip_deflection,
)
from .models.hydro import (
    added_mass_factor,
    cantilever_psd_fluid,
    cantilever_roots,
    fluid_damping_rate,
    omega_1,
    oseen_lamb_delta,
    oseen_lamb_xi,
    reynolds_number,
    rft_drag_per_length,
)
from .models.shell import EI_axoneme_pN_um2, k_cilium_shell, k_eff, p_inf_um, persistence_length_um
from .models.stochastic import (
    lorentzian_psd_hz,
    msd_inf_active,
    msd_inf_passive,
    msd_overdamped,
    msd_trapped,
    psd_trapped,
)
from . import analysis, inference, sharding, solvers
from .analysis import analyze_traces, fit_axis, fit_psd, msd, msd_batch, read_manifest, read_trace, write_manifest, write_trace
from .inference import Fit, fit, read_cohort
from .solvers import Detector, fit_msd_curve, quadrant_voltages, simulate_beam, simulate_tip
