"""Geometry of the coarse-grained cell, in µm (NumPy; built once, outside jit).

The apical cell surface is the plane z = 0 (the bilayer); the actin cortex is a parallel sheet
`cortex_depth` below it; the basal body sits just under the cortex with its top at the cilium's
base; the axoneme rises along +z through a hole in both sheets.
"""

import numpy as np


def triangular_sheet(half_width, spacing, hole_radius):
    """A flat triangular lattice (vertex at the origin) in |x|, |y| ≤ half_width, minus a hole.

    Returns:
        dict with `xy` (V, 2) µm, `ij` (V, 2) lattice coordinates, `triangles` (T, 3),
        `edges` (E, 2), `quads` (D, 4) — for each interior edge j–k shared by triangles i-j-k
        and j-k-l, the quadruple (i, j, k, l) (i and l on opposite sides of j–k) — and `outer`
        (V,) True on the outer rim (within one spacing of the square's edge).
    """
    e1 = np.array([1.0, 0.0])
    e2 = np.array([0.5, np.sqrt(3.0) / 2.0])
    n = int(np.ceil(2.0 * half_width / spacing)) + 2
    index, xy, ij = {}, [], []
    for i in range(-2 * n, 2 * n + 1):
        for j in range(-n, n + 1):
            p = spacing * (i * e1 + j * e2)
            if np.all(np.abs(p) <= half_width + 1e-9) and np.hypot(*p) > hole_radius:
                index[(i, j)] = len(xy)
                xy.append(p)
                ij.append((i, j))
    triangles = []
    for (i, j), a in index.items():
        for corners in (((i + 1, j), (i, j + 1)), ((i + 1, j - 1), (i + 1, j))):
            if all(c in index for c in corners):
                triangles.append((a, index[corners[0]], index[corners[1]]))
    triangles = np.asarray(triangles, dtype=np.int64)
    opposite = {}
    for t in triangles:
        for k in range(3):
            edge = tuple(sorted((t[k], t[(k + 1) % 3])))
            opposite.setdefault(edge, []).append(t[(k + 2) % 3])
    edges = np.asarray(sorted(opposite), dtype=np.int64)
    quads = np.asarray([(o[0], e[0], e[1], o[1]) for e, o in sorted(opposite.items()) if len(o) == 2],
                       dtype=np.int64)
    xy = np.asarray(xy)
    outer = np.max(np.abs(xy), axis=1) > half_width - spacing
    return {"xy": xy, "ij": np.asarray(ij), "triangles": triangles, "edges": edges,
            "quads": quads, "outer": outer}


def hexagon_vertices(sheet, ring):
    """Indices of the six lattice vertices at distance `ring` spacings along the lattice axes."""
    ij = {tuple(v): k for k, v in enumerate(sheet["ij"])}
    steps = ((1, 0), (0, 1), (-1, 1), (-1, 0), (0, -1), (1, -1))
    return np.asarray([ij[(ring * a, ring * b)] for a, b in steps], dtype=np.int64)


def ring_points(n, radius, phase=0.0):
    """n points (n, 2) evenly on a circle of `radius`."""
    phi = phase + 2.0 * np.pi * np.arange(n) / n
    return radius * np.stack([np.cos(phi), np.sin(phi)], axis=1)


def ring_neighbour_pairs(indices, hop):
    """Pairs (indices[k], indices[k + hop mod n]) around a ring of particle indices."""
    idx = np.asarray(indices)
    return np.stack([idx, np.roll(idx, -hop)], axis=1)


def chain_triples(chain):
    """Successive (i, i+1, i+2) triples of a chain of particle indices."""
    c = np.asarray(chain)
    return np.stack([c[:-2], c[1:-1], c[2:]], axis=1)


def chain_pairs(chain):
    """Successive (i, i+1) bonds of a chain of particle indices."""
    c = np.asarray(chain)
    return np.stack([c[:-1], c[1:]], axis=1)
