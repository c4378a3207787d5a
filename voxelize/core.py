"""Voxelizing a sphere packing: labels, partial volumes, and the rasterizer they share."""
from __future__ import annotations

import numpy as np

from pipeline_common import ConfigError, check_memory

from . import _kernels
from .grid import Grid, bin_spheres, make_grid, sphere_images, validate_spheres

#: Default edge (voxels) of the blocks the spheres are binned into; blocks are rasterized
#: in parallel and each touches only its own spheres. Measured on the two-decade packing
#: (h = 0.5 µm): 128 rasterizes 12-15 % faster per CPU second than 64 (fewer spheres cut at
#: block faces), 256 a little faster still but with too few blocks for small images.
DEFAULT_BLOCK_SIZE = 128

#: Bytes of sphere-image and binning data per sphere image, for memory estimates
#: (5 arrays of the images, 2 index ranges, about 4 bin entries).
BYTES_PER_IMAGE = 5 * 8 + 2 * 24 + 4 * 8


class Rasterizer:
    """Sphere images binned into the blocks of one grid; rasterizes any box of voxels.

    Parameters
    ----------
    grid : Grid
        The voxel grid.
    images : SphereImages
        Spheres and periodic copies reaching the grid, in rasterization order.
    block_size : int
        Edge of the binning blocks in voxels.
    """

    def __init__(self, grid: Grid, images, block_size: int = DEFAULT_BLOCK_SIZE):
        self.grid = grid
        self.images = images
        self.block_size = int(block_size)
        self._shape = np.asarray(grid.shape, np.int64)
        self._origin = np.asarray(grid.origin, float)
        self._nblocks = -(-self._shape // self.block_size)
        self._start, self._items = bin_spheres(images, self._origin, np.full(3, grid.voxel_size),
                                               self._shape, np.full(3, self.block_size, np.int64))

    @property
    def bin_entries(self) -> int:
        """Total number of (block, sphere image) pairs: the work of the binning."""
        return int(self._items.size)

    def labels(self, lo, hi, out=None, count=True):
        """Labels of the voxel index box ``[lo, hi)``.

        Parameters
        ----------
        lo, hi : sequence of 3 int
            Index box, inside the grid.
        out : ndarray of uint8, optional
            Where to write (shape ``hi - lo``, C-contiguous); allocated if omitted.
        count : bool
            Count the solid voxels (one more pass over the box); if False, ``solid`` is None.

        Returns
        -------
        labels : ndarray of uint8
        solid : int or None
            Number of solid voxels in the box.
        """
        lo = np.asarray(lo, np.int64)
        hi = np.asarray(hi, np.int64)
        if out is None:
            out = np.empty(tuple(hi - lo), np.uint8)
        elif not out.flags.c_contiguous:
            raise ValueError("Rasterizer.labels: out must be C-contiguous")
        first = lo // self.block_size
        last = (hi - 1) // self.block_size
        bi, bj, bk = np.meshgrid(*(np.arange(a, b + 1) for a, b in zip(first, last)),
                                 indexing="ij")
        block_ids = ((bi * self._nblocks[1] + bj) * self._nblocks[2] + bk).ravel()
        img = self.images
        out.fill(0)
        _kernels.rasterize_box(out, lo, block_ids, self.block_size, self._nblocks, self._shape,
                               self._start, self._items, img.cx, img.cy, img.cz, img.radius,
                               img.label, self._origin, self.grid.voxel_size)
        return out, int(np.count_nonzero(out)) if count else None


def prepare(center, radius, box, voxel_size, *, types=None, periodic=True, region=None,
            block_size=DEFAULT_BLOCK_SIZE, subsamples=1, held_bytes_per_voxel=0,
            held_what="", held_advice="") -> Rasterizer:
    """Validate the inputs, build the grid and bin the sphere images (no voxels yet).

    With ``subsamples > 1`` the rasterizer works on the grid refined that many times per
    axis. Before binning, the memory of the binning and of ``held_bytes_per_voxel`` per
    (unrefined) voxel that the caller will hold is checked against what is available.
    """
    center, radius, labels = validate_spheres(center, radius, types)
    if isinstance(block_size, bool) or not isinstance(block_size, (int, np.integer)) \
            or block_size < 1:
        raise ConfigError("voxelize.block_size", block_size, "a positive number of voxels")
    grid = make_grid(box, voxel_size, periodic, region)
    lo, hi = grid.origin, grid.origin + grid.extent
    images = sphere_images(center, radius, labels, box, periodic, lo, hi)
    sampled = grid.refined(subsamples) if subsamples > 1 else grid
    blocks = np.prod(-(-np.asarray(sampled.shape, np.int64) // block_size), dtype=float)
    binning = BYTES_PER_IMAGE * max(len(images), len(radius)) + 3 * 8 * blocks
    if held_bytes_per_voxel:
        check_memory(binning + held_bytes_per_voxel * float(grid.size), held_what, held_advice)
    check_memory(binning, f"binning {len(images)} sphere images into {blocks:.3g} blocks",
                 "raise voxelize.block_size or voxelize a smaller region (--region)")
    return Rasterizer(sampled, images, block_size)


def voxelize(center, radius, box, voxel_size, *, types=None, periodic=True, region=None):
    """Label image of a sphere packing: a voxel is solid when its centre is inside a sphere.

    Parameters
    ----------
    center : array_like, shape (N, 3)
        Sphere centres in µm (they may lie outside the box; periodic axes wrap them).
    radius : array_like, shape (N,)
        Radii in µm.
    box : array_like, shape (3,)
        Box edge lengths in µm; the box is ``[0, box)``.
    voxel_size : float
        Voxel edge h in µm.
    types : array_like of int, shape (N,), optional
        Type index of each sphere, 0..254 (default all 0).
    periodic : bool or sequence of 3 bool
        Periodicity of the packing per axis; periodic copies of the spheres are honoured.
    region : sequence of 6 float, optional
        ``(x0, y0, z0, x1, y1, z1)`` in µm, the sub-box to image (default the box). Along a
        periodic axis it may cross the boundary (e.g. ``x0 < 0``).

    Returns
    -------
    ndarray of uint8, shape (nx, ny, nz)
        0 = pore, ``1 + t`` = solid of type t. Voxel (i, j, k) has its centre at
        ``lo + (i + ½, j + ½, k + ½)·h``, ``lo`` the region's lower corner. Where spheres of
        different types overlap, the lowest type index wins.

    Raises
    ------
    pipeline_common.ConfigError
        On invalid spheres, box, voxel size or region.
    pipeline_common.ResourceError
        If the image does not fit in memory (use :func:`voxelize.voxelize_to_file`).
    """
    rasterizer = prepare(center, radius, box, voxel_size, types=types, periodic=periodic,
                         region=region, held_bytes_per_voxel=1, held_what="an in-memory image",
                         held_advice="write it blockwise instead (voxelize.voxelize_to_file "
                         "or python -m voxelize), or choose a larger voxel size or a "
                         "smaller region")
    labels, _ = rasterizer.labels((0, 0, 0), rasterizer.grid.shape, count=False)
    return labels


def fraction_of_box(fine: Rasterizer, subsamples: int, lo, hi, out=None):
    """Solid fraction per voxel of the index box ``[lo, hi)`` from a refined rasterizer.

    Each voxel is sampled at the centres of its ``subsamples³`` sub-voxels.

    Returns
    -------
    fraction : ndarray of float32, shape ``hi - lo``
    solid_subsamples : int
        Number of solid sub-samples in the box.
    """
    s = int(subsamples)
    lo = np.asarray(lo, np.int64)
    hi = np.asarray(hi, np.int64)
    shape = tuple(int(n) for n in hi - lo)
    fine_labels, solid = fine.labels(lo * s, hi * s)
    blocks = (fine_labels != 0).reshape(shape[0], s, shape[1], s, shape[2], s)
    counts = blocks.sum(axis=(1, 3, 5), dtype=np.uint32)
    if out is None:
        out = np.empty(shape, np.float32)
    np.multiply(counts, np.float32(1.0 / s**3), out=out, casting="unsafe")
    return out, solid


def slab_thickness(bytes_per_slab_voxel: int, budget_bytes: float, n: int) -> int:
    """How many x-slabs of ``bytes_per_slab_voxel`` bytes fit in ``budget_bytes`` (≥ 1, ≤ n)."""
    return int(min(n, max(1, budget_bytes // max(bytes_per_slab_voxel, 1))))


def partial_volume(center, radius, box, voxel_size, *, subsamples=4, periodic=True,
                   region=None, work_bytes=256 * 2**20):
    """Solid volume fraction of every voxel, by sub-sampling.

    Each voxel is sampled at the centres of ``subsamples³`` sub-voxels with the same inside
    test as :func:`voxelize`; the fraction is the solid share of them, so overlaps count
    once. The image is built in x-slabs so that the sub-sampled labels never need more than
    about ``work_bytes`` at a time.

    Parameters
    ----------
    center, radius, box, voxel_size, periodic, region
        As for :func:`voxelize`.
    subsamples : int
        Sub-samples per voxel edge (≥ 1); ``1`` is the voxel-centre test.
    work_bytes : int
        Memory for the sub-sampled labels of one slab.

    Returns
    -------
    ndarray of float32, shape (nx, ny, nz)
        Values ``0, 1/s³, ..., 1``.
    """
    if not isinstance(subsamples, (int, np.integer)) or subsamples < 1:
        raise ConfigError("voxelize.subsamples", subsamples, "an integer >= 1")
    fine = prepare(center, radius, box, voxel_size, periodic=periodic, region=region,
                   subsamples=int(subsamples), held_bytes_per_voxel=4,
                   held_what="an in-memory partial-volume image",
                   held_advice="write it blockwise (voxelize.voxelize_to_file with "
                   "partial_volume=True), or choose a larger voxel size, a smaller region or "
                   "fewer subsamples")
    shape = tuple(n // subsamples for n in fine.grid.shape)
    out = np.empty(shape, np.float32)
    per_slab = subsamples**3 * shape[1] * shape[2] * 2
    step = slab_thickness(per_slab, work_bytes, shape[0])
    for i0 in range(0, shape[0], step):
        i1 = min(i0 + step, shape[0])
        fraction_of_box(fine, subsamples, (i0, 0, 0), (i1, shape[1], shape[2]), out=out[i0:i1])
    return out
