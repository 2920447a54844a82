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
- `langevin_step` (implicit solvent: BAOAB, or Brownian dynamics with
  `CGConfig(dynamics="overdamped")`, docs/science.md §5.5), `TipRun` (either solvent: samples,
  checkpoints).
- `drive_body`: the basal body moved by an imposed OU displacement; `linear_tip_msd_inf` its
  exact linear-response tip MSD∞ (issue 21).
- `sweep` (lengths × basal-body temperatures, vmapped and sharded over devices),
  `run_batch` (any same-topology models in lock step) and `compare_eq7` (the closed form).
- `linear_statistics`: exact stationary statistics of the linearised model with a hot body
  (Lyapunov): body kinetic temperature, body and tip variances.
- `modes(model)`: the overdamped normal modes of the linearised model (rates 1/s, shapes, tip
  projections, the exact tip autocorrelation); `fastest_rate` (the overdamped step's bound).
- `tip_statistic` / `tip_statistic_grad`: gradients of a short-run tip statistic through the
  step with respect to bending or trap stiffness.
"""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(
    __name__,
    submod_attrs={
        "_builder": ["CGCilium", "CGConfig", "TYPE_NAMES", "build", "cell_bead_drag", "chain_drag_factor", "chain_tip_stiffness",
                      "discretisation_factor", "doublet_persistence_um"],
        "_drive": ["drive_body", "linear_tip_msd_inf"],
        "_langevin": ["init_state", "langevin_step"],
        "_linear": ["LinearStatistics", "Modes", "fastest_rate", "linear_statistics", "modes"],
        "_run": ["TipRun", "msd_inf_blocks", "observe_body", "sample_implicit", "sample_rate_hz",
                  "tip_displacement", "write_tip_trace"],
        "_grad": ["bending_K", "tip_statistic", "tip_statistic_grad", "trap_k", "with_parameters"],
        "_sweep": ["Eq7Comparison", "SweepResult", "compare_eq7", "run_batch", "stack", "sweep", "trend",
                    "write_traces"],
        "_units": ["ETA_DPD_GROOT_WARREN", "DPDUnits"],
    },
)
