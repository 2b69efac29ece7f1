"""A camera shaken on its mount (a vessel's engine, the sea): each frame lands up to a pixel
off across the belt, so a pair's frames no longer share rows while the matcher searches
along rows only. The measured cross shift must bring them back."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.evaluate.reconstruction import evaluate_run
from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import make_segmenter_for, run_clip
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry
from tests.helpers.frame_folders import spoilt_frames


@pytest.mark.slow  # a render, a run and its evaluation: about 20 s on the shared 2 CPUs
def test_a_shaken_camera_keeps_its_heights(tmp_path: Path) -> None:
    """lab-sd, every frame moved across the belt by a random -1..+1 px. Before: lost 6.9 %
    of the pyramid's pixels, |height error| p95 19.9 mm (0.85 % and 4.65 mm unshaken, 12
    frames); after: 0.90 % and 5.2 mm."""
    clip = render_clip(load_scene("lab-sd", {"frames": 9}), tmp_path / "clip")
    rng = np.random.default_rng(5)

    def shaken(_: int, frame: np.ndarray) -> np.ndarray:
        move = np.float32([[1, 0, 0], [0, 1, rng.uniform(-1.0, 1.0)]])
        return cv2.warpAffine(frame, move, frame.shape[1::-1], flags=cv2.INTER_CUBIC,
                              borderMode=cv2.BORDER_REPLICATE)

    folder = spoilt_frames(clip, tmp_path / "frames", shaken)
    geometry = true_belt_geometry(clip)
    out = tmp_path / "run"
    summary = run_clip(folder, geometry, out, config=PipelineConfig(write_clouds=False),
                       segmenter=make_segmenter_for("threshold", geometry))
    assert summary["pairs"] >= 5
    assert any(w.startswith("the earlier frame of") and "moved back onto the later one's rows"
               in w for w in summary["warnings"]), summary["warnings"]
    scores = evaluate_run(out, clip, force=True)
    errors = scores["height_error_objects"]
    assert scores["object_lost_visible"] < 0.02, scores["object_lost_visible"]
    assert errors["p95_abs_mm"] < 7.0, errors
