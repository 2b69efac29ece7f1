"""Belt odometry: baselines are sums of measured travel; interval speed allows for drops."""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.motion.estimate import TravelEstimate
from motionstereo.motion.odometry import BeltOdometry
from motionstereo.motion.tracker import BeltTracker


def _decelerating_travels(n: int = 30, dt: float = 0.04) -> np.ndarray:
    """Per-frame travel (px) of a belt braking from 200 px/s to a stop at 600 px/s^2."""
    t = np.arange(n + 1) * dt
    v0, a = 200.0, -600.0
    t_stop = -v0 / a
    pos = np.where(t < t_stop, v0 * t + 0.5 * a * t**2, v0 * t_stop + 0.5 * a * t_stop**2)
    return np.diff(pos)


def test_odometry_is_the_sum_of_measurements_where_the_filter_lags() -> None:
    """Braking with noisy measurements: the causal Kalman position lags, the odometer not."""
    travels = _decelerating_travels()
    rng = np.random.default_rng(1)
    noise = rng.normal(0, 0.05, travels.size)
    odo, tracker = BeltOdometry(), BeltTracker()
    odo.step(0.04, 0.0, 0.0)
    tracker.step(0.0, None)
    odo_err, kal_err = [], []
    for k, (d, e) in enumerate(zip(travels, noise, strict=True)):
        est = TravelEstimate(d + e, 0.0, 0.4, 50, "objects", True)  # sigma inflated for bias
        state = odo.step(0.04, est.travel_px, est.sigma_px)
        kal = tracker.step(0.04 * (k + 1), est)
        true_position = travels[: k + 1].sum()
        odo_err.append(state.position_px - true_position)
        kal_err.append(kal.position_px - true_position)
    assert state.position_px == pytest.approx(travels.sum() + noise.sum(), abs=1e-9)
    assert np.max(np.abs(odo_err)) < 0.3
    assert np.max(np.abs(kal_err)) > 3 * np.max(np.abs(odo_err))
    assert state.position_sigma_px == pytest.approx(0.4 * np.sqrt(travels.size))


def test_interval_speed_allows_for_dropped_frames() -> None:
    """Steady 8 px per frame; one travel of 16 px spans two intervals (a dropped frame)."""
    odo = BeltOdometry()
    first = odo.step(0.04, 0.0, 0.0)
    assert not first.speed_known and first.speed_px_s == 0.0
    states = [odo.step(0.04, d, 0.02) for d in [8.0, 8.1, 7.9, 16.1, 8.0, 24.2, 8.0]]
    assert [s.intervals for s in states] == [1, 1, 1, 2, 1, 3, 1]
    assert all(s.speed_px_s == pytest.approx(200.0, rel=0.02) for s in states)
    assert states[-1].position_px == pytest.approx(80.3)


def test_no_gap_inferred_while_the_belt_changes_speed() -> None:
    """A restart doubles the travel from frame to frame without any frame being dropped."""
    odo = BeltOdometry()
    odo.step(0.04, 0.0, 0.0)
    states = [odo.step(0.04, d, 0.02) for d in [0.2, 1.5, 3.0, 6.0, 9.0, 10.0, 10.0]]
    assert all(s.intervals == 1 for s in states)
    assert states[3].speed_px_s == pytest.approx(150.0)
