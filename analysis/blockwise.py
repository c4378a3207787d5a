"""The analysis out of core: every measure from an image read block by block.

Each measure reads the image one block at a time (:mod:`analysis.blocks`), with the halo
it needs, and accumulates what the in-memory measure computes over the whole image; the
results are the in-memory ones (docs/analysis.md, "Out of core", says how exactly each):

* porosity and profiles: voxel counts per slice;
* Minkowski functionals: the 2x2x2 configuration histogram, a sum over blocks whose boxes
  reach one voxel further up (the cells that start in the block);
* per-type statistics: label pair counts along the 13 directions, for the points in the
  block, read with a one-voxel halo;
* chords and lineal path: per axis, each column of blocks along it, in order, so the
  run open at a block's face goes on into the next block; one state per line;
* connectivity: ``scipy.ndimage.label`` per block; clusters that touch a block face enter
  a union-find (with periodic offsets, as the in-memory one) that joins them across the
  faces; the others are complete within their block;
* S2: exact pair counts per lag, a float64 FFT cross-correlation of each block with its
  box extended by r_max, rounded to integers and summed;
* local thickness and PSD: the distance transform of a box with a halo that contains the
  nearest solid voxel (grown until it does), then balls painted on a box with a halo of
  the largest inscribed radius; histograms and value tables summed over blocks.

:func:`analyse_image_file` chooses between this and the in-memory analysis from the
``memory`` budget of the config (``blockwise: true`` forces it). Under MPI the ranks share
the blocks of every measure (``comm``) and get the same result as one process.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import scipy.fft
from scipy import ndimage

from pipeline_common import (
    ConfigError,
    ProgressLine,
    ResourceError,
    available_memory_bytes,
    check_memory,
    file_sha256,
    mpi_world,
)
from voxelize.io import read_image, read_image_header

from . import _kernels, _kernels_blockwise, _kernels_thickness
from .blockresume import MeasureCheckpoint, blocks_path
from .blocks import FileSource
from .checkpoint import (
    analyse_resumable,
    load_measure,
    partial_folder,
    run_key,
    save_measure,
    say_if_other_code,
)
from .chords import chords_from_histograms
from .config import AnalysisConfig
from .core import AnalysisResult, memory_estimate
from .correlation import s2_from_correlation, s2_lags
from .minkowski import minkowski_from_histogram
from .poresize import (
    PoreSizeTables,
    radius_bin_edges,
    squared_distance,
    thickness_from_squared_radii,
    volume_shares,
)
from .porosity import Connectivity, Porosity
from .types import lattice_directions, types_from_counts
from .validation import as_periodic, check_connectivity, check_voxel_size

_SMALLEST_EDGE = 8          # blocks below this edge are refused (halos would dominate)
_UNION_FIND_BYTES = 64      # per cluster touching a block face (parent, offset, flags, sums)
_FACE_LABEL_SHARE = 8       # the estimate assumes one such cluster per 8 face voxels
_S2_BYTES = 40              # per voxel of a block's FFT box (float64 fields, complex spectra)
_PSD_BYTES = 20             # per voxel of a block's distance box (as the in-memory 20 B)


# ---------------------------------------------------------------------------------------
# Memory: bytes per measure for a block edge, and the largest edge within the budget.
# ---------------------------------------------------------------------------------------
def _planes(shape) -> int:
    nx, ny, nz = shape
    return ny * nz + nx * nz + nx * ny


def _s2_halo(shape, config: AnalysisConfig, periodic, voxel_size) -> np.ndarray:
    lags = s2_lags(shape, periodic, voxel_size, config.s2_r_max, config.s2_bin_width)
    return np.maximum(lags.reach_lo, lags.reach_hi)


def _psd_bytes(edge, radius) -> int:
    """Peak bytes of the local-thickness pass in blocks of ``edge`` with the halo of a
    largest inscribed radius ``radius`` (voxels): box edge + 4 (ceil(radius) + 1)."""
    return int(_PSD_BYTES * float(edge + 4 * (int(np.ceil(radius)) + 1)) ** 3)


def measure_bytes(measure, edge, shape, config, periodic, voxel_size) -> int:
    """Peak bytes of one blockwise measure with cubic blocks of ``edge`` voxels (for
    ``psd``: its distance pass, with the smallest halo; the thickness pass sizes its blocks
    once the largest inscribed radius is known)."""
    return _work_bytes(measure, np.minimum(edge, shape).astype(np.int64), shape, config,
                       periodic, voxel_size)


def chunk_cache_bytes(budget) -> int:
    """The HDF5 chunk cache the blockwise reader gets out of ``budget``: 1/16, at most
    16 MiB."""
    return int(min(16 * 2**20, budget // 16))


def _work_bytes(measure, b, shape, config, periodic, voxel_size) -> int:
    n = int(np.prod(shape))
    if measure in ("porosity", "minkowski", "types"):   # box, read and masked in place
        return int(2 * np.prod(b + 2) + 8 * sum(shape))
    if measure == "chords":                     # + line states of one column of blocks
        return int(np.prod(b) + 18 * np.prod(np.sort(b)[1:]) + 48 * sum(shape))
    if measure == "connectivity":
        faces = 6 * n / max(int(b.min()), 1)
        return int(10 * np.prod(b) + 24 * _planes(shape)
                   + _UNION_FIND_BYTES * faces / _FACE_LABEL_SHARE)
    if measure == "s2":
        halo = _s2_halo(shape, config, periodic, voxel_size)
        return int(_S2_BYTES * np.prod(b + 2 * halo) + 8 * np.prod(2 * halo + 1))
    if measure == "psd":
        return _psd_bytes(int(b.max()), 0)
    raise ValueError(f"measure: got {measure!r}")


def block_edge(measure, shape, chunks, config, periodic, voxel_size, budget) -> int:
    """The block edge for ``measure``: ``config.block`` if set, else the largest multiple
    of the file's chunk edge (or, below one chunk, the largest edge >= 8) that fits.

    Raises
    ------
    pipeline_common.ResourceError
        If not even the smallest block fits the budget.
    """
    def need(edge):
        return chunk_cache_bytes(budget) + measure_bytes(measure, edge, shape, config,
                                                         periodic, voxel_size)

    if config.block is not None:
        edge = config.block
    else:
        chunk = max(min(chunks), 1)
        top = max(shape)
        candidates = list(range((top + chunk - 1) // chunk * chunk, chunk - 1, -chunk))
        candidates += list(range(min(chunk - 1, top), _SMALLEST_EDGE - 1, -1))
        edge = next((e for e in candidates if need(e) <= budget), candidates[-1])
    check_memory(need(edge), f"blockwise {measure} of a {tuple(shape)} image in blocks of "
                 f"{edge} voxels", "raise analysis.memory, or drop the measure (s2: lower "
                 "analysis.s2_r_max)", limit_bytes=budget)
    return int(edge)


def blockwise_estimate(shape, chunks, config: AnalysisConfig, periodic, voxel_size,
                       budget) -> dict[str, dict]:
    """Per configured measure: the block edge it will use and its peak bytes (work arrays
    and the HDF5 chunk cache).

    Raises
    ------
    pipeline_common.ResourceError
        If a measure does not fit the budget even in the smallest blocks.
    """
    out = {}
    for measure in config.measures:
        edge = block_edge(measure, shape, chunks, config, periodic, voxel_size, budget)
        out[measure] = {"block": edge, "bytes": chunk_cache_bytes(budget) + measure_bytes(
            measure, edge, shape, config, periodic, voxel_size)}
    return out


# ---------------------------------------------------------------------------------------
# Sharing the blocks between MPI ranks (comm None: one process does all) for chords and
# connectivity; the other measures share them through their passes (analysis.blockresume).
# ---------------------------------------------------------------------------------------
def _share(items, comm) -> list:
    """This rank's items: every size-th, from its rank on."""
    items = list(items)
    return items if comm is None else items[comm.rank::comm.size]


