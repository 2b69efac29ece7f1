"""AD-census cost (Mei et al. 2011): robust sum of colour absolute difference and census."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motionstereo.errors import InputError
from motionstereo.stereo._checks import check_image, check_range
from motionstereo.stereo.cost._kernels import _adcensus_volume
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
