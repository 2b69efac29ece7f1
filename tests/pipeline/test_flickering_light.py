"""Mains-lit conveyors: the light flickers at twice the mains frequency, so a 30 fps camera
sees the brightness change from frame to frame (a global shutter) or bands run down each
frame (a rolling one). Built to break the assumption that a pair's two frames are equally
lit: the belt's painted texture, the test that the belt moved like the belt and the belt's
texture measure all compare grey levels. The census matcher and the band-passed
comparisons do not see a gain: `lab-sd` at 10 % flicker (frame means 61-72 DN) read the
same as steady (median +0.13 / +0.14 mm, p95 4.42 / 4.44 mm, lost 0.84 / 0.84 %) and `sea`
with 7.6 % bands the same within its pair-to-pair noise (docs/results.md, 2026-12-21).
Checked against the renderer's truth.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from motionstereo.evaluate.reconstruction import evaluate_run
from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import make_segmenter_for, run_clip
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry
from motionstereo.video.source import open_source


@pytest.mark.slow
def test_a_flickering_light_leaves_the_heights_as_steady_light_does(tmp_path: Path) -> None:
    clip, out = tmp_path / "clip", tmp_path / "out"
    render_clip(load_scene("lab-sd", {"frames": 8, "camera": {
        "flicker_amplitude": 0.15, "flicker_hz": 100.0, "motion_blur_samples": 1}}), clip)
    means = [float(frame.mean()) for _, frame in open_source(clip / "clip.mp4")]
    assert np.ptp(means) / np.mean(means) > 0.15  # the frames' brightness changes
    geometry = true_belt_geometry(clip)
    summary = run_clip(clip / "clip.mp4", geometry, out, config=PipelineConfig(
        write_clouds=False), segmenter=make_segmenter_for("threshold", geometry))
    assert summary["complete"] and summary["pairs"] >= 4
    assert not any("disagree" in w for w in summary["warnings"]), summary["warnings"]
    scores = evaluate_run(out, clip, cloud_pairs=0)
    heights = scores["height_error_objects"]
    print(f"flicker 15 %: {heights}, lost {scores['object_lost_visible']:.4f}")
    assert abs(heights["median_mm"]) < 1.0 and heights["p95_abs_mm"] < 5.0, heights
    assert scores["object_lost_visible"] < 0.012
