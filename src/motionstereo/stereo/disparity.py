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


@nb.njit(cache=True, nogil=True, fastmath=True)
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


@nb.njit(cache=True, nogil=True, fastmath=True)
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


@nb.njit(cache=True, nogil=True)
def _right_row_reset(rc: np.ndarray, ri: np.ndarray) -> None:
    rc[:] = np.float32(np.inf)
    ri[:] = -1


@nb.njit(cache=True, nogil=True)
def _right_row_flush(y: int, min_d: int, D: int, ri: np.ndarray, right: np.ndarray) -> None:
    for xr in range(right.shape[1]):
        if ri[xr + D] >= 0:
            right[y, xr] = np.float32(min_d + ri[xr + D])


@nb.njit(cache=True, nogil=True)
def _wta_buffers(H: int, W: int, D: int):
    disp = np.empty((H, W), dtype=np.float32)
    idx = np.empty((H, W), dtype=np.int32)
    margin = np.empty((H, W), dtype=np.float32)
    unique = np.empty((H, W), dtype=np.bool_)
    right = np.full((H, W), np.nan, dtype=np.float32)
    rc = np.empty(W + D, dtype=np.float32)
    ri = np.empty(W + D, dtype=np.int32)
    return disp, idx, margin, unique, right, rc, ri


@nb.njit(cache=True, nogil=True, fastmath=True)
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
