"""The coarse-grained cilium on LAMMPS against our engine, and LAMMPS's parallel efficiency.

    python benchmarks/lammps_cilium.py validate [--samples-jax 16000] [--samples-lammps 80000]
    python benchmarks/lammps_cilium.py water [--samples-jax 1200] [--samples-lammps 4000]
    python benchmarks/lammps_cilium.py areas [--samples 4000]
    python benchmarks/lammps_cilium.py scale [--steps 400] [--skins 0.1 0.2 0.3]
                                             [--skins-lammps 0.05 0.1 0.2 0.3]

`validate` (implicit solvent, L = 3 µm, 4 segments, whole cell): kinetic temperatures of the bath
and of the basal body, tip MSD∞ (x, y pooled; block se) and relaxation time τ (eq 13 fit per
axis, `jaxcilia.analysis.fit_axis`, subsets se) on both engines, with the closed form
2k_BT/(k_cilium + k_T). `water` does the same in DPD water (a short run; our engine is the slow
one there). `areas` measures, on our engine, what dropping the triangle-area term (which LAMMPS
lacks) does to the tip statistics. `scale` profiles the default whole-cell system in DPD water
(L = 5 µm) on both engines, each pinned to one core (`_onecore`) over the same number of timed
steps at each of its own skins: LAMMPS by the loop time and section split it logs (setup and
mpiexec start-up outside), ours per CPU-second with the split rebuild / pair / bonded / rest (`_onecore.step_parts`);
then LAMMPS on 2 ranks at its best skin (the parallel efficiency) and the best-against-best
ratios in float64 and float32. The first fifth of every run is discarded (the bath starts with
its kinetic energy only, at rest positions).

Measured 2026-12-16 on the project's 2-core CPU box, heavily shared (load average 11–17), CPU
only, LAMMPS 2025.7.22 from PyPI (1 OpenMP thread), basal body thermostatted by `fix rigid/small
… langevin` in these runs (the exporter now uses `fix langevin` on the body's beads, the same
thermostat; see `jaxcilia/lammps/_export.py`):

    validate (N = 202, every = 5 steps; closed form 2/(k_cil + k_T) = 0.002056 r_c²)
              samples  T_bath            T_bb              MSD∞ (r_c²)            τ (samples)
      LAMMPS  80000    0.9984 ± 0.0055   0.984 ± 0.024     0.002122 ± 0.000022    8.72 ± 0.15
      ours    16000    0.938 ± 0.010     0.946 ± 0.052     0.002142 ± 0.000056    8.38 ± 0.33
      difference / combined se: MSD∞ −0.33, τ +0.94  (every = 20: −0.08 and +1.70)
      LAMMPS with the body's `fix langevin` (40000 samples, seed 7): T_bath 1.0050 ± 0.0071,
      T_bb 0.998 ± 0.043, MSD∞ 0.002198 ± 0.000039 (+0.8 se from ours)
    Our bath's kinetic temperature is low because BAOAB's full-step velocities carry an
    O((ω dt)²) deficit at ω_max dt = 1 (its configurations are exact); GJF's half-step
    velocities (LAMMPS, `vel vhalf`) do not.
    areas (ours, 4000 samples, every 20): without/with the triangle-area term
      MSD∞ 0.9938 (−0.16 se), τ 0.9907 (−0.12 se): no measurable effect on the tip.
    water (N = 3723, every 10): LAMMPS 2000 samples, ours 500 (620 s: our engine is the slow one)
      T_bath 0.9916 ± 0.0011 / 1.013; T_bb 0.636 ± 0.068 / 0.657 ± 0.067;
      MSD∞ 0.00152 ± 0.00016 / 0.00252 ± 0.00042 r_c² (−2.2 se); τ not fitted (runs too short).
      Both bodies are still far below T_bb = 1: the heavy body (mass 4.8e5, raised with the
      structure's masses for the step) relaxes over ~10⁵ τ, longer than either run, so this
      comparison is not yet at equilibrium.
    water again 2026-12-16 (`water --samples-jax 6000 --samples-lammps 6000 --body-damp-tau 20`,
      load 3–9): the body's thermostat damping time set to 20 τ (the builder's Stokes friction
      gives 7.4e4 τ), 60 000 steps each, first fifth dropped; closed form 0.002056 r_c²:
              T_bath (water)     T_bb              MSD∞ (r_c²)            τ (samples, one axis)
      LAMMPS  1.0038 ± 0.0004    0.863 ± 0.057     0.002060 ± 0.000150    19.9 ± 5.3   (237 s)
      ours    1.0060 ± 0.0010    0.882 ± 0.067     0.002104 ± 0.000239    16.1 ± 5.3   (921 s)
      difference / combined se: T_bath −2.0, T_bb −0.2, MSD∞ −0.15, τ +0.51. Both bodies sit at
      the same sub-bath temperature: the mass-raised structure it is bolted to equilibrates over
      more than the run's 600 τ (from rest positions, kinetic energy only), so T_bb is compared
      along the same transient; the tip's MSD∞ is at the closed form on both. τ comes from the
      y axis only on both engines (the x axis's fit failed its bootstrap check on both: not converged).
      The earlier T_bath gap (0.99 vs 1.01) was a group difference: LAMMPS averaged the water
      and the structure, whose stiff modes read colder; the exporter now reports the water.
    scale (default whole cell in water, N = 9620): LAMMPS 34.5 steps/s on 1 rank, 26.4 on 2
      (wall clock incl. start-up, 400 steps): parallel efficiency 0.38 on this loaded 2-core box;
      our engine 2.7 steps/s (ours / LAMMPS 1 rank = 0.079).
    scale again 2026-12-16 on a quiet machine (load ≈ 1), 400 steps incl. setup: LAMMPS 151.1
      steps/s on 1 rank, 212.2 on 2: parallel efficiency 0.70; our engine (in-jit neighbour list)
      43.1 steps/s, ours / LAMMPS 1 rank = 0.285 (was 0.079 with the host-side list, loaded).

    scale 2026-12-25, each engine pinned to one core (`_onecore`), 400 timed steps, LAMMPS by its
      loop time; steps/s at the best skin of each (load 0.5–2; the VM's speed drifts by up to
      30 % between runs, so three runs of the new list and one of the old):
                                  LAMMPS 1 rank     ours f64          ours f32        ratio f64 / f32
      old list (a3b535a)          156.1 (0.3)       90.0 (0.2)        95.8 (0.2)      0.58 / 0.61
      new list, run 1             153.5 (0.3)       150.9 (0.2)       138.9 (0.3)     0.98 / 0.91
      new list, run 2             149.6 (0.3)       132.8 (0.2)       130.4 (0.1)     0.89 / 0.87
      new list, run 3             110–136 (noisy)   126.7 (0.2)       136.8 (0.2)     1.16 / 1.25
    The old list overflowed its window inside the timed f32 run at skin 0.1 and recompiled
    (20.8 steps/s); the new one (capacities are totals, not a widest window) never did.
    LAMMPS on 2 ranks at its best skin: 250.3 steps/s, parallel efficiency 0.84 (run 2).
"""