def _total(value, comm):
    """The sum of ``value`` (an array or number) over the ranks."""
    return value if comm is None else comm.allreduce(value)


# ---------------------------------------------------------------------------------------
# The measures.
# ---------------------------------------------------------------------------------------
def _plan(block) -> dict:
    """How a pass cuts the image (the JSON a checkpoint must match)."""
    return {"block": np.broadcast_to(np.asarray(block, dtype=np.int64), (3,)).tolist()}


def blockwise_porosity(source, block, comm=None, checkpoint=None) -> Porosity:
    """:func:`analysis.porosity.porosity` of ``source``, block by block (``comm``: the MPI
    communicator whose ranks share the blocks, as for every measure here; ``checkpoint``: a
    :class:`analysis.blockresume.MeasureCheckpoint` to save the blocks done in and resume
    from, as for every measure but chords and connectivity)."""
    nx, ny, nz = source.shape
    checkpoint = checkpoint or MeasureCheckpoint.none("porosity", comm)
    state = {axis: np.zeros(n, dtype=np.int64) for axis, n in zip("xyz", source.shape)}
    with checkpoint.blocks("blocks", source.blocks(block), _plan(block), state) as run:
        for lo, hi in run:
            count = run.state
            pore = source.read_pore(lo, hi, (False,) * 3)[0]
            count["x"][lo[0]:hi[0]] += np.count_nonzero(pore, axis=(1, 2))
            plane_yz = np.count_nonzero(pore, axis=0)
            count["y"][lo[1]:hi[1]] += plane_yz.sum(axis=1)
            count["z"][lo[2]:hi[2]] += plane_yz.sum(axis=0)
            del pore                            # before the next block is read
    count = [run.total[axis] for axis in "xyz"]
    total = int(count[0].sum())
    return Porosity(total=float(total / (nx * ny * nz)), profile_x=count[0] / (ny * nz),
                    profile_y=count[1] / (nx * nz), profile_z=count[2] / (nx * ny))


def blockwise_minkowski(source, block, connectivity=6, periodic=False, comm=None,
                        checkpoint=None):
    """:func:`analysis.minkowski.minkowski_functionals` of ``source``, block by block."""
    check_connectivity(connectivity)
    periodic = as_periodic(periodic)
    if any(n < 2 for n, p in zip(source.shape, periodic) if not p):
        raise ValueError(f"pore: a non-periodic axis needs at least 2 voxels, "
                         f"shape {source.shape}")
    checkpoint = checkpoint or MeasureCheckpoint.none("minkowski", comm)
    no_wrap = np.zeros(3, dtype=bool)
    state = {"histogram": np.zeros(256, dtype=np.int64)}
    with checkpoint.blocks("blocks", source.blocks(block), _plan(block), state) as run:
        for lo, hi in run:
            # the cells starting in the block: one voxel more upwards (wrapped or clipped)
            pore = source.read_pore(lo, hi, periodic, 0, 1)[0].view(np.uint8)
            run.state["histogram"] += _kernels.configuration_histogram(
                pore, no_wrap, _kernels._n_chunks(pore.shape[0]))
            del pore
    return minkowski_from_histogram(run.total["histogram"], source.voxel_size, connectivity)


