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


@njit(cache=True, nogil=True)
def _transpose_8x8(x0, x1, x2, x3, x4, x5, x6, x7):
    """Transpose the 8x8 bytes held in eight little-endian words (row r = word r): byte b of
    output word c is byte c of input word b."""
    m1 = np.uint64(0x00FF00FF00FF00FF)
    m2 = np.uint64(0x0000FFFF0000FFFF)
    m3 = np.uint64(0x00000000FFFFFFFF)
    s8, s16, s32 = np.uint64(8), np.uint64(16), np.uint64(32)
    t0 = (x0 & m1) | ((x1 & m1) << s8)
    t1 = ((x0 >> s8) & m1) | (x1 & ~m1)
    t2 = (x2 & m1) | ((x3 & m1) << s8)
    t3 = ((x2 >> s8) & m1) | (x3 & ~m1)
    t4 = (x4 & m1) | ((x5 & m1) << s8)
    t5 = ((x4 >> s8) & m1) | (x5 & ~m1)
    t6 = (x6 & m1) | ((x7 & m1) << s8)
    t7 = ((x6 >> s8) & m1) | (x7 & ~m1)
    u0 = (t0 & m2) | ((t2 & m2) << s16)
    u2 = ((t0 >> s16) & m2) | (t2 & ~m2)
    u1 = (t1 & m2) | ((t3 & m2) << s16)
    u3 = ((t1 >> s16) & m2) | (t3 & ~m2)
    u4 = (t4 & m2) | ((t6 & m2) << s16)
    u6 = ((t4 >> s16) & m2) | (t6 & ~m2)
    u5 = (t5 & m2) | ((t7 & m2) << s16)
    u7 = ((t5 >> s16) & m2) | (t7 & ~m2)
    return ((u0 & m3) | ((u4 & m3) << s32), (u1 & m3) | ((u5 & m3) << s32),
            (u2 & m3) | ((u6 & m3) << s32), (u3 & m3) | ((u7 & m3) << s32),
            ((u0 >> s32) & m3) | (u4 & ~m3), ((u1 >> s32) & m3) | (u5 & ~m3),
            ((u2 >> s32) & m3) | (u6 & ~m3), ((u3 >> s32) & m3) | (u7 & ~m3))


@njit(cache=True, nogil=True)
def copy_reversed_bytes(source, target):
    """``target[k, j, i] = source[i, j, k]`` for uint8 arrays, eight by eight bytes.

    ``source`` (ni, nj, nk) must have C-contiguous rows (``source[i, j]``), ni and nk
    multiples of 8; ``target`` is C-contiguous (nk, nj, ni). Each 8x8 square of bytes is
    read as eight words and transposed in registers (:func:`_transpose_8x8`): about three
    times faster than the byte loop of :func:`copy_reversed`.
    """
    ni, nj, nk = source.shape
    words = target.reshape(target.size).view(np.uint64)
    row = ni // 8  # words per target row
    for j in range(nj):
        for i0 in range(0, ni, 8):
            r0 = source[i0, j].view(np.uint64)
            r1 = source[i0 + 1, j].view(np.uint64)
            r2 = source[i0 + 2, j].view(np.uint64)
            r3 = source[i0 + 3, j].view(np.uint64)
            r4 = source[i0 + 4, j].view(np.uint64)
            r5 = source[i0 + 5, j].view(np.uint64)
            r6 = source[i0 + 6, j].view(np.uint64)
            r7 = source[i0 + 7, j].view(np.uint64)
            for w in range(nk // 8):
                out = _transpose_8x8(r0[w], r1[w], r2[w], r3[w], r4[w], r5[w], r6[w], r7[w])
                base = ((w * 8) * nj + j) * row + i0 // 8
                for c in range(8):
                    words[base + c * nj * row] = out[c]
