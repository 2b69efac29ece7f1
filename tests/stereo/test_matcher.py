"""DenseMatcher end to end: exact synthetic pairs, occlusions, presets, feature cache."""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.stereo import (
    DenseMatcher,
    DisparityResult,
    MatcherConfig,
    available_presets,
    get_preset,
    match,
    register_preset,
)
from motionstereo.stereo import matcher as matcher_module
from motionstereo.stereo.result import BORDER, FILLED, MISMATCH, OCCLUDED, VALID
from tests.helpers.stereo_pairs import sample, synthetic_pair, texture


def _rms(d: np.ndarray, gt: np.ndarray, margin_x: int) -> float:
    e = (d - gt)[8:-8, margin_x:-8]
    assert np.isfinite(e).all()
    return float(np.sqrt(np.mean(e**2)))


@pytest.mark.parametrize(
    ("preset", "overrides"),
    [("motion-precise", {}), ("default", {"gradient_iterations": 3})],
    ids=["motion-precise", "default+gradient"],
)
@pytest.mark.parametrize(
    ("a", "b"),
    [(10.3, 0.0), (12.7, 0.0), (6.0, 0.02), (3.4, 0.012)],
    ids=["const10.3", "const12.7", "slope0.02", "slope0.012"],
)
def test_subpixel_disparity_recovered(preset: str, overrides: dict, a: float, b: float) -> None:
    left, right, gt = synthetic_pair(96, 192, a, b, seed=3)
    cfg = get_preset(preset).replace(**overrides)
    res = DenseMatcher(cfg).match(left, right, min_disparity=0, num_disparities=32)
    assert isinstance(res, DisparityResult)
    assert res.disparity_px.dtype == np.float32 and res.disparity_px.shape == gt.shape
    rms = _rms(res.disparity_px, gt, margin_x=40)
    assert rms < 0.1, f"RMS {rms:.3f} px"


def test_cost_curve_fit_alone_is_biased_but_close() -> None:
    """Without the intensity refinement the equiangular fit is sub-pixel but pixel-locked."""
    left, right, gt = synthetic_pair(96, 192, 10.3, 0.0, seed=3)
    res = match(left, right, min_disparity=0, num_disparities=32, preset="default")
    rms = _rms(res.disparity_px, gt, 40)
    assert 0.0 < rms < 0.3


def test_negative_min_disparity_range() -> None:
    left, right, gt = synthetic_pair(80, 160, -4.6, 0.0, seed=5)
    res = DenseMatcher(get_preset("default").replace(gradient_iterations=3)).match(
        left, right, min_disparity=-12, num_disparities=16
    )
    assert _rms(res.disparity_px, gt, 20) < 0.1


def _step_scene(h: int = 100, w: int = 220, d_bg: int = 6, d_fg: int = 18, x0: int = 110):
    """Background at d_bg, a foreground band x >= x0 (left image) at d_fg: the left image has
    an occluded band [x0 - (d_fg - d_bg), x0) whose background is hidden in the right image."""
    cb = texture(h, w + 64, seed=11)
    cf = texture(h, w + 64, seed=12)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    left = np.where(xs >= x0, sample(cf, xs, ys), sample(cb, xs, ys))
    # right pixel xr shows the foreground where xr + d_fg >= x0, else the background
    right = np.where(xs + d_fg >= x0, sample(cf, xs + d_fg, ys), sample(cb, xs + d_bg, ys))
    gt = np.where(xs >= x0, d_fg, d_bg).astype(np.float32)
    return left.astype(np.uint8), right.astype(np.uint8), gt, x0 - (d_fg - d_bg), x0


def test_lr_check_marks_occluded_band_next_to_step() -> None:
    left, right, gt, lo, hi = _step_scene()
    cfg = get_preset("default").replace(fill=False, median=0)
    res = DenseMatcher(cfg).match(left, right, min_disparity=0, num_disparities=32)
    occ = (res.validity & OCCLUDED) != 0
    band = occ[:, lo + 1 : hi - 1]
    outside = occ[:, 40 : lo - 6]
    assert band.mean() > 0.8, f"only {band.mean():.2f} of the occluded band flagged"
    assert outside.mean() < 0.05
    assert np.isnan(res.disparity_px[:, lo + 1 : hi - 1]).mean() > 0.8
    # mismatches are told apart: occluded pixels are not flagged MISMATCH
    assert ((res.validity & MISMATCH) != 0)[:, lo + 1 : hi - 1].mean() < 0.2
    # the foreground and the visible background are right
    ok = np.isfinite(res.disparity_px) & ~occ
    err = np.abs(res.disparity_px - gt)[:, 40:-8][ok[:, 40:-8]]
    assert np.mean(err < 1.0) > 0.97


