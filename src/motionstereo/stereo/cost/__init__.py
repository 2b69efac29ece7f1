"""Matching costs behind one small protocol, and the registry the matcher looks them up in.

A cost is split in two so that a video pipeline can compute each frame's features once (every
frame is the right image of one pair and the left image of the next):

* ``features(image)`` -> per-image features (census bit strings, CNN feature maps, ...);
* ``volume(left_features, right_features, min_disparity, num_disparities)`` -> cost volume.

Cost-volume convention: shape ``(H, W, D)``, ``cost[y, x, k]`` compares left pixel ``(x, y)``
with right pixel ``(x - (min_disparity + k), y)``; lower is better; entries whose right pixel
falls outside the image hold the cost's ``invalid_cost``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

from motionstereo.errors import InputError


@runtime_checkable
class MatchingCost(Protocol):
    """What the matcher needs from a matching cost.

    A cost that can fill a caller's buffer also has an ``out_dtype`` attribute (its volume's
    dtype) and takes ``out=`` in :meth:`volume`: the matcher then keeps one volume buffer from
    pair to pair instead of faulting in fresh pages for every pair.
    """

    name: str
    #: value stored where the right pixel is outside the image
    invalid_cost: float

    def features(self, image: np.ndarray) -> Any:
        """Per-image features from an ``(H, W)`` or ``(H, W, 3)`` uint8 image."""
        ...

    def volume(
        self, left_features: Any, right_features: Any, min_disparity: int, num_disparities: int
    ) -> np.ndarray:
        """``(H, W, num_disparities)`` cost volume (float32 or an integer dtype)."""
        ...


CostFactory = Callable[..., MatchingCost]
_REGISTRY: dict[str, CostFactory | str] = {}


def register_cost(name: str, factory: CostFactory | str) -> None:
    """Register a cost factory under ``name``.

    Args:
        name: registry key, e.g. ``"census"``.
        factory: a callable taking keyword parameters and returning a :class:`MatchingCost`,
            or a lazy ``"module:attribute"`` string imported on first use (so optional heavy
            dependencies such as PyTorch load only when the cost is asked for).
    """
    _REGISTRY[name] = factory


def available_costs() -> list[str]:
    """Names of the registered costs."""
    return sorted(_REGISTRY)


def make_cost(name: str, **params: Any) -> MatchingCost:
    """Instantiate the cost registered as ``name`` with ``params``."""
    try:
        factory = _REGISTRY[name]
    except KeyError:
        raise InputError(
            f"unknown matching cost {name!r}; available: {', '.join(available_costs())}"
        ) from None
    if isinstance(factory, str):
        module_name, _, attr = factory.partition(":")
        factory = getattr(importlib.import_module(module_name), attr)
        _REGISTRY[name] = factory
    return factory(**params)


register_cost("census", "motionstereo.stereo.cost.census:CensusCost")
register_cost("adcensus", "motionstereo.stereo.cost.adcensus:ADCensusCost")
register_cost("mccnn", "motionstereo.stereo.cost.mccnn:MCCNNCost")
