"""Numba kernels of the direct chunk writer (:mod:`pipeline_common.chunks`)."""
from __future__ import annotations

import numpy as np
from numba import njit

#: Edge of the square tiles the transposing copy works in (a tile of the source and of the
#: destination fit in the L1 cache together).
_TILE = 16


@njit(cache=True, nogil=True)
def fletcher32(data):
    """HDF5's Fletcher-32 checksum of a byte array, as its ``fletcher32`` filter computes it.

    Bytes are summed as big-endian 16-bit words (an odd last byte as the high byte of a
    word) into two sums folded to 16 bits every 360 words; the result is ``sum2 << 16 |
    sum1``. The same steps as HDF5's ``H5_checksum_fletcher32``, so the value is the same.

    Parameters
    ----------
    data : uint8 array, 1-D

    Returns
    -------
    int
        The checksum, 0 <= value < 2**32.
    """
    n = data.shape[0]
    words = n // 2
    sum1 = 0
    sum2 = 0
    p = 0
    while words > 0:
        run = min(words, 360)
        words -= run
        for _ in range(run):
            sum1 += (np.int64(data[p]) << 8) | np.int64(data[p + 1])
            p += 2
            sum2 += sum1
        sum1 = (sum1 & 0xFFFF) + (sum1 >> 16)
        sum2 = (sum2 & 0xFFFF) + (sum2 >> 16)
    if n % 2:
        sum1 += np.int64(data[p]) << 8
        sum2 += sum1
        sum1 = (sum1 & 0xFFFF) + (sum1 >> 16)
        sum2 = (sum2 & 0xFFFF) + (sum2 >> 16)
    sum1 = (sum1 & 0xFFFF) + (sum1 >> 16)
    sum2 = (sum2 & 0xFFFF) + (sum2 >> 16)
    return ((sum2 << 16) | sum1) & 0xFFFFFFFF


@njit(cache=True, nogil=True)
def copy_reversed(source, target):
    """``target[k, j, i] = source[i, j, k]`` over the source's extent, in tiles.

    ``target`` may be larger than the reversed source shape (the rest is left as it is).
    Tiles of ``_TILE²`` (i, k) pairs per j keep both sides in the cache; a plain numpy copy
    of the transposed view strides through memory and runs several times slower.
    """
    ni, nj, nk = source.shape
    for j in range(nj):
        for i0 in range(0, ni, _TILE):
            i1 = min(i0 + _TILE, ni)
            for k0 in range(0, nk, _TILE):
                k1 = min(k0 + _TILE, nk)
                for k in range(k0, k1):
                    for i in range(i0, i1):
                        target[k, j, i] = source[i, j, k]
