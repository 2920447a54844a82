"""Why the hot basal body cools, and when it does not (issue 21, item 2).

    python benchmarks/basal_body.py exact [--length 2] [--hot 30]     # Lyapunov, no noise
    python benchmarks/basal_body.py sim [--samples 1200] [--every 100] # vmapped runs, 4 lengths

`exact` linearises the implicit-solvent cell model (`cgmodel.linear_statistics`) and prints, for
the body's thermostat friction (× Stokes), its bead mass (× numerical) and the stiffness of its
attachments (cytoplasmic MTs and the cortex/bilayer sheets, × default), the body's kinetic
temperature relative to its thermostat, its configurational temperatures (variance of its
translation and rotation relative to their bath-temperature values) and the tip MSD∞ (hot
and bath), at T_bb = 30 × bath. Then the two-bath oscillator T = (γ_bb T_bb + γ_s T_bath)/
(γ_bb + γ_s): the γ_s each friction point implies (constant if the model holds). Then the
lengths 2, 4, 7, 10 µm at the default and at the "hot regime" (friction × 1000, attachments
× 0.01). `sim` runs the hot regime at the four lengths (vmapped, `cgmodel.run_batch`) and
prints tip MSD∞ ± block se and body kinetic T ± block se against the exact values.

Measured 2026-12-16 on the shared 2-core CPU (load average ≈ 10), T_bb = 30 × bath, with the
earlier builder (cell beads carrying a doublet segment's drag γ₀(L)·b/n, superseded):

- exact (1265 s wall, defaults), L = 2 µm, T_kin/T_bb | T_conf (translation, rotation) / T_bath |
  tip MSD∞ hot/bath: friction ×1 0.209 | 5.7, 5.5 | 1.305; ×10 0.666 | 20.9, 20.0 | 2.21;
  ×100 0.939 | 29.1, 28.5 | 2.63; ×1000 0.995 | 29.9, 29.9 | 2.63. Mass ×0.1 0.478 | 6.2, 5.6 |
  1.35; ×10 0.236 | 6.6, 6.4 | 1.30. Attachments ×0.01 0.492 | 15.7, 10.2 | 2.40. Two-bath γ_s
  implied: 29, 34, 44, 31 (Σζ of the mobile cell beads = 29; Stokes Γ_t = 6.48).
  Default vs L = 2, 4, 7, 10 µm: T_kin/T_bb 0.209, 0.133, 0.093, 0.076; MSD∞ hot 6.84, 6.01, 5.70,
  5.61, bath 5.24, 5.45, 5.52, 5.54 ×1e-4 µm². Hot regime: T_kin/T_bb 1.000 at every L; MSD∞ hot
  20.73, 13.96, 10.32, 8.66, bath 5.47, 5.54, 5.55, 5.56 ×1e-4 µm².
- sim --samples 1000 --every 100 (4 runs × 110 000 steps, 841 s wall, 523 run-steps/s): hot
  regime MSD∞ 18.4 ± 1.8, 14.4 ± 0.7, 10.7 ± 0.3, 8.63 ± 0.27 ×1e-4 µm² (exact within 1.4σ);
  body T_kin/T_bath 30.1 ± 0.4, 29.6 ± 0.5, 30.6 ± 0.3, 29.9 ± 0.5; slope −0.90 ± 0.09 ×1e-4 µm²/µm.

Measured 2026-12-18 (issue 28: the cell beads' drag from their own size, docs/science.md §5.5;
shared 2-core CPU, load average ≈ 20), `exact --frictions 1 10 1000`, L = 2 µm, T_bb = 30 × bath:
mobile cell beads Σζ = 580 (axoneme 10.8), two-bath estimate 1.32 × bath. Inertial: friction × 1
T_kin/T_bb 0.090 | T_conf 1.87, 1.60 | ratio 1.050; × 10 0.397 | 7.27, 5.65 | 1.356 (the run was
cut at 30 min there). `exact --dynamics overdamped`: × 1 T_conf 2.68, 2.38 | 1.029; × 10 8.13, 6.30 |
1.233; × 1000 28.15, 27.72 | 2.490; attachments × 0.01 5.42, 7.66 | 1.367; implied γ_s 106, 199,
442; default L = 2, 10 µm: MSD∞ hot 5.393, 5.558, bath 5.239, 5.540 ×1e-4 µm², T_conf 2.68, 3.65;
hot regime L = 2, 10 µm: T_conf 29.72, 29.71, MSD∞ hot 20.463, 8.190, bath 5.472, 5.556 (2152 s wall). Each cell-model build and Hessian
compile took ~5 min at that load; the full default sweep does not fit the shared machine.
"""

