"""End-to-end on the rendered `sea` clip: white belt, H.264, rolling shutter, dropped frames.

The belt shows no usable texture, so the travel is measured on the fish; the belt-contact
correction must put them back on the belt (issue target: median height error on fish pixels
<= 6 mm with >= 90 % coverage).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import make_segmenter_for, run_clip
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry


@pytest.fixture(scope="module")
def sea_clip(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("sea")
    render_clip(load_scene("sea", {"frames": 26}), folder)
    return folder


def _run(clip: Path, out: Path) -> dict:
    from motionstereo.evaluate.reconstruction import evaluate_run

    geometry = true_belt_geometry(clip)
    rig = json.loads((clip / "truth" / "rig.json").read_text())
    config = PipelineConfig(target_disparity_px=130.0, max_height_mm=120.0,
                            line_time_s=float(rig["line_time_s"]), belt_contact="auto",
                            pair_stride=2, write_clouds=False)
    summary = run_clip(clip / "clip.mp4", geometry, out, config=config,
                       segmenter=make_segmenter_for("threshold", geometry))
    assert summary["complete"] and summary["pairs"] >= 3
    # a plain belt is painted, not matched: its surface is not read, and the summary says so
    surface = summary["belt_surface"]
    assert not surface["measured"] and "painted" in surface["reason"], surface
    return evaluate_run(out, clip, cloud_pairs=0)


@pytest.mark.slow
def test_sea_fish_heights_with_belt_contact(sea_clip: Path, tmp_path: Path) -> None:
    result = _run(sea_clip, tmp_path / "contact")
    fish = result["height_error_objects"]
    assert abs(fish["median_mm"]) <= 6.0
    assert fish["iqr_mm"] < 15.0
    # coverage of the fish pixels that are in view in both frames of their pair (the rest,
    # fish entering the view, have no match and are left invalid)
    assert result["object_coverage_visible"] >= 0.9
    assert result["object_coverage"] >= 0.75
    with open(tmp_path / "contact" / "pairs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    # every pair's baseline was rescaled, downwards (the fish outrun the belt) and by far more
    # than the target: uncorrected, the fish would read about that much too low
    floors = [float(r["belt_contact_mm"]) for r in rows if r["belt_contact_mm"]]
    assert len(floors) == len(rows)
    assert max(floors) < -8.0
    lengths = _whole_fish_lengths(sea_clip, tmp_path / "contact")
    assert len(lengths) >= 2  # fish wholly in view, not touching another
    for oid, (measured, true) in lengths.items():
        # the median over the pairs; measured on the segmenter's margin and counting pixels,
        # fish read 15-18 mm long
        assert abs(float(np.median(measured)) - true) < 5.0, (oid, measured, true)
        # single pairs stray where the segmenter takes a fish's shadow in (a 160 mm fish
        # read 187 mm once at the view's edge); most pairs agree
        assert np.mean(np.abs(np.asarray(measured) - true) < 6.0) >= 0.75, (oid, measured)
    print(f"sea: fish height error median {fish['median_mm']:+.2f} mm, IQR {fish['iqr_mm']:.2f}, "
          f"coverage {result['object_coverage']:.3f} (in view: "
          f"{result['object_coverage_visible']:.3f}), floors {min(floors):.1f}..{max(floors):.1f}")


def _whole_fish_lengths(clip: Path, out: Path) -> dict[int, tuple[list[float], float]]:
    """Per-pair lengths of the fish the run calls wholly in view, apart from others, by
    truth id (and the true length)."""
    import cv2

    from motionstereo.io.products import load_grid
    from motionstereo.synth.truth import load_truth

    truth, grid = load_truth(clip), load_grid(out)
    size = {o["id"]: float(o["size_mm"][0]) for o in truth.objects["objects"]}
    pairs = {r["pair"]: int(r["left_frame"]) for r in csv.DictReader(open(out / "pairs.csv"))}
    found: dict[int, tuple[list[float], float]] = {}
    cut: dict[int, list[float]] = {}
    for row in csv.DictReader(open(out / "objects.csv", newline="")):
        ids = grid.resample(truth.mask(pairs[row["pair"]])).astype(int)
        labels = cv2.imread(str(out / "foreground" / f"{int(row['pair']):06d}.png"),
                            cv2.IMREAD_UNCHANGED)
        region = labels == int(row["track_id"])
        inside = np.unique(ids[region])
        fish = [int(i) for i in inside if 0 < i < 255]
        if len(fish) != 1:
            continue  # belt only, or touching fish (one object for the segmenter)
        if row["whole_in_view"] != "True":
            cut.setdefault(fish[0], []).append(float(row["length_mm"]))
            continue
        found.setdefault(fish[0], ([], size[fish[0]]))[0].append(float(row["length_mm"]))
    # fish 6 (450 mm) enters the view all through this clip: the later frame of a pair sees
    # more of it than the earlier one, and its pixels without a counterpart are invalid
    assert 6 not in found and len(cut.get(6, [])) >= 3
    assert max(cut[6]) < size[6] - 20
    return found


@pytest.mark.slow
def test_sea_through_a_fisheye_lens(tmp_path: Path) -> None:
    # the same footage through an equidistant fisheye: undistortion, belt alignment and
    # rolling-shutter rows all go through the fisheye model
    clip = tmp_path / "clip"
    render_clip(load_scene("sea-fisheye", {"frames": 22}), clip)
    from motionstereo.camera.formats import load_camera

    assert load_camera(clip / "camera.yaml").model == "fisheye"
    result = _run(clip, tmp_path / "out")
    fish = result["height_error_objects"]
    assert abs(fish["median_mm"]) <= 6.0 and fish["iqr_mm"] < 15.0
    assert result["object_coverage_visible"] >= 0.9
    print(f"sea-fisheye: fish height error median {fish['median_mm']:+.2f} mm, IQR "
          f"{fish['iqr_mm']:.2f}, coverage in view {result['object_coverage_visible']:.3f}")
