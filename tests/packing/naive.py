"""Slow, obvious references for the packing kernels (O(N²): all pairs, minimum image) and for
``packing.structure`` (Python loops over all pairs, explicit periodic images, numerical
quadrature instead of closed forms)."""
import itertools

import numpy as np
from scipy.integrate import quad


def separation(x, i, j, box, periodic):
    """x_i − x_j under the minimum-image convention on periodic axes."""
    d = x[i] - x[j]
    for a in range(3):
        if periodic[a]:
            d[a] -= box[a] * np.round(d[a] / box[a])
    return d


def pairs_within(x, r, box, periodic, skin):
    """Sorted partner list of every sphere: all j ≠ i with d_ij < r_i + r_j + skin."""
    n = len(r)
    out = [[] for _ in range(n)]
    for i in range(n):
        for j in range(n):
            if i != j and np.linalg.norm(separation(x, i, j, box, periodic)) < r[i] + r[j] + skin:
                out[i].append(j)
    return out


def pairs_closer_than(x, r, box, periodic, gap):
    """Every pair (i, j), i < j, with d_ij < r_i + r_j + ``gap`` (minimum image), as a set:
    all N² distances at once (numpy broadcasting), for checks over many steps."""
    d = x[:, None, :] - x[None, :, :]
    for a in range(3):
        if periodic[a]:
            d[..., a] -= box[a] * np.round(d[..., a] / box[a])
    close = np.linalg.norm(d, axis=2) < r[:, None] + r[None, :] + gap
    i, j = np.nonzero(np.triu(close, k=1))
    return set(zip(i.tolist(), j.tolist()))


def overlap(x, r, i, j, box, periodic):
    """σ_ij: overlap depth over the smaller diameter (``docs/packing.md``, overlap window)."""
    d = np.linalg.norm(separation(x, i, j, box, periodic))
    return (r[i] + r[j] - d) / (r[i] + r[j] - abs(r[i] - r[j]))


def max_overlaps(x, r, box, periodic, within=np.inf, larger_only=False):
    """max_j σ_ij per sphere over partners whose surface gap is below ``within`` (only those
    at least as large as the sphere if ``larger_only``; walls on non-periodic axes count as
    infinite spheres); −inf if there is none."""
    n = len(r)
    out = np.full(n, -np.inf)
    for i in range(n):
        for j in range(n):
            gap = np.linalg.norm(separation(x, i, j, box, periodic)) - r[i] - r[j]
            if i != j and gap < within and (r[j] >= r[i] or not larger_only):
                out[i] = max(out[i], overlap(x, r, i, j, box, periodic))
        for a in range(3):
            if not periodic[a]:
                for h in (x[i, a], box[a] - x[i, a]):
                    out[i] = max(out[i], (r[i] - h) / (2 * r[i]))
    return out


def converged(x, r, typ, sigma_max_t, require_contact_t, box, periodic):
    """The paper's criterion: 0 < max σ_ij ≤ σ_max(g_i) (contact waived per type)."""
    m = max_overlaps(x, r, box, periodic)
    return ((m > 0) | ~np.asarray(require_contact_t)[typ]) & (m <= np.asarray(sigma_max_t)[typ])


def window_forces(x, r, typ, sigma_max_t, k_t, box, periodic, attraction_range, push=0.0,
                  hertz=False):
    """Force on each sphere from the linear (or Hertzian) window law, written plainly."""
    n = len(r)
    f = np.zeros((n, 3))
    for i in range(n):
        smax, k = sigma_max_t[typ[i]], k_t[typ[i]]
        touching = False
        nearest, nearest_gap = None, attraction_range
        for j in range(n):
            if i == j:
                continue
            sep = separation(x, i, j, box, periodic)
            d = np.linalg.norm(sep)
            ell = 2 * min(r[i], r[j])
            if r[i] + r[j] - d > 0:
                touching = True
            if d < r[i] + r[j] - smax * ell:
                delta = r[i] + r[j] - smax * ell - d + push * smax * ell
                mag = k * ell * delta * (np.sqrt(delta / ell) if hertz else 1.0)
                f[i] += mag * sep / d
            elif d - r[i] - r[j] < nearest_gap:
                nearest, nearest_gap = sep / d, d - r[i] - r[j]
                nearest_ell = ell
        for a in range(3):
            if periodic[a]:
                continue
            for h, sign in ((x[i, a], 1.0), (box[a] - x[i, a], -1.0)):
                ell = 2 * r[i]
                if h < r[i]:
                    touching = True
                if h < r[i] - smax * ell:
                    delta = r[i] - smax * ell - h + push * smax * ell
                    f[i, a] += sign * k * ell * delta * (np.sqrt(delta / ell) if hertz else 1.0)
        if not touching and nearest is not None:
            delta = nearest_gap + push * smax * nearest_ell
            f[i] -= k * nearest_ell * delta * (np.sqrt(delta / nearest_ell) if hertz else 1.0) \
                * nearest
    return f


def chord_quantile(diameters, weights, q, iterations=60):
    """Chord length at quantile q of the chord law of spheres (``packing.rcp_estimate``),
    by bisection on P(L ≤ ℓ) = Σ_k a_k min(ℓ/D_k, 1)², a_k ∝ w_k D_k², summed plainly."""
    a = [w * d * d for d, w in zip(diameters, weights)]
    total = sum(a)
    lo, hi = 0.0, max(diameters)
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        p = sum(ak * min(mid / d, 1.0) ** 2 for ak, d in zip(a, diameters)) / total
        lo, hi = (mid, hi) if p < q else (lo, mid)
    return 0.5 * (lo + hi)


def farr_groot_rcp(radii, weights, free, n_rods):
    """The Farr–Groot 1D packing written plainly: rods at the chord mid-quantiles, placed
    longest first into the widest gap of a list (linear search), free length f L."""
    diameters = [2.0 * r for r in radii]
    rods = sorted((chord_quantile(diameters, weights, (i + 0.5) / n_rods)
                   for i in range(n_rods)), reverse=True)
    gaps = [free * rods[0]]
    for length in rods[1:]:
        widest = max(range(len(gaps)), key=lambda k: gaps[k])
        g = gaps.pop(widest)
        gaps += [free * length, max(g - (1.0 + free) * length, free * length)]
    return sum(rods) / (sum(rods) + sum(gaps))


# --- packing.structure ------------------------------------------------------------------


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
                    out[k] += quad(lambda z, ri=ri, c=c, s=s: np.pi * (ri ** 2 - (z - c - s) ** 2),
                                   lo, hi)[0]
    return out / (area * np.diff(edges))


# --- search directions (packing._kernels_stage) ----------------------------------------------
MASK64 = (1 << 64) - 1


def splitmix64(z):
    """The SplitMix64 mixing step on Python integers."""
    z = (z + 0x9E3779B97F4A7C15) & MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
    return z ^ (z >> 31)


def naive_direction(seed, sphere_id, step):
    """The counter-based search direction written out with Python integers."""
    z = splitmix64(splitmix64(splitmix64(seed) ^ step) ^ sphere_id)
    normals = []
    for _ in range(2):
        z = splitmix64(z)
        u1 = ((z >> 11) + 1) / 2.0 ** 53
        z = splitmix64(z)
        u2 = ((z >> 11) + 1) / 2.0 ** 53
        radius = np.sqrt(-2.0 * np.log(u1))
        normals += [radius * np.cos(2 * np.pi * u2), radius * np.sin(2 * np.pi * u2)]
    v = np.array(normals[:3])
    return v / np.linalg.norm(v)
