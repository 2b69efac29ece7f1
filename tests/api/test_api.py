"""The library front door (motionstereo.reconstruct, Reconstruction) on rendered clips."""

from __future__ import annotations

import gc
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
import yaml

import motionstereo
from motionstereo import InputError, Reconstruction
from motionstereo.belt.geometry import load_belt, save_belt
from motionstereo.camera.formats import load_camera
from motionstereo.reconstruct.model_files import TRACK_COLUMNS
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry

README = Path(__file__).resolve().parents[2] / "README.md"


def readme_python() -> str:
    """The code block of the README's "From Python" section."""
    section = README.read_text().split("## From Python\n", 1)[1]
    return section.split("```python\n", 1)[1].split("```", 1)[0]


@pytest.fixture(scope="module")
def clip(tmp_path_factory) -> Path:
    """The lab rig (1280x720; at 640x360 the pyramid's apex reads 6-8 mm low), 5 frames, the
    pyramid under the camera: two pairs that both see it whole. Camera and belt files are the
    renderer's exact calibration."""
    folder = tmp_path_factory.mktemp("api") / "clip"
    pyramid = {**load_scene("lab")["objects"][0], "position_mm": [-50.0, 10.0]}
    render_clip(load_scene("lab", {"frames": 5, "objects": [pyramid],
                                   "camera": {"motion_blur_samples": 1}}), folder)
    save_belt(true_belt_geometry(folder), folder / "belt.yaml")
    return folder


@pytest.fixture(scope="module")
def notebook(clip: Path) -> dict:
    """The README's Python use, run as written in the clip's folder."""
    namespace: dict = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(clip)
        exec(compile(readme_python(), str(README), "exec"), namespace)
    return namespace


@pytest.mark.slow
def test_readme_use_is_three_lines_and_runs(notebook: dict, clip: Path) -> None:
    lines = [line for line in readme_python().splitlines() if line.strip()]
    assert len(lines) <= 3, lines
    rec = notebook["rec"]
    assert isinstance(rec, Reconstruction) and rec.out == clip / "OUT"
    assert rec.summary["complete"] and len(rec) == rec.summary["pairs"] == 2
    assert "models built" in repr(rec)


def test_same_heights_as_run_clip(notebook: dict, clip: Path, tmp_path: Path) -> None:
    from motionstereo.pipeline.run import load_inputs, make_segmenter_for, run_clip

    geometry = load_inputs(clip / "camera.yaml", clip / "belt.yaml")
    direct = tmp_path / "direct"
    run_clip(clip / "clip.mp4", geometry, direct,
             segmenter=make_segmenter_for("threshold", geometry))
    api = notebook["rec"].out
    for folder in ("height_mm", "depth_mm"):
        names = sorted(p.name for p in (direct / folder).glob("*.npy"))
        assert names == sorted(p.name for p in (api / folder).glob("*.npy")) and names
        for name in names:
            assert (api / folder / name).read_bytes() == (direct / folder / name).read_bytes()
    assert (api / "objects.csv").read_bytes() == (direct / "objects.csv").read_bytes()


def test_tracks_match_the_truth(notebook: dict, clip: Path) -> None:
    rec = notebook["rec"]
    size_mm = yaml.safe_load((clip / "scene.yaml").read_text())["objects"][0]["size_mm"]
    tracks = rec.tracks
    assert list(tracks.columns) == TRACK_COLUMNS
    ints = {"track_id", "pairs", "first_frame", "last_frame", "whole_views", "model_points"}
    assert {c: str(t) for c, t in tracks.dtypes.items()} == {
        c: "int64" if c in ints else "bool" if c == "resting_on_belt" else "float64"
        for c in TRACK_COLUMNS}
    (pyramid,) = tracks.itertuples()
    assert pyramid.pairs == pyramid.whole_views == 2 and pyramid.model_points > 1000
    assert pyramid.resting_on_belt and abs(pyramid.foot_height_mm) < 5.0
    assert abs(pyramid.max_height_mm - size_mm[2]) < 5.0  # 140 mm; 136.3 measured
    assert abs(pyramid.length_mm - size_mm[0]) < 6 and abs(pyramid.width_mm - size_mm[1]) < 6
    objects = rec.objects
    assert objects["whole_in_view"].dtype == bool and objects["whole_in_view"].all()
    assert objects["max_height_mm"].dtype == np.float64
    assert set(objects["track_id"]) == {pyramid.track_id}
    pairs = rec.pairs
    assert pairs["pair"].tolist() == [0, 1] and pairs["left_frame"].tolist() == [3, 4]
    assert pd.api.types.is_string_dtype(pairs["segmentation_check"])
    assert np.allclose(pairs["baseline_mm"], 62.0, atol=1.0)


