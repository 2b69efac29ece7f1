"""Keypoint and dense belt-travel estimators on exactly shifted synthetic textures."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from motionstereo.motion.keypoints import KeypointTravelEstimator, travel_from_displacements
from motionstereo.motion.measure import BeltMotion, FallbackSettings
from motionstereo.motion.phase import PhaseTravelEstimator
from tests.helpers.motion_synth import pair_with_objects, periodic_texture, quantize, render_shift

SHAPE = (240, 320)
SHIFTS = (2.0, 3.37, 5.81, 8.5, 11.13, 17.96)


@pytest.mark.parametrize("index", ["kdtree", "kmeans"])
def test_keypoints_subpixel_with_objects(index: str) -> None:
    est = KeypointTravelEstimator(index=index)
    errors = []
    for seed, du in enumerate(SHIFTS):
        f0, f1, m0, m1 = pair_with_objects(SHAPE, du, coverage=0.4, seed=seed)
        r = est.estimate_frames(f0, f1, foreground_prev=m0, foreground_curr=m1)
        assert r.ok, r.reason
        assert r.source == "keypoints" and r.n_inliers >= 50
        assert abs(r.dv_px) < 0.05
        errors.append(r.travel_px - du)
    rms = float(np.sqrt(np.mean(np.square(errors))))
    assert rms < 0.02, f"{index}: RMS {rms:.4f} px"


@pytest.mark.slow
def test_keypoints_detected_at_half_size_keep_full_resolution_accuracy() -> None:
    """Odd frame sizes too: positions map back through the resize's exact ratio."""
    est = KeypointTravelEstimator(detect_scale=0.5)
    errors = []
    for seed, du in enumerate(SHIFTS):
        f0, f1, m0, m1 = pair_with_objects((481, 641), du, coverage=0.3, seed=seed)
        r = est.estimate_frames(f0, f1, foreground_prev=m0, foreground_curr=m1)
        assert r.ok, r.reason
        errors.append(r.travel_px - du)
    assert float(np.sqrt(np.mean(np.square(errors)))) < 0.03
    assert abs(float(np.mean(errors))) < 0.015  # no scale bias
    with pytest.raises(ValueError):
        KeypointTravelEstimator(detect_scale=1.5)


@pytest.mark.slow
def test_keypoints_do_not_depend_on_opencv_rng_state() -> None:
    """The same frames give the same travel whatever drew from OpenCV's RNG before."""
    import cv2

    est = KeypointTravelEstimator(index="kmeans")
    pairs = [pair_with_objects((481, 641), du, coverage=0.3, seed=s) for s, du in
             enumerate(SHIFTS)]
    runs = []
    for seed in (1, 12345):
        cv2.setRNGSeed(seed)
        cv2.randu(np.zeros((64, 64), np.float32), 0.0, 1.0)
        runs.append([est.estimate_frames(f0, f1, foreground_prev=m0, foreground_curr=m1)
                     for f0, f1, m0, m1 in pairs])
    for a, b in zip(*runs, strict=True):
        assert (a.travel_px, a.sigma_px, a.n_inliers) == (b.travel_px, b.sigma_px, b.n_inliers)


def test_keypoints_without_mask_would_see_objects() -> None:
    # objects covering most of the view and moving 1.3x the belt: the mask is what keeps the
    # estimate on the belt
    f0, f1, m0, m1 = pair_with_objects(SHAPE, 6.0, coverage=0.4, object_gain=1.3, seed=3)
    est = KeypointTravelEstimator()
    masked = est.estimate_frames(f0, f1, foreground_prev=m0, foreground_curr=m1)
    assert abs(masked.travel_px - 6.0) < 0.02
    only_objects = est.estimate_frames(f0, f1, foreground_prev=~m0, foreground_curr=~m1)
    assert abs(only_objects.travel_px - 7.8) < 0.1  # the object motion, clearly not the belt


def test_keypoints_fail_as_a_value_on_a_blank_belt() -> None:
    flat = np.full(SHAPE, 200, np.uint8)
    r = KeypointTravelEstimator().estimate_frames(flat, flat)
    assert not r.ok and np.isnan(r.travel_px) and "keypoints" in r.reason


