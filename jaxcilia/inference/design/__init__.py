"""Study design: what a planned cohort can identify, before anyone traps a cilium (docs/science.md §9).

A planned study (`Design`) — groups with their cilia counts and assumed true values, a length
distribution, the trap stiffness, the recording duration and sample rate, the length
measurement error, the model variant — is mapped to what a `jc.fit` of its data would report:
per free parameter the expected posterior sd of its log, the contraction 1 − var_post/var_prior,
the predicted bias and 90 % coverage and a verdict that follows from all of them, and per group
contrast the probability that its 90 % interval excludes a ratio of 1. One concept per module:

- `study`: the `Design`, its length quadrature and parameter labels; `checks`: its refusals;
- `error_model`: the MSD∞ error of one cilium against its recording time;
- `laplace`: the expected Fisher information and the Laplace posterior at the truth;
- `grid`: grid posteriors over simulated cohorts (the default method);
- `table`: the design table (`design`, `evaluate_many`, `sweep` over cohort sizes, `contraction_map`);
- `verdict`: the verdict rule (contraction, coverage, bias, prior, grid–Laplace agreement);
- `limits`: `detection_limits`; `recommend`: the best design under a time budget;
- `sequential`: `next_measurement`, the next cilium to trap given a fit so far;
- `advice`: which design would identify what a fit left weak (the report words it);
- `simulate`: cohort tables drawn from a design (SYNTHETIC), and their draws (`draw_cohort`).
"""

from ... import _x64  # noqa: F401
from .checks import validate
from .error_model import FIT_WINDOW_TAU, MSD_REL_SE_PREFACTOR, minimum_duration_s, msd_rel_sigma, relaxation_time_s
from .grid import COHORTS, GRID_HALF_WIDTH, GRID_POINTS
from .laplace import OBSERVED
from .limits import DETECT_POWER, detection_limits
from .recommend import recommend
from .sequential import fitted_design, next_measurement
from .simulate import draw_cohort, simulate
from .study import QUAD_NODES, Design, length_nodes
from .table import (K_T_GRID_PN_PER_UM, LEVEL, METHODS, N_GRID, cohort_tables, contraction_map, design, drawn_design,
                    evaluate_many, sweep)

__all__ = ["COHORTS", "DETECT_POWER", "FIT_WINDOW_TAU", "GRID_HALF_WIDTH", "GRID_POINTS", "K_T_GRID_PN_PER_UM", "LEVEL",
           "METHODS", "MSD_REL_SE_PREFACTOR", "N_GRID", "OBSERVED", "QUAD_NODES", "Design", "cohort_tables", "contraction_map", "design",
           "detection_limits", "draw_cohort", "drawn_design", "evaluate_many", "fitted_design", "length_nodes", "minimum_duration_s", "msd_rel_sigma", "next_measurement", "recommend",
           "relaxation_time_s", "simulate", "sweep", "validate"]
