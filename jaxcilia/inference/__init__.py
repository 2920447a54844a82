"""Population inference: closed-form forward model of MSD∞(L), least squares, numpyro/NUTS
posteriors, diagnostics and PSIS-LOO model comparison (docs/science.md §1.4–1.5, §8)."""

from .cohort import Cohort, read_cohort
from .fitting import Fit, fit
from .model import PRIORS, ModelSettings, cohort_model
from .population import VARIANTS, Variant, get_variant, msd_inf

__all__ = [
    "Cohort", "Fit", "ModelSettings", "PRIORS", "VARIANTS", "Variant",
    "cohort_model", "fit", "get_variant", "msd_inf", "read_cohort",
]
