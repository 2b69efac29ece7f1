"""Dense belt travel from a predicted travel: the cheap per-frame estimator of a textured belt.

On a belt with texture, consecutive frames differ by a translation along +u that the previous
frame's travel predicts to within a few pixels. :class:`DenseTravelTracker` measures it from
every belt pixel of a sparse grid instead of detecting keypoints:

1. Search: the normalised cross-correlation of the two frames at every integer shift within
   ``search_px`` of the prediction (rows are epipolar lines: v held at 0), over the grid
   pixels that are belt in both frames. The peak must be inside the window and reach
   ``min_ncc``; it is refined by a parabola.
2. Fine: Gauss-Newton on ``curr(x + d) - prev(x) + c`` over the same grid (``d = (du, dv)``
   and a brightness offset ``c``), the later frame sampled exactly on its cubic B-spline
   (:func:`bspline_coefficients`, one prefilter per frame), with the spline's own
   derivatives as the Jacobian. The standard error comes from the residual.

An estimate that fails any test (window edge, weak peak, no convergence, too few pixels, too
uncertain) is reported as failed with its reason, so the caller measures the frame another way
(:class:`~motionstereo.motion.measure.BeltMotion` detects keypoints then).

The grid keeps about ``target_samples`` pixels (a stride of 4 at 1280x720, 2 at 640x360):
tens of thousands of pixels give the travel to about 0.002 px on the rendered lab belts, a
few times better than the keypoints' histogram mode, at a tenth of a SIFT detection's cost.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from motionstereo.errors import InputError
from motionstereo.motion.estimate import (
    Roi,
    TravelEstimate,
    as_float_gray,
    belt_pixels,
    same_frame,
)

SOURCE = "phase"
#: pole of the cubic B-spline's recursive prefilter
_Z1 = math.sqrt(3.0) - 2.0
#: Tukey's biweight cut-off, in robust standard deviations of the residuals (95 % efficiency)
_TUKEY = 4.685
#: grid pixels this close to the frame's edge are not used (the spline's taps and the
#: prefilter's boundary conditions reach that far)
_EDGE_PX = 4
#: rows the prefilter runs side by side (independent recursions: vector lanes)
_ROWS = 8


def bspline_coefficients(image: np.ndarray) -> np.ndarray:
    """Cubic B-spline coefficients of an image (mirror boundaries), same size.

    Sampling them with the cubic B-spline's weights interpolates the image exactly at the
    pixel centres (Unser's recursive prefilter, along the rows then the columns).

    Args:
        image: ``(H, W)`` float32 image, at least 4 x 4.

    Returns:
        ``(H, W)`` float32 coefficients.
    """
    a = np.ascontiguousarray(image, np.float32)
    if a.ndim != 2 or min(a.shape) < 4:
        raise InputError(f"expected an (H, W) image of at least 4x4 px, got shape {a.shape}")
    return _prefilter(a, _Z1)


@numba.njit(cache=True, nogil=True, inline="always")
def _prefilter_rows(s, z, gain, end, out):  # pragma: no cover - numba
    # along the rows (mirror boundaries; z ** 24 < 2e-14 bounds the causal start's sum),
    # _ROWS rows at a time side by side: each row's recursion is a chain of dependent steps,
    # so one row alone waits on every step; the same operations, 1.9x faster
    h, w = s.shape
    rows = np.zeros((w, _ROWS), np.float64)
    horizon = min(w, 24)
    for y0 in range(0, h, _ROWS):
        n = min(_ROWS, h - y0)
        for j in range(n):
            acc = 0.0
            zk = 1.0
            for k in range(horizon):
                acc += zk * s[y0 + j, k]
                zk *= z
            rows[0, j] = acc * gain
        for x in range(1, w):
            for j in range(_ROWS):  # (the lanes past the last row are left unused)
                if j < n:
                    rows[x, j] = gain * s[y0 + j, x] + z * rows[x - 1, j]
        for j in range(n):
            rows[w - 1, j] = end * (rows[w - 1, j] + z * rows[w - 2, j])
        for x in range(w - 2, -1, -1):
            for j in range(_ROWS):
                rows[x, j] = z * (rows[x + 1, j] - rows[x, j])
        for j in range(n):
            for x in range(w):
                out[y0 + j, x] = rows[x, j]


@numba.njit(cache=True, nogil=True)
def _prefilter(s, z):  # pragma: no cover - numba
    h, w = s.shape
    out = np.empty((h, w), np.float32)
    gain = (1.0 - z) * (1.0 - 1.0 / z)
    end = z / (z * z - 1.0)
    _prefilter_rows(s, z, gain, end, out)
    # along the columns, in place, a whole row at a time (contiguous)
    horizon = min(h, 24)
    first = np.zeros(w, np.float64)
    zk = 1.0
    for k in range(horizon):
        for x in range(w):
            first[x] += zk * out[k, x]
        zk *= z
    for x in range(w):
        out[0, x] = first[x] * gain
    for y in range(1, h):
        for x in range(w):
            out[y, x] = gain * out[y, x] + z * out[y - 1, x]
    for x in range(w):
        out[h - 1, x] = end * (out[h - 1, x] + z * out[h - 2, x])
    for y in range(h - 2, -1, -1):
        for x in range(w):
            out[y, x] = z * (out[y + 1, x] - out[y, x])
    return out


@numba.njit(cache=True, nogil=True)
def _weights(t):  # pragma: no cover - numba
    # cubic B-spline weights of the taps floor(p) - 1 .. floor(p) + 2 and their derivatives
    s = 1.0 - t
    w = np.empty(4)
    d = np.empty(4)
    w[0] = s * s * s / 6.0
    w[1] = (3.0 * t * t * t - 6.0 * t * t + 4.0) / 6.0
    w[2] = (3.0 * s * s * s - 6.0 * s * s + 4.0) / 6.0
    w[3] = t * t * t / 6.0
    d[0] = -0.5 * s * s
    d[1] = 1.5 * t * t - 2.0 * t
    d[2] = -(1.5 * s * s - 2.0 * s)
    d[3] = 0.5 * t * t
    return w, d


@numba.njit(cache=True, nogil=True)
def _ncc_window(prev, curr, okp, okc, stride, edge, lo, hi):  # pragma: no cover - numba
    # NCC of the grid pixels at integer shifts lo..hi along u; NaN where undefined
    h, w = prev.shape
    k = hi - lo + 1
    sums = np.zeros((k, 6))
    for y in range(edge, h - edge, stride):
        for x in range(edge, w - edge, stride):
            if not okp[y, x]:
                continue
            a = prev[y, x]
            for j in range(k):
                xc = x + lo + j
                if xc < edge or xc >= w - edge or not okc[y, xc]:
                    continue
                b = curr[y, xc]
                sums[j, 0] += 1.0
                sums[j, 1] += a
                sums[j, 2] += b
                sums[j, 3] += a * a
                sums[j, 4] += b * b
                sums[j, 5] += a * b
    out = np.full(k, np.nan)
    for j in range(k):
        n = sums[j, 0]
        if n < 16:
            continue
        va = sums[j, 3] - sums[j, 1] * sums[j, 1] / n
        vb = sums[j, 4] - sums[j, 2] * sums[j, 2] / n
        if va > 0 and vb > 0:
            out[j] = (sums[j, 5] - sums[j, 1] * sums[j, 2] / n) / math.sqrt(va * vb)
    return out


@numba.njit(cache=True, nogil=True)
def _sample(coef, y0, x0, wu, du_w, wv, dv_w):  # pragma: no cover - numba
    # spline value and its u, v derivatives from the 4 x 4 taps at (y0, x0)
    val = 0.0
    gu = 0.0
    gv = 0.0
    for j in range(4):
        rowv = 0.0
        rowd = 0.0
        for i in range(4):
            cij = coef[y0 + j, x0 + i]
            rowv += wu[i] * cij
            rowd += du_w[i] * cij
        val += wv[j] * rowv
        gu += wv[j] * rowd
        gv += dv_w[j] * rowv
    return val, gu, gv


@numba.njit(cache=True, nogil=True)
def _residuals(prev, coef, okp, okc, stride, edge, du, dv, r, gu, gv):  # pragma: no cover
    # r = curr(x + d) - prev(x) and the spline's derivatives (d curr/du, d curr/dv) at the
    # grid pixels x that are belt in both frames, into r, gu, gv; returns their number
    h, w = prev.shape
    iu, iv = math.floor(du), math.floor(dv)
    wu, du_w = _weights(du - iu)
    wv, dv_w = _weights(dv - iv)
    ru, rv = math.floor(du + 0.5), math.floor(dv + 0.5)
    n = 0
    for y in range(edge, h - edge, stride):
        y0 = y + iv - 1
        if y0 < 0 or y0 + 3 >= h or y + rv < 0 or y + rv >= h:
            continue
        for x in range(edge, w - edge, stride):
            if not okp[y, x]:
                continue
            x0 = x + iu - 1
            if x0 < 0 or x0 + 3 >= w or x + ru < 0 or x + ru >= w or not okc[y + rv, x + ru]:
                continue
            val, g_u, g_v = _sample(coef, y0, x0, wu, du_w, wv, dv_w)
            r[n] = val - prev[y, x]
            gu[n] = g_u
            gv[n] = g_v
            n += 1
    return n


@numba.njit(cache=True, nogil=True)
def _weighted_normal_equations(r, gu, gv, n, c, cutoff):  # pragma: no cover - numba
    # Tukey-weighted normal equations of r + c, J = (gu, gv, 1): residuals beyond cutoff
    # (what does not move like the belt: an object the segmenter missed) get no weight
    A = np.zeros((3, 3))
    b = np.zeros(3)
    rr = 0.0
    sw = 0.0
    for k in range(n):
        e = r[k] + c
        z = e / cutoff
        if z * z >= 1.0:
            continue
        wt = (1.0 - z * z) ** 2
        A[0, 0] += wt * gu[k] * gu[k]
        A[0, 1] += wt * gu[k] * gv[k]
        A[0, 2] += wt * gu[k]
        A[1, 1] += wt * gv[k] * gv[k]
        A[1, 2] += wt * gv[k]
        A[2, 2] += wt
        b[0] += wt * gu[k] * e
        b[1] += wt * gv[k] * e
        b[2] += wt * e
        rr += wt * e * e
        sw += wt
    A[1, 0] = A[0, 1]
    A[2, 0] = A[0, 2]
    A[2, 1] = A[1, 2]
    return A, b, rr, sw


class DenseTravelTracker:
    """Belt travel between consecutive frames, started from a predicted travel.

    Args:
        mask_margin_px: the foreground is grown by this many pixels (keeps the grid off the
            objects' edges and shadows).
        search_px: integer shifts searched on either side of the prediction, px.
        min_ncc: a correlation peak below this fails (belt without texture, or changed).
        target_samples: grid pixels aimed at (the stride is ``round(sqrt(belt px /
            target_samples))``, at least 1).
        max_sigma_px: an estimate with a larger standard error fails.
        min_samples: an estimate from fewer grid pixels fails.
        iterations: most Gauss-Newton steps.
        tol_px: the alignment has converged when a step is below this.
        max_step_px: the alignment may move at most this far from the correlation peak.
        correlation_px: residual correlation length, inflates the formal standard error where
            the grid is denser than it.
    """

    def __init__(
        self,
        *,
        mask_margin_px: int = 4,
        search_px: int = 4,
        min_ncc: float = 0.5,
        target_samples: int = 40_000,
        max_sigma_px: float = 0.05,
        min_samples: int = 2000,
        iterations: int = 10,
        tol_px: float = 1e-4,
        max_step_px: float = 1.5,
        correlation_px: float = 2.0,
    ) -> None:
        if search_px < 1 or target_samples < 100 or iterations < 1:
            raise InputError("search_px >= 1, target_samples >= 100 and iterations >= 1 needed")
        self.mask_margin_px = int(mask_margin_px)
        self.search_px = int(search_px)
        self.min_ncc = float(min_ncc)
        self.target_samples = int(target_samples)
        self.max_sigma_px = float(max_sigma_px)
        self.min_samples = int(min_samples)
        self.iterations = int(iterations)
        self.tol_px = float(tol_px)
        self.max_step_px = float(max_step_px)
        self.correlation_px = float(correlation_px)
        # the latest later frame's grey image and belt mask, with copies of the (frame,
        # foreground, roi) they came from: reused when it comes again as the earlier frame
        self._last: tuple[np.ndarray, np.ndarray | None, Roi | None, np.ndarray,
                          np.ndarray] | None = None

    def _frame(self, frame: np.ndarray, foreground: np.ndarray | None, roi: Roi | None,
               name: str) -> tuple[np.ndarray, np.ndarray]:
        """A frame's float grey image and belt mask (reused from the previous call's later
        frame when it is the same frame and foreground)."""
        cached = self._last
        fg = None if foreground is None else np.asarray(foreground)
        if (cached is not None and cached[2] == roi and same_frame(cached[0], frame)
                and same_frame(cached[1], fg)):
            return cached[3], cached[4]
        gray = np.ascontiguousarray(as_float_gray(frame, name))
        valid = belt_pixels(gray.shape, foreground=fg, roi=roi, dilate_px=self.mask_margin_px)
        return gray, valid

    def _correlation_peak(self, a: np.ndarray, b: np.ndarray, okp: np.ndarray,
                          okc: np.ndarray, stride: int,
                          predicted_px: float) -> float | TravelEstimate:
        """The coarse travel, px: the normalised cross-correlation's peak over the integer
        shifts within ``search_px`` of the prediction, refined by a parabola; a failed
        estimate (with its reason) when the peak is missing, at the window's edge or weak."""
        centre = math.floor(predicted_px + 0.5)
        lo, hi = centre - self.search_px, centre + self.search_px
        ncc = _ncc_window(a, b, okp, okc, stride, _EDGE_PX, lo, hi)
        if not np.any(np.isfinite(ncc)):
            return TravelEstimate.failed(SOURCE, "no overlap of belt pixels near the prediction")
        k = int(np.nanargmax(ncc))
        peak = float(ncc[k])
        if k in (0, len(ncc) - 1):
            return TravelEstimate.failed(
                SOURCE, f"correlation peak at the search window's edge ({lo + k:+d} px, "
                f"predicted {predicted_px:+.2f})")
        if peak < self.min_ncc:
            return TravelEstimate.failed(SOURCE, f"correlation peak {peak:.3f} below "
                                         f"{self.min_ncc} near the predicted travel")
        du0 = float(lo + k)
        if np.isfinite(ncc[k - 1]) and np.isfinite(ncc[k + 1]):
            den = ncc[k - 1] - 2 * ncc[k] + ncc[k + 1]
            if den < 0:
                du0 += float(np.clip(0.5 * (ncc[k - 1] - ncc[k + 1]) / den, -0.5, 0.5))
        return du0

    def estimate_frames(
        self,
        prev: np.ndarray,
        curr: np.ndarray,
        *,
        predicted_px: float,
        foreground_prev: np.ndarray | None = None,
        foreground_curr: np.ndarray | None = None,
        roi: Roi | None = None,
    ) -> TravelEstimate:
        """Belt travel from ``prev`` to ``curr``, near ``predicted_px``.

        Args:
            prev, curr: ``(H, W)`` or ``(H, W, 3)`` aligned frames.
            predicted_px: the travel expected (e.g. the previous frame's), px along +u.
            foreground_prev, foreground_curr: optional ``(H, W)`` maps, non-zero on objects
                and on anything else that is not belt.
            roi: optional ``(x0, y0, w, h)`` measurement region.

        Returns:
            A :class:`TravelEstimate` (``source="phase"``); failed, with the reason, when any
            test fails.
        """
        if np.shape(prev)[:2] != np.shape(curr)[:2]:
            return TravelEstimate.failed(
                SOURCE, f"frame shapes differ: {np.shape(prev)} vs {np.shape(curr)}")
        a, okp = self._frame(prev, foreground_prev, roi, "prev")
        b, okc = self._frame(curr, foreground_curr, roi, "curr")
        fg = None if foreground_curr is None else np.array(foreground_curr)
        self._last = (np.array(curr), fg, roi, b, okc)
        if not math.isfinite(predicted_px):
            return TravelEstimate.failed(SOURCE, "no predicted travel")
        if min(a.shape) < 2 * _EDGE_PX + 8:
            return TravelEstimate.failed(SOURCE, f"frames too small ({a.shape})")
        count = int(np.count_nonzero(okp))
        if count < self.min_samples:
            return TravelEstimate.failed(SOURCE, f"too few belt pixels ({count})")
        stride = max(1, round(math.sqrt(count / self.target_samples)))
        du0 = self._correlation_peak(a, b, okp, okc, stride, predicted_px)
        if isinstance(du0, TravelEstimate):
            return du0
        coef = bspline_coefficients(b)
        size = len(range(_EDGE_PX, a.shape[0] - _EDGE_PX, stride)) * len(
            range(_EDGE_PX, a.shape[1] - _EDGE_PX, stride))
        r, gu, gv = np.empty(size), np.empty(size), np.empty(size)
        d = np.array([du0, 0.0])
        c = 0.0
        converged = False
        cov = np.full((2, 2), np.inf)
        n = 0
        for _ in range(self.iterations):
            n = _residuals(a, coef, okp, okc, stride, _EDGE_PX, float(d[0]), float(d[1]),
                           r, gu, gv)
            if n < self.min_samples:
                return TravelEstimate.failed(SOURCE, f"too few belt pixels in common ({n})",
                                             n_inliers=n)
            e = r[:n:4] + c  # a quarter of the residuals give their spread well enough
            spread = 1.4826 * float(np.median(np.abs(e - np.median(e))))
            cutoff = _TUKEY * max(spread, 0.5)
            A, bb, rr, sw = _weighted_normal_equations(r, gu, gv, n, c, cutoff)
            try:
                step = -np.linalg.solve(A, bb)
            except np.linalg.LinAlgError:
                return TravelEstimate.failed(SOURCE, "singular alignment (no texture)",
                                             n_inliers=n)
            d += step[:2]
            c += float(step[2])
            if abs(d[0] - du0) > self.max_step_px or abs(d[1]) > self.max_step_px:
                return TravelEstimate.failed(
                    SOURCE, f"alignment wandered from {du0:.2f} to {d[0]:.2f} px", n_inliers=n)
            after = max(rr + 2.0 * float(step @ bb) + float(step @ A @ step), 0.0)
            s2 = after / max(sw - 3.0, 1.0)
            inflate = max(1.0, (self.correlation_px / stride) ** 2)
            cov = np.linalg.inv(A)[:2, :2] * s2 * inflate
            if np.max(np.abs(step[:2])) < self.tol_px:
                converged = True
                break
        # noisy frames (a dark belt) make the robust weights, and with them the last steps,
        # wander by more than tol_px (lab-sd at a quarter of the light, 3 DN of noise: last
        # steps of 0.0003 px, an eighth of the standard error): a last step under a quarter
        # of the estimate's own standard error moves it by nothing that matters
        converged = converged or bool(np.max(np.abs(step[:2])) < 0.25 * math.sqrt(
            max(float(cov[0, 0]), 0.0)))
        if not converged:
            return TravelEstimate.failed(SOURCE, "alignment did not converge", n_inliers=n)
        sigma = float(math.sqrt(max(cov[0, 0], 0.0)))
        if not sigma <= self.max_sigma_px:
            return TravelEstimate.failed(SOURCE, f"uncertain alignment (sigma {sigma:.3f} px)",
                                         n_inliers=n)
        return TravelEstimate(float(d[0]), float(d[1]), sigma, n, SOURCE, True)
