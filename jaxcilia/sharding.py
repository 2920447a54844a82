"""Scale-out through JAX's own sharding: one mesh axis over every device, no scheduler.

Batched work in jaxcilia (many traces, many solver trajectories, parameter sweeps) has a
leading batch axis. `shard_batch` places that axis across all devices of a 1-D
`jax.sharding.Mesh`; `jax.jit` then partitions the computation (GSPMD), so the same
program runs on one CPU, several GPUs, or several hosts, and gives the same numbers.

Several hosts are not supported yet. `initialize_distributed()` joins the processes (with
`JAX_COORDINATOR_ADDRESS=host0:1234 JAX_NUM_PROCESSES=N JAX_PROCESS_ID=i`, before any JAX
computation) and `jax.devices()` then lists every host's devices, but jaxcilia's batched steps
read their results back on each process (`np.asarray`), which an array spanning other hosts'
devices does not allow; they would need `jax.experimental.multihost_utils.process_allgather`.

Testing on one CPU: `XLA_FLAGS=--xla_force_host_platform_device_count=2` gives two host
devices.
"""

import os

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

BATCH_AXIS = "batch"


def initialize_distributed() -> bool:
    """Call `jax.distributed.initialize()` when `JAX_COORDINATOR_ADDRESS` is set.

    Returns whether it did. The process count and this process's index come from
    `JAX_NUM_PROCESSES` and `JAX_PROCESS_ID` (JAX itself reads only the address), or, where
    those are unset, from a cluster JAX detects itself (Slurm, Open MPI). Call it before any
    JAX computation. (A first step only: see the module docstring.)
    """
    address = os.environ.get("JAX_COORDINATOR_ADDRESS")
    if not address:
        return False
    numbers = {}
    for name, var in (("num_processes", "JAX_NUM_PROCESSES"), ("process_id", "JAX_PROCESS_ID")):
        value = os.environ.get(var)
        if value is not None:
            try:
                numbers[name] = int(value)
            except ValueError:
                raise ValueError(f"{var} must be an integer, got {value!r}") from None
    jax.distributed.initialize(address, **numbers)
    return True


def batch_mesh(devices=None) -> Mesh:
    """A 1-D mesh named `"batch"` over `devices` (default: all devices of all processes)."""
    devices = jax.devices() if devices is None else list(devices)
    return Mesh(np.asarray(devices), (BATCH_AXIS,))


def padded_size(n: int, mesh: Mesh) -> int:
    """Smallest multiple of the mesh size that is ≥ n."""
    size = mesh.devices.size
    return -(-n // size) * size


def shard_batch(x, mesh: Mesh | None = None):
    """Put the leading axis of every array in pytree `x` across the mesh's devices.

    The leading axis must be a multiple of the mesh size (see `padded_size`). Other axes
    are replicated. A one-device mesh is a plain `device_put`.
    """
    mesh = batch_mesh() if mesh is None else mesh
    spec = NamedSharding(mesh, PartitionSpec(BATCH_AXIS))

    def put(a):
        a = jnp.asarray(a)
        if a.ndim == 0:
            return jax.device_put(a, NamedSharding(mesh, PartitionSpec()))
        if a.shape[0] % mesh.devices.size:
            raise ValueError(
                f"leading axis {a.shape[0]} is not a multiple of the {mesh.devices.size} devices; pad it"
            )
        return jax.device_put(a, spec)

    return jax.tree_util.tree_map(put, x)


def replicate(x, mesh: Mesh | None = None):
    """Put every array in pytree `x` on all of the mesh's devices, unsharded."""
    mesh = batch_mesh() if mesh is None else mesh
    return jax.device_put(x, NamedSharding(mesh, PartitionSpec()))


def divisor_mesh(n: int) -> Mesh:
    """A batch mesh over the most devices (in `jax.devices()` order) whose number divides `n`:
    a batch of n splits over it without padding."""
    devices = jax.devices()
    return batch_mesh(devices[: max(d for d in range(1, len(devices) + 1) if n % d == 0)])


def map_batch(fn, *args, mesh: Mesh | None = None, shared: tuple = ()):
    """`fn(*args, *shared)` with every device running `fn` on its slice of the leading axis of
    each of `args` (shard_map); the pytrees in `shared` go whole to every device.

    `fn` must act independently on each leading-axis element (a vmap or lax.map over
    traces, paths, parameter sets, chains, draws); its outputs are batched on their leading
    axis. The leading axis must be a multiple of the mesh size. With one device this is just
    `fn(*args, *shared)`. Call it inside `jax.jit` (with the mesh a static argument): an eager
    `shard_map` is traced and compiled again at every call.
    """
    mesh = batch_mesh() if mesh is None else mesh
    if mesh.devices.size == 1:
        return fn(*args, *shared)
    spec = PartitionSpec(BATCH_AXIS)
    in_specs = (spec,) * len(args) + (PartitionSpec(),) * len(shared)
    return jax.shard_map(fn, mesh=mesh, in_specs=in_specs, out_specs=spec, check_vma=False)(
        *shard_batch(args, mesh), *shared
    )
