"""Threshold + morphology segmenter on rendered lab and sea frames, and its input checks."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.segment import ThresholdSegmenter
from motionstereo.segment import threshold as th
from motionstereo.segment.base import to_lab
from motionstereo.segment.threshold import hysteresis, mahalanobis_f32
from tests.helpers.segment_truth import iou, recall


def test_lab_pyramid_iou_and_recall(lab_clip):
    core_seg = ThresholdSegmenter(margin_px=0)
    safe_seg = ThresholdSegmenter(margin_px=3)
    for fr in lab_clip:
        core = core_seg.segment(fr.image, frame_index=fr.index)
        safe = safe_seg.segment(fr.image, frame_index=fr.index)
        assert core.shape == fr.ids.shape and core.dtype == bool
        assert iou(core, fr.objects) > 0.95
        assert recall(core, fr.objects) > 0.98
        assert recall(safe, fr.objects) > 0.999
        # the dilation is a margin, not a blow-up
        assert safe.sum() < 1.3 * fr.objects.sum()


def test_sea_fish_iou_and_recall(sea_clip):
    core_seg = ThresholdSegmenter(margin_px=0)
    safe_seg = ThresholdSegmenter(margin_px=3)
    for fr in sea_clip:
        core = core_seg.segment(fr.image, frame_index=fr.index)
        safe = safe_seg.segment(fr.image, frame_index=fr.index)
        assert iou(core, fr.objects) > 0.85
        assert recall(core, fr.objects) > 0.98
        assert recall(safe, fr.objects) > 0.999
        # every fish is found, each by most of its pixels
        for obj in np.unique(fr.ids[fr.objects]):
            assert recall(core, fr.ids == obj) > 0.95, f"fish {obj}"


def jpeg(image: np.ndarray, quality: int) -> np.ndarray:
    """RGB image after a JPEG round trip (block artefacts, 4:2:0 chroma, like H.264)."""
    ok, buf = cv2.imencode(".jpg", image[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return np.ascontiguousarray(cv2.imdecode(buf, cv2.IMREAD_COLOR)[:, :, ::-1])


@pytest.mark.parametrize(("clip", "min_iou"), [("lab_clip", 0.93), ("sea_clip", 0.75)])
def test_compressed_frames_keep_recall(request, clip, min_iou):
    for fr in request.getfixturevalue(clip)[:2]:
        image = jpeg(fr.image, 60)
        core = ThresholdSegmenter(margin_px=0).segment(image, frame_index=fr.index)
        safe = ThresholdSegmenter(margin_px=3).segment(image, frame_index=fr.index)
        assert recall(core, fr.objects) > 0.97
        assert recall(safe, fr.objects) > 0.999
        assert iou(core, fr.objects) > min_iou


def test_color_order_flag_and_otsu(lab_clip):
    fr = lab_clip[0]
    rgb = ThresholdSegmenter(margin_px=0).segment(fr.image, frame_index=0)
    bgr = ThresholdSegmenter(margin_px=0, color_order="bgr").segment(
        np.ascontiguousarray(fr.image[:, :, ::-1]), frame_index=0
    )
    assert iou(rgb, bgr) > 0.999
    otsu = ThresholdSegmenter(margin_px=0, method="otsu").segment(fr.image, frame_index=0)
    assert iou(otsu, fr.objects) > 0.9
    assert recall(otsu, fr.objects) > 0.97


def test_plain_belt_has_no_foreground():
    rng = np.random.default_rng(3)
    h, w = 200, 320
    base = np.array([90, 110, 135], np.float64)
    # textured belt plus a brightness gradient (vignetting); no object
    grad = np.linspace(-15, 15, w)[None, :, None]
    belt = base + rng.normal(0, 12, (h, w, 1)) + rng.normal(0, 2, (h, w, 3)) + grad
    image = np.clip(belt, 0, 255).astype(np.uint8)
    mask = ThresholdSegmenter(margin_px=3).segment(image, frame_index=0)
    assert mask.mean() < 0.002
    # a grey (belt-level) frame is accepted too
    grey = ThresholdSegmenter().segment(image[:, :, 1], frame_index=0)
    assert grey.shape == (h, w)


def test_running_model_follows_the_clip(lab_clip):
    seg = ThresholdSegmenter(margin_px=0, learn_rate=0.3)
    for fr in lab_clip:
        mask = seg.segment(fr.image, frame_index=fr.index)
        assert recall(mask, fr.objects) > 0.98
    assert seg.model is not None and seg.model.inlier_fraction > 0.5
    seg.reset()
    assert seg.model is None


@pytest.mark.parametrize(
    "frame",
    [
        np.zeros((20, 30, 3), np.float32),
        np.zeros((20, 30, 4), np.uint8),
        np.zeros((20,), np.uint8),
        [[1, 2], [3, 4]],
    ],
)
def test_bad_frames(frame):
    with pytest.raises(InputError):
        ThresholdSegmenter().segment(frame, frame_index=0)


@pytest.mark.parametrize(
    "params",
    [
        {"k_low": 5.0, "k_high": 3.0},
        {"method": "kmeans"},
        {"margin_px": -1},
        {"min_area_px": 2.5},
        {"color_order": "hsv"},
        {"learn_rate": 0},
        {"k_low": float("nan")},
    ],
)
def test_bad_params(params):
    with pytest.raises(InputError):
        ThresholdSegmenter(**params)


def test_frame_without_belt_is_an_error(lab_clip):
    image = lab_clip[0].image
    exclude = np.ones(image.shape[:2], bool)  # nothing left to learn the belt from
    exclude[:8, :8] = False
    with pytest.raises(InputError, match="belt"):
        ThresholdSegmenter().core(image, exclude=exclude)
    with pytest.raises(InputError, match="exclude"):
        ThresholdSegmenter().core(image, exclude=exclude[:-1])


def _distance_by_opencv(lab: np.ndarray, belt: np.ndarray, lt: np.ndarray) -> np.ndarray:
    """The steps :func:`mahalanobis_f32` replaces, one OpenCV pass each."""
    y = cv2.transform(cv2.subtract(lab, belt), lt)
    return cv2.sqrt(cv2.transform(cv2.multiply(y, y), np.ones((1, 3), np.float32)))


def _digests_environment() -> bool:
    """This OpenCV and CPU are those the product digests were made on (and the one-pass
    distance's rounding matched to: OpenCV's vector transform rounds as its build and the
    CPU's instructions do)."""
    import llvmlite.binding as llvm

    stored = json.loads((Path(__file__).resolve().parents[1] / "data" / "digests"
                         / "products.json").read_text())["environment"]
    return (stored["opencv"], stored["llvm_host_cpu"]) == (cv2.__version__,
                                                          llvm.get_host_cpu_name())


def _assert_same_distance(d: np.ndarray, ref: np.ndarray) -> None:
    """Bit for bit on the digests' environment, within float32 rounding elsewhere."""
    if _digests_environment():
        assert np.array_equal(d, ref)
    else:
        np.testing.assert_allclose(d, ref, rtol=2e-6, atol=1e-5)


def test_one_pass_distance_equals_opencvs_steps_bit_for_bit(lab_clip):
    """On a rendered frame's Lab (every size's last pixels: OpenCV's own tail) and on random
    values (tiny images: OpenCV throughout), the same float32 values; bad input is refused."""
    rng = np.random.default_rng(4)
    frame = lab_clip[0].image
    for crop in ((slice(None), slice(None)), (slice(3, -5), slice(7, -2))):
        lab = to_lab(np.ascontiguousarray(frame[crop]), "rgb")
        belt = cv2.blur(lab, (31, 31))
        a = rng.normal(size=(3, 3))
        lt = np.linalg.cholesky(a @ a.T + np.eye(3)).T.astype(np.float32)
        d = mahalanobis_f32(lab, belt, lt)
        assert d.dtype == np.float32 and d.shape == lab.shape[:2]
        _assert_same_distance(d, _distance_by_opencv(lab, belt, lt))
    for shape in [(1, 1), (3, 5), (13, 17), (64, 3)]:
        lab, belt = (rng.normal(0, 40, size=(*shape, 3)).astype(np.float32) for _ in range(2))
        lt = rng.normal(size=(3, 3)).astype(np.float32)
        _assert_same_distance(mahalanobis_f32(lab, belt, lt), _distance_by_opencv(lab, belt, lt))
    with pytest.raises(InputError, match="float32"):
        mahalanobis_f32(lab.astype(np.float64), belt, lt)


def test_unrolled_fit_kernels_equal_the_general_ones():
    """The 6-term (order 2) kernels give the general kernels' values exactly; order 1 and 3
    (other term counts) still fit with the general ones."""
    rng = np.random.default_rng(5)
    v, u = np.mgrid[2:300:4, 2:400:4]
    un, vn = u.ravel() / 399 * 2 - 1.0, v.ravel() / 299 * 2 - 1.0
    A = th._design(un, vn, 2)
    assert A.shape[1] == th._TERMS_UNROLLED
    x = rng.normal(50.0, 10.0, size=(len(A), 3))
    coeffs = rng.normal(size=(6, 3))
    for inliers in (rng.random(len(A)) < 0.8, np.zeros(len(A), bool)):
        ata, atx = th._inlier_normal_equations_6(A, x, inliers)
        ref_ata, ref_atx = th._inlier_normal_equations(A, x, inliers)
        assert np.array_equal(ata, ref_ata) and np.array_equal(atx, ref_atx)
        r, cov = th._residuals_and_covariance_6(A, x, coeffs, inliers)
        ref_r, ref_cov = th._residuals_and_covariance(A, x, coeffs, inliers)
        assert np.array_equal(r, ref_r)
        assert np.array_equal(cov, ref_cov, equal_nan=True)
    frame = np.full((60, 80, 3), 120, np.uint8)
    frame[20:40, 30:50] = (200, 40, 40)
    noise = np.random.default_rng(6).integers(-3, 4, frame.shape)
    frame = np.clip(frame + noise, 0, 255).astype(np.uint8)
    for order in (1, 3):
        mask = ThresholdSegmenter(background_order=order, sample_step=2).core(frame)
        assert mask[22:38, 32:48].all() and not mask[:15].any()


def test_hysteresis_keeps_the_low_regions_that_reach_high():
    """Regions above ``low`` joined through corners (8-connected), one reaching ``high`` at a
    single pixel, one never reaching it, one at the border: only those reaching ``high`` are
    kept, whole; the same as labelling every region of the frame; bad input is refused."""
    d = np.zeros((12, 16), np.float32)
    d[1:4, 1:4] = 5.0  # kept: reaches high at one pixel
    d[2, 2] = 10.0
    d[4, 4] = 5.0  # joined to it through a corner only
    d[7:10, 7:10] = 8.0  # never reaches high: dropped
    d[10:12, 13:16] = 9.5  # at the border, above high: kept
    d[0, 15] = 4.0  # at low exactly: not above it
    out = hysteresis(d, 4.0, 9.0)
    expected = np.zeros_like(out)
    expected[1:4, 1:4] = expected[4, 4] = True
    expected[10:12, 13:16] = True
    assert out.dtype == bool and np.array_equal(out, expected)
    assert not hysteresis(d, 4.0, 20.0).any()
    rng = np.random.default_rng(8)
    noisy = cv2.GaussianBlur(rng.random((90, 120)).astype(np.float32), (0, 0), 1.5) * 10
    n, labels = cv2.connectedComponents((noisy > 4.8).astype(np.uint8), connectivity=8)
    seeded = np.zeros(n, bool)
    seeded[np.unique(labels[noisy > 5.3])] = True
    seeded[0] = False
    assert 0 < seeded.sum() < n - 1  # some regions kept, some dropped
    assert np.array_equal(hysteresis(noisy, 4.8, 5.3), seeded[labels])
    with pytest.raises(InputError, match=">= low"):
        hysteresis(d, 5.0, 4.0)
    with pytest.raises(InputError, match="2-D float"):
        hysteresis(d.astype(np.uint8), 4.0, 9.0)
