"""Pore size distribution: local thickness (largest inscribed sphere) and the continuous PSD.

The Euclidean distance transform is exact and separable, in integers (squared distances,
:func:`analysis._kernels_thickness.squared_distance_to_solid`); its float32 square roots
are the ``edt`` package's output bit for bit. Local thickness is exact, not binned: the
ball of each pore voxel c has radius dt(c) (distance to the nearest solid voxel centre) and
holds the voxels x with |x − c| < dt(c); the local thickness at x is the largest dt(c) over
the balls containing x (Hildebrand & Rüegsegger 1997). Balls contained in a neighbour's ball
are dropped first (distance ridge), the rest are painted slab-parallel.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline_common import check_memory

from . import _kernels, _kernels_thickness
from .validation import as_mask, as_periodic, check_voxel_size


@dataclass(frozen=True)
class PoreSizeDistribution:
    """Local thickness and the pore size distributions derived from it.

    Attributes
    ----------
    local_thickness : ndarray of float32, shape (nx, ny, nz)
        Radius (µm) of the largest inscribed ball containing each pore voxel; 0 in solid.
    distance : ndarray of float32, shape (nx, ny, nz)
        Distance (µm) from each pore voxel centre to the nearest solid voxel centre.
    radius_edges : ndarray, shape (b + 1,)
        Radius bin edges, µm.
    volume_fraction : ndarray, shape (b,)
        Share of the pore volume whose local thickness falls in each bin (sums to 1).
    cumulative : ndarray, shape (b + 1,)
        Continuous PSD (Münch & Holzer 2008): share of the pore volume with local
        thickness >= each edge.
    distance_fraction : ndarray, shape (b,)
        Share of the pore volume whose distance to the solid falls in each bin.
    """

    local_thickness: np.ndarray
    distance: np.ndarray
    radius_edges: np.ndarray
    volume_fraction: np.ndarray
    cumulative: np.ndarray
    distance_fraction: np.ndarray

    def quantile(self, q: float) -> float:
        """Radius (µm) below which a share ``q`` of the pore volume's local thickness lies."""
        values = self.local_thickness[self.local_thickness > 0]
        return float(np.quantile(values, q)) if values.size else float("nan")

    @property
    def mean_radius(self) -> float:
        """Pore-volume-weighted mean local thickness (radius), µm."""
        values = self.local_thickness[self.local_thickness > 0]
        return float(values.mean(dtype=np.float64)) if values.size else float("nan")

    @property
    def max_radius(self) -> float:
        """Radius of the largest inscribed ball, µm."""
        return float(self.distance.max()) if self.distance.size else 0.0

    @property
    def mean_distance(self) -> float:
        """Mean distance from a pore voxel to the nearest solid voxel, µm."""
        in_pore = self.distance[self.distance > 0]
        return float(in_pore.mean(dtype=np.float64)) if in_pore.size else 0.0


@dataclass(frozen=True)
class PoreSizeTables:
    """The pore size distribution without its fields: each distinct value and its voxels.

    What the blockwise analysis returns in place of :class:`PoreSizeDistribution`
    (:func:`analysis.blockwise.blockwise_psd`); the same distributions and statistics.

    Attributes
    ----------
    radius_edges, volume_fraction, cumulative, distance_fraction
        As in :class:`PoreSizeDistribution`.
    thickness_values : ndarray of float32, shape (m,)
        The distinct local thickness values of pore voxels (µm), increasing.
    thickness_counts : ndarray of int64, shape (m,)
        Pore voxels with each value.
    distance_values, distance_counts
        The same for the distance to the solid.
    """

    radius_edges: np.ndarray
    volume_fraction: np.ndarray
    cumulative: np.ndarray
    distance_fraction: np.ndarray
    thickness_values: np.ndarray
    thickness_counts: np.ndarray
    distance_values: np.ndarray
    distance_counts: np.ndarray

    def quantile(self, q: float) -> float:
        """As :meth:`PoreSizeDistribution.quantile`: ``np.quantile`` ('linear') of the
        values, evaluated from the two order statistics it interpolates between."""
        n = int(self.thickness_counts.sum())
        if n == 0:
            return float("nan")
        virtual = (n - 1) * q
        lower = int(np.floor(virtual))
        ends = np.searchsorted(np.cumsum(self.thickness_counts), [lower, min(lower + 1, n - 1)],
                               side="right")
        pair = self.thickness_values[ends]
        return float(np.quantile(pair, virtual - lower))

    @property
    def mean_radius(self) -> float:
        """Pore-volume-weighted mean local thickness (radius), µm."""
        return _table_mean(self.thickness_values, self.thickness_counts, float("nan"))

    @property
    def max_radius(self) -> float:
        """Radius of the largest inscribed ball, µm."""
        return float(self.distance_values[-1]) if self.distance_values.size else 0.0

    @property
    def mean_distance(self) -> float:
        """Mean distance from a pore voxel to the nearest solid voxel, µm."""
        return _table_mean(self.distance_values, self.distance_counts, 0.0)


