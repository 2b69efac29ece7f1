"""Zbontar & LeCun's SGM penalty rule, their thresholded blur, and the matcher options that
use them (``sgm_rule``, ``agg_after_iterations``, ``blur_sigma``)."""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.stereo import DenseMatcher, MatcherConfig
from motionstereo.stereo.cost import make_cost
from motionstereo.stereo.sgm import sgm
from motionstereo.stereo.zbontar import normalized_guide, sgm_zbontar, threshold_blur
from tests.helpers.stereo_pairs import synthetic_pair


def _reference(C, gl, gr, min_d, paths, P1, P2, tau, Q1, Q2, V) -> np.ndarray:
    """Plain-Python SGM with the two-image rule, path by path, for tiny volumes."""
    H, W, D = C.shape
    dirs = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, 1), (1, -1), (-1, -1)][:paths]
    S = np.zeros((H, W, D))
    for dx, dy in dirs:
        L = np.zeros((H, W, D))
        for y in range(H) if dy >= 0 else range(H - 1, -1, -1):
            for x in range(W) if dx >= 0 else range(W - 1, -1, -1):
                yp, xp = y - dy, x - dx
                if not (0 <= yp < H and 0 <= xp < W):
                    L[y, x] = C[y, x]
                    continue
                prev = L[yp, xp]
                d1 = abs(gl[y, x] - gl[yp, xp])
                for k in range(D):
                    xr = x - (min_d + k)
                    inside = 0 <= xr < W and 0 <= xr - dx < W
                    d2 = abs(gr[y, xr] - gr[yp, xr - dx]) if inside else 10.0
                    if d1 < tau and d2 < tau:
                        q = 1.0
                    elif d1 >= tau and d2 >= tau:
                        q = Q2
                    else:
                        q = Q1
                    p1 = P1 / q / (V if dx == 0 else 1.0)
                    best = min(prev[k], prev.min() + P2 / q)
                    if k > 0:
                        best = min(best, prev[k - 1] + p1)
                    if k < D - 1:
                        best = min(best, prev[k + 1] + p1)
                    L[y, x, k] = C[y, x, k] + best - prev.min()
        S += L
    return S


@pytest.mark.parametrize("paths", [4, 8])
@pytest.mark.parametrize("min_d", [0, -2])
def test_sgm_zbontar_equals_reference(paths: int, min_d: int) -> None:
    rng = np.random.default_rng(paths - min_d)
    C = rng.uniform(0, 2, (6, 9, 5)).astype(np.float32)
    gl = rng.normal(size=(6, 9)).astype(np.float32)
    gr = rng.normal(size=(6, 9)).astype(np.float32)
    args = (paths, 0.3, 2.5, 0.8, 2.0, 4.0, 1.5)
    S = sgm_zbontar(C, gl, gr, min_d, paths=paths, P1=0.3, P2=2.5, tau=0.8, Q1=2.0, Q2=4.0, V=1.5)
    ref = _reference(C, gl, gr, min_d, *args)
    np.testing.assert_allclose(S, ref, rtol=1e-5, atol=1e-5)
    # the rule really depends on both images: another right guide changes the result
    S2 = sgm_zbontar(C, gl, gl, min_d, paths=paths, P1=0.3, P2=2.5, tau=0.8, Q1=2.0, Q2=4.0)
    assert not np.allclose(S, S2)


@pytest.mark.parametrize("paths", [4, 8])
def test_sgm_zbontar_without_steps_is_plain_sgm(paths: int) -> None:
    rng = np.random.default_rng(3)
    C = rng.uniform(0, 2, (7, 10, 6)).astype(np.float32)
    gray = rng.integers(0, 256, (7, 10)).astype(np.uint8)
    g = gray.astype(np.float32)
    # every step below tau (out-of-image right pixels count as a step of 10: tau above it)
    S = sgm_zbontar(C, g, g, 0, paths=paths, P1=0.4, P2=5.0, tau=1e3, V=1.0)
    np.testing.assert_allclose(S, sgm(C, gray, paths=paths, P1=0.4, P2=5.0), rtol=1e-5)


def test_sgm_zbontar_rejects_bad_arguments() -> None:
    C = np.zeros((4, 5, 3), np.float32)
    g = np.zeros((4, 5), np.float32)
    with pytest.raises(InputError, match="differ in size"):
        sgm_zbontar(C, g[:, :-1], g, 0)
    with pytest.raises(InputError, match="paths"):
        sgm_zbontar(C, g, g, 0, paths=6)
    with pytest.raises(InputError, match="P1"):
        sgm_zbontar(C, g, g, 0, P1=3.0, P2=1.0)
    with pytest.raises(InputError, match="Q1"):
        sgm_zbontar(C, g, g, 0, Q1=0.5)