def test_occlusion_filled_from_background() -> None:
    left, right, _, lo, hi = _step_scene()
    res = match(left, right, min_disparity=0, num_disparities=32, preset="default")
    band = res.disparity_px[:, lo + 1 : hi - 2]
    assert np.isfinite(band).all()
    assert np.mean(np.abs(band - 6.0) < 1.0) > 0.9  # background disparity, not foreground
    filled = (res.validity & FILLED) != 0
    assert filled[:, lo + 1 : hi - 1].mean() > 0.8
    assert ((res.validity & VALID) != 0).all()
    assert (res.confidence[filled] <= 0.1 + 1e-6).all()
    assert 0.0 <= res.confidence.min() and res.confidence.max() <= 1.0
    # the left band without any right pixel for the largest disparities is marked BORDER
    assert ((res.validity & BORDER) != 0)[:, :31].all()
    assert not ((res.validity & BORDER) != 0)[:, 31:].any()


def test_presets_registered_and_lazy_mccnn_presets() -> None:
    names = available_presets()
    for name in ("default", "accurate", "motion", "mccnn-fast", "mccnn-accurate"):
        assert name in names
    assert matcher_module.PRESETS["mccnn-fast"] == "motionstereo.stereo.cost.mccnn:preset_fast"
    register_preset("broken-test", "motionstereo.stereo.cost.no_such_module:preset")
    try:
        with pytest.raises(InputError, match=r"broken-test.*not available"):
            get_preset("broken-test")
        with pytest.raises(InputError, match="broken-test"):
            DenseMatcher("broken-test")
    finally:
        matcher_module.PRESETS.pop("broken-test")
    with pytest.raises(InputError, match="unknown matcher preset"):
        get_preset("nope")


def test_lazy_callable_preset_resolves() -> None:
    register_preset("tiny-test", lambda: MatcherConfig(sgm_paths=4, median=0))
    try:
        assert get_preset("tiny-test").sgm_paths == 4
    finally:
        matcher_module.PRESETS.pop("tiny-test")


def test_feature_cache_computes_each_frame_once() -> None:
    rng = np.random.default_rng(0)
    base = rng.integers(0, 256, (60, 200 + 4 * 6), dtype=np.uint8)
    frames = [np.ascontiguousarray(base[:, 4 * i : 4 * i + 200]) for i in range(7)]
    m = DenseMatcher("motion")
    for i in range(6):
        # frame i+1 is the left image of this pair and the right image of none so far;
        # frame i was the left image of the previous pair
        m.match(
            frames[i + 1],
            frames[i],
            min_disparity=0,
            num_disparities=16,
            left_key=i + 1,
            right_key=i,
        )
    assert m.feature_computations == 7
    m.match(frames[1], frames[0], min_disparity=0, num_disparities=16)  # no keys: no cache
    assert m.feature_computations == 9
    # a key seen with an image of another size is not reused
    m.match(
        frames[6][:30], frames[5][:30], min_disparity=0, num_disparities=16, left_key=6, right_key=5
    )
    assert m.feature_computations == 11


