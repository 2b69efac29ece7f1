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
        low = dist > self.k_low
        if self.method == "otsu":
            top = float(np.percentile(dist, 99.9)) or 1.0
            scaled = np.clip(dist * (255.0 / top), 0, 255).astype(np.uint8)
            t, _ = cv2.threshold(scaled, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
            return dist > max(self.k_low, t * top / 255.0)
        high = dist > self.k_high
        if not high.any():
            return np.zeros_like(low)
        n, labels = cv2.connectedComponents(low.astype(np.uint8), connectivity=8)
        seeded = np.zeros(n, bool)
        seeded[np.unique(labels[high])] = True
        seeded[0] = False
        return seeded[labels]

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
        if self.model is not None:
            r, _ = _residuals_and_covariance(A, x, self.model.coeffs, usable)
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
            AtA, Atx = _inlier_normal_equations(A, x, inl)
            coeffs = np.linalg.lstsq(AtA, Atx, rcond=None)[0]
            r, cov = _residuals_and_covariance(A, x, coeffs, inl)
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
        y = cv2.transform(cv2.subtract(lab, belt), L.T.astype(np.float32))
        d2 = cv2.transform(cv2.multiply(y, y), np.ones((1, 3), np.float32))
        return cv2.sqrt(d2)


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
