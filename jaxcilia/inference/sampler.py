"""NUTS, predictive draws and constrained values of the cohort model, compiled once per model structure.

Every jitted function here takes the cohort's arrays (and the `Cilium` tree) as arguments and
the model's structure — `ModelKey`: settings and group/session counts — as a static argument.
Repeated fits of same-shaped cohorts in one process therefore reuse one set of executables:
nothing is traced or compiled again, and memory does not grow with the number of fits (a
fresh closure per fit would compile — and keep — new executables each time).

The sampler is numpyro's NUTS kernel (`numpyro.infer.hmc.hmc`, the kernel behind
`numpyro.infer.NUTS`) with its defaults (diagonal mass matrix and step size adapted during
warmup; warmup starts at each chain's nearest mode with the Hessian's diagonal as its metric,
`warmstart`), advanced in compiled blocks of `BLOCK` iterations between which the progress bar
moves. The chains are split over the devices with `shard_map` (`sharding.map_batch`), and
each device runs its own chains (`_each_chain`): a chain's trajectory length is its own
device's business, so the tree building's while loops never wait on a cross-device reduction
(a vmap over chains sharded by GSPMD synchronised every device at every leapfrog step: 54 s
instead of 10 s for the bundled cohort on two CPU devices).
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from numpyro import handlers
from numpyro.distributions import biject_to
from numpyro.infer import Predictive
from numpyro.infer.hmc import hmc
from numpyro.infer.util import constrain_fn, potential_energy
from tqdm.auto import tqdm

from .._cache import exported_jit
from ..sharding import divisor_mesh, map_batch
from .model import ModelSettings, cohort_model
from .warmstart import warm_start

BLOCK = 50
"""NUTS iterations per compiled call (the progress bar's step)."""
INIT_RADIUS = 2.0
"""Chains start uniform in (−2, 2) on the unconstrained scale (numpyro's `init_to_uniform`)."""
LENGTH_SITE = "log_length_true_um"


@dataclasses.dataclass(frozen=True)
class ModelKey:
    """The static structure of a cohort model: what a compiled function is specialised on."""

    settings: ModelSettings
    n_groups: int
    n_sessions: int = 0
    dense_mass = False
    """NUTS adapts a diagonal mass matrix (a dense one where a model's key says so)."""
    warm_start = True
    """Warmup starts at each chain's nearest mode with the Hessian's diagonal as its metric (`warmstart`)."""

    def __repr__(self):  # the exported programs' key (`_cache.program_key`) must see the class settings
        return (f"ModelKey(settings={self.settings!r}, n_groups={self.n_groups}, n_sessions={self.n_sessions}, "
                f"dense_mass={self.dense_mass}, warm_start={self.warm_start})")

    def bind(self):
        """`cohort_model` with this structure bound (another model's key binds its own model)."""
        return functools.partial(cohort_model, settings=self.settings, n_groups=self.n_groups, n_sessions=self.n_sessions)


@functools.cache
def bound_model(key: ModelKey):
    """The key's model with its structure bound (`ModelKey.bind`); the data, including `base`,
    stay keyword arguments."""
    return key.bind()


def sampled_lengths(key: ModelKey) -> ModelKey:
    """The key of the same model with each latent log length a site (`ModelSettings.lengths`
    "sample"): its trace holds the per-cilium terms that integrated lengths fold into one factor."""
    return dataclasses.replace(key, settings=dataclasses.replace(key.settings, lengths="sample"))


@functools.cache
def _kernels(key: ModelKey, warmup: int, target_accept: float):
    """numpyro's NUTS (init, sample) kernels on the model's potential; cached because the
    sample kernel keeps the warmup schedule that `init` sets."""
    model = bound_model(key)
    return hmc(potential_fn_gen=lambda **data: functools.partial(potential_energy, model, (), data), algo="NUTS")


@functools.partial(exported_jit, static_argnames=("key", "chains"))
def initial_points(rng, data: dict, *, key: ModelKey, chains: int) -> dict:
    """(chains, …) unconstrained starting points: uniform in ±`INIT_RADIUS`, the log lengths at
    the measured lengths (each latent length is pinned by its measurement) or, with the lengths
    integrated out, each group's µ_L, τ_L at its measured lengths' (`_measured_length_population`)."""
    model = bound_model(key)

    def one(k):
        trace = handlers.trace(handlers.seed(model, k)).get_trace(**data)
        sites = [(n, s) for n, s in trace.items() if s["type"] == "sample" and not s["is_observed"]]
        keys = jax.random.split(k, len(sites))
        z = {n: jax.random.uniform(kk, jnp.shape(biject_to(s["fn"].support).inv(s["value"])),
                                   minval=-INIT_RADIUS, maxval=INIT_RADIUS) for kk, (n, s) in zip(keys, sites)}
        if LENGTH_SITE in z:
            return {**z, LENGTH_SITE: jnp.log(data["length_obs_um"])}
        return {**z, "length_mu_log": mu, "length_sd_log": log_sd}

    mu, log_sd = _measured_length_population(data, key.n_groups)
    return jax.vmap(one)(jax.random.split(rng, chains))


LENGTH_SD_FLOOR = 0.05
"""Smallest starting τ_L (log µm): a group whose measured lengths barely scatter starts at 5 %."""


def _measured_length_population(data: dict, n_groups: int):
    """Each group's mean and log sd (unconstrained τ_L) of the measured log lengths: where the
    chains of a model with integrated lengths start µ_L, τ_L (the sampled lengths' analogue is
    each length started at its measurement). Without it, a chain may start with k_T and µ_L
    far off and settle in the model's distant mode of sub-µm cilia measured several µm long."""
    log_l, group = jnp.log(data["length_obs_um"]), data["group_index"]
    count = jnp.maximum(jax.ops.segment_sum(jnp.ones_like(log_l), group, n_groups), 1.0)
    mean = jax.ops.segment_sum(log_l, group, n_groups) / count
    var = jax.ops.segment_sum((log_l - mean[group]) ** 2, group, n_groups) / count
    return mean, jnp.log(jnp.maximum(jnp.sqrt(var), LENGTH_SD_FLOOR))


def _each_chain(fn, xs):
    """`fn` over the leading (chain) axis of `xs`: vectorized on an accelerator, one chain after
    another on a CPU. Batching NUTS's nested while loops and conds costs seconds of tracing and
    makes every chain wait for the longest trajectory; a CPU gains nothing from it (its cores
    are used through the devices, `sharding.map_batch`)."""
    return jax.vmap(fn)(xs) if jax.default_backend() != "cpu" else jax.lax.map(fn, xs)


@functools.partial(exported_jit, static_argnames=("key",))
def _warm_start(z, data, *, key):
    """One chain's start moved to its nearest mode, and its initial inverse mass (`warmstart`)."""
    return warm_start(functools.partial(potential_energy, bound_model(key), (), data), z, LENGTH_SITE)


def warm_starts(z0: dict, data: dict, *, key: ModelKey) -> tuple[dict, jnp.ndarray]:
    """Every chain's warm start (`warmstart`) as ((chains, …) starts, (chains, size) inverse masses).

    Each chain runs the same one-chain, one-device program, one after another on this process's
    first device, so the numbers are the same for any number of devices or processes: L-BFGS
    amplifies the last-bit differences between differently compiled programs (one chain alone,
    a `lax.map` over a device's chains, a `shard_map` over devices) into differences of
    Monte Carlo size in the chains that follow (measured: a start moved by up to 100 %
    relative, an inverse mass by 1 %, between one and two CPU devices). One device, not one per
    NUTS device: each device's copy of the program is loaded on its own (0.4 s on the 2-core
    VM), more than the bundled cohort's four warm starts cost (5 ms each); at 10,000 cilia they
    cost 0.8 s each (measured)."""
    device = jax.local_devices()[0]
    local = jax.device_put(data, device)
    runs = [_warm_start(jax.device_put(jax.tree.map(lambda v: v[i], z0), device), local, key=key)
            for i in range(len(jax.tree.leaves(z0)[0]))]
    return jax.tree.map(lambda *parts: np.stack(parts), *jax.device_get(runs))


@functools.partial(exported_jit, static_argnames=("key", "warmup", "target_accept"))
def _init(keys, z0, inverse_mass, data, *, key, warmup, target_accept):
    """Every chain's NUTS state at its start `z0` with its initial inverse mass (None: the identity)."""
    init_kernel, _ = _kernels(key, warmup, target_accept)

    def local(chain_inputs, data):
        def one(chain):
            z, rng, mass = chain
            if mass is not None and key.dense_mass:
                mass = jnp.diag(mass)
            return init_kernel(z, warmup, inverse_mass_matrix=mass, target_accept_prob=target_accept,
                               model_kwargs=data, rng_key=rng, dense_mass=key.dense_mass)

        return _each_chain(one, chain_inputs)

    return map_batch(local, (z0, keys, inverse_mass), mesh=divisor_mesh(len(keys)), shared=(data,))


@functools.partial(exported_jit, static_argnames=("key", "warmup", "target_accept"), donate_argnums=0)
def _advance(state, data, *, key, warmup, target_accept):
    """`BLOCK` NUTS iterations of every chain, recording each (warmup and sampling alike, so
    that one executable serves the whole run); records are (chains, BLOCK, …)."""
    _, sample_kernel = _kernels(key, warmup, target_accept)

    def local(state, data):
        def iteration(s, _):
            s = sample_kernel(s, model_kwargs=data)
            return s, dict(z=s.z, potential_energy=s.potential_energy, energy=s.energy, diverging=s.diverging,
                           num_steps=s.num_steps, accept_prob=s.accept_prob)

        return _each_chain(lambda s: jax.lax.scan(iteration, s, None, length=BLOCK), state)

    return map_batch(local, state, mesh=divisor_mesh(len(state.i)), shared=(data,))


def run_nuts(keys, z0: dict, data: dict, *, key: ModelKey, warmup: int, samples: int, target_accept: float,
             progress_bar: bool = True, label: str = "") -> dict:
    """NUTS chains from the (chains, …) starting points `z0`, chain i driven by the
    PRNG key `keys[i]`; the `samples` post-warmup iterations of each chain as
    {"z": {site: (chains, samples, …)}, "potential_energy", "energy", "diverging", "num_steps",
    "accept_prob": (chains, samples)} as NumPy arrays. The run is whole blocks of `BLOCK` iterations; those past
    warmup + samples are discarded. The progress bar (stderr) names `label`."""
    static = dict(key=key, warmup=warmup, target_accept=target_accept)
    inverse_mass = None
    if key.warm_start:  # each chain from its own nearest mode, with the Hessian's metric (`warmstart`)
        z0, inverse_mass = warm_starts(z0, data, key=key)
    state = _init(keys, z0, inverse_mass, data, **static)
    total, records = warmup + samples, []
    with tqdm(total=total, unit="it", disable=None if progress_bar else True) as bar:
        for start in range(0, total, BLOCK):
            bar.set_description(f"{label} {'warmup' if start < warmup else 'sample'}".strip())
            state, record = _advance(state, data, **static)
            records.append(record)
            bar.update(min(BLOCK, total - start))
    return jax.tree.map(lambda *r: np.concatenate(r, axis=1)[:, warmup:total], *jax.device_get(records))


@functools.partial(exported_jit, static_argnames=("key",))
def constrain(z: dict, data: dict, *, key: ModelKey) -> dict:
    """Constrained sample sites and deterministic sites of (draws, …) unconstrained draws."""
    model = bound_model(key)
    return jax.vmap(lambda p: constrain_fn(model, (), data, p, return_deterministic=True))(z)


@functools.partial(exported_jit, static_argnames=("key", "num_samples"))
def prior_predictive(rng, data: dict, *, key: ModelKey, num_samples: int) -> dict:
    """`num_samples` joint draws of every site from the prior (data sites simulated)."""
    return Predictive(bound_model(key), num_samples=num_samples)(rng, **data)


@functools.partial(exported_jit, static_argnames=("key",))
def posterior_predictive(rng, draws: dict, data: dict, *, key: ModelKey) -> dict:
    """MSD∞ replicates, one per posterior draw in `draws` (leading axis = draws)."""
    return Predictive(bound_model(key), posterior_samples=draws, return_sites=["msd_inf_um2"])(rng, **data)