def blockwise_types(source, block, periodic=False, comm=None, checkpoint=None):
    """:func:`analysis.types.type_statistics` of ``source``, block by block."""
    periodic = as_periodic(periodic)
    checkpoint = checkpoint or MeasureCheckpoint.none("types", comm)
    directions = lattice_directions()[0].astype(np.int64)
    n_labels = max(len(source.type_names) + 1, 2)
    state = {"pairs": np.zeros((len(directions), n_labels, n_labels), dtype=np.int64),
             "volume": np.zeros(n_labels, dtype=np.int64)}
    with checkpoint.blocks("blocks", source.blocks(block), _plan(block), state,
                           _summed_pairs) as run:
        for lo, hi in run:
            box, core = source.read_box(lo, hi, periodic, 1, 1)
            pairs, volume = _padded(run.state["pairs"], run.state["volume"],
                                    int(box.max()) + 1)
            n_labels = volume.size
            core_lo = np.array([s.start for s in core], dtype=np.int64)
            core_hi = np.array([s.stop for s in core], dtype=np.int64)
            pairs += _kernels_blockwise.pair_label_counts_core(
                box, n_labels, directions, core_lo, core_hi, _kernels._n_chunks(hi[0] - lo[0]))
            for plane in box[core]:             # plane by plane: no int64 copy of the box
                volume += np.bincount(plane.ravel(), minlength=n_labels)
            run.state = {"pairs": pairs, "volume": volume}
            del box
    return types_from_counts(run.total["pairs"], run.total["volume"], source.shape,
                             source.voxel_size, source.type_names, periodic)


def _summed_pairs(states) -> dict:
    """The label pair counts and volumes of the ranks' states, summed over the labels
    any of them saw."""
    n_labels = max(state["volume"].size for state in states)
    padded = [_padded(state["pairs"], state["volume"], n_labels) for state in states]
    return {"pairs": sum(pairs for pairs, _ in padded),
            "volume": sum(volume for _, volume in padded)}


def _padded(pairs, volume, n_labels):
    """Pair counts and label volumes grown with zeros to at least ``n_labels`` labels."""
    if n_labels <= volume.size:
        return pairs, volume
    grown = np.zeros((pairs.shape[0], n_labels, n_labels), dtype=np.int64)
    grown[:, :volume.size, :volume.size] = pairs
    return grown, np.concatenate([volume, np.zeros(n_labels - volume.size, np.int64)])


def blockwise_chords(source, block, periodic=False, comm=None) -> tuple:
    """:func:`analysis.chords.chord_length_distribution` along x, y and z of ``source``,
    block by block: for each axis, the columns of blocks along it, each column's blocks
    in order (one line state per line of the column)."""
    periodic = as_periodic(periodic)
    shape = source.shape
    blocks = source.blocks(block)
    out = []
    for axis in range(3):
        n = shape[axis]
        columns: dict[tuple, list] = {}
        for lo, hi in blocks:                       # C order: increasing along every axis
            key = tuple((lo[a], hi[a]) for a in range(3) if a != axis)
            columns.setdefault(key, []).append((lo, hi))
        interior = np.zeros((2, n + 1), np.int64)
        edge = np.zeros((2, n + 1), np.int64)
        full = np.zeros(2, np.int64)
        for key in _share(columns, comm):
            plane = tuple(b - a for a, b in key)
            run, first = np.zeros(plane, np.int64), np.zeros(plane, np.int64)
            run_phase, first_phase = np.zeros(plane, np.uint8), np.zeros(plane, np.uint8)
            for lo, hi in columns[key]:
                core = source.read_pore(lo, hi, periodic)[0].view(np.uint8)
                _kernels_blockwise.chord_stream(core, axis, lo[axis] == 0, run, run_phase,
                                                first, first_phase, interior,
                                                _kernels._n_chunks(plane[0]))
                del core
            _kernels_blockwise.chord_finish(run, run_phase, first, first_phase,
                                            bool(periodic[axis]), interior, edge, full)
        interior, edge, full = (_total(a, comm) for a in (interior, edge, full))
        out.append(chords_from_histograms(interior, edge, full, axis, n,
                                          int(np.prod(shape)) // n, source.voxel_size,
                                          bool(periodic[axis])))
    return tuple(out)


class _Clusters:
    """The clusters that touch a block face: a growing union-find with periodic offsets,
    voxel counts, first voxels and the image faces they touch."""

    def __init__(self, budget_bytes):
        self.size = 1                            # id 0: no cluster
        self.budget = budget_bytes
        self._grow(1024)

    FIELDS = ("parent", "offset", "wraps", "volume", "first", "low", "high")

    def _grow(self, capacity):
        old = getattr(self, "parent", None)
        fields = {"parent": np.arange(capacity, dtype=np.int64),
                  "offset": np.zeros((capacity, 3), np.int64),
                  "wraps": np.zeros((capacity, 3), bool),
                  "volume": np.zeros(capacity, np.int64), "first": np.zeros(capacity, np.int64),
                  "low": np.zeros((capacity, 3), bool), "high": np.zeros((capacity, 3), bool)}
        for name, array in fields.items():
            if old is not None:
                array[:self.size] = getattr(self, name)[:self.size]
            setattr(self, name, array)

    def add(self, volume, first, low, high) -> np.ndarray:
        """New ids for clusters with these voxel counts, first voxels and face flags."""
        count = volume.size
        if self.size + count > self.parent.size:
            capacity = max(2 * self.parent.size, self.size + count)
            check_memory(capacity * _UNION_FIND_BYTES, "the clusters that touch block faces",
                         "raise analysis.memory or analysis.block", limit_bytes=self.budget)
            self._grow(capacity)
        ids = np.arange(self.size, self.size + count)
        self.volume[ids], self.first[ids] = volume, first
        self.low[ids], self.high[ids] = low, high
        self.size += count
        return ids

    def trimmed(self) -> _Clusters:
        """Itself with the arrays cut to the ids in use (to send to another rank)."""
        for name in _Clusters.FIELDS:
            setattr(self, name, getattr(self, name)[:self.size].copy())
        return self

    def append(self, other: _Clusters, start: int) -> None:
        """Take over the clusters of ``other`` (another slab), its id i as ``start + i``."""
        ids = self.add(other.volume[1:other.size], other.first[1:other.size],
                       other.low[1:other.size], other.high[1:other.size])
        self.parent[ids] = other.parent[1:other.size] + start
        self.offset[ids] = other.offset[1:other.size]
        self.wraps[ids] = other.wraps[1:other.size]

    def join(self, hi, hi_origin, lo, lo_periodic, cut_shift, axes, reach):
        """Join across a cut (:func:`_kernels_blockwise.join_planes`)."""
        _kernels_blockwise.join_planes(
            self.parent, self.offset, self.wraps, np.ascontiguousarray(hi),
            np.asarray(hi_origin, np.int64), lo, np.asarray(lo_periodic, bool),
            np.asarray(cut_shift, np.int64), np.asarray(axes, np.int64), reach)


