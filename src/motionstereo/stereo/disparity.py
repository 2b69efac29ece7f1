"""Winner-takes-all disparity with a uniqueness test, and the right-image disparity."""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from motionstereo.errors import InputError
from motionstereo.stereo._checks import check_range, check_volume
from motionstereo.stereo.refine import _mode_code, subpixel_offset


@dataclass(frozen=True)
class WTAResult:
    """Winners of a cost volume for the left image.

    Attributes:
        disparity_px: ``(H, W)`` float32 disparity with sub-pixel offset, pixels.
        index: ``(H, W)`` int32 winning index (disparity ``min + index``).
        margin: ``(H, W)`` float32 ``(c2 - c1) / c2`` of the best ``c1`` and the best ``c2``
            at least 2 indices away (0..1, 1 when there is no competitor).
        unique: ``(H, W)`` bool, passed the uniqueness test.
        right_disparity_px: ``(H, W)`` float32 integer right-image disparity (NaN = none), when
            asked for.
    """

    disparity_px: np.ndarray
    index: np.ndarray
    margin: np.ndarray
    unique: np.ndarray
    right_disparity_px: np.ndarray | None = None


@nb.njit(cache=True, fastmath=True)
def _wta_pixel(
    v: np.ndarray,
    y: int,
    x: int,
    min_d: int,
    uniq: float,
    mode: int,
    disp: np.ndarray,
    idx: np.ndarray,
    margin: np.ndarray,
    unique: np.ndarray,
) -> None:
    """Winner of one pixel's cost curve ``v`` (D,), written at ``(y, x)`` of the outputs."""
    D = v.shape[0]
    b = v[0]
    for k in range(1, D):  # vectorised min, then the first index holding it
        b = min(b, v[k])
    best = 0
    while v[best] != b:
        best += 1
    sc = np.inf
    for k in range(0, max(best - 1, 0)):
        sc = min(sc, float(v[k]))
    for k in range(min(best + 2, D), D):
        sc = min(sc, float(v[k]))
    bf = float(b)
    if best < 2 and best + 2 >= D:  # no competitor (not ``sc == inf``: fastmath assumes finite)
        margin[y, x] = 1.0
        unique[y, x] = True
    else:
        margin[y, x] = (sc - bf) / sc if sc > 0.0 else 0.0
        unique[y, x] = sc > bf * (1.0 + uniq)
    off = 0.0
    if mode > 0 and best > 0 and best < D - 1:
        off = subpixel_offset(float(v[best - 1]), bf, float(v[best + 1]), mode)
    idx[y, x] = best
    disp[y, x] = np.float32(min_d + best + off)


#: above every key ``cost << shift | d`` of the integer kernels (int32)
_KBIG = np.int32(2**31 - 1)


@nb.njit(cache=True)
def key_shift(D: int) -> int:
    """Bits of the disparity index in a key ``cost << shift | k`` (k < D)."""
    sh = 1
    while (1 << sh) < D:
        sh += 1
    return sh


@nb.njit(cache=True, inline="always")
def _wta_key_pixel(key: np.ndarray, sh: int, x: int, row: np.ndarray) -> None:
    """Integer winner of one pixel from its keys ``key[k] = cost[k] << sh | k`` (Dp,) int32,
    padded past the D disparities with ``_KBIG`` (neutral; a whole C-contiguous row keeps
    the loops vectorised): one min finds the first minimum, a masked one the best competitor
    at least 2 indices away. Writes ``row[:, x]`` = (winning key, competitor key or _KBIG,
    cost at index - 1, cost at index + 1; the last two are only used for inner indices) for
    :func:`_wta_row_finish` (no branches: they cost more than the two reductions here)."""
    D = key.shape[0]
    m = np.int32((1 << sh) - 1)
    kb = _KBIG
    for k in range(D):
        kb = min(kb, key[k])
    best = kb & m
    ks = _KBIG
    for k in range(D):
        kk = key[k]
        ks = min(ks, kk if abs((kk & m) - best) > 1 else _KBIG)
    row[0, x] = kb
    row[1, x] = ks
    row[2, x] = key[max(best - 1, 0)] >> sh
    row[3, x] = key[min(best + 1, D - 1)] >> sh