def test_pair_views_read_their_maps_on_access(notebook: dict) -> None:
    rec = notebook["rec"]
    views = list(rec)
    assert [v.index for v in views] == [0, 1]
    p = rec.pair(1)
    assert (p.left_frame, p.right_frame) == (4, 1)
    assert "height_mm" not in vars(p)  # nothing read yet
    height = p.height_mm
    assert "height_mm" in vars(p) and p.height_mm is height
    shape = height.shape
    assert height.dtype == np.float32 and shape == np.load(rec.out / "grid.npz")["map_x"].shape
    assert np.array_equal(height, np.load(rec.out / "height_mm" / "000001.npy"), equal_nan=True)
    assert p.depth_mm.dtype == np.float32 and p.depth_mm.shape == shape
    assert p.confidence.dtype == np.float32 and p.confidence.shape == shape
    assert 0.0 <= p.confidence.min() and p.confidence.max() <= 1.0
    assert p.validity.dtype == np.uint16 and p.validity.shape == shape
    assert p.colour_rgb.dtype == np.uint8 and p.colour_rgb.shape == (*shape, 3)
    bgr = cv2.imread(str(rec.out / "colour" / "000001.png"), cv2.IMREAD_COLOR)
    assert np.array_equal(p.colour_rgb, bgr[..., ::-1])
    (track,) = p.objects["track_id"]
    assert p.foreground.dtype == np.uint16 and set(np.unique(p.foreground)) == {0, track}
    assert np.nanmax(np.where(p.foreground == track, height, np.nan)) > 130
    assert p.record["files"] and p.record["pair"] == 1
    with pytest.raises(KeyError, match="no pair 7"):
        rec.pair(7)


def test_open_an_existing_run_and_refuse_an_unfinished_one(notebook: dict,
                                                           tmp_path: Path) -> None:
    rec = notebook["rec"]
    again = Reconstruction.open(rec.out)
    assert again.summary == rec.summary and again.pairs.equals(rec.pairs)
    assert again.tracks.equals(rec.tracks) and again.models_missing() is None
    with pytest.raises(InputError, match="run folder not found"):
        Reconstruction.open(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="not a motionstereo run folder"):
        Reconstruction.open(tmp_path / "empty")
    stopped = tmp_path / "stopped"
    (stopped / "pairs").mkdir(parents=True)
    (stopped / "pairs" / "000000.json").write_text("{}")
    with pytest.raises(InputError, match=r"incomplete run: no summary.json .*resume"):
        Reconstruction.open(stopped)
    (stopped / "summary.json").write_text(json.dumps({"pairs": 1}))
    with pytest.raises(InputError, match="does not say complete"):
        Reconstruction.open(stopped)
    (stopped / "summary.json").write_text(json.dumps({"pairs": 1, "complete": True}))
    with pytest.raises(InputError, match=r"pairs\.csv is missing"):
        Reconstruction.open(stopped)


def test_loaded_calibration_and_a_temporary_folder(notebook: dict, clip: Path) -> None:
    camera = load_camera(clip / "camera.yaml")
    rec = motionstereo.reconstruct(clip / "clip.mp4", camera=camera,
                                   belt=load_belt(clip / "belt.yaml"), models=False,
                                   max_pairs=1, write_clouds=False)
    out = rec.out
    assert out.parent == Path(tempfile.gettempdir()).absolute()
    assert len(rec) == 1 and not (out / "clouds" / "000000.ply").exists()
    assert np.array_equal(rec.pair(0).height_mm, notebook["rec"].pair(0).height_mm,
                          equal_nan=True)
    with pytest.warns(UserWarning, match="models were not built"):
        tracks = rec.tracks
    assert tracks.empty and list(tracks.columns) == TRACK_COLUMNS
    assert "call .models()" in tracks.attrs["note"]
    page = (out / "report.html").read_text()
    assert 'id="no-tracks"' in page  # the run's report: no models yet
    tracks = rec.models(min_views=1, render=False)
    assert len(tracks) == 1 and tracks["whole_views"].tolist() == [1]
    page = (out / "report.html").read_text()  # made again, with the track
    assert 'id="no-tracks"' not in page and "1 (1 with a fused model)" in page
    view = rec.pair(0)
    del rec
    gc.collect()
    assert out.is_dir()  # the pair view keeps the run, and its folder
    del view
    gc.collect()
    assert not out.exists()


