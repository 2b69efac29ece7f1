"""Baseline from belt contact: rescale a pair's travel so that objects rest on the belt.

On a belt with no usable texture (a near-white belt after H.264), the belt travel can only be
measured on the objects riding on it, which stand above the belt and so move faster in the
image: a travel measured on points at height ``h`` is ``Z_b / (Z_b - h)`` times the belt's.
Used as the baseline it puts those points on the belt, so every height comes out low by
about their height (about 17 mm for the fish of the `sea` preset).

The scale is recoverable from the pair itself when the objects' lowest visible parts touch
the belt (fish lying on it: rims, fins and tail fans; anything with visible sides): the low
tail of the height distribution on the objects then belongs at zero height. With heights
``h'`` computed from a travel ``T``, a pixel truly on the belt has disparity ``T_true``
and reads ``h' = Z_b (1 - T / T_true)``; so if the floor reads ``h_f``,
``T_true = Z_b T / (Z_b - h_f)``.

The correction only ever lowers the travel (object points cannot move slower than the belt
they ride on); a floor that reads above the belt (an object whose contact with the belt is
hidden, e.g. a box seen from straight above) leaves the travel unchanged and says so.

Its uncertainty is that of the floor: which percentile of the heights truly touches the belt
depends on the shapes (fins and tails, sloping sides, steep round sides) and on the height
noise, so the floor is taken as uncertain by half the spread between the percentiles at half
and twice the one used, combined with :data:`CONTACT_ALLOWANCE_MM` (the parts touching the
belt have a thickness of their own: a tail fan 2 mm thick makes a flat floor that the spread
cannot see); through ``dT/dh_f = T / (Z_b - h_f)`` that gives the travel's sigma
(on the rendered `sea-fish-round` clip the corrected travel was 0.2 % or less from the truth,
the objects' own travel 1.7-2.2 % long).

**Faces seen obliquely.** Far from the nadir a camera sees the faces of tall objects that
look towards it (in the aligned top-down image every point of an object lies away from the
nadir, by ``h / (Z_b - h)`` of its foot's distance from it): a vertical face of height ``H``
whose foot lies ``D`` px from the nadir spans ``D H / (Z_b - H)`` px of the image, its
pixels spread evenly over the heights ``0..H``. Its low tail holds no concentration of
pixels at the belt, and the matcher rounds the corner where the face meets the belt (the
foot of the 150 mm box of `oblique-sd` read about 9 mm high): the 3rd percentile lies that
far up the face and the baseline comes out 1-1.5 % long. Where the objects' feet that face
the nadir (:func:`feet_facing_nadir`) would show such a face at least
:data:`FACE_MIN_PX` wide (:func:`face_extent_px`), the floor is extrapolated along the
face's even spread instead: ``p - (p_3p - p) / 2`` with ``p`` the percentile (exact for
heights spread evenly from the floor up, and unmoved by height noise narrower than the
stretch between the two percentiles: a ramp blurred by a symmetric noise keeps its
asymptote). Objects whose faces are narrower (fish 20-30 mm high: 5-13 px at their feet on
`sea`) keep the percentile: their low tail is the noise about rims and fins at the belt,
where the extrapolation would reach below the belt by a quarter of the noise's width.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motionstereo.errors import InputError

#: how far above the belt the parts taken as touching it may be (a tail fan, a rim), mm
CONTACT_ALLOWANCE_MM = 2.0
#: a face at the objects' feet at least this wide in the image, px, spreads its pixels
#: evenly over its heights beyond the matcher's rounding of its foot (a census window and
#: the smoothing of its paths: 10-20 px): the floor is extrapolated along it
#: (`oblique-sd`: 31-219 px, median 142; the fish of `sea` and `sea-fish-round`: 5-13 px)
FACE_MIN_PX = 20.0
#: an object's floor extrapolated along its faces (heights spread evenly from it) puts the
#: percentile half the one used halfway between it and that one; one further off than this,
#: mm, was no ramp: the heights step from a few px of the matcher's rounding at the outline
#: up to the face (mixed-grey-sd's 70 mm box sliding at 80 mm/s: 3rd percentile +13 mm, 9th
#: +142, "floor" -52): the foot is then the percentile itself
FOOT_RAMP_TOLERANCE_MM = 6.0
#: the objects' top, for the faces' extent: this percentile of their heights
FACE_TOP_PERCENTILE = 95.0


@dataclass(frozen=True)
class ContactCorrection:
    """Result of :func:`belt_contact_travel`.

    Attributes:
        travel_px: the corrected travel (the input travel when not ``applied``).
        input_travel_px: the travel the heights were computed with.
        floor_height_mm: height of the objects' floor read with the input travel (NaN when
            too few object pixels).
        n_pixels: object pixels used.
        applied: whether the travel was changed.
        reason: why not, when not applied.
        floor_sigma_mm: uncertainty of the floor: half the spread between the percentiles at
            half and twice ``percentile`` and :data:`CONTACT_ALLOWANCE_MM`, in quadrature
            (NaN when too few object pixels).
        travel_sigma_px: uncertainty of ``travel_px`` the floor's gives (NaN when not
            ``applied``: the input travel's own uncertainty stands).
        face_px: width in the image of a vertical face at the objects' feet that face the
            nadir (:func:`face_extent_px`; NaN without the nadir and the belt); at least
            :data:`FACE_MIN_PX`, the floor was extrapolated along the faces.
    """

    travel_px: float
    input_travel_px: float
    floor_height_mm: float
    n_pixels: int
    applied: bool
    reason: str = ""
    floor_sigma_mm: float = float("nan")
    travel_sigma_px: float = float("nan")
    face_px: float = float("nan")


def feet_facing_nadir(objects: np.ndarray, belt: np.ndarray,
                      nadir_px: tuple[float, float]) -> np.ndarray:
    """The objects' pixels where the camera sees them meet the belt: those whose neighbour one
    pixel towards the nadir is belt (on a top-down grid an object's points lie away from the
    nadir from their feet, so its outline there is its foot; on the other sides the outline
    is the silhouette of its higher parts, standing over the belt beyond).

    Args:
        objects: ``(H, W)`` bool, the objects' pixels.
        belt: ``(H, W)`` bool, the pixels labelled belt (not objects, not outside the belt).
        nadir_px: ``(u, v)`` of the pixel below the camera centre (may lie off the grid).

    Returns:
        ``(H, W)`` bool; pixels within half a pixel of the nadir are never feet.
    """
    obj = np.asarray(objects, dtype=bool)
    belt = np.asarray(belt, dtype=bool)
    if obj.ndim != 2 or belt.shape != obj.shape:
        raise InputError(f"objects {obj.shape} and belt {belt.shape} must be the same HxW")
    rows, cols = np.nonzero(obj)
    du, dv = float(nadir_px[0]) - cols, float(nadir_px[1]) - rows
    r = np.hypot(du, dv)
    ok = r > 0.5
    u = np.rint(cols[ok] + du[ok] / r[ok]).astype(np.int64)
    v = np.rint(rows[ok] + dv[ok] / r[ok]).astype(np.int64)
    inside = (u >= 0) & (u < obj.shape[1]) & (v >= 0) & (v < obj.shape[0])
    feet = np.zeros_like(obj)
    keep = np.flatnonzero(ok)[inside]
    feet[rows[keep], cols[keep]] = belt[v[inside], u[inside]]
    return feet


def face_extent_px(feet: np.ndarray, face_height_mm: float, nadir_px: tuple[float, float],
                   belt_distance_mm: float) -> float:
    """How wide, px, a vertical face of ``face_height_mm`` standing at the objects' feet
    would be in the image: ``D H / (Z_b - H)``, ``D`` the feet's median distance from the
    nadir, px (0 without feet or height).

    Args:
        feet: ``(H, W)`` bool, the feet (:func:`feet_facing_nadir`).
        face_height_mm: ``H``, the objects' height above their floor, mm.
        nadir_px: ``(u, v)`` of the pixel below the camera centre.
        belt_distance_mm: ``Z_b``, mm.
    """
    rows, cols = np.nonzero(np.asarray(feet, dtype=bool))
    height = min(float(face_height_mm), 0.5 * float(belt_distance_mm))
    if rows.size == 0 or not height > 0:
        return 0.0
    distance = float(np.median(np.hypot(cols - float(nadir_px[0]), rows - float(nadir_px[1]))))
    return distance * height / (float(belt_distance_mm) - height)


def _height_above_floor(values: np.ndarray, percentile: float,
                        belt_distance_mm: float) -> float:
    """The objects' top (:data:`FACE_TOP_PERCENTILE` of their heights) above their floor
    (``percentile``), mm, at the scale the floor's travel gives: heights computed with a
    travel ``r`` times the belt's read ``h' = Z_b - r (Z_b - h)``, and the floor ``h_f``
    says ``r = 1 - h_f / Z_b``."""
    z_b = float(belt_distance_mm)
    floor, top = (float(v) for v in np.percentile(values, [percentile, FACE_TOP_PERCENTILE]))
    ratio = 1.0 - floor / z_b
    return z_b - (z_b - top) / ratio if ratio > 0 else 0.0


def _floor_of(values: np.ndarray, percentile: float, face_px: float) -> tuple[float, float]:
    """The floor of the objects' heights and its uncertainty (see the module's notes):
    ``percentile`` of them, or, along faces at least :data:`FACE_MIN_PX` wide, extrapolated
    along the line through it and the percentile three times as high (at most the median):
    heights spread evenly from the floor put percentile ``q`` at ``floor + q / slope``."""
    floor = float(np.percentile(values, percentile))  # alone: a list of q rounds otherwise
    low, high = (float(v) for v in np.percentile(
        values, [percentile / 2, min(2 * percentile, 50.0)]))
    floor_sigma = float(np.hypot((high - low) / 2, CONTACT_ALLOWANCE_MM))
    upper = min(3 * percentile, 50.0)
    if face_px >= FACE_MIN_PX and upper > percentile:
        floor -= (float(np.percentile(values, upper)) - floor) * percentile / (upper - percentile)
    return floor, floor_sigma


def object_foot_mm(height_mm: np.ndarray, region: np.ndarray, belt: np.ndarray,
                   nadir_px: tuple[float, float], belt_distance_mm: float, *,
                   percentile: float = 3.0, min_pixels: int = 200) -> float | None:
    """Where one object's faces that look towards the camera meet the belt: the floor of its
    heights (:func:`belt_contact_travel`'s, extrapolated along the faces), mm, or None where
    no such face is seen :data:`FACE_MIN_PX` wide or more (an object seen from above, near
    the nadir: its lowest heights are then its top's rounded edge, not its foot).

    An object resting on the belt reads about 0 there (a label starts 2-3 mm up: +1.8 to
    +3.3 mm for the resting pyramids of lab-sd and mixed-grey-sd); one
    sliding with the travel at ``v`` is read as its own copy scaled by ``V / (V + v)`` about
    the camera centre, resting on nothing ``Z_b v / (V + v)`` above the belt (+23 mm at
    20 mm/s on a 620 mm/s belt under a camera 750 mm up), and one sliding back below it.

    Args:
        height_mm: ``(h, w)`` heights around the object, NaN invalid.
        region: ``(h, w)`` bool, its labelled pixels.
        belt: ``(h, w)`` bool, the pixels labelled belt that the camera sees.
        nadir_px: ``(u, v)`` of the pixel below the camera centre, in these arrays' pixels.
        belt_distance_mm: ``Z_b``, mm.
        percentile: the floor's percentile of the object's heights.
        min_pixels: fewer measured pixels: None.
    """
    h = np.asarray(height_mm)
    usable = np.asarray(region, dtype=bool) & np.isfinite(h)
    values = h[usable]
    if values.size < min_pixels:
        return None
    face_px = face_extent_px(feet_facing_nadir(usable, belt, nadir_px),
                             _height_above_floor(values, percentile, belt_distance_mm),
                             nadir_px, belt_distance_mm)
    if not face_px >= FACE_MIN_PX:
        return None
    floor = _floor_of(values, percentile, face_px)[0]
    at, half = (float(v) for v in np.percentile(values, [percentile, percentile / 2]))
    if abs(half - (floor + at) / 2) > FOOT_RAMP_TOLERANCE_MM:
        return at  # no even spread up from a floor: the face's foot is not seen as a ramp
    return floor


def belt_contact_travel(
    height_mm: np.ndarray,
    object_mask: np.ndarray,
    travel_px: float,
    belt_distance_mm: float,
    *,
    percentile: float = 3.0,
    min_pixels: int = 200,
    belt: np.ndarray | None = None,
    nadir_px: tuple[float, float] | None = None,
) -> ContactCorrection:
    """Travel that puts the objects' lowest visible parts on the belt.

    Args:
        height_mm: ``(H, W)`` heights above the belt computed with ``travel_px``, mm (NaN =
            no measurement).
        object_mask: ``(H, W)`` bool, True on object pixels to use (measured, not filled).
        travel_px: the travel the heights were computed with (> 0), aligned px.
        belt_distance_mm: ``Z_b``, distance of the camera centre from the belt plane, mm.
        percentile: the floor is this percentile of the object heights (the contact parts
            must cover at least this share of the objects' visible area).
        min_pixels: fewer usable object pixels leave the travel unchanged.
        belt: ``(H, W)`` bool, the pixels labelled belt, and ``nadir_px``, ``(u, v)`` of the
            pixel below the camera centre on a top-down grid: with both, where the objects'
            feet facing the nadir would show faces at least :data:`FACE_MIN_PX` wide, the
            floor is extrapolated along them (see the module's notes); without, the
            percentile stands.

    Returns:
        A :class:`ContactCorrection`; ``applied`` False (with a reason) when the travel is
        left as it was.
    """
    h = np.asarray(height_mm)
    m = np.asarray(object_mask, dtype=bool)
    if h.ndim != 2 or m.shape != h.shape:
        raise InputError(f"heights {h.shape} and object mask {m.shape} must be the same HxW")
    if not travel_px > 0:
        raise InputError(f"travel must be > 0 px, got {travel_px}")
    if not belt_distance_mm > 0:
        raise InputError(f"belt distance must be > 0 mm, got {belt_distance_mm}")
    if not 0 < percentile < 50:
        raise InputError(f"percentile must be in (0, 50), got {percentile}")
    if (belt is None) != (nadir_px is None):
        raise InputError("the belt and the nadir go together (the faces need both)")
    usable = m & np.isfinite(h)
    values = h[usable]
    n = int(values.size)
    if n < min_pixels:
        return ContactCorrection(float(travel_px), float(travel_px), float("nan"), n, False,
                                 f"{n} object pixels (< {min_pixels})")
    face_px = float("nan")
    if belt is not None and nadir_px is not None:
        face_px = face_extent_px(feet_facing_nadir(usable, belt, nadir_px),
                                 _height_above_floor(values, percentile, belt_distance_mm),
                                 nadir_px, belt_distance_mm)
    floor, floor_sigma = _floor_of(values, percentile, face_px)
    if floor >= 0:
        return ContactCorrection(float(travel_px), float(travel_px), floor, n, False,
                                 f"the objects' floor reads {floor:+.1f} mm, above the belt "
                                 "(contact hidden); travel kept", floor_sigma_mm=floor_sigma,
                                 face_px=face_px)
    corrected = belt_distance_mm * float(travel_px) / (belt_distance_mm - floor)
    sigma = corrected * floor_sigma / (belt_distance_mm - floor)
    return ContactCorrection(corrected, float(travel_px), floor, n, True,
                             floor_sigma_mm=floor_sigma, travel_sigma_px=sigma, face_px=face_px)
