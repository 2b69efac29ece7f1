"""Dense belt-travel estimator: masked normalised cross-correlation along u, refined by direct
(Gauss-Newton) image alignment on belt pixels.

Independent of the keypoints (no features, every belt pixel votes), so it serves as the
cross-check of :mod:`motionstereo.motion.keypoints` and as its fallback on faint textures.

1. Coarse: masked NCC (Padfield, "Masked object registration in the Fourier domain", 2012) of
   the two frames for every shift along u (rows are epipolar lines, so v is held at 0), each
   frame's own belt mask honoured; FFTs run along rows and the sums over rows. The peak is
   refined by a parabola.
2. Fine: symmetric Gauss-Newton on ``curr(x + d/2) - prev(x - d/2) + c`` over pixels that are
   belt in both frames (cubic-spline sampling, brightness offset ``c`` estimated too), giving
   ``(du, dv)`` and the standard error from the residual.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numba
import numpy as np
import scipy.fft
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic
from scipy import ndimage

from motionstereo.errors import InputError
from motionstereo.motion.estimate import (
    Roi,
    TravelEstimate,
    as_float_gray,
    belt_pixels,
    same_frame,
)

SOURCE = "phase"

#: edge padding before the spline prefilter, as :func:`scipy.ndimage.shift` pads for
#: ``mode="nearest"``: the coefficients, and so the shifted images, are the same as its
_SPLINE_PAD = 12

#: the fine alignment may move the coarse travel by at most this; beyond it the estimate fails
MAX_REFINE_STEP_PX = 2.0


def spline_coefficients(image: np.ndarray) -> np.ndarray:
    """Cubic B-spline coefficients of an image, edge-padded by ``_SPLINE_PAD`` px.

    Args:
        image: ``(H, W)`` float image.

    Returns:
        ``(H + 24, W + 24)`` float64 coefficients for :func:`shift_cubic`.
    """
    image = np.asarray(image, np.float64)
    if image.ndim != 2 or min(image.shape) < 4:
        raise InputError(f"expected an (H, W) image of at least 4x4 px, got shape {image.shape}")
    padded = np.pad(image, _SPLINE_PAD, mode="edge")
    return ndimage.spline_filter(padded, order=3, mode="mirror")


def shift_cubic(coefficients: np.ndarray, shift_yx: tuple[float, float]) -> np.ndarray:
    """An image translated by ``shift_yx`` px, sampled exactly on its cubic B-spline.

    ``out[y, x] = f(y - sy, x - sx)``, as :func:`scipy.ndimage.shift` with ``order=3,
    mode="nearest"``. A translation samples every pixel at the same fractional offset, so the
    interpolation is a separable 4-tap filter (8 products per pixel instead of 16, and no
    prefilter per call): equal to SciPy's to rounding wherever the taps stay inside the
    padded image, i.e. for shifts up to ``_SPLINE_PAD - 2`` px beyond the border.

    Args:
        coefficients: from :func:`spline_coefficients`.
        shift_yx: ``(sy, sx)`` in px.

    Returns:
        ``(H, W)`` float64.
    """
    c = np.asarray(coefficients)
    if c.ndim != 2 or c.dtype != np.float64 or min(c.shape) < 2 * _SPLINE_PAD + 4:
        raise InputError("coefficients must come from spline_coefficients(): float64 (H + "
                         f"{2 * _SPLINE_PAD}, W + {2 * _SPLINE_PAD}), got {c.dtype} {c.shape}")
    return _shift_cubic_kernel(c, float(shift_yx[0]), float(shift_yx[1]), _SPLINE_PAD)


def shift_nearest(mask: np.ndarray, shift_yx: tuple[float, float]) -> np.ndarray:
    """A boolean mask translated by ``shift_yx`` px (nearest pixel, False outside).

    Args:
        mask: ``(H, W)`` bool.
        shift_yx: ``(sy, sx)`` in px: ``out[y, x] = mask[round(y - sy), round(x - sx)]``.

    Returns:
        ``(H, W)`` bool.
    """
    mask = np.ascontiguousarray(mask, np.bool_)
    if mask.ndim != 2:
        raise InputError(f"expected an (H, W) mask, got shape {mask.shape}")
    return _shift_nearest_kernel(mask, float(shift_yx[0]), float(shift_yx[1]))


@numba.njit(cache=True, nogil=True)
def _bspline3_weights(t: float) -> tuple[float, float, float, float]:  # pragma: no cover
    # weights of the taps at floor(p) - 1 .. floor(p) + 2 for fractional part t
    s = 1.0 - t
    return (s * s * s / 6.0, (3.0 * t * t * t - 6.0 * t * t + 4.0) / 6.0,
            (3.0 * s * s * s - 6.0 * s * s + 4.0) / 6.0, t * t * t / 6.0)


@numba.njit(cache=True, nogil=True)
def _shift_cubic_kernel(c, sy, sx, pad):  # pragma: no cover - numba
    hp, wp = c.shape
    h, w = hp - 2 * pad, wp - 2 * pad
    iy = int(np.floor(-sy))
    ix = int(np.floor(-sx))
    wy0, wy1, wy2, wy3 = _bspline3_weights(-sy - iy)
    wx0, wx1, wx2, wx3 = _bspline3_weights(-sx - ix)
    cols = np.empty(w, np.int64)
    for x in range(w):
        cols[x] = min(max(x + pad + ix - 1, 0), wp - 4)
    tmp = np.empty((hp, w), np.float64)
    for y in range(hp):
        row = c[y]
        for x in range(w):
            j = cols[x]
            tmp[y, x] = wx0 * row[j] + wx1 * row[j + 1] + wx2 * row[j + 2] + wx3 * row[j + 3]
    out = np.empty((h, w), np.float64)
    for y in range(h):
        i = min(max(y + pad + iy - 1, 0), hp - 4)
        r0, r1, r2, r3 = tmp[i], tmp[i + 1], tmp[i + 2], tmp[i + 3]
        o = out[y]
        for x in range(w):
            o[x] = wy0 * r0[x] + wy1 * r1[x] + wy2 * r2[x] + wy3 * r3[x]
    return out


@numba.njit(cache=True, nogil=True)
def _shift_nearest_kernel(m, sy, sx):  # pragma: no cover - numba
    h, w = m.shape
    out = np.zeros((h, w), np.bool_)
    # like scipy.ndimage.shift(order=0, mode="constant"): a source position outside
    # [0, n - 1] is outside, even when it rounds to an edge pixel
    for y in range(h):
        py = y - sy
        if py < 0.0 or py > h - 1:
            continue
        yy = min(int(np.floor(py + 0.5)), h - 1)
        for x in range(w):
            px = x - sx
            if 0.0 <= px <= w - 1:
                out[y, x] = m[yy, min(int(np.floor(px + 0.5)), w - 1)]
    return out


@dataclass(frozen=True)
class NccTerms:
    """One frame's share of :func:`masked_ncc_u`: row spectra of its mask, its mean-free
    masked image and that image squared (reused when the frame is in two pairs)."""

    width: int
    n_fft: int
    count: float
    mask: np.ndarray
    image: np.ndarray
    image_sq: np.ndarray


def ncc_terms(image: np.ndarray, valid: np.ndarray | None) -> NccTerms:
    """The spectra :func:`masked_ncc_u` needs of one frame.

    Args:
        image: ``(H, W)`` float32 frame.
        valid: ``(H, W)`` bool, its usable pixels.

    Raises:
        InputError: no mask, or shapes that are not one ``(H, W)``.
    """
    if valid is None or np.ndim(image) != 2 or np.shape(valid) != np.shape(image):
        raise InputError("NCC needs an (H, W) image and a bool mask of the same shape, got "
                         f"{np.shape(image)} and {None if valid is None else np.shape(valid)}")
    w = image.shape[1]
    n_fft = cv2.getOptimalDFTSize(2 * w)
    m = np.asarray(valid, bool).astype(np.float64)
    f = np.where(valid, image, 0).astype(np.float64)
    count = float(m.sum())
    # remove the mean to keep the sums well conditioned
    f = (f - f.sum() / max(count, 1.0)) * m

    def spec(a: np.ndarray) -> np.ndarray:
        # SciPy's pocketfft vectorises across rows: the same spectra, 2.4x faster than NumPy's
        return scipy.fft.rfft(a, n=n_fft, axis=1)

    return NccTerms(w, n_fft, count, _mask_spectra(np.asarray(valid, bool), n_fft), spec(f),
                    spec(f * f))


def _mask_spectra(valid: np.ndarray, n_fft: int) -> np.ndarray:
    """The row spectra of ``valid`` as float64 (``scipy.fft.rfft`` along rows, ``n_fft``
    long): a row wholly valid (a row of the belt no object crosses) has the same spectrum as
    every other such row, so that one is transformed once (each row's spectrum is the same
    whichever rows are transformed with it)."""
    full = valid.all(axis=1)
    if full.sum() < 2:
        return scipy.fft.rfft(valid.astype(np.float64), n=n_fft, axis=1)
    out = np.empty((valid.shape[0], n_fft // 2 + 1), np.complex128)
    out[full] = scipy.fft.rfft(np.ones((1, valid.shape[1])), n=n_fft, axis=1)
    if not full.all():
        out[~full] = scipy.fft.rfft(valid[~full].astype(np.float64), n=n_fft, axis=1)
    return out


def masked_ncc_u(
    prev: np.ndarray | NccTerms,
    curr: np.ndarray | NccTerms,
    valid_prev: np.ndarray | None = None,
    valid_curr: np.ndarray | None = None,
    *,
    min_overlap: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """Masked NCC of two frames for every integer shift along u (v shift 0).

    Args:
        prev: ``(H, W)`` float32 earlier frame, or its :func:`ncc_terms`.
        curr: ``(H, W)`` float32 later frame, or its :func:`ncc_terms`.
        valid_prev: ``(H, W)`` bool, usable pixels of ``prev`` (with an image only).
        valid_curr: ``(H, W)`` bool, usable pixels of ``curr`` (with an image only).
        min_overlap: shifts whose overlap is below this fraction of the smaller mask get NaN.

    Returns:
        ``(shifts_px, ncc)``: ``(2W-1,)`` int shifts (content at u in ``prev`` is at u + s in
        ``curr``) and the NCC at each, NaN where undefined.
    """
    tp = prev if isinstance(prev, NccTerms) else ncc_terms(prev, valid_prev)
    tc = curr if isinstance(curr, NccTerms) else ncc_terms(curr, valid_curr)
    if (tp.width, tp.n_fft, tp.mask.shape) != (tc.width, tc.n_fft, tc.mask.shape):
        raise InputError(f"frames differ in size: {tp.mask.shape} vs {tc.mask.shape}")
    w, n_fft = tp.width, tp.n_fft

    def xcorr(row_sum: np.ndarray) -> np.ndarray:
        # sum over rows of sum_u a(u) b(u + s), for s = -(w-1) .. (w-1)
        c = scipy.fft.irfft(row_sum, n=n_fft)
        return np.concatenate([c[n_fft - (w - 1) :], c[:w]])

    n, sf, sg, sff, sgg, sfg = (xcorr(row_sum) for row_sum in _spectra_products(tp, tc))
    shifts = np.arange(-(w - 1), w)
    need = min_overlap * min(tp.count, tc.count)
    with np.errstate(invalid="ignore", divide="ignore"):
        num = sfg - sf * sg / n
        den = (sff - sf * sf / n) * (sgg - sg * sg / n)
        ncc = num / np.sqrt(np.maximum(den, 0))
    ncc[~(n > max(need, 16.0)) | ~(den > 0)] = np.nan
    return shifts, ncc


def _spectra_products(tp: NccTerms, tc: NccTerms) -> list[np.ndarray]:
    """The six sums over rows of ``conj(a) * b`` :func:`masked_ncc_u` correlates (mask with
    mask, image with mask, mask with image, image squared with mask, mask with image
    squared, image with image), each numpy's ``(np.conj(a) * b).sum(axis=0)`` exactly: in
    one numba pass (:func:`_row_sums_of_products`, no temporaries) where numpy's complex
    product is one the kernel makes (:func:`_numpy_complex_product`), else numpy's."""
    pairs = ((tp.mask, tc.mask), (tp.image, tc.mask), (tp.mask, tc.image),
             (tp.image_sq, tc.mask), (tp.mask, tc.image_sq), (tp.image, tc.image))
    kind = _numpy_complex_product()
    arrays = (tp.mask, tp.image, tp.image_sq, tc.mask, tc.image, tc.image_sq)
    if kind is None or any(a.dtype != np.complex128 or not a.flags.c_contiguous
                           for a in arrays):
        return [(np.conj(a) * b).sum(axis=0) for a, b in pairs]
    return list(_row_sums_of_products(*arrays, kind == "fused"))


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (LLVM ``fma``), usable inside ``@njit`` code."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]),
                                            "llvm.fma.f64")
        return builder.call(fn, args)

    return sig, codegen


