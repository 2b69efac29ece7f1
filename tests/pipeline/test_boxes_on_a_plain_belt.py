"""Boxes on a plain belt, seen from straight above: no belt texture to measure the travel
on, and the boxes' feet (where their faces meet the belt) hidden under their tops, so the
travel measured on them cannot be corrected to the belt's. The run must say how far to
trust the heights: no pair's heights may be off by more than ``UNCERTAIN_HEIGHT_MM``
unless the warning names it.

Found on the `markers` preset's plain white belt without its markers, two 120 x 90 x 40 mm
boxes at 640x360 (2026-12-22): baselines 2-3.5 % long (uncertain by 0.8-1.5 %), the boxes
31 mm tall, and no warning but "the travel is measured on the objects".
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import UNCERTAIN_HEIGHT_MM, make_segmenter_for, run_clip
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry

BOX = {"kind": "box", "size_mm": [120.0, 90.0, 40.0], "yaw_deg": 10.0,
       "tint": [0.3, 0.25, 0.2],
       "texture": {"kind": "noise", "feature_mm": 2.5, "contrast": 0.25, "mean": 0.4}}


@pytest.mark.slow
def test_heights_a_plain_belt_leaves_uncertain_are_named(tmp_path: Path) -> None:
    clip, out = tmp_path / "clip", tmp_path / "out"
    scene = load_scene("markers", {
        "frames": 10, "belt": {"markers": None},
        "camera": {"image_size": [640, 360], "focal_px": [500.0, 500.0],
                   "principal_point_px": [320.9, 178.65]},
        "objects": [{**BOX, "position_mm": [-300.0, 90.0]},
                    {**BOX, "position_mm": [-300.0, -90.0]}]})
    render_clip(scene, clip)
    geometry = true_belt_geometry(clip)
    summary = run_clip(clip / "clip.mp4", geometry, out, config=PipelineConfig(
        write_clouds=False), segmenter=make_segmenter_for("threshold", geometry))
    assert summary["complete"] and summary["pairs"] >= 5
    assert summary["motion_sources"].get("markers") is None
    warned = [w for w in summary["warnings"] if w.startswith("the heights of")]
    named: set[str] = set()
    if warned:
        listed = warned[0].split("(pair ")[1].split(")")[0]
        named = {p.strip() for p in listed.split(",") if p.strip() != "..."}
    objects = list(csv.DictReader(open(out / "objects.csv", newline="")))
    off = {o["pair"] for o in objects if o["whole_in_view"] == "True"
           and abs(float(o["max_height_mm"]) - 40.0) > UNCERTAIN_HEIGHT_MM}
    # (the warning lists 8 pairs at most, then "...")
    assert off <= named or (len(named) == 8 and "..." in warned[0]), (off, warned)
    assert off, "the boxes read right: this scene no longer tests the warning"
