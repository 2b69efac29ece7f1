"""Middlebury readers and metrics; PFM round trip; accuracy against OpenCV SGBM."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.evaluate.middlebury import (
    evaluate_disparity,
    evaluate_scene,
    list_scenes,
    load_scene,
    read_calib,
)
from motionstereo.io.pfm import read_pfm, write_pfm
from motionstereo.stereo import match


def test_metrics_on_hand_built_case() -> None:
    gt = np.array([[10.0, 10.0, 10.0, 10.0], [20.0, 20.0, np.inf, 5.0]], np.float32)
    d = np.array([[10.2, 11.5, np.nan, 13.0], [20.0, 17.0, 3.0, 100.0]], np.float32)
    mask = np.array([[1, 1, 1, 1], [1, 1, 1, 0]], bool)
    m = evaluate_disparity(d, gt, max_disparity=64)
    # known GT: 7 pixels; one hole; valid errors 0.2, 1.5, 3.0, 0.0, 3.0, 59.0 (100 clipped to 64)
    errs = np.array([0.2, 1.5, 3.0, 0.0, 3.0, 59.0])
    assert m.n == 7 and math.isclose(m.density, 6 / 7)
    assert math.isclose(m.bad_dense[2.0], (3 + 1) / 7)  # 3.0, 3.0, 59 bad + 1 hole
    assert math.isclose(m.bad_dense[1.0], (4 + 1) / 7)
    assert math.isclose(m.bad_dense[0.5], (4 + 1) / 7)
    assert math.isclose(m.bad_dense[4.0], (1 + 1) / 7)
    assert math.isclose(m.bad_valid[2.0], 3 / 6)
    assert math.isclose(m.avgerr, errs.mean(), rel_tol=1e-6)
    assert math.isclose(m.rms, math.sqrt(np.mean(errs**2)), rel_tol=1e-6)
    assert math.isclose(m.a90, float(np.quantile(errs, 0.9)), rel_tol=1e-6)
    m2 = evaluate_disparity(d, gt, mask=mask)  # without the last pixel, no clipping
    assert m2.n == 6 and math.isclose(m2.bad_dense[2.0], 3 / 6)
    assert math.isclose(m2.avgerr, errs[:5].mean(), rel_tol=1e-6)


def test_metrics_upsample_low_resolution_result() -> None:
    gt = np.full((4, 4), 8.0, np.float32)
    half = np.full((2, 2), 4.0, np.float32)  # half resolution, half the disparity
    m = evaluate_disparity(half, gt)
    assert m.bad_dense[0.5] == 0.0 and m.density == 1.0


def test_metrics_reject_bad_input() -> None:
    gt = np.zeros((4, 4), np.float32)
    with pytest.raises(InputError, match="no pixel"):
        evaluate_disparity(gt, np.full((4, 4), np.inf, np.float32))
    with pytest.raises(InputError, match="mask"):
        evaluate_disparity(gt, gt, mask=np.ones((3, 4), bool))
    with pytest.raises(InputError, match="2-D"):
        evaluate_disparity(gt[0], gt)


def test_pfm_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(size=(5, 7)).astype(np.float32)
    a[1, 2] = np.inf
    a[3, 4] = np.nan
    for le in (True, False):
        write_pfm(tmp_path / "a.pfm", a, little_endian=le)
        raw = (tmp_path / "a.pfm").read_bytes()
        assert raw.startswith(b"Pf\n7 5\n" + (b"-1\n" if le else b"1.0\n"))  # -1: OpenCV's
        b = read_pfm(tmp_path / "a.pfm")
        np.testing.assert_array_equal(a, b)
    # rows are stored bottom-up: the first data row is the image's last row
    write_pfm(tmp_path / "a.pfm", a)
    data = (tmp_path / "a.pfm").read_bytes()[-4 * a.size :]
    first = np.frombuffer(data[: 4 * a.shape[1]], "<f4")
    np.testing.assert_array_equal(first, a[-1])
    c = rng.normal(size=(3, 4, 3)).astype(np.float32)
    write_pfm(tmp_path / "c.pfm", c)
    np.testing.assert_array_equal(read_pfm(tmp_path / "c.pfm"), c)


def test_pfm_errors(tmp_path: Path) -> None:
    (tmp_path / "x.pfm").write_bytes(b"P6\n2 2\n255\n" + b"\0" * 12)
    with pytest.raises(InputError, match="not a PFM"):
        read_pfm(tmp_path / "x.pfm")
    (tmp_path / "t.pfm").write_bytes(b"Pf\n4 4\n-1.0\n" + b"\0" * 20)
    with pytest.raises(InputError, match="truncated"):
        read_pfm(tmp_path / "t.pfm")
    with pytest.raises(InputError, match="cannot read"):
        read_pfm(tmp_path / "missing.pfm")


def test_read_calib_with_odd_spacing(tmp_path: Path) -> None:
    (tmp_path / "calib.txt").write_text(
        "cam0=[ 999.421 0 294.182 ; 0 999.421 252.932 ; 0 0 1 ] \n"
        "cam1=[999.421 0 326.96; 0 999.421 252.932; 0 0 1]\n"
        " doffs= 32.778 \nbaseline= 193.001\n width= 718\nheight= 496 \n ndisp= 73\n"
    )
    c = read_calib(tmp_path / "calib.txt")
    assert c["cam0"].shape == (3, 3) and c["cam0"][0, 0] == 999.421
    assert c["cam1"][0, 2] == 326.96 and c["doffs"] == 32.778
    assert c["width"] == 718 and c["height"] == 496 and c["ndisp"] == 73
    assert c["baseline"] == 193.001


def test_shared_scenes_load(middlebury_root: Path) -> None:
    paths = list_scenes(middlebury_root)
    names = {f"{p.parent.name}/{p.name}" for p in paths}
    assert "trainingQ/Teddy" in names and "MiddEval2/Tsukuba" in names
    teddy = load_scene(middlebury_root / "MiddEval3/trainingQ/Teddy")
    assert teddy.ndisp == 64 and teddy.left.shape == (375, 450, 3)
    known = np.isfinite(teddy.gt_disparity)
    assert 0.9 < known.mean() <= 1.0 and teddy.nonocc_mask is not None
    assert teddy.nonocc_mask.sum() < known.sum()
    ts = load_scene(middlebury_root / "MiddEval2/Tsukuba")
    gtk = ts.gt_disparity[np.isfinite(ts.gt_disparity)]
    assert gtk.min() >= 1 and gtk.max() <= 16  # truedisp / 16, 0 = unknown
    cones = load_scene(middlebury_root / "MiddEval2/Cones")
    assert np.nanmax(np.where(np.isfinite(cones.gt_disparity), cones.gt_disparity, 0)) <= 64


def _sgbm_hh(left: np.ndarray, right: np.ndarray, num: int) -> np.ndarray:
    m = cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=num,
        blockSize=5,
        P1=8 * 3 * 25,
        P2=32 * 3 * 25,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_HH,
    )
    raw = m.compute(left, right)
    d = raw.astype(np.float32) / 16.0
    d[raw < 0] = np.nan
    return d


@pytest.mark.parametrize("scene", ["MiddEval3/trainingQ/Teddy", "MiddEval3/trainingQ/ArtL"])
def test_beats_opencv_sgbm_hh_dense_bad2(middlebury_root: Path, scene: str) -> None:
    sc = load_scene(middlebury_root / scene)
    num = int(math.ceil(sc.ndisp / 16) * 16)
    ours = match(sc.left, sc.right, min_disparity=0, num_disparities=num, preset="default")
    theirs = _sgbm_hh(sc.left, sc.right, num)
    m_ours = evaluate_scene(ours.disparity_px, sc)
    m_cv = evaluate_scene(theirs, sc)
    for key in ("all", "nonocc"):
        ours_b2, cv_b2 = m_ours[key].bad_dense[2.0], m_cv[key].bad_dense[2.0]
        assert ours_b2 < 0.8 * cv_b2, f"{scene} {key}: ours {ours_b2:.3f} vs SGBM {cv_b2:.3f}"
    assert m_ours["all"].density == 1.0


def test_a_pixel_is_lost_when_missing_far_off_or_read_as_belt() -> None:
    from motionstereo.evaluate.reconstruction import lost_pixels

    truth = np.full(5, 30.0)
    est = np.array([29.0, np.nan, 55.0, 1.5, 12.0])
    np.testing.assert_array_equal(lost_pixels(est, truth), [False, True, True, True, False])
    # a low object read flat is lost though its error is small
    assert lost_pixels(np.array([0.0]), np.array([6.0]))[0]
