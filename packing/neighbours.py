"""Verlet neighbour lists with a skin, built from a size-aware hierarchical grid.

The hierarchical grid (Ogarko & Luding, Comput. Phys. Commun. 183 (2012) 931) has levels
of size ``s_L = (2 r_min + skin)·ratio^L``; a sphere lives in the finest level whose size
holds its interaction diameter 2r + skin. A sphere scans its own level and, of every other
level, only those that :func:`scan_plan` gives its side of the pair of levels (normally
the coarser ones, so that a large sphere never scans the many fine cells it covers; the
grains' side where a fine level is sparse); each pair across levels is found once and
mirrored into the other sphere's list, giving full lists. Spheres are grouped by cell with
a counting sort into one dense table of every cell; cells are half a level's size, and a
sparse level gets larger cells (at most a few per member sphere), so the table is O(N)
however fine the finest level is and a search scans few empty cells. ``grid="single"``
uses one level sized by the largest sphere: the classic linked-cell list, kept for
comparison.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from . import _kernels


@dataclass(frozen=True)
class NeighbourList:
    """Full CSR Verlet list: the partners of sphere i are ``nbr[start[i]:start[i + 1]]``.

    Attributes
    ----------
    start : ndarray (N + 1,) int64
    nbr : ndarray (P,) int32
    x_build : ndarray (N, 3)
        Positions at build time (for the rebuild test).
    r_build : ndarray (N,)
        Radii at build time.
    skin : float
        The list holds every pair closer than r_i + r_j + skin at build time.
    n_levels : int
        Number of grid levels used.
    own_counts : ndarray (N,) int64
        Partners found by each sphere's own search (a capacity hint for the next build).
    """

    start: np.ndarray
    nbr: np.ndarray
    x_build: np.ndarray
    r_build: np.ndarray
    skin: float
    n_levels: int
    own_counts: np.ndarray

    def closure_bounds(self, n: int, shift, radius=None,
                       scale: float = 1.0) -> tuple[float, float]:
        """The two largest per-sphere closure bounds (:func:`_kernels.largest_two_closures`)
        among the first ``n`` spheres of the list.

        Parameters
        ----------
        n : int
            Spheres to take (the owned ones of a local list).
        shift : float or ndarray (≥ n,)
            Each sphere's displacement since the build (a scalar: the same for all).
        radius : ndarray (≥ n,), optional
            Present radii (None: unchanged since the build).
        scale : float
            Cumulative affine factor (≤ 1) by which the box shrank since the build.
        """
        r_build = self.r_build[:n]
        radius = r_build if radius is None else np.ascontiguousarray(radius[:n], dtype=float)
        shift = np.asarray(shift, dtype=float)
        shift = np.full(n, float(shift)) if shift.ndim == 0 else np.ascontiguousarray(shift[:n])
        return _kernels.largest_two_closures(shift, radius, r_build, 1.0 - float(scale),
                                             0.5 * self.skin)

    def needs_rebuild(self, shift, radius=None, scale: float = 1.0) -> bool:
        """True once an unlisted pair may have come within r_i + r_j: the two largest
        closure bounds (displacement + radius growth + affine share, :meth:`closure_bounds`)
        of all its spheres sum to more than the skin."""
        return sum(self.closure_bounds(self.r_build.size, shift, radius, scale)) > self.skin

#: Cells of a level are its interaction size divided by this (a search reaches at most
#: about one interaction size, so finer cells fit the searched region more tightly and a
#: sphere checks fewer distant candidates) ...
CELL_REFINE = 2.0

#: ... unless the level would then have more than this many cells per member sphere: a
#: sparse level gets larger cells, so that a search scans few empty cells and the dense
#: cell table stays O(N) however fine the finest level is. Both constants were measured
#: with ``benchmarks/packing_rebuild.py`` (docs/packing.md, Performance).
CELLS_PER_SPHERE = 4.0


def grid_levels(radius, box, skin, grid="hierarchical", ratio=2.0):
    """Level of each sphere and the cell geometry of each level.

    Returns
    -------
    level_of : ndarray (N,) int32
    width : ndarray (L, 3)
        Cell edge per level and axis (box / number of cells): the level's size over
        :data:`CELL_REFINE`, or more for a sparse level.
    ncell : ndarray (L, 3) int64
        Cells per axis (a sparse level has at most about :data:`CELLS_PER_SPHERE` cells per
        member sphere).
    level_rmax : ndarray (L,)
        Largest radius in each level (0 for an empty level).
    """
    r_min, r_max = float(radius.min()), float(radius.max())
    base = 2.0 * r_min + skin
    if grid == "single":
        sizes = np.array([2.0 * r_max + skin])
        level_of = np.zeros(radius.size, dtype=np.int32)
    else:
        n_levels = 1 + max(0, int(np.ceil(np.log((2.0 * r_max + skin) / base) / np.log(ratio)
                                          - 1e-12)))
        sizes = base * ratio ** np.arange(n_levels)
        level_of = np.searchsorted(sizes * (1 + 1e-12), 2.0 * radius + skin).astype(np.int32)
        level_of = np.minimum(level_of, n_levels - 1)
        sizes[-1] = max(sizes[-1], 2.0 * r_max + skin)
    box = np.asarray(box, dtype=float)
    ncell = np.maximum(1, np.floor(box[None, :] * CELL_REFINE / sizes[:, None]))
    budget = np.maximum(1.0, CELLS_PER_SPHERE * np.bincount(level_of, minlength=len(sizes)))
    excess = np.maximum(1.0, np.prod(ncell, axis=1) / budget) ** (1.0 / 3.0)
    ncell = np.maximum(1, np.floor(ncell / excess[:, None])).astype(np.int64)
    width = box[None, :] / ncell
    level_rmax = _kernels.level_maxima(radius, level_of, len(sizes))
    return level_of, width, ncell, level_rmax


def scan_plan(radius, level_of, width, ncell, level_rmax, skin):
    """Which levels the spheres of each level search.

    ``scan[a, b]`` is true when the spheres of level a scan the cells of level b: every
    occupied level scans itself, and of two occupied levels exactly one scans the other
    (so that each cross-level pair is found once). That one is the side with the smaller
    estimated cost, spheres × (rows + candidates) per sphere, where a sphere of mean radius
    r̄_a reaching r̄_a + r_max,b + skin into level b scans about (2·reach/w_b + 1)² rows of
    cells and the fraction of level b's spheres those cells hold. Usually the fine spheres
    scan the coarse levels (Ogarko & Luding 2012: a large sphere then never scans the many
    fine cells it covers); but where a fine level is sparse, e.g. fines spread thinly among
    large grains, its few cells per grain are cheaper to scan from the grains' side.

    Returns
    -------
    scan : ndarray (L, L) bool
    """
    n_levels = len(level_rmax)
    population = np.bincount(level_of, minlength=n_levels).astype(float)
    mean_r = np.bincount(level_of, weights=radius, minlength=n_levels) / np.maximum(population, 1)
    reach = mean_r[:, None] + level_rmax[None, :] + skin  # [a, b]: from level a into b
    cells = np.minimum(ncell[None, :, :], 2.0 * reach[:, :, None] / width[None, :, :] + 1.0)
    rows = cells[:, :, 0] * cells[:, :, 1]
    candidates = population[None, :] * np.prod(cells, axis=2) / np.prod(ncell, axis=1)[None, :]
    cost = population[:, None] * (rows + candidates)
    occupied = population > 0
    scan = (cost <= cost.T) & occupied[:, None] & occupied[None, :]
    ties = np.triu(scan & scan.T, k=1)  # equal costs: the finer side scans
    scan[ties.T] = False
    return scan


class _PhaseClock:
    """Adds the seconds since the previous lap to ``timings[name]`` (nothing if None)."""

    def __init__(self, timings):
        self.timings, self.last = timings, time.perf_counter()

    def lap(self, name):
        if self.timings is not None:
            now = time.perf_counter()
            self.timings[name] = self.timings.get(name, 0.0) + now - self.last
            self.last = now


def _cell_order(x, radius, box, periodic, skin, grid, ratio, clock=None):
    """Spheres sorted by level and cell (a counting sort) and the grid they were sorted on.

    Returns ``(order, cell_start, grid)``: cell c (global key) holds
    ``order[cell_start[c]:cell_start[c + 1]]``; ``grid`` is ``(level_of, inv_width, ncell,
    level_offset, level_rmax, scan)`` with ``inv_width = 1 / width`` and ``scan`` from
    :func:`scan_plan`.
    """
    clock = clock or _PhaseClock(None)
    level_of, width, ncell, level_rmax = grid_levels(radius, box, skin, grid, ratio)
    scan = scan_plan(radius, level_of, width, ncell, level_rmax, skin)
    clock.lap("levels")
    cells_per_level = np.prod(ncell, axis=1)
    level_offset = np.concatenate([[0], np.cumsum(cells_per_level)[:-1]]).astype(np.int64)
    inv_width = 1.0 / width
    keys = _kernels.cell_keys(x, level_of, inv_width, ncell, level_offset)
    clock.lap("cell_keys")
    order, cell_start = _kernels.counting_sort(keys, int(cells_per_level.sum()))
    clock.lap("sort")
    return order, cell_start, (level_of, inv_width, ncell, level_offset, level_rmax, scan)


def _as_arrays(x, radius, box, periodic):
    return (np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(radius, dtype=float),
            np.asarray(box, dtype=float), np.asarray(periodic, dtype=np.bool_))


def spatial_order(x, radius, box, periodic, skin, grid="hierarchical", ratio=2.0):
    """Permutation that sorts spheres by grid level and cell, so that spheres close in
    space are close in memory (the force and search loops then hit the cache)."""
    x, radius, box, periodic = _as_arrays(x, radius, box, periodic)
    return _cell_order(x, radius, box, periodic, skin, grid, ratio)[0]


def build(x, radius, box, periodic, skin, grid="hierarchical", ratio=2.0,
          capacity_hint=None, timings=None) -> NeighbourList:
    """Build the full Verlet list of all pairs with d_ij < r_i + r_j + skin.

    Parameters
    ----------
    x : ndarray (N, 3)
        Positions (µm), inside the box.
    radius : ndarray (N,)
    box : array-like (3,)
    periodic : array-like (3,) bool
    skin : float
        µm.
    grid : {"hierarchical", "single"}
    ratio : float
        Cell-size ratio between levels.
    capacity_hint : ndarray (N,) int64, optional
        Expected partners found by each sphere's own search (``own_counts`` of a previous
        build, in the current order); saves the counting pass when it suffices.
    timings : dict, optional
        If given, seconds spent per phase are added to it (``levels``, ``cell_keys``,
        ``sort``, ``search``, ``lists``; ``search_passes`` counts the search passes).
    """
    clock = _PhaseClock(timings)
    x, radius, box, periodic = _as_arrays(x, radius, box, periodic)
    order, cell_start, (level_of, inv_width, ncell, level_offset, level_rmax, scan) = \
        _cell_order(x, radius, box, periodic, skin, grid, ratio, clock)
    n = x.shape[0]
    counts = np.zeros(n, dtype=np.int64)
    args = (x, radius, level_of, inv_width, ncell, level_offset, level_rmax, scan, box, periodic,
            float(skin), cell_start, order, counts)
    slot_start = np.zeros(n + 1, dtype=np.int64)
    if capacity_hint is not None:
        # one pass into slots sized from the previous build; a second only on overflow
        np.cumsum(capacity_hint + capacity_hint // 4 + 4, out=slot_start[1:])
        slots = np.empty(slot_start[-1], dtype=np.int32)
        _kernels.search_levels(*args, slot_start, slots)
        done = bool(np.all(counts <= np.diff(slot_start)))
    else:
        _kernels.search_levels(*args, slot_start[:1], np.zeros(0, dtype=np.int32))
        done = False
    if not done:
        np.cumsum(counts, out=slot_start[1:])
        slots = np.empty(slot_start[-1], dtype=np.int32)
        _kernels.search_levels(*args, slot_start, slots)
    if timings is not None:
        timings["search_passes"] = timings.get("search_passes", 0) + (1 if done else 2)
    clock.lap("search")
    start, nbr = _kernels.full_lists(slots, slot_start, counts, level_of)
    nlist = NeighbourList(start=start, nbr=nbr, x_build=x.copy(), r_build=radius.copy(),
                          skin=float(skin), n_levels=int(np.count_nonzero(level_rmax)),
                          own_counts=counts)
    clock.lap("lists")
    return nlist
