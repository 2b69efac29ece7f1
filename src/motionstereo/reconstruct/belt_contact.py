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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motionstereo.errors import InputError

#: how far above the belt the parts taken as touching it may be (a tail fan, a rim), mm
CONTACT_ALLOWANCE_MM = 2.0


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
    """

    travel_px: float
    input_travel_px: float
    floor_height_mm: float
    n_pixels: int
    applied: bool
    reason: str = ""
    floor_sigma_mm: float = float("nan")
    travel_sigma_px: float = float("nan")


def belt_contact_travel(
    height_mm: np.ndarray,
    object_mask: np.ndarray,
    travel_px: float,
    belt_distance_mm: float,
    *,
    percentile: float = 3.0,
    min_pixels: int = 200,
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
    values = h[m & np.isfinite(h)]
    n = int(values.size)
    if n < min_pixels:
        return ContactCorrection(float(travel_px), float(travel_px), float("nan"), n, False,
                                 f"{n} object pixels (< {min_pixels})")
    floor = float(np.percentile(values, percentile))  # alone: a list of q rounds otherwise
    low, high = (float(v) for v in np.percentile(
        values, [percentile / 2, min(2 * percentile, 50.0)]))
    floor_sigma = float(np.hypot((high - low) / 2, CONTACT_ALLOWANCE_MM))
    if floor >= 0:
        return ContactCorrection(float(travel_px), float(travel_px), floor, n, False,
                                 f"the objects' floor reads {floor:+.1f} mm, above the belt "
                                 "(contact hidden); travel kept", floor_sigma_mm=floor_sigma)
    corrected = belt_distance_mm * float(travel_px) / (belt_distance_mm - floor)
    sigma = corrected * floor_sigma / (belt_distance_mm - floor)
    return ContactCorrection(corrected, float(travel_px), floor, n, True,
                             floor_sigma_mm=floor_sigma, travel_sigma_px=sigma)
