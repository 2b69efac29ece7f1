"""End-to-end motion stereo on rendered clips, scored against their ground truth."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.io.products import read_validity
from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import make_segmenter_for, run_clip
from motionstereo.stereo.result import SMOOTHED, VALID
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import load_truth, true_belt_geometry
from tests.helpers.pipeline_runs import read_pairs_csv


@pytest.fixture(scope="module")
def lab_sd_clip(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("lab-sd")
    render_clip(load_scene("lab-sd", {"frames": 14}), folder)
    return folder




@pytest.fixture(scope="module")
def lab_sd_run(lab_sd_clip: Path, tmp_path_factory) -> tuple[Path, dict]:
    geometry = true_belt_geometry(lab_sd_clip)
    out = tmp_path_factory.mktemp("lab-sd-run") / "run"
    summary = run_clip(lab_sd_clip / "clip.mp4", geometry, out,
                       segmenter=make_segmenter_for("threshold", geometry))
    return out, summary


@pytest.mark.slow
def test_lab_sd_reconstruction_is_accurate(lab_sd_clip: Path, lab_sd_run) -> None:
    from motionstereo.evaluate.reconstruction import evaluate_run

    out, summary = lab_sd_run
    assert summary["complete"] and summary["pairs"] == 11  # 14 frames, 3 frames per baseline
    truth = load_truth(lab_sd_clip)
    baseline_errors_mm = []
    for row in read_pairs_csv(out):
        true_baseline = truth.belt_mm(int(row["left_frame"])) - truth.belt_mm(
            int(row["right_frame"]))
        baseline_errors_mm.append(float(row["baseline_mm"]) - true_baseline)
    # each baseline sums 3 frame travels at 0.67 px/mm: 0.1 mm is 0.067 px, about 0.04 px
    # per frame, inside the 0.05 px RMS the belt-motion stage must meet; the RMS over the
    # pairs must be tighter still
    assert np.max(np.abs(baseline_errors_mm)) < 0.1
    assert float(np.sqrt(np.mean(np.square(baseline_errors_mm)))) < 0.04
    result = evaluate_run(out, lab_sd_clip)
    objects = result["height_error_objects"]
    assert abs(objects["median_mm"]) < 1.0
    assert objects["iqr_mm"] < 4.0
    # object pixels outside the right frame's view (the pyramid entering) have no match:
    # they are left invalid, not given whatever the matcher found (p95 was 17 mm with them)
    assert objects["p95_abs_mm"] < 8.0 and objects["rms_mm"] < 8.0
    assert result["object_coverage_visible"] > 0.98
    assert 0.85 < result["object_coverage"] < result["object_coverage_visible"]
    pyramid = result["objects"]["1"]
    assert pyramid["cloud_to_cad_median_mm"] < 1.5  # lab-sd target: 3.5 mm
    length, width, height = pyramid["bbox_mm"]
    assert abs(length - 190) < 6 and abs(width - 190) < 6 and abs(height - 140) < 10
    # its points > 5 mm against the truth's (issue 13's measure): the noisy foot's highest
    # pixels set it (+4.9 / +2.9 mm) until the low faces were read as surfaces (+3.2 / +1.8)
    box_error_mm = pyramid["bbox_5mm_error_mm"]
    assert 0 < box_error_mm[0] < 4.0 and 0 < box_error_mm[1] < 2.5
    # products: layout, units, readable clouds
    name = "000005"  # the pyramid wholly in view
    # the low faces given their fitted surface's values say so: on the pyramid's foot only
    # (labelled, measured, read at most 20 mm up: the fit's band; its value within the fit's
    # 0.22 px of residual, about 2 mm)
    heights = np.load(out / "height_mm" / f"{name}.npy")
    validity = read_validity(out, 5, heights.shape)
    assert validity is not None
    smoothed = (validity & SMOOTHED) != 0
    labels = cv2.imread(str(out / "foreground" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
    assert smoothed.sum() > 200 and np.all(labels[smoothed] > 0)
    assert np.all(validity[smoothed] & VALID) and np.all(heights[smoothed] < 23.0)
    for rel in (f"height_mm/{name}.npy", f"height_mm/{name}.png", f"depth_mm/{name}.npy",
                f"clouds/{name}.ply", f"confidence/{name}.png", "objects.csv", "summary.json"):
        assert (out / rel).is_file(), rel
    from motionstereo.io.ply import read_ply
    from motionstereo.pipeline.products import decode_height_png

    cloud = read_ply(out / "clouds" / f"{name}.ply")
    assert cloud["xyz_mm"].shape[0] > 1000 and np.nanmax(cloud["xyz_mm"][:, 2]) > 100
    h_npy = np.load(out / "height_mm" / f"{name}.npy")
    h_png = decode_height_png(out / "height_mm" / f"{name}.png")
    ok = np.isfinite(h_npy)
    np.testing.assert_allclose(h_png[ok], h_npy[ok], atol=0.051)
    with open(out / "objects.csv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if float(r["max_height_mm"]) > 100]
    assert rows, "the pyramid is measured"
    assert np.median([float(r["max_height_mm"]) for r in rows]) == pytest.approx(140, abs=10)


@pytest.mark.slow
def test_object_model_fused_over_the_pairs_matches_the_cad(lab_sd_clip: Path,
                                                           lab_sd_run) -> None:
    from motionstereo.evaluate.reconstruction import (
        evaluate_models,
        model_offset_to_belt0_mm,
        points_to_cad,
    )
    from motionstereo.reconstruct.model_files import _read_pair, _read_run, build_object_models
    from motionstereo.reconstruct.models import Observation, fuse_observations
    from motionstereo.segment.base import label_cores
    from motionstereo.synth.truth import load_truth

    out, _ = lab_sd_run
    result = build_object_models(out, azimuths_deg=(0, 180), elevations_deg=(45,),
                                 view_size_px=128)
    assert not result["skipped"]
    (track,) = [t for t in result["tracks"] if t["model"]]
    # pairs 0-3 see the pyramid entering: the earlier frame shows part of it only (the
    # truth's footprint reaches the raw frame's edge), so they are not whole views; from
    # pair 4 on both frames show it whole (14 pixels at its trailing rim in pair 4, matched
    # far above their neighbours beyond the earlier frame's edge, once called it cut)
    truth = load_truth(lab_sd_clip)
    seen_whole = [all(np.flatnonzero(truth.height_mm(int(r[f])).max(axis=0) > 0)[0] > 0
                      for f in ("left_frame", "right_frame"))
                  for r in read_pairs_csv(out)]
    assert seen_whole == [False] * 4 + [True] * 7
    assert track["pairs"] == 11 and track["whole_views"] == sum(seen_whole)
    # measurements: the pyramid is 190 x 190 x 140 mm, 1.685 litres
    assert track["length_mm"] == pytest.approx(190, abs=12)
    assert track["model_length_mm"] == pytest.approx(190, abs=10)
    assert track["model_width_mm"] == pytest.approx(190, abs=10)
    assert track["model_height_mm"] == pytest.approx(140, abs=12)  # SD rounds the apex
    assert track["model_volume_mm3"] == pytest.approx(190 * 190 * 140 / 3, rel=0.06)
    with open(out / "tracks.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["track_id"]) for r in rows] == [t["track_id"] for t in result["tracks"]]
    # the model against the CAD mesh: accurate, and more complete than the best single pair
    score = evaluate_models(out, lab_sd_clip)[str(track["track_id"])]
    assert score["object"] == 1 and score["median_mm"] < 1.2 and score["max_mm"] < 20
    # above 0.9 on main (307402c); 0.895 since the rim test (foreground.belt_consistent_rim)
    # takes part of the pyramid's lowest band out of its outlines, so out of the model: at
    # SD its base is no steeper than a pyramid's side and looks alike at the travel (not
    # fixed, docs/results.md 2026-12-21)
    assert score["completeness"] > 0.88
    records, positions, grid, margin_px = _read_run(out)
    assert margin_px == 3  # the threshold segmenter's margin, recorded by the run
    truth = load_truth(lab_sd_clip)
    meta = {o["id"]: o for o in truth.objects["objects"]}[1]
    offset = model_offset_to_belt0_mm(out, lab_sd_clip)
    single = []
    for rec in records[4:]:  # pairs that see the whole pyramid
        arrays = _read_pair(out, int(rec["pair"]), grid, True)
        # the points the model takes: the objects' own outlines, without the margin
        sel = (label_cores(arrays["labels"], margin_px) == track["track_id"]) & arrays["valid"]
        obs = Observation(int(rec["pair"]), arrays["xyz"][sel], arrays["rgb"][sel],
                          arrays["confidence"][sel], positions[int(rec["left_frame"])])
        one = fuse_observations(1, [obs], voxel_mm=1.0)
        pts = one.xyz_mm + one.origin_belt_mm + offset
        single.append(points_to_cad(pts, meta, lab_sd_clip / "truth" / "objects" /
                                    meta["mesh"])["completeness"])
    assert score["completeness"] > max(single) + 0.05
    # views: RGBA images with the object in the middle and a transparent background
    assert len(track["views"]) == 2
    view = cv2.imread(str(out / track["views"][0]), cv2.IMREAD_UNCHANGED)
    assert view.shape == (128, 128, 4)
    alpha = view[..., 3] > 0
    assert 0.1 < alpha.mean() < 0.8 and alpha[64, 64] and not alpha[0, 0]
    # finished work is skipped; other settings redo it
    assert build_object_models(out, azimuths_deg=(0, 180), elevations_deg=(45,),
                               view_size_px=128)["skipped"]
    redo = build_object_models(out, min_views=2, render=False)
    assert not redo["skipped"] and not (out / "views").exists()  # no stale views left
    assert [t["track_id"] for t in redo["tracks"] if t["model"]] == [track["track_id"]]
    assert (out / track["model"]).is_file()


def test_object_models_need_a_finished_monocular_run(lab_sd_run, tmp_path: Path) -> None:
    import shutil

    from motionstereo.reconstruct.model_files import build_object_models

    out, _ = lab_sd_run
    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    (copy / "frames.csv").unlink()
    with pytest.raises(InputError, match=r"frames\.csv"):
        build_object_models(copy)
    (copy / "summary.json").unlink()
    with pytest.raises(InputError, match="incomplete"):
        build_object_models(copy)
    with pytest.raises(InputError, match="not found"):
        build_object_models(tmp_path / "nowhere")
    # bad settings fail before anything of the earlier result is touched
    models_before = sorted(p.name for p in (out / "models").glob("*"))
    with pytest.raises(InputError, match="voxel_mm"):
        build_object_models(out, voxel_mm=0.0)
    with pytest.raises(InputError, match="elevation"):
        build_object_models(out, elevations_deg=(120.0,))
    assert sorted(p.name for p in (out / "models").glob("*")) == models_before


@pytest.mark.slow
def test_resume_skips_finishedread_pairs_csv(lab_sd_clip: Path, tmp_path: Path) -> None:
    geometry = true_belt_geometry(lab_sd_clip)
    out = tmp_path / "run"
    config = PipelineConfig(max_pairs=2, write_clouds=False)
    first = run_clip(lab_sd_clip / "clip.mp4", geometry, out, config=config)
    assert first["pairs_matched_this_run"] == 2
    again = run_clip(lab_sd_clip / "clip.mp4", geometry, out, config=config)
    assert again["pairs_matched_this_run"] == 0 and again["pairs"] == 2
    # other settings: nothing of the earlier run is kept
    other = PipelineConfig(max_pairs=2, write_clouds=False, max_height_mm=150.0)
    redone = run_clip(lab_sd_clip / "clip.mp4", geometry, out, config=other)
    assert redone["pairs_matched_this_run"] == 2
    # a run made by a version whose products differ (here: one that did not record its
    # products version) is redone too: its pair records hold measurements made another way
    import json

    settings_path = out / "run_settings.json"
    settings = json.loads(settings_path.read_text())
    assert settings["products_version"] >= 2 and settings["segmentation_margin_px"] == 0
    del settings["products_version"]
    settings_path.write_text(json.dumps(settings))
    older = run_clip(lab_sd_clip / "clip.mp4", geometry, out, config=other)
    assert older["pairs_matched_this_run"] == 2


@pytest.mark.slow
def test_pair_straddling_a_dropped_frame_uses_the_measured_travel(tmp_path: Path) -> None:
    scene = load_scene("lab-sd", {"frames": 10, "seed": 3, "recorder": {
        "drop_probability": 0.3, "rewrite_timestamps": True, "max_burst": 1}})
    clip = render_clip(scene, tmp_path / "clip")
    truth = load_truth(clip)
    assert truth.frames["dropped_before"].sum() >= 1
    geometry = true_belt_geometry(clip)
    out = tmp_path / "run"
    summary = run_clip(clip / "clip.mp4", geometry, out, config=PipelineConfig(
        write_clouds=False))
    rows = read_pairs_csv(out)
    assert rows
    straddling = 0
    for row in rows:
        lf, rf = int(row["left_frame"]), int(row["right_frame"])
        dropped = truth.frames["dropped_before"][rf + 1 : lf + 1].sum()
        straddling += dropped > 0
        true_baseline = truth.belt_mm(lf) - truth.belt_mm(rf)
        assert float(row["baseline_mm"]) == pytest.approx(true_baseline, abs=0.05)
    assert straddling >= 1
    assert summary["dropped_frames"] == int(truth.frames["dropped_before"].sum())


@pytest.mark.slow
def test_stopped_belt_emits_no_pair_and_says_why(tmp_path: Path) -> None:
    scene = load_scene("lab-sd", {"frames": 6, "belt": {"speed": {
        "profile": "constant", "speed_mm_s": 0.0}}})
    clip = render_clip(scene, tmp_path / "clip")
    geometry = true_belt_geometry(clip)
    summary = run_clip(clip / "clip.mp4", geometry, tmp_path / "run")
    assert summary["pairs"] == 0 and summary["complete"]
    assert any("stopped" in note for note in summary["notes"])
    assert summary["stopped_frames"] == 5


@pytest.mark.slow
def test_bad_inputs_fail_clearly(lab_sd_clip: Path, tmp_path: Path) -> None:
    from motionstereo.belt.geometry import load_belt, save_belt
    from motionstereo.camera.formats import load_camera
    from motionstereo.pipeline.run import load_inputs

    geometry = true_belt_geometry(lab_sd_clip)
    garbage = tmp_path / "garbage.mp4"
    garbage.write_bytes(b"\x00not a video" * 100)
    with pytest.raises(InputError, match=r"garbage\.mp4"):
        run_clip(garbage, geometry, tmp_path / "o1")
    assert not (tmp_path / "o1" / "summary.json").exists()
    truncated = tmp_path / "truncated.mp4"
    truncated.write_bytes((lab_sd_clip / "clip.mp4").read_bytes()[:2000])
    with pytest.raises(InputError, match=r"truncated\.mp4"):
        run_clip(truncated, geometry, tmp_path / "o2")
    assert not (tmp_path / "o2" / "summary.json").exists()
    # a camera file for another resolution
    hd = load_scene("lab", {"frames": 1})
    render_clip(hd, tmp_path / "hd")
    save_belt(geometry, tmp_path / "belt.yaml", embed_camera=True)
    with pytest.raises(InputError, match=r"1280x720|1280, 720"):
        run_clip(lab_sd_clip / "clip.mp4", true_belt_geometry(tmp_path / "hd"), tmp_path / "o3")
    # a belt file without Z_b
    text = (tmp_path / "belt.yaml").read_text().splitlines()
    (tmp_path / "nozb.yaml").write_text(
        "\n".join(line for line in text if "belt_distance_mm" not in line) + "\n")
    with pytest.raises(InputError, match="belt_distance_mm"):
        load_inputs(lab_sd_clip / "camera.yaml", tmp_path / "nozb.yaml")
    assert load_belt(tmp_path / "belt.yaml").belt_distance_mm == pytest.approx(750.0)
    assert load_camera(lab_sd_clip / "camera.yaml").image_size == (640, 360)
    # an incomplete run cannot be evaluated as if it were complete
    from motionstereo.evaluate.reconstruction import evaluate_run

    (tmp_path / "o4").mkdir()
    (tmp_path / "o4" / "pairs.csv").write_text("pair\n")
    with pytest.raises(InputError, match="incomplete"):
        evaluate_run(tmp_path / "o4", lab_sd_clip)


def test_bad_pipeline_settings_fail_clearly() -> None:
    with pytest.raises(InputError, match="target disparity"):
        PipelineConfig(target_disparity_px=0.0)
    with pytest.raises(InputError, match="belt_contact"):
        PipelineConfig(belt_contact="sometimes")
    assert PipelineConfig(target_disparity_px=130.0).target_baseline_mm(0.5) == 260.0
    assert PipelineConfig(baseline_mm=62.0).target_baseline_mm(0.5) == 62.0


@pytest.mark.slow
def test_a_fish_on_the_lab_rig_measures_its_true_size(tmp_path: Path) -> None:
    # the fisheries case on the published rig: a 300 mm fish (33 mm high, a tail fan 1.6-3.4
    # mm thick) entering the view and crossing it
    clip = render_clip(load_scene("lab", {"frames": 16, "objects": [
        {"kind": "fish", "size_mm": [300.0], "position_mm": [-420.0, 0.0], "yaw_deg": 10.0,
         "tint": [0.95, 0.92, 0.85],
         "texture": {"kind": "noise", "feature_mm": 2.0, "contrast": 0.26, "mean": 0.6}}]}),
        tmp_path / "clip")
    geometry = true_belt_geometry(clip)
    out = tmp_path / "run"
    run_clip(clip / "clip.mp4", geometry, out, config=PipelineConfig(write_clouds=False),
             segmenter=make_segmenter_for("threshold", geometry))
    with open(out / "objects.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    whole = [r for r in rows if r["whole_in_view"] == "True"]
    cut = [r for r in rows if r["whole_in_view"] != "True"]
    # the first pairs see the fish entering: flagged, and short
    assert cut and all(float(r["length_mm"]) < 296.0 for r in cut)
    assert len(whole) >= 8
    for r in whole:
        # most of the tail fan is under 3 mm high, the footprint threshold: it is in the
        # footprint as a region (measure.low_parts, 2026-12-21: 296.3-300.2 mm, median
        # 298.2; 296.3-298.0 before, where only the pixel-locked fit's noise reached it;
        # with motion-unlocked 297.7-299.9, and 263.6-297.5 without the low parts)
        assert float(r["length_mm"]) == pytest.approx(300.0, abs=5.0), r
        assert float(r["width_mm"]) == pytest.approx(72.0, abs=3.0), r  # 0.24 x 300 mm
        assert float(r["max_height_mm"]) == pytest.approx(33.0, abs=3.0), r  # 0.11 x 300 mm


@pytest.mark.slow
def test_models_of_a_run_made_before_the_margin_was_recorded_say_so(lab_sd_run,
                                                                     tmp_path: Path) -> None:
    import json
    import shutil

    from motionstereo.reconstruct.model_files import build_object_models

    out = tmp_path / "old-run"
    shutil.copytree(lab_sd_run[0], out)
    summary = json.loads((out / "summary.json").read_text())
    assert summary.pop("segmentation_margin_px") == 3
    (out / "summary.json").write_text(json.dumps(summary))
    result = build_object_models(out, render=False, force=True)
    assert any("rerun `motionstereo run`" in n for n in result["notes"])
    shutil.copytree(lab_sd_run[0], tmp_path / "run")
    current = build_object_models(tmp_path / "run", render=False, force=True)
    assert current["notes"] == []


@pytest.mark.slow
def test_a_tall_box_by_the_belts_edge_is_whole_and_the_surroundings_stay_out(
    tmp_path: Path,
) -> None:
    """A 180 mm box near the belt's edge: seen from above, its top reaches far past the belt's
    ROI (by Z_b / (Z_b - h) = 1.32 from the nadir). The room the pipeline works in holds it,
    so the pairs count it whole, at its true height; the static surroundings beside the belt
    are neither belt nor object."""
    from motionstereo.stereo.result import OFF_BELT, VALID

    clip = render_clip(load_scene("lab-sd", {"frames": 13, "objects": [
        {"kind": "box", "size_mm": [100.0, 90.0, 180.0], "position_mm": [-330.0, 150.0],
         "tint": [0.9, 0.7, 0.5],
         "texture": {"kind": "noise", "feature_mm": 2.0, "contrast": 0.3, "mean": 0.6}}]}),
        tmp_path / "clip")
    geometry = true_belt_geometry(clip)
    out = tmp_path / "run"
    summary = run_clip(clip / "clip.mp4", geometry, out,
                       config=PipelineConfig(write_clouds=False),
                       segmenter=make_segmenter_for("threshold", geometry))
    x, y, w, h = summary["aligned_roi"]
    bx, by, bw, bh = summary["belt_roi"]
    assert (x, w) == (bx, bw) and y < by - 30 and y + h > by + bh + 10  # room across the belt
    with open(out / "objects.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["track_id"] for r in rows} == {"1"}  # the box, and nothing beside the belt
    whole = [r for r in rows if r["whole_in_view"] == "True"]
    assert len(whole) >= 0.8 * summary["pairs"]
    heights = [float(r["max_height_mm"]) for r in whole]
    assert np.median(heights) == pytest.approx(180.0, abs=3.0)
    # the box's top stands beyond the belt's ROI, measured; the rest there is off the belt
    height = np.load(out / "height_mm" / "000005.npy")
    validity = cv2.imread(str(out / "validity" / "000005.png"), cv2.IMREAD_UNCHANGED)
    band = np.zeros(height.shape, bool)
    band[: by - y] = True
    top = band & (np.nan_to_num(height) > 150.0) & ((validity & VALID) > 0)
    assert top.sum() > 500
    off = band & ((validity & OFF_BELT) > 0)
    assert off.sum() > 0.5 * band.sum() and np.all(np.isnan(height[off]))


@pytest.mark.slow
def test_an_object_taller_than_the_heights_searched_is_said_so(tmp_path: Path) -> None:
    """A 260 mm cylinder under the default 200 mm limit reads about the limit: every pair
    flags it and the run warns, naming the option; searched to 320 mm it reads its height."""
    clip = render_clip(load_scene("lab-sd", {"frames": 6, "objects": [
        {"kind": "cylinder", "size_mm": [110.0, 260.0], "position_mm": [-60.0, 0.0],
         "tint": [0.9, 0.7, 0.5],
         "texture": {"kind": "noise", "feature_mm": 2.0, "contrast": 0.3, "mean": 0.6}}]}),
        tmp_path / "clip")
    geometry = true_belt_geometry(clip)
    for limit_mm in (200.0, 320.0):
        out = tmp_path / f"run{limit_mm:g}"
        summary = run_clip(clip / "clip.mp4", geometry, out,
                           config=PipelineConfig(write_clouds=False, max_height_mm=limit_mm),
                           segmenter=make_segmenter_for("threshold", geometry))
        with open(out / "objects.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        assert len(rows) == summary["pairs"] >= 2
        warned = [w for w in summary["warnings"] if "--max-height-mm" in w]
        heights = [float(r["max_height_mm"]) for r in rows]
        if limit_mm == 200.0:
            assert all(r["at_height_limit"] == "True" for r in rows)
            assert len(warned) == 1 and "track 1" in warned[0]
        else:
            assert not any(r["at_height_limit"] == "True" for r in rows) and not warned
            assert np.median(heights) == pytest.approx(260.0, abs=6.0)