def test_normalized_guide() -> None:
    img = np.random.default_rng(0).integers(0, 256, (20, 30, 3)).astype(np.uint8)
    g = normalized_guide(img)
    assert g.shape == (20, 30) and g.dtype == np.float32
    assert abs(float(g.mean())) < 1e-5 and abs(float(g.std()) - 1.0) < 1e-4
    np.testing.assert_array_equal(normalized_guide(np.full((4, 4), 7, np.uint8)), 0.0)


def test_threshold_blur_keeps_steps_and_smooths_surfaces() -> None:
    rng = np.random.default_rng(1)
    d = np.where(np.arange(40)[None, :] < 20, 5.0, 12.0) * np.ones((30, 1))
    noisy = (d + rng.uniform(-0.5, 0.5, d.shape)).astype(np.float32)
    noisy[3, 4] = np.nan
    out = threshold_blur(noisy, sigma=2.0, threshold=2.0)
    assert np.isnan(out[3, 4]) and np.isfinite(out).sum() == out.size - 1
    ok = np.isfinite(out)
    # the 7-px step stays sharp (no value between the two surfaces), the noise shrinks
    assert np.all((np.abs(out[ok] - 5) < 0.6) | (np.abs(out[ok] - 12) < 0.6))
    assert np.nanstd(out - d) < 0.5 * np.nanstd(noisy - d)
    flat = np.full((9, 9), 3.25, np.float32)
    np.testing.assert_allclose(threshold_blur(flat, sigma=6.0), 3.25, rtol=1e-6)
    with pytest.raises(InputError, match="sigma"):
        threshold_blur(flat, sigma=0.0)
    with pytest.raises(InputError, match="2-D"):
        threshold_blur(flat[None], sigma=1.0)


def _census(**kw: object) -> MatcherConfig:
    params: dict[str, object] = {"sgm_paths": 4, "P1": 12.0, "P2": 80.0, **kw}
    return MatcherConfig(cost="census", cost_params={"window": (7, 5)}, **params)


@pytest.mark.slow
def test_matcher_options_default_off_and_equivalences() -> None:
    cfg = MatcherConfig()
    assert cfg.sgm_rule == "hirschmuller" and cfg.agg_after_iterations == 0
    assert cfg.blur_sigma == 0.0
    left, right, gt = synthetic_pair(48, 96, 6.0, 0.0, seed=2)
    plain = DenseMatcher(_census()).match(left, right, min_disparity=0, num_disparities=16)
    # the Zbontar rule with no step ever reaching tau is Hirschmüller's with constant P2
    zb = DenseMatcher(_census(sgm_rule="zbontar", sgm_tau=1e3, sgm_v=1.0)).match(
        left, right, min_disparity=0, num_disparities=16
    )
    np.testing.assert_allclose(zb.disparity_px, plain.disparity_px, atol=1e-4)
    # with real steps it still finds the disparity, and the other stages run and keep it
    full = _census(sgm_rule="zbontar", P1=24.0, P2=160.0, sgm_tau=0.1, agg_after_iterations=2,
                   blur_sigma=2.0)
    res = DenseMatcher(full).match(left, right, min_disparity=0, num_disparities=16)
    inner = np.s_[6:-6, 22:-6]
    assert np.mean(np.abs(res.disparity_px[inner] - gt[inner]) < 0.5) > 0.98
    assert set(res.timings_s) >= {"sgm", "refine"}
    # Hirschmüller's rule with aggregation after SGM takes the unfused SGM + WTA path
    agg = DenseMatcher(_census(agg_after_iterations=1)).match(
        left, right, min_disparity=0, num_disparities=16
    )
    assert np.mean(np.abs(agg.disparity_px[inner] - gt[inner]) < 0.5) > 0.98


def test_matcher_rejects_bad_new_options() -> None:
    with pytest.raises(InputError, match="sgm_rule"):
        MatcherConfig(sgm_rule="mine")
    with pytest.raises(InputError, match="agg_after_iterations"):
        MatcherConfig(agg_after_iterations=-1)
    with pytest.raises(InputError, match="blur_sigma"):
        MatcherConfig(blur_sigma=-1.0)


def test_mccnn_cost_guide_is_used_by_the_zbontar_rule() -> None:
    pytest.importorskip("torch")
    pytest.importorskip("mc_cnn")
    cost = make_cost("mccnn", architecture="fast", device="cpu", backend="torch")
    img = np.random.default_rng(4).integers(0, 256, (12, 16, 3)).astype(np.uint8)
    np.testing.assert_allclose(cost.guide_image(img), normalized_guide(img), atol=0.02)
