"""True heights of synthetic fish-like bodies on the belt, for the belt-contact tests."""

from __future__ import annotations

import numpy as np


def fish_body_heights(shape: tuple[int, int] = (200, 400), *, steep: bool = False) -> np.ndarray:
    """True heights (mm) of two fish-like bodies: with thin tails on the belt and sloping
    sides, or round bodies cut by the belt whose sides rise steeply from it."""
    h, w = shape
    vv, uu = np.mgrid[0:h, 0:w].astype(float)
    heights = np.zeros(shape)
    for cx, cy, length, thick in [(120, 70, 160, 45.0), (280, 140, 120, 30.0)]:
        x = (uu - cx) / (length / 2)
        y = (vv - cy) / (0.12 * length)
        r2 = x**2 + y**2
        body = r2 < 1
        if steep:
            # an ellipse cut near its equator: the sides stand almost vertical at the rim
            heights[body] = np.maximum(heights[body], thick * np.sqrt(1 - r2[body]))
        else:
            heights[body] = np.maximum(heights[body], thick * (1 - r2[body]) ** 0.45)
            tail = (x < -1) & (x > -1.45) & (np.abs(y) < 0.3 + 1.2 * (-1 - x))
            heights[tail] = np.maximum(heights[tail], 2.0)
    return heights
