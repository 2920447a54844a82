"""DPD engine: Groot–Warren validation at length, and speed against LAMMPS `pair_style dpd`.

    python benchmarks/dpd.py validate [--box 8] [--steps 20000]
    python benchmarks/dpd.py speed [--sizes 3000 32000] [--steps 200] [--skins 0.1 0.2 0.3]
                                   [--lammps-skins 0.02 0.05 0.1 0.2 0.3]
                                   [--policy cells|jax-md] [--device auto|cpu|gpu]
    python benchmarks/dpd.py viscosity [--box 5] [--steps 10000] [--nemd-steps 10000] [--amplitude 0.2]
    python benchmarks/dpd.py transport [--box 5] [--steps 40000] [--nemd-boxes 5 7] [--peer-steps 100000]

`validate` prints ⟨T⟩, P (full virial), g(r) first peak and D against Groot & Warren (1997)
for dt = 0.01 and 0.04 (ρ = 3, a = 25, γ = 4.5, k_BT = 1, λ = 0.5), with block standard errors.
`speed` prints particle-steps per second of jaxcilia.dpd (float64 and float32) and, when the
`lammps` Python package imports, of LAMMPS on the same system in the same run (each engine over
its own skins, the ratio taken best against best), and a breakdown of a step: one list rebuild
and one pair-force pass (each timed as 20 calls in one compiled loop, `_onecore.step_parts`),
steps per rebuild, and the rest of the step (integration, thermo, loop). The process pins
itself to one core before XLA starts (XLA's CPU client otherwise runs threads on every core)
and LAMMPS runs in it with OMP_NUM_THREADS=1; rates are per CPU-second, which stays meaningful
on a shared machine, with wall-clock rates beside them. On an accelerator (`--device gpu`, detected by default)
jaxcilia is rated by wall clock against LAMMPS on one CPU core.

Measured 2026-12-14 (old engine) on the project's 2-core CPU box, load average 8–12, CPU only:

    validate --box 5 --steps 8000 (N = 375)      dt = 0.01            dt = 0.04
      <T>                                        0.997 ± 0.005        1.032 ± 0.002
      P (full virial)                            23.652 ± 0.017       23.834 ± 0.008
      g(r) first peak                            1.169 at r = 0.870   1.153 at r = 0.870
      D                                          0.278                0.299 (L = 5; GW 0.31)
    20000-step runs, dt = 0.04, three seeds: <T> = 1.0268 / 1.0294 / 1.0271, P = 23.82–23.83;
    float32: <T> = 1.031 / 1.028, P = 23.84 / 23.83 (same as float64 within error).
    LAMMPS pair_style dpd, same box, 20000 steps, three seeds: <T> = 1.025–1.031, P = 23.82–23.84
    (dt = 0.04); <T> = 1.003–1.007, P = 23.67–23.69 (dt = 0.01).
    speed, host k-d-tree rebuilds, M particle-steps per CPU-s: N = 3000: f64 0.099, f32 0.125,
    LAMMPS 0.525 (ratio 0.19 / 0.24); N = 32000: f64 0.069, f32 0.088, LAMMPS 0.531 (0.13 / 0.17).

Measured 2026-12-16, compact half list built inside the compiled step (policy "cells"), quiet
machine (load < 1 at the start), CPU only (no GPU was lent):

    validate --box 5 --steps 8000               dt = 0.01            dt = 0.04
      <T>                                        1.0018 ± 0.0047      1.0285 ± 0.0016
      P (full virial)                            23.664 ± 0.020       23.829 ± 0.006
      g(r) first peak                            1.169 at r = 0.870   1.159 at r = 0.870
      D                                          0.286                0.299
      LAMMPS, same box, same run: <T>, P         1.0052, 23.686       1.0244, 23.819

    speed --sizes 3000 32000 --steps 100 --skins 0.3 0.4, M particle-steps per CPU-s
    (ms per step: rebuild / force / rest; steps per rebuild):
      N      skin  jaxcilia f64                   jaxcilia f32     LAMMPS
      3000   0.3   0.575 (3.70 / 1.04 / 0.47; 1.0)  0.622            0.842
      3000   0.4   0.596 (3.35 / 1.80 / 1.46; 1.9)  0.706            1.203
      32000  0.3   0.438 (35.7 / 19.9 / 17.4; 1.0)  0.568            0.895
      32000  0.4   0.391 (55.2 / 18.2 / 22.8; 1.35) 0.558            0.955
      best vs best: N = 3000 f64 0.50, f32 0.59; N = 32000 f64 0.46, f32 0.59.

That was still below the ≥ 1× target. What limited it: the rebuild (about half the step, every step at
dt = 0.04, skin 0.3, as in LAMMPS): ~160 padded window candidates per particle for ~14 real
pairs (LAMMPS's bins test ~50, unpadded, in C), an XLA-CPU argsort of the cell keys (7–8 ms at
32k) and the compaction (~12 ns per pair); then the force pass's fused gathers (~24 ns per list
entry) and scatter (~5 ns per element).

Measured 2026-12-25, the windows laid end to end (no padding to the widest; `_pairlist`):

    speed 2026-12-25 (defaults; the process pinned to one core with XLA's threads, load 1–2;
    the whole-cell benchmark ran on the other core for part of it), best skin of each:
      N = 3000:  ours f64 0.905 (skin 0.1), f32 1.276 (0.1); LAMMPS 1.072 (0.02): 0.84 / 1.19
      N = 32000: ours f64 1.011 (0.1), f32 1.059 (0.1); LAMMPS 0.967 (0.05): 1.05 / 1.10
    At dt = 0.04 both rebuild every step at every skin; ours is then mostly the rebuild (at
    32k, skin 0.1: rebuild 22–24 ms, pair 4.5–5.3 ms per step).

`transport` runs every transport estimator at its default against a LAMMPS peer on the same fluid
(same ρ, a, γ, dt, velocity-Verlet): ours — η from `green_kubo_plateau` (the five traceless
components recorded every step inside the compiled loop by `Simulation.record(keep=...)`, the
plateau rule's cut-off), η(k) by cosine shear at each `--nemd-boxes` and `viscosity_k_to_zero`,
D from `vacf_diffusion` and from `self_diffusion_se` (window 5–25 m·D/k_BT), each also with
`yeh_hummer`; the peer's — LAMMPS's own `fix ave/correlate` (the same five components, trapezoid
to `--peer-t-cut`), `compute msd` and `compute vacf`, in independent blocks for its error. It prints each
pair with the difference in combined standard errors.
Measured 2026-12-18 at the short setting (shared CPU, load ≈ 20; `transport --box 4 --steps 2000
--blocks 4 --nemd-boxes 4 5 --nemd-steps 1000 --peer-steps 4000`, N = 192): η_GK 0.740 ± 0.027
(t_cut 0.32) vs LAMMPS 1.023 ± 0.068, −3.9 combined se. Both sides were wrong, neither engine:
  - our plateau rule reported the integral at the start t of the interval it had found flat,
    which on DPD's slowly rising running integral is about one se low at every run length
    (LAMMPS's own per-step stress, L = 5, 100 000 steps, cut into runs of 4 000 / 10 000 /
    20 000 / 100 000 steps: 0.780 / 0.807 / 0.824 / 0.838, against 0.85 integrated to 3–4 τ).
    The rule now reports at 2t (docs/science.md §5.1): 0.811 / 0.833 / 0.846 / 0.850.
  - the peer's 1.023 ± 0.068 is four blocks of 40 τ: the same code at 40 000 steps (L = 4, 10
    blocks) gives 0.831 ± 0.027, at 100 000 steps (L = 5) 0.859 ± 0.026.
  - the stress is the same: the traceless-stress autocorrelation ×V/k_BT at lags 0, 1, 2, 3 steps
    is 13.22, 5.60, 3.60, 1.78 for ours (40 000 steps) and 13.13, 5.53, 3.52, 1.71 for LAMMPS's
    `pair_style dpd` virial (100 000 steps), which holds the conservative, dissipative and random
    pair forces as ours does; the random force's white part sits in c(0), whose trapezoid
    half-weight is its one-sided integral.
Measured 2026-12-18, L = 5 (N = 375), dt = 0.04, 10 blocks, load ≈ 10 (our run alone, then the
peer alone: a whole `transport` run at this length is over 8 min on the shared CPU):
    η_GK, ours (`green_kubo_plateau` at its defaults, 40 000 steps, t_cut 3.84)  0.896 ± 0.017 (1.9 %)
    η, LAMMPS (fix ave/correlate, 100 000 steps, trapezoid to 4 τ)              0.859 ± 0.026 (3.0 %)
    difference +1.2 combined se (ratio 1.043); our estimator on LAMMPS's per-step stress: 0.850 ± 0.016
    (+1.96 combined se from ours: within 2 se, but 10-block errors of a tail this slow are
    optimistic, cf. the three boxes of `viscosity` below)
    running η(t), ours: 0.739 (0.2 τ), 0.788 (0.5), 0.840 (1), 0.890 (2), 0.903 (3), 0.889 (4)
    D, ours then (5000 steps, error from particle groups): MSD 0.302 ± 0.002 against LAMMPS (10
    blocks, one origin each) 0.288 ± 0.006, +2.2 combined se.
Measured 2026-12-18, L = 5, dt = 0.04, load ≈ 5–7 (CI beside), in three runs of this sub-command,
each alone: ours `transport --nemd-boxes --peer-steps 0` (40 000 steps, 89 s recording), the
cosine shear `transport --steps 0 --peer-steps 0` (A = 0.2, 20 000 steps at L = 5, 6, 7: 70,
95, 99 s), the peer `transport --steps 0 --nemd-boxes` (100 000 steps in 50 blocks of 80 τ, 63 s):
    quantity          jaxcilia            LAMMPS              combined se
    η_GK              0.896 ± 0.017       0.900 ± 0.024       −0.1
    η(k→0), cosine    0.867 ± 0.015       0.900 ± 0.024       −1.2   (η(2π/L) 0.799 ± 0.009, 0.819 ± 0.004,
                                                                  0.832 ± 0.006 at L = 5, 6, 7; each within 0.1 se
                                                                  of η₀ + c·k², c = −0.044; L = 5, 7 alone: 0.867)
    D, MSD            0.2963 ± 0.0009     0.2952 ± 0.0034     +0.3   (window 1.4–7.2 τ; se from 10 time blocks)
    D, VACF           0.2969 ± 0.0011     0.2975 ± 0.0072     −0.1   (t_cut 6.9 τ)
    D∞, MSD + YH      0.3309 ± 0.0011     0.3296 ± 0.0036     +0.3
    D∞, VACF + YH     0.3314 ± 0.0012     0.3319 ± 0.0072     −0.1
    ⟨T⟩               1.0282              1.0285
  The old +2.2 se was noise on both sides: our 5000-step 0.302 (40 000 steps: 0.2963), and the
  peer's 10 blocks (its 100 000 steps in 10 blocks gave 0.288 ± 0.006, in 50 blocks 0.2952 ±
  0.0034: the same code, the same seed). Both of ours ran with `LIST_MARGIN` (no recompiles). On this fluid our
  time-block error of D (0.0009) is close to the particle groups' (0.0008); the groups' error is
  0.43× the true scatter on a walk with a shared part (tests/test_dpd_observables.py).
  Cosine shear at L = 5: A = 0.1 gives 0.776 ± 0.012, A = 0.2 0.799 ± 0.009 (+1.5 se, no shear
  thinning at A = 0.2, max shear rate ≈ 0.6).
  D depends on dt, in both engines (velocity-Verlet's ⟨T⟩ rises with dt): ours at dt = 0.02
  (40 000 steps) D_MSD 0.2870 ± 0.0014, D_VACF 0.2871 ± 0.0017, ⟨T⟩ 1.0093, η_GK 0.866 ± 0.017;
  LAMMPS at dt = 0.02 (`--dt 0.02`, 100 000 steps, 50 blocks, 36 s) D_MSD 0.2888 ± 0.0034
  (ours −0.5 se), D_VACF 0.2918 ± 0.0057 (−0.8 se), ⟨T⟩ 1.0085, η 0.842 ± 0.038 (+0.6 se).
The "right number" for this fluid at L = 5 is therefore η ≈ 0.85–0.90 (k_BT τ/r_c³); Groot &
Warren's kinetic theory, 45k_BT/(2πγρr_c³) + 2πγρ²r_c⁵/1575 = 0.69, ignores the conservative
force and is a lower estimate. A 50 % list margin (`LIST_MARGIN`) keeps these runs from
recompiling: at the default 5 % a 20 000-step record of this box did not finish in 10 min.

`viscosity` measures the shear viscosity of the same fluid two ways in one run: Green–Kubo from
the per-step off-diagonal pressure tensor (pxy, pxz, pyz of `thermo`, every virial included;
`green_kubo_viscosity`, trapezoid to t_cut, block errors), and periodic-shear NEMD with a
`CosineForce` drive f_x = A cos(2πz/L) (Hess 2002; `cosine_shear_viscosity`).
Measured 2026-12-16, same box, shared load ~12, dt = 0.04, N = 375 (L = 5):

    viscosity --steps 40000 --nemd-steps 20000 --amplitude 0.1 --t-cut 3
      GK running integral eta(t): 0.765 (t=0.2), 0.813 (0.5), 0.869 (1), 0.866 (2), 0.855 (3)
      eta_GK   = 0.855 ± 0.036 (t_cut = 3, 10 blocks of 160 time units)
      eta_NEMD = 0.812 ± 0.015 (A = 0.1, v0 = 0.234 ± 0.004, max shear rate 0.29, <T> = 1.037)
      eta_GK / eta_NEMD = 1.05 ± 0.05
    defaults (--steps 10000 --nemd-steps 10000 --amplitude 0.2 --t-cut 2):
      eta_GK = 0.900 ± 0.071, eta_NEMD = 0.814 ± 0.016 (shear rate 0.59, <T> = 1.076), ratio 1.11 ± 0.09
    NEMD at A = 0.1 over 10000 steps: 0.818 ± 0.022 (no shear thinning resolved between A = 0.1 and 0.2)
    --box 6 --steps 20000 --nemd-steps 10000 --amplitude 0.07 (N = 648):
      eta_GK = 0.887 ± 0.026, eta_NEMD = 0.796 ± 0.024 (shear rate 0.25), ratio 1.11 ± 0.05
    --box 8 --steps 10000 --nemd-steps 10000 --amplitude 0.05 (N = 1536):
      eta_GK = 0.731 ± 0.047, eta_NEMD = 0.844 ± 0.015 (shear rate 0.23), ratio 0.87 ± 0.06
    Over the three boxes: eta_GK = 0.853 ± 0.019, eta_NEMD = 0.823 ± 0.010 (inverse-variance means),
    ratio 1.04 ± 0.03. The three GK values scatter more than their 10-block errors (chi² ≈ 8.5 on
    2 dof), so read those errors as optimistic by ~2×; NEMD measures η(k = 2π/L), GK η(k → 0).
"""

