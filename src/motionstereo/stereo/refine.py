"""Disparity refinement: sub-pixel fits, hole filling, median and bilateral filtering.

Filling follows Zbontar & LeCun (2016) / Mei et al. (2011): a pixel that failed the left-right
check as a *mismatch* takes the median of the first reliable disparity met along 16 directions;
an *occluded* pixel takes the background (the smaller) of the nearest reliable disparities to
its left and right on the same row, since occluded pixels belong to the farther surface.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from motionstereo.errors import InputError
from motionstereo.stereo._checks import check_image, check_map, check_volume, to_gray
from motionstereo.stereo._kernels import _box_subpixel_kernel, _subpixel_kernel
from motionstereo.stereo._kernels import subpixel_offset as subpixel_offset

SUBPIXEL_MODES = ("none", "parabola", "equiangular")
#: the cost a sub-pixel fit is made on: the regularised (SGM) one, or the matching cost
SUBPIXEL_SOURCES = ("sgm", "cost")


def subpixel_refine(volume: np.ndarray, index: np.ndarray, *, mode: str = "parabola") -> np.ndarray:
    """Sub-pixel offsets of the winners of a cost volume.

    Args:
        volume: ``(H, W, D)`` cost volume, lower is better.
        index: ``(H, W)`` int32 winning disparity index (0..D-1).
        mode: ``"parabola"``, ``"equiangular"`` or ``"none"``.

    Returns:
        ``(H, W)`` float32 offsets in pixels, in ``[-0.5, 0.5]`` (0 at the range ends).
    """
    volume = check_volume(volume)
    check_map(index, volume.shape[:2], "disparity index", np.int32)
    return _subpixel_kernel(volume, index, _mode_code(mode))


def box_subpixel_refine(
    volume: np.ndarray,
    index: np.ndarray,
    *,
    radius: int = 2,
    mode: str = "equiangular",
    min_slope: float = 0.0,
) -> np.ndarray:
    """Sub-pixel offsets of given winners, fitted to the cost summed over a box.

    SGM pulls the costs beside its winner towards each other (a path may step by one
    disparity for only ``P1``), so a fit to the regularised costs reads sub-pixel disparities
    towards whole pixels ("pixel locking", up to 0.19 px for the ``motion`` preset on a
    belt texture: ``benchmarks/subpixel_bias.py``). This fit takes the winners (from SGM) and
    fits ``mode`` to the *matching* costs at ``index - 1, index, index + 1``, which no path
    penalty has touched, summed over the ``(2 radius + 1)^2`` box around each pixel; the box
    averages out the single pixel's noise. (Summing only the box's pixels whose winner is
    within 1 of the centre's was tried: more object pixels lost beside the walls of a box.)

    Args:
        volume: ``(H, W, D)`` matching cost volume (before SGM), lower is better.
        index: ``(H, W)`` int32 winning disparity index (0..D-1), e.g. SGM's.
        radius: box radius, pixels (0: the pixel alone).
        mode: ``"parabola"``, ``"equiangular"`` or ``"none"``.
        min_slope: NaN where the box's cost rises by less than this (cost units per box
            pixel) from the winner to the higher of its neighbours: on a surface of little
            texture the matching cost is nearly flat and its fit is noise.

    Returns:
        ``(H, W)`` float32 offsets in pixels, in ``[-0.5, 0.5]`` (0 at the range ends), NaN
        where the cost is flatter than ``min_slope`` (or, with 0, higher at the winner than
        at both neighbours).
    """
    volume = check_volume(volume)
    check_map(index, volume.shape[:2], "disparity index", np.int32)
    if radius < 0:
        raise InputError(f"sub-pixel box radius must be >= 0, got {radius}")
    H, W, D = volume.shape
    integer = np.issubdtype(volume.dtype, np.integer)
    if integer and int(np.iinfo(volume.dtype).max) * min(2 * radius + 1, H) >= 2**31:
        raise InputError(f"sub-pixel box of radius {radius} overflows {volume.dtype} sums")
    col = np.zeros(W * D, dtype=np.int32 if integer else np.float64)
    return _box_subpixel_kernel(
        np.ascontiguousarray(volume), index, int(radius), _mode_code(mode), col, float(min_slope)
    )


def _mode_code(mode: str) -> int:
    if mode not in SUBPIXEL_MODES:
        raise InputError(f"sub-pixel mode must be one of {SUBPIXEL_MODES}, got {mode!r}")
    return SUBPIXEL_MODES.index(mode)


# 16 directions (dx, dy), as in Mei et al. / Zbontar & LeCun
_DIRS16 = np.array(
    [
        [1, 0],
        [2, 1],
        [1, 1],
        [1, 2],
        [0, 1],
        [-1, 2],
        [-1, 1],
        [-2, 1],
        [-1, 0],
        [-2, -1],
        [-1, -1],
        [-1, -2],
        [0, -1],
        [1, -2],
        [1, -1],
        [2, -1],
    ],
    dtype=np.int64,
)


@nb.njit(cache=True, nogil=True)
def _fill_kernel(
    disp: np.ndarray,
    reliable: np.ndarray,
    mismatch: np.ndarray,
    occluded: np.ndarray,
    dirs: np.ndarray,
    max_steps: int,
) -> np.ndarray:
    H, W = disp.shape
    out = disp.copy()
    vals = np.empty(16, dtype=np.float32)
    # nearest reliable to the left / right on each row
    left = np.empty((H, W), dtype=np.float32)
    right = np.empty((H, W), dtype=np.float32)
    for y in range(H):
        last = np.float32(np.nan)
        for x in range(W):
            if reliable[y, x]:
                last = disp[y, x]
            left[y, x] = last
        last = np.float32(np.nan)
        for x in range(W - 1, -1, -1):
            if reliable[y, x]:
                last = disp[y, x]
            right[y, x] = last
    for y in range(H):
        for x in range(W):
            if reliable[y, x]:
                continue
            if mismatch[y, x]:
                n = 0
                for j in range(16):
                    dx = dirs[j, 0]
                    dy = dirs[j, 1]
                    xx = x + dx
                    yy = y + dy
                    s = 0
                    while 0 <= xx < W and 0 <= yy < H and s < max_steps:
                        if reliable[yy, xx]:
                            vals[n] = disp[yy, xx]
                            n += 1
                            break
                        xx += dx
                        yy += dy
                        s += 1
                if n > 0:
                    v = np.sort(vals[:n])
                    out[y, x] = (
                        v[n // 2] if n % 2 == 1 else np.float32(0.5 * (v[n // 2 - 1] + v[n // 2]))
                    )
                    continue
            if occluded[y, x] or mismatch[y, x]:
                a = left[y, x]
                b = right[y, x]
                if math.isnan(a):
                    out[y, x] = b
                elif math.isnan(b):
                    out[y, x] = a
                else:
                    out[y, x] = min(a, b)
    return out


def fill_invalid(
    disparity: np.ndarray,
    reliable: np.ndarray,
    *,
    mismatch: np.ndarray,
    occluded: np.ndarray,
    max_steps: int = 256,
) -> np.ndarray:
    """Fill unreliable disparities from reliable neighbours.

    Args:
        disparity: ``(H, W)`` float32 disparity, pixels (values under unreliable pixels ignored).
        reliable: ``(H, W)`` bool, pixels whose disparity is trusted.
        mismatch: ``(H, W)`` bool, pixels to fill by the 16-direction median.
        occluded: ``(H, W)`` bool, pixels to fill from the background side along the row.
        max_steps: how far (steps) each of the 16 rays looks.

    Returns:
        ``(H, W)`` float32; pixels that are unreliable and neither mismatch nor occluded, or
        for which nothing reliable was found, keep their input value.
    """
    if not isinstance(disparity, np.ndarray) or disparity.ndim != 2:
        raise InputError("disparity must be a 2-D array")
    shape = disparity.shape
    for name, m in (("reliable", reliable), ("mismatch", mismatch), ("occluded", occluded)):
        check_map(m, shape, f"{name} mask", np.bool_)
    return _fill_kernel(
        np.ascontiguousarray(disparity, dtype=np.float32),
        reliable,
        mismatch,
        occluded,
        _DIRS16,
        int(max_steps),
    )


@nb.njit(cache=True, nogil=True)
def _nan_median(disp: np.ndarray, r: int) -> np.ndarray:
    H, W = disp.shape
    out = np.empty_like(disp)
    buf = np.empty((2 * r + 1) ** 2, dtype=np.float32)
    for y in range(H):
        for x in range(W):
            if math.isnan(disp[y, x]):
                out[y, x] = disp[y, x]
                continue
            n = 0
            for yy in range(max(y - r, 0), min(y + r + 1, H)):
                for xx in range(max(x - r, 0), min(x + r + 1, W)):
                    v = disp[yy, xx]
                    if not math.isnan(v):
                        buf[n] = v
                        n += 1
            s = np.sort(buf[:n])
            out[y, x] = s[n // 2]
    return out


def median_filter(disparity: np.ndarray, *, size: int = 5) -> np.ndarray:
    """Median filter that ignores NaN (NaN pixels stay NaN).

    Args:
        disparity: ``(H, W)`` float32 disparity, pixels.
        size: odd window side (3 or 5 typical).

    Returns:
        ``(H, W)`` float32 filtered disparity.
    """
    if not isinstance(disparity, np.ndarray) or disparity.ndim != 2:
        raise InputError("disparity must be a 2-D array")
    if size < 1 or size % 2 == 0:
        raise InputError(f"median size must be odd and >= 1, got {size}")
    d = np.ascontiguousarray(disparity, dtype=np.float32)
    if size in (3, 5) and not np.isnan(d).any():
        import cv2

        return cv2.medianBlur(d, size)
    return _nan_median(d, size // 2)


@nb.njit(cache=True, nogil=True)
def _joint_bilateral(
    disp: np.ndarray, guide: np.ndarray, r: int, ss: float, sc: float, sd: float
) -> np.ndarray:
    H, W = disp.shape
    out = np.empty_like(disp)
    inv_s = -0.5 / (ss * ss)
    inv_c = -0.5 / (sc * sc)
    inv_d = -0.5 / (sd * sd) if sd > 0 else 0.0
    for y in range(H):
        for x in range(W):
            d0 = disp[y, x]
            if math.isnan(d0):
                out[y, x] = d0
                continue
            g0 = float(guide[y, x])
            acc = 0.0
            wsum = 0.0
            for yy in range(max(y - r, 0), min(y + r + 1, H)):
                for xx in range(max(x - r, 0), min(x + r + 1, W)):
                    v = disp[yy, xx]
                    if math.isnan(v):
                        continue
                    dg = float(guide[yy, xx]) - g0
                    dd = float(v) - d0
                    w = math.exp(
                        ((yy - y) ** 2 + (xx - x) ** 2) * inv_s + dg * dg * inv_c + dd * dd * inv_d
                    )
                    acc += w * v
                    wsum += w
            out[y, x] = np.float32(acc / wsum)
    return out


def bilateral_filter(
    disparity: np.ndarray,
    image: np.ndarray,
    *,
    radius: int = 3,
    sigma_space: float = 2.0,
    sigma_colour: float = 10.0,
    sigma_disparity: float = 2.0,
) -> np.ndarray:
    """Edge-preserving joint bilateral filter of a disparity map, guided by the left image.

    Weights: ``exp(-r^2 / 2 s_s^2 - dI^2 / 2 s_c^2 - dd^2 / 2 s_d^2)``; NaN pixels are skipped
    and stay NaN.

    Args:
        disparity: ``(H, W)`` float32 disparity, pixels.
        image: ``(H, W)`` or ``(H, W, 3)`` uint8 guide of the same size.
        radius: window radius, pixels.
        sigma_space: spatial sigma, pixels.
        sigma_colour: guide-intensity sigma, levels.
        sigma_disparity: disparity sigma, pixels (0 = no disparity term).

    Returns:
        ``(H, W)`` float32 filtered disparity.
    """
    image = check_image(image, "bilateral guide image")
    if not isinstance(disparity, np.ndarray) or disparity.shape != image.shape[:2]:
        raise InputError(
            f"disparity {getattr(disparity, 'shape', None)} and guide {image.shape[:2]} "
            "differ in size"
        )
    if radius < 1 or sigma_space <= 0 or sigma_colour <= 0 or sigma_disparity < 0:
        raise InputError("bilateral filter needs radius >= 1 and positive sigmas")
    return _joint_bilateral(
        np.ascontiguousarray(disparity, dtype=np.float32),
        to_gray(image),
        int(radius),
        float(sigma_space),
        float(sigma_colour),
        float(sigma_disparity),
    )


@nb.njit(cache=True, nogil=True)  # no fastmath: it tests for NaN (fastmath assumes none)
def _lk_kernel(
    disp: np.ndarray, left: np.ndarray, right: np.ndarray, r: int, iters: int, max_step: float
) -> np.ndarray:
    H, W = disp.shape
    out = disp.copy()
    # horizontal gradient of the right image (central differences)
    gx = np.zeros((H, W), dtype=np.float32)
    for y in range(H):
        for x in range(1, W - 1):
            gx[y, x] = np.float32(0.5) * (right[y, x + 1] - right[y, x - 1])
    for y in range(r, H - r):
        for x in range(r, W - r):
            d0 = disp[y, x]
            if math.isnan(d0):
                continue
            d = d0
            ok = True
            for _ in range(iters):
                num = 0.0
                den = 0.0
                sh = math.floor(-d)  # right abscissa xx - d = xx + sh + f
                f = -d - sh
                if x - r + sh < 1 or x + r + sh >= W - 2:
                    ok = False
                    break
                for yy in range(y - r, y + r + 1):
                    for xx in range(x - r, x + r + 1):
                        i0 = xx + sh
                        ir = (1.0 - f) * right[yy, i0] + f * right[yy, i0 + 1]
                        g = (1.0 - f) * gx[yy, i0] + f * gx[yy, i0 + 1]
                        e = left[yy, xx] - ir
                        num += g * e
                        den += g * g
                if not ok or den < 1e-3:
                    ok = False
                    break
                step = -num / den
                step = min(max(step, -0.5), 0.5)
                d += step
                if abs(step) < 1e-3:
                    break
            if ok and abs(d - d0) <= max_step:
                out[y, x] = np.float32(d)
    return out


def gradient_subpixel(
    disparity: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    *,
    radius: int = 2,
    iterations: int = 3,
    max_step: float = 1.0,
    blur_sigma: float = 0.7,
) -> np.ndarray:
    """Sub-pixel refinement by Gauss-Newton on the intensities (1-D Lucas-Kanade along rows).

    For each pixel, minimises ``sum_w (I_L(x, y) - I_R(x - d, y))^2`` over a
    ``(2r+1)^2`` window, starting from the given disparity; this removes the "pixel locking"
    bias of cost-curve fits. Pixels where the fit fails or moves more than ``max_step`` keep
    their input value; NaN stays NaN.

    Args:
        disparity: ``(H, W)`` float32 disparity, pixels.
        left, right: ``(H, W)`` or ``(H, W, 3)`` uint8 images of the same size.
        radius: window radius, pixels.
        iterations: Gauss-Newton iterations (each step clipped to 0.5 px).
        max_step: largest accepted total change, pixels.
        blur_sigma: Gaussian pre-smoothing of both images, pixels (0 = none).

    Returns:
        ``(H, W)`` float32 refined disparity.
    """
    left = check_image(left, "left image")
    right = check_image(right, "right image")
    if left.shape != right.shape:
        raise InputError(f"left and right images differ in size: {left.shape} vs {right.shape}")
    check_map(disparity, left.shape[:2], "disparity")
    if radius < 1 or iterations < 1 or max_step <= 0:
        raise InputError("gradient sub-pixel needs radius >= 1, iterations >= 1, max_step > 0")
    import cv2

    lg = to_gray(left).astype(np.float32)
    rg = to_gray(right).astype(np.float32)
    if blur_sigma > 0:
        lg = cv2.GaussianBlur(lg, (0, 0), blur_sigma)
        rg = cv2.GaussianBlur(rg, (0, 0), blur_sigma)
    return _lk_kernel(
        np.ascontiguousarray(disparity, dtype=np.float32),
        lg,
        rg,
        int(radius),
        int(iterations),
        float(max_step),
    )