@nb.njit(cache=True, fastmath=True)
def _wta_row_finish(
    row: np.ndarray,
    y: int,
    D: int,
    min_d: int,
    uniq: float,
    mode: int,
    disp: np.ndarray,
    idx: np.ndarray,
    margin: np.ndarray,
    unique: np.ndarray,
) -> None:
    """Margin, uniqueness and sub-pixel disparity of one row of integer winners (``row``
    from :func:`_wta_key_pixel`), branch-free over the pixels; the same arithmetic (float64)
    as :func:`_wta_pixel` and :func:`.refine.subpixel_offset`, hence the same results."""
    u1 = 1.0 + uniq
    sh = key_shift(D)
    msk = (1 << sh) - 1
    for x in range(row.shape[1]):  # vectorises over x
        best = row[0, x] & msk
        bf = float(row[0, x] >> sh)
        sc = float(row[1, x] >> sh)
        has = row[1, x] != _KBIG
        m = (sc - bf) / sc if sc > 0.0 else 0.0
        margin[y, x] = np.float32(m if has else 1.0)
        unique[y, x] = (sc > bf * u1) or not has
        cm = float(row[2, x])
        cp = float(row[3, x])
        if mode == 1:
            den = cm - 2.0 * bf + cp
        else:
            den = max(cm, cp) - bf
        off = 0.5 * (cm - cp) / den if den > 0.0 else 0.0
        off = min(max(off, -0.5), 0.5)
        inner = mode > 0 and best > 0 and best < D - 1
        idx[y, x] = best
        disp[y, x] = np.float32(min_d + best + (off if inner else 0.0))


#: chunk of the right-winner update: a constant trip count, which LLVM vectorises fully
_RCHUNK = 32


@nb.njit(cache=True)
def _right_key_row(
    K: np.ndarray, D: int, min_d: int, sh: int, rk: np.ndarray, y: int, right: np.ndarray
) -> None:
    """Right-image winners of one row of keys ``K`` (W, Dp): right pixel ``xr`` takes the
    smallest key ``K[xr + min_d + k, k]`` (ties: smaller k), written to ``right[y]``.

    ``K`` has ``Dp`` (a multiple of :data:`_RCHUNK`) >= D columns, those past D holding
    ``_KBIG``. The running minimum of right pixel ``xr`` sits at ``rk[W - 1 - xr + D]``
    (``rk``: (W + D + Dp,) int32), so that left pixel ``x`` updates the contiguous
    ``rk[j0 : j0 + Dp]``, ``j0 = W - 1 - x + min_d + D``."""
    W, Dp = K.shape
    rk[:] = _KBIG
    for x in range(W):
        if x - min_d < 0 or x - min_d - D >= W - 1:
            continue  # every right pixel of its range is outside the image
        j0 = W - 1 - x + min_d + D
        kx = K[x]  # 1-D slices of C-contiguous rows stay contiguous for numba (not K[x, a:b])
        for c in range(0, Dp, _RCHUNK):
            r = rk[j0 + c : j0 + c + _RCHUNK]
            kc = kx[c : c + _RCHUNK]
            for k in range(_RCHUNK):
                r[k] = min(r[k], kc[k])
    m = (1 << sh) - 1
    for xr in range(W):
        kk = rk[W - 1 - xr + D]
        if kk != _KBIG:
            right[y, xr] = np.float32(min_d + (kk & m))


@nb.njit(cache=True, fastmath=True)
def _right_row(row: np.ndarray, min_d: int, rc: np.ndarray, ri: np.ndarray) -> None:
    """Right-image winners of one row of the volume, ``row`` (W, D): right pixel ``xr`` takes
    ``argmin_k row[xr + min_d + k, k]``; written to ``ri[xr + D]`` (-1 = none)."""
    W, D = row.shape
    for k in range(D):  # disparity-outer: the inner loop has no dependence between pixels
        d = min_d + k
        for xr in range(max(0, -d), min(W, W - d)):
            c = np.float32(row[xr + d, k])
            j = xr + D
            better = c < rc[j]
            ri[j] = k if better else ri[j]
            rc[j] = min(c, rc[j])


