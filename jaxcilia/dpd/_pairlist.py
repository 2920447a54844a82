"""Compact half neighbour lists built inside the compiled step, over cell-ordered particles.

A rebuild (all inside `jit`, no host round trip):

1. Particles are binned into a grid of *columns* in x, y (side ≥ r_list/2, r_list = r_c + skin)
   cut into *slabs* along z (thickness ≥ r_list/2), and sorted by (column, slab): `perm`. Each
   column's particles are then contiguous and ordered by slab.
2. A particle's neighbours in a column lie in a window of consecutive slabs (circular in z), a
   contiguous (circular) range of the sorted order. Each pair is visited once (LAMMPS's half
   stencil, in columns): the particle's own column forward of it, and the columns (dx, dy) with
   dx > 0, or dx = 0 and dy > 0, whose lateral gap is below r_list; each column's window reaches
   only the slabs within r_list of the particle across that gap (a spherical stencil).
3. The windows are laid end to end, so the candidates are exactly the particles in them (no
   padding to the widest window): candidate p belongs to the window whose start is the last one
   ≤ p. Candidates are tested against r_list and packed into 16-bit masks; the pairs are
   compacted by *selecting the q-th set bit* of each mask (a gather, not a scatter, which XLA
   runs an order of magnitude faster on CPU).

The result is a flat list holding each pair once, in the sorted order, sorted by i, sized to the real
number of pairs plus a margin. Capacities (candidate and pair counts, both sums over the box, so
they fluctuate far less than any one window) are static; a rebuild that exceeds one sets
`overflow`, and the driver (`_run.Simulation`) reallocates outside jit and redoes the steps.
Boxes too small for five columns (or five slabs) use one column (or one slab),
which degrades gracefully to all pairs for tiny systems.

The pair noise hashes the particles' *original* indices, so a trajectory does not depend on
the order the list happens to be in; only the summation order of the forces does (round-off).
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from ._pair import PairResult, PairTable, minimum_image, pair_force_magnitude, pair_stress
from ._rng import pair_noise

_COLUMNS_PER_CUTOFF = 2
_SLABS_PER_CUTOFF = 2
_BITS = 16  # candidates per mask word
_SCAN_BLOCK = 32  # `_cumsum` block


class Grid(eqx.Module):
    """Static geometry of the cell grid for a cubic box of side `box` and list cut-off `cutoff`.

    `stencil` holds the half stencil's column offsets (dx, dy) with each one's slab reach k: the
    own column (0, 0) first, forward of the particle over k slabs; the others over ±k slabs.
    """

    box: float = eqx.field(static=True)
    cutoff: float = eqx.field(static=True)
    n_col: int = eqx.field(static=True)
    n_slab: int = eqx.field(static=True)
    stencil: tuple = eqx.field(static=True)

    @classmethod
    def make(cls, box: float, cutoff: float):
        per = _COLUMNS_PER_CUTOFF
        n_col = int(box // (cutoff / per))
        if n_col < 2 * per + 1:  # too few for the stencil not to meet itself across the box
            per, n_col = 0, 1
        n_slab = max(int(box // (cutoff / _SLABS_PER_CUTOFF)), 1)
        h = box / n_slab
        if n_slab < 2 * math.ceil(cutoff / h - 1e-12) + 1:
            n_slab, h = 1, box

        def k_of(gap):
            return 0 if n_slab == 1 else math.ceil(math.sqrt(cutoff**2 - gap**2) / h - 1e-12)

        stencil = [(0, 0, k_of(0.0))]
        w = box / n_col
        for dx in range(per + 1):
            for dy in range(-per, per + 1):
                gap = math.hypot(max(abs(dx) - 1, 0) * w, max(abs(dy) - 1, 0) * w)
                if (dx > 0 or dy > 0) and gap < cutoff:
                    stencil.append((dx, dy, k_of(gap)))
        return cls(float(box), float(cutoff), n_col, n_slab, tuple(stencil))


class Capacity(eqx.Module):
    """Static sizes: candidate count (a multiple of the mask width) and pair count."""

    candidates: int = eqx.field(static=True)
    pairs: int = eqx.field(static=True)

    def __check_init__(self):
        if self.candidates % _BITS or self.candidates < _BITS or self.pairs < 1:
            raise ValueError(f"Capacity: candidates must be a positive multiple of {_BITS}, got "
                             f"{self.candidates} (pairs {self.pairs})")

    @classmethod
    def fitted(cls, need_candidates, need_pairs, margin):
        """The smallest capacities that hold `need_*` with `margin`."""
        return cls(_BITS * -(-(math.ceil(margin * need_candidates) + 64) // _BITS),
                   math.ceil(margin * need_pairs) + 64)

    def grown(self, need_candidates, need_pairs, margin):
        """Capacities that hold `need_*` with 15 % more than `margin` (a list that overflowed is
        filling up), never smaller than now."""
        fit = Capacity.fitted(need_candidates, need_pairs, 1.15 * margin)
        return Capacity(max(self.candidates, fit.candidates), max(self.pairs, fit.pairs))

    def oversized(self, need_candidates, need_pairs, margin):
        """True when a fitted list would be markedly cheaper: 25 % fewer candidates or pairs
        (beyond what `grown` adds, so growing and shrinking cannot alternate)."""
        fit = Capacity.fitted(need_candidates, need_pairs, margin)
        return fit.candidates < 0.75 * self.candidates or fit.pairs < 0.75 * self.pairs


class PairList(eqx.Module):
    """A compact half list over cell-ordered particles (see module docstring).

    Fields:
        perm: (N,) sorted position → original particle index.
        inv: (N,) original index → sorted position.
        i, j: (P,) sorted positions of each pair (each pair once), sorted by i; padding is N.
        n_pairs: number of valid pairs.
        reference: (N, 3) positions (original order) the list was built at.
        need_candidates, need_pairs: the candidate and pair counts found (for reallocation).
        overflow: True if either exceeded its capacity (the list is then incomplete).
    """

    perm: Int[Array, " N"]
    inv: Int[Array, " N"]
    i: Int[Array, " P"]
    j: Int[Array, " P"]
    n_pairs: Int[Array, ""]
    reference: Float[Array, "N 3"]
    need_candidates: Int[Array, ""]
    need_pairs: Int[Array, ""]
    overflow: Bool[Array, ""]


def _select_bit(word, q):
    """Position of the q-th (0-based) set bit of each `_BITS`-bit `word` (binary search on popcounts)."""
    pos = jnp.zeros(word.shape, jnp.int32)
    s = _BITS // 2
    while s:
        low = jax.lax.population_count(word & jnp.uint32((1 << s) - 1)).astype(jnp.int32)
        up = q >= low
        word = jnp.where(up, word >> jnp.uint32(s), word)
        q = jnp.where(up, q - low, q)
        pos = jnp.where(up, pos + s, pos)
        s //= 2
    return pos


def _wrap(t, count):
    """t mod count for 0 ≤ t < 2·count (every in-window candidate), without an integer division."""
    return jnp.where(t >= count, t - count, t)


def _cumsum(x):
    """Inclusive cumulative sum of a 1-D int32 array, in blocks of `_SCAN_BLOCK` (running sums
    within each block, the blocks' totals recursively): about 3× faster than `jnp.cumsum` (an
    associative scan) on CPU."""
    n, b = x.shape[0], _SCAN_BLOCK
    if n <= b:
        return jnp.cumsum(x, dtype=x.dtype)
    y = jnp.pad(x, (0, -n % b)).reshape(-1, b)
    cols = [y[:, 0]]
    for k in range(1, b):
        cols.append(cols[-1] + y[:, k])
    rows = jnp.stack(cols, axis=1)
    ahead = _cumsum(rows[:, -1]) - rows[:, -1]
    return (rows + ahead[:, None]).reshape(-1)[:n]


def _owner(starts, size):
    """For each p < size, the index of the last start ≤ p (starts non-decreasing, starts[0] = 0):
    which of the laid-end-to-end windows (or words) element p belongs to."""
    marks = jnp.zeros(size, jnp.int32).at[starts].add(1, mode="drop")
    return _cumsum(marks) - 1


def build(grid: Grid, cap: Capacity, R) -> PairList:
    """Build the half list of all pairs closer than `grid.cutoff` at positions R (N, 3)."""
    n = R.shape[0]
    box, nc, nz = grid.box, grid.n_col, grid.n_slab
    X = jnp.mod(R, box)
    cx = jnp.minimum((X[:, 0] * (nc / box)).astype(jnp.int32), nc - 1)
    cy = jnp.minimum((X[:, 1] * (nc / box)).astype(jnp.int32), nc - 1)
    cz = jnp.minimum((X[:, 2] * (nz / box)).astype(jnp.int32), nz - 1)
    col = cx * nc + cy
    perm = jnp.argsort(col * nz + cz, stable=True).astype(jnp.int32)
    inv = jnp.zeros(n, jnp.int32).at[perm].set(jnp.arange(n, dtype=jnp.int32))
    Xs, col_s, cz_s = X[perm], col[perm], cz[perm]

    counts = jnp.zeros((nc * nc, nz), jnp.int32).at[col_s, cz_s].add(1)
    col_count = jnp.sum(counts, axis=1, dtype=jnp.int32)
    col_start = jnp.cumsum(col_count, dtype=jnp.int32) - col_count
    twice = jnp.concatenate([counts, counts], axis=1)
    pre = jnp.concatenate([jnp.zeros((nc * nc, 1), jnp.int32), jnp.cumsum(twice, axis=1, dtype=jnp.int32)], axis=1)
    local = jnp.arange(n, dtype=jnp.int32) - col_start[col_s]  # rank within own column

    cxs, cys = col_s // nc, col_s % nc
    starts, lengths, columns = [], [], []
    for dx, dy, k in grid.stencil:
        if (dx, dy) == (0, 0):
            c = col_s
            first = local + 1
            end = pre[c, cz_s + k + 1]
        else:
            c = ((cxs + dx) % nc) * nc + (cys + dy) % nc
            lo = jnp.mod(cz_s - k, nz)
            first = pre[c, lo]
            end = pre[c, lo + 2 * k + 1]
        starts.append(first)
        lengths.append(end - first)
        columns.append(c)
    first = jnp.stack(starts, 1).reshape(-1)   # (N·C,) window start, local to its column
    length = jnp.stack(lengths, 1).reshape(-1)
    ccol = jnp.stack(columns, 1).reshape(-1)
    base, cnt = col_start[ccol], jnp.maximum(col_count[ccol], 1)
    end = _cumsum(length)
    need_candidates = end[-1]

    # Candidates laid end to end: candidate p is the t-th particle of window w.
    w = _owner(end - length, cap.candidates)
    t = jnp.arange(cap.candidates, dtype=jnp.int32) - (end - length)[w]
    ci = w // len(grid.stencil)
    cj = base[w] + _wrap(first[w] + t, cnt[w])
    X32 = Xs.astype(jnp.float32)  # the skin absorbs float32 round-off in the list test
    r2 = sum(minimum_image(x[ci] - x[cj], jnp.float32(box)) ** 2 for x in X32.T)
    ok = (t < length[w]) & (r2 < jnp.float32((grid.cutoff + 1e-3) ** 2))
    bit = jnp.arange(_BITS, dtype=jnp.uint32)
    words = jnp.sum(jnp.where(ok.reshape(-1, _BITS), jnp.uint32(1) << bit, jnp.uint32(0)),
                    axis=-1, dtype=jnp.uint32)
    w_count = jax.lax.population_count(words).astype(jnp.int32)
    w_end = _cumsum(w_count)
    need_pairs = w_end[-1]

    # Compaction by gathers: pair p sits in word `word_id` as its q-th set bit.
    p = jnp.arange(cap.pairs, dtype=jnp.int32)
    word_id = _owner(w_end - w_count, cap.pairs)
    valid = p < need_pairs
    q = word_id * _BITS + _select_bit(words[word_id], p - (w_end - w_count)[word_id])
    pi = jnp.where(valid, ci[q], n)
    pj = jnp.where(valid, cj[q], n)
    overflow = (need_candidates > cap.candidates) | (need_pairs > cap.pairs)
    return PairList(perm, inv, pi, pj, need_pairs, jnp.asarray(R), need_candidates, need_pairs, overflow)


def estimate_capacity(grid: Grid, n: int, margin=1.3):
    """Capacities for N particles spread evenly (an ideal gas), with `margin`; overflow grows them."""
    density = n / grid.box**3
    area, h = (grid.box / grid.n_col) ** 2, grid.box / grid.n_slab
    volume = sum(area * (k + 0.5 if (dx, dy) == (0, 0) else 2 * k + 1) * h for dx, dy, k in grid.stencil)
    candidates = min(density * volume, n) * n
    pairs = 0.5 * n * density * 4.0 / 3.0 * math.pi * grid.cutoff**3
    return Capacity.fitted(candidates, pairs, margin)


def moved_too_far(nl: PairList, R, box, skin):
    """True when some particle is more than skin/2 from where the list was built."""
    d = minimum_image(R - nl.reference.astype(R.dtype), box)
    return jnp.max(jnp.sum(d * d, axis=1)) > (0.5 * skin) ** 2


def pair_forces(table: PairTable, box, R, V, species, nl: PairList, key, dt,
                acc_dtype=jnp.float64) -> PairResult:
    """Conservative + dissipative + random DPD forces over a `PairList` (each pair once, ±F).

    Same physics and noise as `dpd_pair_forces` (Groot & Warren 1997, eqs 2–5); F_ij = −F_ji
    exactly, since one force vector per pair is added to i and subtracted from j.
    """
    n = R.shape[0]
    sentinel = jnp.zeros((1, 3), R.dtype)
    Rs = jnp.concatenate([R[nl.perm], sentinel])
    Vs = jnp.concatenate([V[nl.perm], sentinel])
    orig = jnp.concatenate([nl.perm, jnp.array([n], nl.perm.dtype)])
    s_sorted = jnp.concatenate([species[nl.perm], jnp.zeros(1, species.dtype)])
    a_, b_ = nl.i, nl.j
    dr = [minimum_image(Rs[a_, c] - Rs[b_, c], box) for c in range(3)]
    dv = [Vs[a_, c] - Vs[b_, c] for c in range(3)]
    r2 = dr[0] * dr[0] + dr[1] * dr[1] + dr[2] * dr[2]
    rc = table.r_cut
    inside = (r2 < rc * rc) & (a_ < n)
    r = jnp.sqrt(jnp.where(inside, r2, rc * rc))
    w = jnp.where(inside, 1.0 - r / rc, 0.0)
    theta = pair_noise(key, orig[a_], orig[b_], R.dtype)
    rdotv = (dr[0] * dv[0] + dr[1] * dv[1] + dr[2] * dv[2]) / r
    f_mag, energy_ij = pair_force_magnitude(table, s_sorted[a_], s_sorted[b_], w, rdotv, theta, dt)
    f = [(f_mag / r) * x for x in dr]
    Fs = jnp.stack([jax.ops.segment_sum(fx, a_, n + 1, indices_are_sorted=True)
                    - jax.ops.segment_sum(fx, b_, n + 1) for fx in f], axis=1)
    force = Fs[:n][nl.inv]
    virial = jnp.sum((f_mag * r).astype(acc_dtype))
    energy = jnp.sum(energy_ij.astype(acc_dtype))
    return PairResult(force, virial, energy, pair_stress(dr, f, acc_dtype, 1.0))
