"""The ``image.h5`` format: a labelled voxel image of a packing at one voxel size.

Layout::

    /image   (nx, ny, nz) u1, chunked, compressed, Fletcher-32 checksum per chunk;
             0 = pore, 1 + t = solid of type t
    /solid_fraction  (nx, ny, nz) f4, optional: partial volume (solid share) of each voxel
    /xdmf/image, /xdmf/solid_fraction  (nz, ny, nx): the same voxels x-fastest, for the
             ``.xdmf`` sidecar only (optional; readers of the stage never read them)
    attrs: voxel_size (µm), origin (3,) µm, units "um", periodic (3,) bool,
           source (sha256 of the packing file), solid_fraction_voxels,
           solid_fraction_continuum, type_names (JSON list), versions (JSON),
           format "image.h5/1"; the voxelizer adds solid_fraction_continuum_error,
           continuum_method, region, config (JSON) and, with a partial-volume dataset,
           solid_fraction_partial_volume

Images larger than memory are written block by block with :class:`ImageWriter`; an
``.xdmf`` sidecar (:func:`write_xdmf`) lets ParaView open the file, our x as its X. The
default filter (gzip) is built into every HDF5: plain h5py and ParaView need no plugin.
"""
from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path

import numba
import numpy as np

from pipeline_common import (
    AtomicHDF5,
    InputFileError,
    checked_dataset,
    open_hdf5,
    read_attribute,
    read_dataset,
    versions,
)
from pipeline_common.chunks import DirectChunkWriter
from pipeline_common.hdf5 import FILTERS, filter_options
from pipeline_common.xdmf import (
    CellField,
    sidecar_path,
    view_name,
    view_shape,
    write_sidecar,
)

FORMAT = "image.h5/1"
CHUNK_EDGE = 64


@dataclass(frozen=True)
class VoxelImage:
    """A labelled voxel image and its metadata.

    Attributes
    ----------
    labels : ndarray of uint8, shape (nx, ny, nz)
        0 = pore, 1 + t = solid of type t.
    voxel_size : float
        Edge length h of a voxel in µm.
    origin : ndarray, shape (3,)
        Position of the image's lower corner in µm.
    periodic : ndarray, shape (3,), bool
        Whether the image is periodic along each axis.
    type_names : tuple of str
        Label ``1 + t`` is solid of type ``type_names[t]``.
    attrs : dict
        All other attributes (source, solid fractions, versions...).
    """

    labels: np.ndarray
    voxel_size: float
    origin: np.ndarray
    periodic: np.ndarray
    type_names: tuple = ()
    attrs: dict = field(default_factory=dict)

    @property
    def pore(self) -> np.ndarray:
        """Boolean mask, True in pore space."""
        return self.labels == 0

    @property
    def solid(self) -> np.ndarray:
        """Boolean mask, True in solid."""
        return self.labels != 0


#: Compression filters an image may be written with (name -> h5py dataset keywords).
#: ``benchmarks/voxelize_compression.py`` measures them; see docs/voxelize.md.
COMPRESSIONS = FILTERS
DEFAULT_COMPRESSION = "gzip"


def compression(name: str = DEFAULT_COMPRESSION) -> dict:
    """h5py keywords of the HDF5 filter ``name``.

    The default, gzip at level 1, is built into every HDF5, so plain h5py and ParaView
    read the images without plugins. Measured against the others
    (``benchmarks/voxelize_compression.py``, docs/voxelize.md) on label images, it takes
    3.3-3.4 times LZ4's write time and gives 2.2 times smaller files; LZ4 (the fastest),
    Blosc and Zstd stay a config choice; shuffle changes nothing for one-byte labels.

    Raises
    ------
    pipeline_common.ConfigError
        If ``name`` is not one of :data:`COMPRESSIONS`.
    """
    return filter_options(name, "voxelize.compression")


def write_image(path, labels, *, voxel_size, origin=(0.0, 0.0, 0.0), periodic=(True,) * 3,
                type_names=(), **attrs) -> None:
    """Write an in-memory label image to ``path`` atomically (extra ``attrs`` are stored),
    with the default filter and the x-fastest view (:class:`ImageWriter`)."""
    labels = np.asarray(labels, dtype=np.uint8)
    with ImageWriter(path, labels.shape) as writer:
        writer.write_labels((0, 0, 0), labels)
        writer.finish(voxel_size=voxel_size, origin=origin, periodic=periodic,
                      type_names=type_names, **attrs)


