"""A dark box on a plain belt, run with no flags: its length from the belt's own travel.

The belt is the `markers` preset's (plain white, ArUco markers along its edges, so that the
travel is the belt's, exact), at 640x360, with one dark 120 x 90 x 40 mm box on it. Between a
pair's frames the box's top moves 2-3 px further than the belt, and the test of what moves
like the belt band-passes the frames' difference: its coarse Gaussian spread the change of
the box's edge 10-13 px onto the plain belt behind it. That band was left unpainted as
"called belt, did not move like the belt", read the box's height from the plain belt's
ambiguous match, and made the box 133-149 mm long for 120 in every pair, with no warning
(2026-12-22; the same at the belt's edge: 124-144). Now the objects' own differences are
taken out before the band-pass (``moves_like_belt(explained=...)``): 120-127 mm.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from motionstereo.synth import load_scene, render_clip
from tests.helpers.pipeline_runs import run_default

_SD_CAMERA = {"image_size": [640, 360], "focal_px": [500.0, 500.0],
              "principal_point_px": [320.9, 178.65]}


@pytest.mark.slow
def test_a_dark_box_on_a_plain_belt_is_as_long_as_it_is(tmp_path: Path) -> None:
    clip, out = tmp_path / "clip", tmp_path / "out"
    box = {"kind": "box", "size_mm": [120.0, 90.0, 40.0], "position_mm": [-300.0, 40.0],
           "yaw_deg": 10.0, "tint": [0.3, 0.25, 0.2],
           "texture": {"kind": "noise", "feature_mm": 2.5, "contrast": 0.25, "mean": 0.4}}
    render_clip(load_scene("markers", {"frames": 12, "camera": _SD_CAMERA,
                                       "objects": [box]}), clip)
    summary = run_default(clip / "clip.mp4", clip, out)
    assert summary["complete"] and summary["pairs"] >= 8
    assert set(summary["motion_sources"]) == {"markers"}
    objects = list(csv.DictReader(open(out / "objects.csv", newline="")))
    assert len(objects) == summary["pairs"], objects
    for o in objects:
        assert o["whole_in_view"] == "True", o
        # (1 px is 1.5 mm here; the box's top reads 43 mm, 1 px of disparity is 18 mm)
        assert abs(float(o["length_mm"]) - 120.0) < 8.0, o
        assert abs(float(o["width_mm"]) - 90.0) < 7.5, o
        assert abs(float(o["max_height_mm"]) - 40.0) < 7.0, o
    rows = list(csv.DictReader(open(out / "pairs.csv", newline="")))
    assert not any("did not move like the belt" in r["segmentation_check"] for r in rows)