@numba.njit(cache=True, nogil=True)
def _conj_times(a, b, fused):  # pragma: no cover - numba
    """``conj(a) * b`` as numpy makes it: with fused multiply-adds (``fused``: numpy's SIMD
    loops on a CPU with FMA) or without."""
    ar, ai, br, bi = a.real, -a.imag, b.real, b.imag
    if fused:
        return complex(_fma(ar, br, -(ai * bi)), _fma(ar, bi, ai * br))
    return complex(ar * br - ai * bi, ar * bi + ai * br)


@numba.njit(cache=True, nogil=True)
def _row_sums_of_products(mp, fp, qp, mc, fc, qc, fused):  # pragma: no cover - numba
    """The sums over rows of ``conj(x) * y`` for (``mp``, ``mc``), (``fp``, ``mc``),
    (``mp``, ``fc``), (``qp``, ``mc``), (``mp``, ``qc``) and (``fp``, ``fc``), rows added in
    order from the first (as numpy's sum along axis 0)."""
    h, n = mp.shape
    out = np.empty((6, n), np.complex128)
    for j in range(n):
        out[0, j] = _conj_times(mp[0, j], mc[0, j], fused)
        out[1, j] = _conj_times(fp[0, j], mc[0, j], fused)
        out[2, j] = _conj_times(mp[0, j], fc[0, j], fused)
        out[3, j] = _conj_times(qp[0, j], mc[0, j], fused)
        out[4, j] = _conj_times(mp[0, j], qc[0, j], fused)
        out[5, j] = _conj_times(fp[0, j], fc[0, j], fused)
    for i in range(1, h):
        for j in range(n):
            out[0, j] += _conj_times(mp[i, j], mc[i, j], fused)
            out[1, j] += _conj_times(fp[i, j], mc[i, j], fused)
            out[2, j] += _conj_times(mp[i, j], fc[i, j], fused)
            out[3, j] += _conj_times(qp[i, j], mc[i, j], fused)
            out[4, j] += _conj_times(mp[i, j], qc[i, j], fused)
            out[5, j] += _conj_times(fp[i, j], fc[i, j], fused)
    return out


