"""A recorder that repeats a capture to fill its constant frame rate (CCTV DVRs do): the
repeat must be named and timed as the capture it repeats, not read as a stop followed by a
dropped frame that pushes every later frame's time one interval late."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import pytest

from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import run_clip
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry


@pytest.mark.slow  # a render and a run: about 12 s on the shared 2 CPUs
def test_a_repeated_capture_is_named_and_keeps_the_clock(tmp_path: Path) -> None:
    clip = render_clip(load_scene("lab-sd", {"frames": 9, "camera": {"motion_blur_samples": 1}}),
                       tmp_path / "clip")
    with open(clip / "truth" / "frames.csv", newline="") as fh:
        truth = list(csv.DictReader(fh))
    capture = cv2.VideoCapture(str(clip / "clip.mp4"))
    frames = [capture.read()[1] for _ in truth]
    folder = tmp_path / "frames"
    folder.mkdir()
    lines = ["file,t_s"]
    for i, row in enumerate(truth):  # frame 4 repeats frame 3; capture 4 is lost
        cv2.imwrite(str(folder / f"{i:06d}.png"), frames[i - 1 if i == 4 else i])
        lines.append(f"{i:06d}.png,{row['t_recorded_s']}")
    (folder / "timestamps.csv").write_text("\n".join(lines) + "\n")
    out = tmp_path / "run"
    summary = run_clip(folder, true_belt_geometry(clip), out,
                       config=PipelineConfig(write_clouds=False))
    with open(out / "frames.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert summary["repeated_frames"] == 1 and summary["dropped_frames"] == 1
    assert rows[4]["note"].startswith("repeats the previous capture")
    assert float(rows[4]["t_s"]) == pytest.approx(float(rows[3]["t_s"]), abs=1e-6)
    assert int(rows[5]["dropped"]) == 1
    for i in (5, 8):  # later frames keep their true times (before: one interval late)
        assert float(rows[i]["t_s"]) == pytest.approx(float(truth[i]["t_true_s"]), abs=1e-4)
    assert any("repeat the previous capture (frame 4;" in w for w in summary["warnings"])
    assert json.loads((out / "summary.json").read_text())["repeated_frames"] == 1
    # the repeat would make the pair of frame 3 again: no pair ends at it, and it says why
    with open(out / "pairs.csv", newline="") as fh:
        left_frames = [int(r["left_frame"]) for r in csv.DictReader(fh)]
    assert 3 in left_frames and 4 not in left_frames
    assert "no pair made" in rows[4]["note"] and summary["unmoved_frames_not_paired"] == 1
