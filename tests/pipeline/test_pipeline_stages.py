"""Pipeline stages on arrays: buffer, pre-processor, reprojection, measurements, PLY."""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.io.ply import read_ply, write_ply
from motionstereo.pipeline.buffer import BufferedFrame, FrameBuffer
from motionstereo.pipeline.preprocess import (
    belt_texture,
    prepare_pair,
    shift_right_image,
    without_right_counterpart,
)
from motionstereo.reconstruct.reproject import AlignedCamera, height_to_disparity, reproject


def _frame(i: int, pos: float) -> BufferedFrame:
    img = np.zeros((4, 4), np.uint8)
    return BufferedFrame(i, i / 30, img, np.zeros((4, 4), bool), pos, 0.01)


def test_buffer_emits_the_pair_closest_to_the_target() -> None:
    buf = FrameBuffer(60.0, tolerance=0.05)
    pairs = [buf.push(_frame(i, 20.0 * i)) for i in range(8)]
    assert pairs[:3] == [None, None, None]
    first = pairs[3]
    assert (first.left.index, first.right.index) == (3, 0)
    assert first.travel_px == pytest.approx(60.0)
    assert all(p.travel_px == pytest.approx(60.0) for p in pairs[3:])


def test_buffer_with_a_stopped_belt_emits_nothing() -> None:
    buf = FrameBuffer(60.0)
    assert all(buf.push(_frame(i, 5.0)) is None for i in range(100))
    assert buf.pending_travel_px == 0.0
    with pytest.raises(InputError):
        FrameBuffer(0.0)


def test_buffer_makes_no_new_pair_while_the_belt_stands_still() -> None:
    """A belt that stops after the target travel, stands for 20 frames and moves on: the
    standing frames would each make the pair of the frame the belt stopped at again."""
    buf = FrameBuffer(60.0, tolerance=0.05)
    positions = [20.0 * i for i in range(5)] + [80.0 + 0.1 * (k % 2) for k in range(20)] + \
        [100.0, 120.0, 140.0]
    pairs = [buf.push(_frame(i, p)) for i, p in enumerate(positions)]
    made = [(p.left.index, p.right.index) for p in pairs if p is not None]
    assert made == [(3, 0), (4, 1), (25, 2), (26, 3), (27, 4)]
    assert buf.unmoved_frames == list(range(5, 25))
    # a repeated capture (frame 3 again, no travel) makes no pair; the next frame does
    buf = FrameBuffer(60.0, tolerance=0.05)
    pairs = [buf.push(_frame(i, p)) for i, p in enumerate([0.0, 20.0, 40.0, 60.0, 60.0, 100.0])]
    assert pairs[4] is None and buf.unmoved_frames == [4]
    assert (pairs[5].left.index, pairs[5].right.index) == (5, 2)


def test_buffer_uses_the_measured_travel_across_a_drop() -> None:
    """A dropped frame doubles one step; the pair's travel is the real position difference."""
    buf = FrameBuffer(60.0, tolerance=0.05)
    positions = [0.0, 20.0, 60.0, 80.0, 100.0]  # a frame was dropped between 1 and 2
    pairs = [buf.push(_frame(i, p)) for i, p in enumerate(positions)]
    assert pairs[2] is not None and (pairs[2].left.index, pairs[2].right.index) == (2, 0)
    assert pairs[2].travel_px == pytest.approx(60.0)
    assert pairs[3].travel_px == pytest.approx(60.0) and pairs[3].right.index == 1


def test_buffer_pair_sigma_is_that_of_the_travels_between_its_frames() -> None:
    """The positions are running sums: a pair's travel holds only the travels between its
    frames, so a long unmeasured stretch before them (sigma 1000 px) is not in its sigma."""
    buf = FrameBuffer(60.0, tolerance=0.05)
    sigmas = [0.0, 1000.0] + [float(np.hypot(1000.0, 0.5 * np.sqrt(k))) for k in range(1, 6)]
    pairs = [buf.push(BufferedFrame(i, i / 30, np.zeros((4, 4), np.uint8),
                                    np.zeros((4, 4), bool), 20.0 * i, sigma))
             for i, sigma in enumerate(sigmas)]
    # frames 0 -> 3 span the stretch: 1000 px and one 0.5 px travel
    assert (pairs[3].left.index, pairs[3].right.index) == (3, 0)
    assert pairs[3].travel_sigma_px == pytest.approx(float(np.hypot(1000.0, 0.5)))
    # frames 1 -> 4 and later: three 0.5 px travels
    for pair in pairs[4:]:
        assert pair.left.index - pair.right.index == 3
        assert pair.travel_sigma_px == pytest.approx(0.5 * np.sqrt(3), rel=1e-6)


