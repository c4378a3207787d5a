"""Slow, obvious reference implementations of the analysis kernels (small images only)."""
from __future__ import annotations

import itertools
from collections import deque

import numpy as np

# Published discrete Crofton weights of the 26 neighbour directions (Schladitz, Ohser &
# Nagel 2006, DGCI, LNCS 4245): axes, face diagonals, space diagonals (per direction).
SCHLADITZ_WEIGHTS = {1: 0.04577789120476, 2: 0.03698062787608, 3: 0.03519563978232}



def _shifted(x, shift, shape, periodic):
    """Index ``x + shift``, wrapped on periodic axes; None if it leaves a non-periodic one."""
    y = []
    for xi, si, n, p in zip(x, shift, shape, periodic):
        yi = xi + si
        if not 0 <= yi < n:
            if not p:
                return None
            yi %= n
        y.append(yi)
    return tuple(y)

def directions13():
    """One of each ±pair of the 26 neighbour vectors."""
    out = []
    for v in itertools.product((-1, 0, 1), repeat=3):
        if any(v) and tuple(-x for x in v) not in out:
            out.append(v)
    return out


def configuration_histogram(pore, periodic):
    """2x2x2 configuration counts by looping over every cell."""
    nx, ny, nz = pore.shape
    counts = np.zeros(256, dtype=np.int64)
    ranges = [range(n if p else n - 1) for n, p in zip(pore.shape, periodic)]
    for i, j, k in itertools.product(*ranges):
        code = 0
        for c in range(8):
            dx, dy, dz = c & 1, (c >> 1) & 1, (c >> 2) & 1
            if pore[(i + dx) % nx, (j + dy) % ny, (k + dz) % nz]:
                code |= 1 << c
        counts[code] += 1
    return counts


def euler_6(phase):
    """Euler number of a phase with 6-adjacency: vertices − edges + squares − cubes of its
    lattice complex, counted element by element (non-periodic, no wrap)."""
    p = np.pad(phase.astype(bool), 1)
    v = p.sum()
    e = sum((p & np.roll(p, -1, axis=a)).sum() for a in range(3))
    f = 0
    for a, b in ((0, 1), (0, 2), (1, 2)):
        f += (p & np.roll(p, -1, a) & np.roll(p, -1, b) & np.roll(np.roll(p, -1, a), -1, b)).sum()
    c = p.copy()
    for shift in itertools.product((0, 1), repeat=3):
        c &= np.roll(p, [-s for s in shift], axis=(0, 1, 2))
    return int(v - e + f - c.sum())


def crofton_surface(pore, voxel_size=1.0):
    """Surface area of a periodic image: 2 Σ γ_i n_i h³/l_i with the published weights."""
    total = 0.0
    for v in directions13():
        shifted = np.roll(pore, shift=[-x for x in v], axis=(0, 1, 2))
        transitions = np.count_nonzero(pore != shifted)
        length = np.linalg.norm(v) * voxel_size
        total += 2 * 2 * SCHLADITZ_WEIGHTS[sum(map(abs, v))] * transitions * voxel_size**3 / length
    return total


