"""Belt travel from SIFT keypoints matched with FLANN (the published method).

Keypoints are detected on belt pixels only (foreground grown by a margin, ROI only), matched
between two aligned frames with FLANN and Lowe's ratio test, then the displacement histogram's
mode is found and refined to sub-pixel: the matches around the mode are iterated to those within
``inlier_sigmas`` standard deviations of their mean, and the mean of those is the travel. Its
standard error is the uncertainty.

The reference used FLANN's hierarchical k-means tree (``algorithm=2``); a randomised KD-tree
forest (``algorithm=1``) is the usual choice for float SIFT descriptors. Both are available
(``index="kmeans"`` / ``"kdtree"``); on 640x360 belt textures they find the same inliers and the
KD-tree builds faster (see ``tests/motion/test_keypoints.py`` for the measured comparison).

Example::

    est = KeypointTravelEstimator()
    f0 = est.features(frame0, foreground=mask0)
    f1 = est.features(frame1, foreground=mask1)
    travel = est.estimate(f0, f1)          # TravelEstimate, travel_px along +u
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import cv2
import numpy as np

from motionstereo.motion.estimate import Roi, TravelEstimate, as_gray, belt_pixels

SOURCE = "keypoints"

#: see :attr:`KeypointTravelEstimator.static_px`, px
STATIC_MODE_PX = 0.3

_FLANN_SEED = 0x5EED
_FLANN_KDTREE = 1
_FLANN_KMEANS = 2


@dataclass(frozen=True)
class Features:
    """SIFT features of one aligned frame.

    Attributes:
        points_px: ``(N, 2)`` float32 keypoint positions ``(u, v)``.
        descriptors: ``(N, 128)`` float32 SIFT descriptors (``(0, 128)`` when none).
        shape: ``(H, W)`` of the frame.
    """

    points_px: np.ndarray
    descriptors: np.ndarray
    shape: tuple[int, int]

    def __len__(self) -> int:
        return int(self.points_px.shape[0])


class KeypointTravelEstimator:
    """SIFT + FLANN belt-travel estimator; detection is split from matching so a stream detects
    each frame once.

    Args:
        index: FLANN index, ``"kmeans"`` (hierarchical k-means tree, the reference) or
            ``"kdtree"`` (randomised KD-trees).
        checks: FLANN search checks (leaves visited); more is slower and more exact.
        ratio: Lowe's ratio-test threshold.
        n_features: SIFT feature cap (0 = unlimited).
        contrast_threshold: SIFT contrast threshold (lower finds more on faint belts).
        mask_margin_px: foreground is grown by this many pixels before detection.
        max_dv_px: matches whose v-displacement differs from the mode's by more are dropped.
        travel_range_px: ``(min, max)`` plausible travel along +u, px.
        bin_px: width of the displacement-histogram bins, px.
        inlier_sigmas: inliers are the matches within this many standard deviations of their
            mean (iterated from the histogram mode); the reference used one.
        min_inliers: fewer inliers than this and the estimate is reported as failed.
        detect_scale: detect on the frame resized by this factor (<= 1; positions are mapped
            back to full-resolution pixels). SIFT doubles its input first, so 0.5 on a
            1280x720 frame costs about a quarter of full size while its sub-pixel keypoints,
            averaged over hundreds of inliers, still give the travel to a few hundredths of
            a pixel.

    Attributes:
        static_px: a displacement mode within this of zero (:data:`STATIC_MODE_PX`) is
            static content (a fixed bar or a burnt-in overlay over the belt; compressed
            video's copied blocks) when another mode away from zero holds ``min_inliers``
            matches: that one is the travel, noted in the estimate's ``reason`` (0: the
            highest mode, whatever it is). A stopped belt has no moving mode and reads zero.
    """

    def __init__(
        self,
        *,
        index: str = "kdtree",
        checks: int = 32,
        ratio: float = 0.75,
        n_features: int = 4000,
        contrast_threshold: float = 0.02,
        mask_margin_px: int = 6,
        max_dv_px: float = 2.0,
        travel_range_px: tuple[float, float] = (-1e9, 1e9),
        bin_px: float = 0.5,
        inlier_sigmas: float = 1.0,
        min_inliers: int = 12,
        detect_scale: float = 1.0,
    ) -> None:
        if not 0.1 <= detect_scale <= 1.0:
            raise ValueError(f"detect_scale must be in [0.1, 1], got {detect_scale}")
        self.detect_scale = float(detect_scale)
        if index == "kmeans":
            index_params = {
                "algorithm": _FLANN_KMEANS,
                "branching": 32,
                "iterations": 11,
                "cb_index": 0.2,
            }
        elif index == "kdtree":
            index_params = {"algorithm": _FLANN_KDTREE, "trees": 4}
        else:
            raise ValueError(f"index must be 'kmeans' or 'kdtree', got {index!r}")
        self.index = index
        self._matcher = cv2.FlannBasedMatcher(index_params, {"checks": int(checks)})
        self._index_params, self._checks = index_params, int(checks)
        self._sift_params = {"nfeatures": int(n_features),
                             "contrastThreshold": float(contrast_threshold)}
        self._sift = cv2.SIFT_create(**self._sift_params)
        self.ratio = float(ratio)
        self.mask_margin_px = int(mask_margin_px)
        self.max_dv_px = float(max_dv_px)
        self.travel_range_px = (float(travel_range_px[0]), float(travel_range_px[1]))
        self.bin_px = float(bin_px)
        self.inlier_sigmas = float(inlier_sigmas)
        self.min_inliers = int(min_inliers)
        self.static_px = STATIC_MODE_PX

    def copy(self) -> KeypointTravelEstimator:
        """The same estimator with detector and matcher objects of its own (for another
        thread: OpenCV's are not shared between threads); the same features and travels."""
        other = copy.copy(self)
        other._sift = cv2.SIFT_create(**self._sift_params)
        other._matcher = cv2.FlannBasedMatcher(self._index_params, {"checks": self._checks})
        return other

    # ------------------------------------------------------------------ detection
    def features(
        self,
        frame: np.ndarray,
        *,
        foreground: np.ndarray | None = None,
        roi: Roi | None = None,
    ) -> Features:
        """Detect SIFT features on the belt pixels of one aligned frame.

        Args:
            frame: ``(H, W)`` or ``(H, W, 3)`` aligned image.
            foreground: optional ``(H, W)`` map, non-zero on objects (excluded).
            roi: optional ``(x0, y0, w, h)`` measurement region.

        Returns:
            The frame's :class:`Features`.
        """
        gray = as_gray(frame)
        allowed = belt_pixels(
            gray.shape, foreground=foreground, roi=roi, dilate_px=self.mask_margin_px
        )
        return self._detect(gray, [allowed])[0]

    def features_and_subset(
        self,
        frame: np.ndarray,
        *,
        foreground: np.ndarray | None,
        subset_foreground: np.ndarray | None,
        roi: Roi | None = None,
    ) -> tuple[Features, Features]:
        """The features of :meth:`features` for two masks, from one detection.

        ``subset_foreground`` must exclude at least what ``foreground`` excludes (e.g. the
        belt only, inside everything but the static surroundings). OpenCV's SIFT keeps its
        ``n_features`` strongest keypoints of the whole image before it applies the mask, and
        the mask only drops keypoints by their position, so the keypoints of the smaller mask
        are exactly those of the larger one that lie in it, in the same order, with the same
        descriptors: the result equals two calls of :meth:`features` at the cost of one.

        Returns:
            ``(features with foreground, features with subset_foreground)``.
        """
        gray = as_gray(frame)
        wide = belt_pixels(gray.shape, foreground=foreground, roi=roi,
                           dilate_px=self.mask_margin_px)
        narrow = belt_pixels(gray.shape, foreground=subset_foreground, roi=roi,
                             dilate_px=self.mask_margin_px)
        if np.any(narrow & ~wide):
            raise ValueError("subset_foreground must exclude everything foreground excludes")
        full, part = self._detect(gray, [wide, narrow])
        return full, part

    def _detect(self, gray: np.ndarray, allowed: list[np.ndarray]) -> list[Features]:
        """Detect once with ``allowed[0]``; the features inside each of ``allowed`` (the
        later masks lie inside the first)."""
        empty = Features(np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32),
                         gray.shape)
        if not allowed[0].any():
            return [empty] * len(allowed)
        masks = [a.astype(np.uint8) * 255 for a in allowed]
        s = self.detect_scale
        image = gray
        if s < 1.0:
            # an explicit size makes OpenCV map with exactly W / w (with fx it would use 1 / s)
            size = (max(1, round(gray.shape[1] * s)), max(1, round(gray.shape[0] * s)))
            image = cv2.resize(gray, size, interpolation=cv2.INTER_AREA)
            masks = [cv2.resize(m, size, interpolation=cv2.INTER_NEAREST) for m in masks]
        kps, desc = self._sift.detectAndCompute(image, masks[0])
        if desc is None or len(kps) == 0:
            return [empty] * len(allowed)
        pts = np.array([k.pt for k in kps], dtype=np.float32).reshape(-1, 2)
        desc = np.asarray(desc, dtype=np.float32)
        # OpenCV's mask test: the pixel at (int)(pt + 0.5)
        iu = (pts[:, 0] + np.float32(0.5)).astype(np.int64)
        iv = (pts[:, 1] + np.float32(0.5)).astype(np.int64)
        if s < 1.0:
            # pixel centres: full-resolution x = (x_small + 0.5) / s - 0.5 (INTER_AREA)
            sx, sy = gray.shape[1] / image.shape[1], gray.shape[0] / image.shape[0]
            pts = ((pts + 0.5) * np.array([sx, sy], np.float32) - 0.5).astype(np.float32)
        out = [Features(pts, desc, gray.shape)]
        for m in masks[1:]:
            keep = m[iv, iu] > 0
            out.append(Features(pts[keep], desc[keep], gray.shape))
        return out

    # ------------------------------------------------------------------ matching
    def displacements(self, prev: Features, curr: Features) -> np.ndarray:
        """Ratio-test matches from ``prev`` to ``curr`` as ``(M, 2)`` displacements (du, dv)."""
        return self._matches(prev, curr)[0]

    def _matches(self, prev: Features, curr: Features) -> tuple[np.ndarray, np.ndarray]:
        """The displacements of :meth:`displacements` and the ``(M, 2)`` positions in
        ``curr`` of the matches they belong to."""
        none = np.zeros((0, 2), np.float64)
        if len(prev) < 2 or len(curr) < 2:
            return none, none
        # FLANN builds its randomised index from OpenCV's per-thread RNG: without a fixed
        # seed, the matches (and the travel, by a few thousandths of a pixel) would depend
        # on whatever drew from that RNG earlier in the process.
        cv2.setRNGSeed(_FLANN_SEED)
        knn = self._matcher.knnMatch(prev.descriptors, curr.descriptors, k=2)
        q, t = [], []
        for pair in knn:
            if len(pair) == 2 and pair[0].distance < self.ratio * pair[1].distance:
                q.append(pair[0].queryIdx)
                t.append(pair[0].trainIdx)
        if not q:
            return none, none
        at = curr.points_px[np.array(t)].astype(np.float64)
        d = at - prev.points_px[np.array(q)]
        lo, hi = self.travel_range_px
        keep = (d[:, 0] >= lo) & (d[:, 0] <= hi)
        return d[keep], at[keep]

    def estimate(self, prev: Features, curr: Features) -> TravelEstimate:
        """Belt travel from ``prev`` to ``curr`` (see :func:`travel_from_displacements`)."""
        return self.estimate_with_inliers(prev, curr)[0]

    def estimate_with_inliers(self, prev: Features, curr: Features
                              ) -> tuple[TravelEstimate, np.ndarray]:
        """:meth:`estimate`, and the ``(N, 2)`` positions ``(u, v)`` in ``curr`` of the
        inliers it averaged (none when it failed): where the travel was measured."""
        none = np.zeros((0, 2), np.float64)
        if len(prev) < self.min_inliers or len(curr) < self.min_inliers:
            return TravelEstimate.failed(
                SOURCE, f"too few keypoints on the belt ({len(prev)}, {len(curr)})",
                n_inliers=min(len(prev), len(curr)),
            ), none
        d, at = self._matches(prev, curr)
        est, sel = _travel_and_inliers(
            d,
            bin_px=self.bin_px,
            max_dv_px=self.max_dv_px,
            inlier_sigmas=self.inlier_sigmas,
            min_inliers=self.min_inliers,
            static_px=self.static_px,
        )
        if not est.ok or sel is None:
            return est, none
        finite = np.all(np.isfinite(d), axis=1)
        return est, at[finite][sel]

    def estimate_frames(
        self,
        prev: np.ndarray,
        curr: np.ndarray,
        *,
        foreground_prev: np.ndarray | None = None,
        foreground_curr: np.ndarray | None = None,
        roi: Roi | None = None,
    ) -> TravelEstimate:
        """Convenience: detect on both frames and estimate the travel between them."""
        return self.estimate(
            self.features(prev, foreground=foreground_prev, roi=roi),
            self.features(curr, foreground=foreground_curr, roi=roi),
        )


