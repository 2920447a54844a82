"""Scale-out through JAX's own runtime: one mesh axis over a process's devices, items over processes.

Batched work in jaxcilia (many traces, many solver trajectories, parameter sweeps, chains)
has a leading batch axis. Within a process, `map_batch` splits that axis over the process's
devices (`shard_map` on a 1-D `jax.sharding.Mesh`). Across the processes of a
`jax.distributed` run (several hosts, or several processes on one), `map_processes` gives each
process a contiguous share of the items, runs the single-process code on it, and gathers the
results with `jax.experimental.multihost_utils.process_allgather`, so that every process ends
with the whole, identical result. Every item draws from its own key, so the numbers do not
depend on the number of processes or devices. No compiled program spans processes: the only
cross-process traffic is the gather (and small agreements on errors and on existing outputs).

`run_joined` (the `jaxcilia` command's entry point) joins a multi-process run from the
environment — `JAX_COORDINATOR_ADDRESS` with `JAX_NUM_PROCESSES` and `JAX_PROCESS_ID`, or a
Slurm (`srun`) or Open MPI job of several tasks, which JAX detects — before any computation,
with bounded timeouts, and turns the distributed runtime's abort (a process that could not join,
or died) into one line on stderr and exit status `FAILED_EXIT`. Only process 0 writes outputs
(`is_writer`, used by `jaxcilia._io`).

Testing on one CPU: `XLA_FLAGS=--xla_force_host_platform_device_count=2` gives two host
devices; two or more local processes with `JAX_COORDINATOR_ADDRESS=127.0.0.1:<port>`.
"""

import contextlib
import contextvars
import itertools
import os
import pickle
import signal
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .errors import EXIT_PROCESS_FAILED, InputError

BATCH_AXIS = "batch"
FAILED_EXIT = EXIT_PROCESS_FAILED
"""Exit status of a process whose multi-process run failed (a process could not join, or died)."""
JOIN_TIMEOUT_S = 120
"""Default seconds to wait for every process to join (`JAXCILIA_JOIN_TIMEOUT_S`)."""
HEARTBEAT_TIMEOUT_S = 30
"""Default seconds after which a silent process counts as dead (`JAXCILIA_HEARTBEAT_TIMEOUT_S`)."""
GATHER_WAIT_S = 7 * 24 * 3600
"""How long a process waits at a gather for the others to finish their shares."""
_CHILD = "JAXCILIA_JOINED_CHILD"
_GATHERS = itertools.count()
_LOCAL = contextvars.ContextVar("jaxcilia_process_local", default=False)


_CLUSTERS = (("SLURM_STEP_NUM_TASKS", ("SLURM_JOB_ID", "SLURM_PROCID", "SLURM_STEP_NODELIST"), "an srun step"),
             ("OMPI_COMM_WORLD_SIZE", ("OMPI_MCA_orte_hnp_uri", "OMPI_COMM_WORLD_RANK"), "an Open MPI job"))
"""(task-count variable, the variables a real job sets beside it, the job) of the clusters JAX detects."""


def _env_int(var: str, default: int | None = None, low: int = 0) -> int | None:
    value = os.environ.get(var)
    if value is None:
        return default
    try:
        number = int(value)
    except ValueError:
        raise InputError(f"{var}={value!r}: must be an integer") from None
    if number < low:
        raise InputError(f"{var}={value!r}: must be ≥ {low}")
    return number


def check_environment() -> None:
    """Refuse an inconsistent or partial multi-process environment (`InputError`, exit 2) before
    anything joins or starts: counts and timeouts that are not positive integers, a process id
    not below the process count, a process id or count without `JAX_COORDINATOR_ADDRESS`, an
    address that is not HOST:PORT, a Slurm or Open MPI task count without the job around it."""
    count = _env_int("JAX_NUM_PROCESSES", low=1)
    index = _env_int("JAX_PROCESS_ID")
    for var in ("JAXCILIA_JOIN_TIMEOUT_S", "JAXCILIA_HEARTBEAT_TIMEOUT_S"):
        _env_int(var, low=1)
    address = os.environ.get("JAX_COORDINATOR_ADDRESS")
    tasks = {var: _env_int(var, low=1) for var, _, _ in _CLUSTERS}
    in_job = any(tasks[var] is not None and all(v in os.environ for v in needs) for var, needs, _ in _CLUSTERS)
    if not address:
        for var in ("JAX_NUM_PROCESSES", "JAX_PROCESS_ID"):
            if var in os.environ:
                raise InputError(f"{var} is set but JAX_COORDINATOR_ADDRESS is not: give the coordinator's HOST:PORT "
                                 "(the same on every process), or unset it for one process")
    else:
        host, _, port = address.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise InputError(f"JAX_COORDINATOR_ADDRESS={address!r}: must be HOST:PORT (port 1–65535)")
        if (count is None or index is None) and not in_job:
            missing = " and ".join(v for v, n in (("JAX_NUM_PROCESSES", count), ("JAX_PROCESS_ID", index)) if n is None)
            raise InputError(f"JAX_COORDINATOR_ADDRESS is set but {missing} not: a run outside Slurm or Open MPI "
                             "needs both on every process")
    if count is not None and index is not None and index >= count:
        raise InputError(f"JAX_PROCESS_ID={index}: must be below JAX_NUM_PROCESSES={count} (processes 0 … {count - 1})")
    for var, needs, job in _CLUSTERS:
        if (tasks[var] or 1) > 1 and not all(v in os.environ for v in needs):
            missing = ", ".join(v for v in needs if v not in os.environ)
            raise InputError(f"{var}={tasks[var]} but {missing} unset: not {job}; start jaxcilia through its "
                             f"launcher, or unset {var} for one process")


