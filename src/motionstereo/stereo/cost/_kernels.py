"""The numba kernels of the census and AD-census costs with their bit count, in one module.

Numba's on-disk cache of a kernel is keyed on its own source file, so the kernels that use
:func:`popcount64` live beside it (see :mod:`motionstereo.stereo._kernels`).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba import types
from numba.extending import intrinsic


@intrinsic
def popcount64(typingctx, x):
    """Number of set bits of a uint64 (LLVM ``ctpop``), usable inside ``@njit`` code."""
    if not isinstance(x, types.Integer):
        return None
    sig = types.uint64(types.uint64)

    def codegen(context, builder, signature, args):
        return builder.ctpop(args[0])

    return sig, codegen


@nb.njit(cache=True, nogil=True)
def _hamming_volume(
    lf: np.ndarray, rf: np.ndarray, min_d: int, num_d: int, invalid: int, out: np.ndarray
) -> np.ndarray:
    H, W = lf.shape
    inv = np.uint8(invalid)
    # the right row reversed: rrow[x - min_d - k] = rrev[W - 1 - x + min_d + k], so the
    # disparities of a pixel read consecutive cells (a slice of them where all k are inside:
    # 1.9-2.1x faster than the reversed reads of rrow, same values)
    rrev = np.empty(W, np.uint64)
    for y in range(H):
        lrow = lf[y]
        rrow = rf[y]
        orow = out[y]
        for j in range(W):
            rrev[j] = rrow[W - 1 - j]
        for x in range(W):
            # the right pixel x - min_d - k lies in the image for k0 <= k < k1: the inner
            # loop has no branch (1.5x faster than testing each k)
            k0 = min(num_d, max(0, x - min_d - W + 1))
            k1 = max(k0, min(num_d, x - min_d + 1))
            a = lrow[x]
            o = orow[x]
            off = W - 1 - x + min_d
            if k0 == 0 and k1 == num_d:
                seg = rrev[off : off + num_d]
                for k in range(num_d):
                    o[k] = np.uint8(popcount64(a ^ seg[k]))
                continue
            for k in range(k0):
                o[k] = inv
            for k in range(k0, k1):
                o[k] = np.uint8(popcount64(a ^ rrev[off + k]))
            for k in range(k1, num_d):
                o[k] = inv
    return out


@nb.njit(cache=True, nogil=True)
def _adcensus_volume(
    lb: np.ndarray,
    rb: np.ndarray,
    lc: np.ndarray,
    rc: np.ndarray,
    min_d: int,
    num_d: int,
    lam_ad: float,
    lam_census: float,
    invalid: float,
) -> np.ndarray:
    H, W = lb.shape
    C = lc.shape[2]
    out = np.empty((H, W, num_d), dtype=np.float32)
    # look-up tables: rho of the census distance (0..64) and of the summed |dI| (0..255*C)
    tab_c = np.empty(65, dtype=np.float32)
    for i in range(65):
        tab_c[i] = np.float32(1.0 - math.exp(-i / lam_census))
    tab_a = np.empty(255 * C + 1, dtype=np.float32)
    for i in range(255 * C + 1):
        tab_a[i] = np.float32(1.0 - math.exp(-(i / C) / lam_ad))
    for y in range(H):
        for x in range(W):
            a = lb[y, x]
            for k in range(num_d):
                xr = x - (min_d + k)
                if xr >= 0 and xr < W:
                    ad = 0
                    for c in range(C):
                        ad += abs(np.int32(lc[y, x, c]) - np.int32(rc[y, xr, c]))
                    out[y, x, k] = tab_c[popcount64(a ^ rb[y, xr])] + tab_a[ad]
                else:
                    out[y, x, k] = np.float32(invalid)
    return out
