"""Verlet neighbour lists with a skin, built from a size-aware hierarchical grid.

The hierarchical grid (Ogarko & Luding, Comput. Phys. Commun. 183 (2012) 931) has levels
of cell size ``c_L = (2 r_min + skin)·ratio^L``; a sphere lives in the finest level whose
cells hold its interaction diameter 2r + skin. A sphere searches its own level and the
coarser ones (at most 3×3×3 cells each), so a large sphere never scans the many fine
cells it covers; pairs across levels are then added to the coarser sphere's list as well,
giving full lists. Spheres are grouped by cell with a counting sort into one dense
table of every cell; a sparse level gets larger cells (at most a few per member sphere), so
the table is O(N) however fine the finest level is and a search scans few empty cells. ``grid="single"`` uses one level sized by the
largest sphere: the classic linked-cell list, kept for comparison.
"""
from __future__ import annotations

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

    def needs_rebuild(self, max_shift: float, radius=None) -> bool:
        """True once a pair may have come within r_i + r_j without being listed: some
        sphere moved more than half the skin, radius growth (if ``radius`` is given)
        counted as movement."""
        growth = 0.0 if radius is None else float(np.max(radius - self.r_build, initial=0.0))
        return max_shift + growth > 0.5 * self.skin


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


def _cell_order(x, radius, box, periodic, skin, grid, ratio):
    """Spheres sorted by level and cell (a counting sort) and the grid they were sorted on.

    Returns ``(order, cell_start, grid)``: cell c (global key) holds
    ``order[cell_start[c]:cell_start[c + 1]]``; ``grid`` is ``(level_of, inv_width, ncell,
    level_offset, level_rmax)`` with ``inv_width = 1 / width``.
    """
    level_of, width, ncell, level_rmax = grid_levels(radius, box, skin, grid, ratio)
    cells_per_level = np.prod(ncell, axis=1)
    level_offset = np.concatenate([[0], np.cumsum(cells_per_level)[:-1]]).astype(np.int64)
    inv_width = 1.0 / width
    keys = _kernels.cell_keys(x, level_of, inv_width, ncell, level_offset)
    order, cell_start = _kernels.counting_sort(keys, int(cells_per_level.sum()))
    return order, cell_start, (level_of, inv_width, ncell, level_offset, level_rmax)


def _as_arrays(x, radius, box, periodic):
    return (np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(radius, dtype=float),
            np.asarray(box, dtype=float), np.asarray(periodic, dtype=np.bool_))


def spatial_order(x, radius, box, periodic, skin, grid="hierarchical", ratio=2.0):
    """Permutation that sorts spheres by grid level and cell, so that spheres close in
    space are close in memory (the force and search loops then hit the cache)."""
    x, radius, box, periodic = _as_arrays(x, radius, box, periodic)
    return _cell_order(x, radius, box, periodic, skin, grid, ratio)[0]


def build(x, radius, box, periodic, skin, grid="hierarchical", ratio=2.0,
          capacity_hint=None) -> NeighbourList:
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
    """
    x, radius, box, periodic = _as_arrays(x, radius, box, periodic)
    order, cell_start, (level_of, inv_width, ncell, level_offset, level_rmax) = _cell_order(
        x, radius, box, periodic, skin, grid, ratio)
    n = x.shape[0]
    counts = np.zeros(n, dtype=np.int64)
    args = (x, radius, level_of, inv_width, ncell, level_offset, level_rmax, box, periodic,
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
    start, nbr = _kernels.full_lists(slots, slot_start, counts, level_of)
    return NeighbourList(start=start, nbr=nbr, x_build=x.copy(), r_build=radius.copy(),
                         skin=float(skin), n_levels=int(np.count_nonzero(level_rmax)),
                         own_counts=counts)