def test_histogram_mode_ignores_outliers() -> None:
    rng = np.random.default_rng(0)
    good = np.column_stack([rng.normal(7.3, 0.2, 300), rng.normal(0, 0.2, 300)])
    bad = np.column_stack([rng.uniform(-40, 40, 200), rng.uniform(-20, 20, 200)])
    r = travel_from_displacements(np.vstack([good, bad]))
    assert r.ok and abs(r.travel_px - 7.3) < 0.03
    assert 0.003 < r.sigma_px < 0.03
    assert not travel_from_displacements(bad[:5]).ok


def test_dense_estimator_subpixel_and_independent() -> None:
    est = PhaseTravelEstimator()
    errors = []
    for seed, du in enumerate(SHIFTS):
        f0, f1, m0, m1 = pair_with_objects(SHAPE, du, coverage=0.4, seed=seed + 10)
        r = est.estimate_frames(f0, f1, foreground_prev=m0, foreground_curr=m1)
        assert r.ok, r.reason
        errors.append(r.travel_px - du)
    rms = float(np.sqrt(np.mean(np.square(errors))))
    assert rms < 0.01, rms


def test_dense_estimator_refuses_a_featureless_belt() -> None:
    rng = np.random.default_rng(5)
    a = quantize(np.full(SHAPE, 200.0), noise=1.0, rng=rng)
    b = quantize(np.full(SHAPE, 200.0), noise=1.0, rng=rng)
    r = PhaseTravelEstimator().estimate_frames(a, b)
    assert not r.ok and r.reason


def test_belt_motion_falls_back_to_dense_with_a_warning() -> None:
    # a faint, smooth belt: too few SIFT keypoints, but the dense estimator still locks on
    spec = periodic_texture((SHAPE[0] + 64, SHAPE[1] + 64), seed=4, blur_px=4.0, contrast=6.0)
    frames = [quantize(render_shift(spec, s)[32:-32, 32:-32], noise=0.3) for s in (0.0, 4.4)]
    motion = BeltMotion(keypoints=KeypointTravelEstimator(min_inliers=400))
    assert motion.measure(frames[0]) is None
    with pytest.warns(UserWarning, match="falling back"):
        r = motion.measure(frames[1])
    assert r is not None and r.ok and r.source == "phase" and "fallback" in r.reason
    assert abs(r.travel_px - 4.4) < 0.05


@pytest.mark.parametrize("shift_yx", [(0.0, 0.0), (0.3, 7.61), (-1.25, -9.5), (2.49, 12.0),
                                      (0.5, -0.5)])
def test_separable_spline_shift_equals_scipy(shift_yx: tuple[float, float]) -> None:
    from scipy import ndimage

    from motionstereo.motion.phase import shift_cubic, shift_nearest, spline_coefficients

    rng = np.random.default_rng(3)
    image = ndimage.gaussian_filter(rng.normal(size=(90, 130)), 1.5) * 50 + 100
    expected = ndimage.shift(image, shift_yx, order=3, mode="nearest")
    np.testing.assert_allclose(shift_cubic(spline_coefficients(image), shift_yx), expected,
                               rtol=0, atol=1e-7)
    mask = rng.random(image.shape) > 0.3
    expected_mask = ndimage.shift(mask.astype(np.float32), shift_yx, order=0, mode="constant",
                                  cval=0) > 0.5
    np.testing.assert_array_equal(shift_nearest(mask, shift_yx), expected_mask)


def test_dense_estimator_stops_early_only_when_it_cannot_agree() -> None:
    est = PhaseTravelEstimator()
    f0, f1, m0, m1 = pair_with_objects(SHAPE, 5.81, coverage=0.3, seed=21)
    free = est.estimate_frames(f0, f1, foreground_prev=m0, foreground_curr=m1)
    assert free.ok and abs(free.travel_px - 5.81) < 0.02
    # an expectation it meets: the same estimate, to the bit
    near = est.estimate_frames(f0, f1, foreground_prev=m0, foreground_curr=m1,
                               expected_px=(5.9, 0.2))
    assert near.ok and near.travel_px == free.travel_px and near.sigma_px == free.sigma_px
    # one it cannot meet even after the largest refinement step: failed, with the reason
    far = est.estimate_frames(f0, f1, foreground_prev=m0, foreground_curr=m1,
                              expected_px=(0.0, 0.1))
    assert not far.ok and "disagrees with the expected +0.00 px" in far.reason