@functools.cache
def _numpy_complex_product() -> str | None:
    """How numpy multiplies complex128 arrays on this machine: ``"fused"`` (fused
    multiply-adds), ``"plain"``, or None where it matches neither (then numpy's own product
    is used). Probed on rows of several lengths (SIMD bodies and tails), where the two
    differ."""
    rng = np.random.default_rng(18)
    for kind in ("fused", "plain"):
        if all(_same_as_numpy(rng, n, kind == "fused") for n in (1, 3, 8, 33, 1281)):
            return kind
    return None


def _same_as_numpy(rng: np.random.Generator, n: int, fused: bool) -> bool:
    """Whether the kernel's sums of ``conj(a) * b`` over rows are numpy's for ``(3, n)``
    random spectra."""
    a, b = (rng.normal(size=(3, n)) + 1j * rng.normal(size=(3, n)) for _ in range(2))
    got = _row_sums_of_products(a, a, a, b, b, b, fused)[5]
    return bool(np.array_equal(got, (np.conj(a) * b).sum(axis=0)))


def masked_highpass(image: np.ndarray, valid: np.ndarray, sigma_px: float) -> np.ndarray:
    """An image minus its local mean over its valid pixels only (normalised convolution).

    A plain high-pass would carry the step between an object and the belt a few sigma into
    the belt pixels next to it, and a plain belt's correlation would then lock onto the
    objects' edges (their travel, not the belt's).

    Args:
        image: ``(H, W)`` float32.
        valid: ``(H, W)`` bool, the pixels that count.
        sigma_px: Gaussian sigma of the local mean, px.

    Returns:
        ``(H, W)`` float32, 0 outside ``valid``.
    """
    weight = valid.astype(np.float32)
    total = cv2.GaussianBlur(np.where(valid, image, 0).astype(np.float32), (0, 0), sigma_px)
    norm = cv2.GaussianBlur(weight, (0, 0), sigma_px)
    with np.errstate(invalid="ignore", divide="ignore"):
        local = total / norm
    return np.where(valid & (norm > 1e-3), image - local, 0).astype(np.float32)


