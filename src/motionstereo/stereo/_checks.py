"""Input checks shared by the stereo stages; every failure raises :class:`InputError`."""

from __future__ import annotations

import numpy as np

from motionstereo.errors import InputError


def check_image(image: object, name: str = "image") -> np.ndarray:
    """Check an ``(H, W)`` or ``(H, W, 3)`` uint8 image and return it as an ndarray."""
    if not isinstance(image, np.ndarray):
        raise InputError(f"{name} must be a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise InputError(f"{name} must be uint8, got {image.dtype}")
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] not in (1, 3)):
        raise InputError(f"{name} must be HxW or HxWx3, got shape {image.shape}")
    if image.shape[0] < 1 or image.shape[1] < 1:
        raise InputError(f"{name} is empty (shape {image.shape})")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    return image


def check_pair(left: object, right: object) -> tuple[np.ndarray, np.ndarray]:
    """Check a rectified pair: two images of the same size and channel count."""
    left_a = check_image(left, "left image")
    right_a = check_image(right, "right image")
    if left_a.shape != right_a.shape:
        raise InputError(f"left and right images differ in size: {left_a.shape} vs {right_a.shape}")
    return left_a, right_a


def check_range(min_disparity: object, num_disparities: object) -> tuple[int, int]:
    """Check a disparity range ``[min, min + num)``: integers, ``num >= 1``."""
    for name, value in (("min_disparity", min_disparity), ("num_disparities", num_disparities)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise InputError(f"{name} must be an integer, got {value!r}")
    if int(num_disparities) < 1:
        raise InputError(f"empty disparity range: num_disparities={num_disparities} (must be >= 1)")
    if int(num_disparities) > 4096:
        raise InputError(f"num_disparities={num_disparities} is implausibly large (max 4096)")
    return int(min_disparity), int(num_disparities)


def check_volume(volume: object, name: str = "cost volume") -> np.ndarray:
    """Check an ``(H, W, D)`` cost volume of a real dtype with ``D >= 1``."""
    if not isinstance(volume, np.ndarray):
        raise InputError(f"{name} must be a numpy array, got {type(volume).__name__}")
    if volume.ndim != 3:
        raise InputError(f"{name} must be (H, W, D), got shape {volume.shape}")
    if min(volume.shape) < 1:
        raise InputError(f"{name} is empty (shape {volume.shape}): empty disparity range?")
    if volume.dtype not in (np.uint8, np.uint16, np.int16, np.int32, np.float32):
        raise InputError(f"{name} must be uint8/uint16/int16/int32/float32, got {volume.dtype}")
    return volume


def check_map(
    arr: object, shape: tuple[int, int], name: str, dtype: type | None = None
) -> np.ndarray:
    """Check a 2-D map of the given ``(H, W)`` shape (and dtype when given)."""
    if not isinstance(arr, np.ndarray):
        raise InputError(f"{name} must be a numpy array, got {type(arr).__name__}")
    if arr.shape != tuple(shape):
        raise InputError(f"{name} has shape {arr.shape}, expected {tuple(shape)}")
    if dtype is not None and arr.dtype != dtype:
        raise InputError(f"{name} must be {np.dtype(dtype)}, got {arr.dtype}")
    return arr


def to_gray(image: np.ndarray) -> np.ndarray:
    """``(H, W)`` uint8 luminance of an ``(H, W)`` or ``(H, W, 3)`` BGR uint8 image."""
    if image.ndim == 2:
        return np.ascontiguousarray(image)
    import cv2

    return cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_BGR2GRAY)
