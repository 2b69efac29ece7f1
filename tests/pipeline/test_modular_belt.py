"""A plastic modular belt (a grid of openings repeating every pitch, common under fish and
food): the belt looks the same after a travel of any whole number of pitches, so a travel or
a match could lock onto the wrong period. The worst case is a pitch close to the travel of
one frame (20 mm against 20.67: between frames the grid barely seems to move), over a faint
wear texture only (2 % contrast)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from motionstereo.evaluate.reconstruction import evaluate_run
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.textures import modular_belt_image
from motionstereo.synth.truth import load_truth
from tests.helpers.pipeline_runs import read_pairs_csv, run_default

MODULAR = {"kind": "modular", "pitch_mm": [20.0, 12.7], "opening_mm": [8.0, 6.0],
           "opening_depth": 0.6, "feature_mm": 2.0, "contrast": 0.02, "mean": 0.55}


def test_the_modular_grid_repeats_every_pitch_and_only_the_wear_differs() -> None:
    wear = np.full((200, 400), 0.5, np.float32)
    image = modular_belt_image(200, 400, texel_mm=0.5, pitch_mm=(20.0, 12.5),
                               opening_mm=(8.0, 6.0), opening_depth=0.6, wear=wear)
    assert np.allclose(image[:, 40:], image[:, :-40], atol=1e-6)  # 20 mm along
    assert np.allclose(image[25:], image[:-25], atol=1e-6)  # 12.5 mm across
    assert image.min() == pytest.approx(0.2, abs=0.01) and image.max() == pytest.approx(0.5)
    assert 0.1 < np.mean(image < 0.35) < 0.25  # 8 x 6 of 20 x 12.5: 19 % openings


@pytest.mark.slow  # a render and a run: about 15 s on the shared 2 CPUs
def test_a_modular_belt_whose_pitch_is_one_frames_travel(tmp_path: Path) -> None:
    scene = load_scene("lab-sd", {"frames": 10, "camera": {"motion_blur_samples": 1},
                                  "belt": {"texture": MODULAR}})
    clip = render_clip(scene, tmp_path / "clip")
    out = tmp_path / "run"
    summary = run_default(clip / "clip.mp4", clip, out)
    truth = load_truth(clip)
    errors_mm = [float(r["baseline_mm"]) - (truth.belt_mm(int(r["left_frame"]))
                                            - truth.belt_mm(int(r["right_frame"])))
                 for r in read_pairs_csv(out)]
    assert summary["pairs"] >= 6 and summary["unmoved_frames_not_paired"] == 0
    assert np.max(np.abs(errors_mm)) < 0.15  # not a pitch (20 mm) or its travel's remainder
    result = evaluate_run(out, clip, cloud_pairs=0)
    assert result["object_lost_visible"] < 0.03  # 1.0 %, as on lab-sd's noise belt
    assert abs(result["height_error_objects"]["median_mm"]) < 1.0
    assert result["height_error_belt"]["p95_abs_mm"] < 1.0  # no belt matched a period off
