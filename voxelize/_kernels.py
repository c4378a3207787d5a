"""Numba kernels of the voxelizer: plain arrays and scalars in, arrays out.

Conventions shared by every kernel
----------------------------------
* Sphere *images* (a sphere, or one of its periodic copies) come as separate arrays
  ``cx, cy, cz, r`` (float64) and ``label`` (uint8), already shifted by whole box
  lengths; kernels know nothing about periodicity.
* Voxel ``(i, j, k)`` of a grid has its centre at ``origin + (idx + 0.5) * h``.
* The inside test is the closed ball, evaluated always in the same floating-point order,
  ``(dx*dx + dy*dy) + dz*dz <= r*r``; the test-suite's brute force uses the same order, so
  the two agree bit for bit.
* Along z (the contiguous axis of a C-ordered (x, y, z) array) the solid voxels of one
  sphere on one (i, j) line are a contiguous run: its ends come from a square root and are
  then corrected by evaluating the exact inside test at the ends, so a run is filled with
  one contiguous store instead of a per-voxel test.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=True)
def _inside(z_centre, cz, rest, r2):
    dz = z_centre - cz
    return rest + dz * dz <= r2


@njit(cache=True)
def _run_ends(cz, rest, r2, oz, h, inv_h):
    """First and last voxel index k on a z-line whose centre lies in the ball (k1 < k0: none).

    ``rest = dx*dx + dy*dy`` of the line, ``r2 = r*r``; voxel centres at ``oz + (k + 0.5) * h``.
    The square root gives the ends up to rounding; the exact test then settles them.
    """
    half = math.sqrt(r2 - rest)
    k0 = int(math.ceil((cz - half - oz) * inv_h - 0.5))
    k1 = int(math.floor((cz + half - oz) * inv_h - 0.5))
    while _inside(oz + (k0 - 1 + 0.5) * h, cz, rest, r2):
        k0 -= 1
    while k0 <= k1 and not _inside(oz + (k0 + 0.5) * h, cz, rest, r2):
        k0 += 1
    while _inside(oz + (k1 + 1 + 0.5) * h, cz, rest, r2):
        k1 += 1
    while k1 >= k0 and not _inside(oz + (k1 + 0.5) * h, cz, rest, r2):
        k1 -= 1
    return k0, k1


@njit(cache=True)
def index_ranges(cx, cy, cz, r, origin, spacing, shape):
    """Index range ``[lo, hi]`` per axis of the grid points each sphere image may touch.

    Points of axis ``a`` lie at ``origin[a] + (idx + 0.5) * spacing[a]``. The range is widened
    by one point on each side (the exact test decides inside it) and clipped to the grid; an
    image that misses the grid gets ``hi < lo`` on some axis.

    Returns
    -------
    lo, hi : int64 arrays, shape (n, 3)
    """
    n = cx.shape[0]
    lo = np.empty((n, 3), np.int64)
    hi = np.empty((n, 3), np.int64)
    for s in range(n):
        c = (cx[s], cy[s], cz[s])
        for a in range(3):
            first = int(math.floor((c[a] - r[s] - origin[a]) / spacing[a] - 0.5)) - 1
            last = int(math.ceil((c[a] + r[s] - origin[a]) / spacing[a] - 0.5)) + 1
            lo[s, a] = max(first, 0)
            hi[s, a] = min(last, shape[a] - 1)
    return lo, hi


@njit(cache=True)
def bin_into_cells(lo, hi, cell_size, ncells):
    """Compressed lists of the items overlapping each cell of a regular grid of cells.

    Parameters
    ----------
    lo, hi : int64 arrays, shape (n, 3)
        Inclusive index range of each item (``hi < lo`` on an axis: the item is skipped).
    cell_size : int64 array, shape (3,)
        Cell edge in index units.
    ncells : int64 array, shape (3,)
        Number of cells per axis; cell id = ``(ci * ncells[1] + cj) * ncells[2] + ck``.

    Returns
    -------
    start : int64 array, shape (ncells.prod() + 1,)
    items : int64 array
        Items of cell ``c`` are ``items[start[c]:start[c + 1]]``, in increasing item order.
    """
    total = ncells[0] * ncells[1] * ncells[2]
    count = np.zeros(total + 1, np.int64)
    for s in range(lo.shape[0]):
        if hi[s, 0] < lo[s, 0] or hi[s, 1] < lo[s, 1] or hi[s, 2] < lo[s, 2]:
            continue
        for ci in range(lo[s, 0] // cell_size[0], hi[s, 0] // cell_size[0] + 1):
            for cj in range(lo[s, 1] // cell_size[1], hi[s, 1] // cell_size[1] + 1):
                for ck in range(lo[s, 2] // cell_size[2], hi[s, 2] // cell_size[2] + 1):
                    count[(ci * ncells[1] + cj) * ncells[2] + ck + 1] += 1
    start = np.cumsum(count)
    fill = start[:-1].copy()
    items = np.empty(start[-1], np.int64)
    for s in range(lo.shape[0]):
        if hi[s, 0] < lo[s, 0] or hi[s, 1] < lo[s, 1] or hi[s, 2] < lo[s, 2]:
            continue
        for ci in range(lo[s, 0] // cell_size[0], hi[s, 0] // cell_size[0] + 1):
            for cj in range(lo[s, 1] // cell_size[1], hi[s, 1] // cell_size[1] + 1):
                for ck in range(lo[s, 2] // cell_size[2], hi[s, 2] // cell_size[2] + 1):
                    c = (ci * ncells[1] + cj) * ncells[2] + ck
                    items[fill[c]] = s
                    fill[c] += 1
    return start, items


@njit(cache=True, parallel=True, nogil=True)
def rasterize_box(out, box_lo, block_ids, block_size, nblocks, shape, start, items,
                  cx, cy, cz, r, label, origin, h):
    """Draw the spheres into ``out``, the voxel index box starting at ``box_lo``.

    ``out`` (shape = the box's extent) must hold zeros (pore) on entry; solid voxels get
    their label. Blocks (cubes of ``block_size`` voxels, ``nblocks`` per axis) are processed
    in parallel, each clipped to the box and touching only its own sphere list
    ``items[start[b]:start[b + 1]]``, applied in list order, so a later image overwrites an
    earlier one (the caller orders images so that the lowest label is applied last).
    Zeroing and counting are left to numpy (``fill``, ``count_nonzero``), which do them at
    memory speed; measured, an in-kernel zeroing and count cost a third of the kernel time.
    Runs are stored through a flat view of ``out`` (one offset per line): 14-16 % faster
    than indexing the 3-D block view per run. ``out`` must be C-contiguous.
    """
    inv_h = 1.0 / h
    box_hi = (box_lo[0] + out.shape[0], box_lo[1] + out.shape[1], box_lo[2] + out.shape[2])
    ny = out.shape[1]
    nz = out.shape[2]
    flat = out.reshape(out.size)
    for t in prange(block_ids.shape[0]):
        b = block_ids[t]
        bk = b % nblocks[2]
        bj = (b // nblocks[2]) % nblocks[1]
        bi = b // (nblocks[2] * nblocks[1])
        i_lo = max(bi * block_size, box_lo[0])
        j_lo = max(bj * block_size, box_lo[1])
        k_lo = max(bk * block_size, box_lo[2])
        i_hi = min((bi + 1) * block_size, shape[0], box_hi[0])
        j_hi = min((bj + 1) * block_size, shape[1], box_hi[1])
        k_hi = min((bk + 1) * block_size, shape[2], box_hi[2])
        if i_hi <= i_lo or j_hi <= j_lo or k_hi <= k_lo:
            continue
        for p in range(start[b], start[b + 1]):
            s = items[p]
            r2 = r[s] * r[s]
            value = label[s]
            first_i = max(i_lo, int(math.floor((cx[s] - r[s] - origin[0]) * inv_h - 0.5)) - 1)
            last_i = min(i_hi - 1, int(math.ceil((cx[s] + r[s] - origin[0]) * inv_h - 0.5)) + 1)
            for i in range(first_i, last_i + 1):
                dx = origin[0] + (i + 0.5) * h - cx[s]
                dx2 = dx * dx
                if dx2 > r2:
                    continue
                # Lines of this x-plane that can meet the ball: |dy| <= sqrt(r² - dx²).
                half_y = math.sqrt(r2 - dx2)
                first_j = max(j_lo, int(math.floor((cy[s] - half_y - origin[1]) * inv_h - 0.5)) - 1)
                last_j = min(j_hi - 1, int(math.ceil((cy[s] + half_y - origin[1]) * inv_h - 0.5)) + 1)
                plane = (i - box_lo[0]) * ny - box_lo[1]
                for j in range(first_j, last_j + 1):
                    dy = origin[1] + (j + 0.5) * h - cy[s]
                    rest = dx2 + dy * dy
                    if rest > r2:
                        continue
                    k0, k1 = _run_ends(cz[s], rest, r2, origin[2], h, inv_h)
                    k0 = max(k0, k_lo)
                    k1 = min(k1, k_hi - 1)
                    if k1 >= k0:
                        line = (plane + j) * nz - box_lo[2]
                        flat[line + k0:line + k1 + 1] = value


@njit(cache=True)
def _sort_intervals(a, b, m):
    """Sort the first ``m`` intervals ``(a, b)`` by start, in place (insertion sort)."""
    for p in range(1, m):
        ka = a[p]
        kb = b[p]
        q = p - 1
        while q >= 0 and a[q] > ka:
            a[q + 1] = a[q]
            b[q + 1] = b[q]
            q -= 1
        a[q + 1] = ka
        b[q + 1] = kb


@njit(cache=True)
def _tile_chords(tile_start, tile_stop, items, cx, cy, cz, r, p0, p1, q0, q1, line_x0,
                 line_y0, gx, gy, z_lo, z_hi, slot, a, b, fill):
    """Visit every chord of the tile's spheres on the tile's lines ``[p0, p1) × [q0, q1)``.

    With ``fill`` false, counts the chords of each line into ``slot[line + 1]``; with
    ``fill`` true, stores chord ``(lo, hi)`` of line ``line`` at ``a[slot[line]]``,
    ``b[slot[line]]`` and advances ``slot[line]``. Per sphere only the lines inside its
    silhouette are visited.
    """
    nq = q1 - q0
    for e in range(tile_start, tile_stop):
        s = items[e]
        r2 = r[s] * r[s]
        first_p = max(p0, int(math.floor((cx[s] - r[s] - line_x0) / gx - 0.5)) - 1)
        last_p = min(p1 - 1, int(math.ceil((cx[s] + r[s] - line_x0) / gx - 0.5)) + 1)
        for p in range(first_p, last_p + 1):
            dx = line_x0 + (p + 0.5) * gx - cx[s]
            room = r2 - dx * dx
            if room <= 0.0:
                continue
            half_y = math.sqrt(room)
            first_q = max(q0, int(math.floor((cy[s] - half_y - line_y0) / gy - 0.5)) - 1)
            last_q = min(q1 - 1, int(math.ceil((cy[s] + half_y - line_y0) / gy - 0.5)) + 1)
            for q in range(first_q, last_q + 1):
                dy = line_y0 + (q + 0.5) * gy - cy[s]
                rest = r2 - (dx * dx + dy * dy)
                if rest <= 0.0:
                    continue
                half = math.sqrt(rest)
                lo = max(cz[s] - half, z_lo)
                hi = min(cz[s] + half, z_hi)
                if hi <= lo:
                    continue
                line = (p - p0) * nq + (q - q0)
                if fill:
                    a[slot[line]] = lo
                    b[slot[line]] = hi
                    slot[line] += 1
                else:
                    slot[line + 1] += 1


@njit(cache=True)
def _union_length(a, b, first, stop):
    """Length of the union of the intervals ``(a, b)[first:stop]`` (sorted here in place)."""
    _sort_intervals(a[first:stop], b[first:stop], stop - first)
    total = 0.0
    run_lo = a[first]
    run_hi = b[first]
    for e in range(first + 1, stop):
        if a[e] > run_hi:
            total += run_hi - run_lo
            run_lo = a[e]
            run_hi = b[e]
        elif b[e] > run_hi:
            run_hi = b[e]
    return total + run_hi - run_lo


@njit(cache=True, parallel=True, nogil=True)
def chord_union_lengths(tile_ids, lines_per_tile, ntiles, nlines, start, items,
                        cx, cy, cz, r, line_x0, line_y0, spacing_x, spacing_y, z_lo, z_hi):
    """Total union length of the sphere chords on z-lines of an (x, y) grid, per tile.

    Line ``(p, q)`` runs along z at ``x = line_x0 + (p + 0.5) * spacing_x``,
    ``y = line_y0 + (q + 0.5) * spacing_y``; each sphere image it crosses contributes the
    chord ``cz ± sqrt(r² - ρ²)`` clipped to ``[z_lo, z_hi]``; overlapping chords are merged,
    so every point is counted once. Exact per line (up to rounding). The chords of a tile are
    gathered per line in two passes (count, then fill), so the work is proportional to the
    number of chords, not to lines times spheres.

    Returns
    -------
    length : float64 array, shape (len(tile_ids),)
        Sum over the tile's lines of the union length.
    """
    length = np.zeros(tile_ids.shape[0])
    for t in prange(tile_ids.shape[0]):
        c = tile_ids[t]
        if start[c + 1] == start[c]:
            continue
        p0 = (c // ntiles[1]) * lines_per_tile
        q0 = (c % ntiles[1]) * lines_per_tile
        p1 = min(p0 + lines_per_tile, nlines[0])
        q1 = min(q0 + lines_per_tile, nlines[1])
        lines = (p1 - p0) * (q1 - q0)
        slot = np.zeros(lines + 1, np.int64)
        none = np.empty(0)
        _tile_chords(start[c], start[c + 1], items, cx, cy, cz, r, p0, p1, q0, q1, line_x0,
                     line_y0, spacing_x, spacing_y, z_lo, z_hi, slot, none, none, False)
        for line in range(lines):
            slot[line + 1] += slot[line]
        bounds = slot.copy()
        a = np.empty(slot[lines])
        b = np.empty(slot[lines])
        _tile_chords(start[c], start[c + 1], items, cx, cy, cz, r, p0, p1, q0, q1, line_x0,
                     line_y0, spacing_x, spacing_y, z_lo, z_hi, slot, a, b, True)
        total = 0.0
        for line in range(lines):
            if bounds[line + 1] > bounds[line]:
                total += _union_length(a, b, bounds[line], bounds[line + 1])
        length[t] = total
    return length