def blockwise_connectivity(source, block, connectivity=6, periodic=False, budget=None,
                           comm=None) -> Connectivity:
    """:func:`analysis.porosity.connected_porosity` of ``source``, block by block.

    Blocks are visited in C order. A cluster that touches no block face is complete in its
    block; the others get an id in a union-find, and every cut between two blocks (and the
    cut between the last and first plane of a periodic axis) is joined from the two planes
    of ids beside it: the previous x layer's last plane (whole y-z extent), the previous y
    row's last plane within the layer, the previous z block's last plane. Under MPI each
    rank takes a slab of x layers; rank 0 gathers the slabs' union-finds and joins the
    cuts between slabs.
    """
    check_connectivity(connectivity)
    periodic = as_periodic(periodic)
    budget = available_memory_bytes() if budget is None else budget
    edge_x = int(np.broadcast_to(np.asarray(block), (3,))[0])
    layers = list(range(0, source.shape[0], edge_x))
    mine = np.array_split(np.arange(len(layers)), 1 if comm is None else comm.size)[
        0 if comm is None else comm.rank]
    slab = (_label_slab(source, block, connectivity, periodic, budget,
                        [layers[i] for i in mine]) if mine.size else None)
    parts = [slab] if comm is None else comm.gather(slab, root=0)
    if comm is not None and comm.rank != 0:
        return comm.bcast(None, root=0)
    result = _join_slabs([part for part in parts if part is not None], connectivity, periodic,
                         budget, int(np.prod(source.shape)))
    return result if comm is None else comm.bcast(result, root=0)


def _label_slab(source, block, connectivity, periodic, budget, layers):
    """Label the x ``layers`` (block starts) of one slab and join the cuts inside it.

    Returns
    -------
    dict
        ``clusters`` (union-find), ``closed_volume``, ``closed_first`` (clusters inside a
        block), ``first_plane``, ``last_plane`` (ids on the slab's two x faces).
    """
    shape = np.array(source.shape, dtype=np.int64)
    nx, ny, nz = source.shape
    structure = ndimage.generate_binary_structure(3, 1 if connectivity == 6 else 3)
    reach = 0 if connectivity == 6 else 1
    edges = np.broadcast_to(np.asarray(block, dtype=np.int64), (3,))
    clusters = _Clusters(budget)
    closed_volume, closed_first = [], []
    py, pz = bool(periodic[1]), bool(periodic[2])
    x_prev, x_last = np.zeros((ny, nz), np.int64), np.zeros((ny, nz), np.int64)
    x_first = np.zeros((ny, nz), np.int64)
    for x0 in layers:
        x1 = min(x0 + edges[0], nx)
        y_prev, y_last = np.zeros((x1 - x0, nz), np.int64), np.zeros((x1 - x0, nz), np.int64)
        y_first = np.zeros((x1 - x0, nz), np.int64)
        for y0 in range(0, ny, edges[1]):
            y1 = min(y0 + edges[1], ny)
            z_prev = z_first = None
            for z0 in range(0, nz, edges[2]):
                z1 = min(z0 + edges[2], nz)
                lo, hi = (x0, y0, z0), (x1, y1, z1)
                pore = source.read_pore(lo, hi, periodic)[0]
                labels, n_labels = ndimage.label(pore, structure=structure, output=np.int32)
                del pore
                volume, first = _kernels_blockwise.label_volume_first(
                    labels, n_labels, np.array(lo, np.int64), shape)
                faces = [labels[0], labels[-1], labels[:, 0], labels[:, -1],
                         labels[:, :, 0], labels[:, :, -1]]
                on_face = np.zeros(n_labels + 1, bool)
                for face in faces:
                    on_face[face.ravel()] = True
                on_face[0] = False
                flags = np.zeros((2, 3, n_labels + 1), bool)   # touches the image's faces
                for axis in range(3):
                    for side, at_edge in ((0, lo[axis] == 0), (1, hi[axis] == shape[axis])):
                        if at_edge:
                            flags[side, axis, faces[2 * axis + side].ravel()] = True
                touching = np.flatnonzero(on_face)
                inside = np.flatnonzero(~on_face[1:]) + 1
                closed_volume.append(volume[inside])
                closed_first.append(first[inside])
                gid = np.zeros(n_labels + 1, np.int64)
                gid[touching] = clusters.add(volume[touching], first[touching],
                                             flags[0][:, touching].T, flags[1][:, touching].T)
                low_x, high_x = gid[labels[0]], gid[labels[-1]]
                low_y, high_y = gid[labels[:, 0]], gid[labels[:, -1]]
                low_z, high_z = gid[labels[:, :, 0]], gid[labels[:, :, -1]]
                del labels
                if x0 > layers[0]:
                    clusters.join(low_x, (y0, z0), x_prev, (py, pz), (0, 0, 0), (0, 1, 2), reach)
                else:
                    x_first[y0:y1, z0:z1] = low_x
                x_last[y0:y1, z0:z1] = high_x
                if y0 > 0:
                    clusters.join(low_y, (0, z0), y_prev, (False, pz), (0, 0, 0), (1, 0, 2),
                                  reach)
                elif py:
                    y_first[:, z0:z1] = low_y
                y_last[:, z0:z1] = high_y
                if z0 > 0:
                    clusters.join(low_z, (0, 0), z_prev, (False, False), (0, 0, 0), (2, 0, 1),
                                  reach)
                else:
                    z_first = low_z
                z_prev = high_z
            if pz:
                clusters.join(z_first, (0, 0), z_prev, (False, False), (0, 0, -1), (2, 0, 1),
                              reach)
            y_prev, y_last = y_last, y_prev
        if py:
            clusters.join(y_first, (0, 0), y_prev, (False, pz), (0, -1, 0), (1, 0, 2), reach)
        x_prev, x_last = x_last, x_prev
    return {"clusters": clusters.trimmed(), "closed_volume": closed_volume,
            "closed_first": closed_first, "first_plane": x_first, "last_plane": x_prev}


