"""Low faces read as the smooth surfaces they are: the match's noise at an object's foot
averaged out.

A sloping face near the belt (a pyramid's foot, a ramp, a fish's flank) is read with a
disparity noise that is small per pixel (0.07-0.09 px, about 0.8 mm at the 1280x720 lab rig)
but that sets where the face seems to leave the belt: an object's extent above a height is
that of its noisiest foot pixels. Where the disparities of a square window about a low object
pixel are a quadratic surface to within the noise (the window's least-squares quadratic
leaves a small residual), the pixel takes the surface's value at its centre: a plane keeps
its slope and a curved flank its curvature (a plane's mean would lower a convex flank), and
both lose their noise. A step (a box's rim, a plate's edge) or a thin part is no such
surface over the window and keeps its values, and so does every pixel above the low band
(tall faces and tops read as they were) and every pixel whose window holds a missing
disparity. Measured in docs/results.md (2026-12-21, session 19).
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from motionstereo.errors import InputError
from motionstereo.stereo.result import SMOOTHED

#: the window's half-width (11 x 11 px): the match's noise is correlated over its census
#: window (7 x 5), so a smaller window averages out little of it
LOW_FACE_RADIUS_PX = 5
#: the least-squares quadratic's residual (RMS over the window) under which the window is a
#: smooth surface: a face's own noise is 0.07-0.09 px at the lab rig (2 mm of height there)
LOW_FACE_MAX_RESIDUAL_PX = 0.22
#: object pixels at most this high above the belt are smoothed (the foot of a face)
LOW_FACE_CEILING_MM = 20.0


def low_face_surfaces(disparity_px: np.ndarray, objects: np.ndarray, belt_px: float,
                     belt_distance_mm: float, *, radius_px: int = LOW_FACE_RADIUS_PX,
                     max_residual_px: float = LOW_FACE_MAX_RESIDUAL_PX,
                     ceiling_mm: float = LOW_FACE_CEILING_MM) -> np.ndarray:
    """The object pixels of the low band whose window is a smooth surface (a quadratic to
    within ``max_residual_px``), and the surface's values.

    On the top-down aligned grid a point ``h`` above the belt reads ``D = belt_px * Z_b /
    (Z_b - h)``, so the low band is ``D <= belt_px * Z_b / (Z_b - ceiling_mm)``.

    Args:
        disparity_px: ``(H, W)`` float disparities (NaN: none).
        objects: ``(H, W)`` bool, the object pixels (only they are changed).
        belt_px: the belt's disparity (the pair's travel), > 0.
        belt_distance_mm: the belt's distance from the camera, > ``ceiling_mm``.
        radius_px: the window's half-width (>= 1).
        max_residual_px: the largest RMS residual of the window's quadratic (> 0).
        ceiling_mm: the highest point of the band smoothed (> 0).

    Returns:
        ``(changed, values)``: the ``(H, W)`` bool pixels to change and the ``(H, W)``
        float64 surface values (meaningful where ``changed``).

    Raises:
        InputError: shapes differ or a parameter is out of range.
    """
    d = np.asarray(disparity_px)
    found = _low_face_box(d, objects, belt_px, belt_distance_mm, radius_px=radius_px,
                          max_residual_px=max_residual_px, ceiling_mm=ceiling_mm)
    changed = np.zeros(d.shape, bool)
    values = np.asarray(d, np.float64).copy()
    if found is not None:
        box, changed[box], fitted = found
        values[box] = np.where(changed[box], fitted, values[box])
    return changed, values


def _low_face_box(d: np.ndarray, objects: np.ndarray, belt_px: float,
                  belt_distance_mm: float, *, radius_px: int = LOW_FACE_RADIUS_PX,
                  max_residual_px: float = LOW_FACE_MAX_RESIDUAL_PX,
                  ceiling_mm: float = LOW_FACE_CEILING_MM
                  ) -> tuple[tuple[slice, slice], np.ndarray, np.ndarray] | None:
    """:func:`low_face_surfaces` (its checks, its arguments) on the box of the low pixels
    widened by a window's half-width, the only pixels it changes or reads:
    ``(box, changed, values)`` there (float64 surface values, meaningful where
    ``changed``); None where no pixel is low. The low pixels are looked for on the objects'
    box only (a low pixel is an object's)."""
    if d.ndim != 2 or np.shape(objects) != d.shape:
        raise InputError(f"disparity {d.shape} and objects {np.shape(objects)} must be the "
                         "same 2-D shape")
    if not (belt_px > 0 and belt_distance_mm > ceiling_mm > 0 and radius_px >= 1
            and max_residual_px > 0):
        raise InputError(f"need belt_px > 0, belt_distance_mm > ceiling_mm > 0, radius_px >= "
                         f"1 and max_residual_px > 0 (got {belt_px}, {belt_distance_mm}, "
                         f"{ceiling_mm}, {radius_px}, {max_residual_px})")
    objects = np.asarray(objects, bool)
    ceiling_px = belt_px * belt_distance_mm / (belt_distance_mm - ceiling_mm) - belt_px

    def low_in(box: tuple[slice, slice]) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return objects[box] & np.isfinite(d[box]) & (d[box] - belt_px <= ceiling_px)

    seen = _box_of(objects)
    inner = None if seen is None else _box_of(low_in(seen))
    if inner is None:
        return None
    # only the low pixels' windows count: their box, widened by a window's half-width
    y0, x0 = seen[0].start + inner[0].start, seen[1].start + inner[1].start
    y1, x1 = seen[0].start + inner[0].stop, seen[1].start + inner[1].stop
    box = (slice(max(y0 - radius_px, 0), y1 + radius_px),
           slice(max(x0 - radius_px, 0), x1 + radius_px))
    crop = d[box]
    finite = np.isfinite(crop)
    # residuals to the belt keep the sums' precision (the belt reads 0)
    r = np.where(finite, crop - belt_px, 0.0).astype(np.float64)
    size = 2 * radius_px + 1

    def mean(a: np.ndarray) -> np.ndarray:
        return cv2.boxFilter(a, cv2.CV_64F, (size, size), normalize=True,
                             borderType=cv2.BORDER_CONSTANT)

    vv, uu = np.mgrid[0:crop.shape[0], 0:crop.shape[1]].astype(np.float64)
    # a window beyond the image's edge is not full either: outside counts as missing
    full = mean(finite.astype(np.float64)) > 1.0 - 1e-9
    fitted, residual2 = _quadratic_fit(r, uu, vv, radius_px, mean)
    changed = low_in(box) & full & (residual2 <= max_residual_px ** 2)
    return box, changed, fitted + belt_px


def _box_of(mask: np.ndarray) -> tuple[slice, slice] | None:
    """The rows and columns that hold ``mask``'s pixels; None where it has none."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if not rows.size:
        return None
    return slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1)


def _quadratic_fit(r: np.ndarray, uu: np.ndarray, vv: np.ndarray, radius_px: int,
                   mean: Any) -> tuple[np.ndarray, np.ndarray]:
    """Each full window's least-squares quadratic surface: its value at the window's centre
    and the mean squared residual, from box means (``mean``) of ``r`` times the pixel
    coordinates' powers. Over a square window the centred basis ``1, x, y, x² - c, y² - c,
    xy`` (``c`` the mean of ``x²``) is orthogonal, so each coefficient is one correlation."""
    m = mean(r)
    mu, mv = mean(uu * r), mean(vv * r)
    c = radius_px * (radius_px + 1) / 3.0  # the mean of x² over -radius..radius
    q = radius_px * (radius_px + 1) * (3 * radius_px ** 2 + 3 * radius_px - 1) / 15.0 - c * c
    slope_u, slope_v = (mu - uu * m) / c, (mv - vv * m) / c
    # the correlations with the centred squares and the cross term, about each centre
    r_uu = mean(uu * uu * r) - 2 * uu * mu + uu * uu * m - c * m
    r_vv = mean(vv * vv * r) - 2 * vv * mv + vv * vv * m - c * m
    r_uv = mean(uu * vv * r) - uu * mv - vv * mu + uu * vv * m
    a_uu, a_vv, a_uv = r_uu / q, r_vv / q, r_uv / (c * c)
    residual2 = (mean(r * r) - m * m - (slope_u ** 2 + slope_v ** 2) * c
                 - (a_uu ** 2 + a_vv ** 2) * q - a_uv ** 2 * c * c)
    return m - c * (a_uu + a_vv), residual2


def smooth_low_faces(disparity_px: np.ndarray, objects: np.ndarray, belt_px: float,
                     belt_distance_mm: float, *, validity: np.ndarray | None = None,
                     **options: Any) -> int:
    """Give the low object pixels whose window is a smooth surface its value, in place
    (:func:`low_face_surfaces`, whose keyword ``options`` it takes).

    Args:
        disparity_px, objects, belt_px, belt_distance_mm: as :func:`low_face_surfaces`.
        validity: ``(H, W)`` uint16 validity bits of the same pair, or None; the pixels
            changed get :data:`~motionstereo.stereo.result.SMOOTHED`, in place.

    Returns:
        The number of pixels changed.

    Raises:
        InputError: a validity map of another shape.
    """
    if validity is not None and np.shape(validity) != np.shape(disparity_px):
        raise InputError(f"validity {np.shape(validity)} does not match the disparities "
                         f"{np.shape(disparity_px)}")
    # only the low pixels' box: no whole-frame copy, mask or write
    found = _low_face_box(np.asarray(disparity_px), objects, belt_px, belt_distance_mm,
                          **options)
    if found is None:
        return 0
    box, changed, values = found
    disparity_px[box][changed] = values[changed]
    if validity is not None:
        validity[box][changed] |= SMOOTHED
    return int(np.count_nonzero(changed))
