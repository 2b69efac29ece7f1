"""A plain belt with printed ArUco markers (the `markers` preset), run as a new user runs it:
no flags.

The colour segmenter calls every dark marker an object. Before markers were belt, the
default run measured the travel on those "objects" (no marker dictionary named), and the
belt contact, fitted to the plain belt's noise around them, cut every baseline by 1.1 %. It
wrote 149 objects in 9 pairs, markers read 10-20 mm tall, with no warning about them; with
``--markers DICT_4X4_100`` every marker touched the foreground and was dropped ("0
marker(s) seen in both frames"), with the same result (2026-12-21). Checked against the
renderer's truth: the belt's travel and the pyramid's size.
"""

from __future__ import annotations

import csv
from collections import Counter
from pathlib import Path

import pytest

from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import make_segmenter_for, run_clip
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import load_truth, true_belt_geometry
from tests.helpers.pipeline_runs import run_default

#: (frames, camera, the apex's bound in mm) of the preset as it is and at 640x360: its 27 px
#: markers' regions, grown by the segmenter's margin and the motion blur, reached 4-6 px past
#: the quads along the travel and were taken for objects over them until the quads were
#: grown by 6 px more; the pyramid's apex reads 131-133 mm there, as on `lab-sd`
CAMERAS = {"1280x720": (8, {"motion_blur_samples": 1}, 7.0),
           "640x360": (10, {"image_size": [640, 360], "focal_px": [500.0, 500.0],
                            "principal_point_px": [320.9, 178.65]}, 10.0)}


@pytest.mark.slow
@pytest.mark.parametrize("size", list(CAMERAS))
def test_a_belt_with_markers_is_measured_on_them_and_they_are_no_objects(
        tmp_path: Path, size: str) -> None:
    clip, out = tmp_path / "clip", tmp_path / "out"
    frames, camera, apex_mm = CAMERAS[size]
    render_clip(load_scene("markers", {"frames": frames, "camera": camera}), clip)
    geometry = true_belt_geometry(clip)
    summary = run_clip(clip / "clip.mp4", geometry, out, config=PipelineConfig(
        write_clouds=False), segmenter=make_segmenter_for("threshold", geometry))
    assert summary["complete"] and summary["pairs"] >= 4
    assert summary["belt_markers"] == {"mode": "auto", "dictionary": "DICT_4X4_1000",
                                       "frames_searched": 1, "found_at_frame": 0}
    assert any("belt markers found" in n for n in summary["notes"])
    # every frame's travel is the markers' (none measured on the objects)
    assert set(summary["motion_sources"]) == {"markers"}
    assert not any("riding on it" in w for w in summary["warnings"]), summary["warnings"]
    truth = load_truth(clip)
    rows = list(csv.DictReader(open(out / "pairs.csv", newline="")))
    for r in rows:
        left, right = int(r["left_frame"]), int(r["right_frame"])
        mid = truth.height_mm(left).shape[0] / 2
        true_mm = truth.belt_mm_at_row(left, mid) - truth.belt_mm_at_row(right, mid)
        assert abs(float(r["baseline_mm"]) / true_mm - 1) < 0.002, (r, true_mm)
        assert r["belt_contact_mm"] == ""  # no contact correction: the belt was measured
    # one object per pair, the pyramid (190 x 190 x 140 mm): no marker is one
    objects = list(csv.DictReader(open(out / "objects.csv", newline="")))
    assert Counter(o["pair"] for o in objects) == Counter({r["pair"]: 1 for r in rows})
    whole = [o for o in objects if o["whole_in_view"] == "True"]
    assert whole, objects
    for o in whole:
        assert abs(float(o["length_mm"]) - 190.0) < 4.0, o
        assert abs(float(o["width_mm"]) - 190.0) < 4.0, o
        assert abs(float(o["max_height_mm"]) - 140.0) < apex_mm, o


#: where the small box lies, belt x mm, by its marker: 3.6 mm beside it, or over its edge
BOX_BY_MARKER = {"beside": -140.0, "over its edge": -150.0}


@pytest.mark.slow
@pytest.mark.parametrize("where", list(BOX_BY_MARKER))
def test_a_box_by_a_marker_is_measured_without_it(tmp_path: Path, where: str) -> None:
    """A 60 x 60 x 15 mm box by a marker of the `markers` preset at 640x360. Beside it, the
    segmenter's margin joins the two, so the marker is not used for the travel and its
    pixels were the box's: lengths 85-155 mm for 60 in every pair, and the box's height
    read 84-88 mm where it later touched a second marker, with no warning. Over its edge,
    the marker is not decoded and its visible part was the box's: 69-99 mm (2026-12-22).
    Now the marker beside is belt (it keeps to the belt's motion and no outline encloses
    it), and the hidden one's quad comes from its row, its visible part from its pattern."""
    clip, out = tmp_path / "clip", tmp_path / "out"
    box = {"kind": "box", "size_mm": [60.0, 60.0, 15.0],
           "position_mm": [BOX_BY_MARKER[where], -180.0], "yaw_deg": 0.0,
           "tint": [0.2, 0.2, 0.2],
           "texture": {"kind": "noise", "feature_mm": 2.5, "contrast": 0.25, "mean": 0.4}}
    render_clip(load_scene("markers", {"frames": 12, "camera": CAMERAS["640x360"][1],
                                       "objects": [box]}), clip)
    summary = run_default(clip / "clip.mp4", clip, out)
    assert summary["complete"] and summary["pairs"] >= 8
    assert set(summary["motion_sources"]) == {"markers"}
    objects = list(csv.DictReader(open(out / "objects.csv", newline="")))
    pairs = {o["pair"] for o in objects}
    assert Counter(o["pair"] for o in objects) == Counter({p: 1 for p in pairs}), objects
    assert len(pairs) == summary["pairs"]
    for o in objects:
        assert o["whole_in_view"] == "True", o
        # (60-67 mm until the belt behind it, where its displaced edge's change spread,
        # was painted: 60-65)
        assert abs(float(o["length_mm"]) - 60.0) < 5.5, o
        assert abs(float(o["width_mm"]) - 60.0) < 4.0, o
        assert float(o["outline_length_mm"]) < 70.0, o
        # (1 px of disparity is 18 mm here: the top's highest point reads 15-21 mm, its
        # median 12-12.5)
        assert abs(float(o["max_height_mm"]) - 15.0) < 7.0, o