def _join_slabs(slabs, connectivity, periodic, budget, n_voxels) -> Connectivity:
    """Join consecutive slabs (and, periodic in x, the last to the first) into the result."""
    reach = 0 if connectivity == 6 else 1
    py, pz = bool(periodic[1]), bool(periodic[2])
    clusters = _Clusters(budget)
    planes = []
    for slab in slabs:
        start = clusters.size - 1                # the slab's id i becomes start + i
        clusters.append(slab["clusters"], start)
        planes.append([np.where(slab[k] > 0, slab[k] + start, 0)
                       for k in ("first_plane", "last_plane")])
    for (_, last), (first, _) in zip(planes[:-1], planes[1:]):
        clusters.join(first, (0, 0), last, (py, pz), (0, 0, 0), (0, 1, 2), reach)
    if periodic[0]:
        clusters.join(planes[0][0], (0, 0), planes[-1][1], (py, pz), (-1, 0, 0), (0, 1, 2),
                      reach)
    return _clusters_result(clusters, [v for slab in slabs for v in slab["closed_volume"]],
                            [f for slab in slabs for f in slab["closed_first"]], periodic,
                            connectivity, n_voxels)


def _clusters_result(clusters, closed_volume, closed_first, periodic, connectivity, n_voxels
                     ) -> Connectivity:
    """The :class:`Connectivity` of the closed clusters and the union-find's roots."""
    n = clusters.size
    root = _kernels_blockwise.roots_of(clusters.parent[:n], clusters.offset[:n])
    volume = np.bincount(root[1:], weights=clusters.volume[1:n], minlength=n).astype(np.int64)
    first = np.full(n, np.iinfo(np.int64).max, np.int64)
    np.minimum.at(first, root[1:], clusters.first[1:n])
    low = np.zeros((n, 3), bool)
    high = np.zeros((n, 3), bool)
    np.logical_or.at(low, root[1:], clusters.low[1:n])
    np.logical_or.at(high, root[1:], clusters.high[1:n])
    roots = np.flatnonzero(root == np.arange(n))[1:]
    spanning = np.where(periodic, clusters.wraps[roots], low[roots] & high[roots])
    volumes = np.concatenate(closed_volume + [volume[roots]])
    firsts = np.concatenate(closed_first + [first[roots]])
    spans = np.concatenate([np.zeros((volumes.size - roots.size, 3), bool), spanning])
    order = np.lexsort((firsts, -volumes))
    return Connectivity(connectivity=int(connectivity), periodic=periodic,
                        cluster_volume=volumes[order], spanning=spans[order],
                        n_voxels=n_voxels)


def blockwise_s2(source, block, periodic=True, r_max=None, bin_width=None, bin_edges=None,
                 comm=None, checkpoint=None):
    """:func:`analysis.correlation.two_point_correlation` of ``source``, block by block.

    Each block (zero-padded by the halo) is cross-correlated with its box extended by the
    halo (the largest lag per axis) by a float64 FFT, which gives the exact pair counts of
    the lags from the block's voxels; rounded and summed, they are the image's. The
    in-memory S2 uses a float32 FFT of the whole image, so the two agree to its rounding.
    """
    periodic = as_periodic(periodic)
    h = check_voxel_size(source.voxel_size)
    lags = s2_lags(source.shape, periodic, h, r_max, bin_width)
    halo = np.maximum(lags.reach_lo, lags.reach_hi)
    window = tuple(int(n) for n in lags.reach_lo + lags.reach_hi + 1)   # lag d at d mod size
    lag_index = [np.arange(-lo, hi + 1) for lo, hi in zip(lags.reach_lo, lags.reach_hi)]
    at = np.ix_(*[d % w for d, w in zip(lag_index, window)])
    checkpoint = checkpoint or MeasureCheckpoint.none("s2", comm)
    state = {"counts": np.zeros(window, np.int64), "n_pore": 0}
    with checkpoint.blocks("blocks", source.blocks(block), _plan(block), state) as run:
        for lo, hi in run:
            _s2_block(source, lo, hi, periodic, halo, lag_index, at, run.state)
    return s2_from_correlation(run.total["counts"].astype(np.float64), lags,
                               float(run.total["n_pore"] / np.prod(source.shape)), bin_edges)


def _s2_block(source, lo, hi, periodic, halo, lag_index, at, state) -> None:
    """Add the exact pair counts of the lags from the voxels of block [lo, hi) to
    ``state["counts"]`` (at the window indices ``at``), its pore voxels to
    ``state["n_pore"]``."""
    pore, core = source.read_pore(lo, hi, periodic, halo, halo)
    size = tuple(int(b + 2 * g) for b, g in zip(np.subtract(hi, lo), halo))
    start = [c.start for c in core]                # where the box starts, from lo - halo
    offset = [int(g - s) for g, s in zip(halo, start)]
    centre = np.zeros(size)
    centre[tuple(slice(int(g), int(g) + b) for g, b in zip(halo, np.subtract(hi, lo)))] \
        = pore[core]
    state["n_pore"] += int(np.count_nonzero(pore[core]))
    centre_spectrum = np.conjugate(scipy.fft.rfftn(centre, workers=-1, overwrite_x=True))
    del centre
    extended = np.zeros(size)
    extended[tuple(slice(o, o + n) for o, n in zip(offset, pore.shape))] = pore
    del pore
    spectrum = scipy.fft.rfftn(extended, workers=-1, overwrite_x=True)
    del extended
    spectrum *= centre_spectrum
    del centre_spectrum
    corr = scipy.fft.irfftn(spectrum, s=size, workers=-1, overwrite_x=True)
    del spectrum
    pick = corr[np.ix_(*[d % s for d, s in zip(lag_index, size)])]
    del corr
    exact = np.rint(pick)
    if np.abs(pick - exact).max(initial=0.0) > 0.25:
        raise ArithmeticError(f"S2 block {lo}: FFT pair counts off by "
                              f"{np.abs(pick - exact).max():.3g} (expected < 0.25)")
    state["counts"][at] += exact.astype(np.int64)