def test_feature_cache_gives_same_result() -> None:
    left, right, _ = synthetic_pair(64, 128, 5.5, 0.0)
    m = DenseMatcher("default")
    a = m.match(left, right, min_disparity=0, num_disparities=16, left_key="L", right_key="R")
    b = m.match(left, right, min_disparity=0, num_disparities=16, left_key="L", right_key="R")
    c = DenseMatcher("default").match(left, right, min_disparity=0, num_disparities=16)
    assert m.feature_computations == 2
    np.testing.assert_array_equal(a.disparity_px, b.disparity_px)
    np.testing.assert_array_equal(a.disparity_px, c.disparity_px)


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["default", "accurate", "motion"])
def test_match_api_colour_and_grey(preset: str) -> None:
    left, right, gt = synthetic_pair(64, 128, 7.2, 0.0, seed=9)
    grey = match(left, right, min_disparity=0, num_disparities=16, preset=preset)
    colour = match(
        np.dstack([left] * 3),
        np.dstack([right] * 3),
        min_disparity=0,
        num_disparities=16,
        preset=preset,
    )
    np.testing.assert_allclose(grey.disparity_px, colour.disparity_px, atol=1e-5)
    assert grey.validity.dtype == np.uint16 and grey.confidence.dtype == np.float32
    assert np.mean(np.abs(grey.disparity_px - gt)[:, 20:] < 0.5) > 0.95


@pytest.mark.slow
def test_adcensus_and_aggregation_config() -> None:
    left, right, gt = synthetic_pair(64, 128, 7.2, 0.0, seed=9)
    cfg = MatcherConfig(
        cost="adcensus",
        aggregation=True,
        agg_iterations=2,
        P1=0.3,
        P2=1.5,
        sgm_paths=8,
        border_cost=0.3,
    )
    res = DenseMatcher(cfg).match(
        np.dstack([left] * 3), np.dstack([right] * 3), min_disparity=0, num_disparities=16
    )
    assert np.mean(np.abs(res.disparity_px - gt)[:, 20:] < 0.5) > 0.95


@pytest.mark.slow
def test_no_sgm_still_matches() -> None:
    left, right, gt = synthetic_pair(64, 128, 7.2, 0.0, seed=9)
    res = DenseMatcher(MatcherConfig(sgm_paths=0, lr_check=False, fill=False)).match(
        left, right, min_disparity=0, num_disparities=16
    )
    assert np.mean(np.abs(res.disparity_px - gt)[8:-8, 20:-8] < 0.5) > 0.9


def test_config_rejects_bad_values() -> None:
    with pytest.raises(InputError, match="sgm_paths"):
        MatcherConfig(sgm_paths=6)
    with pytest.raises(InputError, match="subpixel"):
        MatcherConfig(subpixel="cubic")
    with pytest.raises(InputError, match="unknown matching cost"):
        DenseMatcher(MatcherConfig(cost="nonsense"))
    cfg = get_preset("default")
    assert cfg.replace(P1=3.0).P1 == 3.0 and cfg.P1 != 3.0
    assert cfg.to_dict()["cost_params"]["window"] == [7, 5]


def test_reused_work_buffers_leave_no_trace_between_pairs() -> None:
    # one matcher keeps its cost volume and SGM buffers from pair to pair (and remakes them
    # for another size): every pair must come out as from a fresh matcher
    pairs = [synthetic_pair(96, 192, 10.3, seed=3), synthetic_pair(96, 192, 6.0, 0.02, seed=4),
             synthetic_pair(80, 160, 12.7, seed=5), synthetic_pair(96, 192, 10.3, seed=3)]
    kept = DenseMatcher("motion")
    buffers = []
    for left, right, gt in pairs:
        again = kept.match(left, right, min_disparity=0, num_disparities=32)
        buffers.append(kept._cost_buffer)
        fresh = DenseMatcher("motion").match(left, right, min_disparity=0, num_disparities=32)
        np.testing.assert_array_equal(again.disparity_px, fresh.disparity_px)
        np.testing.assert_array_equal(again.validity, fresh.validity)
        assert _rms(again.disparity_px, gt, margin_x=40) < 0.25
    # the census cost fills the kept volume (its ``out_dtype``); another size remakes it
    assert buffers[0] is buffers[1] and buffers[2] is not buffers[1]
    assert buffers[0].dtype == np.uint8


def test_hamming_volume_out_buffer_is_checked() -> None:
    from motionstereo.stereo.cost.census import hamming_volume

    bits = np.zeros((4, 6), np.uint64)
    with pytest.raises(InputError, match="out must be a C-contiguous uint8 array of shape"):
        hamming_volume(bits, bits, 0, 3, out=np.zeros((4, 6, 2), np.uint8))
    out = np.full((4, 6, 3), 7, np.uint8)
    assert hamming_volume(bits, bits, 0, 3, out=out) is out and out[:, 2:].max() == 0