def test_prepare_pair_shifts_and_paints_consistently() -> None:
    rng = np.random.default_rng(0)
    right = rng.integers(0, 255, (40, 120, 3), dtype=np.uint8)
    left = shift_right_image(right, 17)  # the belt moved 17 px
    fg_r = np.zeros((40, 120), bool)
    fg_r[10:20, 30:50] = True
    fg_l = shift_right_image(fg_r.astype(np.uint8), 17).astype(bool)
    p = prepare_pair(left, right, fg_l, fg_r, 17.4)
    assert p.shift_px == 17
    valid = p.right_valid
    # belt pixels identical in both images (zero residual disparity), objects untouched
    np.testing.assert_array_equal(p.left[valid], p.right[valid])
    tex = belt_texture(left.shape)
    np.testing.assert_array_equal(p.left[~fg_l], tex[~fg_l])
    np.testing.assert_array_equal(p.left[fg_l], left[fg_l])
    with pytest.raises(InputError, match="positive"):
        prepare_pair(left, right, fg_l, fg_r, 0.0)
    with pytest.raises(InputError, match="shape"):
        prepare_pair(left, right[:, :-1], fg_l, fg_r, 3.0)


def test_pixels_matched_outside_the_shifted_right_frame_are_found() -> None:
    h, w, shift = 4, 60, 20
    has_data = shift_right_image(np.ones((h, w), np.uint8), shift).astype(bool)  # u >= 20
    residual = np.full((h, w), 3.5)
    residual[0, 30] = np.nan
    unseen = without_right_counterpart(residual, has_data)
    # x - 3.5 needs columns floor and ceil >= 20: x >= 24 is seen
    assert unseen[1, :24].all() and not unseen[1, 24:].any()
    assert not unseen[0, 30]  # no disparity: nothing to reject
    negative = without_right_counterpart(np.full((h, w), -2.0), np.ones((h, w), bool))
    assert negative[:, -2:].all() and not negative[:, :-2].any()  # x + 2 beyond the edge
    with pytest.raises(InputError):
        without_right_counterpart(residual, has_data[:, :10])


def test_reprojection_inverts_height_to_disparity() -> None:
    cam = AlignedCamera(1000.0, (320.0, 180.0), 750.0, np.eye(3))
    heights = np.array([[0.0, 10.0, 140.0], [55.5, 1.0, 200.0]])
    d = height_to_disparity(heights, cam, baseline_mm=62.0)
    np.testing.assert_allclose(d[0, 0], 1000.0 * 62.0 / 750.0)
    rec = reproject(d, cam, baseline_mm=62.0)
    np.testing.assert_allclose(rec.height_mm, heights, atol=1e-4)
    np.testing.assert_allclose(rec.depth_mm, 750.0 - heights, atol=1e-3)
    # x grows with u, belt y against v
    assert rec.xyz_belt_mm[0, 2, 0] > rec.xyz_belt_mm[0, 0, 0]
    nan = reproject(np.array([[np.nan, -1.0]]), cam, baseline_mm=62.0)
    assert np.all(np.isnan(nan.height_mm))
    with pytest.raises(InputError):
        reproject(d, cam, baseline_mm=0.0)
    q = cam.q_matrix(62.0)
    X = q @ np.array([400.0, 100.0, 82.0, 1.0])
    assert X[2] / X[3] == pytest.approx(1000.0 * 62.0 / 82.0)


