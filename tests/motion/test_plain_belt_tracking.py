"""A plain belt's travel between the keypoints' checks (``keypoint_interval``, issue 18): the
dense correlation checked against the previous frame's travel instead of the objects'
keypoints, on exactly shifted synthetic frames whose belt shows too few keypoints."""

from __future__ import annotations

import warnings

import numpy as np

from motionstereo.motion.keypoints import KeypointTravelEstimator
from motionstereo.motion.measure import NOTE_PLAIN_TRACKED, BeltMotion
from motionstereo.motion.phase import PhaseTravelEstimator
from tests.helpers.motion_synth import periodic_texture, quantize, render_shift

SHAPE = (240, 320)
#: steady travel, a dropped frame (twice the travel), a stop of three frames, a restart
TRAVELS = [4.3] * 7 + [8.6] + [4.3] * 3 + [0.0] * 3 + [4.3] * 3
INTERVAL = 6  # the check's frames: 0, 1, 6, 7, 12, 13


def _plain_stream(travels: list[float], *, seed: int = 3) -> tuple[list, list]:
    """Frames of a faint belt (too plain for keypoints, enough for the correlation) moving by
    ``travels``, carrying one textured object (label 1) that moves with it."""
    positions = np.concatenate([[0.0], np.cumsum(travels)])
    belt = periodic_texture((SHAPE[0] + 64, SHAPE[1] + 64), seed=seed, blur_px=2.0,
                            contrast=3.0)
    thing = periodic_texture((SHAPE[0] + 64, SHAPE[1] + 64), seed=seed + 1, contrast=35.0)
    rng = np.random.default_rng(seed)
    frames, labels = [], []
    for p in positions:
        label = np.zeros(SHAPE, np.uint8)
        x0 = 20 + round(p)
        label[70:170, x0 : x0 + 80] = 1
        image = np.where(label > 0, render_shift(thing, p)[32:-32, 32:-32],
                         render_shift(belt, p)[32:-32, 32:-32] + 72.0)
        frames.append(quantize(image, noise=0.8, rng=rng))
        labels.append(label)
    return frames, labels