def travel_from_displacements(
    d: np.ndarray,
    *,
    bin_px: float = 0.5,
    max_dv_px: float = 2.0,
    inlier_sigmas: float = 1.0,
    min_inliers: int = 12,
    max_iterations: int = 20,
    source: str = SOURCE,
) -> TravelEstimate:
    """The mode of a displacement set, refined to sub-pixel.

    1. Histogram of du (``bin_px`` bins, smoothed [1, 2, 1]); its peak is the coarse mode.
    2. Matches within two bins of the mode and within ``max_dv_px`` of their median dv are
       candidates.
    3. Robust spread of the candidates (1.4826 MAD, per axis); iterate: keep the candidates
       within ``inlier_sigmas`` spreads of the centre, centre = their mean, until stable.
    4. travel = mean du of the inliers; sigma = the robust spread / sqrt(n).

    Args:
        d: ``(M, 2)`` displacements ``(du, dv)`` in px.
        bin_px: histogram bin width, px.
        max_dv_px: tolerance on dv about the candidates' median, px.
        inlier_sigmas: clip width in standard deviations.
        min_inliers: minimum inliers for a usable estimate.
        max_iterations: cap on the clipping iterations.
        source: ``source`` of the returned estimate.

    Returns:
        A :class:`TravelEstimate`; ``ok=False`` with a reason when there is too little support.
    """
    return _travel_and_inliers(d, bin_px=bin_px, max_dv_px=max_dv_px,
                               inlier_sigmas=inlier_sigmas, min_inliers=min_inliers,
                               max_iterations=max_iterations, source=source)[0]


