"""Exact synthetic stereo pairs: one continuous texture sampled at known disparities."""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def texture(h: int, w: int, *, seed: int = 0, scale: float = 2.0) -> np.ndarray:
    """A smooth random texture as a coarse grid evaluated by a cubic spline (exact anywhere)."""
    rng = np.random.default_rng(seed)
    gh, gw = int(h / scale) + 8, int(w / scale) + 8
    grid = rng.uniform(0, 255, (gh, gw))
    return ndimage.spline_filter(grid, order=3)


def sample(coeffs: np.ndarray, xs: np.ndarray, ys: np.ndarray, scale: float = 2.0) -> np.ndarray:
    """Texture value at continuous pixel coordinates (x, y), as uint8."""
    v = ndimage.map_coordinates(
        coeffs, [ys / scale + 4, xs / scale + 4], order=3, prefilter=False, mode="nearest"
    )
    return np.clip(np.rint(v), 0, 255).astype(np.uint8)


def synthetic_pair(h: int, w: int, a: float, b: float = 0.0, *, seed: int = 0):
    """Left/right images with disparity ``d(x) = a + b * x`` (left coordinates), warped exactly.

    Right pixel ``xr`` sees left abscissa ``xl`` with ``xl - d(xl) = xr``, i.e.
    ``xl = (xr + a) / (1 - b)``; both images sample one continuous texture.
    """
    coeffs = texture(h, w + 64, seed=seed)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    left = sample(coeffs, xs + 32, ys)
    xl = (xs + a) / (1.0 - b)
    right = sample(coeffs, xl + 32, ys)
    gt = (a + b * xs).astype(np.float32)
    return left, right, gt