def _merge_tables(tables) -> tuple[np.ndarray, np.ndarray]:
    """Merge (values, counts) tables into one with distinct increasing values."""
    if not tables:
        return np.zeros(0, np.float32), np.zeros(0, np.int64)
    values = np.concatenate([t[0] for t in tables])
    counts = np.concatenate([t[1] for t in tables])
    distinct, index = np.unique(values, return_inverse=True)
    return distinct, np.bincount(index, weights=counts, minlength=distinct.size).astype(np.int64)


def _no_table() -> dict:
    """An empty table of value -> count, as a pass state."""
    return {"values": np.zeros(0, np.float32), "counts": np.zeros(0, np.int64)}


def _merged_tables(states) -> dict:
    """The ranks' tables merged (:func:`_merge_tables`); of their other values (the
    largest distance, the halo reached) the largest."""
    values, counts = _merge_tables([(state["values"], state["counts"]) for state in states])
    return {**{name: max(state[name] for state in states) for name in states[0]
               if name not in ("values", "counts")}, "values": values, "counts": counts}


def _thickness_block(source, lo, hi, periodic, grow, h) -> np.ndarray:
    """The local thickness (µm) on block [lo, hi): the distances on its box with a halo
    of ``grow`` made exact by a distance transform of the box with halo ``2 grow``, the
    ridge and its balls painted on that box."""
    no_wrap = np.zeros(3, dtype=bool)
    pore, core = source.read_pore(lo, hi, periodic, 2 * grow, 2 * grow)
    dist_sq = squared_distance(pore, no_wrap)
    del pore
    inner = tuple(slice(max(c.start - grow, 0), min(c.stop + grow, n))
                  for c, n in zip(core, dist_sq.shape))
    dist_sq = np.ascontiguousarray(dist_sq[inner])
    _kernels_thickness.squared_radii_in_place(dist_sq, False, _kernels._n_chunks(dist_sq.shape[0]))
    painted = thickness_from_squared_radii(dist_sq, h, no_wrap)
    del dist_sq
    own = tuple(slice(c.start - i.start, c.stop - i.start) for c, i in zip(core, inner))
    return painted[own]


def _exact_distances(source, lo, hi, periodic, halo, budget):
    """The distance transform (voxels) on the block [lo, hi), from a box with a halo grown
    until every block voxel's nearest solid voxel lies inside it; a block whose box would
    not fit the budget is split in two along its longest edge, recursively.

    Returns
    -------
    distances : list of ndarray of float32
        The distances on the block, or on each of its parts.
    halo : int
        The last halo used (a start for the next block).
    """
    top = 2 * max(source.shape)
    while True:
        extent = np.subtract(hi, lo)
        size = [b + 2 * halo if p else min(b + 2 * halo, n)
                for b, n, p in zip(extent, source.shape, periodic)]
        need = chunk_cache_bytes(budget) + _PSD_BYTES * np.prod(size, dtype=float)
        if need > budget and extent.max() > 1:
            axis = int(np.argmax(extent))
            middle = lo[axis] + extent[axis] // 2
            first_hi = tuple(middle if a == axis else v for a, v in enumerate(hi))
            second_lo = tuple(middle if a == axis else v for a, v in enumerate(lo))
            first, halo = _exact_distances(source, lo, first_hi, periodic, halo, budget)
            second, halo = _exact_distances(source, second_lo, hi, periodic, halo, budget)
            return first + second, halo
        check_memory(need, f"the distance transform of "
                     f"a voxel with a halo of {halo} voxels", "raise analysis.memory",
                     limit_bytes=budget)
        pore, core = source.read_pore(lo, hi, periodic, halo, halo)
        if not pore.all():                 # else no distance is known yet: grow the halo
            dist_sq = np.ascontiguousarray(squared_distance(pore, np.zeros(3, dtype=bool))[core])
            del pore
            dist = _kernels_thickness.root_float32(dist_sq, _kernels._n_chunks(dist_sq.shape[0]))
            del dist_sq
            if dist.max() <= halo:
                return [dist], halo
            del dist
        if halo >= top:
            raise ValueError("pore: the image has no solid voxel; distances to the solid "
                             "are undefined")
        halo = min(2 * halo, top)