import argparse
import math
import sys
import time

import equinox as eqx
import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

from jaxcilia import cgmodel, params  # noqa: E402

BATH_K = 312.15
REGIME = dict(friction=1000.0, coupling=0.01)


DYNAMICS = "inertial"


def config(friction=1.0, mass=1.0, coupling=1.0):
    """CGConfig with the body's friction, mass and attachment stiffnesses scaled (`--dynamics`)."""
    d = cgmodel.CGConfig()
    return cgmodel.CGConfig(dynamics=DYNAMICS, body_friction_factor=friction, body_mass_factor=mass,
                            mt_stiffness_factor=coupling,
                            sheet_bond_k=d.sheet_bond_k * coupling, area_k=d.area_k * coupling,
                            coupling_k=d.coupling_k * coupling, rim_k=d.rim_k * coupling)


def cilium(length_um, hot):
    return params.Cilium(geometry=params.Geometry(length_um=length_um),
                         basal_body=params.BasalBody(temperature_K=hot * BATH_K))


def rescale_body(model, friction=1.0, mass=1.0):
    """The built model with its body's thermostat frictions and bead mass scaled (no rebuild)."""
    b = model.system.body
    return eqx.tree_at(lambda m: (m.system.body.friction, m.system.body.rot_friction, m.system.body.bead_mass),
                       model, (b.friction * friction, b.rot_friction * friction, b.bead_mass * mass))


def _row(label, model, s, hot):
    r2 = float(model.units.length_um) ** 2
    print(f"{label:34s} T_kin/T_bb {s.body_kT / hot:6.3f}  T_conf,x {s.body_position_var / s.body_position_var_bath:6.2f}"
          f"  T_conf,φ {s.body_rotation_var / s.body_rotation_var_bath:6.2f}  MSD∞ hot {s.tip_msd_inf * r2 * 1e4:7.3f}"
          f"  bath {s.tip_msd_inf_bath * r2 * 1e4:7.3f} ×1e-4 µm²  ratio {s.tip_msd_inf / s.tip_msd_inf_bath:6.3f}", flush=True)


def _exact(a):
    t0 = time.time()
    hot = a.hot
    base = cgmodel.build(cilium(a.length, hot), config())
    print(f"# L = {a.length} µm, T_bb = {hot} × bath; build {time.time() - t0:.0f} s")
    gamma_bb = float(base.system.body.friction)
    mobile = np.asarray(base.system.inv_mass) > 0
    cell = mobile & (np.asarray(base.system.species) != cgmodel.TYPE_NAMES.index("doublet"))
    zeta = np.asarray(base.friction)
    sum_cell, sum_axo = float(np.sum(zeta[cell])), float(np.sum(zeta[mobile & ~cell]))
    print(f"# {DYNAMICS} dynamics; body Stokes friction Γ_t = {gamma_bb:.3g}; mobile cell beads (cortex, bilayer, "
          f"cytoplasmic MTs) Σζ = {sum_cell:.3g}, axoneme beads {sum_axo:.3g} (k_BT·τ/r_c²); two-bath estimate "
          f"(Γ_t T_bb + Σζ_cell T)/(Γ_t + Σζ_cell) = {(gamma_bb * hot + sum_cell) / (gamma_bb + sum_cell):.3g} × bath")
    implied = []
    for f in a.frictions:
        s = cgmodel.linear_statistics(rescale_body(base, friction=f))
        _row(f"friction × {f:g}", base, s, hot)
        T = s.body_kT if DYNAMICS == "inertial" else s.body_position_var / s.body_position_var_bath
        implied.append((f, f * gamma_bb * (hot - T) / (T - 1.0)))
    for m in a.masses if DYNAMICS == "inertial" else ():  # an overdamped body has no mass
        _row(f"mass × {m:g}", base, cgmodel.linear_statistics(rescale_body(base, mass=m)), hot)
    for k in a.couplings:
        model = cgmodel.build(cilium(a.length, hot), config(coupling=k))
        _row(f"attachments × {k:g}", model, cgmodel.linear_statistics(model), hot)
    print("# two-bath oscillator: γ_s = γ_bb (T_bb − T)/(T − T_bath) implied by each friction point "
          "(T kinetic; configurational, translation, when overdamped; constant if the model holds): " + ", ".join(f"×{f:g}: {g:.3g}" for f, g in implied))
    for name, kw in (("default", {}), ("hot regime", REGIME)):
        for L in a.lengths:
            model = cgmodel.build(cilium(L, hot), config(**kw))
            _row(f"{name}, L = {L:g} µm", model, cgmodel.linear_statistics(model), hot)
    print(f"# exact: {time.time() - t0:.0f} s wall")