import argparse
import ctypes
import importlib.util
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")  # LAMMPS on one core (an idle OpenMP team spins on a busy machine)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxcilia.dpd as D  # noqa: E402
from _onecore import CORE, pin_this_process, settled_run, step_parts, timed  # noqa: E402

GROOT_WARREN = {0.01: {"T": 1.003}, 0.04: {"T": 1.029, "P": 23.85, "D": 0.31}}
P_LIMIT, GR_PEAK, GR_R = 23.65, 1.16, 0.86


def block_se(x, n_blocks=20):
    """Standard error of the mean of a correlated series from `n_blocks` block means."""
    b = np.asarray(x)[: len(x) // n_blocks * n_blocks].reshape(n_blocks, -1).mean(axis=1)
    return b.std(ddof=1) / np.sqrt(n_blocks)


def validate(box, steps):
    for dt in (0.01, 0.04):
        system, R = D.groot_warren_fluid(box, dt=dt)
        sim = D.Simulation.start(system, jax.random.key(1), R, skin=0.6)
        sim.run(int(20 / dt), thermo_every=int(5 / dt))
        every = 5
        frames, rows = [], []
        for _ in range(steps // every):
            rows += sim.run(every, thermo_every=every)
            frames.append(np.asarray(sim.state.position))
        T = np.array([r["temperature"] for r in rows])
        P = np.array([r["pressure"] for r in rows])
        r, g = D.radial_distribution(np.array(frames[::20]), box, 2.0, 100)
        k = int(np.argmax(g))
        frame_dt = every * dt
        Dself = D.self_diffusion(np.array(frames), box, frame_dt, (int(2 / frame_dt), int(8 / frame_dt)))
        ref = GROOT_WARREN[dt]
        print(f"dt={dt}: N={system.n} steps={steps} rebuilds/step={sim.rebuilds / (steps + 500):.2f}")
        print(f"  <T>  = {T.mean():.4f} ± {block_se(T):.4f}   (Groot–Warren {ref['T']})")
        print(f"  P    = {P.mean():.3f} ± {block_se(P):.3f}   "
              f"(Groot–Warren {ref.get('P', '—')}, dt→0 {P_LIMIT})")
        print(f"  g(r) peak {g[k]:.3f} at r = {r[k]:.3f}   (Groot–Warren {GR_PEAK} at {GR_R})")
        print(f"  D    = {Dself:.4f}   (Groot–Warren {ref.get('D', '—')})", flush=True)
        if importlib.util.find_spec("lammps") is not None:
            T_l, P_l = lammps_thermo(box, dt, steps)
            print(f"  LAMMPS pair_style dpd, same box: <T> = {T_l:.4f}, P = {P_l:.3f}", flush=True)


def jax_rate(n, steps, skin, dtype, policy):
    """(wall, CPU) particle-steps/s, steps per rebuild and the per-step breakdown (CPU ms)."""
    box = (n / 3.0) ** (1 / 3)
    system, R = D.groot_warren_fluid(box, dtype=dtype)
    sim = D.Simulation.start(system, jax.random.key(0), R, skin=skin, policy=policy)
    wall, cpu, per = settled_run(sim, steps, 100)
    parts = step_parts(sim) if policy == "cells" else {}
    if parts:
        parts["rebuild"] /= per  # per step
    return n * steps / wall, n * steps / cpu, per, parts


def _lammps(box, skin, dt, seed=12345):
    """A LAMMPS instance holding the same fluid (ρ = 3, a = 25, γ = 4.5, velocity-Verlet = λ ½)."""
    ctypes.CDLL(os.path.join(sys.prefix, "lib", "libmpi.so.12"), mode=ctypes.RTLD_GLOBAL)
    import lammps

    lmp = lammps.lammps(cmdargs=["-screen", "none", "-log", "none", "-nocite"])
    lmp.commands_string(f"""
        units lj
        atom_style atomic
        comm_modify vel yes
        region box block 0 {box} 0 {box} 0 {box}
        create_box 1 box
        create_atoms 1 random {int(round(3 * box**3))} {seed} box
        mass 1 1.0
        pair_style dpd 1.0 1.0 {seed + 1}
        pair_coeff * * 25.0 4.5 1.0
        neighbor {skin} bin
        neigh_modify every 1 delay 0 check yes
        velocity all create 1.0 {seed + 2} mom yes
        timestep {dt}
        fix 1 all nve
        run {int(10 / dt)}
        reset_timestep 0
    """)
    return lmp


def lammps_thermo(box, dt, steps):
    """LAMMPS ⟨T⟩ (3N − 3 dof, as ours) and ⟨P⟩ over `steps` steps."""
    lmp = _lammps(box, 0.3, dt)
    lmp.commands_string(f"""
        variable T equal temp
        variable P equal press
        fix avg all ave/time 1 {steps} {steps} v_T v_P
        run {steps}
        variable Tm equal f_avg[1]
        variable Pm equal f_avg[2]
    """)
    out = lmp.extract_variable("Tm"), lmp.extract_variable("Pm")
    lmp.close()
    return out


def lammps_rate(n, steps, skin):
    lmp = _lammps((n / 3.0) ** (1 / 3), skin, 0.04)
    wall, cpu = timed(lambda: lmp.command(f"run {steps}"))
    lmp.close()
    return n * steps / wall, n * steps / cpu


def speed(sizes, steps, skins, lammps_skins, policy, device):
    have_lammps = importlib.util.find_spec("lammps") is not None
    if device != "gpu":  # XLA's threads and in-process LAMMPS on one core
        pin_this_process()
    print(f"backend={jax.default_backend()} device={jax.devices()[0]} policy={policy} "
          f"pinned to core {CORE if device != 'gpu' else 'none'} (load {os.getloadavg()[0]:.2f})")
    for n in sizes:
        best = {}
        for skin in skins:
            for name, dtype in (("f64", jnp.float64), ("f32", jnp.float32)):
                wall, cpu, per, parts = jax_rate(n, steps, skin, dtype, policy)
                rate = wall if device == "gpu" else cpu
                best[name] = max(best.get(name, (0.0, None)), (rate, skin))
                split = ", ".join(f"{k} {v:.2f}" for k, v in parts.items())
                print(f"N={n} skin={skin} jaxcilia {name}: {cpu / 1e6:.3f} M particle-steps per CPU-s "
                      f"(wall {wall / 1e6:.3f} M/s, {per:.2f} steps/rebuild; CPU ms per step: {split})",
                      flush=True)
        for skin in lammps_skins if have_lammps else ():
            wall, cpu = lammps_rate(n, steps, skin)
            best["lammps"] = max(best.get("lammps", (0.0, None)), (cpu, skin))
            print(f"N={n} skin={skin} LAMMPS: {cpu / 1e6:.3f} M particle-steps per CPU-s "
                  f"(wall {wall / 1e6:.3f} M/s)", flush=True)
        if have_lammps:
            what = "jaxcilia wall on the accelerator vs LAMMPS one core" if device == "gpu" \
                else "CPU time, one core each"
            print(f"N={n} best-vs-best ratio jaxcilia/LAMMPS ({what}; skins {best['f64'][1]}, "
                  f"{best['f32'][1]} / {best['lammps'][1]}): f64 {best['f64'][0] / best['lammps'][0]:.3f}, "
                  f"f32 {best['f32'][0] / best['lammps'][0]:.3f}", flush=True)
        else:
            print("LAMMPS not importable: pip install 'jaxcilia[bench]'", flush=True)


def off_diagonal_series(sim, steps):
    """Per-step (pxy, pxz, pyz) of `D.thermo` over `steps` steps, shape (steps, 3).

    One `run(1)` per step, read from the state (the log keeps only its own columns for now);
    the same series is `sim.run(steps, thermo_every=1)`'s columns once the log carries every
    key of `thermo`.
    """
    names = ("pxy", "pxz", "pyz")
    obs = jax.jit(lambda s: jnp.stack([D.thermo(sim.system, s)[k] for k in names]))
    out = np.empty((steps, 3))
    for k in range(steps):
        sim.run(1, thermo_every=1)
        out[k] = np.asarray(obs(sim.state))
    return out


def viscosity(box, dt, steps, nemd_steps, amplitude, t_cut, n_blocks):
    """Green–Kubo η from the per-step off-diagonal pressure tensor, against cosine-shear NEMD."""
    system, R = D.groot_warren_fluid(box, dt=dt)
    sim = D.Simulation.start(system, jax.random.key(3), R, skin=0.6)
    sim.run(int(10 / dt), thermo_every=int(10 / dt))
    p = off_diagonal_series(sim, steps)
    eta, se, t, running = D.green_kubo_viscosity(p, dt, system.volume, float(system.table.kT),
                                                 t_cut, n_blocks)
    print(f"N={system.n} L={box} dt={dt}: Green–Kubo over {steps} steps ({steps * dt:g} time units), "
          f"t_cut={t_cut}, {n_blocks} blocks")
    for tc in (0.0, 0.2, 0.5, 1.0, 2.0, 3.0):
        if tc <= t_cut:
            print(f"  running integral eta(t={tc:g}) = {running[int(round(tc / dt))]:.4f}")
    print(f"  eta_GK   = {eta:.4f} ± {se:.4f}", flush=True)
    drive = D.CosineForce(amplitude, box)
    sheared = D.DPDSystem(system.table, box=system.box, species=system.species,
                          inv_mass=system.inv_mass, dt=dt, external=drive)
    sim = D.Simulation.start(sheared, jax.random.key(4), R, skin=0.6)
    rise = 3.0 * 3.0 * box**2 / (4 * np.pi**2 * 0.85)  # 3 decay times ρL²/(4π²η) of the profile
    sim.run(int(10 / dt + rise / dt) // 10 * 10, thermo_every=10)
    every, xs, vs, temps = 10, [], [], []
    for _ in range(nemd_steps // every):
        temps.append(sim.run(every, thermo_every=every)[-1]["temperature"])
        xs.append(np.asarray(sim.state.position))
        vs.append(np.asarray(sim.state.velocity))
    eta_n, se_n, v0, v0_se = D.cosine_shear_viscosity(np.array(xs), np.array(vs), box, amplitude,
                                                      n_blocks)
    print(f"  cosine NEMD A={amplitude} over {nemd_steps} steps: v0 = {v0:.4f} ± {v0_se:.4f} "
          f"(max shear rate {2 * np.pi / box * v0:.3f}), <T> = {np.mean(temps):.4f}")
    print(f"  eta_NEMD = {eta_n:.4f} ± {se_n:.4f}")
    print(f"  eta_GK / eta_NEMD = {eta / eta_n:.3f} ± {np.hypot(se / eta_n, eta * se_n / eta_n**2):.3f}",
          flush=True)


PRESSURE_COLUMNS = ("pxx", "pyy", "pzz", "pxy", "pxz", "pyz")
LIST_MARGIN = 1.5
"""`Simulation`'s list capacity margin in `transport` (see there)."""


def lammps_transport(box, dt, steps, n_blocks, t_gk, every_msd, seed=777):
    """The peer: LAMMPS on the same fluid, its own correlators. Per block (steps/n_blocks each):
    η = V/k_BT·trap() of `fix ave/correlate` over the five traceless components to t_gk, D from
    `compute msd` (slope 6D over the block's second half, one origin per block) and from
    `compute vacf` (trapezoid to t_gk, one origin per block).
    Returns {name: (mean, se)} and ⟨T⟩."""
    lmp = _lammps(box, 0.3, dt, seed)
    n_lag = int(round(t_gk / dt))
    block = steps // n_blocks
    lmp.commands_string(f"""
        variable pxy equal pxy
        variable pxz equal pxz
        variable pyz equal pyz
        variable d1 equal 0.5*(pxx-pyy)
        variable d2 equal (pxx+pyy-2*pzz)/(2*sqrt(3))
        variable T equal temp
        thermo_style custom step temp press
    """)
    weights = np.full(n_lag + 1, dt)
    weights[[0, -1]] *= 0.5
    eta, d_msd, d_vacf, temps = [], [], [], []
    for b in range(n_blocks):
        lmp.commands_string(f"""
            reset_timestep 0
            compute msd{b} all msd com yes
            compute vacf{b} all vacf
            fix gk all ave/correlate 1 {n_lag + 1} {block} v_pxy v_pxz v_pyz v_d1 v_d2 type auto ave one
            fix tt all ave/time 1 {block} {block} v_T
            run 0
        """)
        vacf, msd = [], []
        for _ in range(n_lag + 1):  # one origin per block, every step to t_gk
            vacf.append(lmp.extract_compute(f"vacf{b}", 0, 1)[3])
            lmp.command("run 1 pre no post no")
        lmp.command(f"run {every_msd - (n_lag + 1) % every_msd} pre no post no")
        while lmp.get_thermo("step") < block:
            msd.append((lmp.get_thermo("step"), lmp.extract_compute(f"msd{b}", 0, 1)[3]))
            lmp.command(f"run {every_msd} pre no post no")
        c = np.array([[lmp.extract_fix("gk", 0, 2, i, 2 + k) for k in range(5)] for i in range(n_lag + 1)])
        T = float(lmp.extract_fix("tt", 0, 0))
        temps.append(T)
        eta.append(float(box**3 / T * np.sum(weights @ c) / 5.0))
        d_vacf.append(float(np.sum(weights * np.array(vacf)) / 3.0))
        t, m = (np.array(v, dtype=np.float64) for v in zip(*msd))
        late = t >= 0.5 * block
        d_msd.append(float(np.polyfit(dt * t[late], m[late], 1)[0] / 6.0))
        lmp.commands_string(f"unfix gk\nunfix tt\nuncompute msd{b}\nuncompute vacf{b}")
    lmp.close()

    def ms(x):
        return float(np.mean(x)), float(np.std(x, ddof=1) / np.sqrt(len(x)))

    return {"eta": ms(eta), "D_msd": ms(d_msd), "D_vacf": ms(d_vacf)}, float(np.mean(temps))


def _nemd_eta(box, dt, steps, amplitude, n_blocks, seed):
    """η(k = 2π/L) from a cosine-shear run of the fluid (`cosine_shear_viscosity`)."""
    system, R = D.groot_warren_fluid(box, dt=dt, seed=seed, external=D.CosineForce(amplitude, box))
    sim = D.Simulation.start(system, jax.random.key(seed), R, skin=0.6, capacity=LIST_MARGIN)
    rise = 3.0 * 3.0 * box**2 / (4 * np.pi**2 * 0.85)  # 3 decay times ρL²/(4π²η) of the profile
    sim.run(int((10 + rise) / dt) // 10 * 10, thermo_every=10)
    frames = sim.record(steps // 10, every=10)
    eta, se, _, _ = D.cosine_shear_viscosity(frames["position"], frames["velocity"], box, amplitude, n_blocks)
    return eta, se


def _every_step(sim, steps):
    """Our run for `transport`: the pressure tensor, positions and velocities after every one of
    `steps` steps, recorded inside the compiled loop (`Simulation.record(keep=...)`, one
    observer, so one compile); returns (p (steps, 6), v, r (steps, N, 3), ⟨T⟩, wall s)."""
    def state_field(name):
        return lambda _system, state: getattr(state, name)

    keep = {**{k: None for k in PRESSURE_COLUMNS + ("temperature",)},
            "v_step": state_field("velocity"), "r_step": state_field("position")}
    t0 = time.perf_counter()
    rec = sim.record(steps // 500, every=500, keep=keep)
    wall = time.perf_counter() - t0
    p = np.stack([rec[k] for k in PRESSURE_COLUMNS], axis=1)
    return p, rec["v_step"], rec["r_step"], float(np.mean(rec["temperature"])), wall


def _ours(box, dt, steps, n_blocks):
    """Our equilibrium run of `transport`: η_GK and D (MSD, VACF, each with Yeh–Hummer)."""
    system, R = D.groot_warren_fluid(box, dt=dt)
    # a 50 % list margin: at the default 5 % a small box's list overflows and is refitted every
    # few thousand steps, each time with new capacities and so a new compile (minutes on a busy CPU)
    sim = D.Simulation.start(system, jax.random.key(5), R, skin=0.6, capacity=LIST_MARGIN)
    sim.run(int(10 / dt), thermo_every=int(10 / dt))
    p, v, r, kT, wall = _every_step(sim, steps)
    gk = D.green_kubo_plateau(p, dt, system.volume, kT, n_blocks)
    frame = 2  # VACF frames every 2 steps (0.08 τ at dt 0.04), MSD frames every 5
    vac = D.vacf_diffusion(v[::frame], frame * dt, n_blocks)
    tau_v = vac.value / kT  # velocity relaxation time m·D/k_BT (m = 1)
    msd_every = 5
    window = (max(1, int(round(5 * tau_v / (msd_every * dt)))), int(round(25 * tau_v / (msd_every * dt))))
    d_msd, d_msd_se = D.self_diffusion_se(r[::msd_every], box, msd_every * dt, window, n_blocks)
    print(f"N={system.n} L={box} dt={dt}: {steps} steps recorded in the compiled loop ({wall:.0f} s wall; "
          f"load {os.getloadavg()[0]:.1f}), <T> = {kT:.4f}, {n_blocks} blocks", flush=True)
    print(f"  eta_GK (five traceless components, plateau rule) = {gk.value:.4f} ± {gk.se:.4f} at t_cut = {gk.t_cut:.2f}")
    for tc in (0.2, 0.5, 1.0, 2.0, 3.0, 4.0):
        k = int(round(tc / dt))
        if k < gk.running.size:
            print(f"    running eta(t={tc:g}) = {gk.running[k]:.4f} ± {gk.running_se[k]:.4f}")
    print(f"  D_VACF = {vac.value:.4f} ± {vac.se:.4f} (t_cut {vac.t_cut:.2f}); D_MSD = {d_msd:.4f} ± {d_msd_se:.4f} "
          f"(window {window[0] * msd_every * dt:.2f}–{window[1] * msd_every * dt:.2f} = 5–25 m·D/k_BT, "
          f"se from {n_blocks} time blocks)", flush=True)
    ours = {"eta_GK": (gk.value, gk.se), "D_msd": (d_msd, d_msd_se), "D_vacf": (vac.value, vac.se)}
    for name in ("D_msd", "D_vacf"):
        ours[name + "_inf"] = D.yeh_hummer(*ours[name][:1], kT, gk.value, box, ours[name][1], gk.se)
    print("  Yeh–Hummer D∞: MSD {:.4f} ± {:.4f}, VACF {:.4f} ± {:.4f}".format(*ours["D_msd_inf"], *ours["D_vacf_inf"]))
    return ours


def transport(box, dt, steps, n_blocks, nemd_boxes, nemd_steps, amplitude, peer_steps, peer_blocks, peer_t_cut):
    """η (Green–Kubo plateau; cosine shear at two boxes → k → 0) and D (MSD, VACF, Yeh–Hummer)
    at their defaults, against LAMMPS on the same fluid (module docstring). `steps` 0, no
    `nemd_boxes` or `peer_steps` 0 leave that part out (to fit each run in a time limit)."""
    ours = _ours(box, dt, steps, n_blocks) if steps else {}
    ks, etas, ses = [], [], []
    for b in nemd_boxes:
        eta_k, se_k = _nemd_eta(b, dt, nemd_steps, amplitude, n_blocks, seed=11)
        ks.append(2 * np.pi / b)
        etas.append(eta_k)
        ses.append(se_k)
        print(f"  eta(k = 2π/{b:g}) cosine shear A={amplitude} over {nemd_steps} steps = {eta_k:.4f} ± {se_k:.4f} "
              f"(load {os.getloadavg()[0]:.1f})", flush=True)
    if len(ks) > 1:
        eta0, eta0_se, c = D.viscosity_k_to_zero(ks, etas, ses)
        ours["eta(k→0) NEMD"] = (eta0, eta0_se)
        print(f"  eta(k→0) = {eta0:.4f} ± {eta0_se:.4f} (η(k) = η₀ + c·k², c = {c:.3f})")
    if importlib.util.find_spec("lammps") is None or peer_steps == 0:
        print("no peer run (--peer-steps 0)" if peer_steps == 0 else "LAMMPS not importable: pip install 'jaxcilia[bench]'")
        return
    t0 = time.perf_counter()
    peer, T_l = lammps_transport(box, dt, peer_steps, peer_blocks, peer_t_cut, every_msd=10)
    print(f"LAMMPS, same fluid, {peer_steps} steps in {peer_blocks} blocks ({time.perf_counter() - t0:.0f} s wall), "
          f"<T> = {T_l:.4f}; η by fix ave/correlate to t = {peer_t_cut:g}, D by compute msd and compute vacf:")
    eta_l, eta_l_se = peer["eta"]
    for name, (d, se) in list(peer.items()):
        if name != "eta":
            peer[name + "_inf"] = D.yeh_hummer(d, T_l, eta_l, box, se, eta_l_se)
    for name, (b, sb) in peer.items():
        print(f"  {name:15s} LAMMPS {b:.4f} ± {sb:.4f} ({sb / b:.1%})")
    peer["eta_GK"] = peer["eta(k→0) NEMD"] = peer["eta"]
    for name, (a, sa) in ours.items():
        b, sb = peer[name]
        z = (a - b) / np.hypot(sa, sb)
        print(f"  {name:15s} jaxcilia {a:.4f} ± {sa:.4f} ({sa / a:.1%})   LAMMPS {b:.4f} ± {sb:.4f} ({sb / b:.1%})   "
              f"ratio {a / b:.3f}   (difference {z:+.2f} combined se)", flush=True)


def main():
    jax.config.update("jax_enable_x64", True)
    if "JAXCILIA_CACHE_DIR" in os.environ:  # a persistent compilation cache, as the notebooks take it
        jax.config.update("jax_compilation_cache_dir", os.environ["JAXCILIA_CACHE_DIR"])
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="mode", required=True)
    v = sub.add_parser("validate")
    v.add_argument("--box", type=float, default=8.0)
    v.add_argument("--steps", type=int, default=20000)
    s = sub.add_parser("speed")
    s.add_argument("--sizes", type=int, nargs="+", default=[3000, 32000])
    s.add_argument("--steps", type=int, default=200)
    s.add_argument("--skins", type=float, nargs="+", default=[0.1, 0.2, 0.3], help="ours")
    s.add_argument("--lammps-skins", type=float, nargs="+", default=[0.02, 0.05, 0.1, 0.2, 0.3])
    s.add_argument("--policy", default="cells", choices=["cells", "jax-md"])
    s.add_argument("--device", default="auto", choices=["auto", "cpu", "gpu"],
                   help="gpu: run jaxcilia on the accelerator (rates by wall clock); auto detects it")
    e = sub.add_parser("viscosity")
    e.add_argument("--box", type=float, default=5.0)
    e.add_argument("--dt", type=float, default=0.04)
    e.add_argument("--steps", type=int, default=10000)
    e.add_argument("--nemd-steps", type=int, default=10000)
    e.add_argument("--amplitude", type=float, default=0.2)
    e.add_argument("--t-cut", type=float, default=2.0)
    e.add_argument("--blocks", type=int, default=10)
    t = sub.add_parser("transport")
    t.add_argument("--box", type=float, default=5.0)
    t.add_argument("--dt", type=float, default=0.04)
    t.add_argument("--steps", type=int, default=40000, help="0: no equilibrium run of ours")
    t.add_argument("--blocks", type=int, default=10)
    t.add_argument("--nemd-boxes", type=float, nargs="*", default=[5.0, 6.0, 7.0], help="none: no cosine shear")
    t.add_argument("--nemd-steps", type=int, default=20000)
    t.add_argument("--amplitude", type=float, default=0.2)
    t.add_argument("--peer-steps", type=int, default=100000)
    t.add_argument("--peer-blocks", type=int, default=50, help="the peer's blocks, one MSD/VACF origin each")
    t.add_argument("--peer-t-cut", type=float, default=4.0, help="the peer's Green–Kubo and VACF cut-off, τ")
    a = p.parse_args()
    if a.mode == "transport":
        transport(a.box, a.dt, a.steps, a.blocks, a.nemd_boxes, a.nemd_steps, a.amplitude, a.peer_steps,
                  a.peer_blocks, a.peer_t_cut)
    elif a.mode == "validate":
        validate(a.box, a.steps)
    elif a.mode == "viscosity":
        viscosity(a.box, a.dt, a.steps, a.nemd_steps, a.amplitude, a.t_cut, a.blocks)
    else:
        device = a.device if a.device != "auto" else ("gpu" if jax.default_backend() == "gpu" else "cpu")
        speed(a.sizes, a.steps, a.skins, a.lammps_skins, a.policy, device)


if __name__ == "__main__":
    main()
