"""The belt-motion loop (motion.loop) on a hand-made belt with a known travel per frame."""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.motion.loop import StagedFrame, measure_clip, measure_frames, observe_frame
from motionstereo.motion.measure import BeltMotion
from motionstereo.motion.odometry import BeltOdometry
from motionstereo.motion.tracker import BeltTracker
from tests.helpers.motion_synth import periodic_texture, quantize, render_shift

#: true belt travel before each frame, px (frame 0 has none)
TRAVEL_PX = [0.0, 6.3, 6.55, 6.1, 6.8, 6.4]
FPS = 30.0
SHAPE = (180, 320)
PAD = 48


def _clip() -> list[tuple[float, np.ndarray]]:
    """``(t_s, frame)`` of a belt texture moving ``TRAVEL_PX``, as a BGR clip."""
    belt = periodic_texture((SHAPE[0] + 2 * PAD, SHAPE[1] + 2 * PAD), seed=4)
    rng = np.random.default_rng(5)
    frames = []
    for k, position in enumerate(np.cumsum(TRAVEL_PX)):
        grey = quantize(render_shift(belt, position)[PAD:-PAD, PAD:-PAD], noise=0.5, rng=rng)
        frames.append((k / FPS, np.repeat(grey[:, :, None], 3, axis=2)))
    return frames


def _static_band(calls: list) -> object:
    """A label function that marks the 16 leftmost columns static (255) and records the
    travel it is given."""

    def labels(index: int, aligned: np.ndarray, travel_px: float | None) -> np.ndarray:
        calls.append((index, travel_px))
        out = np.zeros(aligned.shape[:2], np.uint8)
        out[:, :16] = 255
        return out

    return labels


def test_measure_clip_measures_tracks_and_accumulates_the_belt() -> None:
    calls: list = []
    records = list(measure_clip(
        _clip(), BeltMotion(cross_check=False), align=lambda frame: frame,
        labels=_static_band(calls), tracker=BeltTracker(px_per_mm=2.0),
        odometry=BeltOdometry(), first_index=10))
    assert [r.index for r in records] == list(range(10, 10 + len(TRAVEL_PX)))
    assert records[0].estimate is None and not records[0].measured
    assert all(r.measured for r in records[1:])
    measured = np.array([r.estimate.travel_px for r in records[1:]])
    np.testing.assert_allclose(measured, TRAVEL_PX[1:], atol=0.05)
    # the odometer is the sum of the measured travels; the speed that of the last interval
    positions = np.array([r.odometry.position_px for r in records])
    np.testing.assert_allclose(positions, np.cumsum(TRAVEL_PX), atol=0.1)
    np.testing.assert_allclose(records[-1].odometry.speed_px_s, TRAVEL_PX[-1] * FPS, rtol=0.01)
    assert not records[0].odometry.speed_known and records[1].odometry.speed_known
    assert records[-1].state is not None and records[-1].state.speed_px_s > 0
    # each label map was made with the travel measured at the frame before (none at first)
    assert calls[0] == (10, None)
    for (index, travel), before in zip(calls[1:], records[:-1], strict=True):
        assert index == before.index + 1
        assert travel == (before.estimate.travel_px if before.measured else None)
    # the grey frame measured on, the label map given to the estimators
    assert records[1].gray.shape == SHAPE and records[1].labels[0, 0] == 255
    assert {"align", "segment", "motion"} <= set(records[1].seconds)


def test_frames_observed_ahead_measure_the_same() -> None:
    """The monocular pipeline observes frames ahead (another thread): same travels."""
    clip = _clip()
    labels = _static_band([])
    inline = [r.estimate for r in measure_clip(clip, BeltMotion(cross_check=False),
                                               align=lambda frame: frame, labels=labels)]
    motion = BeltMotion(cross_check=False)
    ahead = [observe_frame(StagedFrame(i, t, f), motion, labels=labels)
             for i, (t, f) in enumerate(clip)]
    staged = [r.estimate for r in measure_frames(ahead, motion)]
    assert staged[0] is None and inline[0] is None
    for a, b in zip(staged[1:], inline[1:], strict=True):
        assert a.source == b.source and a.travel_px == b.travel_px


def test_an_odometer_needs_a_tracker() -> None:
    with pytest.raises(ValueError, match="tracker"):
        next(measure_clip(_clip(), BeltMotion(), align=lambda f: f, odometry=BeltOdometry()))
