"""Census transform cost (Zabih & Woodfill) with Hamming distance, numba kernels."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numba as nb
import numpy as np

from motionstereo.errors import InputError
from motionstereo.stereo._checks import check_image, check_range, to_gray
from motionstereo.stereo.cost._kernels import _hamming_volume as _hamming_volume


@nb.njit(cache=True, nogil=True)
def _census_kernel(padded: np.ndarray, H: int, W: int, wx: int, wy: int) -> np.ndarray:
    rx = wx // 2
    ry = wy // 2
    out = np.zeros((H, W), dtype=np.uint64)
    # comparisons are gathered 8 at a time in a byte (32 lanes per AVX2 instruction) and
    # appended to the 64-bit strings once per byte: 2.6x faster than shifting uint64s per bit
    group = np.zeros(W, dtype=np.uint8)
    n_bits = wx * wy - 1
    for y in range(H):
        row = out[y]
        centre = padded[y + ry, rx : rx + W]
        in_group = 0
        done = 0
        for dy in range(wy):
            for dx in range(wx):
                if dy == ry and dx == rx:
                    continue
                nb_row = padded[y + dy, dx : dx + W]
                for x in range(W):  # vectorises over x
                    group[x] = (group[x] << np.uint8(1)) | np.uint8(nb_row[x] < centre[x])
                in_group += 1
                done += 1
                if in_group == 8 or done == n_bits:
                    width = np.uint64(in_group)
                    for x in range(W):
                        row[x] = (row[x] << width) | np.uint64(group[x])
                        group[x] = 0
                    in_group = 0
    return out


def census_transform(image: np.ndarray, *, window: tuple[int, int] = (9, 7)) -> np.ndarray:
    """Census bit strings of an image.

    Args:
        image: ``(H, W)`` or ``(H, W, 3)`` uint8 (BGR); colour is reduced to luminance.
        window: ``(width, height)`` of the window in pixels, odd, at most 65 pixels in all.

    Returns:
        ``(H, W)`` uint64: bit ``i`` is 1 where the i-th neighbour is darker than the centre;
        the image border is replicated.
    """
    image = check_image(image)
    wx, wy = _check_window(window)
    gray = to_gray(image)
    padded = cv2.copyMakeBorder(gray, wy // 2, wy // 2, wx // 2, wx // 2, cv2.BORDER_REPLICATE)
    return _census_kernel(padded, gray.shape[0], gray.shape[1], wx, wy)


def hamming_volume(
    left_bits: np.ndarray,
    right_bits: np.ndarray,
    min_disparity: int,
    num_disparities: int,
    *,
    invalid_cost: int = 64,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """Hamming-distance cost volume of two census images.

    Args:
        left_bits, right_bits: ``(H, W)`` uint64 census strings of the same size.
        min_disparity, num_disparities: range ``[min, min + num)``, pixels.
        invalid_cost: stored where the right pixel falls outside the image.
        out: optional C-contiguous ``(H, W, num_disparities)`` uint8 buffer to write into
            (a large fresh array costs a page fault per 4 KiB at every call).

    Returns:
        ``(H, W, num_disparities)`` uint8, number of differing bits (``out`` when given).
    """
    min_d, num_d = check_range(min_disparity, num_disparities)
    for name, arr in (("left census", left_bits), ("right census", right_bits)):
        if not isinstance(arr, np.ndarray) or arr.dtype != np.uint64 or arr.ndim != 2:
            raise InputError(f"{name} must be a 2-D uint64 array")
    if left_bits.shape != right_bits.shape:
        raise InputError(
            f"left and right census differ in size: {left_bits.shape} vs {right_bits.shape}"
        )
    shape = (*left_bits.shape, num_d)
    if out is None:
        out = np.empty(shape, dtype=np.uint8)
    elif out.shape != shape or out.dtype != np.uint8 or not out.flags.c_contiguous:
        raise InputError(f"out must be a C-contiguous uint8 array of shape {shape}, got "
                         f"{out.dtype} {out.shape}")
    return _hamming_volume(left_bits, right_bits, min_d, num_d, int(invalid_cost), out)


def _check_window(window: tuple[int, int]) -> tuple[int, int]:
    try:
        wx, wy = (int(v) for v in window)
    except (TypeError, ValueError):
        raise InputError(f"census window must be (width, height), got {window!r}") from None
    if wx < 1 or wy < 1 or wx % 2 == 0 or wy % 2 == 0:
        raise InputError(f"census window sides must be odd and positive, got {window!r}")
    if wx * wy - 1 > 64:
        raise InputError(f"census window {wx}x{wy} has more than 64 comparisons")
    return wx, wy


@dataclass(frozen=True)
class CensusCost:
    """Census transform + Hamming distance.

    Args:
        window: ``(width, height)`` of the census window, default 9x7 (62 comparisons).

    The volume is uint8 in ``[0, width*height - 1]``; out-of-image entries hold
    :attr:`invalid_cost` (the number of bits, i.e. the worst cost).
    """

    window: tuple[int, int] = (9, 7)
    name: str = "census"
    #: the volume's dtype; :meth:`volume` writes into a caller's buffer of it (``out=``)
    out_dtype = np.dtype(np.uint8)

    def __post_init__(self) -> None:
        object.__setattr__(self, "window", _check_window(self.window))

    @property
    def invalid_cost(self) -> float:
        """Cost where the right pixel is outside the image: the number of bits."""
        return float(self.window[0] * self.window[1] - 1)

    def features(self, image: np.ndarray) -> np.ndarray:
        """``(H, W)`` uint64 census bits of an ``(H, W)`` / ``(H, W, 3)`` uint8 image."""
        return census_transform(image, window=self.window)

    def volume(
        self,
        left_features: np.ndarray,
        right_features: np.ndarray,
        min_disparity: int,
        num_disparities: int,
        *,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """``(H, W, num_disparities)`` uint8 Hamming distances (into ``out`` when given)."""
        return hamming_volume(
            left_features,
            right_features,
            min_disparity,
            num_disparities,
            invalid_cost=int(self.invalid_cost),
            out=out,
        )