def _streamed_and_pair_by_pair(frames: list, labels: list) -> tuple[list, list]:
    """The travels of one BeltMotion fed the whole stream, and of a fresh one per pair (which
    detects every frame's keypoints on its own)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        streamed = BeltMotion()
        results = [streamed.measure(f, foreground=m) for f, m in zip(frames, labels, strict=True)]
        singles = []
        for k in range(1, len(frames)):
            fresh = BeltMotion()
            fresh.measure(frames[k - 1], foreground=labels[k - 1])
            singles.append(fresh.measure(frames[k], foreground=labels[k]))
    return results, singles


def _plain_belt_with_an_object(*, static_shading: bool) -> tuple[list, list]:
    """Frames of a plain belt (flat grey, or static fixed-pattern shading) carrying one
    textured object; the object moves 3.3, 3.6, 3.3 px, and its label map with it."""
    spec = periodic_texture((SHAPE[0] + 64, SHAPE[1] + 64), seed=8, contrast=35.0)
    static = render_shift(periodic_texture(SHAPE, seed=9, blur_px=3.0, contrast=4.0), 0.0)
    rng = np.random.default_rng(2)
    frames, labels = [], []
    for s in (0.0, 3.3, 6.9, 10.2):
        texture = render_shift(spec, s)[32:-32, 32:-32]
        label = np.zeros(SHAPE, np.uint16)
        x0 = 40 + round(s)
        label[60:180, x0 : x0 + 150] = 1
        belt = static + 72.0 if static_shading else 200.0
        frames.append(quantize(np.where(label > 0, texture, belt), noise=0.8, rng=rng))
        labels.append(label)
    return frames, labels


def test_dense_estimator_does_not_lock_onto_object_edges_on_a_plain_belt() -> None:
    # the step between a dark object and a bright plain belt, high-passed without its mask,
    # used to leak past the 4 px margin and give a confident NCC peak at the object's travel
    frames, labels = _plain_belt_with_an_object(static_shading=False)
    est = PhaseTravelEstimator()
    for k in range(1, len(frames)):
        r = est.estimate_frames(frames[k - 1], frames[k], foreground_prev=labels[k - 1],
                                foreground_curr=labels[k])
        assert not r.ok and "NCC peak" in r.reason, r
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        motion = BeltMotion()
        results = [motion.measure(f, foreground=m) for f, m in zip(frames, labels, strict=True)]
    assert any("measured on the objects" in str(w.message) for w in caught)
    assert all(r.source == "objects" for r in results[1:])
    errors = [r.travel_px - t for r, t in zip(results[1:], (3.3, 3.6, 3.3), strict=True)]
    assert np.max(np.abs(errors)) < 0.05, errors


def test_fallback_settings_reach_the_object_fallback() -> None:
    # the plain belt above is measured on its object: a larger object_bias widens that
    # uncertainty, object_fallback=False leaves the objects alone
    frames, labels = _plain_belt_with_an_object(static_shading=False)
    runs = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name, settings in {"biased": FallbackSettings(object_bias=0.5),
                               "off": FallbackSettings(object_fallback=False)}.items():
            motion = BeltMotion(fallbacks=settings)
            runs[name] = [motion.measure(f, foreground=m)
                          for f, m in zip(frames, labels, strict=True)][1:]
    assert all(r.ok and r.source == "objects" and r.sigma_px >= 0.5 * abs(r.travel_px) > 1.0
               for r in runs["biased"]), runs["biased"]
    assert not any(r.source == "objects" for r in runs["off"]), runs["off"]


def test_plain_belt_travel_from_the_objects_streamed_equals_pair_by_pair() -> None:
    # keypoints fail on the belt, so the objects' travel is measured (and the dense one, which
    # locks onto the belt's static shading at zero, rejected against it); the stream reuses
    # each frame's object keypoints as the next pair's earlier frame, which must change nothing
    frames, labels = _plain_belt_with_an_object(static_shading=True)
    results, singles = _streamed_and_pair_by_pair(frames, labels)
    for streamed, single in zip(results[1:], singles, strict=True):
        assert "fallback" in single.reason and streamed.source == single.source == "objects"
        assert streamed.travel_px == single.travel_px
        assert streamed.sigma_px == single.sigma_px
    errors = [r.travel_px - t for r, t in zip(results[1:], (3.3, 3.6, 3.3), strict=True)]
    assert np.max(np.abs(errors)) < 0.05, errors


def test_dense_estimator_reuses_a_frame_only_when_it_is_the_same() -> None:
    spec = periodic_texture((SHAPE[0] + 64, SHAPE[1] + 64), seed=12, contrast=30.0)
    frames = [quantize(render_shift(spec, s)[32:-32, 32:-32], noise=0.5) for s in (0.0, 4.2, 9.1)]
    streamed = PhaseTravelEstimator()
    fresh = [PhaseTravelEstimator().estimate_frames(frames[k - 1], frames[k]) for k in (1, 2)]
    chained = [streamed.estimate_frames(frames[k - 1], frames[k]) for k in (1, 2)]
    assert [r.travel_px for r in chained] == [r.travel_px for r in fresh]
    assert abs(chained[0].travel_px - 4.2) < 0.02 and abs(chained[1].travel_px - 4.9) < 0.02
    # a caller that refills one buffer: the kept terms of the old content must not be used
    buffer_prev, buffer_curr = frames[0].copy(), frames[1].copy()
    refilled = PhaseTravelEstimator()
    refilled.estimate_frames(buffer_prev, buffer_curr)
    buffer_curr[:] = frames[2]
    buffer_prev[:] = frames[1]
    r = refilled.estimate_frames(buffer_curr, buffer_prev)  # frames 2 -> 1: -4.9 px
    assert abs(r.travel_px + 4.9) < 0.02, r


def test_spline_shift_checks_its_input() -> None:
    from motionstereo.errors import InputError
    from motionstereo.motion.phase import shift_cubic, shift_nearest, spline_coefficients

    with pytest.raises(InputError, match="expected an \\(H, W\\) image"):
        spline_coefficients(np.zeros((5, 5, 3)))
    with pytest.raises(InputError, match="must come from spline_coefficients"):
        shift_cubic(np.zeros((10, 10)), (0.5, 0.5))
    with pytest.raises(InputError, match="expected an \\(H, W\\) mask"):
        shift_nearest(np.zeros(7, bool), (1.0, 0.0))


@pytest.mark.parametrize("scale", [1.0, 0.6])
def test_one_detection_gives_the_features_of_both_masks(scale: float) -> None:
    # a textured frame with more keypoints than the cap, objects, static surroundings, and a
    # speckled mask: the belt's features taken out of one detection over belt and objects are
    # the features of a detection on the belt alone, in order, with the same descriptors
    f0, _, m0, _ = pair_with_objects((301, 457), 3.3, coverage=0.3, seed=11)
    labels = m0.astype(np.uint8)
    labels[:, :40] = 255  # static surroundings
    labels[np.random.default_rng(2).random(labels.shape) < 0.01] = 1
    est = KeypointTravelEstimator(n_features=600, detect_scale=scale)
    scene, belt = est.features_and_subset(f0, foreground=labels == 255,
                                          subset_foreground=labels)
    alone = est.features(f0, foreground=labels)
    whole = est.features(f0, foreground=labels == 255)
    assert len(est.features(f0)) == 600  # the cap binds
    assert 0 < len(belt) < len(scene) < 600
    for got, want in ((belt, alone), (scene, whole)):
        np.testing.assert_array_equal(got.points_px, want.points_px)
        np.testing.assert_array_equal(got.descriptors, want.descriptors)
    with pytest.raises(ValueError, match="subset_foreground"):
        est.features_and_subset(f0, foreground=labels, subset_foreground=labels == 255)


def test_after_a_plain_belt_frame_one_detection_serves_belt_and_objects() -> None:
    # the speed hint of observe(): it changes how the features are found, never what they are
    frames, labels = _plain_belt_with_an_object(static_shading=False)
    motion = BeltMotion()
    first = motion.observe(frames[0], foreground=labels[0])
    second = motion.observe(frames[1], foreground=labels[1])
    assert len(first.features) < motion.keypoints.min_inliers  # the belt shows (nearly) none
    assert first.scene_features is None and second.scene_features is not None
    static = labels[1] == 255
    alone = motion.keypoints.features(frames[1], foreground=static)
    np.testing.assert_array_equal(second.scene_features.points_px, alone.points_px)
    assert len(second.scene_features) > len(second.features)
    # bool masks cannot tell objects from surroundings: no object features
    plain = BeltMotion()
    plain.observe(frames[0], foreground=labels[0] > 0)
    assert plain.observe(frames[1], foreground=labels[1] > 0).scene_features is None


def test_flat_plain_belt_streamed_with_shared_detection_equals_pair_by_pair() -> None:
    frames, labels = _plain_belt_with_an_object(static_shading=False)
    results, singles = _streamed_and_pair_by_pair(frames, labels)
    for streamed, single in zip(results[1:], singles, strict=True):
        assert (streamed.source, streamed.travel_px, streamed.sigma_px) == (
            single.source, single.travel_px, single.sigma_px)
    assert {r.source for r in results[1:]} == {"objects"}
    errors = [r.travel_px - t for r, t in zip(results[1:], (3.3, 3.6, 3.3), strict=True)]
    assert np.max(np.abs(errors)) < 0.05, errors


def _with_a_static_bar(frames: list) -> list:
    """The frames with one textured bar pasted at the same place in each (a guard bar over
    the belt: more texture, and keypoints, than the object riding under it)."""
    bar = render_shift(periodic_texture((SHAPE[0], 110), seed=11, blur_px=1.0, contrast=60.0),
                       0.0)
    bar = quantize(bar + 120.0, noise=0.0, rng=np.random.default_rng(0))
    out = []
    for f in frames:
        g = f.copy()
        g[:, 205:315] = bar
        out.append(g)
    return out


@pytest.mark.parametrize("bar_label", [0, 2])
def test_a_static_bar_over_a_plain_belt_does_not_stop_the_objects_travel(bar_label: int
                                                                         ) -> None:
    # before, the bar's keypoints (the histogram's mode, at zero shift) outvoted the object's
    # on a plain belt: the travel read 0 in every frame and a clip made no pair (the bar
    # labelled belt: its keypoints are the belt's; labelled an object: the objects')
    frames, labels = _plain_belt_with_an_object(static_shading=False)
    frames = _with_a_static_bar(frames)
    for label in labels:
        label[:, 205:315][label[:, 205:315] == 0] = bar_label
    est = KeypointTravelEstimator()
    on_all = [est.features(f, foreground=None) for f in frames]
    on_object = len(est.features(frames[0], foreground=labels[0] != 1))
    assert len(on_all[0]) - on_object > on_object  # the bar's keypoints outnumber the object's
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        motion = BeltMotion()
        results = [motion.measure(f, foreground=m) for f, m in zip(frames, labels, strict=True)]
    assert all(r.ok and r.source == "objects" for r in results[1:]), results
    assert all("zero shift left out" in r.reason for r in results[1:]), results
    errors = [r.travel_px - t for r, t in zip(results[1:], (3.3, 3.6, 3.3), strict=True)]
    assert np.max(np.abs(errors)) < 0.05, errors
    # a belt that stopped (everything at zero shift) still reads zero: no moving mode
    still = KeypointTravelEstimator().estimate(on_all[0], on_all[0])
    assert still.ok and abs(still.travel_px) < 0.05 and not still.reason, still


@pytest.mark.parametrize("coverage", [0.2, 0.4])
def test_a_cross_check_pulled_by_unmasked_objects_keeps_the_keypoints(coverage: float) -> None:
    """No foreground given (``belt-motion`` without masks): the dense correlation averages in
    the objects, which move 10 % faster, and disagrees with the keypoints' histogram mode by
    far more than either's uncertainty; the keypoints' travel is kept and its uncertainty
    covers half the disagreement (the smaller uncertainty, the dense one's, was kept, 0.25-0.6
    px long)."""
    f0, f1, _, _ = pair_with_objects((240, 480), 13.3, coverage=coverage, object_gain=1.1,
                                     seed=3)
    motion = BeltMotion(cross_check=True)
    assert motion.measure(f0) is None
    est = motion.measure(f1)
    assert est.ok and est.source == "keypoints" and "disagree" in est.reason
    disagreement = float(est.reason.split("disagree by ")[1].split(" px")[0])
    assert disagreement > 0.2
    assert abs(est.travel_px - 13.3) < 0.01
    assert est.sigma_px >= disagreement / 2 - 0.001  # (the note rounds to 0.001 px)
