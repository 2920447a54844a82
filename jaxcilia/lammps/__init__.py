"""The coarse-grained cilium on LAMMPS (issue 18): export, run over MPI, compare with our engine.

    from jaxcilia import cgmodel, lammps
    model = cgmodel.build(jc.params.Cilium(), cgmodel.CGConfig(solvent="dpd"))
    ex = lammps.export(model, seed=1)                # data file + commands (see `_export`)
    lammps.write(ex, "run/")                         # run/cilium.data, run/in.cilium
    out = lammps.simulate(model, n_samples=2000, every=50, ranks=4)   # tips, k_BT of body, bath
    cgmodel.write_tip_trace("tip.h5", model, out.tips, every=50)      # `jaxcilia analyze` reads it

The `lammps` and `mpich` packages come from PyPI (`pip install 'jaxcilia[lammps]'`).
"""

from ._export import Export, export, write
from ._run import LammpsRun, lammps_instance, simulate

__all__ = ["Export", "LammpsRun", "export", "lammps_instance", "simulate", "write"]
