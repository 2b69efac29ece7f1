"""An interlaced frame's second field moved back to its first field's instant: by the belt's
travel (the first weave) and by each point's own travel (the second, from a pair's
disparities)."""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.belt.align import FrameAligner
from motionstereo.belt.fields import FieldWeaver, travel_ratios
from motionstereo.belt.geometry import geometry_from_plane
from motionstereo.camera.model import CameraModel
from motionstereo.errors import InputError

FOCAL_PX, Z_B_MM = 400.0, 600.0
WIDTH, HEIGHT = 240, 120


def _weaver() -> tuple[FieldWeaver, tuple[int, int]]:
    """A camera square to the belt (the aligned image is the raw one, moved), and the
    aligned image's ``(h, w)``."""
    camera = CameraModel(np.array([[FOCAL_PX, 0, WIDTH / 2], [0, FOCAL_PX, HEIGHT / 2],
                                   [0, 0, 1]]), np.zeros(5), (WIDTH, HEIGHT))
    geometry = geometry_from_plane(camera, np.array([0.0, 0.0, 1.0]), Z_B_MM,
                                   np.array([1.0, 0.0, 0.0]), px_per_mm=FOCAL_PX / Z_B_MM)
    width, height = geometry.aligned_size
    return FieldWeaver(FrameAligner(geometry), first_parity=0), (height, width)


def _texture(u: np.ndarray) -> np.ndarray:
    return (100 + 40 * np.sin(u / 3.1) + 30 * np.sin(u / 7.3 + 1) + 20 * np.sin(u / 1.7 + 2))


def _interlaced(moved_px: float) -> tuple[np.ndarray, np.ndarray]:
    """A frame of a texture along the rows (exact in either field) whose second (odd) field
    shows it ``moved_px`` further on, and the frame at the first field's instant."""
    u = np.arange(WIDTH, dtype=np.float64)
    still = np.tile(_texture(u), (HEIGHT, 1)).astype(np.float32)
    frame = still.copy()
    frame[1::2] = _texture(u - moved_px)
    return frame, still


def _error(image: np.ndarray, truth: np.ndarray) -> float:
    inner = (slice(4, -4), slice(20, -20))  # away from the borders the remap replicates
    return float(np.abs(image - truth)[inner].max())


def test_each_point_is_moved_back_by_its_own_travel() -> None:
    weaver, aligned_shape = _weaver()
    belt_px, ratio = 6.0, 1.25  # a point 120 mm above a belt 600 mm away moves 1.25 times
    frame, still = _interlaced(belt_px * ratio)
    tall = np.full(aligned_shape, ratio, np.float32)
    assert _error(weaver.weave(frame, belt_px), still) > 20.0  # the belt's travel: 1.5 px off
    assert _error(weaver.weave_at(frame, belt_px, tall, (0, 0)), still) < 1.0
    # on the belt (ratio 1) the second weave is the first
    flat = np.ones_like(tall)
    belt_frame, _ = _interlaced(belt_px)
    np.testing.assert_array_equal(weaver.weave_at(belt_frame, belt_px, flat, (0, 0)),
                                  weaver.weave(belt_frame, belt_px))
    with pytest.raises(InputError, match="ratio"):
        weaver.weave_at(frame, belt_px, tall[None], (0, 0))


def test_the_ratios_are_carried_to_the_earlier_frame() -> None:
    travel = 40.0
    disparity = np.full((3, 200), travel)
    disparity[:, 100:120] = 50.0  # a block standing 120 mm above a belt 600 mm away
    disparity[1, 10:14] = np.nan  # no match there
    later, earlier = travel_ratios(disparity, travel)
    np.testing.assert_allclose(later[:, 100:120], 1.25)
    np.testing.assert_allclose(later[:, :100], 1.0)  # the gap: the farther of its sides
    # the block is seen 50 px back in the earlier frame, in front of the belt there
    np.testing.assert_allclose(earlier[:, 50:70], 1.25)
    # the belt the block hid in the later frame (70..79) takes the farther side: the belt
    np.testing.assert_allclose(earlier[:, 70:80], 1.0)
    np.testing.assert_allclose(earlier[:, 80:160], 1.0)
    with pytest.raises(InputError, match="travel"):
        travel_ratios(disparity, 0.0)
