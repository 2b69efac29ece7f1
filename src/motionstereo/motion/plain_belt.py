"""Whether keypoints measured on "the belt" lie on the belt at all (issues 13, 19).

Keypoints are detected on the pixels the foreground calls belt. On a belt measured as plain
(the median local spread of its grey levels below :data:`PLAIN_BELT_MAX_STD_DN`, a near-white
belt) SIFT finds nothing on the belt itself: keypoints found there at all lie on something
the segmenter missed, objects that stand above the belt and move faster in the image (a
180 mm box under a camera 750 mm up moves 32 % faster than the belt), or marks of the belt
itself (dirt, labels, seams). Their travel used as the belt's gives a baseline as wrong as
that with a tiny formal uncertainty; which of the two it was, the pair's match tells
(:mod:`motionstereo.pipeline.feet_scale`).

:func:`check_keypoints_on_belt` measures the local spread at the inliers' positions against
the belt's: an inlier on texture :data:`OFF_BELT_STD_RATIO` times the belt's median and at
least :data:`OFF_BELT_MIN_STD_DN` does not lie on this belt.

The spread is that of the foreground's texture measure
(:func:`motionstereo.pipeline.foreground.belt_texture_std_dn`): the standard deviation of
4 x 4 windows of the frame taken at every second pixel; the belt's median is taken over
every 8th pixel of the frame in each direction.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

#: a belt whose median local spread is below this (grey levels, DN) is plain: it cannot be
#: matched on its own (the foreground's threshold of a textured belt)
PLAIN_BELT_MAX_STD_DN = 6.0
#: a keypoint whose local spread exceeds this many times the belt's median is not on it ...
OFF_BELT_STD_RATIO = 4.0
#: ... and at least this (DN): the faint texture of a plain belt itself stays below it
OFF_BELT_MIN_STD_DN = 6.0
#: the travel is the objects' when at least this share of its inliers lies off the belt
OFF_BELT_SHARE = 0.5


@dataclass(frozen=True)
class KeypointBeltCheck:
    """Result of :func:`check_keypoints_on_belt`.

    Attributes:
        belt_std_dn: median local spread of the belt pixels (DN).
        inliers: inliers checked.
        off_belt: how many of them lie on texture the belt does not have.
    """

    belt_std_dn: float
    inliers: int
    off_belt: int

    @property
    def plain(self) -> bool:
        """Whether the belt is plain (see :data:`PLAIN_BELT_MAX_STD_DN`)."""
        return self.belt_std_dn < PLAIN_BELT_MAX_STD_DN

    @property
    def share_off_belt(self) -> float:
        """Share of the inliers off the belt (0 without inliers)."""
        return self.off_belt / self.inliers if self.inliers else 0.0

    @property
    def on_objects(self) -> bool:
        """Whether the travel was measured on something other than the belt: a plain belt
        whose inliers lie, at least :data:`OFF_BELT_SHARE` of them, off its texture."""
        return self.plain and self.inliers > 0 and self.share_off_belt >= OFF_BELT_SHARE

    def describe(self) -> str:
        """One line for the travel's note."""
        return (f"{100 * self.share_off_belt:.0f} % of {self.inliers} keypoint inliers lie "
                f"on texture the plain belt (median local spread {self.belt_std_dn:.1f} DN) "
                "does not have: objects the segmenter missed, or marks on the belt")


def check_keypoints_on_belt(gray: np.ndarray, belt: np.ndarray,
                            points_px: np.ndarray) -> KeypointBeltCheck:
    """Where the inliers of a keypoint travel lie: on the belt's texture or off it.

    Args:
        gray: ``(H, W)`` grey frame (any numeric type; uint8 grey levels for the DN).
        belt: ``(H, W)`` bool, the pixels the keypoints were allowed on (the belt as the
            foreground and the ROI give it).
        points_px: ``(N, 2)`` inlier positions ``(u, v)`` in ``gray``.

    Returns:
        A :class:`KeypointBeltCheck`.
    """
    g = np.ascontiguousarray(np.asarray(gray)[::2, ::2], np.float32)
    m = np.asarray(belt, bool)[::2, ::2]
    if g.ndim != 2 or m.shape != g.shape:
        raise ValueError(f"a grey frame and a mask of its shape are needed, got "
                         f"{np.shape(gray)} and {np.shape(belt)}")
    mean = cv2.boxFilter(g, -1, (4, 4))
    sq = cv2.boxFilter(g * g, -1, (4, 4))
    std = np.sqrt(np.maximum(sq - mean * mean, 0.0))
    # the belt's median from every 4th of those pixels in each direction (every 8th of the
    # frame's): 0.2 instead of 13 ms at 1280x720, the same to a few hundredths of a DN
    grid = m[::4, ::4]
    belt_std = float(np.median(std[::4, ::4][grid])) if grid.any() else (
        float(np.median(std[m])) if m.any() else 0.0)
    pts = np.asarray(points_px, np.float64).reshape(-1, 2)
    if pts.size == 0:
        return KeypointBeltCheck(belt_std, 0, 0)
    iu = np.clip(np.rint(pts[:, 0] / 2).astype(np.int64), 0, g.shape[1] - 1)
    iv = np.clip(np.rint(pts[:, 1] / 2).astype(np.int64), 0, g.shape[0] - 1)
    limit = max(OFF_BELT_STD_RATIO * belt_std, OFF_BELT_MIN_STD_DN)
    off = int(np.count_nonzero(std[iv, iu] > limit))
    return KeypointBeltCheck(belt_std, len(pts), off)