def blockwise_psd(source, block, periodic=False, bins=50, budget=None,
                  thickness_block=None, comm=None, checkpoint=None) -> PoreSizeTables:
    """:func:`analysis.poresize.pore_size_distribution` of ``source``, block by block.

    Two passes. (1) The distance to the solid of every block, from a box whose halo holds
    each voxel's nearest solid voxel (a value at most the halo is exact; the halo doubles
    until all are, and a block whose box outgrows the budget is split): the distance table
    and R, the largest inscribed radius. (2) Each block
    with a halo g = ceil(R) + 1, the distances on that box exact (transform of a box with
    halo 2g): the distance ridge and the balls painted on it, which give the block's local
    thickness. Every ball reaching the block has its centre within the box, so the values
    are the in-memory ones.

    Parameters
    ----------
    thickness_block : int, optional
        Block edge of pass (2); default: the largest that fits ``budget`` with its halo.

    Returns
    -------
    PoreSizeTables
    """
    periodic = as_periodic(periodic)
    h = check_voxel_size(source.voxel_size)
    budget = available_memory_bytes() if budget is None else budget
    checkpoint = checkpoint or MeasureCheckpoint.none("psd", comm)
    state = {**_no_table(), "radius": 0.0, "halo": 2}
    with checkpoint.blocks("distance", source.blocks(block), _plan(block), state,
                           _merged_tables) as run:
        for lo, hi in run:
            parts, run.state["halo"] = _exact_distances(source, lo, hi, periodic,
                                                         run.state["halo"], budget)
            tables = [(run.state["values"], run.state["counts"])]
            for dist in parts:
                run.state["radius"] = max(run.state["radius"], float(dist.max()))
                scaled = dist.copy()
                scaled *= h
                tables.append(np.unique(scaled[dist > 0], return_counts=True))
                del dist, scaled
            del parts
            run.state["values"], run.state["counts"] = _merge_tables(tables)
    distance_values, distance_counts = run.total["values"], run.total["counts"]
    radius = run.total["radius"]
    grow = int(np.ceil(radius)) + 1
    if radius == 0.0:                              # no pore voxel: nothing to paint
        thickness_block = ()
    else:
        if thickness_block is None:
            thickness_block = next((e for e in range(max(source.shape), _SMALLEST_EDGE - 1, -1)
                                    if chunk_cache_bytes(budget) + _psd_bytes(e, radius)
                                    <= budget), _SMALLEST_EDGE)
        check_memory(chunk_cache_bytes(budget) + _psd_bytes(thickness_block, radius),
                     f"local thickness in blocks of {thickness_block} voxels with a halo of "
                     f"{2 * grow} (largest inscribed radius {radius:.1f} voxels)",
                     "raise analysis.memory", limit_bytes=budget)
    blocks = source.blocks(thickness_block) if thickness_block else ()
    with checkpoint.blocks("thickness", blocks, {**_plan(thickness_block or 0), "grow": grow},
                           _no_table(), _merged_tables) as run:
        for lo, hi in run:
            thickness = _thickness_block(source, lo, hi, periodic, grow, h)
            run.state["values"], run.state["counts"] = _merge_tables(
                [(run.state["values"], run.state["counts"]),
                 np.unique(thickness[thickness > 0], return_counts=True)])
            del thickness
    thickness_values, thickness_counts = run.total["values"], run.total["counts"]
    edges = radius_bin_edges(float(distance_values[-1]) if distance_values.size else h, bins)
    lt_hist = np.histogram(thickness_values, bins=edges, weights=thickness_counts)[0]
    dt_hist = np.histogram(distance_values, bins=edges, weights=distance_counts)[0]
    return PoreSizeTables(radius_edges=edges,
                          **volume_shares(lt_hist, dt_hist, thickness_counts.sum()),
                          thickness_values=thickness_values, thickness_counts=thickness_counts,
                          distance_values=distance_values, distance_counts=distance_counts)


# ---------------------------------------------------------------------------------------
# Orchestration.
# ---------------------------------------------------------------------------------------
def analyse_blockwise(source, config: AnalysisConfig | None = None, *, progress=sys.stderr,
                      comm=None, output=None, fresh=False) -> AnalysisResult:
    """:func:`analysis.core.analyse` of an image read block by block.

    Parameters
    ----------
    source : analysis.blocks.FileSource or ArraySource
    config : AnalysisConfig, optional
        Its ``memory`` budget (per rank) sizes the blocks (``block`` fixes them).
    progress : file-like or None
    comm : mpi4py communicator, optional
        Its ranks share the blocks of every measure; all get the same result.
    output : path, optional
        The output the run will write. Given (with ``source.attrs["image_sha256"]``), each
        finished measure is saved beside it and a rerun reuses the measures a killed run
        finished, as :func:`analysis.checkpoint.analyse_resumable` does in memory (the same
        partial folder, a key of their own); the measures of :data:`RESUMABLE` also save
        the blocks they have done every ``config.checkpoint_seconds``, and a rerun goes on
        after them (:mod:`analysis.blockresume`).
    fresh : bool
        Ignore (and replace) saved measures and checkpoints.

    Raises
    ------
    pipeline_common.ResourceError
        Before any work, if a measure does not fit the budget in the smallest blocks.
    pipeline_common.ConfigError
        For ``save_fields: true`` (the fields would not fit in memory).
    """
    config = config or AnalysisConfig()
    if config.save_fields:
        raise ConfigError("analysis.save_fields", True,
                          "false when the image is analysed block by block")
    h = float(source.voxel_size)
    periodic = (np.asarray(source.periodic, dtype=bool) if config.periodic == "auto"
                else np.asarray(config.periodic, dtype=bool))
    budget = config.budget_bytes or available_memory_bytes()
    if comm is not None:                        # one plan for all ranks
        budget = comm.bcast(budget, root=0)
    plan = blockwise_estimate(source.shape, source.chunks, config, periodic, h, budget)
    runners = {                                 # (block edge, MeasureCheckpoint)
        "porosity": lambda b, c: blockwise_porosity(source, b, comm, c),
        "connectivity": lambda b, c: blockwise_connectivity(source, b, config.connectivity,
                                                            periodic, budget, comm),
        "minkowski": lambda b, c: blockwise_minkowski(source, b, config.connectivity,
                                                      periodic, comm, c),
        "s2": lambda b, c: blockwise_s2(source, b, periodic, config.s2_r_max,
                                        config.s2_bin_width, comm=comm, checkpoint=c),
        "chords": lambda b, c: blockwise_chords(source, b, periodic, comm),
        "psd": lambda b, c: blockwise_psd(source, b, periodic, config.psd_bins, budget,
                                          config.block, comm, c),
        "types": lambda b, c: blockwise_types(source, b, periodic, comm, c),
    }
    attrs = {k: source.attrs[k] for k in ("solid_fraction_voxels", "solid_fraction_continuum",
                                          "source", "image_sha256", "image_path")
             if k in source.attrs}

    def result(seconds, **measures):
        return AnalysisResult(voxel_size=h, shape=tuple(source.shape), periodic=periodic,
                              config=config, type_names=tuple(source.type_names),
                              image_attrs=attrs, seconds=seconds, **measures)

    saved = _SavedMeasures(output, source.attrs, config, fresh, comm, progress)
    line = ProgressLine("analysis", total=len(config.measures), unit="measures", interval=0,
                        stream=progress)
    results, seconds = {}, {}
    for done, name in enumerate(config.measures):
        start = time.perf_counter()
        reused, resumed = saved.load(name), 0
        if reused is None:
            checkpoint = saved.checkpoint(name)
            results[name] = runners[name](plan[name]["block"], checkpoint)
            seconds[name], resumed = checkpoint.seconds(), checkpoint.resumed
            saved.save(name, result({name: seconds[name]}, **{name: results[name]}))
            checkpoint.discard()
        else:
            results[name], seconds[name] = getattr(reused, name), reused.seconds[name]
        line.update(done + 1, force=True, measure=name, block=plan[name]["block"],
                    reused=int(reused is not None), resumed_blocks=resumed,
                    seconds=time.perf_counter() - start)
    return result(seconds, **results)


