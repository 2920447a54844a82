"""The length sweep (the paper's DPD finding, docs/science.md §5.4) and its comparison with eq 7.

Every length is built with the same topology (`CGConfig.n_segments` bonds per doublet), so
the runs — lengths × basal-body temperatures — stack into one batched model that `jax.vmap`
integrates in lock step; with several devices the batch axis is sharded over them
(`jax.sharding.NamedSharding` on a 1-D mesh "runs"), and the runs are split over the processes
of a multi-process run (`jaxcilia.sharding.map_processes`). Implicit solvent only (DPD water has
per-run neighbour lists).
"""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from tqdm.auto import tqdm

from .. import sharding
from ..errors import InputError
from ..models import stochastic
from ..params import Cilium
from ._builder import CGConfig, build
from ._langevin import init_state
from ._run import _observe, msd_inf_blocks, sample_implicit


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """One row per run (arrays of equal length) and the tip samples.

    Attributes:
        length_um, T_bb_K: the run's cilium length (µm) and basal-body temperature (K).
        msd_inf_um2, msd_inf_se_um2: per-axis tip MSD∞ and its block standard error, µm².
        body_kT: mean basal-body kinetic temperature, in units of the bath k_BT.
        k_cilium_pN_per_um, k_T_pN_per_um: the model's clamped cilium stiffness (eq 6) and trap.
        kbt_pN_um: bath k_BT, pN·µm.
        tips_um: (runs, samples, 3) tip displacements, µm.
        sample_rate_hz: (runs,) sampling rate of each run's tips, Hz.
    """

    length_um: np.ndarray
    T_bb_K: np.ndarray
    msd_inf_um2: np.ndarray
    msd_inf_se_um2: np.ndarray
    body_kT: np.ndarray
    k_cilium_pN_per_um: np.ndarray
    k_T_pN_per_um: np.ndarray
    kbt_pN_um: float
    tips_um: np.ndarray
    sample_rate_hz: np.ndarray


def stack(models):
    """Stack same-topology models (or states) leaf by leaf along a new leading axis."""
    return jax.tree.map(lambda *x: jnp.stack(x), *models)


def _shard(tree, n_runs):
    devices = jax.local_devices()
    if len(devices) < 2 or n_runs % len(devices):
        return tree
    sharding = NamedSharding(Mesh(np.asarray(devices), ("runs",)), PartitionSpec("runs"))
    return jax.tree.map(lambda x: jax.device_put(x, sharding) if getattr(x, "ndim", 0) else x, tree)


@eqx.filter_jit
def _batched(models, states, n_samples, every, observe):
    return jax.vmap(lambda m, s: sample_implicit(m, s, n_samples, every, observe))(models, states)


def run_batch(models, n_samples, every, burn_in=0, seed=0, chunk=500, observe=_observe, progress=False):
    """Integrate same-topology implicit-solvent models in lock step (vmapped, sharded, split over processes).

    Arguments:
        models: a list of `CGCilium` (any parameters, one topology).
        n_samples, every, burn_in: samples kept, steps between samples, samples discarded first.
        seed: PRNG seed (run k uses split(key(seed))[k]).
        chunk: samples per jitted call.
        observe: `(model, state) → tuple of arrays` per sample (default: tip r_c, body k_BT;
            `observe_body` adds the body's centre and rotation).

    Returns:
        A tuple of arrays (runs, n_samples, ...), one per observed quantity.
    """
    keys = jax.random.split(jax.random.key(seed), len(models))
    total = burn_in + n_samples

    def integrate(items):
        """The observations of the runs `items` (this process's share)."""
        batch = _shard(stack([models[i] for i in items]), len(items))
        states = _shard(stack([init_state(models[i], keys[i]) for i in items]), len(items))
        out = []
        with tqdm(total=total, disable=not progress or not sharding.is_writer(), unit="sample") as bar:
            done = 0
            while done < total:
                n = min(chunk, total - done)
                states, *obs = _batched(batch, states, n, every, observe)
                out.append([np.asarray(o) for o in obs])
                done += n
                bar.update(n)
        return tuple(np.concatenate(parts, axis=1)[:, burn_in:] for parts in zip(*out))

    # the runs are split over the processes of a multi-process run and gathered (`sharding`)
    return sharding.map_processes(integrate, len(models))


