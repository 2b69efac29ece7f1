"""Interlaced footage (analogue CCTV, many DVR archives) runs as well as its fields allow.

A frame's odd rows were exposed half an interval after its even rows, when the belt had
moved half a frame's travel on. Read as progressive, lab-sd's pyramid read |height error|
p95 27.7 mm (4.7 mm from the same scene filmed progressive), without a word. The run now
tells the field order from the belt's motion and makes each frame whole at its first
field's instant (each pair woven again once matched, every point moved back by its own
height's travel between the fields); the truth it is scored against is that of the same
scene filmed by a progressive camera, whose frames are taken at those instants.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from motionstereo.evaluate.reconstruction import evaluate_run
from motionstereo.synth import load_scene, render_clip
from tests.helpers.pipeline_runs import run_default

FRAMES = 10


@pytest.mark.slow  # two renders and a run: about 40 s on the shared 2 CPUs
def test_an_interlaced_clip_is_detected_and_made_whole(tmp_path: Path) -> None:
    clips = {}
    for order in ("top-first", None):
        scene = load_scene("lab-sd", {"frames": FRAMES, "camera": {"interlace": order}})
        clips[order] = render_clip(scene, tmp_path / f"clip-{order}")
    out = tmp_path / "run"
    summary = run_default(clips["top-first"] / "clip.mp4", clips["top-first"], out)
    record = summary["video_interlace"]
    assert record["mode"] == "auto" and record["used"] == "top-first"
    assert record["field_ratio"] == pytest.approx(0.5, abs=0.05)
    assert record["field_offset_s"] == pytest.approx(1 / 60, rel=1e-3)
    assert any("interlaced video (top field first, detected)" in n for n in summary["notes"])
    assert summary["pairs"] >= 6
    scores = evaluate_run(out, clips[None], force=True)  # the progressive twin's truth
    errors = scores["height_error_objects"]
    # 12 frames read as progressive: p95 27.7 mm, RMS 16.5 mm; made whole at the belt's
    # travel: 7.4 / 5.3 mm; woven again at the heights: 6.0 / 4.9 mm (progressive footage of
    # the same scene: 4.7 / 4.9 mm). These 10 frames: 7.24 / 5.59 woven once, 5.87 / 5.01
    assert errors["p95_abs_mm"] < 6.6 and errors["rms_mm"] < 5.3
    assert abs(errors["median_mm"]) < 1.0
    with open(out / "objects.csv", newline="") as fh:
        whole = [r for r in csv.DictReader(fh) if r["whole_in_view"] == "True"]
    assert len(whole) >= 2
    lengths = np.array([float(r["length_mm"]) for r in whole])
    widths = np.array([float(r["width_mm"]) for r in whole])
    assert abs(np.median(lengths) - 190.0) < 8.0 and abs(np.median(widths) - 190.0) < 8.0
    # the 140 mm pyramid's top (progressive: 131-137 mm; woven once, one view read 124.9)
    tops = np.array([float(r["max_height_mm"]) for r in whole])
    assert np.all(tops > 128.0) and np.all(tops < 145.0)


@pytest.mark.slow  # two renders and a run at 640x360: about 20 s
def test_interlaced_binocular_clips_are_read_at_their_first_fields(tmp_path: Path) -> None:
    from motionstereo.pipeline.run_binocular import run_binocular
    from motionstereo.synth.truth import true_belt_geometry, true_rig

    camera = {"image_size": [640, 360], "focal_px": [500.0, 500.0],
              "principal_point_px": [320.9, 178.65]}
    clips = {}
    for order in ("top-first", None):
        scene = load_scene("binocular", {"frames": 8, "camera": dict(camera, interlace=order)})
        clips[order] = render_clip(scene, tmp_path / f"clip-{order}")
    clip, out = clips["top-first"], tmp_path / "run"
    summary = run_binocular(clip / "left.mp4", clip / "right.mp4", true_rig(clip),
                            true_belt_geometry(clip), out)
    for side in ("left", "right"):
        record = summary["video_interlace"][side]
        assert record["used"] == "top-first" and record["frames_from"].startswith("the first")
        assert record["field_ratio"] == pytest.approx(0.5, abs=0.05)
    errors = evaluate_run(out, clips[None], force=True)["height_error_objects"]
    # 8 frames: the woven frames read as progressive IQR 9.8 mm; the first fields 5.6 mm;
    # the progressive twin 3.8 mm (one disparity step here is ~18 mm of depth)
    assert errors["iqr_mm"] < 7.0 and abs(errors["median_mm"]) < 2.5