def _travel_and_inliers(
    d: np.ndarray,
    *,
    bin_px: float = 0.5,
    max_dv_px: float = 2.0,
    inlier_sigmas: float = 1.0,
    min_inliers: int = 12,
    max_iterations: int = 20,
    source: str = SOURCE,
    static_px: float = 0.0,
) -> tuple[TravelEstimate, np.ndarray | None]:
    """:func:`travel_from_displacements` and its inliers: a boolean mask over the finite
    rows of ``d`` (None when it failed)."""
    d = np.asarray(d, dtype=np.float64).reshape(-1, 2)
    d = d[np.all(np.isfinite(d), axis=1)]
    if len(d) < min_inliers:
        return TravelEstimate.failed(source, f"too few matches ({len(d)})",
                                     n_inliers=len(d)), None
    du, dv = d[:, 0], d[:, 1]
    lo = math.floor(du.min() / bin_px) - 2
    hi = math.ceil(du.max() / bin_px) + 3
    if hi - lo > 2_000_000:
        return TravelEstimate.failed(source, "displacement range too wide",
                                     n_inliers=len(d)), None
    hist, edges = np.histogram(du, bins=np.arange(lo, hi + 1) * bin_px)
    mode, note = _displacement_mode(du, hist, edges, bin_px=bin_px, min_inliers=min_inliers,
                                    static_px=static_px)
    cand = np.abs(du - mode) <= 2.0 * bin_px
    if cand.sum() < min_inliers:
        return TravelEstimate.failed(
            source, f"no clear displacement mode ({int(cand.sum())} matches near it)",
            n_inliers=int(cand.sum()),
        ), None
    dv0 = float(np.median(dv[cand]))
    cand &= np.abs(dv - dv0) <= max_dv_px
    if cand.sum() < min_inliers:
        return TravelEstimate.failed(
            source, f"too few matches agree in v ({int(cand.sum())})", n_inliers=int(cand.sum())
        ), None
    # robust spread of the candidates (fixed during the clipping, so a one-sigma clip does not
    # shrink onto itself), then iterate the centre
    mu = np.median(d[cand], axis=0)
    scale = np.maximum(1.4826 * np.median(np.abs(d[cand] - mu), axis=0), 1e-3)
    sel = cand.copy()
    for _ in range(max_iterations):
        new = cand & np.all(np.abs(d - mu) <= inlier_sigmas * scale, axis=1)
        if new.sum() < 1:
            break
        mu_new = d[new].mean(axis=0)
        done = np.array_equal(new, sel)
        sel, mu = new, mu_new
        if done:
            break
    n = int(sel.sum())
    if n < min_inliers:
        return TravelEstimate.failed(source, f"too few inliers ({n})", n_inliers=n), None
    # standard error from the un-truncated (robust) spread: the truncated inliers' own spread
    # would understate it
    sigma = max(float(scale[0]), float(np.std(du[sel])), 1e-3) / math.sqrt(n)
    return TravelEstimate(float(mu[0]), float(mu[1]), sigma, n, source, True, note), sel