def _table_mean(values, counts, empty) -> float:
    n = int(counts.sum())
    return float(counts @ values.astype(np.float64) / n) if n else empty


def radius_bin_edges(r_top: float, bins) -> np.ndarray:
    """Radius bin edges (µm): ``bins`` linear bins from 0 to just above ``r_top``, or
    ``bins`` itself as explicit edges."""
    if np.ndim(bins) == 0:
        if int(bins) < 1:
            raise ValueError(f"bins: got {bins!r}; allowed: a positive integer or bin edges")
        return np.linspace(0.0, r_top * (1 + 1e-6) + 1e-12, int(bins) + 1)
    edges = np.asarray(bins, dtype=float)
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
        raise ValueError(f"bins: got {bins!r}; allowed: increasing bin edges")
    return edges


def volume_shares(lt_hist, dt_hist, n_pore) -> dict:
    """``volume_fraction``, ``cumulative`` and ``distance_fraction`` from the histograms
    of local thickness and distance over ``n_pore`` pore voxels."""
    n_pore = max(int(n_pore), 1)
    cumulative = np.concatenate([np.cumsum(lt_hist[::-1])[::-1], [0.0]]) / n_pore
    return {"volume_fraction": lt_hist / n_pore, "cumulative": cumulative,
            "distance_fraction": dt_hist / n_pore}


def psd_memory_bytes(shape) -> int:
    """Peak bytes of :func:`pore_size_distribution` for an image of ``shape``.

    20 bytes per voxel, measured (benchmarks/analysis_memory.py on a periodic 192³ Boolean
    model, with the float32 transform of the ``edt`` package that gives the same values).
    The peak is the periodic distance transform (wrap-padded mask and int32 squared
    transform of the padded image, then the cropped copy and its float32 roots); afterwards
    the float32 distance, the int32 squared radii and the ridge centres (4 int32 each), then
    the float32 painted field.
    """
    return int(np.prod(shape)) * 20


def distance_transform(pore, periodic=False) -> np.ndarray:
    """Distance (voxels, float32) from each pore voxel centre to the nearest solid centre.

    Along a periodic axis the image is padded by wrap-around with the largest distance the
    non-periodic transform finds (an upper bound of the periodic one), which makes the
    result exact; along the other axes the outside is not solid.
    """
    pore = as_mask(pore, "pore")
    dist_sq = squared_distance(pore, as_periodic(periodic))
    return _kernels_thickness.root_float32(dist_sq, _kernels._n_chunks(pore.shape[0]))