def _write_attrs(f, voxel_size, origin, periodic, type_names, attrs) -> None:
    f.attrs["format"] = FORMAT
    f.attrs["voxel_size"] = float(voxel_size)
    f.attrs["origin"] = np.asarray(origin, dtype="f8")
    f.attrs["units"] = "um"
    f.attrs["periodic"] = np.asarray(periodic, dtype=bool)
    f.attrs["type_names"] = json.dumps(list(type_names))
    f.attrs["versions"] = json.dumps(versions())
    for key, value in attrs.items():
        f.attrs[key] = value


def read_image(path) -> VoxelImage:
    """Read and validate an ``image.h5`` file into memory.

    Raises
    ------
    pipeline_common.InputFileError
        If the file is missing, not HDF5, truncated, of another format, of the wrong dtype,
        has a chunk that fails its checksum, or lacks an attribute of the format or holds
        one of the wrong type (``periodic`` three booleans, ``voxel_size`` positive,
        ``origin`` three numbers, ``type_names`` a JSON list of strings).
    """
    with open_hdf5(path, FORMAT, "an image file") as f:
        header = _image_header(f, path)
        labels = read_dataset(f["image"], path)
    return replace(header, labels=labels)


def read_image_header(path) -> tuple[VoxelImage, tuple, tuple]:
    """Validate an ``image.h5`` file and read its metadata only (for blockwise readers).

    Returns
    -------
    image : VoxelImage
        With ``labels`` None.
    shape, chunks : tuple of int
        Shape and HDF5 chunk shape of ``/image``.

    Raises
    ------
    pipeline_common.InputFileError
        As :func:`read_image` (the voxels themselves are not read).
    """
    with open_hdf5(path, FORMAT, "an image file") as f:
        header = _image_header(f, path)
        dataset = f["image"]
        chunks = dataset.chunks or dataset.shape
        return header, tuple(int(n) for n in dataset.shape), tuple(int(n) for n in chunks)


def _image_header(f, path) -> VoxelImage:
    """The checked ``/image`` dataset and attributes of an open image file, without voxels."""
    if "image" not in f or f["image"].ndim != 3:
        raise InputFileError(path, "has no 3-D dataset /image")
    if f["image"].dtype != np.uint8:
        raise InputFileError(path, f"/image has dtype {f['image'].dtype}, expected uint8")
    voxel_size = read_attribute(f, path, "voxel_size", "positive")
    origin = read_attribute(f, path, "origin", "point")
    periodic = read_attribute(f, path, "periodic", "periodic")
    type_names = read_attribute(f, path, "type_names", "names", default=())
    attrs = {k: f.attrs[k] for k in f.attrs if k not in ("origin", "periodic", "type_names")}
    return VoxelImage(labels=None, voxel_size=voxel_size, origin=origin, periodic=periodic,
                      type_names=type_names, attrs=attrs)


def chunk_shape(shape, edge: int = CHUNK_EDGE) -> tuple:
    """HDF5 chunk shape of an image: cubes of ``edge`` voxels, clipped to the image."""
    return tuple(min(edge, max(int(n), 1)) for n in shape)


