"""The scale of a pair whose travel was measured on objects the segmenter missed (issues 13, 19).

On a plain belt the keypoints found on "the belt" lie on objects the segmenter missed
(:mod:`motionstereo.motion.plain_belt`): the travel is theirs, too long by their height
(a 180 mm box under a camera 750 mm up: +32 %). The belt itself cannot be matched (it is
plain), and painting it at that travel hides the error: the object the travel came from reads
as belt. What anchors the scale is where the objects meet the belt: matched *unpainted* over
the disparities from the deepest the objects' travel can put the belt to the height limit,
the objects' textured pixels (what the plain belt does not have: the objects' outline from
the image, not from the segmenter that missed them) hold their lowest visible parts, and the
belt-contact correction (:func:`~motionstereo.reconstruct.belt_contact.belt_contact_travel`)
puts those on the belt. The pair is then matched at that travel as usual.

When nothing anchors it (too few textured pixels, a floor at the bottom of the search, a
floor not clearly below the measured travel's: less than :data:`FEET_MIN_CORRECTION_PX` or
twice its own uncertainty), the pair keeps the measured travel and its status says so
(:data:`STATUS_UNANCHORED`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from motionstereo.motion.estimate import as_gray
from motionstereo.motion.plain_belt import OFF_BELT_MIN_STD_DN, OFF_BELT_STD_RATIO
from motionstereo.reconstruct.belt_contact import ContactCorrection

#: ``status`` of a pair whose travel came from missed objects and whose scale nothing anchors
STATUS_UNANCHORED = "scale-unanchored"
#: ``scale_from`` of such a pair's record: the objects' feet, the travel kept (the keypoints
#: lie lowest), nothing
SCALE_FROM_FEET, SCALE_KEPT, SCALE_NONE = "feet", "kept", "none"
#: window of the local spread that outlines the objects on a plain belt, px
TEXTURE_WINDOW_PX = 5
#: a feet correction of the travel smaller than this (px of disparity) is not believed: the
#: 3rd percentile of an unpainted match's heights lies that far below the true floor by
#: noise alone (rendered `sea` at 640x360 without a segmenter, 1 px = 43 mm there: floors
#: 0.9-2 px below the fish's travel, baselines 2.7-6.2 % short, where the fish's own
#: travel was 0-2.6 % long); on the plain-belt lab-sd scene of a 180 mm box it was 13 px
FEET_MIN_CORRECTION_PX = 2.0
#: share of the textured pixels standing above the travel's plane that shows the keypoints
#: lie lowest (the belt-contact correction's percentile)
ABOVE_SHARE = 0.03


def textured_pixels(image: np.ndarray, belt: np.ndarray) -> np.ndarray:
    """Pixels whose local spread a plain belt does not have: the objects on it.

    A pixel is textured when the standard deviation of its ``TEXTURE_WINDOW_PX`` window
    exceeds :data:`~motionstereo.motion.plain_belt.OFF_BELT_STD_RATIO` times the belt's median
    and :data:`~motionstereo.motion.plain_belt.OFF_BELT_MIN_STD_DN` (the test of the
    keypoints on a plain belt).

    Args:
        image: ``(H, W)`` or ``(H, W, 3)`` aligned frame.
        belt: ``(H, W)`` bool, the pixels that may be belt (its median is taken there).

    Returns:
        ``(H, W)`` bool.
    """
    g = as_gray(image).astype(np.float32)
    k = (TEXTURE_WINDOW_PX, TEXTURE_WINDOW_PX)
    mean = cv2.boxFilter(g, -1, k)
    std = np.sqrt(np.maximum(cv2.boxFilter(g * g, -1, k) - mean * mean, 0.0))
    belt = np.asarray(belt, bool)
    base = float(np.median(std[belt])) if belt.any() else 0.0
    return std > max(OFF_BELT_STD_RATIO * base, OFF_BELT_MIN_STD_DN)


def combined_contact(measured_px: float, feet: ContactCorrection,
                     final: ContactCorrection | None, belt_distance_mm: float
                     ) -> ContactCorrection:
    """One correction from the measured travel to the pair's final one: the feet's (from the
    measured travel) then the usual belt contact at that travel (``final``, if applied).

    The floor is the one the final travel puts on the belt, read with the measured travel;
    the uncertainty is both steps' in quadrature.
    """
    travel = final.travel_px if final is not None and final.applied else feet.travel_px
    sigma = feet.travel_sigma_px
    if final is not None and final.applied and math.isfinite(final.travel_sigma_px):
        sigma = math.hypot(sigma, final.travel_sigma_px)
    floor = belt_distance_mm * (1.0 - measured_px / travel)
    return ContactCorrection(travel, measured_px, floor, feet.n_pixels, True,
                             floor_sigma_mm=feet.floor_sigma_mm, travel_sigma_px=sigma)


def stands_above(disparity_px: np.ndarray, textured: np.ndarray, travel_px: float) -> bool:
    """Whether at least :data:`ABOVE_SHARE` of the textured pixels stand more than
    :data:`FEET_MIN_CORRECTION_PX` above the plane the travel puts at the belt: then the
    keypoints lie on the lowest textured parts of the view, marks of the belt itself (dirt,
    labels, seams: a plain belt's travel measured right) or objects too low to be told from
    it, under objects that stand on it."""
    d = np.asarray(disparity_px)[np.asarray(textured, bool)]
    d = d[np.isfinite(d)]
    return bool(d.size and np.mean(d > travel_px + FEET_MIN_CORRECTION_PX) >= ABOVE_SHARE)


def scale_note(measured_px: float, feet: ContactCorrection, *, lowest: bool = False) -> str:
    """The ``scale_check`` of a pair whose travel came from keypoints off a plain belt's
    texture: the scale from the objects' feet, kept (``lowest``: the keypoints lie lowest,
    see :func:`stands_above`), or unanchored."""
    head = (f"travel {measured_px:.2f} px measured on keypoints off the plain belt's "
            "texture (objects the segmenter missed, or marks on the belt)")
    if feet.applied:
        return (f"{head}; scale from the objects' feet: floor {feet.floor_height_mm:+.1f} mm "
                f"over {feet.n_pixels} textured px, travel {feet.travel_px:.2f} px")
    if lowest:
        return (f"{head}; travel kept: no feet lie below it ({feet.reason}), and objects "
                f"stand more than {FEET_MIN_CORRECTION_PX:g} px above it: the keypoints lie "
                "on the belt's marks or on objects as low")
    return (f"{head}; UNANCHORED: {feet.reason or 'no floor'}; heights and sizes are not to "
            "be trusted")
