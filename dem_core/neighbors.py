"""Neighbour search: a multi-level counting-sort cell list and a Verlet pair list.

Mixed sizes (15 mm balls with 1–3 mm powder) are handled by a *hierarchical grid*
(Ogarko & Luding 2012): particles are binned into size levels whose radii differ by
at most a factor of two, each level has its own grid with cell edge
``2 r_max(level) + skin``, and a particle searches the 27 neighbouring cells of its
own level and of every coarser level. Each pair is found exactly once, by its
particle of the finer level (or by the lower index within a level), so the cost
stays O(N) and the fine particles never search giant cells.

The pair list is a half list ``(pair_i, pair_j)`` sorted by the key
``pair_i * N + pair_j``; pairs within ``r_i + r_j + skin`` are kept and the list is
rebuilt when a particle has moved more than ``skin / 2``. Contact history moves to
the new list by a linear merge of the sorted keys.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit


def assign_levels(
    radius: np.ndarray, skin: float, *, hierarchical: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Bin particles into size levels.

    Parameters
    ----------
    radius : ndarray, shape (N,), [m]
    skin : float
        Verlet skin [m].
    hierarchical : bool
        False puts every particle on one level (a single grid).

    Returns
    -------
    level : ndarray, shape (N,), int32
        Level of each particle (0 = finest).
    level_cell : ndarray, shape (L,), [m]
        Minimum cell edge of each level: ``2 r_max(level) + skin``.
    """
    if not hierarchical:
        return np.zeros(radius.shape[0], dtype=np.int32), np.array(
            [2.0 * radius.max() + skin]
        )
    r_min = float(radius.min())
    raw = np.floor(np.log2(radius / r_min) + 1e-12).astype(np.int64)
    used = np.unique(raw)
    level = np.searchsorted(used, raw).astype(np.int32)
    level_cell = np.array(
        [2.0 * float(radius[level == k].max()) + skin for k in range(len(used))]
    )
    return level, level_cell


@njit
def _grid_setup(
    pos, n_levels, level_cell, periodic_axis, period_lo, period_len, max_cells, meta
):
    """Fill ``meta[l] = (lo xyz, cell edge xyz, n cells xyz, offset)`` for every level."""
    n = pos.shape[0]
    lo = np.empty(3)
    hi = np.empty(3)
    for d in range(3):
        lo[d] = math.inf
        hi[d] = -math.inf
    for i in range(n):
        for d in range(3):
            v = pos[i, d]
            lo[d] = min(lo[d], v)
            hi[d] = max(hi[d], v)
    if periodic_axis >= 0:
        lo[periodic_axis] = period_lo
        hi[periodic_axis] = period_lo + period_len
    scale = 1.0
    while True:
        total = 0
        for lv in range(n_levels):
            cs = level_cell[lv] * scale
            cells = 1
            for d in range(3):
                ext = hi[d] - lo[d]
                if d == periodic_axis:
                    nc = max(1, int(period_len / cs))
                    edge = period_len / nc
                else:
                    nc = int(ext / cs) + 1
                    edge = cs
                meta[lv, d] = lo[d]
                meta[lv, 3 + d] = edge
                meta[lv, 6 + d] = nc
                cells *= nc
            meta[lv, 9] = total
            total += cells
        if total <= max_cells:
            return total
        scale *= 1.05 * (total / max_cells) ** (1.0 / 3.0)


@njit
def _cell_coord(meta, lv, d, x):
    c = int((x - meta[lv, d]) / meta[lv, 3 + d])
    nc = int(meta[lv, 6 + d])
    if c < 0:
        return 0
    if c >= nc:
        return nc - 1
    return c


@njit(inline="always")
def _neighbour_cells(meta, lv, d, x, periodic_axis, offs):
    """Write the cell coordinates along ``d`` next to (and of) coordinate ``x``
    at level ``lv`` into ``offs[d]``, in increasing order without repeats where
    ``d`` is not periodic; return how many."""
    nc = int(meta[lv, 6 + d])
    c0 = _cell_coord(meta, lv, d, x)
    if d != periodic_axis:
        lo = max(c0 - 1, 0)
        hi = min(c0 + 1, nc - 1)
        for k in range(hi - lo + 1):
            offs[d, k] = lo + k
        return hi - lo + 1
    k = 0
    for o in (-1, 0, 1):
        c = (c0 + o) % nc
        dup = False
        for q in range(k):
            if offs[d, q] == c:
                dup = True
        if not dup:
            offs[d, k] = c
            k += 1
    return k


