"""Benchmark (issue 21, item 3): an imposed OU basal-body displacement against eq 7.

1. Table over τ_bb and L (default shell cilium, k_T = 15.5 pN/µm, the paper's value): the
   beam's active tip MSD∞ (continuum closed form `models.basal_drive`, checked against the
   64-node Lyapunov) divided by eq 7's k_cil²MSD_bb/(k_eff γ₀L) at the same white intensity
   MSD_bb = 2⟨u²⟩τ_bb, and by the one-mode (lumped) OU answer; the white limit; the wall time
   of the closed form against its peer (the FE Lyapunov) in the same run.
   The same for white base motion cut off sharply at ω_c.
2. The paper's θ_bb: eq 7's active share of MSD∞, and the slow-body jitter giving the same term.
3. Coarse-grained cilium (implicit solvent, 8 bonds per doublet, body driven by `drive_body`):
   simulated tip MSD∞ ± block se against its exact linear response (inertial and overdamped)
   and the continuum beam, at two lengths, with the wall times.
3b. (`--modes-only`, exact) the driven tip variance mode by mode, the CG chains' overdamped modes
   (4, 8, 16 bonds, body held) against the beam's: rates, static transmission, shares.

Run: `.venv/bin/python benchmarks/basal_drive.py [--cg-steps 40000] [--no-cg | --cg-only | --modes-only]
[--dynamics inertial|overdamped] [--segments 8]`.
"""

import argparse
import time

import jax
import numpy as np
import scipy.linalg

import jaxcilia as jc
from jaxcilia.cgmodel import CGConfig, TipRun, build, drive_body, linear_tip_msd_inf, msd_inf_blocks
from jaxcilia.models import basal_drive as bd
from jaxcilia.models import cilium as cm
from jaxcilia.models import stochastic
from jaxcilia.solvers import _basal_drive as drive

K_T = 15.5
LENGTHS = (2.0, 4.0, 6.0, 8.0, 10.0)
TAUS = (1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0)


def tree(L):
    return jc.Cilium(geometry=jc.Geometry(length_um=L), trap=jc.Trap(K_T))


def ratios(L, tau, var=1.0):
    c = tree(L)
    k_cil, k_eff, gamma0 = (float(f(c)) for f in (cm.k_cilium, cm.k_eff, cm.drag_per_length))
    beam = 2 * float(bd.active_variance_beam(var, tau, cm.EI_pN_um2(c), gamma0, L, K_T))
    eq7 = k_cil**2 * (2 * var * tau) / (k_eff * gamma0 * L)
    lumped = 2 * float(bd.active_variance_lumped(var, tau, k_cil, K_T, gamma0 * L))
    return beam, eq7, lumped


def table():
    print(f"\n1. beam / eq 7 (white, MSD_bb = 2<u²>τ_bb)   [beam / lumped OU]   k_T = {K_T} pN/µm")
    print("τ_bb (s) " + "".join(f"{f'L = {L:g} µm':>22}" for L in LENGTHS))
    for tau in TAUS:
        row = []
        for L in LENGTHS:
            beam, eq7, lumped = ratios(L, tau)
            row.append(f"{beam / eq7:10.3g} [{beam / lumped:7.3g}]")
        print(f"{tau:8.0e} " + "".join(f"{r:>22}" for r in row))
    print("\ncorrelation times of the trapped tip, γ₀L/k_eff (s), and the slowest beam mode 1/λ₁ (s):")
    for L in LENGTHS:
        c = tree(L)
        lam1 = float(jc.solvers.beam_modes(c, 32).rates[0])
        print(f"  L = {L:4.1f} µm: γ₀L/k_eff = {float(cm.relaxation_time_s(c)):.3g}   1/λ₁ = {1 / lam1:.3g}")
    print("\nwhite limit (τ_bb → 0 at fixed MSD_bb) beam / eq 7:",
          ", ".join(f"L = {L:g}: {ratios(L, 1e-9)[0] / ratios(L, 1e-9)[1]:.0f}" for L in LENGTHS))


def cutoff_table():
    print("\n1b. white base motion cut off at ω_c: beam / eq 7's single mode under the same drive "
          "[beam / eq 7 as printed (no cut-off)]")
    print("ω_c (rad/s) " + "".join(f"{f'L = {L:g} µm':>22}" for L in LENGTHS))
    for omega_c in (1e2, 1e3, 1e4, 1e5, 1e6, 1e7):
        row = []
        for L in LENGTHS:
            c = tree(L)
            k_cil, k_eff, gamma0 = (float(f(c)) for f in (cm.k_cilium, cm.k_eff, cm.drag_per_length))
            beam = float(bd.active_variance_beam_cutoff(1.0, omega_c, cm.EI_pN_um2(c), gamma0, L, K_T))
            lumped = float(bd.active_variance_lumped_cutoff(1.0, omega_c, k_cil, K_T, gamma0 * L))
            eq7 = k_cil**2 / (2 * k_eff * gamma0 * L)
            row.append(f"{beam / lumped:9.3g} [{beam / eq7:8.3g}]")
        print(f"{omega_c:11.0e} " + "".join(f"{r:>22}" for r in row))


