"""Private numba kernels of the distance transform and the local thickness.

Plain arrays and scalars in, arrays out; each has a slow, obvious twin in
``tests/analysis/naive.py`` (or, for the distance transform, the ``edt`` package) that the
tests compare it with.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, parallel=True)
def squared_distance_to_solid(pore, n_chunks):
    """Exact squared Euclidean distance (voxels², int32) from each voxel centre to the
    nearest solid voxel centre; 0 in solid, the outside of the image is not solid.

    Separable: the distance to the nearest solid voxel of each z-row, then the lower
    envelopes ``d(a) = min_b g(b) + (a - b)²`` along y (in each x-plane) and along x (in
    each y-plane), vectorised over z. The envelope of a row stops at the offset whose
    square reaches the row's largest current value, past which no voxel can improve.

    Parameters
    ----------
    pore : ndarray of bool, shape (nx, ny, nz)
        True in pore space; at least one voxel False.
    n_chunks : int
        Work chunks (x-slabs, then y-slabs).

    Returns
    -------
    ndarray of int32, shape (nx, ny, nz)
    """
    nx, ny, nz = pore.shape
    far = np.int32(nx * nx + ny * ny + nz * nz + 1)   # above every true squared distance
    out = np.empty((nx, ny, nz), dtype=np.int32)
    for chunk in prange(n_chunks):
        for i in range(chunk * nx // n_chunks, (chunk + 1) * nx // n_chunks):
            for j in range(ny):
                _row_distances(pore[i, j], out[i, j], far)
    for chunk in prange(n_chunks):
        plane = np.empty((ny, nz), dtype=np.int32)
        best = np.empty(nz, dtype=np.int32)
        for i in range(chunk * nx // n_chunks, (chunk + 1) * nx // n_chunks):
            plane[:, :] = out[i]
            _lower_envelope(plane, out[i], best)
    for chunk in prange(n_chunks):
        plane = np.empty((nx, nz), dtype=np.int32)
        best = np.empty(nz, dtype=np.int32)
        for j in range(chunk * ny // n_chunks, (chunk + 1) * ny // n_chunks):
            plane[:, :] = out[:, j, :]
            _lower_envelope(plane, out[:, j, :], best)
    return out


@njit(cache=True)
def _row_distances(pore_row, out_row, far):
    """Squared distance along one row to its nearest solid voxel (``far`` if none)."""
    n = pore_row.shape[0]
    last = -1
    for k in range(n):
        if not pore_row[k]:
            last = k
        out_row[k] = k - last if last >= 0 else -1
    last = -1
    for k in range(n - 1, -1, -1):
        if not pore_row[k]:
            last = k
        d = out_row[k]
        if last >= 0 and (d < 0 or last - k < d):
            d = last - k
        out_row[k] = d * d if d >= 0 else far


@njit(cache=True)
def _lower_envelope(src, dst, best):
    """``dst[a, :] = min_b src[b, :] + (a - b)²`` for every a (rows of a plane)."""
    n, m = src.shape
    for a in range(n):
        top = 0
        for k in range(m):
            best[k] = src[a, k]
            top = max(top, best[k])
        step = 1
        while step * step < top and (a - step >= 0 or a + step < n):
            add = step * step
            top = 0
            if a - step >= 0 and a + step < n:
                below = src[a - step]
                above = src[a + step]
                for k in range(m):
                    v = min(best[k], min(below[k], above[k]) + add)
                    best[k] = v
                    top = max(top, v)
            else:
                other = src[a - step] if a - step >= 0 else src[a + step]
                for k in range(m):
                    v = min(best[k], other[k] + add)
                    best[k] = v
                    top = max(top, v)
            step += 1
        for k in range(m):
            dst[a, k] = best[k]


@njit(cache=True, parallel=True)
def root_float32(dist_sq, n_chunks):
    """float32 square root of an int32 field (the distances from their squares)."""
    nx, ny, nz = dist_sq.shape
    out = np.empty((nx, ny, nz), dtype=np.float32)
    for chunk in prange(n_chunks):
        for i in range(chunk * nx // n_chunks, (chunk + 1) * nx // n_chunks):
            for j in range(ny):
                for k in range(nz):
                    out[i, j, k] = np.sqrt(np.float32(dist_sq[i, j, k]))
    return out


@njit(cache=True)
def _ball_radius_sq(distance, integer_radii):
    """int32 squared ball radius from a float32 distance (rounded down first if asked)."""
    r = np.float64(distance)
    if integer_radii:
        r = np.floor(r + 1e-6)
    return np.int32(np.rint(r * r))


@njit(cache=True, parallel=True)
def squared_radii(distance, integer_radii, n_chunks):
    """int32 squared ball radii from float32 distances (rounded down first if asked)."""
    nx, ny, nz = distance.shape
    out = np.empty((nx, ny, nz), dtype=np.int32)
    for chunk in prange(n_chunks):
        for i in range(chunk * nx // n_chunks, (chunk + 1) * nx // n_chunks):
            for j in range(ny):
                for k in range(nz):
                    out[i, j, k] = _ball_radius_sq(distance[i, j, k], integer_radii)
    return out


@njit(cache=True, parallel=True)
def squared_radii_in_place(dist_sq, integer_radii, n_chunks):
    """:func:`squared_radii` of the float32 distances ``sqrt(dist_sq)``, written over
    ``dist_sq`` (the same values as from the float32 distance field)."""
    nx, ny, nz = dist_sq.shape
    for chunk in prange(n_chunks):
        for i in range(chunk * nx // n_chunks, (chunk + 1) * nx // n_chunks):
            for j in range(ny):
                for k in range(nz):
                    dist_sq[i, j, k] = _ball_radius_sq(np.sqrt(np.float32(dist_sq[i, j, k])),
                                                       integer_radii)
    return dist_sq


@njit(cache=True)
def _wrap_index(i, n, periodic):
    """``i`` folded into [0, n) along a periodic axis; -1 if outside a non-periodic one."""
    if 0 <= i < n:
        return i
    if periodic:
        return i % n
    return -1


@njit(cache=True)
def _containment_thresholds(top):
    """``need[s, r2]``: the smallest squared radius of a neighbour at squared distance s
    (1, 2, 3) whose discrete ball contains the discrete ball of squared radius r2
    (``top + 1`` if none up to ``top``).

    The ball of squared radius r2 holds the offsets o with |o|² <= r2 - 1; it lies in the
    ball of a neighbour at offset d with squared radius r2' exactly when
    max_o |o - d|² <= r2' - 1. By the ball's symmetry the maximum over the offsets with
    |o|² = n and absolute coordinates a <= b <= c is n + 2c + 1 for a face neighbour,
    n + 2(b + c) + 2 for an edge one and n + 2(a + b + c) + 3 for a corner one; the
    threshold is the largest of these over n <= r2 - 1, plus one (always above r2).
    """
    farthest = np.full((4, top + 1), -1, dtype=np.int64)
    c = 0
    while c * c <= top:
        b = 0
        while b <= c and b * b + c * c <= top:
            a = 0
            while a <= b and a * a + b * b + c * c <= top:
                n = a * a + b * b + c * c
                farthest[1, n] = max(farthest[1, n], n + 2 * c + 1)
                farthest[2, n] = max(farthest[2, n], n + 2 * (b + c) + 2)
                farthest[3, n] = max(farthest[3, n], n + 2 * (a + b + c) + 3)
                a += 1
            b += 1
        c += 1
    need = np.full((4, top + 1), top + 1, dtype=np.int32)
    for s in range(1, 4):
        reach = -1
        for own in range(1, top + 1):
            reach = max(reach, farthest[s, own - 1])
            need[s, own] = min(top + 1, max(own + 1, reach + 1))
    return need


@njit(cache=True)
def _mark_ridge_row(dist_sq, i, j, periodic, need, cross, diagonal, keep_row):
    """Mark the voxels of row (i, j) whose ball lies in none of its 26 neighbours' balls
    (:func:`_containment_thresholds`); return how many.

    The largest squared radius among the neighbours at squared distance 1, 2 and 3 comes
    from two row maxima: ``cross`` over the four rows beside (i, j) in the plane and
    ``diagonal`` over the four rows on its diagonals, read at k and k ± 1.
    """
    nx, ny, nz = dist_sq.shape
    cross[:] = 0
    diagonal[:] = 0
    for di in range(-1, 2):
        ii = _wrap_index(i + di, nx, periodic[0])
        for dj in range(-1, 2):
            jj = _wrap_index(j + dj, ny, periodic[1])
            if ii < 0 or jj < 0 or (di == 0 and dj == 0):
                continue
            row = dist_sq[ii, jj]
            if di == 0 or dj == 0:
                for k in range(nz):
                    cross[k] = max(cross[k], row[k])
            else:
                for k in range(nz):
                    diagonal[k] = max(diagonal[k], row[k])
    own_row = dist_sq[i, j]
    found = 0
    for k in range(nz):
        own = own_row[k]
        if own == 0:
            continue
        face, edge, corner = cross[k], diagonal[k], 0
        for kk in (_wrap_index(k - 1, nz, periodic[2]), _wrap_index(k + 1, nz, periodic[2])):
            if kk >= 0:
                face = max(face, own_row[kk])
                edge = max(edge, cross[kk])
                corner = max(corner, diagonal[kk])
        if face < need[1, own] and edge < need[2, own] and corner < need[3, own]:
            keep_row[k] = True
            found += 1
    return found


@njit(cache=True, parallel=True)
def distance_ridge(dist_sq, periodic, n_chunks):
    """Centres whose inscribed ball is not inside a neighbour's: the balls worth painting.

    Parameters
    ----------
    dist_sq : ndarray of int32, shape (nx, ny, nz)
        Squared radius of each voxel's ball (squared distance to the nearest solid voxel,
        possibly rounded down to whole voxels first); 0 in solid.
    periodic : ndarray of bool, shape (3,)
        Neighbours wrap around along periodic axes.
    n_chunks : int
        Work chunks along x.

    Returns
    -------
    centres : ndarray of int32, shape (m, 3)
        The kept centres, in C order (sorted by x).
    radius_sq : ndarray of int32, shape (m,)
        Their squared radii.
    """
    nx, ny, nz = dist_sq.shape
    top = 0
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                top = max(top, dist_sq[i, j, k])
    need = _containment_thresholds(top)
    keep = np.zeros((nx, ny, nz), dtype=np.bool_)
    counts = np.zeros(n_chunks + 1, dtype=np.int64)
    for chunk in prange(n_chunks):              # pass 1: test and count per chunk
        cross = np.empty(nz, dtype=np.int32)
        diagonal = np.empty(nz, dtype=np.int32)
        found = 0
        for i in range(chunk * nx // n_chunks, (chunk + 1) * nx // n_chunks):
            for j in range(ny):
                found += _mark_ridge_row(dist_sq, i, j, periodic, need, cross, diagonal,
                                         keep[i, j])
        counts[chunk + 1] = found
    offsets = np.cumsum(counts)
    centres = np.empty((offsets[-1], 3), dtype=np.int32)
    radius_sq = np.empty(offsets[-1], dtype=np.int32)
    for chunk in prange(n_chunks):              # pass 2: gather, in C order
        at = offsets[chunk]
        for i in range(chunk * nx // n_chunks, (chunk + 1) * nx // n_chunks):
            for j in range(ny):
                for k in range(nz):
                    if keep[i, j, k]:
                        centres[at, 0] = i
                        centres[at, 1] = j
                        centres[at, 2] = k
                        radius_sq[at] = dist_sq[i, j, k]
                        at += 1
    return centres, radius_sq


@njit(cache=True)
def _isqrt_table(top):
    """``table[n]``: the largest integer r with r² <= n, for 0 <= n <= top."""
    table = np.empty(top + 1, dtype=np.int64)
    r = 0
    for n in range(top + 1):
        while (r + 1) * (r + 1) <= n:
            r += 1
        table[n] = r
    return table


@njit(cache=True)
def _ball_rows(present, isqrt, ny, nz):
    """The rows along z of each digital ball, as offsets in a C-order (., ny, nz) array.

    For every squared radius r2 with ``present[r2]``, its rows (di, dj) with
    di² + dj² <= r2 - 1, ordered by di then dj: ``shift`` (di ny nz + dj nz) and ``half``
    (the row holds the voxels dk with |dk| <= half). ``by_di[at[r2] + di + reach]`` is
    the first row of each di (reach = isqrt(r2 - 1)), one more entry closing the last.
    """
    top = present.shape[0] - 1
    n_rows, n_di = 0, 0
    for r2 in range(1, top + 1):
        if present[r2]:
            reach = isqrt[r2 - 1]
            n_di += 2 * reach + 2
            for di in range(-reach, reach + 1):
                n_rows += 2 * isqrt[r2 - 1 - di * di] + 1
    shift = np.empty(n_rows, dtype=np.int64)
    half = np.empty(n_rows, dtype=np.int64)
    by_di = np.empty(n_di, dtype=np.int64)
    at = np.zeros(top + 1, dtype=np.int64)
    row, slot = 0, 0
    for r2 in range(1, top + 1):
        if not present[r2]:
            continue
        reach = isqrt[r2 - 1]
        at[r2] = slot
        for di in range(-reach, reach + 1):
            by_di[slot] = row
            slot += 1
            rem = r2 - 1 - di * di
            for dj in range(-isqrt[rem], isqrt[rem] + 1):
                shift[row] = (di * ny + dj) * nz
                half[row] = isqrt[rem - dj * dj]
                row += 1
        by_di[slot] = row
        slot += 1
    return shift, half, by_di, at


@njit(cache=True, inline="always")
def _capsule_end(centres, radius_sq, b, stop):
    """The end of the run of centres from ``b`` (before ``stop``) that follow each other
    along z with the same radius, painted together as one capsule."""
    e = b + 1
    while (e < stop and centres[e, 2] == centres[e - 1, 2] + 1
           and radius_sq[e] == radius_sq[b] and centres[e, 1] == centres[b, 1]
           and centres[e, 0] == centres[b, 0]):
        e += 1
    return e


@njit(cache=True)
def _paint_capsule(flat, shape, x0, x1, cx, cy, cz, cz1, r2, value, isqrt, rows, periodic):
    """Paint the balls centred at (cx, cy, cz..cz1), all of squared radius r2, on the
    voxels whose (folded) x lies in [x0, x1), keeping the maximum (``flat`` is the C-order
    output). Each row along z is one run: the union of the balls' runs in that row.
    ``rows`` is :func:`_ball_rows`."""
    nx, ny, nz = shape
    reach = isqrt[r2 - 1]
    if ((not periodic[0] or (cx - reach >= 0 and cx + reach < nx)) and cy - reach >= 0
            and cy + reach < ny and cz - reach >= 0 and cz1 + reach < nz):
        # fast path: no folding, no clipping but along x by the slab
        shift, half, by_di, at = rows
        centre = (cx * ny + cy) * nz + cz
        length = cz1 - cz
        first = at[r2] + reach
        for di in range(max(-reach, x0 - cx), min(reach, x1 - 1 - cx) + 1):
            for row in range(by_di[first + di], by_di[first + di + 1]):
                start = centre + shift[row] - half[row]
                for pos in range(start, start + 2 * half[row] + length + 1):
                    flat[pos] = max(flat[pos], value)
        return
    for i in range(cx - reach, cx + reach + 1):
        ii = _wrap_index(i, nx, periodic[0])
        if ii < x0 or ii >= x1:
            continue
        rem_i = r2 - 1 - (i - cx) * (i - cx)
        reach_j = isqrt[rem_i]
        for dj in range(-reach_j, reach_j + 1):
            jj = _wrap_index(cy + dj, ny, periodic[1])
            if jj < 0:
                continue
            run = isqrt[rem_i - dj * dj]
            start = (ii * ny + jj) * nz
            for k in range(cz - run, cz1 + run + 1):
                kk = _wrap_index(k, nz, periodic[2])
                if kk >= 0:
                    flat[start + kk] = max(flat[start + kk], value)


@njit(cache=True, parallel=True)
def paint_balls(shape, centres, radius_sq, scale, periodic, n_slabs):
    """Local thickness: at each voxel, the largest radius of a ball containing it.

    Voxel x is in the ball of centre c when |x - c|² < radius_sq[c] (distances taken
    around the box along periodic axes). Work is split into slabs along x; each slab
    paints only its own voxels (no write races) and visits only the balls whose x-range
    reaches it (centres sorted by x, found by bisection; wrapped ranges on a periodic x).
    Runs of centres that follow each other along z with the same radius are painted
    together: in each row their runs join into one. The rows of each ball size are
    tabulated once (offsets and run half-lengths).

    Parameters
    ----------
    shape : tuple of 3 int
        Output shape.
    centres : ndarray of int32, shape (m, 3)
        Ball centres in C order (as ``np.nonzero`` gives them).
    radius_sq : ndarray of int32, shape (m,)
        Squared radii (integers: squared Euclidean distances on the lattice), >= 1.
    scale : float
        Voxel size: painted values are sqrt(radius_sq) * scale.
    periodic : ndarray of bool, shape (3,)
        Balls wrap around along periodic axes and are clipped along the others.
    n_slabs : int
        Work chunks along x.

    Returns
    -------
    ndarray of float32, shape ``shape``
        Largest radius of a ball containing the voxel (0 if none).
    """
    nx = shape[0]
    out = np.zeros(shape, dtype=np.float32)
    flat = out.reshape(-1)
    m = centres.shape[0]
    centre_x = np.empty(m, dtype=np.int64)
    top = 1
    for b in range(m):
        centre_x[b] = centres[b, 0]
        top = max(top, np.int64(radius_sq[b]))
    isqrt = _isqrt_table(top)
    value_of = np.empty(top + 1, dtype=np.float32)
    present = np.zeros(top + 1, dtype=np.bool_)
    for r2 in range(top + 1):
        value_of[r2] = np.float32(np.sqrt(r2) * scale)
    for b in range(m):
        present[radius_sq[b]] = True
    rows = _ball_rows(present, isqrt, shape[1], shape[2])
    max_reach = isqrt[top - 1]
    for slab in prange(n_slabs):
        x0 = slab * nx // n_slabs
        x1 = (slab + 1) * nx // n_slabs
        # centre x-ranges that can reach [x0, x1): the direct one and, periodic, its images
        n_shift = 1 if periodic[0] else 0
        for shift in range(-n_shift, n_shift + 1):
            lo = x0 - max_reach - shift * nx
            hi = x1 + max_reach - shift * nx
            if hi <= 0 or lo >= nx:
                continue
            start = np.searchsorted(centre_x, lo)
            stop = np.searchsorted(centre_x, hi)
            b = start
            while b < stop:
                e = _capsule_end(centres, radius_sq, b, stop)
                r2 = np.int64(radius_sq[b])
                _paint_capsule(flat, shape, x0, x1, np.int64(centres[b, 0]) + shift * nx,
                               np.int64(centres[b, 1]), np.int64(centres[b, 2]),
                               np.int64(centres[e - 1, 2]), r2, value_of[r2], isqrt, rows,
                               periodic)
                b = e
    return out


@njit(cache=True, inline="always")
def _first_unpainted(nxt, row, k):
    """The first voxel at or after ``k`` of the row starting at ``row`` in the pointer
    array ``nxt`` that is not painted yet (the row length if none), compressing the path
    it followed."""
    root = k
    while nxt[row + root] != root:
        root = nxt[row + root]
    while k != root:
        up = nxt[row + k]
        nxt[row + k] = root
        k = up
    return root


@njit(cache=True, inline="always")
def _paint_unpainted(flat, nxt, out_row, row, a, b, value):
    """Paint ``value`` on the voxels a..b (inclusive) of one row not painted yet."""
    k = _first_unpainted(nxt, row, a)
    while k <= b:
        flat[out_row + k] = value
        nxt[row + k] = k + 1
        k = _first_unpainted(nxt, row, k + 1)


@njit(cache=True, parallel=True)
def paint_balls_descending(shape, centres, radius_sq, scale, periodic, n_slabs):
    """:func:`paint_balls` by another route, for large balls: the balls in decreasing
    radius, each voxel painted once by the first (largest) ball that reaches it.

    Each row along z keeps a pointer per voxel to the next voxel that may be unpainted
    (a union-find with path compression), so a ball costs about one lookup per row it
    crosses, r² rather than the r³ voxels the maximum painting writes. Work is split in
    slabs along x (each with its own pointers: 4 bytes per voxel). ``centres`` must be
    sorted by decreasing radius, then in C order; runs of
    centres along z with the same radius are painted together as in :func:`paint_balls`.
    Same parameters and output as :func:`paint_balls`.
    """
    nx, ny, nz = shape
    out = np.zeros(shape, dtype=np.float32)
    flat = out.reshape(-1)
    m = centres.shape[0]
    top = 1
    for b in range(m):
        top = max(top, np.int64(radius_sq[b]))
    isqrt = _isqrt_table(top)
    for slab in prange(n_slabs):
        x0 = slab * nx // n_slabs
        x1 = (slab + 1) * nx // n_slabs
        nxt = np.empty((x1 - x0) * ny * (nz + 1), dtype=np.int32)
        for row in range((x1 - x0) * ny):
            for k in range(nz + 1):
                nxt[row * (nz + 1) + k] = k
        n_shift = 1 if periodic[0] else 0
        b = 0
        while b < m:
            e = _capsule_end(centres, radius_sq, b, m)
            r2 = np.int64(radius_sq[b])
            reach = isqrt[r2 - 1]
            value = np.float32(np.sqrt(r2) * scale)
            cy, cz, cz1 = np.int64(centres[b, 1]), np.int64(centres[b, 2]), np.int64(
                centres[e - 1, 2])
            for shift in range(-n_shift, n_shift + 1):
                cx = np.int64(centres[b, 0]) + shift * nx
                for i in range(max(cx - reach, x0), min(cx + reach, x1 - 1) + 1):
                    rem_i = r2 - 1 - (i - cx) * (i - cx)
                    reach_j = isqrt[rem_i]
                    for dj in range(-reach_j, reach_j + 1):
                        jj = _wrap_index(cy + dj, ny, periodic[1])
                        if jj < 0:
                            continue
                        run = isqrt[rem_i - dj * dj]
                        row = ((i - x0) * ny + jj) * (nz + 1)
                        out_row = (i * ny + jj) * nz
                        lo, hi = cz - run, cz1 + run
                        if not periodic[2] or hi - lo + 1 >= nz:
                            _paint_unpainted(flat, nxt, out_row, row, max(lo, 0),
                                             min(hi, nz - 1), value)
                        elif lo < 0:
                            _paint_unpainted(flat, nxt, out_row, row, lo + nz, nz - 1, value)
                            _paint_unpainted(flat, nxt, out_row, row, 0, hi, value)
                        elif hi >= nz:
                            _paint_unpainted(flat, nxt, out_row, row, lo, nz - 1, value)
                            _paint_unpainted(flat, nxt, out_row, row, 0, hi - nz, value)
                        else:
                            _paint_unpainted(flat, nxt, out_row, row, lo, hi, value)
            b = e
    return out