import argparse
import math
import os
import subprocess
import tempfile
import time

import jax
import numpy as np

import jaxcilia as jc
from jaxcilia import cgmodel, lammps
from jaxcilia.analysis import FitOptions, fit_axis
from jaxcilia.dpd import TriangleAreas
from jaxcilia.errors import InputError

from _onecore import CORE, lammps_loop, pin_this_process, pinned, settled_run, step_parts


def _model(L, solvent, segments=4, **config):
    return cgmodel.build(jc.params.Cilium(geometry=jc.params.Geometry(length_um=L)),
                         cgmodel.CGConfig(solvent=solvent, n_segments=segments, **config))


def _mean_se(x, n_blocks=10):
    x = np.asarray(x, dtype=np.float64)
    b = x[: len(x) // n_blocks * n_blocks].reshape(n_blocks, -1).mean(axis=1)
    return float(np.mean(x)), float(np.std(b, ddof=1) / np.sqrt(n_blocks))


def _tip_stats(model, tips, every, window_tau):
    """MSD∞ (r_c², block se) and τ (in samples, mean of the two axes' fits ± se)."""
    msd, se = cgmodel.msd_inf_blocks(tips)
    dt_s = 1.0 / cgmodel.sample_rate_hz(model, every)
    try:
        fits = [fit_axis(np.asarray(model.units.length_um_of(tips[:, a])), dt_s,
                         FitOptions(window_tau=window_tau, se_method="subsets")) for a in (0, 1)]
    except InputError as e:  # too short a run for the fit window
        print(f"  (no τ: {e})")
        return msd, se, math.nan, math.nan
    ok = [f for f in fits if np.isfinite(f.tau_s) and np.isfinite(f.tau_se_s)]
    if len(ok) < len(fits):
        print(f"  (τ from {len(ok)} of 2 axes: {'; '.join(f.status for f in fits)})")
    if not ok:
        return msd, se, math.nan, math.nan
    tau = np.array([f.tau_s for f in ok]) / dt_s
    tau_se = np.array([f.tau_se_s for f in ok]) / dt_s
    return msd, se, float(np.mean(tau)), float(np.sqrt(np.sum(tau_se**2)) / len(ok))


def _jax_run(model, n, every, seed=0, chunk=100):
    """Our engine: tips, body k_BT per sample, bath k_BT at the end of each chunk."""
    run = cgmodel.TipRun(model, jax.random.key(seed))
    inv = np.asarray(model.system.inv_mass)
    bath = inv > 0
    if model.solvent == "dpd":
        bath &= np.asarray(model.system.species) == 0
    tips, body, temps = [], [], []
    for _ in range(-(-n // chunk)):
        t, b = run.sample(chunk, every, chunk=chunk)
        tips.append(t)
        body.append(b)
        v = np.asarray((run.state if run.sim is None else run.sim.state).velocity)[bath]
        temps.append(float(np.sum(v**2 / inv[bath][:, None]) / (3 * v.shape[0])))
    return np.concatenate(tips), np.concatenate(body), np.asarray(temps)


def _report(name, model, every, tips, body, bath, wall, window_tau=5.0):
    k = len(tips) // 5
    msd, se, tau, tau_se = _tip_stats(model, tips[k:], every, window_tau)
    tb, tb_se = _mean_se(body[k:])
    bt, bt_se = _mean_se(bath[len(bath) // 5:])
    print(f"  {name:7s} {len(tips):6d} samples  T_bath {bt:.4f} ± {bt_se:.4f}  T_bb {tb:.4f} ± {tb_se:.4f}  "
          f"MSD∞ {msd:.6f} ± {se:.6f} r_c²  τ {tau:.2f} ± {tau_se:.2f} samples  ({wall:.0f} s)", flush=True)
    return msd, se, tau, tau_se


def _compare(model, every, n_jax, n_lammps, seed, window_tau=5.0):
    print(f"  N = {model.n}, dt = {float(model.dt):.4g} τ, every = {every}; closed-form MSD∞ "
          f"2/(k_cil + k_T) = {2.0 / (float(model.k_cilium) + float(model.k_trap)):.6f} r_c²; "
          f"LAMMPS/ours rotational friction of the body = "
          f"{lammps.export(model, seed=1).rotational_friction_ratio:.3f}", flush=True)
    t0 = time.perf_counter()
    out = lammps.simulate(model, n_lammps, every, seed=seed + 1)
    a = _report("LAMMPS", model, every, out.tips, out.body_kT, out.bath_kT, time.perf_counter() - t0, window_tau)
    t0 = time.perf_counter()
    tips, body, bath = _jax_run(model, n_jax, every, seed)
    b = _report("jax", model, every, tips, body, bath, time.perf_counter() - t0, window_tau)
    print(f"  difference / combined se: MSD∞ {(a[0] - b[0]) / np.hypot(a[1], b[1]):+.2f}, "
          f"τ {(a[2] - b[2]) / np.hypot(a[3], b[3]):+.2f}", flush=True)


def validate(args):
    print("== implicit solvent, L = 3 µm, whole cell", flush=True)
    _compare(_model(3.0, "implicit"), 5, args.samples_jax, args.samples_lammps, 0)


def _body_damped(model, damp_tau):
    """The same model with the basal body's thermostat damping time M/Γ_t = I/Γ_r set to `damp_tau` (τ).

    The builder's Stokes friction gives the heavy body of the water model (mass ~5e5, raised with the
    structure's masses for the step) M/Γ_t ~ 1e5 τ, longer than any affordable run; a stronger
    thermostat changes neither engine's equilibrium, only how fast the body reaches it.
    """
    import equinox as eqx

    body = model.system.body
    return eqx.tree_at(lambda m: (m.system.body.friction, m.system.body.rot_friction), model,
                       (body.mass / damp_tau, body.inertia / damp_tau))


def water(args):
    print("== DPD water, L = 3 µm, whole cell", flush=True)
    model = _model(3.0, "dpd")
    if args.body_damp_tau:
        print(f"  basal-body thermostat damping time M/Γ_t = I/Γ_r = {args.body_damp_tau:g} τ "
              f"(builder's: {float(model.system.body.mass / model.system.body.friction):.3g} τ)", flush=True)
        model = _body_damped(model, args.body_damp_tau)
    _compare(model, args.every, args.samples_jax, args.samples_lammps, 0, window_tau=3.0)


def areas(args):
    print("== our engine: with and without the triangle-area term (implicit, L = 3 µm)", flush=True)
    model = _model(3.0, "implicit")
    import equinox as eqx

    dropped = eqx.tree_at(lambda m: m.system.bonded, model,
                          tuple(t for t in model.system.bonded if not isinstance(t, TriangleAreas)))
    res = []
    for name, m in (("with", model), ("without", dropped)):
        t0 = time.perf_counter()
        tips, body, bath = _jax_run(m, args.samples, 20, seed=0)
        res.append(_report(name, m, 20, tips, body, bath, time.perf_counter() - t0))
    (a, sa, t, st), (b, sb, u, su) = res
    print(f"  without/with: MSD∞ {b / a:.4f} ({(b - a) / np.hypot(sa, sb):+.2f} se), "
          f"τ {u / t:.4f} ({(u - t) / np.hypot(st, su):+.2f} se)", flush=True)


def _lammps_loop(model, skin, steps, ranks, cores, executables):
    """LAMMPS's own loop time of `steps` steps of the exported model at `skin` (after 100 steps
    of warm-up): (steps per second, {section: ms per step}). One rank runs `lmp` pinned to one
    core; more run under the mpich wheel's mpiexec on `cores` (`executables` from
    `lammps._run._executables`)."""
    launch, lmp, env = executables
    ex = lammps.export(model, seed=1)
    with tempfile.TemporaryDirectory(prefix="jaxcilia-bench-") as tmp:
        data, script, log = (os.path.join(tmp, f) for f in ("cilium.data", "cilium.in", "cilium.log"))
        with open(data, "w") as fh:
            fh.write(ex.data)
        head = [f"neighbor {skin} bin" if c.startswith("neighbor ") else c
                for c in ex.setup(f"read_data {data}") + ex.dynamics]
        with open(script, "w") as fh:
            fh.write("\n".join(head + ["thermo 0", "run 100", f"run {steps}"]) + "\n")
        argv = [lmp, "-in", script, "-log", log, "-screen", "none", "-nocite"]
        cmd = pinned(argv) if ranks == 1 else ["taskset", "-c", cores, *launch, str(ranks), *argv]
        env = dict(env, OMP_NUM_THREADS="1")
        subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, timeout=1800)
        with open(log) as fh:
            seconds, n, parts = lammps_loop(fh.read())
    return n / seconds, {k: 1e3 * v / n for k, v in parts.items()}


def _ours_rate(model, skin, steps, dtype):
    """Our engine on one (pinned) core: (steps per CPU-second, steps per wall second, steps per
    rebuild, {part: CPU ms}) over `steps` steps, once the list has its size (no compiles)."""
    import jax.numpy as jnp

    from jaxcilia.dpd import DPDSystem, Simulation

    s = model.system
    system = DPDSystem(s.table, s.box, s.species, s.inv_mass, s.dt, s.lam, s.bonded, s.body,
                       jnp.float32 if dtype == "f32" else jnp.float64, s.external)
    sim = Simulation.start(system, jax.random.key(0), model.positions, skin=skin)
    wall, cpu, per = settled_run(sim, steps, steps)
    parts = step_parts(sim)
    parts["rebuild"] /= per  # per step
    return steps / cpu, steps / wall, per, parts


def scale(args):
    print("== the default whole-cell system in DPD water (L = 5 µm, 8 segments), each engine pinned to "
          f"core {CORE}, {args.steps} timed steps each (uptime: {os.getloadavg()[0]:.2f})", flush=True)
    cores = ",".join(map(str, sorted(os.sched_getaffinity(0))))
    executables = lammps._run._executables(None, 2)
    pin_this_process()  # XLA's threads included
    model = cgmodel.build(jc.params.Cilium(), cgmodel.CGConfig(solvent="dpd"))
    print(f"  N = {model.n} particles, box {float(model.system.box):.2f} r_c, dt {float(model.dt):g} τ", flush=True)
    best = {}
    for skin in args.skins_lammps:
        rate, parts = _lammps_loop(model, skin, args.steps, 1, cores, executables)
        best["lammps"] = max(best.get("lammps", (0.0, None)), (rate, skin))
        split = ", ".join(f"{k} {v:.2f}" for k, v in parts.items())
        print(f"  LAMMPS 1 rank, skin {skin}: {rate:.1f} steps/s (loop time; ms per step: {split})", flush=True)
    for dtype in ("f64", "f32"):
        for skin in args.skins:
            cpu, wall, per, parts = _ours_rate(model, skin, args.steps, dtype)
            best[dtype] = max(best.get(dtype, (0.0, None)), (cpu, skin))
            split = ", ".join(f"{k} {v:.2f}" for k, v in parts.items())
            print(f"  ours {dtype}, skin {skin}: {cpu:.1f} steps per CPU-s (wall {wall:.1f}/s, {per:.2f} "
                  f"steps/rebuild; CPU ms per step: {split})", flush=True)
    rate2, _ = _lammps_loop(model, best["lammps"][1], args.steps, 2, cores, executables)
    print(f"  LAMMPS 2 ranks at its best skin {best['lammps'][1]}: {rate2:.1f} steps/s (loop time), "
          f"parallel efficiency {rate2 / (2 * best['lammps'][0]):.3f}", flush=True)
    for dtype in ("f64", "f32"):
        print(f"  best vs best, one core each: ours {dtype} (skin {best[dtype][1]}) / LAMMPS (skin "
              f"{best['lammps'][1]}) = {best[dtype][0] / best['lammps'][0]:.3f}", flush=True)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="what")
    v = sub.add_parser("validate")
    v.add_argument("--samples-jax", type=int, default=16000)
    v.add_argument("--samples-lammps", type=int, default=80000)
    w = sub.add_parser("water")
    w.add_argument("--samples-jax", type=int, default=1200)
    w.add_argument("--samples-lammps", type=int, default=4000)
    w.add_argument("--every", type=int, default=10)
    w.add_argument("--body-damp-tau", type=float, default=None,
                   help="basal-body thermostat damping time, τ (default: the builder's Stokes friction)")
    a = sub.add_parser("areas")
    a.add_argument("--samples", type=int, default=4000)
    s = sub.add_parser("scale")
    s.add_argument("--steps", type=int, default=400)
    s.add_argument("--skins", type=float, nargs="+", default=[0.1, 0.2, 0.3], help="ours")
    s.add_argument("--skins-lammps", type=float, nargs="+", default=[0.05, 0.1, 0.2, 0.3])
    args = p.parse_args()
    steps = {"validate": validate, "water": water, "areas": areas, "scale": scale}
    if args.what is None:  # `make bench`: every part at its defaults
        for name, fn in steps.items():
            fn(p.parse_args([name]))
    else:
        steps[args.what](args)


if __name__ == "__main__":
    main()