@njit
def build_pairs(
    pos,
    radius,
    level,
    level_cell,
    skin,
    periodic_axis,
    period_lo,
    period_len,
    meta,
    cell_of,
    cell_start,
    cell_sorted,
    pair_i,
    pair_j,
):
    """Build the sorted half pair list (out: pair_i, pair_j and the cell arrays).

    Parameters
    ----------
    pos : ndarray, shape (N, 3), [m]
        Positions (wrapped into the periodic box along ``periodic_axis``).
    radius : ndarray, shape (N,), [m]
    level : ndarray, shape (N,), int32
    level_cell : ndarray, shape (L,), [m]
    skin : float, [m]
    periodic_axis : int
        0, 1, 2 or -1 for none.
    period_lo, period_len : float, [m]
        Periodic box start and length along ``periodic_axis``.
    meta : ndarray, shape (L, 10)
        Work array for the grid layout.
    cell_of, cell_sorted : ndarray, shape (N,), int64
        Work arrays.
    cell_start : ndarray, shape (max_cells + 1,), int64
        Work array; its length bounds the number of cells.
    pair_i, pair_j : ndarray, shape (P,), int32
        Output buffers of capacity P.

    Returns
    -------
    int
        The number of pairs found; if it exceeds P only the first P were stored
        and the caller must grow the buffers and call again.
    """
    n = pos.shape[0]
    n_levels = level_cell.shape[0]
    max_cells = cell_start.shape[0] - 1
    total = _grid_setup(
        pos, n_levels, level_cell, periodic_axis, period_lo, period_len, max_cells, meta
    )
    for c in range(total + 1):
        cell_start[c] = 0
    for i in range(n):
        lv = level[i]
        cx = _cell_coord(meta, lv, 0, pos[i, 0])
        cy = _cell_coord(meta, lv, 1, pos[i, 1])
        cz = _cell_coord(meta, lv, 2, pos[i, 2])
        c = int(meta[lv, 9]) + (cx * int(meta[lv, 7]) + cy) * int(meta[lv, 8]) + cz
        cell_of[i] = c
        cell_start[c + 1] += 1
    for c in range(total):
        cell_start[c + 1] += cell_start[c]
    fill = cell_start[:total].copy()
    for i in range(n):
        c = cell_of[i]
        cell_sorted[fill[c]] = i
        fill[c] += 1

    cap = pair_i.shape[0]
    n_pairs = 0
    offs = np.empty((3, 3), dtype=np.int64)
    n_offs = np.empty(3, dtype=np.int64)
    for i in range(n):
        li = level[i]
        xi = pos[i, 0]
        yi = pos[i, 1]
        zi = pos[i, 2]
        ri = radius[i]
        seg = n_pairs
        for lv in range(li, n_levels):
            base = int(meta[lv, 9])
            for d in range(3):
                n_offs[d] = _neighbour_cells(
                    meta, lv, d, pos[i, d], periodic_axis, offs
                )
            ny = int(meta[lv, 7])
            nz = int(meta[lv, 8])
            # the z neighbours of a cell are consecutive cells (z varies fastest):
            # without a periodic wrap along z their members are one run
            z_run = periodic_axis != 2
            for a in range(n_offs[0]):
                for b in range(n_offs[1]):
                    row = base + (offs[0, a] * ny + offs[1, b]) * nz
                    for e in range(1 if z_run else n_offs[2]):
                        if z_run:
                            s0 = cell_start[row + offs[2, 0]]
                            s1 = cell_start[row + offs[2, n_offs[2] - 1] + 1]
                        else:
                            s0 = cell_start[row + offs[2, e]]
                            s1 = cell_start[row + offs[2, e] + 1]
                        for s in range(s0, s1):
                            j = cell_sorted[s]
                            if lv == li and j <= i:
                                continue
                            dx = xi - pos[j, 0]
                            dy = yi - pos[j, 1]
                            dz = zi - pos[j, 2]
                            if periodic_axis == 0:
                                dx -= period_len * math.floor(dx / period_len + 0.5)
                            elif periodic_axis == 1:
                                dy -= period_len * math.floor(dy / period_len + 0.5)
                            elif periodic_axis == 2:
                                dz -= period_len * math.floor(dz / period_len + 0.5)
                            cut = ri + radius[j] + skin
                            if dx * dx + dy * dy + dz * dz < cut * cut:
                                if n_pairs < cap:
                                    pair_i[n_pairs] = i
                                    pair_j[n_pairs] = j
                                n_pairs += 1
        # sort this particle's segment by partner index (keys stay globally sorted)
        end = min(n_pairs, cap)
        for a in range(seg + 1, end):
            v = pair_j[a]
            b = a - 1
            while b >= seg and pair_j[b] > v:
                pair_j[b + 1] = pair_j[b]
                b -= 1
            pair_j[b + 1] = v
    return n_pairs


@njit
def merge_history(n_part, old_i, old_j, n_old, old_hist, new_i, new_j, n_new, new_hist):
    """Carry contact history to a rebuilt pair list (out: new_hist).

    Both lists are sorted by ``i * n_part + j``. ``old_hist`` and ``new_hist`` have
    shape (P, H): all history components of a pair in one row.
    """
    h = old_hist.shape[1]
    a = 0
    for b in range(n_new):
        key = np.int64(new_i[b]) * n_part + new_j[b]
        while a < n_old and np.int64(old_i[a]) * n_part + old_j[a] < key:
            a += 1
        if a < n_old and np.int64(old_i[a]) * n_part + old_j[a] == key:
            for c in range(h):
                new_hist[b, c] = old_hist[a, c]
        else:
            for c in range(h):
                new_hist[b, c] = 0.0


def brute_force_pairs(
    pos: np.ndarray,
    radius: np.ndarray,
    cutoff_extra: float,
    periodic_axis: int = -1,
    period_len: float = 0.0,
) -> set[tuple[int, int]]:
    """All pairs ``i < j`` closer than ``r_i + r_j + cutoff_extra`` (O(N²), for tests)."""
    d = pos[:, None, :] - pos[None, :, :]
    if periodic_axis >= 0:
        d[..., periodic_axis] -= period_len * np.floor(
            d[..., periodic_axis] / period_len + 0.5
        )
    dist2 = np.einsum("ijk,ijk->ij", d, d)
    cut = radius[:, None] + radius[None, :] + cutoff_extra
    ii, jj = np.nonzero(np.triu(dist2 < cut * cut, k=1))
    return {(int(a), int(b)) for a, b in zip(ii, jj, strict=True)}
