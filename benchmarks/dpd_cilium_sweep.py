"""Coarse-grained DPD cilium: the length sweep (docs/science.md §5.4) and the physics checks at length.

    python benchmarks/dpd_cilium_sweep.py sweep [-o DIR] [--lengths 2 4 7 10] [--hot-K 9364.5]
                                                [--samples 2500] [--every 40] [--segments 6]
    python benchmarks/dpd_cilium_sweep.py water   [--samples 3000]   # clamped chain in DPD water
    python benchmarks/dpd_cilium_sweep.py bundle  [--samples 20000]  # 9-doublet EI_eff vs n·p·k_BT

`sweep` runs lengths × {T_bb = T_bath, hot} in implicit solvent (vmapped, sharded over devices
when there are several), prints tip MSD∞ ± block se vs L, the weighted slope of MSD∞ vs L for
each temperature, eq 7 at the same parameters (θ_bb = 0, and θ_bb fitted to the hot runs), and
writes `sweep.csv`, `sweep.png` and one trace per run under DIR/traces (for `jaxcilia analyze`).
The defaults take ≲ 30 min on 2 CPU cores.

Measured 2026-12-14 on the shared 2-core CPU (load average ≈ 8), defaults:

- sweep (739 s): MSD∞ ×10⁻⁴ µm² at L = 2, 4, 7, 10 µm — bath 5.29±0.17, 5.37±0.11, 5.61±0.10,
  5.56±0.10 (slope +1.8σ; eq 7 clamped 4.95, 5.24, 5.39, 5.45); T_bb = 30×bath 5.83±0.12,
  5.53±0.13, 5.62±0.08, 5.57±0.12 (slope −1.2σ; eq-7 θ_bb = 8.5e-4 ± 1.1e-4 µm⁴/pN, χ² 9.5/3).
- sweep --samples 7500 (651 s, load ≈ 3): bath 5.28±0.15, 5.25±0.09, 5.56±0.05, 5.51±0.05
  (slope +2.3σ); T_bb = 30×bath 5.50±0.11, 5.46±0.06, 5.55±0.07, 5.52±0.05 (slope +0.7σ: no fall;
  the −1.2σ above was noise); body kinetic T 3.3, 2.1, 1.7, 1.4 × bath; eq-7 θ_bb = 5.9e-4 ± 1.0e-4.
- These sweep figures predate the chain-drag fix of 2026-12-16 (the builder's doublet drag was
  2× too large; see docs/basal_body.md): the statics (bath MSD∞) are unchanged by it, the hot
  body's temperature is not — with the fix the body reads 6.3, 4.0, 2.8, 2.3 × bath (exact,
  `benchmarks/basal_body.py exact`).
- sweep again 2026-12-16 (defaults, load 3–9, before the drag fix): 586 s of sampling, 661 s wall, 217 CPU-s; every
  MSD∞ above reproduced to the printed digits (same seeds). Implicit solvent has no pair forces,
  so the new neighbour list does not change its cost; the wall time is set by the machine's load.
- bundle (40 000 samples, 65 s): thermal EI_eff / (n·p·k_BT) = 0.950 ± 0.036.
- water (1953 particles, 30 000 steps, 870 s): MSD∞ / [2k_BT/(k_cil + k_T)] = 0.945 ± 0.089.
  Again 2026-12-14 (load ≈ 2), `water --samples 12000 --blocks 20` (240 000 steps, 2743 s):
  0.969 ± 0.037, within 5 % and 0.8σ from 1.
- water again 2026-12-16 with the in-jit neighbour list (`jaxcilia.dpd._pairlist`), same
  settings, load average 2–9: 240 000 steps in 1181 s wall (781 CPU-s for the process, 67 % of
  a core; 2.3× faster in wall time than 2743 s at lower load): 1.038 ± 0.033, 1.2σ from 1.
"""

import argparse
import pathlib
import sys
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

from jaxcilia import cgmodel, params  # noqa: E402
from jaxcilia.models import cantilever, shell, stochastic  # noqa: E402


def _sweep(a):
    out = pathlib.Path(a.output)
    out.mkdir(parents=True, exist_ok=True)
    base = params.Cilium()
    bath = float(base.fluid.temperature_K)
    t0 = time.time()
    r = cgmodel.sweep(base, a.lengths, [bath, a.hot_K], cgmodel.CGConfig(n_segments=a.segments),
                      n_samples=a.samples, every=a.every, burn_in=a.burn_in, n_blocks=a.blocks,
                      chunk=a.chunk, progress=True)
    wall = time.time() - t0
    cmp = cgmodel.compare_eq7(r)
    print(f"# {len(r.length_um)} runs, {a.samples} samples × {a.every} steps each, {wall:.0f} s on "
          f"{len(jax.devices())} device(s)")
    print("L_um,T_bb_K,msd_inf_um2,se_um2,eq7_passive_um2,eq7_fitted_um2,body_kT,k_cil_pN_per_um")
    rows = []
    for k in range(len(r.length_um)):
        row = (r.length_um[k], r.T_bb_K[k], r.msd_inf_um2[k], r.msd_inf_se_um2[k], cmp.passive_um2[k],
               cmp.predicted_um2[k], r.body_kT[k], r.k_cilium_pN_per_um[k])
        rows.append(row)
        print(",".join(f"{v:.6g}" for v in row))
    np.savetxt(out / "sweep.csv", np.asarray(rows), delimiter=",", comments="",
               header="L_um,T_bb_K,msd_inf_um2,se_um2,eq7_passive_um2,eq7_fitted_um2,body_kT,k_cil_pN_per_um")
    for T in (bath, a.hot_K):
        slope, se = cgmodel.trend(r, T)
        theta, tse = cmp.theta_bb_um4_per_pN[T]
        chi2, dof = cmp.chi2[T]
        sel = r.T_bb_K == T
        ratio = r.msd_inf_um2[sel][-1] / r.msd_inf_um2[sel][0]
        print(f"T_bb = {T:g} K: dMSD∞/dL = {slope:.3g} ± {se:.2g} µm²/µm ({slope / se:+.1f}σ); "
              f"MSD∞(L_max)/MSD∞(L_min) = {ratio:.3f}; eq-7 fit θ_bb = {theta:.3g} ± {tse:.2g} µm⁴/pN, "
              f"χ² = {chi2:.1f}/{dof}")
    cgmodel.write_traces(r, out / "traces", force=True)
    _figure(r, cmp, out / "sweep.png")
    print(f"wrote {out}/sweep.csv, sweep.png, traces/")