def sweep(base: Cilium, lengths_um, T_bb_K, config: CGConfig = CGConfig(), n_samples=2000, every=50,
          burn_in=200, n_blocks=10, seed=0, chunk=500, progress=False) -> SweepResult:
    """Tip MSD∞ vs length for each basal-body temperature (implicit solvent).

    Arguments:
        base: the parameter tree; its length and T_bb are replaced run by run.
        lengths_um: cilium lengths, µm.
        T_bb_K: basal-body temperatures, K (the bath's is `base.fluid.temperature_K`).
        config: the `CGConfig` (solvent must be "implicit").
        n_samples, every: tip samples per run and steps between them (per run's own dt).
        burn_in: samples discarded first.
        n_blocks: independent blocks for the error bars.
        seed: PRNG seed (run k uses fold_in(seed, k)).
        chunk: samples per jitted call (progress granularity).

    Returns:
        A `SweepResult` with runs ordered temperature-major.
    """
    if config.solvent != "implicit":
        raise InputError("sweep: solvent must be 'implicit' (DPD water runs one at a time: TipRun)")
    runs = [(float(L), float(T)) for T in T_bb_K for L in lengths_um]
    models = [build(eqx.tree_at(lambda c: (c.geometry.length_um, c.basal_body.temperature_K), base,
                                (jnp.asarray(L), jnp.asarray(T))), config) for L, T in runs]
    tips, temps = run_batch(models, n_samples, every, burn_in, seed, chunk, progress=progress)
    r_c = np.asarray([float(m.units.length_um) for m in models])
    stats = np.asarray([msd_inf_blocks(t, n_blocks) for t in tips]) * r_c[:, None] ** 2
    k_cil = np.asarray([float(m.units.stiffness_pN_per_um_of(m.k_cilium)) for m in models])
    k_T = np.asarray([float(m.units.stiffness_pN_per_um_of(m.k_trap)) for m in models])
    rates = np.asarray([1.0 / float(m.units.time_s_of(every * m.dt)) for m in models])
    return SweepResult(length_um=np.asarray([L for L, _ in runs]), T_bb_K=np.asarray([T for _, T in runs]),
                       msd_inf_um2=stats[:, 0], msd_inf_se_um2=stats[:, 1], body_kT=temps.mean(axis=1),
                       k_cilium_pN_per_um=k_cil, k_T_pN_per_um=k_T, kbt_pN_um=float(base.kbt_pN_um),
                       tips_um=tips * r_c[:, None, None], sample_rate_hz=rates)


def write_traces(result: SweepResult, directory, force=False):
    """One trace file per run (`L<length>_Tbb<K>.h5`, x, y in µm) that `jaxcilia analyze` reads."""
    import pathlib

    from ..traces import write_trace

    directory = pathlib.Path(directory)
    paths = []
    for k in range(len(result.length_um)):
        name = f"L{result.length_um[k]:g}_Tbb{result.T_bb_K[k]:g}"
        meta = {"sample_rate_hz": float(result.sample_rate_hz[k]), "cilium_id": name,
                "treatment": f"simulated_dpd_Tbb{result.T_bb_K[k]:g}K", "length_um": float(result.length_um[k])}
        paths.append(write_trace(directory / f"{name}.h5", xy_um=result.tips_um[k, :, :2], metadata=meta,
                                 force=force))
    return paths


@dataclasses.dataclass(frozen=True)
class Eq7Comparison:
    """Eq 7 at the sweep's parameters, one value per run, and the fitted θ_bb per temperature.

    Attributes:
        passive_um2: 2k_BT/k_eff (eq 7 with θ_bb = 0; eqs 3/13 plateau), µm².
        theta_bb_um4_per_pN: {T_bb_K: (θ̂_bb, se)}, the weighted least-squares θ_bb of
            MSD∞ − 2k_BT/k_eff = θ_bb·k_cil²/(k_eff·L) over the lengths.
        predicted_um2: eq 7 with the fitted θ_bb of each run's temperature, µm².
        chi2: {T_bb_K: (χ², degrees of freedom)} of that fit.
    """

    passive_um2: np.ndarray
    theta_bb_um4_per_pN: dict
    predicted_um2: np.ndarray
    chi2: dict


def compare_eq7(result: SweepResult) -> Eq7Comparison:
    """Eq 7 (`stochastic.msd_inf_active`) at each run's k_cil, k_T, L; θ_bb fitted per T_bb."""
    k_cil, k_T, L = result.k_cilium_pN_per_um, result.k_T_pN_per_um, result.length_um
    kT = result.kbt_pN_um
    passive = np.asarray(stochastic.msd_inf_active(k_cil, k_T, L, 0.0, kT))
    slope = np.asarray(stochastic.msd_inf_active(k_cil, k_T, L, 1.0, kT)) - passive
    theta, chi2, predicted = {}, {}, np.zeros_like(passive)
    for T in np.unique(result.T_bb_K):
        sel = result.T_bb_K == T
        w = 1.0 / result.msd_inf_se_um2[sel] ** 2
        g, y = slope[sel], result.msd_inf_um2[sel] - passive[sel]
        est = float(np.sum(w * g * y) / np.sum(w * g * g))
        se = float(1.0 / math.sqrt(np.sum(w * g * g)))
        predicted[sel] = passive[sel] + est * g
        chi2[float(T)] = (float(np.sum(w * (y - est * g) ** 2)), int(sel.sum() - 1))
        theta[float(T)] = (est, se)
    return Eq7Comparison(passive, theta, predicted, chi2)


def trend(result: SweepResult, T_bb_K):
    """Slope of MSD∞ vs L (weighted least squares) at one temperature: (µm²/µm, se)."""
    sel = result.T_bb_K == T_bb_K
    x, y, w = result.length_um[sel], result.msd_inf_um2[sel], 1.0 / result.msd_inf_se_um2[sel] ** 2
    xm = np.sum(w * x) / np.sum(w)
    sxx = np.sum(w * (x - xm) ** 2)
    return float(np.sum(w * (x - xm) * y) / sxx), float(1.0 / math.sqrt(sxx))