def joining() -> bool:
    """Whether the environment asks for a multi-process run: `JAX_COORDINATOR_ADDRESS` is set, or
    this is one task of a Slurm step (`srun`) or Open MPI job of several tasks (checked first,
    `check_environment`)."""
    check_environment()
    return bool(os.environ.get("JAX_COORDINATOR_ADDRESS")) or any(
        (_env_int(var) or 1) > 1 for var, _, _ in _CLUSTERS)


def join() -> bool:
    """Join the multi-process run the environment describes (`joining`); returns whether it did.

    The process count and this process's index come from `JAX_NUM_PROCESSES` and
    `JAX_PROCESS_ID` (JAX itself reads only the address), or, where those are unset, from the
    cluster JAX detects (Slurm, Open MPI). Every process must join within
    `JAXCILIA_JOIN_TIMEOUT_S` (default `JOIN_TIMEOUT_S`), and a process silent for
    `JAXCILIA_HEARTBEAT_TIMEOUT_S` (default `HEARTBEAT_TIMEOUT_S`) counts as dead; either
    failure aborts the survivors (see `run_joined`); a join that fails outright exits
    `FAILED_EXIT` with one line. Call it before any JAX computation.
    """
    if not joining():
        return False
    numbers = {name: _env_int(var) for name, var in (("num_processes", "JAX_NUM_PROCESSES"),
                                                     ("process_id", "JAX_PROCESS_ID"))}
    try:  # JAX's own shutdown timeout (300 s) stays: the others wait there while process 0 writes
        jax.distributed.initialize(
            os.environ.get("JAX_COORDINATOR_ADDRESS"), **{k: v for k, v in numbers.items() if v is not None},
            initialization_timeout=_env_int("JAXCILIA_JOIN_TIMEOUT_S", JOIN_TIMEOUT_S),
            heartbeat_timeout_seconds=_env_int("JAXCILIA_HEARTBEAT_TIMEOUT_S", HEARTBEAT_TIMEOUT_S))
    except (ValueError, RuntimeError) as err:  # e.g. no coordinator address and no cluster detected
        print(f"jaxcilia: error: cannot join the multi-process run: {err}".splitlines()[0], file=sys.stderr)
        raise SystemExit(FAILED_EXIT) from None
    return True


def run_joined(main) -> int:
    """`main()`, joined first to the multi-process run the environment describes (`joining`).

    A distributed run is supervised: this process starts itself again as a child that joins
    and runs `main`, and waits. JAX's distributed runtime aborts a process (SIGABRT, after its
    own log lines) when another process cannot join or dies; the supervisor then prints one line,
    `jaxcilia: error: process i of N: ...`, and returns `FAILED_EXIT`. Outputs are written
    atomically by process 0 only, so a failed run leaves none.
    """
    if not joining():
        return main()
    if os.environ.get(_CHILD):
        join()
        try:
            return main()
        finally:  # leave together: JAX's shutdown barrier gives up if the writer is still writing
            allgather_objects(None)
    child = subprocess.Popen([sys.executable, *sys.orig_argv[1:]], env=os.environ | {_CHILD: "1"})
    signal.signal(signal.SIGTERM, lambda signum, _: child.send_signal(signum))
    while True:
        try:
            code = child.wait()
            break
        except KeyboardInterrupt:  # the child, in the same process group, got the SIGINT too
            continue
    if code >= 0:
        return code
    where = next((os.environ[v] for v in ("JAX_PROCESS_ID", "SLURM_PROCID", "OMPI_COMM_WORLD_RANK") if v in os.environ), "?")
    count = next((os.environ[v] for v in ("JAX_NUM_PROCESSES", "SLURM_STEP_NUM_TASKS", "OMPI_COMM_WORLD_SIZE")
                  if v in os.environ), "?")
    print(f"jaxcilia: error: process {where} of {count}: the multi-process run failed ({signal.Signals(-code).name}):"
          " a process could not join or died (see the messages above); no output was written", file=sys.stderr)
    return FAILED_EXIT


