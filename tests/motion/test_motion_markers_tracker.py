"""ArUco marker travel and the Kalman belt tracker."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from motionstereo.motion.estimate import TravelEstimate
from motionstereo.motion.markers import (
    MarkerBeltLocator,
    MarkerDetector,
    refine_travel_on_markers,
    travel_from_markers,
)
from motionstereo.motion.tracker import BeltTracker, track
from tests.helpers.motion_synth import render_shift


def _marker_belt() -> np.ndarray:
    """Spectrum of a plain belt with ArUco markers along both edges (periodic, 1024 wide)."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_100)
    belt = np.full((300, 1024), 210.0)
    for k in range(8):
        x0 = 20 + 125 * k
        belt[16:64, x0 : x0 + 48] = cv2.aruco.generateImageMarker(d, k, 48) * 0.7 + 40
        belt[236:284, x0 + 60 : x0 + 108] = cv2.aruco.generateImageMarker(d, k + 20, 48) * 0.7 + 40
    return np.fft.fft2(cv2.GaussianBlur(belt, (0, 0), 0.8) - 128)


def test_markers_give_travel_and_absolute_position() -> None:
    spec = _marker_belt()
    det = MarkerDetector("DICT_4X4_100")
    loc = MarkerBeltLocator()
    rng = np.random.default_rng(0)
    pos_true, prev, prev_img = 0.0, None, None
    corner_err, refined_err, pos_err = [], [], []
    for i in range(8):
        du = 0.0 if i == 0 else 4.3 + 0.71 * i
        pos_true += du
        img = render_shift(spec, pos_true) + rng.normal(0, 1.0, spec.shape)
        img = np.clip(np.rint(img), 0, 255).astype(np.uint8)[:, 100:740]
        obs = det.detect(img)
        assert len(obs) >= 6
        p, s, _ = loc.update(obs)
        pos_err.append(p - pos_true)
        assert s < 0.1
        if prev is not None:
            coarse = travel_from_markers(prev, obs)
            assert coarse.ok and coarse.source == "markers"
            fine = refine_travel_on_markers(prev_img, img, prev, obs, coarse)
            corner_err.append(coarse.travel_px - du)
            refined_err.append(fine.travel_px - du)
        prev, prev_img = obs, img
    rms = lambda e: float(np.sqrt(np.mean(np.square(e))))  # noqa: E731
    assert rms(corner_err) < 0.1
    assert rms(refined_err) < 0.01
    assert np.max(np.abs(pos_err)) < 0.1  # no accumulation: every frame located absolutely


def test_markers_absent_is_a_failed_estimate() -> None:
    det = MarkerDetector("DICT_4X4_100")
    blank = np.full((200, 300), 200, np.uint8)
    r = travel_from_markers(det.detect(blank), det.detect(blank))
    assert not r.ok and "marker" in r.reason
    with pytest.raises(ValueError, match="dictionary"):
        MarkerDetector("DICT_NOPE")


def _stop_and_go(n: int = 120, T: float = 1 / 30):
    t = np.arange(n) * T
    v = np.where(t < 1.5, 600.0, np.where(t < 2.5, 0.0, 400.0))  # px/s: sudden stop, restart
    pos = np.concatenate([[0.0], np.cumsum(v[1:] * T)])
    return t, v, pos


def test_tracker_follows_a_sudden_stop_and_restart() -> None:
    t, v, pos = _stop_and_go()
    rng = np.random.default_rng(1)
    gaps = {20, 21, 80}
    estimates = [None] + [
        None if i in gaps else TravelEstimate(pos[i] - pos[i - 1] + rng.normal(0, 0.02), 0.0,
                                              0.02, 100, "keypoints", True)
        for i in range(1, len(t))
    ]
    tr = BeltTracker(px_per_mm=2.0)
    states = [tr.step(float(ti), e) for ti, e in zip(t, estimates, strict=True)]
    stop = int(np.argmax(v == 0))
    restart = int(np.argmax((v > 0) & (t > 2.0)))
    # within two frames of the stop the speed is ~0, and it is never taken as reversing
    assert abs(states[stop + 1].speed_px_s) < 5.0
    assert min(s.speed_px_s for s in states) > -20.0
    assert abs(states[restart + 1].speed_px_s - 400.0) < 10.0
    # predictions through gaps: flagged, uncertainty grows, estimate still close
    for i in gaps:
        assert not states[i].measured and states[i].source == "predicted"
        assert abs(states[i].travel_px - (pos[i] - pos[i - 1])) < 0.5
    assert states[20].travel_sigma_px > 3 * states[19].travel_sigma_px
    assert states[21].position_sigma_px > states[20].position_sigma_px > \
        states[19].position_sigma_px
    assert states[22].measured and states[22].position_sigma_px < states[21].position_sigma_px
    err = np.array([s.position_px for s in states]) - pos
    assert np.max(np.abs(err)) < 0.5
    assert states[50].speed_mm_s == pytest.approx(states[50].speed_px_s / 2.0)
    smooth = tr.smoothed()
    assert abs(smooth[0].speed_px_s - 600.0) < 5.0  # the smoother fixes the first frame


def test_tracker_rejects_time_going_backwards_and_track_helper() -> None:
    tr = BeltTracker()
    tr.step(0.0)
    with pytest.raises(ValueError, match="increase"):
        tr.step(0.0)
    t = np.arange(10) / 25.0
    est = [None] + [TravelEstimate(4.0, 0.0, 0.01, 50, "phase", True)] * 9
    states = track(t, est)
    assert math.isclose(states[-1].position_px, 36.0, abs_tol=0.05)
    assert abs(states[-1].speed_px_s - 100.0) < 2.0


def test_a_live_tracker_keeps_no_history_and_the_same_states() -> None:
    """keep_history=False (the pipeline's live tracker over a long clip): the same states
    frame by frame, a speed change and a dropped measurement included, and nothing kept."""
    rng = np.random.default_rng(3)
    speeds = [300.0] * 40 + [150.0] * 40  # px/s, a sudden slow-down half way
    estimates = [None] + [
        None if i % 17 == 0 else TravelEstimate(v / 30 + rng.normal(0, 0.02), 0.0, 0.02, 50,
                                                "phase", True)
        for i, v in enumerate(speeds[1:], start=1)]
    kept, live = BeltTracker(px_per_mm=2.0), BeltTracker(px_per_mm=2.0, keep_history=False)
    for i, est in enumerate(estimates):
        assert live.step(i / 30, est) == kept.step(i / 30, est)
    assert len(kept.history) == len(estimates) and len(kept.smoothed()) == len(estimates)
    assert live.history == [] and live._steps == []
    assert live.x is not None and abs(live.x[1] - 150.0) < 5.0  # it still tracks the belt
    with pytest.raises(RuntimeError, match="keep_history=False"):
        live.smoothed()
