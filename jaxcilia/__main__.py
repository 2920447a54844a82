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
    """
    if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        import numpyro

        numpyro.set_host_device_count(host_cores())


def run() -> int:
    use_every_core()
    from .sharding import run_joined  # a multi-process run, where the environment describes one

    def main():
        from .cli import main

        return main()

    return run_joined(main)


if __name__ == "__main__":
    sys.exit(run())
