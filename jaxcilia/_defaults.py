"""The default numbers of the parameter tree and the detector, plain floats (docs/science.md §2–6).

One home for each default: `params` (`Geometry`, `ShellMaterial`, `BasalBody`, `Trap`, `Fluid`),
`solvers.Detector`, the paper's values of `inference.synthetic` and the CLI's option defaults all
read them from here. This module imports nothing, so `jaxcilia --help` shows them without JAX.
"""

import math

# Geometry
LENGTH_UM = 5.0
"""Contour length L, µm (the paper's range is 2–10)."""
CILIUM_RADIUS_UM = 0.1
"""Outer radius a of the cilium (membrane), µm: 0.2 µm wide."""
CILIUM_DENSITY_PN_S2_PER_UM4 = 1.05e-9
"""Mass density of the cilium, pN·s²/µm⁴ (1050 kg/m³, a protein–lipid mean): our choice."""

# ShellMaterial: one axonemal microtubule (eqs 5, 30, 31)
E_Z_PN_PER_UM2 = 1e9
"""Axial Young's modulus E_z, pN/µm² (1 GPa): our choice, consistent with the ratios of the paper's ref 18."""
G_OVER_EZ = 4.28e-6
"""Shear modulus over E_z, untreated (the paper's ref 18)."""
EPHI_OVER_EZ = 1.42e-3
"""Circumferential modulus over E_z (the paper's ref 18)."""
MU_Z = 0.3
"""Axial Poisson ratio µ_z: our choice."""
WALL_THICKNESS_UM = 2.7e-3
"""Effective wall thickness h, µm (the paper)."""
SHELL_RADIUS_UM = 12.5e-3
"""Middle radius R of a microtubule, µm (the paper)."""
N_SHELLS = 9
"""Mechanically uncoupled shells of the axoneme, one per outer doublet: our choice (the paper's ref 21)."""

# BasalBody (eqs 1b, 7, 10, 11)
J_PN_UM_PER_RAD = math.inf
"""Linear rotary stiffness J, pN·µm/rad: clamped (the paper sets J = ∞)."""
ALPHA_PN_UM_PER_RAD2 = 0.0
"""Nonlinear base coefficient α, pN·µm/rad²: none."""
DAMPING_PN_UM_S_PER_RAD = 0.0
"""Torsional damper c, pN·µm·s/rad: none."""
INERTIA_PN_UM_S2 = 0.0
"""Rotational inertia I_m, pN·µm·s²: none."""
THETA_BB_UM4_PER_PN = 5.89e-6
"""Active basal-body noise θ_bb = MSD_bb/γ₀, µm⁴/pN: the paper's untreated fit (docs/science.md §6)."""

# Trap
K_T_PN_PER_UM = 15.5
"""Trap stiffness k_T, pN/µm: the paper's untreated fit (docs/science.md §6)."""

# The paper's per-treatment least-squares fits (docs/science.md §6), `shell-bb` variant
PAPER_GROUP_VALUES: dict[str, dict[str, float]] = {
    "untreated": {"G_over_Ez": G_OVER_EZ, "theta_bb_um4_per_pN": THETA_BB_UM4_PER_PN},
    "taxol": {"G_over_Ez": 4.04e-7, "theta_bb_um4_per_pN": 1.88e-5},
    "hif_inhibitor": {"G_over_Ez": 1.39e-6, "theta_bb_um4_per_pN": 3.192e-7},
}
"""G/E_z and θ_bb (µm⁴/pN) per treatment, with k_T = `K_T_PN_PER_UM` shared."""

# Fluid (its viscosity and density follow from the temperature through `units`)
EXPERIMENT_TEMPERATURE_C = 39.0
"""Temperature of the paper's experiments, °C: the bath's and the basal body's default."""

# Detector (`solvers.Detector`): settings of the QPD and its acquisition
QPD_SENSITIVITY_UM = 0.5
"""β, µm of tip displacement per unit of the sum-normalised difference signal."""
SUM_VOLTS = 4.0
"""Total QPD signal ΣQ at rest, V (1 V per quadrant)."""
NOISE_VOLTS_RMS = 0.0
"""White detector noise per quadrant, V rms: none."""
DIODE_BANDWIDTH_HZ = math.inf
"""Diode f_3dB of a first-order low-pass, Hz: none."""
ADC_BITS = 16
"""ADC resolution, bits."""
ADC_RANGE_VOLTS = 10.0
"""ADC input span [0, range], V."""
