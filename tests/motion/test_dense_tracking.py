"""Dense belt tracking from a predicted travel (motion.dense_track) and BeltMotion's use of it
(``keypoint_interval``), on exactly shifted synthetic textures."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy import ndimage

from motionstereo.motion.dense_track import DenseTravelTracker, bspline_coefficients
from motionstereo.motion.keypoints import KeypointTravelEstimator
from motionstereo.motion.measure import BeltMotion
from tests.helpers.motion_synth import (
    blobs_mask,
    pair_with_objects,
    periodic_texture,
    quantize,
    render_shift,
)

SHAPE = (240, 320)
SHIFTS = (2.0, 3.37, 5.81, 8.5, 11.13, 17.96)


@pytest.mark.parametrize("shape", [(37, 53), (25, 40), (64, 30)])  # rows 8 at a time
def test_bspline_coefficients_equal_scipy_and_interpolate_the_pixels(
        shape: tuple[int, int]) -> None:
    image = np.random.default_rng(3).uniform(0, 255, shape).astype(np.float32)
    coef = bspline_coefficients(image)
    expected = ndimage.spline_filter(image.astype(np.float64), order=3, mode="mirror")
    np.testing.assert_allclose(coef, expected, atol=1e-3)
    # at the pixel centres the spline is the image: (c[x-1] + 4 c[x] + c[x+1]) / 6 per axis
    k = np.array([1.0, 4.0, 1.0]) / 6.0
    back = ndimage.correlate(ndimage.correlate(coef.astype(np.float64), k[None, :]), k[:, None])
    np.testing.assert_allclose(back[1:-1, 1:-1], image[1:-1, 1:-1], atol=1e-3)
    with pytest.raises(ValueError):  # InputError is a ValueError
        bspline_coefficients(np.zeros((3, 40), np.float32))


@pytest.mark.parametrize("offset_px", [-2.4, 0.0, 1.4, 2.4])  # search_px 4
def test_tracker_subpixel_with_objects_from_a_rough_prediction(offset_px: float) -> None:
    tracker = DenseTravelTracker()
    errors = []
    for seed, du in enumerate(SHIFTS):
        f0, f1, m0, m1 = pair_with_objects(SHAPE, du, coverage=0.4, seed=seed + 20)
        r = tracker.estimate_frames(f0, f1, predicted_px=du + offset_px, foreground_prev=m0,
                                    foreground_curr=m1)
        assert r.ok, r.reason
        assert r.source == "phase" and abs(r.dv_px) < 0.02 and 0 < r.sigma_px < 0.01
        errors.append(r.travel_px - du)
    rms = float(np.sqrt(np.mean(np.square(errors))))
    assert rms < 0.005, rms


def test_tracker_fails_as_a_value_when_the_prediction_or_the_belt_is_wrong() -> None:
    tracker = DenseTravelTracker()
    f0, f1, m0, m1 = pair_with_objects(SHAPE, 12.3, coverage=0.3, seed=4)
    far = tracker.estimate_frames(f0, f1, predicted_px=12.3 + 7.0, foreground_prev=m0,
                                  foreground_curr=m1)
    assert not far.ok and np.isnan(far.travel_px) and "edge" in far.reason
    rng = np.random.default_rng(5)
    plain = [quantize(np.full(SHAPE, 200.0), noise=1.0, rng=rng) for _ in range(2)]
    r = tracker.estimate_frames(*plain, predicted_px=5.0)
    assert not r.ok and "correlation peak" in r.reason
    everything = np.ones(SHAPE, bool)
    covered = tracker.estimate_frames(f0, f1, predicted_px=12.3, foreground_prev=everything,
                                      foreground_curr=everything)
    assert not covered.ok and "too few belt pixels" in covered.reason
    nan = tracker.estimate_frames(f0, f1, predicted_px=float("nan"))
    assert not nan.ok and "no predicted travel" in nan.reason


def _stream(travels: list[float], *, seed: int = 7) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Frames of a textured belt moving by ``travels`` (one per frame after the first), with a
    blob mask that rides along (label maps: 0 belt, 1 object)."""
    positions = np.concatenate([[0.0], np.cumsum(travels)])
    h, w = SHAPE
    # periodic, so any window of it translates exactly
    spec = periodic_texture((h + 64, w + int(positions[-1]) + 64), seed=seed)
    mask = blobs_mask(SHAPE, 0.15, seed=seed)
    frames, labels = [], []
    rng = np.random.default_rng(seed)
    for p in positions:
        image = render_shift(spec, p)[32 : 32 + h, 32 : 32 + w]
        shifted = ndimage.shift(mask.astype(float), (0, p), order=0) > 0.5
        image = np.where(shifted, 60.0, image)
        frames.append(quantize(image, noise=1.0, rng=rng))
        labels.append(shifted.astype(np.uint8))
    return frames, labels