def refine_translation(
    prev: np.ndarray,
    curr: np.ndarray,
    valid_prev: np.ndarray,
    valid_curr: np.ndarray,
    d0: tuple[float, float],
    *,
    iterations: int = 12,
    stride: int = 1,
    tol_px: float = 1e-4,
    correlation_px: float = 2.0,
) -> tuple[np.ndarray, np.ndarray, int, float]:
    """Symmetric Gauss-Newton translation between two frames over common belt pixels.

    Minimises ``sum (curr(x + d/2) - prev(x - d/2) + c)^2`` over ``(du, dv, c)``.

    Args:
        prev, curr: ``(H, W)`` float32 frames.
        valid_prev, valid_curr: ``(H, W)`` bool usable pixels.
        d0: starting ``(du, dv)``, px.
        iterations: maximum Gauss-Newton steps.
        stride: evaluate every ``stride``-th pixel in u and v (speed).
        tol_px: stop when the step is below this.
        correlation_px: residual correlation length used to inflate the formal standard error
            (neighbouring residuals are not independent).

    Returns:
        ``(d, cov, n, rms)``: ``(2,)`` displacement, its ``(2, 2)`` covariance (px^2), the
        number of pixels used and the residual RMS (grey levels).
    """
    h, w = prev.shape
    prev_coeffs = spline_coefficients(prev)
    curr_coeffs = spline_coefficients(curr)
    d = np.array(d0, dtype=np.float64)
    c = 0.0
    cov = np.full((2, 2), np.inf)
    n = 0
    rms = math.nan
    for _ in range(iterations):
        hx, hy = d[0] / 2, d[1] / 2
        # exact cubic-spline resampling (cv2.remap quantises positions to 1/32 px)
        sp_img = shift_cubic(prev_coeffs, (hy, hx))
        sc_img = shift_cubic(curr_coeffs, (-hy, -hx))
        okp = shift_nearest(valid_prev, (hy, hx))
        okc = shift_nearest(valid_curr, (-hy, -hx))
        # pixels 3 px inside the frame and inside both shifted frames
        my, mx = math.ceil(abs(hy)) + 3, math.ceil(abs(hx)) + 3
        A, b, rr, n = _normal_equations(sp_img, sc_img, okp, okc, c, int(stride), my,
                                        h - my, mx, w - mx)
        if n < 64:
            return d, np.full((2, 2), np.inf), n, math.nan
        try:
            step = -np.linalg.solve(A, b)
        except np.linalg.LinAlgError:
            return d, np.full((2, 2), np.inf), n, math.nan
        d += step[:2]
        c += step[2]
        # sum of (r + J step)^2, expanded: the residuals are not stored
        after = max(rr + 2.0 * float(step @ b) + float(step @ A @ step), 0.0)
        rms = math.sqrt(after / n)
        s2 = after / max(n - 3, 1)
        inflate = max(1.0, (correlation_px / stride) ** 2)
        try:
            cov = np.linalg.inv(A)[:2, :2] * s2 * inflate
        except np.linalg.LinAlgError:
            cov = np.full((2, 2), np.inf)
        if np.max(np.abs(step[:2])) < tol_px:
            break
    return d, cov, n, rms


