"""Binocular mode on a rendered rig, and its agreement with motion stereo of the same frames."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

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


@pytest.mark.slow
def test_binocular_run_is_accurate_and_agrees_with_motion_stereo(
    binocular_clip: Path, tmp_path: Path
) -> None:
    from motionstereo.evaluate.reconstruction import compare_runs, evaluate_run
    from motionstereo.pipeline.monocular import PipelineConfig
    from motionstereo.pipeline.run import make_segmenter_for, run_clip
    from motionstereo.pipeline.run_binocular import run_binocular
    from motionstereo.synth.truth import true_belt_geometry, true_rig

    geometry = true_belt_geometry(binocular_clip)
    bino, mono = tmp_path / "bino", tmp_path / "mono"
    summary = run_binocular(binocular_clip / "left.mp4", binocular_clip / "right.mp4",
                            true_rig(binocular_clip), geometry, bino)
    # sharp frames: the pyramid's edges read the grid's own blur, and no warning
    assert summary["edge_blur"]["pairs"] > 0 and summary["edge_blur"]["median_px"] < 1.0
    assert not any(w.startswith("the frames are soft") for w in summary["warnings"])
    # the colour foreground: its interpolated pixels are what the last assertion is about
    run_clip(binocular_clip / "left.mp4", geometry, mono, config=PipelineConfig(
        foreground="colour"), segmenter=make_segmenter_for("threshold", geometry))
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
    # found as the monocular run finds objects (heights refined by the segmenter): the one
    # pyramid, no stray blobs of matcher noise (found as "height > 5 mm": 9 to 23 per pair)
    assert len(rows) == len(largest)
    whole = [r for r in rows if r["whole_in_view"] == "True"]
    assert whole and all(abs(float(r["length_mm"]) - 190.0) < 3.0
                         and abs(float(r["width_mm"]) - 190.0) < 3.0 for r in whole)
    both = compare_runs(mono, bino, min_height_mm=10.0)
    assert both["pairs"] >= 3
    # at 640x360 one disparity step is ~18 mm of depth, so 2.5 mm is a tight tolerance
    assert both["mono_in_bino"] > 0.8 and both["bino_in_mono"] > 0.8
    # interpolated pixels are guesses: comparing measurements only agrees better
    raw = compare_runs(mono, bino, min_height_mm=10.0, measured_only=False)
    assert both["mono_in_bino"] > raw["mono_in_bino"] and both["bino_in_mono"] > raw["bino_in_mono"]


def _frames(path: Path, n: int) -> list[tuple[float, np.ndarray]]:
    from motionstereo.video.source import open_source

    return [item for item, _ in zip(open_source(path), range(n), strict=False)]


def test_binocular_threads_give_the_same_pairs_and_reprojection_is_exact(
    binocular_clip: Path,
) -> None:
    from motionstereo.pipeline.binocular import BinocularPipeline
    from motionstereo.synth.truth import true_belt_geometry, true_rig

    rig, belt = true_rig(binocular_clip), true_belt_geometry(binocular_clip)
    left, right = _frames(binocular_clip / "left.mp4", 4), _frames(binocular_clip / "right.mp4", 4)
    serial = list(BinocularPipeline(rig, belt, workers=1).run(left, right))
    threaded_pipe = BinocularPipeline(rig, belt, workers=2)
    threaded = list(threaded_pipe.run(left, right))
    assert [(r.index, r.frame) for r in threaded] == [(0, 0), (1, 1), (2, 2), (3, 3)]
    for a, b in zip(serial, threaded, strict=True):
        np.testing.assert_array_equal(a.disparity_px, b.disparity_px)
        np.testing.assert_array_equal(a.validity, b.validity)
        np.testing.assert_array_equal(a.reconstruction.height_mm, b.reconstruction.height_mm)
    # the ray-grid reprojection against the textbook one: X = (u - cx) Z / f, rotated
    pipe, d = threaded_pipe, serial[1].disparity_px.astype(np.float64)
    Z = rig.depth_from_disparity(d)
    h, w = d.shape
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    K = rig.P1
    P = np.stack([(uu - K[0, 2]) * Z / K[0, 0], (vv - K[1, 2]) * Z / K[1, 1], Z], axis=-1)
    P_v = P @ pipe.rotation_virtual_from_rectified.T
    rec = serial[1].reconstruction
    ok = np.isfinite(rec.height_mm)
    assert ok.mean() > 0.5 and np.array_equal(ok, np.isfinite(d) & (Z > 0))
    np.testing.assert_allclose(rec.height_mm[ok], belt.belt_distance_mm - P_v[..., 2][ok],
                               atol=1e-3)
    np.testing.assert_allclose(rec.xyz_belt_mm[..., 0][ok], P_v[..., 0][ok], atol=1e-3)
    np.testing.assert_allclose(rec.xyz_belt_mm[..., 1][ok], -P_v[..., 1][ok], atol=1e-3)
    np.testing.assert_allclose(rec.depth_mm[ok], (P @ rig.R1[:, 2])[ok], atol=1e-3)
    # and against the truth: the belt around the pyramid lies at height 0
    belt_px = np.abs(rec.height_mm) < 5.0
    assert belt_px.mean() > 0.3 and abs(float(np.median(rec.height_mm[belt_px]))) < 0.5
    # the disparities found lie in the range searched, the belt's near its low end
    low, count = pipe.disparity_range
    assert low <= np.nanmin(d) and np.nanmax(d) < low + count
    assert float(np.median(d[belt_px])) - low < 0.2 * count


def test_binocular_bad_frames_and_unequal_clips(binocular_clip: Path, tmp_path: Path) -> None:
    import cv2

    from motionstereo.errors import InputError
    from motionstereo.pipeline.binocular import BinocularPipeline
    from motionstereo.pipeline.run_binocular import run_binocular
    from motionstereo.synth.truth import true_belt_geometry, true_rig

    rig, belt = true_rig(binocular_clip), true_belt_geometry(binocular_clip)
    left, right = _frames(binocular_clip / "left.mp4", 3), _frames(binocular_clip / "right.mp4", 2)
    pipe = BinocularPipeline(rig, belt, workers=1)
    assert [r.frame for r in pipe.run(left, right)] == [0, 1]
    assert pipe.ended_first == "right" and pipe.frames_in_shorter == 2
    small = [(t, cv2.resize(f, (320, 180))) for t, f in right]
    with pytest.raises(InputError, match="right frame 0 is 320x180 px, the rig's right camera "
                       "is 640x360"):
        list(pipe.run(left, small))
    # a right clip of another size, as an image folder: named in the error
    folder = tmp_path / "right_small"
    folder.mkdir()
    for i, (_t, f) in enumerate(small):
        cv2.imwrite(str(folder / f"{i:03d}.png"), f)
    (folder / "timestamps.csv").write_text("frame,t_s\n0,0.0\n1,0.04\n")
    with pytest.raises(InputError, match="right frame 0 is 320x180"):
        run_binocular(binocular_clip / "left.mp4", folder, rig, belt, tmp_path / "bad")
    # a shorter right clip: the pairs it has, and a note saying so
    short = tmp_path / "right_short"
    short.mkdir()
    for i, (_t, f) in enumerate(right):
        cv2.imwrite(str(short / f"{i:03d}.png"), f)
    (short / "timestamps.csv").write_text("frame,t_s\n0,0.0\n1,0.04\n")
    summary = run_binocular(binocular_clip / "left.mp4", short, rig, belt, tmp_path / "short",
                            write_clouds=False)
    assert summary["pairs"] == 2
    assert summary["notes"] == ["the right clip has only 2 frame(s); the other clip's later "
                                "frames were not used"]


@pytest.mark.slow
def test_run_binocular_command(binocular_clip: Path, tmp_path: Path,
                               capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from motionstereo.belt.geometry import save_belt
    from motionstereo.camera.rig import save_rig
    from motionstereo.cli import main
    from motionstereo.synth.truth import true_belt_geometry, true_rig

    rig_path = save_rig(true_rig(binocular_clip), tmp_path / "rig.yaml")
    belt_path = save_belt(true_belt_geometry(binocular_clip), tmp_path / "belt.yaml")
    out = tmp_path / "out"
    code = main(["run-binocular", str(binocular_clip / "left.mp4"),
                 str(binocular_clip / "right.mp4"), "--rig", str(rig_path), "--belt",
                 str(belt_path), "--out", str(out), "--max-pairs", "3", "--workers", "2",
                 "--no-clouds"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["pairs"] == 3 and summary["workers"] in (1, 2) and summary["notes"] == []
    assert "3 binocular pair(s)" in capsys.readouterr().err
    # the same products as the library with one thread (its accuracy is tested above)
    from motionstereo.pipeline.run_binocular import run_binocular

    serial = tmp_path / "serial"
    run_binocular(binocular_clip / "left.mp4", binocular_clip / "right.mp4",
                  true_rig(binocular_clip), true_belt_geometry(binocular_clip), serial,
                  max_pairs=3, workers=1, write_clouds=False)
    for pair in range(3):
        name = f"{pair:06d}.npy"
        np.testing.assert_array_equal(np.load(out / "height_mm" / name),
                                      np.load(serial / "height_mm" / name))
    assert (out / "objects.csv").read_text() == (serial / "objects.csv").read_text()


@pytest.mark.slow
def test_image_folders_pair_by_their_time_stamps(binocular_clip: Path, tmp_path: Path) -> None:
    """Left and right frames in one folder, named by a recorder's epoch time stamps; the right
    camera dropped a frame: pairs are made by time, so no later pair is shifted."""
    import cv2

    from motionstereo.pipeline.run_binocular import run_binocular
    from motionstereo.synth.truth import true_belt_geometry, true_rig
    from motionstereo.video.source import FolderTiming

    rig, belt = true_rig(binocular_clip), true_belt_geometry(binocular_clip)
    folder = tmp_path / "recording"
    folder.mkdir()
    epoch_ns = 1_700_000_000 * 10**9
    for side in ("left", "right"):
        for k, (t, frame) in enumerate(_frames(binocular_clip / f"{side}.mp4", 5)):
            if side == "right" and k == 1:
                continue  # dropped by the right recorder
            s, ns = divmod(epoch_ns + round(t * 1e9) + (2_000_000 if side == "right" else 0),
                           10**9)
            cv2.imwrite(str(folder / f"{s}_{ns}_{side.title()}.png"), frame)
    with pytest.warns(UserWarning, match="left out"):
        summary = run_binocular(
            folder, folder, rig, belt, tmp_path / "folders", write_clouds=False, workers=1,
            timing=FolderTiming(timestamps_from_names=r"(\d+)_(\d+)_L"),
            right_timing=FolderTiming(timestamps_from_names=r"(\d+)_(\d+)_R"))
    assert summary["pairs"] == 4 and summary["pairing"].startswith("by time stamp")
    assert "1 left and 0 right frame(s) had no partner" in summary["notes"][0]
    videos = run_binocular(binocular_clip / "left.mp4", binocular_clip / "right.mp4", rig, belt,
                           tmp_path / "videos", write_clouds=False, workers=1, max_pairs=5)
    assert videos["pairing"] == "by frame index"
    frames = [json.loads(p.read_text())["left_frame"]
              for p in sorted((tmp_path / "folders" / "pairs").glob("*.json"))]
    assert frames == [0, 2, 3, 4]
    for pair, frame in enumerate(frames):  # each pair is exactly the video run's pair
        a = np.load(tmp_path / "folders" / "height_mm" / f"{pair:06d}.npy")
        b = np.load(tmp_path / "videos" / "height_mm" / f"{frame:06d}.npy")
        np.testing.assert_array_equal(a, b)


@pytest.mark.slow
def test_a_belt_off_its_plane_is_said_loudly(binocular_clip: Path, tmp_path: Path) -> None:
    """A wrong time offset (the clips are synchronised; 2 ms at the belt's 620 mm/s moves the
    right view by 1.2 mm along the baseline) lifts the whole belt off its plane: the run says
    so, per pair and in the summary's warnings; the true offset gives a belt at 0."""
    from motionstereo.pipeline.run_binocular import BELT_LEVEL_LIMIT_MM, run_binocular
    from motionstereo.synth.truth import true_belt_geometry, true_rig

    def run(offset_s: float, out: Path) -> dict:
        return run_binocular(binocular_clip / "left.mp4", binocular_clip / "right.mp4",
                             true_rig(binocular_clip), true_belt_geometry(binocular_clip), out,
                             max_pairs=2, workers=1, time_offset_s=offset_s,
                             belt_speed_mm_s=620.0, clouds="none")

    right = run(0.0, tmp_path / "right")
    levels = [json.loads((tmp_path / "right" / "pairs" / f"{p:06d}.json").read_text())
              ["belt_level_mm"] for p in range(2)]
    assert all(abs(v) < 1.0 for v in levels), levels
    assert right["foreground"]["pairs_belt_off_plane"] == []
    assert not any("off its plane" in w for w in right["warnings"])

    wrong = run(0.002, tmp_path / "wrong")
    levels = [json.loads((tmp_path / "wrong" / "pairs" / f"{p:06d}.json").read_text())
              ["belt_level_mm"] for p in range(2)]
    assert all(v > BELT_LEVEL_LIMIT_MM for v in levels), levels
    assert wrong["foreground"]["pairs_belt_off_plane"] == [0, 1]
    (said,) = [w for w in wrong["warnings"] if "off its plane" in w]
    assert "2 of 2 pair(s)" in said and "--time-offset-s" in said


