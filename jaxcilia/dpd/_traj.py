"""Extended XYZ trajectories (read by OVITO, ASE, VMD) and CSV thermodynamic logs."""

import numpy as np

from .._io import atomic_file, refuse_existing


def extxyz_frame(positions, velocities, species, box, step, time, type_names=None):
    """One extended-XYZ frame as text: species, pos and velo columns, cubic periodic lattice."""
    positions = np.asarray(positions, dtype=np.float64)
    velocities = np.asarray(velocities, dtype=np.float64)
    species = np.asarray(species)
    names = np.asarray(type_names if type_names is not None else [f"T{t}" for t in range(species.max() + 1)])
    n = positions.shape[0]
    head = (f'{n}\nLattice="{box:.10g} 0 0 0 {box:.10g} 0 0 0 {box:.10g}" '
            f'Properties=species:S:1:pos:R:3:velo:R:3 step={int(step)} Time={time:.10g} '
            f'pbc="T T T"\n')
    rows = np.column_stack([names[species].astype(object), positions, velocities])
    body = "\n".join(" ".join([r[0]] + [f"{x:.8g}" for x in r[1:]]) for r in rows)
    return head + body + "\n"


def read_extxyz(path):
    """Frames of an extended-XYZ file as a list of dicts: species, pos, velo, lattice, step."""
    frames = []
    with open(path) as fh:
        lines = fh.read().splitlines()
    k = 0
    while k < len(lines):
        n = int(lines[k])
        head = lines[k + 1]
        lattice = np.array(head.split('Lattice="')[1].split('"')[0].split(), dtype=float).reshape(3, 3)
        step = int(head.split("step=")[1].split()[0])
        cols = [ln.split() for ln in lines[k + 2:k + 2 + n]]
        frames.append({
            "species": [c[0] for c in cols],
            "pos": np.array([c[1:4] for c in cols], dtype=float),
            "velo": np.array([c[4:7] for c in cols], dtype=float),
            "lattice": lattice,
            "step": step,
        })
        k += 2 + n
    return frames


class TrajectoryWriter:
    """Context manager writing frames to `path` atomically (nothing appears if the run fails)."""

    def __init__(self, path, box, species, type_names=None, force=False):
        self.path = refuse_existing(path, force)
        self.box, self.species, self.type_names = box, np.asarray(species), type_names

    def __enter__(self):
        self._ctx = atomic_file(self.path)
        self._fh = self._ctx.__enter__()
        return self

    def write(self, positions, velocities, step, time):
        self._fh.write(extxyz_frame(positions, velocities, self.species, self.box, step, time,
                                    self.type_names))

    def __exit__(self, *exc):
        return self._ctx.__exit__(*exc)