def test_ply_round_trip(tmp_path) -> None:
    rng = np.random.default_rng(1)
    xyz = rng.normal(size=(100, 3)).astype(np.float32) * 100
    rgb = rng.integers(0, 255, (100, 3), dtype=np.uint8)
    conf = rng.random(100).astype(np.float32)
    path = write_ply(tmp_path / "c.ply", xyz, rgb, conf)
    back = read_ply(path)
    np.testing.assert_array_equal(back["xyz_mm"], xyz)
    np.testing.assert_array_equal(back["colour_rgb"], rgb)
    np.testing.assert_array_equal(back["confidence"], conf)
    import open3d as o3d

    pcd = o3d.io.read_point_cloud(str(path))
    np.testing.assert_allclose(np.asarray(pcd.points), xyz, rtol=1e-6)
    (tmp_path / "bad.ply").write_bytes(b"ply\nformat ascii 1.0\nend_header\n")
    with pytest.raises(InputError, match=r"bad\.ply"):
        read_ply(tmp_path / "bad.ply")


def test_a_numerical_warning_is_reported_as_a_defect_with_its_place() -> None:
    """NumPy's RuntimeWarnings (a NaN or an overflow inside a stage) reached summary.json as
    bare text ("invalid value encountered in sqrt", in every `sea` run), which reads like a
    property of the clip; they now say what they are and where they arose."""
    import warnings

    from motionstereo.pipeline.monocular import _warning_text

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        np.sqrt(np.array([-1.0]))
        warnings.warn("keypoints failed on the belt", stacklevel=1)
    numerical, user = (_warning_text(w) for w in caught)
    assert numerical.startswith("numerical warning") and "invalid value" in numerical
    assert "test_pipeline_stages.py:" in numerical
    assert user == "keypoints failed on the belt"


def test_a_travel_nothing_measured_is_not_made_sure_by_the_belt_contact() -> None:
    """oblique-sd's first pair: 19 frames apart with no travel measured between them (sigma
    1333 px on a travel of 37), the belt contact rescaled it to a baseline 86 % short and
    reported its own 0.99 px; its heights were 72 mm off and no warning named it. A travel
    that uncertain stays that uncertain; a measured one keeps the contact's sigma."""
    from types import SimpleNamespace

    from motionstereo.pipeline.products import _baseline_sigma_px
    from motionstereo.pipeline.run import unreliable_travel_warning

    contact = SimpleNamespace(applied=True, travel_sigma_px=0.99, floor_height_mm=-125.0)

    def record(travel_sigma_px: float) -> dict:
        pair = SimpleNamespace(travel_px=37.4, travel_sigma_px=travel_sigma_px)
        result = SimpleNamespace(belt_contact=contact, pair=pair)
        return {"pair": 0, "baseline_mm": 52.4, "status": "ok",
                "baseline_sigma_px": _baseline_sigma_px(result)}

    lost, measured = record(1333.3), record(1.1)
    assert lost["baseline_sigma_px"] == 1333.3 and measured["baseline_sigma_px"] == 0.99
    assert "pair 0" in unreliable_travel_warning([lost], px_per_mm=0.7)
    assert unreliable_travel_warning([measured], px_per_mm=0.7) is None


def test_heights_a_travels_uncertainty_leaves_uncertain_are_warned_about() -> None:
    """A travel error of a share of the travel moves every height by that share of its
    distance from the camera: 1 % at 750 mm is 7.5 mm. Two boxes on the `markers` preset's
    plain belt without markers (their feet hidden from straight above) had baselines
    uncertain by 0.8-1.5 % and 2-3.5 % long, heights 22 % low, with no warning saying how
    far to trust them (2026-12-22)."""
    from motionstereo.pipeline.run import uncertain_heights_warning

    px_per_mm = 0.7

    def record(pair: int, share: float, status: str = "ok") -> dict:
        return {"pair": pair, "status": status, "baseline_mm": 62.0,
                "baseline_sigma_px": share * 62.0 * px_per_mm}

    good, poor, worse = record(0, 0.002), record(1, 0.01), record(2, 0.013)
    unreliable, failed = record(3, 0.2), record(4, 0.5, "failed")
    assert uncertain_heights_warning([good, unreliable, failed], px_per_mm, 750.0) is None
    warning = uncertain_heights_warning([good, poor, worse, unreliable, failed], px_per_mm,
                                        750.0)
    assert warning is not None
    assert "2 pair(s) (pair 1, 2)" in warning and "9.8 mm" in warning and "1.3 %" in warning
    # at 400 mm the same 1 % is 4 mm: within what a pair's heights may be off
    assert uncertain_heights_warning([poor], px_per_mm, 400.0) is None
