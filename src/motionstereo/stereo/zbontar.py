"""Stages of Zbontar & LeCun's MC-CNN pipeline (JMLR 2016) that the generic matcher lacks.

* :func:`sgm_zbontar`: semi-global matching with their penalty rule. Along a path ``r`` the
  penalties depend on the intensity step in *both* images: ``D1 = |I_L(p) - I_L(p - r)|`` and
  ``D2 = |I_R(p - d) - I_R(p - d - r)|`` (so the rule depends on the disparity ``d``);
  ``P1, P2`` as given when both are below ``tau``, divided by ``Q2`` when both are above it,
  by ``Q1`` otherwise; on vertical paths ``P1`` is further divided by ``V``.
* :func:`threshold_blur`: their last refinement step, a Gaussian mean of the disparity over
  the neighbours whose disparity is within ``threshold`` of the centre's.

Both default to off in :class:`~motionstereo.stereo.matcher.MatcherConfig`
(``sgm_rule="hirschmuller"``, ``blur_sigma=0``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from motionstereo.errors import InputError
from motionstereo.stereo._checks import check_image, check_range, check_volume, to_gray

_BIG = np.float32(1e30)
#: (dx, dy) of the paths: 4 = horizontal and vertical, 8 = plus the diagonals
_DIRS = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, 1), (1, -1), (-1, -1))


def normalized_guide(image: np.ndarray) -> np.ndarray:
    """Grey image normalised to zero mean and unit standard deviation (as MC-CNN's inputs),
    the default guide of :func:`sgm_zbontar`.

    Args:
        image: ``(H, W)`` or ``(H, W, 3)`` uint8 image.

    Returns:
        ``(H, W)`` float32.
    """
    g = to_gray(check_image(image, "SGM guide image")).astype(np.float32)
    std = float(g.std())
    return ((g - float(g.mean())) / (std if std > 0 else 1.0)).astype(np.float32)


@nb.njit(cache=True, nogil=True, fastmath=True)
def _path(
    C: np.ndarray,
    gl: np.ndarray,
    gr: np.ndarray,
    min_d: int,
    dx: int,
    dy: int,
    p1: float,
    p2: float,
    tau: float,
    q1: float,
    q2: float,
    v: float,
    S: np.ndarray,
) -> None:
    """Add the path costs ``L_r`` of direction ``(dx, dy)`` to ``S``.

    Path rows hold ``D + 2`` entries with a large sentinel at both ends, so that the
    neighbours ``d - 1`` and ``d + 1`` need no test; the right image's steps are classified
    once per row, and the penalties come from a 3-entry table indexed by the number of images
    (0, 1, 2) that step by ``tau`` or more.
    """
    H, W, D = C.shape
    prev = np.full((W, D + 2), _BIG, dtype=np.float32)
    cur = np.full((W, D + 2), _BIG, dtype=np.float32)
    pmin = np.zeros(W, dtype=np.float32)
    cmin = np.zeros(W, dtype=np.float32)
    rstep = np.zeros(W, dtype=np.int32)
    t1 = np.empty(3, dtype=np.float32)
    t2 = np.empty(3, dtype=np.float32)
    vdiv = np.float32(v) if dx == 0 else np.float32(1.0)
    for j, q in enumerate((1.0, q1, q2)):
        t1[j] = np.float32(p1) / np.float32(q) / vdiv
        t2[j] = np.float32(p2) / np.float32(q)
    ftau = np.float32(tau)
    # a right pixel whose predecessor is outside the image counts as a step of 10 (Zbontar)
    out_step = 1 if np.float32(10.0) >= ftau else 0
    for iy in range(H):
        y = iy if dy >= 0 else H - 1 - iy
        yp = y - dy
        row_ok = 0 <= yp < H
        if row_ok:
            for xr in range(W):
                xrp = xr - dx
                if 0 <= xrp < W:
                    rstep[xr] = 1 if abs(gr[y, xr] - gr[yp, xrp]) >= ftau else 0
                else:
                    rstep[xr] = out_step
        for ix in range(W):
            x = ix if dx >= 0 else W - 1 - ix
            xp = x - dx
            lc = cur[x]
            if not row_ok or xp < 0 or xp >= W:
                m = _BIG
                for k in range(D):
                    c = np.float32(C[y, x, k])
                    lc[k + 1] = c
                    m = min(m, c)
                cmin[x] = m
                continue
            if dy == 0:
                lp = cur[xp]
                mp = cmin[xp]
            else:
                lp = prev[xp]
                mp = pmin[xp]
            lstep = 1 if abs(gl[y, x] - gl[yp, xp]) >= ftau else 0
            x0 = x - min_d
            m = _BIG
            for k in range(D):
                xr = x0 - k
                cls = lstep + (rstep[xr] if 0 <= xr < W else out_step)
                best = min(min(lp[k + 1], min(lp[k], lp[k + 2]) + t1[cls]), mp + t2[cls])
                val = np.float32(C[y, x, k]) + best - mp
                lc[k + 1] = val
                m = min(m, val)
            cmin[x] = m
        for x in range(W):
            srow = S[y, x]
            crow = cur[x]
            for k in range(D):
                srow[k] += crow[k + 1]
        prev, cur = cur, prev
        pmin, cmin = cmin, pmin


def sgm_zbontar(
    volume: np.ndarray,
    left_guide: np.ndarray,
    right_guide: np.ndarray,
    min_disparity: int,
    *,
    paths: int = 4,
    P1: float = 2.3,
    P2: float = 24.3,
    tau: float = 0.08,
    Q1: float = 4.0,
    Q2: float = 8.0,
    V: float = 1.5,
) -> np.ndarray:
    """Semi-global aggregation with Zbontar & LeCun's two-image penalty rule.

    Defaults are their Middlebury MC-CNN-fast values (``sgm_P1 2.3``, ``sgm_P2 24.3``,
    ``sgm_Q1 4``, ``sgm_Q2 8``, ``sgm_V 1.5``, ``sgm_D 0.08`` on images normalised to zero
    mean and unit standard deviation).

    Args:
        volume: ``(H, W, D)`` cost volume, lower is better; index ``k`` is disparity
            ``min_disparity + k``.
        left_guide, right_guide: ``(H, W)`` float grey images the intensity steps are measured
            on (for MC-CNN: the normalised grey images the network saw).
        min_disparity: disparity of index 0, pixels.
        paths: 4 (horizontal and vertical, as in the paper) or 8 (plus the diagonals).
        P1, P2: penalties for a disparity change of 1 and of more, cost units, on flat paths.
        tau: intensity-step threshold, in the guides' units.
        Q1: divisor of both penalties when one of the two steps reaches ``tau``.
        Q2: divisor when both do.
        V: further divisor of ``P1`` on vertical paths.

    Returns:
        ``(H, W, D)`` float32 summed path costs.
    """
    vol = check_volume(volume)
    min_d, _ = check_range(min_disparity, vol.shape[2])
    H, W = vol.shape[:2]
    guides = []
    for name, g in (("left guide", left_guide), ("right guide", right_guide)):
        g = np.asarray(g)
        if g.shape != (H, W):
            raise InputError(f"SGM {name} {g.shape} and cost volume {(H, W)} differ in size")
        guides.append(np.ascontiguousarray(g, dtype=np.float32))
    if paths not in (4, 8):
        raise InputError(f"SGM paths must be 4 or 8, got {paths}")
    if not (0 <= P1 <= P2):
        raise InputError(f"SGM penalties need 0 <= P1 <= P2, got P1={P1}, P2={P2}")
    if not (tau >= 0 and Q1 >= 1 and Q2 >= 1 and V >= 1):
        raise InputError(f"need tau >= 0 and Q1, Q2, V >= 1; got {tau}, {Q1}, {Q2}, {V}")
    vol = np.ascontiguousarray(vol)
    S = np.zeros(vol.shape, dtype=np.float32)
    for dx, dy in _DIRS[:paths]:
        _path(vol, guides[0], guides[1], min_d, dx, dy, P1, P2, tau, Q1, Q2, V, S)
    return S


@nb.njit(cache=True, nogil=True)
def _threshold_blur(disp: np.ndarray, kernel: np.ndarray, r: int, t: float) -> np.ndarray:
    H, W = disp.shape
    out = np.empty_like(disp)
    for y in range(H):
        for x in range(W):
            d0 = disp[y, x]
            if math.isnan(d0):
                out[y, x] = d0
                continue
            acc = 0.0
            wsum = 0.0
            for yy in range(max(y - r, 0), min(y + r + 1, H)):
                krow = kernel[yy - y + r]
                for xx in range(max(x - r, 0), min(x + r + 1, W)):
                    v = disp[yy, xx]
                    if not math.isnan(v) and abs(v - d0) < t:
                        w = krow[xx - x + r]
                        acc += w * v
                        wsum += w
            out[y, x] = np.float32(acc / wsum)
    return out


def threshold_blur(
    disparity: np.ndarray, *, sigma: float = 6.0, threshold: float = 2.0
) -> np.ndarray:
    """Gaussian mean of the disparity over neighbours closer than ``threshold`` to the centre.

    Zbontar & LeCun's final step (``mean2d``; Middlebury fast: sigma 6, threshold 2): it
    smooths inside surfaces and leaves discontinuities alone. NaN pixels are skipped and stay
    NaN.

    Args:
        disparity: ``(H, W)`` float32 disparity, pixels.
        sigma: spatial sigma, pixels (window radius ``ceil(3 sigma)``).
        threshold: largest disparity difference to the centre that takes part, pixels.

    Returns:
        ``(H, W)`` float32 filtered disparity.
    """
    if not isinstance(disparity, np.ndarray) or disparity.ndim != 2:
        raise InputError("disparity must be a 2-D array")
    if not (sigma > 0 and threshold > 0):
        raise InputError(f"threshold blur needs sigma > 0 and threshold > 0: {sigma}, {threshold}")
    r = math.ceil(3.0 * sigma)
    ax = np.arange(-r, r + 1, dtype=np.float64)
    kernel = np.exp(-(ax[:, None] ** 2 + ax[None, :] ** 2) / (2.0 * sigma * sigma))
    return _threshold_blur(
        np.ascontiguousarray(disparity, dtype=np.float32), kernel, r, float(threshold)
    )