def test_bad_settings_are_input_errors(clip: Path) -> None:
    files = {"camera": clip / "camera.yaml", "belt": clip / "belt.yaml"}
    with pytest.raises(InputError, match=r"'baseline' \(did you mean 'baseline_mm'\?\).*"
                                         r"foreground_seed_mm.*fps"):
        motionstereo.reconstruct(clip / "clip.mp4", baseline=62, **files)
    with pytest.raises(InputError, match="baseline must be > 0"):
        motionstereo.reconstruct(clip / "clip.mp4", baseline_mm=-1, **files)
    with pytest.raises(InputError, match="segmentation must be one of"):
        motionstereo.reconstruct(clip / "clip.mp4", segmentation="magic", **files)
    with pytest.raises(InputError, match="fps must be"):
        motionstereo.reconstruct(clip / "clip.mp4", fps=0, **files)
    with pytest.raises(InputError, match="workers must be"):
        motionstereo.reconstruct(clip / "clip.mp4", workers=0, **files)
    with pytest.raises(InputError, match="file not found"):
        motionstereo.reconstruct(clip / "clip.mp4", camera=clip / "nope.yaml",
                                 belt=clip / "belt.yaml")


def test_image_folder_timing_reaches_the_pipeline(clip: Path, monkeypatch) -> None:
    from motionstereo.pipeline import run
    from motionstereo.video.source import FolderTiming

    seen = {}

    class StopError(Exception):
        pass

    def fake_run_clip(clip_path, geometry, out, **kwargs):
        seen.update(kwargs)
        raise StopError

    monkeypatch.setattr(run, "run_clip", fake_run_clip)
    files = {"camera": clip / "camera.yaml", "belt": clip / "belt.yaml", "out": clip / "x"}
    with pytest.raises(StopError):
        motionstereo.reconstruct(clip / "frames", fps=12.5, **files)
    assert seen["timing"] == FolderTiming(fps=12.5)
    with pytest.raises(StopError):
        motionstereo.reconstruct(clip / "frames", timestamps_from_names=r"(\d+)_(\d+)", **files)
    assert seen["timing"] == FolderTiming(timestamps_from_names=r"(\d+)_(\d+)")


@pytest.mark.slow
def test_binocular(tmp_path_factory) -> None:
    from motionstereo.synth.truth import true_rig

    folder = tmp_path_factory.mktemp("binocular")
    render_clip(load_scene("binocular", {"frames": 2, "camera": {
        "image_size": [640, 360], "focal_px": [500.0, 500.0],
        "principal_point_px": [320.9, 178.65], "motion_blur_samples": 1}}), folder)
    args = (folder / "left.mp4", folder / "right.mp4")
    calibration = {"rig": true_rig(folder), "belt": true_belt_geometry(folder)}
    with pytest.raises(InputError, match=r"'strid' \(did you mean 'stride'\?\)"):
        motionstereo.reconstruct_binocular(*args, strid=2, **calibration)
    rec = motionstereo.reconstruct_binocular(*args, out=folder / "out", max_pairs=1,
                                             **calibration)
    assert rec.binocular and len(rec) == 1
    assert rec.pair(0).height_mm.shape == (360, 640)
    with pytest.warns(UserWarning, match="binocular run has no per-object models"):
        assert rec.tracks.empty
    with pytest.raises(InputError, match="binocular run has no per-object models"):
        rec.models()


def test_import_is_light_and_reconstruct_stays_callable() -> None:
    code = (
        "import sys, motionstereo\n"
        "heavy = [m for m in ('numpy', 'cv2', 'pandas', 'open3d', 'motionstereo.pipeline.run')"
        " if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "import motionstereo.reconstruct.model_files as mf\n"
        "from motionstereo import reconstruct\n"
        "assert motionstereo.reconstruct.model_files is mf and callable(reconstruct)\n"
        "assert reconstruct is motionstereo.reconstruct\n")
    subprocess.run([sys.executable, "-c", code], check=True)
