"""Chunks compressed in threads and stored directly equal the chunks HDF5 writes itself."""
from concurrent.futures import ThreadPoolExecutor

import h5py
import numpy as np
import pytest

from pipeline_common.chunks import ChunkEncoder, DirectChunkWriter
from pipeline_common.hdf5 import FILTERS

SHAPE = (70, 45, 100)
CHUNKS = (32, 16, 24)  # divides none of the axes: edge chunks on every face


def _values(dtype, seed=0):
    """Label-like values (runs of a few labels) or partial-volume-like floats."""
    rng = np.random.default_rng(seed)
    labels = (rng.random(SHAPE) < 0.4) * rng.integers(1, 4, SHAPE)
    if dtype == np.uint8:
        return labels.astype(np.uint8)
    return (labels * rng.random(SHAPE)).astype(np.float32)


def _corners(shape, chunks):
    return [(a, b, c) for a in range(0, shape[0], chunks[0])
            for b in range(0, shape[1], chunks[1]) for c in range(0, shape[2], chunks[2])]


def _stored_chunks(dataset):
    """Filter mask and stored bytes of every chunk."""
    return [dataset.id.read_direct_chunk(c) for c in _corners(dataset.shape, dataset.chunks)]


def _create(f, name, shape, dtype, filter_name):
    return f.create_dataset(name, shape=shape, dtype=dtype, chunks=CHUNKS, fletcher32=True,
                            **FILTERS[filter_name]())


@pytest.fixture(scope="module")
def pool():
    with ThreadPoolExecutor(max_workers=2) as threads:
        yield threads


@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
@pytest.mark.parametrize("filter_name", sorted(FILTERS))
def test_direct_chunks_equal_hdf5s_own(tmp_path, pool, filter_name, dtype):
    values = _values(dtype)
    with h5py.File(tmp_path / "c.h5", "w") as f:
        plain = _create(f, "plain", SHAPE, dtype, filter_name)
        plain[...] = values
        whole = _create(f, "whole", SHAPE, dtype, filter_name)
        DirectChunkWriter(whole, pool).write((0, 0, 0), values)
        slabs = _create(f, "slabs", SHAPE, dtype, filter_name)
        writer = DirectChunkWriter(slabs, pool)
        for i in range(0, SHAPE[0], 2 * CHUNKS[0]):  # slabs of whole chunks, the last cut
            writer.write((i, 0, 0), values[i:i + 2 * CHUNKS[0]])
        # the x-fastest copy: blocks given in (x, y, z), stored transposed
        plain_view = _create(f, "plain_view", SHAPE[::-1], dtype, filter_name)
        plain_view[...] = values.T
        view = _create(f, "view", SHAPE[::-1], dtype, filter_name)
        view_writer = DirectChunkWriter(view, pool)
        for k in range(0, SHAPE[2], CHUNKS[0]):
            view_writer.write((k, 0, 0), values[:, :, k:k + CHUNKS[0]], reversed_axes=True)
        # the hdf5plugin filters run inside HDF5 (same result, serial)
        assert (writer.encoder is None) == (filter_name not in ("none", "gzip", "shuffle-gzip"))
        for dataset in (whole, slabs):
            np.testing.assert_array_equal(dataset[()], values)
            assert _stored_chunks(dataset) == _stored_chunks(plain)
        np.testing.assert_array_equal(view[()], values.T)
        assert _stored_chunks(view) == _stored_chunks(plain_view)


def test_blocks_not_of_whole_chunks_are_written_by_hdf5(tmp_path, pool):
    values = _values(np.uint8, seed=1)
    with h5py.File(tmp_path / "c.h5", "w") as f:
        dataset = _create(f, "d", SHAPE, np.uint8, "lz4")
        writer = DirectChunkWriter(dataset, pool)
        writer.write((0, 0, 0), values[:40])  # ends inside a chunk
        writer.write((40, 0, 0), values[40:])  # starts inside one
        writer.write((3, 5, 7), values[3:20, 5:30, 7:50], reversed_axes=False)
        np.testing.assert_array_equal(dataset[()], values)


def test_a_chunk_gzip_cannot_shrink_is_stored_as_hdf5_stores_it(tmp_path, pool):
    """Where deflate would grow a chunk, HDF5 itself writes it (versions differ there)."""
    noise = np.random.default_rng(3).integers(0, 256, SHAPE, dtype=np.uint8)
    with h5py.File(tmp_path / "c.h5", "w") as f:
        plain = _create(f, "plain", SHAPE, np.uint8, "gzip")
        plain[...] = noise
        direct = _create(f, "direct", SHAPE, np.uint8, "gzip")
        DirectChunkWriter(direct, pool).write((0, 0, 0), noise)
        assert _stored_chunks(direct) == _stored_chunks(plain)
        np.testing.assert_array_equal(direct[()], noise)


def test_no_encoder_for_a_nonzero_fill_value(tmp_path):
    with h5py.File(tmp_path / "c.h5", "w") as f:
        dataset = f.create_dataset("d", shape=SHAPE, dtype=np.uint8, chunks=CHUNKS,
                                   fillvalue=7, compression="gzip")
        assert ChunkEncoder.of(dataset) is None
        assert ChunkEncoder.of(f.create_dataset("e", shape=SHAPE, dtype=np.uint8)) is None
