"""Phantom objects: what an encoder's displaced block of belt texture makes of the heights.

At low bit rates an H.264 encoder copies blocks of the belt's texture by its own motion
vectors (quarter-pixel steps chained over frames): a block displaced by ``delta`` px along the
belt reads a disparity ``travel + delta`` and becomes an "object" of height
``Z_b delta / (travel + delta)`` (at CRF 32 on lab-sd: 10-40 mm, up to 134 x 89 mm; docs/
results.md, 2026-12-21). Nothing in the one pair tells it from a real object, and the
segmenter does not see it (it has the belt's colours).

A second pair with the same later frame and another, shorter baseline does: a real object's
disparity excess over the belt scales with the baseline and its height stays the same,
while the displaced block's excess does not (it stays ``delta`` where the block is in the
later frame, or vanishes where it was in the earlier one), so its height changes with the
baseline. :func:`parallax_verdicts` compares each object's median height at the two
baselines (every frame between the pair's, up to two); only objects the segmenter did not
see are tested (the others the colours confirm), and the broad parts of a seen one beyond
the segmenter's mask (a phantom joined to it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

#: an object whose median height at the second baseline differs from its height at the
#: pair's by more than this share of it (and :data:`PHANTOM_MIN_CHANGE_MM`) is no object:
#: a displaced block's height changes by ``1 / share - 1`` of itself with a baseline
#: ``share`` as long (x2 at half the travel), or vanishes; real objects on the rendered
#: clips change by at most 0.12 (docs/results.md, 2026-12-21, phantom objects)
PHANTOM_MAX_CHANGE = 0.5
#: below this change of its median height (mm) an object is never a phantom (height noise)
PHANTOM_MIN_CHANGE_MM = 5.0
#: object pixels with heights at both baselines needed to judge it (fewer: kept, unjudged)
MIN_JUDGED_PX = 40


@dataclass(frozen=True)
class ParallaxVerdict:
    """One object's heights at a pair's baseline and at the shorter ones of the frames
    between.

    Attributes:
        label: its label in the map given to :func:`parallax_verdicts`.
        pixels: its pixels.
        height_mm: median height at the pair's baseline (NaN: too few measured pixels).
        other_heights_mm: median heights at the other baselines, on the same pixels (NaN:
            too few measured pixels there).
        phantom: its height changed with the baseline (dropped).
    """

    label: int
    pixels: int
    height_mm: float
    other_heights_mm: tuple[float, ...]
    phantom: bool


def unseen_objects(foreground: np.ndarray, segmented: np.ndarray, *, min_px: int,
                   core_px: int = 0, min_covered: float = 0.5) -> tuple[np.ndarray, int]:
    """The objects of ``foreground`` the segmenter did not see, and the broad parts of
    those it saw that lie beyond its mask, labelled.

    An object counts as seen where the segmenter's mask (and 2 px around it) covers at least
    ``min_covered`` of it, as in :func:`~motionstereo.pipeline.foreground.
    refine_with_segmenter`; objects under ``min_px`` pixels are left out (fragments). With
    ``core_px``, a seen object's pixels beyond the mask form parts of their own where they
    survive an erosion by ``core_px`` (a phantom joined to a real object; not the thin
    rims the matcher's window fattens an object by), of ``min_px`` pixels or more.

    Returns:
        ``(labels, objects)``: ``(H, W)`` int32, 0 or the label of an unseen object (1 to
        ``objects``) or part (above).
    """
    n, labels = cv2.connectedComponents(foreground.astype(np.uint8), connectivity=8)
    if n <= 1:
        return np.zeros(foreground.shape, np.int32), 0
    near = cv2.dilate(segmented.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    area = np.bincount(labels.ravel(), minlength=n)
    covered = np.bincount(labels[near & foreground], minlength=n)
    unseen = (covered < min_covered * area) | (covered == 0)
    unseen &= area >= min_px
    unseen[0] = False
    keep = np.cumsum(unseen).astype(np.int32) * unseen
    out, objects = keep[labels], int(keep.max(initial=0))
    beyond = foreground & ~near & (out == 0)
    if core_px <= 0 or not beyond.any():
        return out, objects
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * core_px + 1,) * 2)
    core = cv2.erode(beyond.astype(np.uint8), disk).astype(bool)
    n_part, parts = cv2.connectedComponents(beyond.astype(np.uint8), connectivity=8)
    broad = np.zeros(n_part, bool)
    broad[np.unique(parts[core])] = True
    broad &= np.bincount(parts.ravel(), minlength=n_part) >= min_px
    broad[0] = False
    numbers = (np.cumsum(broad).astype(np.int32) + objects) * broad
    return np.where(out > 0, out, numbers[parts]), objects


def parallax_verdicts(labels: np.ndarray, height_mm: np.ndarray,
                      other_heights_mm: list[np.ndarray]) -> list[ParallaxVerdict]:
    """Each labelled object's median heights at a pair's baseline and at other ones, and
    whether it is a phantom: at one of them its height changed by more than
    :data:`PHANTOM_MAX_CHANGE` of itself and :data:`PHANTOM_MIN_CHANGE_MM` (compared on the
    pixels measured at both; with fewer than :data:`MIN_JUDGED_PX` of them, not judged).

    Args:
        labels: ``(H, W)`` int, 0 or an object's label (:func:`unseen_objects`).
        height_mm: heights of the pair (NaN: not measured).
        other_heights_mm: heights at the other baselines, on the same grid.
    """
    out = []
    for label in range(1, int(labels.max(initial=0)) + 1):
        mask = labels == label
        h1, others, phantom = math.nan, [], False
        for other in other_heights_mm:
            both = mask & np.isfinite(height_mm) & np.isfinite(other)
            if np.count_nonzero(both) < MIN_JUDGED_PX:
                others.append(math.nan)
                continue
            h_pair = float(np.median(height_mm[both]))
            h1 = h_pair if math.isnan(h1) else h1
            others.append(float(np.median(other[both])))
            change = abs(others[-1] - h_pair)
            phantom |= change > max(PHANTOM_MIN_CHANGE_MM, PHANTOM_MAX_CHANGE * abs(h_pair))
        out.append(ParallaxVerdict(label, int(np.count_nonzero(mask)), h1, tuple(others),
                                   phantom))
    return out
