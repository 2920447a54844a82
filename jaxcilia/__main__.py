"""`python -m jaxcilia` and the `jaxcilia` console script: the CLI with one JAX host device per core."""

import os
import sys


def host_cores() -> int:
    """The CPU cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def use_every_core():
    """One JAX host (CPU) device per core, unless `XLA_FLAGS` already sets the count.

    JAX's CPU backend is one device by default, and jaxcilia's batched work (NUTS chains,
    trace batches, solver paths) is split over devices (`jaxcilia.sharding`): one device per
    core lets a `jaxcilia fit` run its chains side by side. This must happen before JAX starts
    its backends, hence here, before the command modules are imported. GPUs are unaffected.
    Only the environment is set: `--help` imports no JAX (nor numpyro).
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:  # what `numpyro.set_host_device_count` does
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={host_cores()}".strip()


def run() -> int:
    use_every_core()
    from .cli import main

    if not _joining():
        return main()
    from .sharding import run_joined  # a multi-process run, where the environment describes one

    return run_joined(main)


def _joining() -> bool:
    """`sharding.joining()` without importing JAX: whether the environment describes a multi-process run."""
    if not any(os.environ.get(v) for v in ("JAX_COORDINATOR_ADDRESS", "SLURM_STEP_NUM_TASKS", "OMPI_COMM_WORLD_SIZE")):
        return False
    from .sharding import joining

    return joining()


if __name__ == "__main__":
    sys.exit(run())