def squared_distance(pore, periodic) -> np.ndarray:
    """Squared distance (voxels², int32) of :func:`distance_transform` (its square roots,
    in float32, are that distance).

    Parameters
    ----------
    pore : ndarray of bool, shape (nx, ny, nz)
        True in pore space; at least one voxel False.
    periodic : ndarray of bool, shape (3,)
        Periodic axes.
    """
    if pore.all():
        raise ValueError("pore: the image has no solid voxel; distances to the solid are "
                         "undefined")
    dist_sq = _kernels_thickness.squared_distance_to_solid(pore,
                                                           _kernels._n_chunks(pore.shape[0]))
    if not periodic.any() or not pore.any():
        return dist_sq
    width = int(np.ceil(np.sqrt(np.float32(dist_sq.max())))) + 1
    del dist_sq                                # the padded transform replaces it
    pad = [(min(width, n), min(width, n)) if p else (0, 0) for n, p in zip(pore.shape, periodic)]
    padded = np.pad(pore, pad, mode="wrap")
    dist_sq = _kernels_thickness.squared_distance_to_solid(
        padded, _kernels._n_chunks(padded.shape[0]))
    core = tuple(slice(lo, lo + n) for (lo, _), n in zip(pad, pore.shape))
    return np.ascontiguousarray(dist_sq[core])


def local_thickness(pore, voxel_size=1.0, periodic=False, distance=None, integer_radii=False,
                    painter="auto") -> np.ndarray:
    """Radius (µm) of the largest inscribed ball containing each pore voxel (0 in solid).

    Parameters
    ----------
    pore : ndarray of bool, shape (nx, ny, nz)
        True in pore space.
    voxel_size : float
        h in µm.
    periodic : bool or sequence of 3 bool
        Balls wrap around periodic axes (and the distances are periodic).
    distance : ndarray, optional
        Precomputed :func:`distance_transform` (voxels) of the same image.
    integer_radii : bool
        Round each ball's radius down to whole voxels first, as PoreSpy 3.2's
        ``local_thickness`` (method 'bf') does; default False: the exact radii.
    painter : str
        How the ridge's balls are painted, the same output either way: ``"auto"`` (the
        cheaper for their radii, :func:`painter_for`), ``"maximum"`` or ``"descending"``.

    Returns
    -------
    ndarray of float32
    """
    pore = as_mask(pore, "pore")
    h = check_voxel_size(voxel_size)
    periodic = as_periodic(periodic)
    if painter not in PAINTERS:
        raise ValueError(f"painter: got {painter!r}, expected one of {', '.join(PAINTERS)}")
    chunks = _kernels._n_chunks(pore.shape[0])
    if distance is None:
        dist_sq = _kernels_thickness.squared_radii_in_place(
            squared_distance(pore, periodic), bool(integer_radii), chunks)
    else:
        dist_sq = _kernels_thickness.squared_radii(distance, bool(integer_radii), chunks)
    return thickness_from_squared_radii(dist_sq, h, periodic, painter)


def distance_ridge(pore, periodic=False) -> tuple[np.ndarray, np.ndarray]:
    """The balls :func:`local_thickness` paints: each pore voxel's largest inscribed ball
    (exact radius) that no neighbour's ball contains.

    Parameters
    ----------
    pore : ndarray of bool, shape (nx, ny, nz)
        True in pore space.
    periodic : bool or sequence of 3 bool

    Returns
    -------
    centres : ndarray of int32, shape (m, 3)
        Voxel indices, in C order.
    radius_sq : ndarray of int32, shape (m,)
        Squared radii (voxels²).
    """
    pore = as_mask(pore, "pore")
    periodic = as_periodic(periodic)
    chunks = _kernels._n_chunks(pore.shape[0])
    dist_sq = _kernels_thickness.squared_radii_in_place(squared_distance(pore, periodic),
                                                        False, chunks)
    return _kernels_thickness.distance_ridge(dist_sq, periodic, chunks)


#: The painters of :func:`local_thickness` (``auto``: :func:`painter_for` picks).
PAINTERS = ("auto", "maximum", "descending")


