"""An object hanging over the belt's edge (a fish's tail past the side of the belt): its
part beyond the belt is not measured, so the run must not call it whole."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import run_clip
from motionstereo.reconstruct.measure import never_whole_warning
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry

TEXTURE = {"kind": "noise", "feature_mm": 2.0, "contrast": 0.3, "mean": 0.6}


@pytest.mark.slow  # a render and a run: about 10 s on the shared 2 CPUs
def test_an_object_over_the_belts_edge_is_not_whole(tmp_path: Path) -> None:
    """lab-sd's belt is 440 mm wide (edges at y = +/-220 mm). A 120 x 100 x 50 mm box at
    y = 200 mm hangs 30 mm past one edge; the same box at y = -120 mm lies on the belt. The
    part past the edge is left unmeasured (its points do not lie over the belt), which cut
    the first box to 84-87 mm wide while every pair called it whole; now every pair says it
    is not, and the box on the belt stays whole."""
    box = {"kind": "box", "size_mm": [120.0, 100.0, 50.0], "tint": [0.9, 0.6, 0.4],
           "texture": TEXTURE}
    clip = render_clip(load_scene("lab-sd", {
        "frames": 5, "camera": {"motion_blur_samples": 1},
        "objects": [{**box, "position_mm": [-50.0, 200.0]},
                    {**box, "position_mm": [-50.0, -120.0]}]}), tmp_path / "clip")
    out = tmp_path / "run"
    summary = run_clip(clip / "clip.mp4", true_belt_geometry(clip), out,
                       config=PipelineConfig(write_clouds=False, max_height_mm=150.0))
    assert summary["pairs"] >= 2
    with open(out / "objects.csv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if float(r["max_height_mm"]) > 30.0]
    over = [r for r in rows if float(r["centroid_y_mm"]) > 100.0]
    on = [r for r in rows if float(r["centroid_y_mm"]) < -60.0]
    assert len(over) == len(on) == summary["pairs"], rows
    for r in over:  # cut, or measured whole (then its true width)
        assert r["whole_in_view"] == "False" or abs(float(r["width_mm"]) - 100.0) < 6.0, r
    for r in on:
        assert r["whole_in_view"] == "True", r
        assert abs(float(r["max_height_mm"]) - 50.0) < 5.0, r
    (warned,) = [w for w in summary["warnings"] if "seen whole in none" in w]
    assert "1 object(s)" in warned and f"track {over[0]['track_id']})" in warned


def test_never_whole_warning_names_the_objects_cut_in_every_pair() -> None:
    def obj(track: int, whole: bool) -> dict:
        return {"track_id": track, "whole_in_view": whole}

    records = [{"objects": [obj(1, False), obj(2, False)]},
               {"objects": [obj(1, True), obj(2, False), obj(3, False)]},
               {"objects": []}]
    warned = never_whole_warning(records)
    assert warned is not None and warned.startswith("2 object(s) (track 2, 3)")
    assert never_whole_warning(records[1:2] + [{"objects": [obj(2, True), obj(3, True)]}]) \
        is None
    assert never_whole_warning([]) is None