def timing():
    c = tree(5.0)
    args = (1.0, 1e-4, cm.EI_pN_um2(c), cm.drag_per_length(c), 5.0, K_T)
    bd.active_variance_beam(*args).block_until_ready()
    drive.driven_tip_variance(c, 1.0, 1e-4, 64).block_until_ready()
    t0 = time.perf_counter()
    for _ in range(20):
        cont = bd.active_variance_beam(*args).block_until_ready()
    t_cont = (time.perf_counter() - t0) / 20
    t0 = time.perf_counter()
    for _ in range(5):
        fe = drive.driven_tip_variance(c, 1.0, 1e-4, 64).block_until_ready()
    t_fe = (time.perf_counter() - t0) / 5
    fe_active = float(fe) - float(c.kbt_pN_um / cm.k_eff(c))
    print(f"\ncontinuum closed form {t_cont * 1e3:.2f} ms vs 64-node Lyapunov {t_fe * 1e3:.2f} ms "
          f"(ratio {t_fe / t_cont:.1f}×); relative difference {float(cont) / fe_active - 1:+.1e}")


def paper_theta():
    print("\n2. paper's θ_bb = 5.89e-6 µm⁴/pN (untreated), eq 7:")
    for L in LENGTHS:
        c = tree(L)
        k_cil, k_eff = float(cm.k_cilium(c)), float(cm.k_eff(c))
        total = float(stochastic.msd_inf_active(k_cil, K_T, L, 5.89e-6, c.kbt_pN_um))
        active = total - 2 * float(c.kbt_pN_um) / k_eff
        slow = active / (k_cil / k_eff) ** 2  # msd_bb of a slow body giving the same term
        print(f"  L = {L:4.1f} µm: active/MSD∞ = {active / total:.2e}; same term from a slow body with "
              f"msd_bb = {slow:.2e} µm² (rms {1e3 * np.sqrt(slow / 2):.2f} nm per axis)")