#: The measures whose passes over the blocks are checkpointed (docs/analysis.md says why
#: these: the others take minutes even on 2048^3 voxels).
RESUMABLE = ("porosity", "minkowski", "s2", "psd", "types")


class _SavedMeasures:
    """The measures of a blockwise run kept beside its output (:mod:`analysis.checkpoint`),
    and the checkpoints of the blocks of the measure that runs
    (:mod:`analysis.blockresume`): rank 0 reads and writes them, and tells the other ranks
    what it found."""

    def __init__(self, output, image_attrs, config, fresh, comm, progress):
        self.enabled = output is not None and "image_sha256" in image_attrs
        self.writer = comm is None or comm.rank == 0
        self.comm, self.fresh, self.config, self.progress = comm, fresh, config, progress
        if self.enabled:
            self.folder = partial_folder(output)
            self.key = run_key(image_attrs["image_sha256"], config, blockwise=True)
            if self.writer and not fresh:
                say_if_other_code(self.folder, self.key, config.measures, progress)

    def load(self, name) -> AnalysisResult | None:
        """The saved single-measure result of ``name``, or None (then compute it)."""
        if not self.enabled or self.fresh:
            return None
        found = load_measure(self.folder, self.key, name, self.config) if self.writer else None
        return found if self.comm is None else self.comm.bcast(found, root=0)

    def save(self, name, result: AnalysisResult) -> None:
        """Keep the single-measure ``result`` of ``name`` for a rerun."""
        if self.enabled and self.writer:
            save_measure(self.folder, self.key, name, result)

    def checkpoint(self, name) -> MeasureCheckpoint:
        """The checkpoints of the blocks of ``name`` (none for a measure not in
        :data:`RESUMABLE`, without an output, or with ``checkpoint_seconds: null``)."""
        interval = self.config.checkpoint_seconds
        if not self.enabled or name not in RESUMABLE or interval is None:
            return MeasureCheckpoint.none(name, self.comm, self.progress)
        return MeasureCheckpoint(blocks_path(self.folder, name), self.key, name, interval,
                                 self.comm, self.progress, self.fresh)


def uses_blockwise(shape, config: AnalysisConfig, periodic, voxel_size) -> bool:
    """Whether the image is analysed block by block: ``blockwise: true``, or ``auto`` and
    the in-memory estimate (:func:`analysis.core.memory_estimate`) above the budget."""
    if config.blockwise != "auto":
        return bool(config.blockwise)
    budget = config.budget_bytes or available_memory_bytes()
    return memory_estimate(shape, config, periodic, voxel_size)["peak"] > budget


def analyse_image_file(path, config: AnalysisConfig, output, *, fresh=False,
                       progress=sys.stderr) -> AnalysisResult | None:
    """Analyse ``image.h5`` in memory (resumable, :mod:`analysis.checkpoint`) or block by
    block, as :func:`uses_blockwise` decides.

    Under MPI (``mpiexec -n N python -m mpi4py -m analysis ...``, N > 1) the ranks share
    the blocks (always blockwise); rank 0 gets the result, the others None. An error
    during the measures then ends the whole job (``MPI_Abort``, status 2) rather than
    leaving the other ranks waiting.

    Raises
    ------
    pipeline_common.InputFileError, ResourceError, ConfigError
        Before any work.
    """
    comm = mpi_world()
    if comm is not None and config.blockwise is False:
        raise ConfigError("analysis.blockwise", False,
                          '"auto" or true under MPI (the ranks share the blocks)')
    header, shape, _ = read_image_header(path)
    periodic = header.periodic if config.periodic == "auto" else config.periodic
    identity = {"image_sha256": file_sha256(path), "image_path": str(Path(path).resolve())}
    if comm is None and not uses_blockwise(shape, config, periodic, header.voxel_size):
        image = read_image(path)
        image.attrs.update(identity)
        return analyse_resumable(image, config, output, fresh=fresh, progress=progress)
    budget = config.budget_bytes or available_memory_bytes()
    with FileSource(path, cache_bytes=chunk_cache_bytes(budget)) as source:
        source.attrs.update(identity)
        if comm is None:
            return analyse_blockwise(source, config, progress=progress, output=output,
                                     fresh=fresh)
        try:
            result = analyse_blockwise(source, config, comm=comm, output=output, fresh=fresh,
                                       progress=progress if comm.rank == 0 else None)
        except (ConfigError, ResourceError):   # before any work, the same on every rank
            raise
        except Exception as exc:                # any failure ends the job
            print(f"analysis: error on rank {comm.rank}: {exc}", file=sys.stderr, flush=True)
            comm.Abort(2)
        return result if comm.rank == 0 else None
