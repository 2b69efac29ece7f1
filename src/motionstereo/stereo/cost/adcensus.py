"""AD-census cost (Mei et al. 2011): robust sum of colour absolute difference and census."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from motionstereo.errors import InputError
from motionstereo.stereo._checks import check_image, check_range
from motionstereo.stereo.cost._bits import popcount64
from motionstereo.stereo.cost.census import _check_window, census_transform


@dataclass(frozen=True)
class ADCensusFeatures:
    """Per-image AD-census features.

    Attributes:
        bits: ``(H, W)`` uint64 census strings.
        colour: ``(H, W, C)`` uint8 intensities (C = 1 or 3).
    """

    bits: np.ndarray
    colour: np.ndarray


@nb.njit(cache=True, nogil=True)
def _adcensus_volume(
    lb: np.ndarray,
    rb: np.ndarray,
    lc: np.ndarray,
    rc: np.ndarray,
    min_d: int,
    num_d: int,
    lam_ad: float,
    lam_census: float,
    invalid: float,
) -> np.ndarray:
    H, W = lb.shape
    C = lc.shape[2]
    out = np.empty((H, W, num_d), dtype=np.float32)
    # look-up tables: rho of the census distance (0..64) and of the summed |dI| (0..255*C)
    tab_c = np.empty(65, dtype=np.float32)
    for i in range(65):
        tab_c[i] = np.float32(1.0 - math.exp(-i / lam_census))
    tab_a = np.empty(255 * C + 1, dtype=np.float32)
    for i in range(255 * C + 1):
        tab_a[i] = np.float32(1.0 - math.exp(-(i / C) / lam_ad))
    for y in range(H):
        for x in range(W):
            a = lb[y, x]
            for k in range(num_d):
                xr = x - (min_d + k)
                if xr >= 0 and xr < W:
                    ad = 0
                    for c in range(C):
                        ad += abs(np.int32(lc[y, x, c]) - np.int32(rc[y, xr, c]))
                    out[y, x, k] = tab_c[popcount64(a ^ rb[y, xr])] + tab_a[ad]
                else:
                    out[y, x, k] = np.float32(invalid)
    return out


@dataclass(frozen=True)
class ADCensusCost:
    """AD-census: ``rho(census, lambda_census) + rho(AD, lambda_ad)``.

    ``rho(c, l) = 1 - exp(-c / l)``; AD is the mean absolute colour difference.

    Args:
        window: census window ``(width, height)``, default 9x7 as in Mei et al.
        lambda_ad: AD scale, intensity levels (Mei: 10).
        lambda_census: census scale, bits (Mei: 30).

    The volume is float32 in ``[0, 2)``; out-of-image entries hold 2.0.
    """

    window: tuple[int, int] = (9, 7)
    lambda_ad: float = 10.0
    lambda_census: float = 30.0
    name: str = "adcensus"

    def __post_init__(self) -> None:
        object.__setattr__(self, "window", _check_window(self.window))
        if not (self.lambda_ad > 0 and self.lambda_census > 0):
            raise InputError(
                f"AD-census lambdas must be > 0, got {self.lambda_ad}, {self.lambda_census}"
            )

    @property
    def invalid_cost(self) -> float:
        """Cost where the right pixel is outside the image (the supremum, 2)."""
        return 2.0

    def features(self, image: np.ndarray) -> ADCensusFeatures:
        """Census bits and colour of an ``(H, W)`` / ``(H, W, 3)`` uint8 image."""
        image = check_image(image)
        colour = np.ascontiguousarray(image)
        if colour.ndim == 2:
            colour = colour[:, :, None]
        return ADCensusFeatures(census_transform(image, window=self.window), colour)

    def volume(
        self,
        left_features: ADCensusFeatures,
        right_features: ADCensusFeatures,
        min_disparity: int,
        num_disparities: int,
    ) -> np.ndarray:
        """``(H, W, num_disparities)`` float32 AD-census costs."""
        min_d, num_d = check_range(min_disparity, num_disparities)
        for name, f in (("left", left_features), ("right", right_features)):
            if not isinstance(f, ADCensusFeatures):
                raise InputError(f"{name} features must come from ADCensusCost.features")
        if left_features.colour.shape != right_features.colour.shape:
            raise InputError(
                "left and right features differ in size: "
                f"{left_features.colour.shape} vs {right_features.colour.shape}"
            )
        return _adcensus_volume(
            left_features.bits,
            right_features.bits,
            left_features.colour,
            right_features.colour,
            min_d,
            num_d,
            float(self.lambda_ad),
            float(self.lambda_census),
            float(self.invalid_cost),
        )