def _sim(a):
    t0 = time.time()
    models = [cgmodel.build(cilium(L, a.hot), config(**REGIME)) for L in a.lengths]
    print(f"# builds {time.time() - t0:.0f} s", flush=True)
    t1 = time.time()
    tips, temps, _, _ = cgmodel.run_batch(models, a.samples, a.every, burn_in=a.burn_in, seed=a.seed, chunk=a.chunk,
                                          observe=cgmodel.observe_body, progress=True)
    wall = time.time() - t1
    print(f"# {len(models)} runs × {(a.samples + a.burn_in) * a.every} steps: {wall:.0f} s wall "
          f"({len(models) * (a.samples + a.burn_in) * a.every / wall:.0f} run-steps/s)")
    for L, model, t, b in zip(a.lengths, models, tips, temps):
        r2 = float(model.units.length_um) ** 2
        msd, se = (v * r2 for v in cgmodel.msd_inf_blocks(t, a.blocks))
        blocks = b[: len(b) // a.blocks * a.blocks].reshape(a.blocks, -1).mean(axis=1)
        s = cgmodel.linear_statistics(model) if a.check else None
        exact = f"; exact {s.tip_msd_inf * r2 * 1e4:.3f}, bath {s.tip_msd_inf_bath * r2 * 1e4:.3f}, T_kin {s.body_kT:.2f}" if s else ""
        print(f"L = {L:g} µm: tip MSD∞ {msd * 1e4:.3f} ± {se * 1e4:.3f} ×1e-4 µm², body T_kin/T_bath "
              f"{b.mean():.2f} ± {blocks.std(ddof=1) / math.sqrt(a.blocks):.2f}{exact}", flush=True)
    print(f"# sim: {time.time() - t0:.0f} s wall")


def main(argv=None):
    global DYNAMICS
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("exact")
    e.add_argument("--length", type=float, default=2.0)
    e.add_argument("--hot", type=float, default=30.0, help="T_bb / T_bath")
    e.add_argument("--frictions", type=float, nargs="+", default=[1.0, 10.0, 100.0, 1000.0])
    e.add_argument("--masses", type=float, nargs="+", default=[0.1, 10.0])
    e.add_argument("--couplings", type=float, nargs="+", default=[0.1, 0.01])
    e.add_argument("--lengths", type=float, nargs="+", default=[2.0, 4.0, 7.0, 10.0])
    s = sub.add_parser("sim")
    s.add_argument("--hot", type=float, default=30.0)
    s.add_argument("--lengths", type=float, nargs="+", default=[2.0, 4.0, 7.0, 10.0])
    s.add_argument("--samples", type=int, default=1200)
    s.add_argument("--every", type=int, default=100)
    s.add_argument("--burn-in", type=int, default=100)
    s.add_argument("--blocks", type=int, default=10)
    s.add_argument("--chunk", type=int, default=325)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--check", action="store_true", help="also print the exact (Lyapunov) values")
    for command in (e, s):
        command.add_argument("--dynamics", choices=["inertial", "overdamped"], default="inertial",
                             help="the implicit-solvent dynamics (overdamped: Brownian, no masses)")
    a = p.parse_args(argv)
    DYNAMICS = a.dynamics
    {"exact": _exact, "sim": _sim}[a.cmd](a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
