"""Stochastic forward models: the trapped-tip Langevin SDE (eqs 2, 7), the stochastic
Euler–Bernoulli beam (eq 8), also with an OU-driven clamp, a QPD detector model, exact Lyapunov MSD(τ)
and gradient fits.
Names are imported on first use (`lazy_loader`, PEP 562)."""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(
    __name__,
    submod_attrs={
        "_detector": ["Detector", "ideal_quadrants", "low_pass", "quadrant_voltages", "quantise"],
        "_langevin": ["force_noise_intensity", "simulate_tip", "solve_tip_sde", "tip_msd", "tip_observable",
                       "tip_system"],
        "_linear": ["AbstractLinearSDE", "DenseLinearSDE", "ModalLinearSDE", "autocovariance", "msd", "simulate",
                     "sqrt_psd", "transition"],
        "_beam": ["BeamMatrices", "BeamModes", "beam_matrices", "beam_modes", "beam_msd", "beam_system",
                   "is_clamped", "simulate_beam", "tip_variance"],
        "_basal_drive": ["DrivenBeamSDE", "driven_beam_msd", "driven_beam_system", "driven_tip_variance",
                          "solve_driven_beam"],
        "_drag": ["DRAG_MODELS", "with_explicit_drag"],
        "_fit": ["MSDFit", "fit_msd_curve", "msd_curves"],
    },
)