def _measured(motion: BeltMotion, frames: list, labels: list, *, ahead: bool = False) -> list:
    """Every frame's travel (the first None); ``ahead``: all frames observed first, as the
    pipeline's read-ahead thread does."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the plain belt's fallback warnings
        seen = ([motion.observe(f, foreground=m) for f, m in zip(frames, labels, strict=True)]
                if ahead else [None] * len(frames))
        return [motion.measure(f, foreground=m, observation=o)
                for f, m, o in zip(frames, labels, seen, strict=True)]


def _counting_detections(monkeypatch) -> list[int]:
    """A counter of SIFT detections (every estimator's, copies included)."""
    count = [0]
    original = KeypointTravelEstimator._detect

    def counted(self, gray, allowed):
        count[0] += 1
        return original(self, gray, allowed)

    monkeypatch.setattr(KeypointTravelEstimator, "_detect", counted)
    return count


def test_plain_belt_between_checks_is_tracked_and_a_jump_or_stop_measured_in_full(
        monkeypatch) -> None:
    frames, labels = _plain_stream(TRAVELS)
    # the belt is plain: SIFT finds (nearly) nothing on it, plenty on the object
    keypoints = KeypointTravelEstimator()
    assert len(keypoints.features(frames[0], foreground=labels[0])) < keypoints.min_inliers
    detections = _counting_detections(monkeypatch)
    every = _measured(BeltMotion(), frames, labels)
    every_detections, detections[0] = detections[0], 0
    tracking = BeltMotion(keypoint_interval=INTERVAL)
    tracked = _measured(tracking, frames, labels)
    assert every[0] is None and tracked[0] is None
    for name, estimates in (("every", every), ("tracked", tracked)):
        assert all(e.ok and e.source == "phase" for e in estimates[1:]), name
        err = np.array([e.travel_px for e in estimates[1:]]) - TRAVELS
        assert np.max(np.abs(err)) < 0.02, (name, err)
    # the same correlation, only checked against another travel: the same numbers
    assert [e.travel_px for e in tracked[1:]] == [e.travel_px for e in every[1:]]
    assert [e.sigma_px for e in tracked[1:]] == [e.sigma_px for e in every[1:]]
    by_prediction = [k for k, e in enumerate(tracked) if k and
                     e.reason.startswith(NOTE_PLAIN_TRACKED)]
    # frame 1: nothing to predict from; 7: the check (frames 6 and 7 detected); 8: the
    # dropped frame disagrees with the prediction, 9 with the doubled travel: measured in
    # full, both right; 12-14: the stop (measured in full and read as a stop, not a lock
    # onto the belt at the prediction), 15: never predicted from a zero travel
    assert by_prediction == [2, 3, 4, 5, 6, 10, 11, 16, 17], by_prediction
    assert all(e.reason.startswith("fallback; keypoints") for k, e in enumerate(tracked)
               if k and k not in by_prediction)
    assert all(abs(tracked[k].travel_px) < 0.02 for k in (12, 13, 14))
    assert dict(tracking.counts) == {"phase": len(TRAVELS)}
    # SIFT on every frame (the first frame's objects apart: it came before the belt was
    # seen plain); with the tracking on the frames of the pairs measured in full only (one
    # detection a frame for its belt and objects, as observe() makes it): 13 of 18 here
    assert every_detections == len(frames) + 1
    assert detections[0] <= 0.75 * every_detections, (detections[0], every_detections)


def test_plain_belt_tracking_with_frames_observed_ahead_equals_streamed() -> None:
    frames, labels = _plain_stream(TRAVELS[:10], seed=5)
    streamed = _measured(BeltMotion(keypoint_interval=4), frames, labels)
    ahead = _measured(BeltMotion(keypoint_interval=4), frames, labels, ahead=True)
    assert streamed[0] is None and ahead[0] is None
    assert [(e.source, e.travel_px, e.sigma_px, e.reason) for e in streamed[1:]] == [
        (e.source, e.travel_px, e.sigma_px, e.reason) for e in ahead[1:]]
    assert sum(e.reason.startswith(NOTE_PLAIN_TRACKED) for e in streamed[1:]) >= 4


def _locked_stream(travels: list[float], shaded: int, *, seed: int = 3) -> tuple[list, list]:
    """A plain belt carrying one textured object: its first ``shaded`` frames show only static
    shading (the belt's correlation locks onto it at zero shift), the later ones a faint
    texture that moves with the belt (the correlation measures it)."""
    positions = np.concatenate([[0.0], np.cumsum(travels)])
    static = render_shift(periodic_texture(SHAPE, seed=9, blur_px=3.0, contrast=4.0), 0.0)
    belt = periodic_texture((SHAPE[0] + 64, SHAPE[1] + 64), seed=seed, blur_px=2.0,
                            contrast=3.0)
    thing = periodic_texture((SHAPE[0] + 64, SHAPE[1] + 64), seed=seed + 1, contrast=35.0)
    rng = np.random.default_rng(seed)
    frames, labels = [], []
    for k, p in enumerate(positions):
        label = np.zeros(SHAPE, np.uint8)
        x0 = 40 + round(p)
        label[60:180, x0 : x0 + 150] = 1
        ground = static + 72.0 if k < shaded else render_shift(belt, p)[32:-32, 32:-32] + 72.0
        image = np.where(label > 0, render_shift(thing, p)[32:-32, 32:-32], ground)
        frames.append(quantize(image, noise=0.8, rng=rng))
        labels.append(label)
    return frames, labels


def test_a_plain_belt_locked_on_static_content_is_not_correlated_between_checks(
        monkeypatch) -> None:
    travels = [3.3] * 12
    frames, labels = _locked_stream(travels, shaded=7)
    calls = [0]
    original = PhaseTravelEstimator.estimate_frames

    def counted(self, *args, **kwargs):
        calls[0] += 1
        return original(self, *args, **kwargs)

    monkeypatch.setattr(PhaseTravelEstimator, "estimate_frames", counted)
    every = _measured(BeltMotion(), frames, labels)
    every_calls, calls[0] = calls[0], 0
    checked = _measured(BeltMotion(keypoint_interval=4), frames, labels)
    for name, estimates in (("every", every), ("checked", checked)):
        err = np.array([e.travel_px for e in estimates[1:]]) - travels
        assert np.max(np.abs(err)) < 0.05, (name, err)
    # every frame: the shaded frames' correlation locks at zero, the objects' travel is kept
    assert [e.source for e in every[1:7]] == ["objects"] * 6
    assert all("phase: dense travel" in e.reason for e in every[1:7])
    # between the checks the lock is remembered: the pairs whose later frame is off the
    # keypoints' schedule (frames 0, 1, 4, 5, 8, 9 detected ahead) are not correlated
    skipped = [k for k, e in enumerate(checked) if k and "not correlated" in e.reason]
    assert skipped == [2, 3, 6, 7], skipped
    assert all(checked[k].source == "objects" for k in skipped)
    # the same travels while the shading lasts (frames 0-6)
    assert [(e.source, e.travel_px) for e in checked[1:7]] == [
        (e.source, e.travel_px) for e in every[1:7]]
    # once it is gone (pair 8 on: pair 7 straddles it) the belt's texture is measured, and
    # with the lock forgotten from the check of pair 8 on (then tracked from the previous
    # travel): the same travels again
    assert [e.source for e in every[8:]] == ["phase"] * 5
    assert [(e.source, e.travel_px) for e in checked[8:]] == [
        (e.source, e.travel_px) for e in every[8:]]
    assert sum(e.reason.startswith(NOTE_PLAIN_TRACKED) for e in checked[8:]) >= 3
    assert calls[0] < every_calls, (calls[0], every_calls)