def cg(n_steps, var_um2=0.05, dynamics="inertial", segments=8):
    print(f"\n3. CG cilium ({dynamics} dynamics, {segments} bonds per doublet), body driven (⟨u²⟩ = {var_um2} µm², τ_bb = γ₀L/k_eff), {n_steps} steps,"
          " per-axis MSD∞ µm²:")
    for L in (2.0, 4.0):
        c = tree(L)
        tau = float(cm.relaxation_time_s(c))
        t0 = time.perf_counter()
        model = drive_body(build(c, CGConfig(n_segments=segments, n_cytoplasmic_mt=1, sheet_half_width_um=0.8,
                                             dynamics=dynamics)),
                           var_um2, tau)
        t_build = time.perf_counter() - t0
        dt_s = float(model.units.time_s_of(model.dt))
        print(f"  L = {L:g} µm: built and driven in {t_build:.1f} s; dt = {dt_s:.3g} s = τ_bb/{tau / dt_s:.0f}; "
              f"{n_steps} steps = {n_steps * dt_s / tau:.0f} τ_bb", flush=True)
        run = TipRun(model, jax.random.key(int(L)))
        every = 20
        run.sample(int(20 * tau / float(model.units.time_s_of(model.dt))) // every + 1, every)
        t0 = time.perf_counter()
        tips, _ = run.sample(n_steps // every, every)
        t_run = time.perf_counter() - t0
        msd, se = (v * float(model.units.length_um) ** 2 for v in msd_inf_blocks(tips, 20))
        t0 = time.perf_counter()
        inertial = linear_tip_msd_inf(model, var_um2, tau)
        over = linear_tip_msd_inf(model, var_um2, tau, overdamped=True)
        t_lin = time.perf_counter() - t0
        beam = 2 * float(drive.driven_tip_variance(c, var_um2, tau, 64))
        quasi = 2 * float(c.kbt_pN_um / cm.k_eff(c)) + 2 * var_um2 * float(cm.k_cilium(c) / cm.k_eff(c)) ** 2
        print(f"  L = {L:g} µm: simulated {msd:.4g} ± {se:.2g} | linear response inertial {inertial:.4g}, "
              f"overdamped {over:.4g} | beam {beam:.4g} | quasi-static {quasi:.4g}")
        own = over if dynamics == "overdamped" else inertial
        print(f"      (sim − {dynamics} linear response)/se = {(msd - own) / se:+.1f}; sim/beam = {msd / beam:.3f} "
              f"± {se / beam:.3f}; {dynamics} linear response/beam = {own / beam:.4f}; run {t_run:.1f} s "
              f"({t_run / n_steps * 1e3:.3f} ms/step), linear response {t_lin:.1f} s", flush=True)


def _modal(rates, coupling, tip, var, beta):
    """Per-mode share of the driven (active) tip variance, Σ_m c_n c_m g_n g_m var (1/(λ_n+β) + 1/(λ_m+β))/(λ_n+λ_m)
    (the modal Lyapunov form of `solvers._basal_drive`; sums to the active variance)."""
    cg_ = tip * coupling
    inv = 1.0 / (rates + beta)
    zz = var * np.outer(cg_, cg_) * (inv[:, None] + inv[None, :]) / (rates[:, None] + rates[None, :])
    return zz.sum(axis=1)


def modes_table(var_um2=0.05, segments=(4, 8, 16)):
    """The CG chains' overdamped modes (body held) against the beam's, mode by mode, at τ_bb = γ₀L/k_eff."""
    from jaxcilia.cgmodel._drive import _doublet_block

    print(f"\n3b. driven tip variance mode by mode (overdamped, ⟨u²⟩ = {var_um2} µm², τ_bb = γ₀L/k_eff): "
          "rate λ (1/s), static transmission c·g/λ, share of the active variance (µm²)")
    for L in (2.0, 4.0):
        c = tree(L)
        tau = float(cm.relaxation_time_s(c))
        system, tip = drive.driven_beam_system(c, var_um2, tau, 64)
        lam, g, t = (np.asarray(x) for x in (system.rates, system.coupling, tip[:-1]))
        share = _modal(lam, g, t, var_um2, 1.0 / tau)
        active = 2 * (float(drive.driven_tip_variance(c, var_um2, tau, 64)) - float(c.kbt_pN_um / cm.k_eff(c)))
        print(f"  L = {L:g} µm, beam (64 nodes): active MSD∞ {active:.4g} (modal sum {2 * share.sum():.4g})")
        for k in range(4):
            print(f"      mode {k + 1}: λ = {lam[k]:.4g}, c·g/λ = {t[k] * g[k] / lam[k]:+.4f}, 2·share = {2 * share[k]:.4g}")
        print(f"      modes 5–{lam.size}: 2·share = {2 * share[4:].sum():.4g}")
        for n_seg in segments:
            model = drive_body(build(c, CGConfig(n_segments=n_seg, n_cytoplasmic_mt=1, sheet_half_width_um=0.8,
                                                 dynamics="overdamped")), var_um2, tau)
            free, h, couple, gamma = _doublet_block(model)
            lam_r, v = scipy.linalg.eigh(h, np.diag(gamma))
            rows = np.searchsorted(free, np.asarray(model.tip))
            tip_x = v[3 * rows].mean(axis=0)  # tip centroid x per unit modal amplitude
            g_r = -(v.T @ couple)
            ts, ls = float(model.units.time_s), float(model.units.length_um)
            share_r = _modal(lam_r, g_r, tip_x, var_um2 / ls**2, ts / tau) * ls**2
            trans_r = tip_x * g_r / lam_r
            # degenerate modes (x and y polarisations) share one rate: sum their shares
            group = np.concatenate([[0], np.cumsum(np.diff(lam_r) > 1e-7 * lam_r[1:])])
            lam_r = np.array([lam_r[group == k][0] for k in range(group[-1] + 1)])
            share_r, trans_r = (np.bincount(group, weights=x) for x in (share_r, trans_r))
            keep = np.flatnonzero(np.abs(share_r) > 1e-4 * np.abs(share_r).sum())
            total = 2 * share_r.sum()
            exact = linear_tip_msd_inf(model, var_um2, tau, overdamped=True) - 2 * float(c.kbt_pN_um / cm.k_eff(c))
            print(f"    CG, {n_seg} bonds: active MSD∞ {total:.4g} (linear_tip_msd_inf − thermal {exact:.4g}), "
                  f"CG/beam = {total / active:.4f}")
            for j, k in enumerate(keep[:4]):
                print(f"      mode {j + 1}: λ = {lam_r[k] / ts:.4g} (CG/beam {lam_r[k] / ts / lam[j]:.4f}), "
                      f"c·g/λ = {trans_r[k]:+.4f}, 2·share = {2 * share_r[k]:.4g}")
            print(f"      other modes: 2·share = {2 * share_r[keep[4:]].sum():.4g} ({keep.size - 4} with weight)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cg-steps", type=int, default=40000)
    parser.add_argument("--no-cg", action="store_true")
    parser.add_argument("--cg-only", action="store_true", help="item 3 only")
    parser.add_argument("--dynamics", choices=["inertial", "overdamped"], default="inertial",
                        help="the CG model's implicit-solvent dynamics (overdamped: Brownian, no masses)")
    parser.add_argument("--segments", type=int, default=8, help="bonds per doublet of the CG model")
    parser.add_argument("--modes-only", action="store_true",
                        help="item 3b only: the driven tip variance mode by mode, CG (4, 8, 16 bonds) against the beam")
    args = parser.parse_args()
    t0 = time.perf_counter()
    if args.modes_only:
        modes_table()
        print(f"item 3b wall time {time.perf_counter() - t0:.1f} s")
        return
    if not args.cg_only:
        table()
        cutoff_table()
        timing()
        paper_theta()
        print(f"\nitems 1–2 wall time {time.perf_counter() - t0:.1f} s")
    if not args.no_cg:
        t0 = time.perf_counter()
        cg(args.cg_steps, dynamics=args.dynamics, segments=args.segments)
        print(f"item 3 wall time {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
