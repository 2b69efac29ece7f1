"""Cross-based cost aggregation (Zhang et al. 2009, with the arm rules of Mei et al. 2011)."""

from __future__ import annotations

import numba as nb
import numpy as np

from motionstereo.errors import InputError
from motionstereo.stereo._checks import check_image, check_volume


@nb.njit(cache=True, nogil=True)
def _colour_diff(img: np.ndarray, y0: int, x0: int, y1: int, x1: int) -> int:
    m = 0
    for c in range(img.shape[2]):
        d = abs(np.int32(img[y0, x0, c]) - np.int32(img[y1, x1, c]))
        if d > m:
            m = d
    return m


@nb.njit(cache=True, nogil=True)
def _arms_kernel(img: np.ndarray, L1: int, L2: int, tau1: int, tau2: int) -> np.ndarray:
    H, W = img.shape[0], img.shape[1]
    arms = np.zeros((4, H, W), dtype=np.int16)  # left, right, up, down
    for y in range(H):
        for x in range(W):
            for a in range(4):
                dx = -1 if a == 0 else (1 if a == 1 else 0)
                dy = -1 if a == 2 else (1 if a == 3 else 0)
                n = 0
                for s in range(1, L1):
                    xx = x + dx * s
                    yy = y + dy * s
                    if xx < 0 or xx >= W or yy < 0 or yy >= H:
                        break
                    dc = _colour_diff(img, y, x, yy, xx)
                    if dc >= tau1:
                        break
                    if _colour_diff(img, yy, xx, yy - dy, xx - dx) >= tau1:
                        break
                    if s >= L2 and dc >= tau2:
                        break
                    n = s
                arms[a, y, x] = n
    return arms


@nb.njit(cache=True, nogil=True)
def _pass_h(vol: np.ndarray, arms: np.ndarray, cnt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    H, W, D = vol.shape
    out = np.empty_like(vol)
    cout = np.empty_like(cnt)
    pref = np.zeros((W + 1, D), dtype=np.float64)
    cpref = np.zeros(W + 1, dtype=np.float64)
    for y in range(H):
        for x in range(W):
            for d in range(D):
                pref[x + 1, d] = pref[x, d] + vol[y, x, d]
            cpref[x + 1] = cpref[x] + cnt[y, x]
        for x in range(W):
            lo = x - arms[0, y, x]
            hi = x + arms[1, y, x] + 1
            for d in range(D):
                out[y, x, d] = np.float32(pref[hi, d] - pref[lo, d])
            cout[y, x] = np.float32(cpref[hi] - cpref[lo])
    return out, cout


@nb.njit(cache=True, nogil=True)
def _pass_v(vol: np.ndarray, arms: np.ndarray, cnt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    H, W, D = vol.shape
    out = np.empty_like(vol)
    cout = np.empty_like(cnt)
    pref = np.zeros((H + 1, D), dtype=np.float64)
    cpref = np.zeros(H + 1, dtype=np.float64)
    for x in range(W):
        for y in range(H):
            for d in range(D):
                pref[y + 1, d] = pref[y, d] + vol[y, x, d]
            cpref[y + 1] = cpref[y] + cnt[y, x]
        for y in range(H):
            lo = y - arms[2, y, x]
            hi = y + arms[3, y, x] + 1
            for d in range(D):
                out[y, x, d] = np.float32(pref[hi, d] - pref[lo, d])
            cout[y, x] = np.float32(cpref[hi] - cpref[lo])
    return out, cout


@nb.njit(cache=True, nogil=True)
def _normalise(vol: np.ndarray, cnt: np.ndarray) -> None:
    H, W, D = vol.shape
    for y in range(H):
        for x in range(W):
            inv = np.float32(1.0) / cnt[y, x]
            for d in range(D):
                vol[y, x, d] *= inv


def cross_arms(
    image: np.ndarray, *, L1: int = 34, L2: int = 17, tau1: int = 20, tau2: int = 6
) -> np.ndarray:
    """Support-region arms of every pixel (Mei et al. 2011 rules).

    Args:
        image: ``(H, W)`` or ``(H, W, 3)`` uint8 guide (the left image).
        L1: longest arm, pixels; L2: beyond it the colour limit tightens to tau2.
        tau1, tau2: colour limits, intensity levels (max over channels).

    Returns:
        ``(4, H, W)`` int16 arm lengths in pixels: left, right, up, down (0 = centre only).
    """
    image = check_image(image, "aggregation guide image")
    if not (L1 >= 1 and 0 <= L2 <= L1 and tau1 > 0 and tau2 > 0):
        raise InputError(f"cross arms need L1 >= L2 >= 0, tau > 0; got {L1}, {L2}, {tau1}, {tau2}")
    img = image if image.ndim == 3 else image[:, :, None]
    return _arms_kernel(np.ascontiguousarray(img), int(L1), int(L2), int(tau1), int(tau2))


def cross_aggregate(
    volume: np.ndarray,
    image: np.ndarray,
    *,
    iterations: int = 2,
    L1: int = 34,
    L2: int = 17,
    tau1: int = 20,
    tau2: int = 6,
    arms: np.ndarray | None = None,
) -> np.ndarray:
    """Average a cost volume over each pixel's cross-based support region.

    Iterations alternate horizontal-then-vertical and vertical-then-horizontal integration, as
    in Mei et al.; each is a mean over the region, so the cost scale is kept.

    Args:
        volume: ``(H, W, D)`` cost volume (any real dtype; lower is better).
        image: ``(H, W)`` or ``(H, W, 3)`` uint8 guide of the same size (the left image).
        iterations: number of aggregation passes (Mei: 4), >= 1.
        L1, L2, tau1, tau2: arm rules, see :func:`cross_arms`.
        arms: precomputed ``(4, H, W)`` arms (skips :func:`cross_arms`).

    Returns:
        ``(H, W, D)`` float32 aggregated costs.
    """
    volume = check_volume(volume)
    image = check_image(image, "aggregation guide image")
    if image.shape[:2] != volume.shape[:2]:
        raise InputError(
            f"guide image {image.shape[:2]} and cost volume {volume.shape[:2]} differ in size"
        )
    if int(iterations) < 1:
        raise InputError(f"aggregation iterations must be >= 1, got {iterations}")
    if arms is None:
        arms = cross_arms(image, L1=L1, L2=L2, tau1=tau1, tau2=tau2)
    elif arms.shape != (4, *volume.shape[:2]):
        raise InputError(f"arms have shape {arms.shape}, expected {(4, *volume.shape[:2])}")
    vol = np.ascontiguousarray(volume, dtype=np.float32)
    for it in range(int(iterations)):
        cnt = np.ones(volume.shape[:2], dtype=np.float32)
        if it % 2 == 0:
            vol, cnt = _pass_h(vol, arms, cnt)
            vol, cnt = _pass_v(vol, arms, cnt)
        else:
            vol, cnt = _pass_v(vol, arms, cnt)
            vol, cnt = _pass_h(vol, arms, cnt)
        _normalise(vol, cnt)
    return vol
