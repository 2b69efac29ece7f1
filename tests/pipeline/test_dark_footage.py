"""Dark, noisy footage of a textured belt (a night haul under weak light): the belt's texture
is still there, below the sensor noise's local spread. Read as a plain belt, its pairs were
matched painted, and the colour segmenter, which cannot part a dim object from a dim belt,
let the painting flatten two thirds of the pyramid (lost 66 %, measured 110 x 100 mm for
190 x 190, every view "whole"); and the dense belt tracker gave up on most frames, leaving
the travel to keypoints that the bright pyramid pulled 0.5-1 % long."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.evaluate.reconstruction import evaluate_run
from motionstereo.pipeline.foreground import (
    NOISY_OUTLINE_MIN_TEXTURE_TO_NOISE,
    REPEATING_TEXTURE_MIN_DN,
    TEXTURED_BELT_MIN_STD_DN,
    belt_texture_std_dn,
    repeating_texture_dn,
    texture_and_noise_dn,
)
from motionstereo.pipeline.run import noisy_belt_warning
from motionstereo.synth import load_scene, render_clip
from tests.helpers.frame_folders import spoilt_frames
from tests.helpers.pipeline_runs import run_default


def _dark_run(preset: str, frames: int, tmp_path: Path) -> tuple[Path, Path, dict]:
    """``preset`` rendered, then at a quarter of the light with 3 DN of sensor noise (a night
    haul), run by default; returns the clip, the run folder and its summary."""
    clip = render_clip(load_scene(preset, {"frames": frames,
                                           "camera": {"motion_blur_samples": 1}}),
                       tmp_path / "clip")
    rng = np.random.default_rng(3)

    def dark(_: int, frame: np.ndarray) -> np.ndarray:
        dim = frame.astype(np.float32) / 4 + rng.normal(0, 3.0, frame.shape)
        return np.clip(dim, 0, 255).astype(np.uint8)

    out = tmp_path / "run"
    return clip, out, run_default(spoilt_frames(clip, tmp_path / "dark", dark), clip, out)

def test_repeating_texture_tells_texture_under_noise_from_noise() -> None:
    rng = np.random.default_rng(4)
    h, w, travel = 120, 300, 17.3
    texture = cv2.GaussianBlur(rng.normal(0, 9.0, (h, w + 40)), (0, 0), 1.2)
    M = np.array([[1.0, 0.0, travel], [0.0, 1.0, 0.0]])
    right = 40 + texture[:, :w]
    left = cv2.warpAffine(right, M, (w, h), flags=cv2.INTER_CUBIC,
                          borderMode=cv2.BORDER_REFLECT)
    belt = np.ones((h, w), bool)
    belt[:, :24] = False  # no counterpart

    def noisy(image: np.ndarray, sigma: float) -> np.ndarray:
        return np.clip(image + rng.normal(0, sigma, image.shape), 0, 255).astype(np.uint8)

    signal = float(np.std(texture - cv2.GaussianBlur(texture, (0, 0), 3.0)))
    dim_l, dim_r = noisy(left, 3.0), noisy(right, 3.0)
    got = repeating_texture_dn(dim_l, dim_r, travel, belt)
    assert got == pytest.approx(signal, rel=0.15) and got >= REPEATING_TEXTURE_MIN_DN
    # the same noise on a plain belt: a local spread of several DN, nothing repeats
    plain_l, plain_r = noisy(np.full((h, w), 40.0), 3.0), noisy(np.full((h, w), 40.0), 3.0)
    assert belt_texture_std_dn(plain_l, belt) > 2.0
    assert repeating_texture_dn(plain_l, plain_r, travel, belt) < 0.3 * REPEATING_TEXTURE_MIN_DN
    # at the wrong travel the belt's texture does not repeat either
    assert repeating_texture_dn(dim_l, dim_r, travel + 3.0, belt) < REPEATING_TEXTURE_MIN_DN


def test_the_sensor_noise_is_what_the_fine_detail_holds_beyond_the_repeating_texture(
        ) -> None:
    rng = np.random.default_rng(5)
    h, w, travel = 120, 300, 17.3
    texture = cv2.GaussianBlur(rng.normal(0, 30.0, (h, w + 40)), (0, 0), 1.2)
    M = np.array([[1.0, 0.0, travel], [0.0, 1.0, 0.0]])
    right = 100 + texture[:, :w]
    left = cv2.warpAffine(right, M, (w, h), flags=cv2.INTER_CUBIC,
                          borderMode=cv2.BORDER_REFLECT)
    belt = np.ones((h, w), bool)
    belt[:, :24] = False
    pairs = []
    for sigma in (1.0, 5.0, 8.0):
        dim_l, dim_r = (np.clip(im + rng.normal(0, sigma, im.shape), 0, 255).astype(np.uint8)
                        for im in (left, right))
        got_texture, got_noise = texture_and_noise_dn(dim_l, dim_r, travel, belt)
        assert got_texture == pytest.approx(repeating_texture_dn(dim_l, dim_r, travel, belt))
        # (what does not repeat: the noise, and the warps' interpolation, 1.7 DN here)
        assert got_noise == pytest.approx(math.hypot(sigma, 1.7), rel=0.2)
        pairs.append((got_texture, got_noise))
    # the texture whatever the noise (about 5 DN of fine detail)
    assert [t for t, _ in pairs] == pytest.approx([pairs[0][0]] * 3, rel=0.15)
    # the noise a fifth of the texture: no warning; about it: outlines may be inflated
    assert noisy_belt_warning(pairs[:1]) == "" and noisy_belt_warning([]) == ""
    warning = noisy_belt_warning(pairs[1:])
    assert "sensor noise" in warning and "read long" in warning


@pytest.mark.slow  # a render and a run: about 15 s on the shared 2 CPUs
def test_a_dark_noisy_clip_of_a_textured_belt_is_matched_by_its_geometry(
        tmp_path: Path) -> None:
    clip, out, summary = _dark_run("lab-sd", 12, tmp_path)
    record = summary["foreground"]
    assert record["belt_texture_dn"]["median"] < TEXTURED_BELT_MIN_STD_DN  # reads plain
    assert record["pairs_by_mode"] == {"geometry": summary["pairs"]}
    assert record["pairs_textured_by_repeating_texture"] == summary["pairs"]
    assert "repeats from frame to frame" in record["reason"]
    assert summary["pairs_with_regions_below_belt"] == 0  # the noise never reads as sunk
    result = evaluate_run(out, clip, cloud_pairs=0, force=True)  # its frames, darkened
    # painted: 0.66; matched by geometry with the keypoints' travel (the dense tracker's
    # robust steps did not settle to 1e-4 px in the noise): 0.087, median -4.7 mm
    assert result["object_lost_visible"] < 0.05
    assert abs(result["height_error_objects"]["median_mm"]) < 1.5
    assert summary["motion_sources"].get("phase", 0) >= 8  # of 11 frames
    with open(out / "objects.csv", newline="") as fh:
        whole = [r for r in csv.DictReader(fh) if r["whole_in_view"] == "True"]
    assert whole  # the 190 x 190 x 132 mm pyramid, whole in the later pairs
    for row in whole:
        assert float(row["length_mm"]) > 165 and float(row["width_mm"]) > 160
        assert float(row["max_height_mm"]) > 115


@pytest.mark.slow  # a render of 10 SD frames and a run: about 20 s on the shared 2 CPUs
def test_a_dark_noisy_clip_keeps_the_outlines_at_the_objects(tmp_path: Path) -> None:
    """mixed-grey-sd at a quarter of the light with 3 DN of noise: the noise let the heights
    grow a few pixels onto the belt beside the 220 x 140 x 70 mm box, and the rim test, its
    margin the belt's own difference (the noise's mean), proved little of it belt: the box
    read 272 mm long in pairs 2 and 3 (the others 235-242, as clean)."""
    _, out, summary = _dark_run("mixed-grey-sd", 10, tmp_path)
    record = summary["foreground"]
    assert record["pairs_textured_by_repeating_texture"] == summary["pairs"]
    # its texture stands 1.8 times above the noise: outlines the rim test can clear
    assert record["noisy_belt"]["texture_to_noise"]["median"] > NOISY_OUTLINE_MIN_TEXTURE_TO_NOISE
    assert not record["noisy_belt"]["outlines_may_be_inflated"]
    assert not any(w.startswith("the belt's texture repeats at only") for w in
                   summary["warnings"])
    # but its frames are imprecise, and the run says so: the belt's own heights scatter
    # about twice as much as on the clean clip (0.087 px against 0.035)
    assert summary["belt_noise"]["median_px"] > 0.07
    assert any(w.startswith("the frames match imprecisely") for w in summary["warnings"])
    with open(out / "objects.csv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["whole_in_view"] == "True"]
    boxes = [r for r in rows if float(r["max_height_mm"]) > 60]  # the box (70 mm)
    assert len(boxes) >= 5
    for row in boxes:
        # 235-241 x 147-149 mm around all of its points; where 95 % of them stand under its
        # flat top, the top projected down (measure.top_points): 220.7-222.9 x 137.8-140.1
        # in 4 of the 6 views (truth 220 x 140)
        assert 218 < float(row["length_mm"]) < 245 and 136 < float(row["width_mm"]) < 156