def _displacement_mode(du: np.ndarray, hist: np.ndarray, edges: np.ndarray, *,
                       bin_px: float, min_inliers: int, static_px: float
                       ) -> tuple[float, str]:
    """The coarse mode of the displacements ``du`` (the peak of their ``hist`` over
    ``edges``, smoothed [1, 2, 1]), and a note: with ``static_px`` > 0, a peak within
    ``static_px`` of zero gives way to the highest peak clear of it (two bins beyond) when
    ``min_inliers`` matches lie within two bins of that one (static content over a moving
    belt, see :class:`KeypointTravelEstimator`)."""
    smooth = np.convolve(hist, [1.0, 2.0, 1.0], mode="same")
    centres = 0.5 * (edges[:-1] + edges[1:])
    k = int(np.argmax(smooth))
    if not static_px > 0 or abs(centres[k]) >= static_px:
        return float(centres[k]), ""
    clear = np.abs(centres) > static_px + 2.0 * bin_px
    if not clear.any():
        return float(centres[k]), ""
    k2 = int(np.argmax(np.where(clear, smooth, -1.0)))
    moving = int(np.count_nonzero(np.abs(du - centres[k2]) <= 2.0 * bin_px))
    if moving < min_inliers:
        return float(centres[k]), ""
    still = int(np.count_nonzero(np.abs(du - centres[k]) <= 2.0 * bin_px))
    return float(centres[k2]), (f"{still} keypoint matches at zero shift left out (static "
                                f"content over the belt?)")
