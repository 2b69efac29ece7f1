"""The matcher's output: disparity, confidence and a per-pixel validity bit-field."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from motionstereo.errors import InputError

#: the pixel carries a disparity (measured or filled); NaN pixels never have this bit
VALID = np.uint16(1 << 0)
#: the left-right check failed and no right pixel matches back: occluded in the right image
OCCLUDED = np.uint16(1 << 1)
#: the left-right check failed although some disparity is consistent: a wrong match
MISMATCH = np.uint16(1 << 2)
#: the disparity was interpolated from neighbours, not measured (see OCCLUDED / MISMATCH)
FILLED = np.uint16(1 << 3)
#: the best disparity sits on the edge of the searched range (the true one may lie outside)
OUT_OF_RANGE = np.uint16(1 << 4)
#: no right pixel inside the image for some disparities of the range (image border)
BORDER = np.uint16(1 << 5)
#: the winner was not unique enough (uniqueness-ratio test failed)
AMBIGUOUS = np.uint16(1 << 6)
#: beyond the belt and no part of an object there: the static surroundings, not measured
OFF_BELT = np.uint16(1 << 7)
#: beyond the belt, moved and above it, joined to an object, but its point does not lie over
#: the belt: a part hanging past the belt's edge (or a mismatch beside a tall top), left
#: unmeasured; the object it joins is cut there (not whole)
CUT_OFF_BELT = np.uint16(1 << 8)
#: textured content over the belt that stayed put while the belt moved (a burnt-in overlay,
#: a fixed structure, dirt on the lens): not measured, or, across a thin band of it over an
#: object, interpolated (with FILLED); an object it hides in part is not seen whole
STATIC = np.uint16(1 << 9)
#: a broad region that reads below the belt, which nothing resting on the belt can: something
#: that moved against the belt between the two frames (an object sliding back as a vessel
#: rolls) or a belt that sags; not measured, and an object touching it is not seen whole
BELOW_BELT = np.uint16(1 << 10)
#: measured, then given the value of a quadratic surface fitted over its window: a low object
#: face (at most 20 mm up on a textured belt) whose window the fit matches to a fraction of a
#: pixel, read as the smooth surface it is (:mod:`motionstereo.stereo.low_faces`)
SMOOTHED = np.uint16(1 << 11)

BIT_NAMES: dict[str, int] = {
    "VALID": int(VALID),
    "OCCLUDED": int(OCCLUDED),
    "MISMATCH": int(MISMATCH),
    "FILLED": int(FILLED),
    "OUT_OF_RANGE": int(OUT_OF_RANGE),
    "BORDER": int(BORDER),
    "AMBIGUOUS": int(AMBIGUOUS),
    "OFF_BELT": int(OFF_BELT),
    "CUT_OFF_BELT": int(CUT_OFF_BELT),
    "STATIC": int(STATIC),
    "BELOW_BELT": int(BELOW_BELT),
    "SMOOTHED": int(SMOOTHED),
}


def without_counterpart(validity: np.ndarray) -> np.ndarray:
    """``(H, W)`` bool: pixels left without a disparity because their match would lie outside
    the other image (:data:`BORDER` set, :data:`VALID` clear). An object with such pixels is
    cut by the other view's edge."""
    v = np.asarray(validity)
    return ((v & BORDER) != 0) & ((v & VALID) == 0)


def unmeasured_parts(validity: np.ndarray) -> np.ndarray:
    """``(H, W)`` bool: pixels an object may reach that were left unmeasured: no counterpart
    in the other image (:func:`without_counterpart`), a part past the belt's edge
    (:data:`CUT_OFF_BELT`), static content hiding what lies under it (:data:`STATIC`,
    also where interpolated across) or a region that reads below the belt
    (:data:`BELOW_BELT`). An object touching one is not seen whole."""
    v = np.asarray(validity)
    return without_counterpart(v) | ((v & (CUT_OFF_BELT | STATIC | BELOW_BELT)) != 0)


@dataclass(frozen=True)
class DisparityResult:
    """Dense disparity of the left image of a rectified pair.

    Attributes:
        disparity_px: ``(H, W)`` float32, pixels; left pixel ``(x, y)`` matches right pixel
            ``(x - d, y)``. NaN where no disparity is given.
        confidence: ``(H, W)`` float32 in ``[0, 1]``; 0 where the disparity is NaN, lower for
            filled pixels than for measured ones.
        validity: ``(H, W)`` uint16 bit-field of :data:`VALID`, :data:`OCCLUDED`,
            :data:`MISMATCH`, :data:`FILLED`, :data:`OUT_OF_RANGE`, :data:`BORDER`,
            :data:`AMBIGUOUS`.
        min_disparity: first disparity searched, pixels.
        num_disparities: number of integer disparities searched.
        timings_s: seconds spent per stage (informative).
    """

    disparity_px: np.ndarray
    confidence: np.ndarray
    validity: np.ndarray
    min_disparity: int = 0
    num_disparities: int = 0
    timings_s: dict[str, float] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        d, c, v = self.disparity_px, self.confidence, self.validity
        for name, arr, dtype in (
            ("disparity_px", d, np.float32),
            ("confidence", c, np.float32),
            ("validity", v, np.uint16),
        ):
            if not isinstance(arr, np.ndarray) or arr.dtype != dtype or arr.ndim != 2:
                raise InputError(f"DisparityResult.{name} must be a 2-D {np.dtype(dtype)} array")
        if not (d.shape == c.shape == v.shape):
            raise InputError(
                f"DisparityResult arrays differ in shape: {d.shape}, {c.shape}, {v.shape}"
            )

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)`` of the maps."""
        return self.disparity_px.shape  # type: ignore[return-value]

    @property
    def valid_mask(self) -> np.ndarray:
        """``(H, W)`` bool, True where a disparity is given."""
        return np.isfinite(self.disparity_px)

    def fraction(self, bit: int) -> float:
        """Share of pixels (0..1) that have ``bit`` set in :attr:`validity`."""
        return float(np.count_nonzero(self.validity & np.uint16(bit))) / max(self.validity.size, 1)

    def summary(self) -> dict[str, Any]:
        """Density and bit shares, for logs."""
        out: dict[str, Any] = {"density": float(np.mean(self.valid_mask))}
        for name, bit in BIT_NAMES.items():
            out[name.lower()] = self.fraction(bit)
        return out
