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


_ENVIRONMENT = ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID", "SLURM_STEP_NUM_TASKS",
                "OMPI_COMM_WORLD_SIZE", "JAXCILIA_JOIN_TIMEOUT_S", "JAXCILIA_HEARTBEAT_TIMEOUT_S")
"""The variables that describe a multi-process run (docs/contract.md §6.1)."""


def run() -> int:
    use_every_core()
    from .cli import main

    if not any(v in os.environ for v in _ENVIRONMENT):  # no JAX imported for a one-process run
        return main()
    from .errors import EXIT_BAD_INPUT, InputError
    from .sharding import joining, run_joined

    try:
        joined = joining()  # checks the environment first (`sharding.check_environment`)
    except InputError as err:
        print(f"jaxcilia: error: {err}; nothing run", file=sys.stderr)
        return EXIT_BAD_INPUT
    return run_joined(main) if joined else main()


if __name__ == "__main__":
    sys.exit(run())