def thickness_from_squared_radii(dist_sq, voxel_size, periodic, painter="auto") -> np.ndarray:
    """Local thickness (float32, µm) from the squared ball radius of each voxel.

    The ridge's balls are painted by ``painter`` (:data:`PAINTERS`; ``auto``: the one
    :func:`painter_for` picks for their radii); both give the same output.

    Parameters
    ----------
    dist_sq : ndarray of int32, shape (nx, ny, nz)
        Squared radius (voxels²) of each pore voxel's ball, 0 in solid.
    voxel_size : float
        h in µm.
    periodic : ndarray of bool, shape (3,)
        Balls wrap around periodic axes.
    painter : str
    """
    chunks = _kernels._n_chunks(dist_sq.shape[0])
    centres, radius_sq = _kernels_thickness.distance_ridge(dist_sq, periodic, chunks)
    if painter == "auto":
        painter = painter_for(radius_sq, dist_sq.size)
    if painter == "maximum":
        return _kernels_thickness.paint_balls(dist_sq.shape, centres, radius_sq, voxel_size,
                                              periodic, chunks)
    order = np.lexsort((centres[:, 2], centres[:, 1], centres[:, 0], -radius_sq))
    return _kernels_thickness.paint_balls_descending(
        dist_sq.shape, np.ascontiguousarray(centres[order]),
        np.ascontiguousarray(radius_sq[order]), voxel_size, periodic, chunks)


#: A pointer lookup per ball row costs about this many voxel writes of the maximum painting
#: (:func:`painter_for`): the break-even of ``benchmarks/analysis_thickness_painters.py``
#: on Boolean models, between 11.7 (the maximum painting 1.19× faster) and 17.4 (the
#: descending one 1.17× faster).
ROW_COST = 14.0


def painter_for(radius_sq, n_voxels) -> str:
    """Which painter is cheaper for ridge balls of squared radii ``radius_sq`` on an image of
    ``n_voxels``: ``"maximum"`` (:func:`analysis._kernels_thickness.paint_balls`, every
    ball's voxels written, about Σ 4/3 π r³) or ``"descending"``
    (:func:`analysis._kernels_thickness.paint_balls_descending`, a lookup per ball row,
    about Σ π r², each costing :data:`ROW_COST` writes, plus the pointers of every voxel;
    4 more bytes per voxel)."""
    writes, lookups = painting_costs(radius_sq, n_voxels)
    return "descending" if writes > ROW_COST * lookups else "maximum"


def painting_costs(radius_sq, n_voxels) -> tuple[float, float]:
    """The two painters' estimated work for ridge balls of squared radii ``radius_sq``:
    voxel writes Σ 4/3 π r³ (maximum painting) and row lookups Σ π r² + ``n_voxels`` /
    :data:`ROW_COST` (descending painting, its pointers included)."""
    r2 = np.asarray(radius_sq, dtype=np.float64)
    return (float(np.sum(4.0 / 3.0 * np.pi * r2 ** 1.5)),
            float(np.sum(np.pi * r2)) + n_voxels / ROW_COST)


def pore_size_distribution(pore, voxel_size=1.0, periodic=False, bins=50
                           ) -> PoreSizeDistribution:
    """Local thickness and the continuous pore size distribution of the pore phase.

    Parameters
    ----------
    pore : ndarray of bool, shape (nx, ny, nz)
        True in pore space.
    voxel_size : float
        h in µm.
    periodic : bool or sequence of 3 bool
        Periodic axes wrap around (distances and balls).
    bins : int or array_like
        Number of linear radius bins from 0 to the largest radius, or the bin edges (µm).

    Returns
    -------
    PoreSizeDistribution
    """
    pore = as_mask(pore, "pore")
    h = check_voxel_size(voxel_size)
    periodic = as_periodic(periodic)
    check_memory(psd_memory_bytes(pore.shape), "local thickness",
                 "analyse a sub-volume or drop 'psd' from analysis.measures")
    distance = distance_transform(pore, periodic)
    thickness = local_thickness(pore, h, periodic, distance=distance)
    distance *= h
    r_top = float(distance.max()) if pore.any() else h
    edges = radius_bin_edges(r_top, bins)
    in_pore = thickness > 0
    lt_hist = np.histogram(thickness[in_pore], bins=edges)[0].astype(float)
    dt_hist = np.histogram(distance[in_pore], bins=edges)[0].astype(float)
    return PoreSizeDistribution(local_thickness=thickness, distance=distance,
                                radius_edges=edges,
                                **volume_shares(lt_hist, dt_hist, in_pore.sum()))