def process_count() -> int:
    """Processes sharing the batched work: `jax.process_count()` in a `jax.distributed` run, else 1
    (and 1 inside `process_local`). Starts no backend when not distributed."""
    return jax.process_count() if jax.distributed.is_initialized() and not _LOCAL.get() else 1


def process_index() -> int:
    """This process's index among `process_count()` (0 when there is one)."""
    return jax.process_index() if process_count() > 1 else 0


def is_writer() -> bool:
    """Whether this process writes outputs: process 0 (or any process inside `process_local`)."""
    return process_index() == 0


@contextlib.contextmanager
def process_local():
    """Within the block this process works alone: `map_processes` splits nothing and every
    process writes its own outputs (for a driver that splits its own work over processes, e.g.
    one cohort per process)."""
    token = _LOCAL.set(True)
    try:
        yield
    finally:
        _LOCAL.reset(token)


def allgather_objects(obj) -> list:
    """Every process's picklable `obj`, in process order (one item when there is one process):
    two `process_allgather` calls, of the pickles' sizes and of the padded pickles."""
    if process_count() == 1:
        return [obj]
    from jax._src import distributed
    from jax.experimental.multihost_utils import process_allgather

    # Gloo gives up on a collective after 30 s; a process that finished its share early waits
    # here instead, at a barrier of the coordination service (heartbeats still catch a dead one).
    distributed.global_state.client.wait_at_barrier(f"jaxcilia-gather-{next(_GATHERS)}", GATHER_WAIT_S * 1000)
    data = np.frombuffer(pickle.dumps(obj), np.uint8)
    sizes = np.asarray(process_allgather(np.asarray(data.size, np.int64))).reshape(-1)
    padded = np.zeros(int(sizes.max()), np.uint8)
    padded[: data.size] = data
    everything = np.asarray(process_allgather(padded))
    return [pickle.loads(row[:size].tobytes()) for row, size in zip(everything, sizes)]


def from_writer(value):
    """Process 0's picklable `value` on every process (the writer's view, e.g. of an output path)."""
    return allgather_objects(value)[0]


def _portable(err: BaseException) -> BaseException:
    try:
        return pickle.loads(pickle.dumps(err))
    except Exception:
        return RuntimeError(f"{type(err).__name__}: {err}")


def _raise_first(errors: list):
    """Raise the first process's error, if any process has one, on every process alike."""
    failed = [e for e in errors if e is not None]
    if failed:
        raise failed[0]


def share(n: int) -> np.ndarray:
    """This process's items of 0 … n − 1: a contiguous block of ⌈n / processes⌉, padded (where the
    items run out) by repeating the last item, so every process holds the same count."""
    count = process_count()
    per = -(-n // count)
    start = process_index() * per
    return np.minimum(np.arange(start, start + per), n - 1)


def map_processes(fn, n: int):
    """`fn(np.arange(n))` with the items split over the processes: each runs `fn(indices)` on its
    `share(n)` and the results (a pytree of arrays with a leading item axis) are gathered
    (`allgather_objects`), so every process returns the whole result, as NumPy arrays.

    `fn` must treat each item independently (its own key, its own data). With one process this
    is just `fn(np.arange(n))`. An exception on any process is raised on every process.
    """
    if process_count() == 1 or n == 0:
        return fn(np.arange(n))
    try:
        payload = None, jax.tree.map(np.asarray, fn(share(n)))
    except Exception as err:
        payload = _portable(err), None
    gathered = allgather_objects(payload)  # one gather for the whole pytree and the errors
    _raise_first([error for error, _ in gathered])
    return jax.tree.map(lambda *parts: np.concatenate(parts)[:n], *[out for _, out in gathered])


def map_objects(fn, n: int, wrap=lambda items: items) -> list:
    """`[fn(i) for i in range(n)]` with the items split over the processes and the (picklable)
    results gathered, in order, on every process. Each process stops at its first exception; the
    list then holds that exception in its item's place, and `None` for the items not reached
    (later items of that process): the caller raises in item order. `wrap` wraps the iteration
    over this process's items (e.g. a progress bar)."""
    own = range(n) if process_count() == 1 or n == 0 else sorted(set(share(n).tolist()))
    results = []
    for i in wrap(own):
        try:
            results.append(fn(i))
        except Exception as err:
            results.append(_portable(err) if process_count() > 1 else err)
            break
    if process_count() == 1 or n == 0:
        return results + [None] * (n - len(results))
    gathered = [None] * n
    for items, values in allgather_objects((list(own), results)):
        for i, value in zip(items, values):
            gathered[i] = value
    return gathered


def batch_mesh(devices=None) -> Mesh:
    """A 1-D mesh named `"batch"` over `devices` (default: this process's devices)."""
    devices = jax.local_devices() if devices is None else list(devices)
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
    """A batch mesh over the most of this process's devices (in `jax.local_devices()` order)
    whose number divides `n`: a batch of n splits over it without padding."""
    devices = jax.local_devices()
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
