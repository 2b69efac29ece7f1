"""Binocular mode on a rendered rig, and its agreement with motion stereo of the same frames."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from motionstereo.evaluate.reconstruction import coincident_fraction


def test_coincident_fraction_of_shifted_clouds() -> None:
    rng = np.random.default_rng(0)
    cloud = rng.uniform(0, 200, (3000, 3))
    near = coincident_fraction(cloud, cloud + [0.0, 0.0, 2.0])
    assert near["a_in_b"] == 1.0 and near["b_in_a"] == 1.0
    far = cloud + [0.0, 0.0, 30.0]
    far[:300] = cloud[:300]  # a tenth of the points coincide
    c = coincident_fraction(far, cloud)
    assert c["a_in_b"] == pytest.approx(0.1, abs=0.03)
    assert coincident_fraction(cloud[:0], cloud)["a_in_b"] == 0.0


@pytest.fixture(scope="module")
def binocular_clip(tmp_path_factory) -> Path:
    from motionstereo.synth import load_scene, render_clip

    folder = tmp_path_factory.mktemp("binocular")
    render_clip(load_scene("binocular", {"frames": 8, "camera": {
        "image_size": [640, 360], "focal_px": [500.0, 500.0],
        "principal_point_px": [320.9, 178.65]}}), folder)
    return folder


def test_binocular_run_is_accurate_and_agrees_with_motion_stereo(
    binocular_clip: Path, tmp_path: Path
) -> None:
    from motionstereo.evaluate.reconstruction import compare_runs, evaluate_run
    from motionstereo.pipeline.binocular import true_rig
    from motionstereo.pipeline.cli_binocular import run_binocular
    from motionstereo.pipeline.run import make_segmenter_for, run_clip
    from motionstereo.synth.truth import true_belt_geometry

    geometry = true_belt_geometry(binocular_clip)
    bino, mono = tmp_path / "bino", tmp_path / "mono"
    run_binocular(binocular_clip / "left.mp4", binocular_clip / "right.mp4",
                  true_rig(binocular_clip), geometry, bino)
    run_clip(binocular_clip / "left.mp4", geometry, mono,
             segmenter=make_segmenter_for("threshold", geometry))
    ev = evaluate_run(bino, binocular_clip, cloud_pairs=2)
    heights = ev["height_error_objects"]
    assert abs(heights["median_mm"]) < 1.5 and ev["object_coverage"] > 0.9
    assert ev["objects"]["1"]["cloud_to_cad_median_mm"] < 2.0
    # each pair measures the pyramid as an object of its own, not lumped with stray blobs
    import csv

    with open(bino / "objects.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    largest = {}
    for r in rows:
        if float(r["volume_mm3"]) > float(largest.get(r["pair"], {"volume_mm3": 0})["volume_mm3"]):
            largest[r["pair"]] = r
    lengths = [float(r["length_mm"]) for r in largest.values()]
    assert len(lengths) >= 3 and abs(np.median(lengths) - 190.0) < 12.0
    both = compare_runs(mono, bino, min_height_mm=10.0)
    assert both["pairs"] >= 3
    # at 640x360 one disparity step is ~18 mm of depth, so 2.5 mm is a tight tolerance
    assert both["mono_in_bino"] > 0.8 and both["bino_in_mono"] > 0.8
    # interpolated pixels are guesses: comparing measurements only agrees better
    raw = compare_runs(mono, bino, min_height_mm=10.0, measured_only=False)
    assert both["mono_in_bino"] > raw["mono_in_bino"] and both["bino_in_mono"] > raw["bino_in_mono"]
