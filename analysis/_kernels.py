"""Private numba kernels of the analysis stage: plain arrays and scalars in, arrays out.

Every kernel here has a slow, obvious twin in ``tests/analysis/naive.py`` that the tests
compare it with. Python (the public functions) validates inputs and orchestrates.
"""
from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange


def _n_chunks(n_items: int) -> int:
    """Number of independent work chunks for ``n_items``: a few per numba thread."""
    return max(1, min(n_items, 4 * numba.get_num_threads()))


@njit(cache=True, parallel=True)
def configuration_histogram(pore, periodic, n_chunks):
    """Count the 256 configurations of 2x2x2 cells of a binary image.

    Parameters
    ----------
    pore : ndarray of uint8, shape (nx, ny, nz)
        1 where the phase is present.
    periodic : ndarray of bool, shape (3,)
        Along a periodic axis cells wrap around (n cells); otherwise only the n - 1
        cells fully inside the image are counted.
    n_chunks : int
        Work chunks (each with its own histogram row; summed at the end).

    Returns
    -------
    ndarray of int64, shape (256,)
        Count of cells whose corner (dx, dy, dz) has bit ``dx + 2 dy + 4 dz`` set when
        that voxel is 1.
    """
    nx, ny, nz = pore.shape
    cx = nx if periodic[0] else nx - 1
    cy = ny if periodic[1] else ny - 1
    cz = nz if periodic[2] else nz - 1
    partial = np.zeros((n_chunks, 256), dtype=np.int64)
    for chunk in prange(n_chunks):
        for i in range(chunk * cx // n_chunks, (chunk + 1) * cx // n_chunks):
            i1 = (i + 1) % nx
            for j in range(cy):
                j1 = (j + 1) % ny
                for k in range(cz):
                    k1 = (k + 1) % nz
                    code = (pore[i, j, k] | (pore[i1, j, k] << 1) | (pore[i, j1, k] << 2)
                            | (pore[i1, j1, k] << 3) | (pore[i, j, k1] << 4)
                            | (pore[i1, j, k1] << 5) | (pore[i, j1, k1] << 6)
                            | (pore[i1, j1, k1] << 7))
                    partial[chunk, code] += 1
    out = np.zeros(256, dtype=np.int64)
    for chunk in range(n_chunks):
        out += partial[chunk]
    return out


@njit(cache=True, parallel=True)
def pair_label_counts(labels, n_labels, directions, periodic, n_chunks):
    """Count label pairs (labels[p], labels[p + d]) for each lattice direction d.

    Parameters
    ----------
    labels : ndarray of uint8, shape (nx, ny, nz)
        Values below ``n_labels``.
    n_labels : int
        Number of distinct label values (max label + 1).
    directions : ndarray of int64, shape (m, 3)
        Lattice vectors with components in {-1, 0, 1}.
    periodic : ndarray of bool, shape (3,)
        Pairs wrap around along periodic axes; otherwise pairs leaving the image are skipped.
    n_chunks : int
        Work chunks along x.

    Returns
    -------
    ndarray of int64, shape (m, n_labels, n_labels)
        ``out[d, a, b]``: number of points p with labels[p] == a and labels[p + d] == b.
    """
    nx, ny, nz = labels.shape
    m = directions.shape[0]
    partial = np.zeros((n_chunks, m, n_labels, n_labels), dtype=np.int64)
    for chunk in prange(n_chunks):
        for i in range(chunk * nx // n_chunks, (chunk + 1) * nx // n_chunks):
            for d in range(m):
                i2 = i + directions[d, 0]
                if i2 < 0 or i2 >= nx:
                    if not periodic[0]:
                        continue
                    i2 %= nx
                for j in range(ny):
                    j2 = j + directions[d, 1]
                    if j2 < 0 or j2 >= ny:
                        if not periodic[1]:
                            continue
                        j2 %= ny
                    for k in range(nz):
                        k2 = k + directions[d, 2]
                        if k2 < 0 or k2 >= nz:
                            if not periodic[2]:
                                continue
                            k2 %= nz
                        partial[chunk, d, labels[i, j, k], labels[i2, j2, k2]] += 1
    out = np.zeros((m, n_labels, n_labels), dtype=np.int64)
    for chunk in range(n_chunks):
        out += partial[chunk]
    return out


@njit(cache=True, parallel=True)
def chord_histograms(phase, periodic, q_block, n_chunks):
    """Run lengths of both phases along the middle axis of a (P, L, Q) binary array.

    Lines are ``phase[p, :, q]``. The sweep runs along L with a state per q in a block,
    so memory is read in order whatever the axis of the original image was.

    Parameters
    ----------
    phase : ndarray of uint8, shape (P, L, Q)
        1 = pore, 0 = solid.
    periodic : bool
        Whether a line wraps around (its first and last runs join when of one phase).
    q_block : int
        Lines swept together (state kept per line of the block).
    n_chunks : int
        Work chunks (each with its own histograms; summed at the end).

    Returns
    -------
    interior : ndarray of int64, shape (2, L + 1)
        ``interior[s, n]``: runs of phase s (0 solid, 1 pore) with n voxels that touch no
        non-periodic image edge.
    edge : ndarray of int64, shape (2, L + 1)
        Runs cut by an image edge (non-periodic only; includes lines of a single phase).
    full : ndarray of int64, shape (2,)
        Periodic lines entirely of one phase (they have no ends).
    """
    n_p, length, n_q = phase.shape
    n_qb = (n_q + q_block - 1) // q_block
    n_jobs = n_p * n_qb
    part_interior = np.zeros((n_chunks, 2, length + 1), dtype=np.int64)
    part_edge = np.zeros((n_chunks, 2, length + 1), dtype=np.int64)
    part_full = np.zeros((n_chunks, 2), dtype=np.int64)
    for chunk in prange(n_chunks):
        run = np.zeros(q_block, dtype=np.int64)
        first = np.zeros(q_block, dtype=np.int64)
        for job in range(chunk * n_jobs // n_chunks, (chunk + 1) * n_jobs // n_chunks):
            p = job // n_qb
            q0 = (job % n_qb) * q_block
            q1 = min(q0 + q_block, n_q)
            for q in range(q0, q1):
                run[q - q0] = 1
                first[q - q0] = 0
            for pos in range(1, length):
                for q in range(q0, q1):
                    s = phase[p, pos, q]
                    if s == phase[p, pos - 1, q]:
                        run[q - q0] += 1
                    else:
                        if first[q - q0] == 0:
                            first[q - q0] = run[q - q0]
                        else:
                            part_interior[chunk, phase[p, pos - 1, q], run[q - q0]] += 1
                        run[q - q0] = 1
            for q in range(q0, q1):
                s_last = phase[p, length - 1, q]
                s_first = phase[p, 0, q]
                n_first = first[q - q0]
                n_last = run[q - q0]
                if n_first == 0:
                    if periodic:
                        part_full[chunk, s_last] += 1
                    else:
                        part_edge[chunk, s_last, n_last] += 1
                elif periodic:
                    if s_first == s_last:
                        part_interior[chunk, s_last, n_first + n_last] += 1
                    else:
                        part_interior[chunk, s_first, n_first] += 1
                        part_interior[chunk, s_last, n_last] += 1
                else:
                    part_edge[chunk, s_first, n_first] += 1
                    part_edge[chunk, s_last, n_last] += 1
    interior = np.zeros((2, length + 1), dtype=np.int64)
    edge = np.zeros((2, length + 1), dtype=np.int64)
    full = np.zeros(2, dtype=np.int64)
    for chunk in range(n_chunks):
        interior += part_interior[chunk]
        edge += part_edge[chunk]
        full += part_full[chunk]
    return interior, edge, full


@njit(cache=True)
def _find(parent, offset, node):
    """Root of ``node`` and the cell offset of ``node`` relative to it (path compressed)."""
    root = node
    total = np.zeros(3, dtype=np.int64)
    while parent[root] != root:
        total += offset[root]
        root = parent[root]
    # compress: walk again, pointing each node straight at the root
    walk = node
    remaining = total.copy()
    while parent[walk] != walk:
        nxt = parent[walk]
        step = offset[walk].copy()
        parent[walk] = root
        offset[walk] = remaining
        remaining = remaining - step
        walk = nxt
    return root, total


@njit(cache=True)
def union_shifted(parent, offset, wraps, a, b, shift):
    """Join clusters ``a`` and ``b`` given that a voxel of ``a`` (in cell 0) touches a voxel
    of ``b`` in the periodic cell ``shift`` (box lengths); a loop with a non-zero net offset
    marks the cluster as wrapping along the axes of that offset."""
    ra, oa = _find(parent, offset, a)
    rb, ob = _find(parent, offset, b)
    if ra == rb:
        loop = shift + ob - oa
        for ax in range(3):
            if loop[ax] != 0:
                wraps[ra, ax] = True
    else:
        parent[rb] = ra
        offset[rb] = oa - shift - ob
        for ax in range(3):
            wraps[ra, ax] = wraps[ra, ax] or wraps[rb, ax]


@njit(cache=True)
def periodic_cluster_merge(labels, n_labels, periodic, neighbours):
    """Join labelled clusters across periodic faces and detect clusters that wrap around.

    ``labels`` come from a non-periodic labelling (0 = background, clusters 1..n).
    A union-find keeps, for each cluster, its offset (in box lengths) to its root; an
    adjacency across a face that closes a loop with a non-zero net offset means the
    cluster is connected to its own periodic image: it spans the box along each axis in
    which that offset is non-zero.

    Parameters
    ----------
    labels : ndarray of int32, shape (nx, ny, nz)
    n_labels : int
    periodic : ndarray of bool, shape (3,)
    neighbours : ndarray of int64, shape (m, 3)
        Neighbour offsets of the connectivity (6 or 26).

    Returns
    -------
    root : ndarray of int64, shape (n_labels + 1,)
        Root label of each label (0 stays 0).
    wraps : ndarray of bool, shape (n_labels + 1, 3)
        For each root, whether the merged cluster wraps along x, y, z.
    """
    nx, ny, nz = labels.shape
    dims = np.array([nx, ny, nz], dtype=np.int64)
    parent = np.arange(n_labels + 1)
    offset = np.zeros((n_labels + 1, 3), dtype=np.int64)
    wraps = np.zeros((n_labels + 1, 3), dtype=np.bool_)
    pos = np.zeros(3, dtype=np.int64)
    shift = np.zeros(3, dtype=np.int64)
    for i in range(nx):
        on_x = i == 0 or i == nx - 1
        for j in range(ny):
            on_xy = on_x or j == 0 or j == ny - 1
            for k in range(nz):
                if not (on_xy or k == 0 or k == nz - 1):
                    continue
                a = labels[i, j, k]
                if a == 0:
                    continue
                for n in range(neighbours.shape[0]):
                    pos[0] = i + neighbours[n, 0]
                    pos[1] = j + neighbours[n, 1]
                    pos[2] = k + neighbours[n, 2]
                    crosses = False
                    allowed = True
                    for ax in range(3):
                        shift[ax] = 0
                        if pos[ax] < 0:
                            shift[ax] = -1
                        elif pos[ax] >= dims[ax]:
                            shift[ax] = 1
                        if shift[ax] != 0:
                            crosses = True
                            if not periodic[ax]:
                                allowed = False
                            pos[ax] -= shift[ax] * dims[ax]
                    if not crosses or not allowed:
                        continue
                    b = labels[pos[0], pos[1], pos[2]]
                    if b == 0:
                        continue
                    union_shifted(parent, offset, wraps, a, b, shift)
    root = np.zeros(n_labels + 1, dtype=np.int64)
    for lab in range(1, n_labels + 1):
        r, _ = _find(parent, offset, lab)
        root[lab] = r
    out_wraps = np.zeros((n_labels + 1, 3), dtype=np.bool_)
    for lab in range(1, n_labels + 1):
        for ax in range(3):
            out_wraps[lab, ax] = wraps[root[lab], ax]
    return root, out_wraps
