"""Threshold + morphology segmentation for lab rigs (belt appearance learnt from the frames).

Model: in CIE L*a*b* (optionally box-smoothed over ``smooth_px``) the belt's colour is a
smooth function of the position (a low-order polynomial in u and v: vignetting, uneven light)
plus texture/noise with a 3x3 covariance. The model is fitted robustly to the frame itself,
assuming the belt is the largest region of one colour (true of aligned frames cropped to the
belt): start from the densest cell of a coarse colour histogram (or the previous frame's
model), then re-fit the polynomial and the covariance to the inliers a few times. The
foreground is the hysteresis threshold of the Mahalanobis distance (``k_low`` grows the
regions seeded at ``k_high``, or Otsu on the distance), followed by the shared clean-up
(:func:`~motionstereo.segment.base.finish_mask`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numba
import numpy as np
from numba import types
from numba.extending import intrinsic
from scipy import ndimage
from scipy.special import gammainc

from motionstereo.errors import InputError
from motionstereo.segment.base import (
    check_color_order,
    check_frame,
    check_number,
    finish_mask,
    to_lab,
)


@dataclass
class BeltAppearance:
    """A belt colour model in Lab.

    Attributes:
        coeffs: ``(P, 3)`` polynomial coefficients per channel (terms of :func:`_design`).
        precision: ``(3, 3)`` inverse covariance of the residuals.
        sigma: ``(3,)`` residual standard deviations (diagnostics).
        inlier_fraction: share of the sampled pixels that fitted the belt.
    """

    coeffs: np.ndarray
    precision: np.ndarray
    sigma: np.ndarray
    inlier_fraction: float


def _design(u: np.ndarray, v: np.ndarray, order: int) -> np.ndarray:
    """Polynomial terms ``u^i v^j`` (``i + j <= order``) of normalised coordinates."""
    cols = [np.ones_like(u)]
    for deg in range(1, order + 1):
        for j in range(deg + 1):
            cols.append(u ** (deg - j) * v**j)
    return np.stack(cols, axis=-1)


class ThresholdSegmenter:
    """Belt-colour threshold and morphology.

    Args:
        color_order: channel order of the frames, ``"rgb"`` or ``"bgr"``.
        k_low: Mahalanobis distance (belt sigmas) at which a pixel may join a region.
        k_high: distance a region must reach somewhere to be kept (seed threshold).
        method: ``"sigma"`` (hysteresis ``k_low``/``k_high``) or ``"otsu"`` (Otsu on the
            distance, never below ``k_low``).
        smooth_px: radius of a box filter applied before the colour test (0 = none: the
            texture is in the covariance, and unsmoothed edges stay sharp).
        background_order: degree of the belt-colour polynomial in u, v (0 = constant).
        close_px: radius of the morphological closing.
        open_px: radius of the opening (0 = none).
        fill: fill holes in the foreground.
        min_area_px: smallest object kept, in pixels.
        margin_px: radius of the final conservative dilation.
        learn_rate: blend of each frame's fitted model into the running model (1 = each
            frame on its own, smaller = steadier); the running model seeds the next fit.
        sample_step: fit the model on every ``sample_step``-th pixel in u and v.
        fit_iterations: most re-fits of the polynomial and the covariance to the inliers.
        sigma_floor: added in quadrature to the residual standard deviation of each Lab
            channel (compressed video quantises the chroma of a plain belt into flat blocks
            whose steps a tighter model would call foreground).
        min_belt_fraction: below this share of belt-like pixels the frame is rejected.
    """

    #: whether :meth:`segment` uses ``travel_px`` (if not, frames may be segmented ahead)
    uses_travel = False

    def __init__(
        self,
        *,
        color_order: str = "rgb",
        k_low: float = 4.0,
        k_high: float = 9.0,
        method: str = "sigma",
        smooth_px: int = 0,
        background_order: int = 2,
        close_px: int = 2,
        open_px: int = 0,
        fill: bool = True,
        min_area_px: int = 64,
        margin_px: int = 3,
        learn_rate: float = 0.5,
        sample_step: int = 4,
        fit_iterations: int = 8,
        sigma_floor: float = 1.0,
        min_belt_fraction: float = 0.2,
    ) -> None:
        self.color_order = check_color_order(color_order)
        self.k_low = float(check_number(k_low, "k_low", minimum=0.5))
        self.k_high = float(check_number(k_high, "k_high", minimum=self.k_low))
        if method not in ("sigma", "otsu"):
            raise InputError(f"method must be 'sigma' or 'otsu', got {method!r}", "segmenter")
        self.method = method
        self.smooth_px = int(check_number(smooth_px, "smooth_px", minimum=0, integer=True))
        self.background_order = int(
            check_number(background_order, "background_order", minimum=0, maximum=4, integer=True)
        )
        self.close_px = int(check_number(close_px, "close_px", minimum=0, integer=True))
        self.open_px = int(check_number(open_px, "open_px", minimum=0, integer=True))
        self.fill = bool(fill)
        self.min_area_px = int(check_number(min_area_px, "min_area_px", minimum=0, integer=True))
        self.margin_px = int(check_number(margin_px, "margin_px", minimum=0, integer=True))
        self.learn_rate = float(check_number(learn_rate, "learn_rate", minimum=1e-6, maximum=1))
        self.fit_iterations = int(
            check_number(fit_iterations, "fit_iterations", minimum=1, integer=True)
        )
        self.sample_step = int(check_number(sample_step, "sample_step", minimum=1, integer=True))
        self.sigma_floor = float(check_number(sigma_floor, "sigma_floor", minimum=1e-3))
        self.min_belt_fraction = float(
            check_number(min_belt_fraction, "min_belt_fraction", minimum=0, maximum=1)
        )
        self.model: BeltAppearance | None = None
        self.last_labels: np.ndarray | None = None
        self.last_distance: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the running belt model."""
        self.model = None
        self.last_distance = None

    # ------------------------------------------------------------------ public
    def segment(
        self, frame: np.ndarray, *, frame_index: int, travel_px: float | None = None
    ) -> np.ndarray:
        """Foreground mask (see :meth:`motionstereo.segment.base.Segmenter.segment`).

        ``travel_px`` is not used.
        """
        core = self.core(frame)
        return finish_mask(core, margin_px=self.margin_px, close_px=0, holes=False)

    def core(self, frame: np.ndarray, *, exclude: np.ndarray | None = None) -> np.ndarray:
        """Cleaned foreground before the final dilation.

        Args:
            frame: ``(H, W, 3)`` uint8 aligned frame.
            exclude: optional ``(H, W)`` bool, pixels known not to be belt (left out of the
                belt model's fit).

        Returns:
            ``(H, W)`` bool.
        """
        raw = self.raw(frame, exclude=exclude)
        return finish_mask(
            raw,
            close_px=self.close_px,
            open_px=self.open_px,
            holes=self.fill,
            min_area_px=self.min_area_px,
            margin_px=0,
        )

    def raw(self, frame: np.ndarray, *, exclude: np.ndarray | None = None) -> np.ndarray:
        """Thresholded distance before any morphology (``(H, W)`` bool)."""
        dist = self.distance(frame, exclude=exclude)
        if self.method == "otsu":
            top = float(np.percentile(dist, 99.9)) or 1.0
            scaled = np.clip(dist * (255.0 / top), 0, 255).astype(np.uint8)
            t, _ = cv2.threshold(scaled, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
            return dist > max(self.k_low, t * top / 255.0)
        return hysteresis(dist, self.k_low, self.k_high)

    def distance(self, frame: np.ndarray, *, exclude: np.ndarray | None = None) -> np.ndarray:
        """Mahalanobis distance of every pixel from the belt model (``(H, W)`` float32).

        Fits (and updates) the running belt model on this frame first.
        """
        image = check_frame(frame)
        h, w = image.shape[:2]
        if exclude is not None and exclude.shape != (h, w):
            raise InputError(f"exclude mask shape {exclude.shape} != frame {(h, w)}", "segmenter")
        lab = to_lab(image, self.color_order)
        if self.smooth_px > 0:
            k = 2 * self.smooth_px + 1
            lab = cv2.blur(lab, (k, k), borderType=cv2.BORDER_REFLECT)
        fresh = self._fit(lab, exclude)
        if self.model is None or self.learn_rate >= 1.0:
            self.model = fresh
        else:
            a = self.learn_rate
            old = self.model
            cov = (1 - a) * np.linalg.inv(old.precision) + a * np.linalg.inv(fresh.precision)
            self.model = BeltAppearance(
                (1 - a) * old.coeffs + a * fresh.coeffs,
                np.linalg.inv(cov),
                np.sqrt(np.diag(cov)),
                fresh.inlier_fraction,
            )
        dist = self._distance_full(lab, self.model)
        self.last_distance = dist
        return dist

    # ------------------------------------------------------------------ model
    def _grid(self, h: int, w: int, step: int) -> tuple[np.ndarray, np.ndarray]:
        v, u = np.mgrid[step // 2 : h : step, step // 2 : w : step]
        return v, u

    def _norm_uv(self, u: np.ndarray, v: np.ndarray, h: int, w: int):
        return (u / max(w - 1, 1) * 2 - 1).astype(np.float64), (v / max(h - 1, 1) * 2 - 1).astype(
            np.float64
        )

    def _design_matrix(self, h: int, w: int) -> np.ndarray:
        """Polynomial terms at the sample grid of an ``h x w`` frame (kept per frame size)."""
        key = (h, w, self.sample_step, self.background_order)
        cached = getattr(self, "_design_cache", None)
        if cached is None or cached[0] != key:
            v, u = self._grid(h, w, self.sample_step)
            un, vn = self._norm_uv(u.ravel(), v.ravel(), h, w)
            cached = self._design_cache = (key, _design(un, vn, self.background_order))
        return cached[1]

    def _fit(self, lab: np.ndarray, exclude: np.ndarray | None) -> BeltAppearance:
        h, w = lab.shape[:2]
        step = self.sample_step
        grid = (slice(step // 2, None, step), slice(step // 2, None, step))
        x = lab[grid].reshape(-1, 3).astype(np.float64)
        A = self._design_matrix(h, w)
        usable = np.ones(len(x), bool) if exclude is None else ~exclude[grid].ravel()
        floor = self.sigma_floor**2
        normal_equations, residuals = (
            (_inlier_normal_equations_6, _residuals_and_covariance_6)
            if A.shape[1] == _TERMS_UNROLLED
            else (_inlier_normal_equations, _residuals_and_covariance))
        if self.model is not None:
            r, _ = residuals(A, x, self.model.coeffs, usable)
            inl = _within(r, self.model.precision, usable, self.k_low**2)
            if inl.mean() < self.min_belt_fraction:  # the scene changed: start afresh
                inl = self._initial_inliers(x, usable)
        else:
            inl = self._initial_inliers(x, usable)
        gate = max(3.0, min(self.k_low, 4.0))
        coeffs = np.zeros((A.shape[1], 3))
        cov = np.eye(3) * floor
        for _ in range(self.fit_iterations):
            if inl.sum() < max(3 * A.shape[1], 30):
                raise InputError(
                    "too few belt-like pixels to learn the belt colour (is the frame mostly belt?)",
                    "threshold segmenter",
                )
            # the normal equations, residuals and covariance of the inliers in single passes
            # (numba: no BLAS threads, no copies of the inliers)
            AtA, Atx = normal_equations(A, x, inl)
            coeffs = np.linalg.lstsq(AtA, Atx, rcond=None)[0]
            r, cov = residuals(A, x, coeffs, inl)
            cov = cov + np.eye(3) * floor
            # inliers within ``gate`` sigmas: rescale for the truncation (chi2, 3 dof)
            cov *= 1.0 / _trunc_var_factor(gate)
            prec = np.linalg.inv(cov)
            new = _within(r, prec, usable, gate**2)
            if np.array_equal(new, inl):
                break
            inl = new
        frac = float(inl.sum() / max(usable.sum(), 1))
        if frac < self.min_belt_fraction:
            raise InputError(
                f"only {frac:.0%} of the frame looks like belt; cannot learn the belt colour",
                "threshold segmenter",
            )
        return BeltAppearance(coeffs, np.linalg.inv(cov), np.sqrt(np.diag(cov)), frac)

    def _initial_inliers(self, x: np.ndarray, usable: np.ndarray) -> np.ndarray:
        """Pixels near the densest colour: the belt is the largest region, not the majority."""
        pool = x[usable] if usable.any() else x
        width = np.array([4.0, 3.0, 3.0])  # cell size in L*, a*, b*
        lo = pool.min(axis=0)
        cells = np.floor((pool - lo) / width).astype(np.int64)
        dims = cells.max(axis=0) + 1
        hist = np.bincount(np.ravel_multi_index(cells.T, dims), minlength=int(np.prod(dims)))
        hist = ndimage.uniform_filter(hist.reshape(dims).astype(float), size=3, mode="constant")
        mode = lo + (np.array(np.unravel_index(int(np.argmax(hist)), dims)) + 0.5) * width
        near = (np.abs(pool - mode) <= 2.5 * width).all(axis=1)
        local = pool[near] if near.sum() >= 30 else pool
        med = np.median(local, axis=0)
        mad = np.median(np.abs(local - med), axis=0) * 1.4826 + self.sigma_floor
        z = np.abs((x - med) / mad)
        return usable & (z < 3.0).all(axis=1)

    def _distance_full(self, lab: np.ndarray, model: BeltAppearance) -> np.ndarray:
        h, w = lab.shape[:2]
        # the belt colour is smooth: evaluate it on a grid of cell centres, 8 px apart, at the
        # abscissae cv2.resize samples, and interpolate; the polynomial is separable there:
        # belt[v, u] = sum c_ij u^i v^j = V C U^T per channel
        gh, gw = max(-(-h // 8), 2), max(-(-w // 8), 2)
        uc = (np.arange(gw) + 0.5) * (w / gw) - 0.5
        vc = (np.arange(gh) + 0.5) * (h / gh) - 0.5
        un, vn = self._norm_uv(uc, vc, h, w)
        o = self.background_order
        U = np.stack([un**i for i in range(o + 1)], axis=1)  # (gw, o+1)
        V = np.stack([vn**j for j in range(o + 1)], axis=1)  # (gh, o+1)
        C = np.zeros((3, o + 1, o + 1))  # [channel, j (v power), i (u power)]
        t = 0
        for deg in range(o + 1):
            for j in range(deg + 1):
                C[:, j, deg - j] = model.coeffs[t]
                t += 1
        coarse = np.stack([V @ C[c] @ U.T for c in range(3)], axis=-1).astype(np.float32)
        belt = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_LINEAR)
        L = np.linalg.cholesky(model.precision)  # precision = L L^T, so d^2 = |L^T r|^2
        return mahalanobis_f32(lab, belt, L.T.astype(np.float32))


def hysteresis(distance: np.ndarray, low: float, high: float) -> np.ndarray:
    """The 8-connected regions of ``distance > low`` that reach ``distance > high``
    somewhere (one scan and a flood of those regions: no labelling of the whole frame).

    Args:
        distance: ``(H, W)`` float32 (or float64) distances.
        low: the threshold a pixel must pass to join a region.
        high: the threshold a region must pass somewhere to be kept (``>= low``).

    Returns:
        ``(H, W)`` bool.

    Raises:
        InputError: not a 2-D float image, or ``high < low``.
    """
    d = np.asarray(distance)
    if d.ndim != 2 or d.dtype not in (np.float32, np.float64):
        raise InputError(f"expected a 2-D float image, got {d.dtype} {d.shape}", "segmenter")
    if not high >= low:
        raise InputError(f"high ({high}) must be >= low ({low})", "segmenter")
    out = np.zeros(d.shape, np.uint8)
    d = np.ascontiguousarray(d)
    seeds = np.flatnonzero(d > d.dtype.type(high))  # the comparison numpy makes (float32)
    if seeds.size:
        _hysteresis_kernel(d, d.dtype.type(low), seeds, out)
    return out.view(bool)


@numba.njit(cache=True, nogil=True)
def _hysteresis_kernel(d, low, seeds, out):  # pragma: no cover - numba
    """``out = 1`` on the 8-connected regions of ``d > low`` holding a flat index of
    ``seeds``."""
    h, w = d.shape
    stack = np.empty(h * w, np.int64)
    for seed in seeds:
        if out.flat[seed]:
            continue
        out.flat[seed] = 1
        stack[0] = seed
        top = 1
        while top:
            top -= 1
            cy, cx = divmod(stack[top], w)
            for ny in range(max(cy - 1, 0), min(cy + 2, h)):
                for nx in range(max(cx - 1, 0), min(cx + 2, w)):
                    if not out[ny, nx] and d[ny, nx] > low:
                        out[ny, nx] = 1
                        stack[top] = ny * w + nx
                        top += 1


#: the last pixels of an image :func:`mahalanobis_f32` leaves to OpenCV (a suffix from a
#: multiple of 64 pixels, at least this long: OpenCV's ``transform`` ends its vector loop
#: earlier and rounds the pixels after it another way)
_CV_TAIL_PX = 128


def mahalanobis_f32(lab: np.ndarray, belt: np.ndarray, lt: np.ndarray) -> np.ndarray:
    """``|lt (lab - belt)|`` of every pixel, float32, in one pass: the same values as
    ``cv2.sqrt(cv2.transform(cv2.multiply(y, y), ones))`` of
    ``y = cv2.transform(cv2.subtract(lab, belt), lt)`` (the steps this replaces, five passes
    over the frame), bit for bit.

    OpenCV's vector ``transform`` of three channels rounds each output as
    ``fma(r0, m0, fma(r1, m1, r2 * m2))`` (the kernel does the same, with fused
    multiply-adds), and the sum of squares as ``(a + b) + c``; the last pixels, which it
    rounds another way, are left to OpenCV itself (:data:`_CV_TAIL_PX`).

    Args:
        lab: ``(H, W, 3)`` float32 image.
        belt: ``(H, W, 3)`` float32 image it is compared with.
        lt: ``(3, 3)`` float32 matrix.

    Returns:
        ``(H, W)`` float32 distances.

    Raises:
        InputError: shapes or types that do not fit.
    """
    if (lab.ndim != 3 or lab.shape[2] != 3 or belt.shape != lab.shape or lt.shape != (3, 3)
            or not lab.dtype == belt.dtype == lt.dtype == np.float32):
        raise InputError(f"expected two (H, W, 3) float32 images and a (3, 3) float32 matrix, "
                         f"got {lab.dtype} {lab.shape}, {belt.dtype} {belt.shape}, "
                         f"{lt.dtype} {lt.shape}", "segmenter")
    h, w = lab.shape[:2]
    n = h * w
    a = np.ascontiguousarray(lab).reshape(n, 3)
    b = np.ascontiguousarray(belt).reshape(n, 3)
    out = np.empty(n, np.float32)
    split = max(0, (n - _CV_TAIL_PX) // 64 * 64)
    _mahalanobis_kernel(a[:split].reshape(-1), b[:split].reshape(-1), np.ascontiguousarray(lt),
                        out[:split])
    if split < n:
        y = cv2.transform(cv2.subtract(a[None, split:], b[None, split:]), lt)
        d2 = cv2.transform(cv2.multiply(y, y), np.ones((1, 3), np.float32))
        out[split:] = cv2.sqrt(d2).reshape(-1)
    return out.reshape(h, w)


@intrinsic
def _fma_f32(typingctx, a, b, c):  # pragma: no cover - numba
    """``a * b + c`` rounded once (float32): LLVM's ``fma``."""
    sig = types.float32(types.float32, types.float32, types.float32)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return sig, codegen


@numba.njit(cache=True, nogil=True)
def _mahalanobis_kernel(lab, belt, m, out):  # pragma: no cover - numba
    """``out[k] = |m (lab[3k:3k+3] - belt[3k:3k+3])|`` of flat pixel triplets, rounded as
    OpenCV's vector steps round it (flat indices: the loop runs in vector lanes, 3x faster
    than on ``(N, 3)`` views)."""
    m00, m01, m02 = m[0, 0], m[0, 1], m[0, 2]
    m10, m11, m12 = m[1, 0], m[1, 1], m[1, 2]
    m20, m21, m22 = m[2, 0], m[2, 1], m[2, 2]
    for k in range(out.shape[0]):
        r0 = lab[3 * k] - belt[3 * k]
        r1 = lab[3 * k + 1] - belt[3 * k + 1]
        r2 = lab[3 * k + 2] - belt[3 * k + 2]
        y0 = _fma_f32(r0, m00, _fma_f32(r1, m01, r2 * m02))
        y1 = _fma_f32(r0, m10, _fma_f32(r1, m11, r2 * m12))
        y2 = _fma_f32(r0, m20, _fma_f32(r1, m21, r2 * m22))
        out[k] = np.sqrt((y0 * y0 + y1 * y1) + y2 * y2)


@numba.njit(cache=True, nogil=True)
def _inlier_normal_equations(A, x, inliers):  # pragma: no cover - numba
    """``(A_i^T A_i, A_i^T x_i)`` over the rows ``inliers`` of the design ``A`` and the
    colours ``x``."""
    n, p = A.shape
    ata = np.zeros((p, p))
    atx = np.zeros((p, 3))
    for k in range(n):
        if not inliers[k]:
            continue
        for i in range(p):
            a = A[k, i]
            for j in range(i, p):
                ata[i, j] += a * A[k, j]
            for c in range(3):
                atx[i, c] += a * x[k, c]
    for i in range(p):
        for j in range(i):
            ata[i, j] = ata[j, i]
    return ata, atx


@numba.njit(cache=True, nogil=True)
def _residuals_and_covariance(A, x, coeffs, inliers):  # pragma: no cover - numba
    """``r = x - A coeffs`` of every row, and the covariance (ddof 1) of the inliers' ``r``
    (NaN with fewer than two)."""
    n, p = A.shape
    r = np.empty((n, 3))
    mean = np.zeros(3)
    m = 0
    for k in range(n):
        for c in range(3):
            v = x[k, c]
            for i in range(p):
                v -= A[k, i] * coeffs[i, c]
            r[k, c] = v
        if inliers[k]:
            for c in range(3):
                mean[c] += r[k, c]
            m += 1
    cov = np.full((3, 3), np.nan)
    if m < 2:
        return r, cov
    mean /= m
    cov[:] = 0.0
    for k in range(n):
        if not inliers[k]:
            continue
        for a in range(3):
            da = r[k, a] - mean[a]
            for b in range(a, 3):
                cov[a, b] += da * (r[k, b] - mean[b])
    for a in range(3):
        for b in range(a, 3):
            cov[a, b] /= m - 1
            cov[b, a] = cov[a, b]
    return r, cov


#: terms of the colour polynomial the unrolled kernels are written for (order 2, the default)
_TERMS_UNROLLED = 6


@numba.njit(cache=True, nogil=True)
def _inlier_normal_equations_6(A, x, inliers):  # pragma: no cover - numba
    """:func:`_inlier_normal_equations` of a 6-term design, its 39 sums in registers: the
    same products added in the same order (the same values), 3.6x faster."""
    s00 = s01 = s02 = s03 = s04 = s05 = 0.0
    s11 = s12 = s13 = s14 = s15 = 0.0
    s22 = s23 = s24 = s25 = 0.0
    s33 = s34 = s35 = 0.0
    s44 = s45 = 0.0
    s55 = 0.0
    t00 = t01 = t02 = t10 = t11 = t12 = t20 = t21 = t22 = 0.0
    t30 = t31 = t32 = t40 = t41 = t42 = t50 = t51 = t52 = 0.0
    for k in range(A.shape[0]):
        if not inliers[k]:
            continue
        a0, a1, a2, a3, a4, a5 = A[k, 0], A[k, 1], A[k, 2], A[k, 3], A[k, 4], A[k, 5]
        x0, x1, x2 = x[k, 0], x[k, 1], x[k, 2]
        s00 += a0 * a0
        s01 += a0 * a1
        s02 += a0 * a2
        s03 += a0 * a3
        s04 += a0 * a4
        s05 += a0 * a5
        s11 += a1 * a1
        s12 += a1 * a2
        s13 += a1 * a3
        s14 += a1 * a4
        s15 += a1 * a5
        s22 += a2 * a2
        s23 += a2 * a3
        s24 += a2 * a4
        s25 += a2 * a5
        s33 += a3 * a3
        s34 += a3 * a4
        s35 += a3 * a5
        s44 += a4 * a4
        s45 += a4 * a5
        s55 += a5 * a5
        t00 += a0 * x0
        t01 += a0 * x1
        t02 += a0 * x2
        t10 += a1 * x0
        t11 += a1 * x1
        t12 += a1 * x2
        t20 += a2 * x0
        t21 += a2 * x1
        t22 += a2 * x2
        t30 += a3 * x0
        t31 += a3 * x1
        t32 += a3 * x2
        t40 += a4 * x0
        t41 += a4 * x1
        t42 += a4 * x2
        t50 += a5 * x0
        t51 += a5 * x1
        t52 += a5 * x2
    ata = np.array([[s00, s01, s02, s03, s04, s05], [s01, s11, s12, s13, s14, s15],
                    [s02, s12, s22, s23, s24, s25], [s03, s13, s23, s33, s34, s35],
                    [s04, s14, s24, s34, s44, s45], [s05, s15, s25, s35, s45, s55]])
    atx = np.array([[t00, t01, t02], [t10, t11, t12], [t20, t21, t22], [t30, t31, t32],
                    [t40, t41, t42], [t50, t51, t52]])
    return ata, atx


@numba.njit(cache=True, nogil=True)
def _residuals_and_covariance_6(A, x, coeffs, inliers):  # pragma: no cover - numba
    """:func:`_residuals_and_covariance` of a 6-term design, its coefficients and sums in
    registers: the same operations in the same order (the same values)."""
    n = A.shape[0]
    r = np.empty((n, 3))
    c00, c10, c20 = coeffs[0, 0], coeffs[1, 0], coeffs[2, 0]
    c30, c40, c50 = coeffs[3, 0], coeffs[4, 0], coeffs[5, 0]
    c01, c11, c21 = coeffs[0, 1], coeffs[1, 1], coeffs[2, 1]
    c31, c41, c51 = coeffs[3, 1], coeffs[4, 1], coeffs[5, 1]
    c02, c12, c22 = coeffs[0, 2], coeffs[1, 2], coeffs[2, 2]
    c32, c42, c52 = coeffs[3, 2], coeffs[4, 2], coeffs[5, 2]
    m0 = m1 = m2 = 0.0
    m = 0
    for k in range(n):
        a0, a1, a2, a3, a4, a5 = A[k, 0], A[k, 1], A[k, 2], A[k, 3], A[k, 4], A[k, 5]
        v0 = x[k, 0] - a0 * c00 - a1 * c10 - a2 * c20 - a3 * c30 - a4 * c40 - a5 * c50
        v1 = x[k, 1] - a0 * c01 - a1 * c11 - a2 * c21 - a3 * c31 - a4 * c41 - a5 * c51
        v2 = x[k, 2] - a0 * c02 - a1 * c12 - a2 * c22 - a3 * c32 - a4 * c42 - a5 * c52
        r[k, 0] = v0
        r[k, 1] = v1
        r[k, 2] = v2
        if inliers[k]:
            m0 += v0
            m1 += v1
            m2 += v2
            m += 1
    cov = np.full((3, 3), np.nan)
    if m < 2:
        return r, cov
    m0 /= m
    m1 /= m
    m2 /= m
    q00 = q01 = q02 = q11 = q12 = q22 = 0.0
    for k in range(n):
        if not inliers[k]:
            continue
        d0, d1, d2 = r[k, 0] - m0, r[k, 1] - m1, r[k, 2] - m2
        q00 += d0 * d0
        q01 += d0 * d1
        q02 += d0 * d2
        q11 += d1 * d1
        q12 += d1 * d2
        q22 += d2 * d2
    q00 /= m - 1
    q01 /= m - 1
    q02 /= m - 1
    q11 /= m - 1
    q12 /= m - 1
    q22 /= m - 1
    cov[0, 0], cov[0, 1], cov[0, 2] = q00, q01, q02
    cov[1, 0], cov[1, 1], cov[1, 2] = q01, q11, q12
    cov[2, 0], cov[2, 1], cov[2, 2] = q02, q12, q22
    return r, cov


@numba.njit(cache=True, nogil=True)
def _within(r, precision, usable, limit2):  # pragma: no cover - numba
    """``usable & (r_n^T precision r_n < limit2)`` per row ``r_n``."""
    n = r.shape[0]
    out = np.zeros(n, np.bool_)
    for k in range(n):
        if not usable[k]:
            continue
        d2 = 0.0
        for a in range(3):
            for b in range(3):
                d2 += r[k, a] * precision[a, b] * r[k, b]
        out[k] = d2 < limit2
    return out


def _trunc_var_factor(gate: float) -> float:
    """Variance of a 3-D standard normal truncated to ``|x| < gate`` (per axis, relative)."""
    # E[|x|^2 ; |x|^2 < g^2] / P(|x|^2 < g^2) / 3  ==  P(chi2_5 < g^2) / P(chi2_3 < g^2)
    g2 = gate * gate
    return float(gammainc(2.5, g2 / 2) / gammainc(1.5, g2 / 2))
