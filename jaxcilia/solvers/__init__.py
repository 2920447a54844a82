"""Stochastic forward models: the trapped-tip Langevin SDE (eqs 2, 7), the stochastic
Euler–Bernoulli beam (eq 8), also with an OU-driven clamp, a QPD detector model, exact Lyapunov MSD(τ)
and gradient fits."""

from ._detector import Detector, ideal_quadrants, low_pass, quadrant_voltages, quantise
from ._langevin import force_noise_intensity, simulate_tip, solve_tip_sde, tip_msd, tip_observable, tip_system
from ._linear import (
    AbstractLinearSDE,
    DenseLinearSDE,
    ModalLinearSDE,
    autocovariance,
    msd,
    simulate,
    sqrt_psd,
    transition,
)
from ._beam import (
    BeamMatrices,
    BeamModes,
    beam_matrices,
    beam_modes,
    beam_msd,
    beam_system,
    is_clamped,
    simulate_beam,
    tip_variance,
)
from ._basal_drive import DrivenBeamSDE, driven_beam_msd, driven_beam_system, driven_tip_variance, solve_driven_beam
from ._drag import DRAG_MODELS, corner_frequency_hz, oseen_lamb_drag_per_length, with_explicit_drag
from ._fit import MSDFit, fit_msd_curve, msd_curves
