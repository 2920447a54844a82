"""Population inference: closed-form forward model of MSD∞(L), least squares, numpyro/NUTS
posteriors, diagnostics and PSIS-LOO model comparison (SPEC §1.4–5).
Names are imported on first use (`jaxcilia._lazy`)."""

from .._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        ".cohort": ["Cohort", "read_cohort"],
        ".fitting": ["Fit", "fit"],
        ".model": ["PRIORS", "ModelSettings", "cohort_model"],
        ".population": ["VARIANTS", "Variant", "get_variant", "msd_inf"],
        ".quantities": ["CiliumStiffness", "Contrasts"],
    },
)
