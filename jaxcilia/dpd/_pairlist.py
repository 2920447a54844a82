"""Compact half neighbour lists built inside the compiled step, over cell-ordered particles.

A rebuild (all inside `jit`, no host round trip):

1. Particles are binned into a grid of *columns* (x, y side ≥ the list cut-off r_c + skin) cut
   into *slabs* along z (thickness ≈ cut-off/2), and sorted by (column, slab): `perm`. Each
   column's particles are then contiguous and ordered by slab.
2. A particle's neighbours in a column lie in a window of consecutive slabs (circular in z), a
   contiguous (circular) range of the sorted order. Each pair is visited once: the particle's
   own column forward of it (up to `k` slabs), and four of its eight neighbouring columns —
   (1, −1), (1, 0), (1, 1), (0, 1) — over ±`k` slabs (LAMMPS's half stencil, in columns).
3. Window candidates are tested against the cut-off and packed into 16-bit masks; the pairs
   are compacted by *selecting the q-th set bit* of each mask (a gather, not a scatter, which
   XLA runs an order of magnitude faster on CPU).

The result is a flat list holding each pair once, in the sorted order, sorted by i, sized to the real
number of pairs plus a margin. Capacities (window width, pair count) are static; a rebuild
that exceeds one sets `overflow`, and the driver (`_run.Simulation`) reallocates outside jit
and redoes the steps. Boxes too small for three columns (or five slabs) use one column (or
one slab), which degrades gracefully to all pairs for tiny systems.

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

_HALF_COLUMNS = ((0, 0), (1, -1), (1, 0), (1, 1), (0, 1))
_SLABS_PER_CUTOFF = 2
_BITS = 16  # candidates per mask word


class Grid(eqx.Module):
    """Static geometry of the cell grid for a cubic box of side `box` and list cut-off `cutoff`."""

    box: float = eqx.field(static=True)
    cutoff: float = eqx.field(static=True)
    n_col: int = eqx.field(static=True)
    n_slab: int = eqx.field(static=True)
    reach: int = eqx.field(static=True)

    @classmethod
    def make(cls, box: float, cutoff: float):
        n_col = int(box // cutoff)
        n_col = n_col if n_col >= 3 else 1
        n_slab = int(box // (cutoff / _SLABS_PER_CUTOFF))
        reach = math.ceil(cutoff / (box / n_slab) - 1e-12) if n_slab else 0
        if n_slab < 2 * reach + 1:
            n_slab, reach = 1, 0
        return cls(float(box), float(cutoff), n_col, n_slab, reach)

    @property
    def columns(self):
        """Half-stencil column offsets in use (only the own column when there is one column)."""
        return _HALF_COLUMNS if self.n_col > 1 else _HALF_COLUMNS[:1]


class Capacity(eqx.Module):
    """Static sizes: window width (candidates per particle and column) and pair count."""

    window: int = eqx.field(static=True)
    pairs: int = eqx.field(static=True)

    @classmethod
    def fitted(cls, need_window, need_pairs, margin):
        """The smallest capacities that hold `need_*` with `margin`."""
        return cls(math.ceil(margin * need_window) + 2, math.ceil(margin * need_pairs) + 64)

    def grown(self, need_window, need_pairs, margin):
        """Capacities that hold `need_*` with 15 % more than `margin` (a list that overflowed is
        filling up), never smaller than now."""
        fit = Capacity.fitted(need_window, need_pairs, 1.15 * margin)
        return Capacity(max(self.window, fit.window), max(self.pairs, fit.pairs))

    def oversized(self, need_window, need_pairs, margin):
        """True when a fitted list would be markedly cheaper: fewer mask words and a 20 % narrower
        window, or 25 % fewer pairs (beyond what `grown` adds, so growing and shrinking cannot
        alternate)."""
        fit = Capacity.fitted(need_window, need_pairs, margin)
        fewer_words = -(-fit.window // _BITS) < -(-self.window // _BITS)
        return (fewer_words and fit.window < 0.8 * self.window) or fit.pairs < 0.75 * self.pairs


class PairList(eqx.Module):
    """A compact half list over cell-ordered particles (see module docstring).

    Fields:
        perm: (N,) sorted position → original particle index.
        inv: (N,) original index → sorted position.
        i, j: (P,) sorted positions of each pair (each pair once), sorted by i; padding is N.
        n_pairs: number of valid pairs.
        reference: (N, 3) positions (original order) the list was built at.
        need_window, need_pairs: the widest window and the pair count found (for reallocation).
        overflow: True if either exceeded its capacity (the list is then incomplete).
    """

    perm: Int[Array, " N"]
    inv: Int[Array, " N"]
    i: Int[Array, " P"]
    j: Int[Array, " P"]
    n_pairs: Int[Array, ""]
    reference: Float[Array, "N 3"]
    need_window: Int[Array, ""]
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


def build(grid: Grid, cap: Capacity, R) -> PairList:
    """Build the half list of all pairs closer than `grid.cutoff` at positions R (N, 3)."""
    n = R.shape[0]
    box, nc, nz, k = grid.box, grid.n_col, grid.n_slab, grid.reach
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
    for dx, dy in grid.columns:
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
    first = jnp.stack(starts, 1)          # (N, C) window start, local to its column
    length = jnp.stack(lengths, 1)        # (N, C)
    ccol = jnp.stack(columns, 1)          # (N, C)
    base, cnt = col_start[ccol], jnp.maximum(col_count[ccol], 1)
    need_window = jnp.max(length)

    # Candidates (N, C, words, B): the t-th particle of each window, t = word·B + bit.
    n_words = -(-cap.window // _BITS)
    t = jnp.arange(n_words * _BITS, dtype=jnp.int32).reshape(1, 1, n_words, _BITS)
    cand = base[..., None, None] + _wrap(first[..., None, None] + t, cnt[..., None, None])
    X32 = Xs.astype(jnp.float32)  # the skin absorbs float32 round-off in the list test
    r2 = sum(minimum_image(x[:, None, None, None] - x[cand], jnp.float32(box)) ** 2 for x in X32.T)
    ok = (t < length[..., None, None]) & (r2 < jnp.float32((grid.cutoff + 1e-3) ** 2))
    words = jnp.sum(jnp.where(ok, jnp.uint32(1) << t.astype(jnp.uint32) % _BITS, jnp.uint32(0)),
                    axis=-1, dtype=jnp.uint32).reshape(-1)          # (N·C·words,)
    w_count = jax.lax.population_count(words).astype(jnp.int32)
    w_offset = jnp.cumsum(w_count, dtype=jnp.int32) - w_count
    need_pairs = jnp.sum(w_count, dtype=jnp.int32)

    # Compaction by gathers: pair p sits in word `word_id` as its q-th set bit.
    p = jnp.arange(cap.pairs, dtype=jnp.int32)
    word_id = jnp.repeat(jnp.arange(words.size, dtype=jnp.int32), w_count,
                         total_repeat_length=cap.pairs)
    valid = p < need_pairs
    bit = _select_bit(words[word_id], p - w_offset[word_id])
    window, word = word_id // n_words, word_id % n_words
    row = window // first.shape[1]
    tt = word * _BITS + bit
    j = base.reshape(-1)[window] + _wrap(first.reshape(-1)[window] + tt, cnt.reshape(-1)[window])
    pi = jnp.where(valid, row, n)
    pj = jnp.where(valid, j, n)
    overflow = (need_window > cap.window) | (need_pairs > cap.pairs)
    return PairList(perm, inv, pi, pj, need_pairs, jnp.asarray(R), need_window, need_pairs, overflow)


def estimate_capacity(grid: Grid, n: int, margin=1.3):
    """Capacities for N particles spread evenly (an ideal gas), with `margin`; overflow grows them."""
    density = n / grid.box**3
    side = grid.box / grid.n_col
    height = grid.box if grid.n_slab == 1 else (2 * grid.reach + 1) * grid.box / grid.n_slab
    window = density * side * side * height
    window = window + 4.0 * math.sqrt(window) + 8
    pairs = 0.5 * n * density * 4.0 / 3.0 * math.pi * grid.cutoff**3
    return Capacity(math.ceil(min(window, n)), math.ceil(margin * pairs) + 64)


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