@numba.njit(cache=True, nogil=True)
def _normal_equations(sp, sc, okp, okc, c, stride, y0, y1, x0, x1):  # pragma: no cover
    # Gauss-Newton sums over the pixels used: J = (gx, gy, 1) with the gradient of the mean
    # of both shifted frames (central differences), r = sc - sp + c
    h, w = sp.shape
    A = np.zeros((3, 3))
    b = np.zeros(3)
    rr = 0.0
    n = 0
    for y in range(3, h - 3, stride):
        if y < y0 or y >= y1:
            continue
        for x in range(3, w - 3, stride):
            if x < x0 or x >= x1 or not (okp[y, x] and okc[y, x]):
                continue
            gx = 0.25 * (sp[y, x + 1] + sc[y, x + 1] - sp[y, x - 1] - sc[y, x - 1])
            gy = 0.25 * (sp[y + 1, x] + sc[y + 1, x] - sp[y - 1, x] - sc[y - 1, x])
            r = sc[y, x] - sp[y, x] + c
            A[0, 0] += gx * gx
            A[0, 1] += gx * gy
            A[0, 2] += gx
            A[1, 1] += gy * gy
            A[1, 2] += gy
            b[0] += gx * r
            b[1] += gy * r
            b[2] += r
            rr += r * r
            n += 1
    A[1, 0] = A[0, 1]
    A[2, 0] = A[0, 2]
    A[2, 1] = A[1, 2]
    A[2, 2] = n
    return A, b, rr, n