def _outline_iou(clip: Path, rig: Any, out: Path) -> float:
    """The objects a binocular run found in its first pair against the true object mask of
    the left frame, brought onto the rectified left grid."""
    import cv2

    from motionstereo.synth.truth import load_truth
    from tests.helpers.segment_truth import iou

    mask = load_truth(clip).mask(0)
    (lx, ly), _ = rig.rectify_maps()
    objects = cv2.remap(((mask > 0) & (mask < 255)).astype(np.uint8), lx, ly,
                        cv2.INTER_NEAREST) > 0
    found = cv2.imread(str(out / "foreground" / "000000.png"), cv2.IMREAD_UNCHANGED) > 0
    return iou(found, objects)


@pytest.mark.slow
def test_run_binocular_segmentation_flag(binocular_clip: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """``run-binocular --segmentation``: the heights alone (``none``) miss the pyramid's low
    flanks, the threshold segmenter's mask of the rectified left frame gives them back (its
    outline against the true mask); a rerun with another segmenter redoes the pair; a
    segmentation the run cannot use is refused naming the missing option."""
    from motionstereo.belt.geometry import save_belt
    from motionstereo.camera.rig import save_rig
    from motionstereo.cli import main
    from motionstereo.pipeline.run_binocular import BinocularConfig, run_binocular
    from motionstereo.synth.truth import true_belt_geometry, true_rig

    rig, belt = true_rig(binocular_clip), true_belt_geometry(binocular_clip)
    rig_path, belt_path = save_rig(rig, tmp_path / "rig.yaml"), save_belt(belt,
                                                                           tmp_path / "belt.yaml")
    out = tmp_path / "out"

    def command(*extra: str) -> int:
        return main(["run-binocular", str(binocular_clip / "left.mp4"),
                     str(binocular_clip / "right.mp4"), "--rig", str(rig_path), "--belt",
                     str(belt_path), "--out", str(out), "--max-pairs", "1", "--workers", "1",
                     "--no-clouds", "--no-report", *extra])

    def record(folder: Path) -> dict:
        return json.loads((folder / "pairs" / "000000.json").read_text())

    assert command("--segmentation", "none") == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["segmentation"] == "none" and summary["segmentation_margin_px"] == 0
    assert record(out)["foreground"] == "geometry"
    assert len(record(out)["objects"]) == 1  # the scene's one pyramid
    heights_alone = _outline_iou(binocular_clip, rig, out)
    assert 0.8 < heights_alone < 0.95, heights_alone  # its flanks below 2 mm are missed
    objects_csv = (out / "objects.csv").read_text()
    # the library with the same config writes the same
    library = tmp_path / "library"
    run_binocular(binocular_clip / "left.mp4", binocular_clip / "right.mp4", rig, belt, library,
                  config=BinocularConfig(segmentation="none", max_pairs=1, workers=1,
                                         clouds="none"))
    assert (library / "objects.csv").read_text() == objects_csv
    assert _outline_iou(binocular_clip, rig, library) == heights_alone

    assert command("--segmentation", "threshold") == 0  # into the same folder
    summary = json.loads((out / "summary.json").read_text())
    assert summary["segmentation"] == "ThresholdSegmenter"
    assert summary["pairs_matched_this_run"] == 1  # nothing kept from the other segmenter
    assert record(out)["foreground"] == "geometry+colour"
    refined = _outline_iou(binocular_clip, rig, out)
    assert refined > 0.97 and refined > heights_alone, (refined, heights_alone)
    capsys.readouterr()

    assert command("--segmentation", "onnx") == 1
    assert "segmentation 'onnx' needs onnx_model (--onnx-model FILE)" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # masks are of aligned monocular frames: not offered
        command("--segmentation", "masks")
    assert "invalid choice: 'masks'" in capsys.readouterr().err


def _red_over_blue_onnx(path: Path, gain: float) -> Path:
    """A tiny ONNX "network" written with onnx's helpers (no torch): ``(1, 3, H, W)`` RGB in
    0..1 to ``(1, 1, H, W)`` ``sigmoid(gain * (R - B))``, the beige pyramid over the blue
    belt."""
    onnx = pytest.importorskip("onnx")
    helper, tensor = onnx.helper, onnx.TensorProto

    def index(name: str, value: int) -> Any:
        return helper.make_tensor(name, tensor.INT64, [1], [value])

    graph = helper.make_graph(
        [helper.make_node("Slice", ["image", "r0", "r1", "axis"], ["red"]),
         helper.make_node("Slice", ["image", "b0", "b1", "axis"], ["blue"]),
         helper.make_node("Sub", ["red", "blue"], ["diff"]),
         helper.make_node("Mul", ["diff", "gain"], ["scaled"]),
         helper.make_node("Sigmoid", ["scaled"], ["out"])],
        "red_over_blue",
        [helper.make_tensor_value_info("image", tensor.FLOAT, [1, 3, "h", "w"])],
        [helper.make_tensor_value_info("out", tensor.FLOAT, [1, 1, "h", "w"])],
        [index("r0", 0), index("r1", 1), index("b0", 2), index("b1", 3), index("axis", 1),
         helper.make_tensor("gain", tensor.FLOAT, [], [gain])])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 7  # read by older onnxruntime releases too
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


@pytest.mark.slow
def test_run_binocular_onnx_segmentation(binocular_clip: Path, tmp_path: Path) -> None:
    """``--segmentation onnx --onnx-model M`` segments the rectified left frame with the
    model (the pyramid's outline against the true mask); the model's bytes are part of the
    settings, so a rerun keeps the pair while the model is the same and redoes it when the
    model changed."""
    pytest.importorskip("onnxruntime")
    from motionstereo.belt.geometry import save_belt
    from motionstereo.camera.rig import save_rig
    from motionstereo.cli import main
    from motionstereo.synth.truth import true_belt_geometry, true_rig

    rig = true_rig(binocular_clip)
    files = {"--rig": save_rig(rig, tmp_path / "rig.yaml"),
             "--belt": save_belt(true_belt_geometry(binocular_clip), tmp_path / "belt.yaml")}
    model, out = _red_over_blue_onnx(tmp_path / "segmenter.onnx", 100.0), tmp_path / "out"

    def command() -> dict:
        argv = ["run-binocular", str(binocular_clip / "left.mp4"),
                str(binocular_clip / "right.mp4"), "--out", str(out), "--max-pairs", "1",
                "--workers", "1", "--no-clouds", "--no-report", "--segmentation", "onnx",
                "--onnx-model", str(model)]
        assert main(argv + [str(v) for item in files.items() for v in item]) == 0
        return json.loads((out / "summary.json").read_text())

    summary = command()
    assert summary["segmentation"] == "OnnxSegmenter" and summary["pairs_matched_this_run"] == 1
    # with the flanks the heights alone miss (0.90, above)
    assert _outline_iou(binocular_clip, rig, out) > 0.97
    import hashlib

    recorded = json.loads((out / "run_settings.json").read_text())["onnx_model"]
    assert recorded == {"path": str(model.resolve()),
                        "sha256": hashlib.sha256(model.read_bytes()).hexdigest()}
    assert command()["pairs_matched_this_run"] == 0  # the same model: the pair is kept
    _red_over_blue_onnx(model, 50.0)  # another model at the same path
    summary = command()
    assert summary["pairs_matched_this_run"] == 1
