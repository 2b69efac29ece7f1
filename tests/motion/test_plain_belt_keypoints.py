"""Keypoints on a plain belt lie on something else (issues 13, 19): the test of where they lie."""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.motion.keypoints import KeypointTravelEstimator
from motionstereo.motion.measure import BeltMotion
from motionstereo.motion.plain_belt import check_keypoints_on_belt


def _frames(belt_contrast: float, shift_px: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Two frames: a belt (plain, or noise of ``belt_contrast`` DN) and a textured 'object'
    patch that moves by ``shift_px``, while the belt stands still (it is plain: nothing
    shows its motion) or moves with it (textured)."""
    rng = np.random.default_rng(3)
    h, w = 200, 320
    belt = 200 + belt_contrast * rng.standard_normal((h, w + shift_px))
    patch = 60 + 60 * rng.random((60, 60))
    a = belt[:, shift_px:].copy()
    b = belt[:, :w].copy()
    a[70:130, 100:160] = patch
    b[70:130, 100 + shift_px:160 + shift_px] = patch
    return (np.clip(a, 0, 255).astype(np.uint8), np.clip(b, 0, 255).astype(np.uint8))


def test_inliers_are_where_the_travel_was_measured() -> None:
    a, b = _frames(0.5)
    est = KeypointTravelEstimator(min_inliers=8)
    f0, f1 = est.features(a), est.features(b)
    travel, inliers = est.estimate_with_inliers(f0, f1)
    assert travel == est.estimate(f0, f1)
    assert travel.ok and abs(travel.travel_px - 6) < 0.1
    assert len(inliers) == travel.n_inliers
    assert np.all((inliers[:, 0] > 100) & (inliers[:, 0] < 172))
    assert np.all((inliers[:, 1] > 64) & (inliers[:, 1] < 136))


def test_keypoints_on_a_plain_belt_lie_off_it() -> None:
    a, b = _frames(0.5)
    belt = np.ones(b.shape, bool)
    est = KeypointTravelEstimator(min_inliers=8)
    _, inliers = est.estimate_with_inliers(est.features(a), est.features(b))
    check = check_keypoints_on_belt(b, belt, inliers)
    assert check.plain and check.on_objects and check.share_off_belt > 0.9
    # the same points on a textured belt: not plain, so nothing is said of them
    textured = check_keypoints_on_belt(_frames(25.0)[1], belt, inliers)
    assert not textured.plain and not textured.on_objects


def test_belt_motion_calls_the_travel_the_objects() -> None:
    a, b = _frames(0.5)
    motion = BeltMotion(keypoints=KeypointTravelEstimator(min_inliers=8))
    assert motion.measure(a) is None
    with pytest.warns(UserWarning, match="keypoints were found on it"):
        est = motion.measure(b)
    assert est is not None and est.ok and est.source == "objects"
    assert est.reason.startswith("keypoints on objects")
    assert est.sigma_px >= 0.05 * abs(est.travel_px)  # the objects' height bias
    # on a textured belt moving with the patch the keypoints are the belt's
    motion = BeltMotion(keypoints=KeypointTravelEstimator(min_inliers=8))
    a, b = _frames(25.0)
    motion.measure(a)
    est = motion.measure(b)
    assert est is not None and est.ok and est.source != "objects"