def _figure(r, cmp, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for T, colour in zip(np.unique(r.T_bb_K), ("C0", "C3")):
        sel = r.T_bb_K == T
        ax.errorbar(r.length_um[sel], r.msd_inf_um2[sel] * 1e4, 2 * r.msd_inf_se_um2[sel] * 1e4, fmt="o",
                    color=colour, capsize=3, label=f"DPD model, T_bb = {T:g} K")
        ax.plot(r.length_um[sel], cmp.predicted_um2[sel] * 1e4, "--", color=colour, label="eq 7, θ_bb fitted")
    sel = r.T_bb_K == r.T_bb_K.min()
    ax.plot(r.length_um[sel], cmp.passive_um2[sel] * 1e4, "k:", label="eq 7, θ_bb = 0 (clamped)")
    ax.set_xlabel("cilium length L (µm)")
    ax.set_ylabel("tip MSD∞ per axis (10⁻⁴ µm²)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def _water(a):
    """Isolated clamped chain in DPD water: per-axis MSD∞ vs 2k_BT/(k_cil + k_T)."""
    L = 2.0
    sh = params.ShellMaterial(n_shells=1)
    kT = params.Fluid().kbt_pN_um
    k_cil = float(cantilever.k_classical(shell.persistence_length_um(sh, L, kT) * kT, L))
    c = params.Cilium(geometry=params.Geometry(length_um=L), shell=sh, trap=params.Trap(k_T_pN_per_um=k_cil))
    model = cgmodel.build(c, cgmodel.CGConfig(base="fixed", n_segments=3, solvent="dpd"))
    run = cgmodel.TipRun(model, jax.random.key(0))
    run.sample(100, a.every)
    t0, c0 = time.time(), time.process_time()
    tips, _ = run.sample(a.samples, a.every, chunk=100, progress=True)
    msd, se = (v * float(model.units.length_um) ** 2 for v in cgmodel.msd_inf_blocks(tips, a.blocks))
    expected = float(stochastic.msd_inf_passive(2 * k_cil, kT))
    print(f"DPD water, N = {model.n} particles, {a.samples * a.every} steps in {time.time() - t0:.0f} s "
          f"({time.process_time() - c0:.0f} CPU-s): "
          f"MSD∞ = {msd:.4g} ± {se:.2g} µm², 2k_BT/(k_cil + k_T) = {expected:.4g} µm², "
          f"ratio {msd / expected:.3f} ± {se / expected:.3f}")


def _bundle(a):
    """9-doublet bundle, fixed base, implicit solvent: thermal EI_eff vs n·p·k_BT."""
    L = 4.0
    c0 = params.Cilium(geometry=params.Geometry(length_um=L))
    kT = float(c0.kbt_pN_um)
    n_p_kT = 9 * float(shell.persistence_length_um(c0.shell, L, kT)) * kT
    k_T = 3.0 * n_p_kT / L**3
    c = params.Cilium(geometry=params.Geometry(length_um=L), trap=params.Trap(k_T_pN_per_um=k_T))
    model = cgmodel.build(c, cgmodel.CGConfig(base="fixed", n_segments=4))
    run = cgmodel.TipRun(model, jax.random.key(1))
    run.sample(200, 10)
    t0 = time.time()
    tips, _ = run.sample(a.samples, 10, chunk=5000, progress=True)
    msd, se = (v * float(model.units.length_um) ** 2 for v in cgmodel.msd_inf_blocks(tips, a.blocks))
    k_eff = 2 * kT / msd
    EI = (k_eff - k_T) * L**3 / 3.0
    EI_se = 2 * kT / msd**2 * se * L**3 / 3.0
    print(f"bundle ({time.time() - t0:.0f} s): EI_eff = {EI:.4g} ± {EI_se:.2g} pN·µm², n·p·k_BT = {n_p_kT:.4g}, "
          f"ratio {EI / n_p_kT:.3f} ± {EI_se / n_p_kT:.3f}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("sweep")
    s.add_argument("-o", "--output", default="dpd_sweep")
    s.add_argument("--lengths", type=float, nargs="+", default=[2.0, 4.0, 7.0, 10.0])
    s.add_argument("--hot-K", type=float, default=30 * 312.15)
    s.add_argument("--samples", type=int, default=2500)
    s.add_argument("--every", type=int, default=40)
    s.add_argument("--burn-in", type=int, default=100)
    s.add_argument("--segments", type=int, default=6)
    s.add_argument("--blocks", type=int, default=10)
    s.add_argument("--chunk", type=int, default=650)
    for name, default in (("water", 3000), ("bundle", 20000)):
        w = sub.add_parser(name)
        w.add_argument("--samples", type=int, default=default)
        w.add_argument("--every", type=int, default=20)
        w.add_argument("--blocks", type=int, default=10)
    a = p.parse_args(argv)
    {"sweep": _sweep, "water": _water, "bundle": _bundle}[a.cmd](a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