@pytest.mark.slow
def test_belt_motion_tracks_densely_and_checks_with_keypoints() -> None:
    # steady travel, a dropped frame (twice the travel: the tracking fails, keypoints take over)
    travels = [6.3] * 9 + [12.6] + [6.3] * 9
    frames, labels = _stream(travels)
    tracked = BeltMotion(keypoint_interval=6)
    every = BeltMotion()
    results = {"tracked": [], "every": []}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no fallback and no disagreement on this belt
        for f, m in zip(frames, labels, strict=True):
            results["tracked"].append(tracked.measure(f, foreground=m))
            results["every"].append(every.measure(f, foreground=m))
    for name, estimates in results.items():
        assert estimates[0] is None
        assert all(e.ok for e in estimates[1:]), name
        err = np.array([e.travel_px for e in estimates[1:]]) - travels
        assert np.sqrt(np.mean(err**2)) < 0.02, (name, err)
    sources = [e.source for e in results["tracked"][1:]]
    assert sources[0] == "keypoints"  # the first pair: nothing to predict from
    # the dropped frame's pair and the next (predicted from twice the travel): keypoints
    assert sources[9] == sources[10] == "keypoints"
    assert all("dense tracking" in results["tracked"][k].reason for k in (10, 11))
    assert {e.source for e in results["every"][1:]} == {"keypoints"}
    assert dict(tracked.counts) == {"keypoints": 3, "phase": len(travels) - 3}


@pytest.mark.slow
def test_belt_motion_tracking_with_frames_observed_ahead_equals_streamed() -> None:
    """observe() ahead (as the pipeline's read-ahead thread does) gives the same travels."""
    travels = [5.2] * 5 + [10.4] + [5.2] * 6
    frames, labels = _stream(travels, seed=11)
    streamed = BeltMotion(keypoint_interval=4)
    ahead = BeltMotion(keypoint_interval=4)
    observations = [ahead.observe(f, foreground=m) for f, m in zip(frames, labels, strict=True)]
    # only the check's frames (0, 1, 4, 5, 8, 9 ...) were detected ahead
    assert [o.features is not None for o in observations[:6]] == [True, True, False, False,
                                                                    True, True]
    for f, m, o in zip(frames, labels, observations, strict=True):
        a = streamed.measure(f, foreground=m)
        b = ahead.measure(f, foreground=m, observation=o)
        if a is None:
            assert b is None
            continue
        assert (a.source, a.travel_px, a.sigma_px, a.reason) == (
            b.source, b.travel_px, b.sigma_px, b.reason)


def test_keypoint_interval_is_checked_and_keypoints_copy_detects_the_same() -> None:
    for bad in (1, -2, 2.5, True):
        with pytest.raises(ValueError, match="keypoint_interval"):
            BeltMotion(keypoint_interval=bad)
    est = KeypointTravelEstimator(n_features=500, detect_scale=0.7)
    f0, _, m0, _ = pair_with_objects(SHAPE, 3.0, coverage=0.3, seed=1)
    a, b = est.features(f0, foreground=m0), est.copy().features(f0, foreground=m0)
    np.testing.assert_array_equal(a.points_px, b.points_px)
    np.testing.assert_array_equal(a.descriptors, b.descriptors)
