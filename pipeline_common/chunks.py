"""Writing whole chunks of a filtered HDF5 dataset, compressed in parallel threads.

HDF5 runs a dataset's filters (compression, checksum) chunk by chunk, in the thread that
calls it, one call at a time. :class:`DirectChunkWriter` runs the same filter pipeline
itself, on many chunks at once in a thread pool, and hands each finished chunk to HDF5
with ``write_direct_chunk``: the file is the same standard filtered dataset (every reader,
plain h5py for the built-in filters, reads it), byte for byte the chunks HDF5 would store.

Each filter of the pipeline is run by the code HDF5 itself would use, with the dataset's
own parameters, and outside the GIL:

* ``deflate`` (gzip): ``zlib.compress`` at the dataset's level (the same zlib call HDF5
  makes, ``compress2``);
* ``shuffle``: the byte transposition, with numpy;
* ``fletcher32``: :func:`pipeline_common._kernels_chunks.fletcher32`, HDF5's algorithm.

A dataset with any other filter (the ``hdf5plugin`` filters LZ4, Zstd and Blosc run inside
HDF5, one chunk at a time), with a fill value other than zero, or a block that does not cover
whole chunks, is written through h5py as usual: the result is the same, only serial. So
is a chunk whose filters give no certain result (a filter failed, or deflate would grow
it, which HDF5 versions store differently).
"""
from __future__ import annotations

import zlib
from concurrent.futures import ThreadPoolExecutor

import h5py
import numpy as np

from ._kernels_chunks import copy_reversed, copy_reversed_bytes, fletcher32

#: HDF5 filter ids.
_DEFLATE, _SHUFFLE, _FLETCHER32 = 1, 2, 3


class ChunkEncoder:
    """The filter pipeline of one dataset, applied to one chunk at a time (thread-safe).

    Use :meth:`of` to build it; it is None for a dataset this module cannot encode.
    """

    def __init__(self, steps, chunk_shape, dtype):
        self._steps = steps
        self.chunk_shape = chunk_shape
        self.dtype = dtype

    @classmethod
    def of(cls, dataset: h5py.Dataset):
        """The encoder of ``dataset``'s filters, or None where they are not all supported
        (or the dataset is not chunked, or its fill value is not zero)."""
        if dataset.chunks is None or np.any(np.asarray(dataset.fillvalue) != 0):
            return None
        plist = dataset.id.get_create_plist()
        steps = []
        for index in range(plist.get_nfilters()):
            filter_id, _, values, _ = plist.get_filter(index)
            if filter_id == _DEFLATE:
                steps.append(_deflate_step(int(values[0])))
            elif filter_id == _SHUFFLE:
                steps.append(_shuffle_step(int(values[0])))
            elif filter_id == _FLETCHER32:
                steps.append(_checksummed)
            else:
                return None
        return cls(steps, tuple(dataset.chunks), dataset.dtype)

    def encode(self, chunk: np.ndarray):
        """Stored bytes of one full, C-contiguous chunk, or None where a filter did not
        give a result for certain (a failed filter; deflate output larger than the chunk,
        which HDF5 versions treat differently): the caller then lets HDF5 write it."""
        data = chunk.reshape(-1).view(np.uint8)
        for step in self._steps:
            data = step(data)
            if data is None:
                return None
        return bytes(data)


def _deflate_step(level: int):
    def deflate(data):
        packed = zlib.compress(data, level)
        return packed if len(packed) <= len(data) else None
    return deflate


def _shuffle_step(itemsize: int):
    def shuffle(data):
        raw = np.frombuffer(data, np.uint8)
        if itemsize <= 1 or raw.size < 2 * itemsize:
            return data
        whole = raw.size // itemsize * itemsize
        return np.concatenate([raw[:whole].reshape(-1, itemsize).T.ravel(), raw[whole:]])
    return shuffle


def _checksummed(data):
    value = fletcher32(np.frombuffer(data, np.uint8))
    return bytes(data) + int(value).to_bytes(4, "little")


class DirectChunkWriter:
    """Writes blocks of whole chunks into ``dataset``, the chunks encoded in ``pool``.

    Parameters
    ----------
    dataset : h5py.Dataset
        A chunked dataset; written through h5py as usual when :meth:`ChunkEncoder.of`
        cannot encode it.
    pool : concurrent.futures.Executor
        Threads that encode chunks (HDF5 itself is called from the calling thread only).
    """

    def __init__(self, dataset: h5py.Dataset, pool: ThreadPoolExecutor):
        self.dataset = dataset
        self.encoder = ChunkEncoder.of(dataset)
        self._pool = pool

    def write(self, lo, block: np.ndarray, *, reversed_axes: bool = False) -> None:
        """Store ``block`` at index ``lo`` (``reversed_axes``: the values are ``block.T``,
        given in the order of the reversed axes, as the x-fastest view of an image is)."""
        shape = block.shape[::-1] if reversed_axes else block.shape
        lo = tuple(int(a) for a in lo)
        if not self._covers_whole_chunks(lo, shape):
            self.dataset[_slices(lo, shape)] = block.T if reversed_axes else block
            return
        chunk = self.encoder.chunk_shape
        corners = [(a, b, c) for a in range(lo[0], lo[0] + shape[0], chunk[0])
                   for b in range(lo[1], lo[1] + shape[1], chunk[1])
                   for c in range(lo[2], lo[2] + shape[2], chunk[2])]
        pending = [self._pool.submit(self._encode, corner, lo, block, reversed_axes)
                   for corner in corners]
        for corner, future in zip(corners, pending):
            data, values = future.result()
            if data is None:
                self.dataset[_slices(corner, values.shape)] = values
            else:
                self.dataset.id.write_direct_chunk(corner, data, 0)

    def _covers_whole_chunks(self, lo, shape) -> bool:
        if self.encoder is None:
            return False
        return all(a % c == 0 and ((a + n) % c == 0 or a + n == total)
                   for a, n, c, total in zip(lo, shape, self.encoder.chunk_shape,
                                             self.dataset.shape))

    def _encode(self, corner, lo, block, reversed_axes):
        """The encoded chunk at ``corner`` (and its values, for a chunk HDF5 must write)."""
        extent = tuple(min(c, total - a) for a, c, total in
                       zip(corner, self.encoder.chunk_shape, self.dataset.shape))
        offset = tuple(a - b for a, b in zip(corner, lo))
        full = extent == self.encoder.chunk_shape
        buffer = (np.empty if full else np.zeros)(self.encoder.chunk_shape, self.encoder.dtype)
        if reversed_axes:
            source = block[tuple(slice(o, o + n) for o, n in zip(offset[::-1], extent[::-1]))]
            if (full and buffer.dtype == np.uint8 and source.strides[2] == 1
                    and extent[0] % 8 == 0 and extent[2] % 8 == 0):
                copy_reversed_bytes(source, buffer)
            else:
                copy_reversed(source, buffer)
            values = source.T
        else:
            values = block[tuple(slice(o, o + n) for o, n in zip(offset, extent))]
            buffer[tuple(slice(0, n) for n in extent)] = values
        return self.encoder.encode(buffer), values


def _slices(lo, shape):
    return tuple(slice(int(a), int(a) + int(n)) for a, n in zip(lo, shape))
