"""Dense stereo matching of rectified pairs: swappable stages composed by ``DenseMatcher``.

Stages (each a plain function on arrays): matching cost (:mod:`.cost`: census, AD-census,
MC-CNN), cross-based aggregation (:mod:`.aggregate`), semi-global matching (:mod:`.sgm`),
winner-takes-all (:mod:`.disparity`), left-right check (:mod:`.validate`) and refinement
(:mod:`.refine`). :func:`match` is the one-call public API.
"""

from __future__ import annotations

from collections.abc import Hashable

import numpy as np

from motionstereo.stereo.matcher import (
    PRESETS,
    DenseMatcher,
    MatcherConfig,
    available_presets,
    get_preset,
    preset_available,
    register_preset,
)
from motionstereo.stereo.result import DisparityResult

__all__ = [
    "PRESETS",
    "DenseMatcher",
    "DisparityResult",
    "MatcherConfig",
    "available_presets",
    "get_preset",
    "match",
    "preset_available",
    "register_preset",
]

_MATCHERS: dict[Hashable, DenseMatcher] = {}


def match(
    left: np.ndarray,
    right: np.ndarray,
    *,
    min_disparity: int,
    num_disparities: int,
    preset: str | MatcherConfig = "default",
) -> DisparityResult:
    """Dense disparity of the left image of a rectified pair.

    Args:
        left, right: ``(H, W)`` or ``(H, W, 3)`` uint8 images (BGR) of the same size.
        min_disparity: smallest disparity searched, pixels (may be negative).
        num_disparities: number of integer disparities searched, ``>= 1``.
        preset: a registered preset name (``"default"``, ``"accurate"``, ``"motion"``, ...)
            or a :class:`MatcherConfig`.

    Returns:
        :class:`DisparityResult`: ``disparity_px`` (float32, NaN invalid), ``confidence``
        (0..1) and ``validity`` (bit-field, see :mod:`motionstereo.stereo.result`).
    """
    key: Hashable = preset if isinstance(preset, str) else id(preset)
    matcher = _MATCHERS.get(key)
    if matcher is None or (not isinstance(preset, str) and matcher.config is not preset):
        matcher = DenseMatcher(preset)
        if isinstance(preset, str):
            _MATCHERS[key] = matcher
    return matcher.match(left, right, min_disparity=min_disparity, num_disparities=num_disparities)
