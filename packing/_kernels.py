"""Numba kernels of the packing engine: plain arrays and scalars in, arrays out.

Conventions: positions ``x`` (N, 3) f8 in [0, box) on periodic axes and [0, box] between
walls; radii ``r`` (N,) f8; sphere types ``typ`` (N,) i4; per-type arrays are indexed by
type. Neighbour lists are *full* CSR lists (``start`` (N+1,) i8, ``nbr`` (P,) i4): every pair
appears in the list of both spheres, so kernels parallel over spheres write only their own
sphere's entries and need no atomics.

Force laws (:data:`FORCE_LAWS`) share one interface, ``_law_magnitude(law, violation,
k, ell)``: the magnitude of a pair force for a window violation ``violation`` (µm, ≥ 0),
interaction constant ``k`` and length scale ``ell`` (the smaller diameter of the pair). A new
law is one more branch there and one more name here.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

#: Pair force laws, by name; the index is the law id passed to the kernels.
#: ``linear``: f = k·ℓ·δ (stiffness proportional to the smaller diameter ℓ, so that with
#: masses ∝ r² every sphere's contact frequency is about the same);
#: ``hertz``: f = k·ℓ·δ·sqrt(δ/ℓ) (Hertzian, equal to ``linear`` at δ = ℓ).
FORCE_LAWS = ("linear", "hertz")


@njit(cache=True, inline="always")
def _law_magnitude(law, violation, k, ell):
    if law == 0:
        return k * ell * violation
    return k * ell * violation * math.sqrt(violation / ell)


@njit(cache=True, inline="always")
def _min_image(d, box, periodic):
    """Minimum image of a separation of two points inside [0, box) (so |d| < box)."""
    if periodic:
        if d > 0.5 * box:
            return d - box
        if d < -0.5 * box:
            return d + box
    return d


# --------------------------------------------------------------------------- neighbour search
@njit(cache=True, parallel=True)
def cell_keys(x, level_of, inv_width, ncell, level_offset):
    """Global cell key (level offset + linear cell index at the sphere's level) per sphere;
    ``inv_width`` (L, 3) is one over the cell edge, as in :func:`search_levels`."""
    n = x.shape[0]
    keys = np.empty(n, dtype=np.int64)
    for i in prange(n):
        level = level_of[i]
        key = 0
        for a in range(3):
            c = int(math.floor(x[i, a] * inv_width[level, a]))
            c = min(max(c, 0), ncell[level, a] - 1)
            key = key * ncell[level, a] + c
        keys[i] = level_offset[level] + key
    return keys


@njit(cache=True)
def counting_sort(keys, n_keys):
    """Stable counting sort of integer keys in [0, n_keys).

    Returns
    -------
    order : ndarray (N,) int32
        Indices sorted by key, ties in index order.
    key_start : ndarray (n_keys + 1,) int64
        Key k holds ``order[key_start[k]:key_start[k + 1]]`` (empty keys included).
    """
    key_start = np.zeros(n_keys + 1, dtype=np.int64)
    for i in range(keys.size):
        key_start[keys[i] + 1] += 1
    for k in range(n_keys):
        key_start[k + 1] += key_start[k]
    fill = key_start[:n_keys].copy()
    order = np.empty(keys.size, dtype=np.int32)
    for i in range(keys.size):
        order[fill[keys[i]]] = i
        fill[keys[i]] += 1
    return order, key_start


@njit(cache=True)
def level_maxima(values, level_of, n_levels):
    """Largest value per level (0 for an empty level)."""
    out = np.zeros(n_levels)
    for i in range(values.size):
        out[level_of[i]] = max(out[level_of[i]], values[i])
    return out


@njit(cache=True, inline="always")
def _cell_range(xa, reach, inv_width, n, periodic):
    """First cell and number of cells along one axis covering [xa − reach, xa + reach]
    (cells of width 1 / ``inv_width``; multiplying, not dividing, keeps the search cheap)."""
    first = int(math.floor((xa - reach) * inv_width))
    last = int(math.floor((xa + reach) * inv_width))
    if periodic:
        if last - first + 1 >= n:  # the range wraps onto itself: every cell once
            return 0, n
        return first, last - first + 1
    first = max(first, 0)
    last = min(last, n - 1)
    return first, max(last - first + 1, 0)


@njit(cache=True, inline="always")
def _wrap(c, n):
    """c mod n for −n ≤ c < 2n, without an integer division."""
    if c < 0:
        return c + n
    if c >= n:
        return c - n
    return c


@njit(cache=True, inline="always")
def _scan_members(i, xi0, xi1, xi2, ri, x, r, b0, b1, b2, p0, p1, p2, skin, cell_members,
                  first, last, found, pos, end, out, fill):
    """Partners of sphere i among ``cell_members[first:last]`` (box edges ``b*``, periodic
    flags ``p*``); returns (found, pos)."""
    for m in range(first, last):
        j = cell_members[m]
        if j == i:
            continue
        d0 = _min_image(xi0 - x[j, 0], b0, p0)
        d1 = _min_image(xi1 - x[j, 1], b1, p1)
        d2 = _min_image(xi2 - x[j, 2], b2, p2)
        cut = ri + r[j] + skin
        if d0 * d0 + d1 * d1 + d2 * d2 < cut * cut:
            if fill and pos < end:
                out[pos] = j
                pos += 1
            found += 1
    return found, pos


#: Spheres per block of a load-balanced parallel loop (see :func:`_block_stride`).
BLOCK = 256


@njit(cache=True)
def _block_stride(n_blocks):
    """A stride coprime with ``n_blocks`` near 0.618·n_blocks: visiting blocks in the order
    b·stride mod n_blocks spreads each thread's contiguous share of a parallel loop over
    the whole sphere range, so that costly spheres (the grains, sorted last) do not all fall
    to one thread, while each block stays contiguous in memory."""
    stride = max(1, int(0.6180339887 * n_blocks))
    while True:
        a, b = stride, n_blocks
        while b:
            a, b = b, a % b
        if a == 1:
            return stride
        stride += 1


@njit(cache=True, parallel=True)
def search_levels(x, r, level_of, inv_width, ncell, level_offset, level_rmax, scan, box,
                  periodic, skin, cell_start, cell_members, counts, start, out):
    """Pairs closer than r_i + r_j + skin, found in the levels that ``scan`` assigns.

    Sphere i scans level b when ``scan[level_of[i], b]``: its own level always (same-level
    pairs are found from both sides) and, for each pair of levels, exactly one of the two
    sides (see :func:`packing.neighbours.scan_plan`), so a cross-level pair is found once
    and mirrored afterwards (:func:`full_lists`). It writes the number of partners to
    ``counts[i]`` and, unless ``out.size == 0``, the partners to ``out[start[i]:start[i +
    1]]`` (as many as fit: a caller that guessed the capacities compares ``counts`` with
    them). Cell c (global key) holds ``cell_members[cell_start[c]:cell_start[c + 1]]``; the
    cells of one row along the last axis are consecutive keys, so each row is scanned as one
    (or, wrapped, two) runs. ``inv_width`` (L, 3) is one over the cell edge; the searched
    reach is widened by a relative 10⁻⁹ so that rounding in the products never drops a
    boundary cell.
    """
    n = x.shape[0]
    fill = out.size > 0
    b0, b1, b2 = box[0], box[1], box[2]
    p0, p1, p2 = periodic[0], periodic[1], periodic[2]
    n_blocks = (n + BLOCK - 1) // BLOCK
    stride = _block_stride(n_blocks)
    for b in prange(n_blocks):
        block = (b * stride) % n_blocks
        for i in range(block * BLOCK, min(n, (block + 1) * BLOCK)):
            _search_one(i, x, r, level_of, inv_width, ncell, level_offset, level_rmax, scan,
                        b0, b1, b2, p0, p1, p2, skin, cell_start, cell_members, counts, start,
                        out, fill)


@njit(cache=True, inline="always")
def _search_one(i, x, r, level_of, inv_width, ncell, level_offset, level_rmax, scan, b0, b1,
                b2, p0, p1, p2, skin, cell_start, cell_members, counts, start, out, fill):
    """The search of :func:`search_levels` for sphere i."""
    found = 0
    pos = start[i] if fill else 0
    end = start[i + 1] if fill else 0
    xi0, xi1, xi2, ri = x[i, 0], x[i, 1], x[i, 2], r[i]
    for level in range(inv_width.shape[0]):
        if not scan[level_of[i], level]:
            continue
        reach = (ri + level_rmax[level] + skin) * (1.0 + 1e-9)
        n0, n1, n2 = ncell[level, 0], ncell[level, 1], ncell[level, 2]
        lo0, k0 = _cell_range(xi0, reach, inv_width[level, 0], n0, p0)
        lo1, k1 = _cell_range(xi1, reach, inv_width[level, 1], n1, p1)
        lo2, k2 = _cell_range(xi2, reach, inv_width[level, 2], n2, p2)
        if k2 == 0:
            continue
        c2 = _wrap(lo2, n2)
        run = min(k2, n2 - c2)  # cells c2 .. c2 + run − 1, then 0 .. k2 − run − 1
        for a0 in range(k0):
            c0 = _wrap(lo0 + a0, n0)
            for a1 in range(k1):
                row = level_offset[level] + (c0 * n1 + _wrap(lo1 + a1, n1)) * n2
                found, pos = _scan_members(
                    i, xi0, xi1, xi2, ri, x, r, b0, b1, b2, p0, p1, p2, skin,
                    cell_members, cell_start[row + c2], cell_start[row + c2 + run], found,
                    pos, end, out, fill)
                if run < k2:
                    found, pos = _scan_members(
                        i, xi0, xi1, xi2, ri, x, r, b0, b1, b2, p0, p1, p2, skin,
                        cell_members, cell_start[row], cell_start[row + k2 - run], found,
                        pos, end, out, fill)
    counts[i] = found


@njit(cache=True, parallel=True)
def full_lists(slots, slot_start, counts, level_of):
    """Full CSR lists from the results of :func:`search_levels`.

    Sphere i's own partners are ``slots[slot_start[i]:slot_start[i] + counts[i]]``; each
    pair across levels (found from one side only) is also added to the other sphere's
    list, after its own partners (in index order, so the result is deterministic). The copy
    of the own partners runs in parallel; the mirror of cross-level pairs is one serial pass
    over them.
    """
    n = counts.size
    start = np.zeros(n + 1, dtype=np.int64)  # first the mirrored pairs per sphere
    for i in range(n):
        for m in range(slot_start[i], slot_start[i] + counts[i]):
            j = slots[m]
            if level_of[j] != level_of[i]:
                start[j + 1] += 1
    fill = np.empty(n, dtype=np.int64)  # then where each sphere's mirrored pairs go
    for i in range(n):
        fill[i] = start[i] + counts[i]
        start[i + 1] += fill[i]
    nbr = np.empty(start[n], dtype=np.int32)
    for i in prange(n):  # the only parallel region: copy the own partners
        offset = start[i] - slot_start[i]
        for m in range(slot_start[i], slot_start[i] + counts[i]):
            nbr[offset + m] = slots[m]
    for i in range(n):
        for m in range(slot_start[i], slot_start[i] + counts[i]):
            j = slots[m]
            if level_of[j] != level_of[i]:
                nbr[fill[j]] = i
                fill[j] += 1
    return start, nbr


# --------------------------------------------------------------------------- forces
@njit(cache=True, inline="always")
def _separation(x, i, j, box, periodic):
    """x_i − x_j under the minimum image, as (dx, dy, dz)."""
    return (_min_image(x[i, 0] - x[j, 0], box[0], periodic[0]),
            _min_image(x[i, 1] - x[j, 1], box[1], periodic[1]),
            _min_image(x[i, 2] - x[j, 2], box[2], periodic[2]))


@njit(cache=True, inline="always")
def _partner_forces(i, x, r, smax, ki, start, nbr, box, periodic, law, attraction_range,
                    contact_tolerance, push):
    """Window forces of sphere i's listed partners on i.

    Returns (fx, fy, fz, max σ over the partners (−inf if none), max σ over the partners
    at least as large as i (−inf if none), the smallest surface gap minus
    ``contact_tolerance``·ℓ below ``attraction_range`` among the partners without a force,
    and that partner (−1 if none)). Partners beyond the attraction reach are left out of
    both maxima: their σ is below −``attraction_range``/ℓ.
    """
    fx = 0.0
    fy = 0.0
    fz = 0.0
    sig_max = -np.inf
    sig_own = -np.inf
    best_gap = attraction_range
    best_j = -1
    for m in range(start[i], start[i + 1]):
        j = nbr[m]
        dx, dy, dz = _separation(x, i, j, box, periodic)
        rsum = r[i] + r[j]
        d2 = dx * dx + dy * dy + dz * dz
        reach = rsum + attraction_range
        if d2 >= reach * reach:
            continue
        d = math.sqrt(d2)
        ell = rsum - abs(r[i] - r[j])
        sig = (rsum - d) / ell
        if sig > sig_max:
            sig_max = sig
        if r[j] >= r[i] and sig > sig_own:
            sig_own = sig
        dmin = rsum - smax * ell
        if d < dmin:
            mag = _law_magnitude(law, dmin - d + push * (smax + contact_tolerance) * ell,
                                 ki, ell)
            if d > 0.0:
                fx += mag * dx / d
                fy += mag * dy / d
                fz += mag * dz / d
            else:  # coincident centres: separate along x, by index order
                fx += mag if i < j else -mag
        elif d - rsum - contact_tolerance * ell < best_gap:
            best_gap = d - rsum - contact_tolerance * ell
            best_j = j
    return fx, fy, fz, sig_max, sig_own, best_gap, best_j


@njit(cache=True, inline="always")
def _wall_forces(i, x, r, smax, ki, box, periodic, law, contact_tolerance, push, fx, fy, fz,
                 sig_max, sig_own):
    """(fx, fy, fz, max σ, own max σ) of sphere i with the walls (non-periodic axes, spheres
    of infinite radius: ℓ = 2 r_i) added."""
    for a in range(3):
        if periodic[a]:
            continue
        ell = 2.0 * r[i]
        dmin = r[i] - smax * ell
        for side in range(2):
            h = x[i, a] if side == 0 else box[a] - x[i, a]
            sig = (r[i] - h) / ell
            sig_max = max(sig_max, sig)
            sig_own = max(sig_own, sig)
            if h < dmin:
                mag = _law_magnitude(
                    law, dmin - h + push * (smax + contact_tolerance) * ell, ki, ell)
                if side == 1:
                    mag = -mag
                if a == 0:
                    fx += mag
                elif a == 1:
                    fy += mag
                else:
                    fz += mag
    return fx, fy, fz, sig_max, sig_own


@njit(cache=True, inline="always")
def _attraction(i, j, gap, x, r, smax, ki, box, periodic, law, contact_tolerance, push, fx,
                fy, fz):
    """(fx, fy, fz) of sphere i with the pull toward partner j at surface gap ``gap``
    added."""
    dx, dy, dz = _separation(x, i, j, box, periodic)
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    ell = r[i] + r[j] - abs(r[i] - r[j])
    mag = _law_magnitude(law, gap + push * (smax + contact_tolerance) * ell, ki, ell)
    fx -= mag * dx / d
    fy -= mag * dy / d
    fz -= mag * dz / d
    return fx, fy, fz


@njit(cache=True)
def _sphere_force(i, x, r, smax, ki, start, nbr, box, periodic, law, attraction_range,
                  contact_tolerance, push):
    """Force on sphere i from its partners and the walls, or, if it touches nobody, the pull
    toward its nearest partner: (fx, fy, fz, max σ, own max σ, touching).

    A plain (not inlined) kernel: :func:`forces` calls it per sphere from its parallel
    loop, where nested inlined helpers returning tuples are not reliably compiled."""
    fx, fy, fz, sig_max, sig_own, best_gap, best_j = _partner_forces(
        i, x, r, smax, ki, start, nbr, box, periodic, law, attraction_range,
        contact_tolerance, push)
    fx, fy, fz, sig_max, sig_own = _wall_forces(i, x, r, smax, ki, box, periodic, law,
                                                contact_tolerance, push, fx, fy, fz, sig_max,
                                                sig_own)
    touching = sig_max > -contact_tolerance
    if not touching and best_j >= 0:
        fx, fy, fz = _attraction(i, best_j, best_gap, x, r, smax, ki, box, periodic, law,
                                 contact_tolerance, push, fx, fy, fz)
    return fx, fy, fz, sig_max, sig_own, touching


@njit(cache=True, parallel=True)
def forces(x, r, typ, sigma_max_t, k_t, require_contact_t, start, nbr, box, periodic, law,
           attraction_range, contact_tolerance, push, f, max_sigma, own_sigma, converged,
           force_free):
    """Window forces, overlaps and the convergence state of every sphere.

    For each pair, σ_ij = (r_i + r_j − d)/ℓ with ℓ = r_i + r_j − |r_i − r_j|. Sphere i is
    repelled by j when d < dx_min = r_i + r_j − σ_max(g_i)·ℓ; if i touches nobody
    (max σ ≤ −contact_tolerance) it is pulled toward its nearest partner whose surface gap
    is below ``attraction_range``. A violated pair's force acts on the violation plus
    ``push`` × the window width (σ_max + contact_tolerance)·ℓ, so that damped motion ends
    strictly inside the force-free window instead of creeping toward its edge. Walls
    (non-periodic axes) act like spheres of infinite radius (ℓ = 2 r_i). Writes ``f``
    (N, 3), ``max_sigma`` (max over partners and walls, −inf if none), ``own_sigma`` (the
    same over the walls and the partners at least as large as i: an overlap beyond σ_max
    there is i's own violation, which the radius aid tracks), ``converged``
    (0 < max σ ≤ σ_max, the contact requirement waived for types with
    ``require_contact_t`` false) and ``force_free`` (no force at all).

    Returns
    -------
    n_converged : int
    max_overlap : float
        Largest σ over all spheres (0 if there is no pair at all).
    """
    n = x.shape[0]
    n_converged = 0
    max_overlap = 0.0
    n_blocks = (n + BLOCK - 1) // BLOCK
    stride = _block_stride(n_blocks)
    for b in prange(n_blocks):  # blocks in stride order: grains spread over threads
        block = (b * stride) % n_blocks
        for i in range(block * BLOCK, min(n, (block + 1) * BLOCK)):
            ti = typ[i]
            smax = sigma_max_t[ti]
            fx, fy, fz, sig_max, sig_own, touching = _sphere_force(
                i, x, r, smax, k_t[ti], start, nbr, box, periodic, law, attraction_range,
                contact_tolerance, push)
            f[i, 0] = fx
            f[i, 1] = fy
            f[i, 2] = fz
            max_sigma[i] = sig_max
            own_sigma[i] = sig_own
            converged[i] = (touching or not require_contact_t[ti]) and sig_max <= smax
            force_free[i] = fx == 0.0 and fy == 0.0 and fz == 0.0
            n_converged += 1 if converged[i] else 0
            max_overlap = max(max_overlap, sig_max)
    return n_converged, max_overlap


@njit(cache=True, parallel=True)
def idle_search(f, force_free, converged, moving, inv_mass, force_per_mass, search_dir,
                needs_direction):
    """Persistent random search forces on idle spheres.

    A sphere is idle when it is mobile, unconverged and feels no force. An idle sphere with a
    search direction gets ``force_per_mass · m · direction`` added to its force; one without
    is flagged in ``needs_direction`` (the caller draws directions, reproducibly, keyed by
    seed, sphere id and step, so that they do not depend on which rank owns the sphere).
    Spheres that are not idle lose their direction. Returns the number of flagged spheres.
    """
    n_needing = 0
    for i in prange(f.shape[0]):
        idle = moving[i] != 0 and force_free[i] and not converged[i] and force_per_mass > 0.0
        has_direction = search_dir[i, 0] != 0.0 or search_dir[i, 1] != 0.0 \
            or search_dir[i, 2] != 0.0
        needs_direction[i] = idle and not has_direction
        if needs_direction[i]:
            n_needing += 1
        elif idle:
            for a in range(3):
                f[i, a] += force_per_mass / inv_mass[i] * search_dir[i, a]
        else:
            for a in range(3):
                search_dir[i, a] = 0.0
    return n_needing


# --------------------------------------------------------------------------- integrator
@njit(cache=True, parallel=True)
def kick_drift(x, v, f, inv_mass, moving, dt, damping, cap, box, periodic, x_build, shift):
    """One damped leapfrog (velocity Verlet) step with a displacement cap.

    v ← ((1 − γdt/2)·v + dt·f/m) / (1 + γdt/2); Δx = v·dt, capped at ``cap`` (µm) with v
    scaled to match; x ← x + Δx, wrapped into [0, box) on periodic axes. Spheres with
    ``moving[i] == 0`` keep their place and get v = 0. Writes ``shift`` (N,): each sphere's
    displacement since ``x_build`` (minimum image), for the Verlet rebuild test
    (:func:`largest_two_closures`).

    Returns
    -------
    max_shift : float
        The largest of ``shift``.
    kinetic : float
        Σ ½ m v².
    """
    n = x.shape[0]
    c = 0.5 * damping * dt
    max_shift = 0.0
    kinetic = 0.0
    for i in prange(n):
        if moving[i]:
            step2 = 0.0
            for a in range(3):
                v[i, a] = ((1.0 - c) * v[i, a] + dt * f[i, a] * inv_mass[i]) / (1.0 + c)
                step2 += (v[i, a] * dt) ** 2
            scale = 1.0
            if step2 > cap * cap:
                scale = cap / math.sqrt(step2)
            v2 = 0.0
            for a in range(3):
                v[i, a] *= scale
                v2 += v[i, a] * v[i, a]
                xa = x[i, a] + v[i, a] * dt
                if periodic[a]:
                    xa -= box[a] * math.floor(xa / box[a])
                    if xa >= box[a]:
                        xa = 0.0
                x[i, a] = xa
            kinetic += 0.5 * v2 / inv_mass[i]
        else:
            for a in range(3):
                v[i, a] = 0.0
        shift2 = 0.0
        for a in range(3):
            d = _min_image(x[i, a] - x_build[i, a], box[a], periodic[a])
            shift2 += d * d
        shift[i] = math.sqrt(shift2)
        max_shift = max(max_shift, shift[i])
    return max_shift, kinetic


@njit(cache=True, parallel=True)
def largest_two_closures(shift, r, r_build, shrink, half_skin):
    """The two largest per-sphere closure bounds of the Verlet rebuild test.

    Sphere i's bound c_i = shift_i + (r_i − r_build,i) + shrink·(r_build,i + half_skin):
    its displacement since the build, its radius growth (negative when it shrank) and its
    share of an affine box shrink by the cumulative factor S = 1 − ``shrink`` since the
    build (a pair at the list range r_i + r_j + skin comes closer by (1 − S) times that
    range). An unlisted pair (i, j) can have come into contact only if c_i + c_j > skin,
    so the list is still complete while the two largest bounds sum to at most the skin.

    Returns
    -------
    (float, float)
        The largest and the second largest c_i (−inf where there are fewer spheres).
    """
    n = shift.shape[0]
    n_blocks = (n + BLOCK - 1) // BLOCK
    top = np.full((n_blocks, 2), -np.inf)
    for b in prange(n_blocks):
        first = -np.inf
        second = -np.inf
        for i in range(b * BLOCK, min(n, (b + 1) * BLOCK)):
            c = shift[i] + (r[i] - r_build[i]) + shrink * (r_build[i] + half_skin)
            if c > first:
                second = first
                first = c
            elif c > second:
                second = c
        top[b, 0] = first
        top[b, 1] = second
    first = -np.inf
    second = -np.inf
    for b in range(n_blocks):
        for c in (top[b, 0], top[b, 1]):
            if c > first:
                second = first
                first = c
            elif c > second:
                second = c
    return first, second


# --------------------------------------------------------------------------- radius changes
@njit(cache=True, inline="always")
def _allowed_radius(d, r_j, s):
    """Largest radius of a sphere at distance ``d`` from a partner of radius ``r_j`` at
    which their overlap σ (over the smaller diameter) is at most ``s`` (0 ≤ s < 1/2)."""
    grown = d - r_j + 2.0 * s * r_j  # the sphere the larger one: ℓ = 2 r_j
    if grown >= r_j:
        return grown
    return max(0.0, (d - r_j) / (1.0 - 2.0 * s))  # the smaller one: ℓ = 2 r_i


@njit(cache=True, parallel=True)
def radius_room(x, r, typ, sigma_max_t, start, nbr, box, periodic, rows, margin, room,
                own_room):
    """How far the spheres ``rows`` may grow (or must shrink), for the radius aid.

    For sphere i = ``rows[k]``, with s_ij = (1 − ``margin``)·min(σ_max(g_i), σ_max(g_j))
    (capped below 1/2; walls: σ_max(g_i)) the target overlap of a pair:

    - ``room[k]``: the largest radius of i at which every pair with a listed partner or a
      wall has σ_ij ≤ s_ij (i and its partners stay inside their windows); +inf if none;
    - ``own_room[k]``: the same over the walls and the partners at least as large as i only
      (growing into smaller partners pushes them aside; a pair with a smaller partner is
      that partner's to resolve, at less volume).
    """
    for k in prange(rows.size):
        i = rows[k]
        smax_i = sigma_max_t[typ[i]]
        best = np.inf
        best_own = np.inf
        for m in range(start[i], start[i + 1]):
            j = nbr[m]
            dx, dy, dz = _separation(x, i, j, box, periodic)
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            s = min((1.0 - margin) * min(smax_i, sigma_max_t[typ[j]]), 0.49)
            allowed = _allowed_radius(d, r[j], s)
            best = min(best, allowed)
            if r[j] >= r[i]:
                best_own = min(best_own, allowed)
        s = min((1.0 - margin) * smax_i, 0.49)
        for a in range(3):
            if periodic[a]:
                continue
            for h in (x[i, a], box[a] - x[i, a]):
                best = min(best, h / (1.0 - 2.0 * s))
                best_own = min(best_own, h / (1.0 - 2.0 * s))
        room[k] = best
        own_room[k] = best_own


@njit(cache=True, inline="always")
def relaxation_steps(omega2, damping, dt):
    """Steps over which a damped contact oscillation of squared frequency ``omega2`` decays
    by 1/e: 1/(λ dt) with λ the slower decay rate of ẍ = −ω² x − γ ẋ (γ/2 when
    underdamped, ω²/(γ/2 + sqrt(γ²/4 − ω²)) when overdamped); +inf without damping."""
    half = 0.5 * damping
    if half * half > omega2:
        rate = omega2 / (half + math.sqrt(half * half - omega2))
    else:
        rate = half
    return np.inf if rate <= 0.0 else 1.0 / (rate * dt)


@njit(cache=True, parallel=True)
def track_stuck(own_sigma, sigma_max_t, typ, converged, moving, r0, inv_mass, k_t, dt,
                damping, patience, relaxations, improvement, best_violation, stuck,
                shrinking):
    """The radius aid's stuck detection, for one step.

    A sphere's violation is its own overlap beyond σ_max, ``own_sigma`` − σ_max (from
    :func:`forces`: pairs with smaller partners are theirs), 0 if it is converged.
    ``stuck[i]`` counts the steps since the violation last fell below
    (1 − ``improvement``) × its lowest value ``best_violation[i]``; both reset when the
    sphere has no violation or does not move. A sphere is stuck once the count reaches
    max(``patience``, ``relaxations`` × its relaxation time in steps
    (:func:`relaxation_steps`, ω² = k·2r₀/m)), and stays stuck until they reset. Writes
    ``shrinking``: violating and stuck (the spheres :func:`resize` shrinks).
    """
    for i in prange(r0.size):
        violation = 0.0 if converged[i] else own_sigma[i] - sigma_max_t[typ[i]]
        if moving[i] == 0 or violation <= 0.0:
            best_violation[i] = np.inf
            stuck[i] = 0
            shrinking[i] = False
            continue
        omega2 = k_t[typ[i]] * 2.0 * r0[i] * inv_mass[i]
        wait = max(patience, relaxations * relaxation_steps(omega2, damping, dt))
        if stuck[i] < wait and violation < (1.0 - improvement) * best_violation[i]:
            best_violation[i] = violation
            stuck[i] = 0
        else:
            stuck[i] += 1
        shrinking[i] = stuck[i] >= wait


@njit(cache=True, parallel=True)
def resize(rows, own_room, shrinking, r, r0, typ, rate, bound, compensate_t):
    """The radius aid's changes of one step, to the spheres ``rows`` (``own_room[k]``:
    :func:`radius_room` of ``rows[k]``).

    A ``shrinking`` sphere shrinks by at most ``rate`` × r, not below its room and
    (1 − ``bound``)·r₀. Any other grows within its room by at most
    ``compensate_t[type]`` × r (the rate at which its type makes up lost volume): a shrunk
    one back to r₀, the others up to (1 + ``bound``)·r₀.
    """
    for k in prange(rows.size):
        i = rows[k]
        if shrinking[i]:
            r[i] = min(r[i], max(r[i] * (1.0 - rate), own_room[k], r0[i] * (1.0 - bound)))
        elif own_room[k] > r[i] and compensate_t[typ[i]] > 0.0:
            limit = r0[i] if r[i] < r0[i] else r0[i] * (1.0 + bound)
            r[i] = max(r[i], min(r[i] * (1.0 + compensate_t[typ[i]]), own_room[k], limit))
