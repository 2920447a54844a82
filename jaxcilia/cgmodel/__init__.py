"""The coarse-grained primary cilium in DPD (docs/science.md §5; the paper's "Computational Model").

Build from the shared parameter tree, run, measure the tip:

    import jaxcilia as jc
    from jaxcilia import cgmodel
    model = cgmodel.build(jc.params.Cilium(), cgmodel.CGConfig(solvent="implicit"))
    run = cgmodel.TipRun(model, jax.random.key(0))
    tips, body_kT = run.sample(n_samples=2000, every=50)
    msd_r_c2, se = cgmodel.msd_inf_blocks(tips)               # per-axis MSD∞, r_c²
    cgmodel.write_tip_trace("tip.h5", model, tips, every=50)  # read by `jaxcilia analyze`

- `DPDUnits`: µm, pN, s, K ↔ r_c, k_BT, τ (viscosity-matched time unit).
- `build(cilium, CGConfig)` → `CGCilium`: 9 doublets (bead chains, p(L) or constant),
  basal body (`RigidSphere` at T_bb), cytoplasmic MTs, triangulated cortex + bilayer, trap,
  DPD water or implicit solvent (see `_builder` for every choice and why).
- `langevin_step` (implicit solvent, BAOAB), `TipRun` (either solvent: samples, checkpoints).
- `sweep` (lengths × basal-body temperatures, vmapped and sharded over devices) and
  `compare_eq7` (the closed form at the same parameters).
- `tip_statistic` / `tip_statistic_grad`: gradients of a short-run tip statistic through the
  step with respect to bending or trap stiffness.
"""

from ._builder import (CGCilium, CGConfig, TYPE_NAMES, build, chain_tip_stiffness, discretisation_factor,
                       doublet_persistence_um)
from ._langevin import init_state, langevin_step
from ._run import TipRun, msd_inf_blocks, sample_implicit, sample_rate_hz, tip_displacement, write_tip_trace
from ._grad import bending_K, tip_statistic, tip_statistic_grad, trap_k, with_parameters
from ._sweep import Eq7Comparison, SweepResult, compare_eq7, stack, sweep, trend, write_traces
from ._units import ETA_DPD_GROOT_WARREN, DPDUnits

__all__ = [
    "CGCilium", "CGConfig", "DPDUnits", "ETA_DPD_GROOT_WARREN", "TYPE_NAMES", "TipRun", "build",
    "chain_tip_stiffness", "discretisation_factor", "doublet_persistence_um", "init_state",
    "langevin_step", "msd_inf_blocks", "sample_implicit", "sample_rate_hz", "tip_displacement",
    "write_tip_trace", "bending_K", "tip_statistic", "tip_statistic_grad", "trap_k", "with_parameters",
    "Eq7Comparison", "SweepResult", "compare_eq7", "stack", "sweep", "trend", "write_traces",
]
