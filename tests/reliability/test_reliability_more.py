"""More of issue 15's cases, each ending in one line or a correct result: a belt file whose
aligned image would need terabytes, an evaluation forced onto a shorter truth (named as
such), outputs of belt-motion and match in impossible places, a still belt."""

from __future__ import annotations

import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.cli import main
from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import run_clip
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry
from tests.helpers.reliability_clips import calibrated_clip


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return calibrated_clip(tmp_path_factory.mktemp("clip"), 5)


def _one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if "error" in line]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.slow
def test_a_belt_file_whose_grid_needs_terabytes_ends_in_one_line(clip: Path, tmp_path: Path,
                                                                 capsys) -> None:
    text = (clip / "belt.yaml").read_text()
    huge = tmp_path / "huge.yaml"
    width = next(line for line in text.splitlines() if line.startswith("aligned_width"))
    height = next(line for line in text.splitlines() if line.startswith("aligned_height"))
    huge.write_text(text.replace(width, "aligned_width: 1000000")
                    .replace(height, "aligned_height: 1000000"))
    code = main(["run", str(clip / "clip.mp4"), "--camera", str(clip / "camera.yaml"),
                 "--belt", str(huge), "--out", str(tmp_path / "out"), "--no-models"])
    assert code == 1
    line = _one_error_line(capsys.readouterr().err)
    assert "huge.yaml" in line or "memory" in line


@pytest.mark.slow
def test_an_evaluation_forced_onto_a_shorter_truth_ends_in_one_line(clip: Path,
                                                                    tmp_path: Path,
                                                                    capsys) -> None:
    out = tmp_path / "out"
    run_clip(clip / "clip.mp4", true_belt_geometry(clip), out,
             config=PipelineConfig(write_clouds=False))
    short = tmp_path / "short"
    render_clip(load_scene("lab-sd", {"frames": 3}), short)
    capsys.readouterr()
    assert main(["evaluate", str(out), "--truth", str(short), "--force"]) == 1
    line = _one_error_line(capsys.readouterr().err)
    assert str(short) in line and "no frame 3 (it has 3 frames)" in line


@pytest.mark.parametrize("command", ["belt-motion", "match"])
def test_outputs_of_belt_motion_and_match_in_impossible_places(clip: Path, tmp_path: Path,
                                                               capsys, command: str) -> None:
    a_file = tmp_path / "a-file"
    a_file.write_text("not a folder")
    if command == "belt-motion":
        argv = ["belt-motion", str(clip / "clip.mp4"), "--camera", str(clip / "camera.yaml"),
                "--belt", str(clip / "belt.yaml"), "--out", str(a_file / "m.csv"), "--quiet"]
    else:
        image = np.random.default_rng(0).integers(0, 255, (40, 64), np.uint8)
        for name in ("l.png", "r.png"):
            cv2.imwrite(str(tmp_path / name), image)
        argv = ["match", str(tmp_path / "l.png"), str(tmp_path / "r.png"),
                "--disparities", "0:8", "--out", str(a_file / "d.pfm")]
    assert main(argv) == 1
    assert str(a_file) in _one_error_line(capsys.readouterr().err)


@pytest.mark.slow
def test_a_still_belt_says_so_without_numpy_warnings(tmp_path: Path) -> None:
    scene = load_scene("lab-sd", {"frames": 5, "belt": {"speed": {
        "profile": "constant", "speed_mm_s": 0.0}}})
    folder = render_clip(scene, tmp_path / "clip")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        summary = run_clip(folder / "clip.mp4", true_belt_geometry(folder), tmp_path / "run")
    assert summary["pairs"] == 0 and any("did not move" in n for n in summary["notes"])
    numeric = [w for w in caught if issubclass(w.category, RuntimeWarning)]
    assert not numeric, [str(w.message) for w in numeric]
