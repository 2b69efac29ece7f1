"""Winner-takes-all disparity with a uniqueness test, and the right-image disparity."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motionstereo.errors import InputError
from motionstereo.stereo._checks import check_range, check_volume
from motionstereo.stereo._kernels import _wta_buffers as _wta_buffers
from motionstereo.stereo._kernels import _wta_kernel
from motionstereo.stereo.refine import _mode_code


@dataclass(frozen=True)
class WTAResult:
    """Winners of a cost volume for the left image.

    Attributes:
        disparity_px: ``(H, W)`` float32 disparity with sub-pixel offset, pixels.
        index: ``(H, W)`` int32 winning index (disparity ``min + index``).
        margin: ``(H, W)`` float32 ``(c2 - c1) / c2`` of the best ``c1`` and the best ``c2``
            at least 2 indices away (0..1, 1 when there is no competitor).
        unique: ``(H, W)`` bool, passed the uniqueness test.
        right_disparity_px: ``(H, W)`` float32 integer right-image disparity (NaN = none), when
            asked for.
    """

    disparity_px: np.ndarray
    index: np.ndarray
    margin: np.ndarray
    unique: np.ndarray
    right_disparity_px: np.ndarray | None = None


def winner_takes_all(
    volume: np.ndarray,
    min_disparity: int,
    *,
    uniqueness: float = 0.0,
    subpixel: str = "parabola",
    with_right: bool = False,
) -> WTAResult:
    """Left-image disparity by winner-takes-all over the volume.

    Args:
        volume: ``(H, W, D)`` cost volume, lower is better; index k is disparity ``min + k``.
        min_disparity: disparity of index 0, pixels.
        uniqueness: a winner is unique when every cost at least 2 indices away exceeds it by
            this ratio (0.1 = 10 %, as OpenCV's ``uniquenessRatio=10``); 0 accepts all.
        subpixel: ``"parabola"``, ``"equiangular"`` or ``"none"``.
        with_right: also derive the right-image disparity (see :func:`right_disparity`) in
            the same pass over the volume.

    Returns:
        :class:`WTAResult`.
    """
    volume = check_volume(volume)
    min_d, _ = check_range(min_disparity, volume.shape[2])
    if uniqueness < 0:
        raise InputError(f"uniqueness ratio must be >= 0, got {uniqueness}")
    disp, idx, margin, unique, right = _wta_kernel(
        volume, min_d, float(uniqueness), _mode_code(subpixel), bool(with_right)
    )
    return WTAResult(disp, idx, margin, unique, right if with_right else None)


def right_disparity(volume: np.ndarray, min_disparity: int) -> np.ndarray:
    """Right-image disparity from the left cost volume (no second matching pass).

    Right pixel ``(xr, y)`` takes ``argmin_k volume[y, xr + min + k, k]``.

    Args:
        volume: ``(H, W, D)`` left cost volume.
        min_disparity: disparity of index 0, pixels.

    Returns:
        ``(H, W)`` float32 integer disparities of the right image, NaN where no left pixel
        of the range is inside the image.
    """
    volume = check_volume(volume)
    min_d, _ = check_range(min_disparity, volume.shape[2])
    return _wta_kernel(volume, min_d, 0.0, 0, True)[4]
