"""Statistical physics of the built model (implicit solvent; statics do not depend on hydrodynamics).

Tolerances come from the runs' own block standard errors (4σ), and each run is long enough
that 4σ is inside the issue's 5 % band.
"""

import jax
import numpy as np

from jaxcilia import params
from jaxcilia.cgmodel import CGConfig, TipRun, build, msd_inf_blocks
from jaxcilia.models import cantilever, shell, stochastic


def test_clamped_chain_tip_variance_is_kT_over_k_cil_plus_k_T():
    """Equilibrium per-axis MSD∞ = 2k_BT/(k_cil + k_T), k_cil = 3EI/L³ (eqs 1a, 6) with EI = p(L) k_BT."""
    L = 2.0
    sh = params.ShellMaterial(n_shells=1)
    kT = params.Fluid().kbt_pN_um
    k_cil = float(cantilever.k_classical(shell.persistence_length_um(sh, L, kT) * kT, L))
    c = params.Cilium(geometry=params.Geometry(length_um=L), shell=sh, trap=params.Trap(k_T_pN_per_um=k_cil))
    model = build(c, CGConfig(base="fixed", n_segments=3))
    run = TipRun(model, jax.random.key(3))
    run.sample(500, 10, chunk=500)
    tips, _ = run.sample(60_000, 10, chunk=20_000)
    msd, se = (v * float(model.units.length_um) ** 2 for v in msd_inf_blocks(tips, n_blocks=20))
    expected = float(stochastic.msd_inf_passive(k_cil + k_cil, kT))
    assert se / expected < 0.0125
    assert abs(msd - expected) < 4.0 * se


def test_basal_body_at_bath_temperature_has_bath_kinetic_temperature():
    """T_bb = T_bath: the body's (M V² + I ω²)/6 averages to the bath k_BT (= 1 in DPD units)."""
    c = params.Cilium(geometry=params.Geometry(length_um=2.0))
    # a soft cell keeps the numerical bead masses light, so the body decorrelates in few steps
    soft = dict(mt_length_um=1.0, sheet_bond_k=400.0, coupling_k=400.0, rim_k=400.0, area_k=200.0)
    model = build(c, CGConfig(n_segments=3, **soft))
    run = TipRun(model, jax.random.key(0))
    run.sample(200, 10, chunk=200)
    _, body_kT = run.sample(4000, 10, chunk=4000)
    blocks = body_kT.reshape(20, -1).mean(axis=1)
    se = blocks.std(ddof=1) / np.sqrt(len(blocks))
    assert se < 0.02
    assert abs(body_kT.mean() - 1.0) < 4.0 * se