@nb.njit(cache=True)
def _right_row_reset(rc: np.ndarray, ri: np.ndarray) -> None:
    rc[:] = np.float32(np.inf)
    ri[:] = -1


@nb.njit(cache=True)
def _right_row_flush(y: int, min_d: int, D: int, ri: np.ndarray, right: np.ndarray) -> None:
    for xr in range(right.shape[1]):
        if ri[xr + D] >= 0:
            right[y, xr] = np.float32(min_d + ri[xr + D])


@nb.njit(cache=True)
def _wta_buffers(H: int, W: int, D: int):
    disp = np.empty((H, W), dtype=np.float32)
    idx = np.empty((H, W), dtype=np.int32)
    margin = np.empty((H, W), dtype=np.float32)
    unique = np.empty((H, W), dtype=np.bool_)
    right = np.full((H, W), np.nan, dtype=np.float32)
    rc = np.empty(W + D, dtype=np.float32)
    ri = np.empty(W + D, dtype=np.int32)
    return disp, idx, margin, unique, right, rc, ri


@nb.njit(cache=True, fastmath=True)
def _wta_kernel(vol: np.ndarray, min_d: int, uniq: float, mode: int, want_right: bool):
    H, W, D = vol.shape
    disp, idx, margin, unique, right, rc, ri = _wta_buffers(H, W, D)
    for y in range(H):
        _right_row_reset(rc, ri)
        for x in range(W):
            _wta_pixel(vol[y, x], y, x, min_d, uniq, mode, disp, idx, margin, unique)
        if want_right:
            _right_row(vol[y], min_d, rc, ri)
            _right_row_flush(y, min_d, D, ri, right)
    return disp, idx, margin, unique, right


def winner_takes_all(
    volume: np.ndarray,
    min_disparity: int,
    *,
    uniqueness: float = 0.0,
    subpixel: str = "parabola",
    with_right: bool = False,
) -> WTAResult:
    """Left-image disparity by winner-takes-all over the volume.

    Args:
        volume: ``(H, W, D)`` cost volume, lower is better; index k is disparity ``min + k``.
        min_disparity: disparity of index 0, pixels.
        uniqueness: a winner is unique when every cost at least 2 indices away exceeds it by
            this ratio (0.1 = 10 %, as OpenCV's ``uniquenessRatio=10``); 0 accepts all.
        subpixel: ``"parabola"``, ``"equiangular"`` or ``"none"``.
        with_right: also derive the right-image disparity (see :func:`right_disparity`) in
            the same pass over the volume.

    Returns:
        :class:`WTAResult`.
    """
    volume = check_volume(volume)
    min_d, _ = check_range(min_disparity, volume.shape[2])
    if uniqueness < 0:
        raise InputError(f"uniqueness ratio must be >= 0, got {uniqueness}")
    disp, idx, margin, unique, right = _wta_kernel(
        volume, min_d, float(uniqueness), _mode_code(subpixel), bool(with_right)
    )
    return WTAResult(disp, idx, margin, unique, right if with_right else None)


def right_disparity(volume: np.ndarray, min_disparity: int) -> np.ndarray:
    """Right-image disparity from the left cost volume (no second matching pass).

    Right pixel ``(xr, y)`` takes ``argmin_k volume[y, xr + min + k, k]``.

    Args:
        volume: ``(H, W, D)`` left cost volume.
        min_disparity: disparity of index 0, pixels.

    Returns:
        ``(H, W)`` float32 integer disparities of the right image, NaN where no left pixel
        of the range is inside the image.
    """
    volume = check_volume(volume)
    min_d, _ = check_range(min_disparity, volume.shape[2])
    return _wta_kernel(volume, min_d, 0.0, 0, True)[4]
