"""Slow, obvious references for ``packing.structure``: Python loops over all pairs, explicit
periodic images, numerical quadrature instead of closed forms."""
import itertools

import numpy as np
from scipy.integrate import quad


def image_shifts(box, periodic):
    """Every shift vector of the 3^k images on the k periodic axes (0 on walled axes)."""
    choices = [(-b, 0.0, b) if p else (0.0,) for b, p in zip(box, periodic)]
    return [np.array(s) for s in itertools.product(*choices)]


def distance(xi, xj, box, periodic):
    """Shortest distance between xi and any periodic image of xj."""
    return min(np.linalg.norm(xi - xj - s) for s in image_shifts(box, periodic))


def wall_distance(xi, box, periodic):
    """Distance to the nearest wall (inf without walls)."""
    heights = [h for a in range(3) if not periodic[a] for h in (xi[a], box[a] - xi[a])]
    return min(heights, default=np.inf)


def rdf(x, r, typ, a, b, edges, box, periodic, variable):
    """(counts, expected) per bin: every ordered pair (i of type a, j ≠ i of type b) whose
    reference i lies farther than its shell from every wall; expected = Σ shell volume / V."""
    edges = np.asarray(edges, float)
    counts, expected = np.zeros(edges.size - 1), np.zeros(edges.size - 1)
    volume = float(np.prod(box))
    rb_max = max(r[j] for j in range(len(r)) if typ[j] == b)
    for i in range(len(r)):
        if typ[i] != a:
            continue
        if variable == "distance":
            reach = edges[-1]
        else:
            reach = r[i] + rb_max + max(edges[-1], 0) * min(r[i], rb_max)
        if wall_distance(x[i], box, periodic) < reach:
            continue
        for j in range(len(r)):
            if j == i or typ[j] != b:
                continue
            d = distance(x[i], x[j], box, periodic)
            if variable == "distance":
                value = d
                shell_radius = edges
            else:
                s = min(r[i], r[j])
                value = (d - r[i] - r[j]) / s
                shell_radius = r[i] + r[j] + edges * s
            for k in range(edges.size - 1):
                if edges[k] < value <= edges[k + 1]:  # ties have probability 0
                    counts[k] += 1
                expected[k] += 4 * np.pi / 3 * (shell_radius[k + 1] ** 3 - shell_radius[k] ** 3) / volume
    return counts, expected


def nearest_surface(x, r, typ, a, b, box, periodic):
    """Per sphere i of type a (in index order): min over j ≠ i of type b of d − r_i − r_j."""
    out = []
    for i in range(len(r)):
        if typ[i] != a:
            continue
        out.append(min(distance(x[i], x[j], box, periodic) - r[i] - r[j]
                       for j in range(len(r)) if j != i and typ[j] == b))
    return np.array(out)


def contacts(x, r, box, periodic, tolerance):
    """(sphere contacts, wall contacts) per sphere: σ > −tolerance with σ = (r_i + r_j − d)/ℓ,
    ℓ = 2 min(r_i, r_j); a wall at height h: (r_i − h)/(2 r_i) > −tolerance."""
    n = len(r)
    sphere = np.zeros(n, dtype=int)
    wall = np.zeros(n, dtype=int)
    for i in range(n):
        for j in range(n):
            if i != j:
                d = distance(x[i], x[j], box, periodic)
                if (r[i] + r[j] - d) / (2 * min(r[i], r[j])) > -tolerance:
                    sphere[i] += 1
        for axis in range(3):
            if not periodic[axis]:
                for h in (x[i, axis], box[axis] - x[i, axis]):
                    if (r[i] - h) / (2 * r[i]) > -tolerance:
                        wall[i] += 1
    return sphere, wall


def slab_profile(x, r, axis, edges, box, periodic):
    """Σ_i ∫ π (r_i² − (z − c)²) dz over each slab (quadrature), images ±2L on a periodic
    axis, over the slab area times thickness."""
    length = box[axis]
    shifts = [k * length for k in range(-3, 4)] if periodic[axis] else [0.0]
    area = np.prod([box[a] for a in range(3) if a != axis])
    out = np.zeros(len(edges) - 1)
    for c, ri in zip(x[:, axis] % length if periodic[axis] else x[:, axis], r):
        for s in shifts:
            for k in range(len(edges) - 1):
                lo, hi = max(edges[k], c + s - ri), min(edges[k + 1], c + s + ri)
                if hi > lo:
                    out[k] += quad(lambda z: np.pi * (ri ** 2 - (z - c - s) ** 2), lo, hi)[0]
    return out / (area * np.diff(edges))