class PhaseTravelEstimator:
    """Masked NCC + direct-alignment belt-travel estimator.

    Args:
        mask_margin_px: foreground is grown by this many pixels.
        travel_range_px: ``(min, max)`` plausible travel along +u, px (limits the NCC search).
        min_ncc: an NCC peak below this is reported as failed (no texture to lock on).
        min_peak_ratio: the peak must exceed the best NCC farther than 3 px from it by this
            factor, otherwise the match is ambiguous (periodic or featureless belt).
        max_texture_sigma_px: a refined estimate with a larger standard error fails.
        stride: pixel stride of the fine alignment.
        blur_px: Gaussian pre-blur (sigma, px) against sensor noise; 0 for none.
        highpass_px: the NCC search sees the frames minus a Gaussian blur of this sigma (px),
            so static shading cannot fake a match; 0 for none.
    """

    def __init__(
        self,
        *,
        mask_margin_px: int = 4,
        travel_range_px: tuple[float, float] = (-1e9, 1e9),
        min_ncc: float = 0.2,
        min_peak_ratio: float = 1.15,
        max_texture_sigma_px: float = 0.5,
        stride: int = 1,
        blur_px: float = 0.0,
        highpass_px: float = 4.0,
    ) -> None:
        self.highpass_px = float(highpass_px)
        self.mask_margin_px = int(mask_margin_px)
        self.travel_range_px = (float(travel_range_px[0]), float(travel_range_px[1]))
        self.min_ncc = float(min_ncc)
        self.min_peak_ratio = float(min_peak_ratio)
        self.max_texture_sigma_px = float(max_texture_sigma_px)
        self.stride = int(stride)
        self.blur_px = float(blur_px)
        # the latest frame's NCC terms, with copies of the (frame, foreground) they came from
        self._last_terms: tuple[np.ndarray, np.ndarray | None, Roi | None, NccTerms] | None = None
        #: the coarse NCC peak of the latest :meth:`estimate_frames` (NaN where it found none
        #: or was started from ``initial_px``), kept for a caller that tells a lock onto
        #: static content from a failure
        self.last_coarse_px = math.nan

    def _terms(self, frame: np.ndarray, foreground: np.ndarray | None, roi: Roi | None,
               gray: np.ndarray, valid: np.ndarray) -> NccTerms:
        """A frame's NCC terms, reused when the same frame and foreground come again as the
        earlier frame of the next pair."""
        cached = self._last_terms
        fg = None if foreground is None else np.asarray(foreground)
        if (cached is not None and cached[2] == roi and same_frame(cached[0], frame)
                and same_frame(cached[1], fg)):
            return cached[3]
        if self.highpass_px > 0:
            gray = masked_highpass(gray, valid, self.highpass_px)
        terms = ncc_terms(gray, valid)
        self._last_terms = (np.array(frame), None if fg is None else fg.copy(), roi, terms)
        return terms

    def estimate_frames(
        self,
        prev: np.ndarray,
        curr: np.ndarray,
        *,
        foreground_prev: np.ndarray | None = None,
        foreground_curr: np.ndarray | None = None,
        roi: Roi | None = None,
        initial_px: float | None = None,
        expected_px: tuple[float, float] | None = None,
    ) -> TravelEstimate:
        """Belt travel from ``prev`` to ``curr``.

        Args:
            prev, curr: ``(H, W)`` or ``(H, W, 3)`` aligned frames.
            foreground_prev, foreground_curr: optional ``(H, W)`` maps, non-zero on objects.
            roi: optional ``(x0, y0, w, h)`` measurement region.
            initial_px: a travel to start the fine alignment from (e.g. the keypoints'); the
                NCC search is skipped when given.
            expected_px: ``(travel, tolerance)``: a travel measured otherwise that the result
                must match within the tolerance to be of use (e.g. the objects' on a plain
                belt). A coarse peak too far from it for the fine alignment (which moves at
                most ``MAX_REFINE_STEP_PX``) to bring it within the tolerance fails at once,
                without the alignment.

        Returns:
            A :class:`TravelEstimate` with ``source="phase"``.
        """
        self.last_coarse_px = math.nan
        a = as_float_gray(prev, "prev")
        b = as_float_gray(curr, "curr")
        if a.shape != b.shape:
            return TravelEstimate.failed(SOURCE, f"frame shapes differ: {a.shape} vs {b.shape}")
        if self.blur_px > 0:
            a = cv2.GaussianBlur(a, (0, 0), self.blur_px)
            b = cv2.GaussianBlur(b, (0, 0), self.blur_px)
        vp = belt_pixels(a.shape, foreground=foreground_prev, roi=roi,
                         dilate_px=self.mask_margin_px)
        vc = belt_pixels(b.shape, foreground=foreground_curr, roi=roi,
                         dilate_px=self.mask_margin_px)
        if vp.sum() < 256 or vc.sum() < 256:
            return TravelEstimate.failed(SOURCE, "too few belt pixels")
        peak_note = ""
        if initial_px is None:
            # the search runs on high-passed frames: shading and vignetting are static and
            # would pull a texture-less belt's correlation towards zero travel
            shifts, ncc = masked_ncc_u(self._terms(prev, foreground_prev, roi, a, vp),
                                       self._terms(curr, foreground_curr, roi, b, vc))
            lo, hi = self.travel_range_px
            ncc = np.where((shifts >= lo) & (shifts <= hi), ncc, np.nan)
            if not np.any(np.isfinite(ncc)):
                return TravelEstimate.failed(SOURCE, "no overlap of belt pixels")
            k = int(np.nanargmax(ncc))
            peak = float(ncc[k])
            if peak < self.min_ncc:
                return TravelEstimate.failed(
                    SOURCE, f"NCC peak {peak:.3f} below {self.min_ncc} (belt without texture?)"
                )
            # the runner-up is the best other local maximum (a broad main peak's shoulder
            # is not a rival)
            z = np.nan_to_num(ncc, nan=-np.inf)
            peaks = np.zeros(len(z), dtype=bool)
            peaks[1:-1] = (z[1:-1] >= z[:-2]) & (z[1:-1] >= z[2:]) & np.isfinite(z[1:-1])
            peaks &= np.abs(shifts - shifts[k]) > 1
            second = float(np.max(z[peaks])) if peaks.any() else 0.0
            if second > 0 and peak < self.min_peak_ratio * second:
                return TravelEstimate.failed(
                    SOURCE, f"ambiguous NCC peak ({peak:.3f} vs {second:.3f})"
                )
            du0 = float(shifts[k])
            if 0 < k < len(ncc) - 1 and np.isfinite(ncc[k - 1]) and np.isfinite(ncc[k + 1]):
                den = ncc[k - 1] - 2 * ncc[k] + ncc[k + 1]
                if den < 0:
                    du0 += float(np.clip(0.5 * (ncc[k - 1] - ncc[k + 1]) / den, -0.5, 0.5))
            peak_note = f"ncc={peak:.3f}"
            self.last_coarse_px = du0
            if expected_px is not None:
                expected, tolerance = expected_px
                if abs(du0 - expected) > tolerance + MAX_REFINE_STEP_PX:
                    return TravelEstimate.failed(
                        SOURCE, f"dense travel {du0:+.2f} px (coarse) disagrees with the "
                        f"expected {expected:+.2f} px")
        else:
            du0 = float(initial_px)
        d, cov, n, _rms = refine_translation(a, b, vp, vc, (du0, 0.0), stride=self.stride)
        if not np.all(np.isfinite(cov)) or n < 64:
            return TravelEstimate.failed(SOURCE, "direct alignment did not converge",
                                         n_inliers=n)
        sigma = float(math.sqrt(max(cov[0, 0], 0.0)))
        if abs(d[0] - du0) > MAX_REFINE_STEP_PX:
            return TravelEstimate.failed(
                SOURCE, f"alignment wandered from {du0:.2f} to {d[0]:.2f} px", n_inliers=n
            )
        if sigma > self.max_texture_sigma_px:
            return TravelEstimate.failed(
                SOURCE, f"uncertain alignment (sigma {sigma:.3f} px)", n_inliers=n
            )
        return TravelEstimate(float(d[0]), float(d[1]), sigma, n, SOURCE, True, peak_note)