def s2_per_lag(pore, periodic):
    """S2 for every lag vector by direct sums: {lag: value}.

    Periodic: lags -(n-1)//2 .. n//2 per axis, pairs wrap around. Non-periodic: lags
    -(n-1) .. n-1, the mean over pairs with both points inside the image.
    """
    shape = pore.shape
    ranges = [range(-((n - 1) // 2), n // 2 + 1) if p else range(-(n - 1), n)
              for n, p in zip(shape, periodic)]
    out = {}
    for lag in itertools.product(*ranges):
        total, count = 0, 0
        for x in itertools.product(*map(range, shape)):
            y = _shifted(x, lag, shape, periodic)
            if y is not None:
                total += pore[x] and pore[y]
                count += 1
        out[lag] = total / count
    return out


def runs(line):
    """[(value, length)] of the maximal runs of a 1-D sequence."""
    out = []
    for value in line:
        if out and out[-1][0] == value:
            out[-1][1] += 1
        else:
            out.append([value, 1])
    return [(v, n) for v, n in out]


def chords_along(pore, axis, periodic):
    """Interior chords, edge chords and full lines per phase, by Python loops over lines."""
    moved = np.moveaxis(pore, axis, -1)
    n = moved.shape[-1]
    interior = {0: np.zeros(n + 1, int), 1: np.zeros(n + 1, int)}
    edge = {0: np.zeros(n + 1, int), 1: np.zeros(n + 1, int)}
    full = {0: 0, 1: 0}
    for line in moved.reshape(-1, n):
        r = runs([int(v) for v in line])
        if len(r) == 1:
            if periodic:
                full[r[0][0]] += 1
            else:
                edge[r[0][0]][r[0][1]] += 1
            continue
        if periodic and r[0][0] == r[-1][0]:
            r = [(r[0][0], r[0][1] + r[-1][1])] + r[1:-1]
            ends = []
        elif periodic:
            ends = []
        else:
            ends = [r[0], r[-1]]
            r = r[1:-1]
        for v, m in r:
            interior[v][m] += 1
        for v, m in ends:
            edge[v][m] += 1
    return interior, edge, full


def lineal_path(pore, axis, periodic, phase=True):
    """L(k): share of segment placements of k + 1 voxels along ``axis`` lying in ``phase``."""
    moved = np.moveaxis(pore == phase, axis, -1)
    n = moved.shape[-1]
    out = []
    for k in range(n):
        hits, total = 0, 0
        for line in moved.reshape(-1, n):
            starts = range(n) if periodic else range(n - k)
            for s in starts:
                total += 1
                hits += all(line[(s + t) % n] for t in range(k + 1))
        out.append(hits / total)
    return np.array(out)


def distance_to_solid(pore, periodic):
    """Distance from each pore voxel centre to the nearest solid centre (brute force)."""
    shape = np.array(pore.shape)
    solid = np.argwhere(~pore)
    out = np.zeros(pore.shape)
    for x in np.argwhere(pore):
        d = np.abs(solid - x)
        d = np.where(periodic, np.minimum(d, shape - d), d)
        out[tuple(x)] = np.sqrt((d**2).sum(axis=1).min())
    return out


def local_thickness(pore, periodic, integer_radii=False):
    """max r(c) over all centres c with |x - c| < r(c), for every voxel x (brute force);
    r(c) = dt(c), or dt(c) rounded down to whole voxels with ``integer_radii``."""
    shape = np.array(pore.shape)
    dist = distance_to_solid(pore, periodic)
    if integer_radii:
        dist = np.floor(dist + 1e-6)
    centres = np.argwhere(dist > 0)
    radii = dist[dist > 0]
    out = np.zeros(pore.shape)
    for x in np.argwhere(pore):
        d = np.abs(centres - x)
        d = np.where(periodic, np.minimum(d, shape - d), d)
        inside = (d**2).sum(axis=1) < radii**2 - 1e-9
        out[tuple(x)] = radii[inside].max() if inside.any() else 0.0
    return out


def local_thickness_by_dilation(radius_sq):
    """Local thickness (voxels) from squared ball radii (int, 0 in solid), no periodicity:
    for each radius, every centre of that radius dilated by its digital ball (scipy),
    the largest radius kept. Slow, but fast enough for ~50³ images."""
    from scipy import ndimage
    out = np.zeros(radius_sq.shape)
    for r2 in np.unique(radius_sq[radius_sq > 0]):
        reach = int(np.sqrt(r2 - 1))
        g = np.arange(-reach, reach + 1)
        ball = g[:, None, None] ** 2 + g[None, :, None] ** 2 + g[None, None, :] ** 2 < r2
        covered = ndimage.binary_dilation(radius_sq == r2, structure=ball)
        out[covered] = np.maximum(out[covered], np.sqrt(r2))
    return out


def clusters_bfs(pore, connectivity, periodic):
    """Clusters by breadth-first search with unwrapped coordinates.

    Returns
    -------
    list of (size, spans (3,) bool)
        Along a periodic axis a cluster spans when the search reaches a voxel again with a
        different unwrapped position (the cluster touches its own periodic image); along a
        non-periodic one when it touches both faces.
    """
    shape = np.array(pore.shape)
    steps = [d for d in itertools.product((-1, 0, 1), repeat=3) if any(d)]
    if connectivity == 6:
        steps = [d for d in steps if sum(map(abs, d)) == 1]
    unwrapped = {}
    out = []
    for start in map(tuple, np.argwhere(pore)):
        if start in unwrapped:
            continue
        unwrapped[start] = np.array(start)
        queue = deque([start])
        members = [start]
        spans = np.zeros(3, bool)
        while queue:
            x = queue.popleft()
            for d in steps:
                u = unwrapped[x] + d
                y = _shifted(x, d, shape, periodic)  # u wrapped into the image
                if y is None or not pore[y]:
                    continue
                y = tuple(int(v) for v in y)
                if y in unwrapped:
                    spans |= (unwrapped[y] != u) & np.asarray(periodic)
                    continue
                unwrapped[y] = u
                members.append(y)
                queue.append(y)
        coords = np.array(members)
        for a in range(3):
            if not periodic[a]:
                spans[a] = coords[:, a].min() == 0 and coords[:, a].max() == shape[a] - 1
        out.append((len(members), spans))
    return sorted(out, key=lambda t: -t[0])


def pair_counts(labels, n_labels, directions, periodic):
    """(m, L, L) label pair counts along each direction, by looping over points."""
    shape = labels.shape
    out = np.zeros((len(directions), n_labels, n_labels), dtype=np.int64)
    for d, v in enumerate(directions):
        for x in itertools.product(*map(range, shape)):
            y = _shifted(x, v, shape, periodic)
            if y is not None:
                out[d, labels[x], labels[y]] += 1
    return out