class ImageWriter:
    """Write an ``image.h5`` block by block, atomically (usable as a context manager).

    The file appears under ``path`` only when the ``with`` block ends without an exception
    and :meth:`finish` was called; a killed or failed run leaves no finished-looking file.

    Parameters
    ----------
    path : str or os.PathLike
        Destination.
    shape : tuple of 3 int
        Image shape.
    compression_name : str
        One of :data:`COMPRESSIONS`.
    partial_volume : bool
        Also create the ``/solid_fraction`` (f4) dataset.
    chunk_edge : int
        Edge of the cubic HDF5 chunks.
    view : bool
        Also write each dataset x-fastest under ``/xdmf/`` for the ``.xdmf`` sidecar
        (:mod:`pipeline_common.xdmf`; the file grows by the compressed size once more).
    threads : int, optional
        Threads compressing the chunks of a block in parallel (default: numba's thread
        count). Blocks of whole chunks are compressed by them and stored with
        ``write_direct_chunk`` (:class:`pipeline_common.chunks.DirectChunkWriter`): the
        file is the same as when h5py compresses them, chunk for chunk.

    Examples
    --------
    >>> with ImageWriter("image.h5", (256, 256, 256)) as w:      # doctest: +SKIP
    ...     w.write_labels((0, 0, 0), block)
    ...     w.finish(voxel_size=0.5, origin=(0, 0, 0))
    """

    def __init__(self, path, shape, *, compression_name=DEFAULT_COMPRESSION,
                 partial_volume=False, chunk_edge=CHUNK_EDGE, view=True, threads=None):
        self.path = Path(path)
        self.shape = tuple(int(n) for n in shape)
        self.chunks = chunk_shape(self.shape, chunk_edge)
        self._filter = compression(compression_name)
        self._partial_volume = partial_volume
        self._view = view
        self._threads = numba.get_num_threads() if threads is None else int(threads)
        self._finished = False

    def __enter__(self):
        self._output = AtomicHDF5(self.path)
        self._file = self._output.__enter__()
        self._pool = ThreadPoolExecutor(max_workers=self._threads)
        self._datasets = {}
        for name, dtype, wanted in (("image", np.uint8, True),
                                    ("solid_fraction", np.float32, self._partial_volume)):
            if not wanted:
                continue
            stored = checked_dataset(self._file, name, shape=self.shape, dtype=dtype,
                                     chunks=self.chunks, **self._filter)
            view = None
            if self._view:
                view = checked_dataset(self._file, view_name(name), shape=view_shape(self.shape),
                                       dtype=dtype, chunks=self.chunks[::-1], **self._filter)
            self._datasets[name] = (DirectChunkWriter(stored, self._pool),
                                    view and DirectChunkWriter(view, self._pool))
        return self

    def _store(self, name, lo, block) -> None:
        stored, view = self._datasets[name]
        stored.write(lo, block)
        if view:
            view.write(tuple(lo)[::-1], block, reversed_axes=True)
        self._output.check()

    def write_labels(self, lo, block) -> None:
        """Store ``block`` (uint8) at voxel index ``lo``.

        Raises
        ------
        pipeline_common.OutputWriteError
            If this or an earlier write failed (full disk, I/O error).
        """
        self._store("image", lo, block)

    def write_fraction(self, lo, block) -> None:
        """Store a partial-volume ``block`` (float32) at voxel index ``lo`` (raises as
        :meth:`write_labels`)."""
        self._store("solid_fraction", lo, block)

    def finish(self, *, voxel_size, origin=(0.0, 0.0, 0.0), periodic=(True,) * 3,
               type_names=(), **attrs) -> None:
        """Write the attributes; call once after the last block."""
        _write_attrs(self._file, voxel_size, origin, periodic, type_names, attrs)
        self._finished = True

    def __exit__(self, exc_type, exc, tb):
        self._pool.shutdown()
        if exc_type is None and not self._finished:
            exc = RuntimeError(f"{self.path}: ImageWriter closed before finish(); the file "
                               "was discarded")
            self._output.__exit__(RuntimeError, exc, None)
            raise exc
        return self._output.__exit__(exc_type, exc, tb)


def xdmf_path(image_path) -> Path:
    """The sidecar path of an image: ``IMAGE.h5`` -> ``IMAGE.xdmf``."""
    return sidecar_path(image_path)


def write_xdmf(image_path) -> Path:
    """Write the ``.xdmf`` sidecar that lets ParaView open ``image_path`` with our x, y, z as
    its X, Y, Z.

    The image is cell data on a ``3DCoRectMesh`` over the x-fastest view ``/xdmf/image``
    (and ``/xdmf/solid_fraction``) the writer stores beside the data
    (:mod:`pipeline_common.xdmf`). An image written without the view gets a sidecar over
    ``/image`` itself, on which ParaView shows our x as its Z.

    Returns
    -------
    pathlib.Path
        The sidecar's path.
    """
    with open_hdf5(image_path, FORMAT, "an image file") as f:
        shape = f["image"].shape
        h = read_attribute(f, image_path, "voxel_size", "positive")
        origin = read_attribute(f, image_path, "origin", "point")
        x_fastest = view_name("image") in f
        fields = []
        for name in ("image", "solid_fraction"):
            dataset = view_name(name) if x_fastest else name
            if dataset in f:
                fields.append(CellField(name, dataset, f[dataset].shape, f[dataset].dtype))
    return write_sidecar(image_path, shape, origin, (h, h, h), fields, x_fastest=x_fastest)
