"""Benchmark: jaxcilia's trapped-tip sampler against vectorised NumPy Euler–Maruyama.

Both run 1024 overdamped trajectories × 100,000 steps of Δ = 100 µs (eq 13 parameters of the
default `Cilium`), draw one standard normal per trajectory and step, and keep every
sample (1024 × 100,000 float64). jaxcilia applies the exact OU update x ← e^{−kΔ/γ}x + sξ
(`jaxcilia.solvers.simulate`); NumPy applies x ← x − (k/γ)xΔ + √(2DΔ)ξ. Same number of
steps, draws and multiply-adds. Timings exclude compilation (one warm-up run). Also
reports the beam solver's steps/s at 32 and 128 nodes.

Run: `.venv/bin/python benchmarks/langevin.py [--paths 1024] [--steps 100000]`; on a multi-core CPU,
`XLA_FLAGS=--xla_force_host_platform_device_count=<cores>` splits the paths over one JAX
device per core (each device draws its own paths' normals).
"""

import argparse
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxcilia as jc
from jaxcilia import solvers
from jaxcilia.models import cilium as cm

DT_S = 1e-4


def numpy_euler_maruyama(k, gamma, kbt, n_paths, n_steps, seed=0):
    rng = np.random.default_rng(seed)
    out = np.empty((n_steps, n_paths))
    x = rng.standard_normal(n_paths) * np.sqrt(kbt / k)
    drift = k / gamma * DT_S
    kick = np.sqrt(2 * kbt / gamma * DT_S)
    for i in range(n_steps):
        out[i] = x
        x = x - drift * x + kick * rng.standard_normal(n_paths)
    return out


def jax_exact(c, n_paths, n_steps, seed=0):
    system = solvers.tip_system(c)
    out = solvers.simulate(system, jax.random.key(seed), n_steps, DT_S, n_paths, solvers.tip_observable())
    return out.block_until_ready()


def timed(fn, *args):
    start = time.perf_counter()
    result = fn(*args)
    return time.perf_counter() - start, result


def beam_rate(n_nodes, n_traces, n_samples):
    c = jc.Cilium()
    solvers.simulate_beam(c, jax.random.key(0), 64, 1e4, n_traces, n_nodes).block_until_ready()
    seconds, _ = timed(lambda: solvers.simulate_beam(c, jax.random.key(1), n_samples, 1e4, n_traces, n_nodes).block_until_ready())
    return 2 * n_traces * n_samples / seconds


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paths", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=100_000)
    args = parser.parse_args()
    c = jc.Cilium()
    k, gamma, kbt = float(cm.k_eff(c)), float(cm.drag(c)), float(c.kbt_pN_um)
    print(f"devices: {jax.device_count()} x {jax.devices()[0].platform} ({platform.processor() or platform.machine()}), "
          f"jax {jax.__version__}; paths are split over the devices")
    print(f"{args.paths} overdamped trajectories x {args.steps} steps, dt = {DT_S * 1e6:.0f} us")
    jax_exact(c, args.paths, 1000, seed=1)
    t_np, x_np = timed(numpy_euler_maruyama, k, gamma, kbt, args.paths, args.steps)
    t_jax, x_jax = timed(jax_exact, c, args.paths, args.steps)
    rate = args.paths * args.steps
    print(f"numpy Euler-Maruyama : {t_np:7.2f} s  {rate / t_np / 1e6:7.1f} M path-steps/s  var {x_np.var():.4e} um^2")
    print(f"jaxcilia exact OU    : {t_jax:7.2f} s  {rate / t_jax / 1e6:7.1f} M path-steps/s  var {float(x_jax.var()):.4e} um^2")
    print(f"(expected variance k_BT/k_eff = {kbt / k:.4e} um^2)")
    print(f"ratio numpy/jaxcilia time: {t_np / t_jax:.2f}x (target >= 3x)")
    a = k / gamma * DT_S
    print(
        f"Euler-Maruyama stationary variance is biased by 1/(1 - k dt/2 gamma) - 1 = {1 / (1 - a / 2) - 1:.1%} at this dt; "
        f"{a / 0.02:.0f}x smaller steps bring it under 1 %, i.e. {t_np / t_jax * a / 0.02:.1f}x at equal accuracy"
    )
    del x_np, x_jax
    block = solvers._linear._BLOCK
    rng = np.random.default_rng(0)
    t_np_draw, _ = timed(lambda: [rng.standard_normal(block) for _ in range(rate // block)])
    normals = jax.jit(lambda k: jax.random.normal(k, (block,), jnp.float64))
    key = jax.random.key(0)
    normals(key).block_until_ready()
    t_jax_draw, _ = timed(lambda: [normals(jax.random.fold_in(key, i)).block_until_ready() for i in range(rate // block)])
    print(f"of which float64 normal draws alone: numpy {t_np_draw:.2f} s, jax threefry {t_jax_draw:.2f} s (one device)")
    for n_nodes, n_samples in ((32, 20_000), (128, 4_000)):
        print(f"beam, {n_nodes:3d} nodes: {beam_rate(n_nodes, 16, n_samples):10.3e} path-steps/s (32 paths, exact modal steps)")


if __name__ == "__main__":
    main()
