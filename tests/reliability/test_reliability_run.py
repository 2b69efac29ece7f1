"""Bad inputs and unlucky conditions end well: a clear one-line error or a correct result.

Each case is one a careless or unlucky user hit (issue 15): two runs into one folder, a
killed run's stale lock, impossible numbers on the command line, outputs in impossible
places. None may end in a traceback or in output that looks complete but is not.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from motionstereo.cli import main
from motionstereo.errors import InputError
from motionstereo.io.lock import LOCK_NAME
from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import run_clip
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry
from tests.helpers.reliability_clips import calibrated_clip
from tests.helpers.video_cuts import truncated_copy


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return calibrated_clip(tmp_path_factory.mktemp("clip"), 5)


def _run_cli(clip: Path, out: Path, *extra: str) -> int:
    return main(["run", str(clip / "clip.mp4"), "--camera", str(clip / "camera.yaml"),
                 "--belt", str(clip / "belt.yaml"), "--out", str(out), "--no-models",
                 "--no-clouds", *extra])


def _lock(out: Path, pid: int, host: str | None = None) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / LOCK_NAME).write_text(json.dumps({"pid": pid, "host": host or socket.gethostname(),
                                             "command": "run", "started": "earlier"}))


@pytest.mark.slow
def test_a_second_run_into_a_busy_folder_is_refused(clip: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    _lock(out, os.getpid())  # a live process holds it
    with pytest.raises(InputError, match=f"another run is writing here .*pid {os.getpid()}"):
        run_clip(clip / "clip.mp4", true_belt_geometry(clip), out)
    assert not (out / "summary.json").exists() and not (out / "pairs").exists()
    assert _run_cli(clip, out) == 1
    err = capsys.readouterr().err
    assert "another run is writing here" in err and "Traceback" not in err
    _lock(out, 1, host="another-host")  # a run on another machine sharing the folder
    with pytest.raises(InputError, match="another-host"):
        run_clip(clip / "clip.mp4", true_belt_geometry(clip), out)


def test_the_models_stage_and_a_binocular_run_take_the_lock_too(clip: Path,
                                                                tmp_path: Path) -> None:
    from motionstereo.pipeline.run_binocular import run_binocular
    from motionstereo.reconstruct.model_files import build_object_models

    out = tmp_path / "out"
    assert _run_cli(clip, out) == 0
    _lock(out, os.getpid())  # a run writing there now
    with pytest.raises(InputError, match="another run is writing here"):
        build_object_models(out)
    assert not (out / "models").exists()
    with pytest.raises(InputError, match="another run is writing here"):
        run_binocular(clip / "clip.mp4", clip / "clip.mp4", None, None, out)
    (out / LOCK_NAME).unlink()
    assert build_object_models(out, render=False)["tracks"]
    assert not (out / LOCK_NAME).exists()


def test_a_killed_runs_lock_is_taken_over_and_released(clip: Path, tmp_path: Path,
                                                       caplog) -> None:
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    out = tmp_path / "out"
    _lock(out, dead.pid)
    with caplog.at_level(logging.INFO, logger="motionstereo"):  # the library's note
        summary = run_clip(clip / "clip.mp4", true_belt_geometry(clip), out,
                           config=PipelineConfig(write_clouds=False))
    assert summary["complete"] and summary["pairs"] == 2
    assert "taking it over" in caplog.text
    assert not (out / LOCK_NAME).exists()  # released at the end


@pytest.mark.parametrize(("option", "value", "named"), [
    ("--line-time-s", "-1", "must be >= 0"),
    ("--line-time-s", "nan", "not a finite number"),
    ("--max-pairs", "0", "must be >= 1"),
    ("--baseline-mm", "inf", "not a finite number"),
    ("--max-height-mm", "nan", "not a finite number"),
])
def test_impossible_numbers_are_refused_by_name(clip: Path, tmp_path: Path, capsys,
                                                option: str, value: str, named: str) -> None:
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as info:  # by the parser, naming the option
        _run_cli(clip, out, option, value)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {option}" in err and named in err and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize(("field", "value"), [
    ("line_time_s", -1.0), ("line_time_s", float("nan")), ("max_pairs", 0),
    ("baseline_mm", float("inf")), ("max_height_mm", float("nan")),
])
def test_impossible_settings_are_refused_by_the_library_too(field: str, value: float) -> None:
    with pytest.raises(InputError, match=field):
        PipelineConfig(**{field: value})


def test_a_readout_longer_than_a_frame_is_refused(clip: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert _run_cli(clip, out, "--line-time-s", "0.001") == 1  # 360 ms of readout at 30 fps
    err = capsys.readouterr().err
    assert "readout" in err and "Traceback" not in err
    assert not (out / "summary.json").exists()


def test_outputs_in_impossible_places_give_one_line(clip: Path, tmp_path: Path,
                                                    capsys) -> None:
    a_file = tmp_path / "a-file"
    a_file.write_text("not a folder")
    assert _run_cli(clip, a_file / "out") == 1
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if "error" in line]
    assert len(errors) == 1 and str(a_file) in errors[0] and "Not a directory" in errors[0]
    assert "Traceback" not in err
    assert main(["synth", "lab-sd", str(a_file / "clip"), "--frames", "2"]) == 1
    err = capsys.readouterr().err
    assert str(a_file) in err and "Traceback" not in err
    with pytest.raises(OSError):  # --debug shows the traceback
        main(["--debug", "synth", "lab-sd", str(a_file / "clip"), "--frames", "2"])


@pytest.mark.slow
def test_evaluate_refuses_the_truth_of_another_clip(clip: Path, tmp_path: Path,
                                                    capsys) -> None:
    from motionstereo.evaluate.reconstruction import evaluate_run

    out = tmp_path / "out"
    run_clip(clip / "clip.mp4", true_belt_geometry(clip), out,
             config=PipelineConfig(write_clouds=False))
    assert evaluate_run(out, clip, cloud_pairs=0)["truth"]["matches"] is True
    other = tmp_path / "other"
    render_clip(load_scene("lab-sd", {"frames": 5, "seed": 7}), other)
    with pytest.raises(InputError, match="another clip"):
        evaluate_run(out, other, cloud_pairs=0)
    assert main(["evaluate", str(out), "--truth", str(other)]) == 1
    err = capsys.readouterr().err
    assert "another clip" in err and "--force" in err and "Traceback" not in err
    forced = evaluate_run(out, other, cloud_pairs=0, force=True)
    assert forced["truth"]["matches"] is False  # recorded, and said in the report
    assert json.loads((out / "evaluation.json").read_text())["truth"]["matches"] is False


def test_resume_redoes_missing_or_damaged_products(clip: Path, tmp_path: Path,
                                                   caplog) -> None:
    out = tmp_path / "out"
    geometry = true_belt_geometry(clip)
    run_clip(clip / "clip.mp4", geometry, out)
    clean = {p.relative_to(out): p.read_bytes() for p in out.glob("*/00000*.*")}
    (out / "height_mm" / "000001.npy").unlink()
    (out / "clouds" / "000000.ply").unlink()
    depth = out / "depth_mm" / "000000.png"
    depth.write_bytes(b"\0" * depth.stat().st_size)  # zeroed, same size
    with caplog.at_level(logging.INFO, logger="motionstereo"):  # the library's notes
        summary = run_clip(clip / "clip.mp4", geometry, out)
    err = caplog.text
    assert "000001.npy is missing" in err and "changed since it was written" in err
    assert summary["pairs_matched_this_run"] == 2 and summary["complete"]
    again = {p.relative_to(out): p.read_bytes() for p in out.glob("*/00000*.*")}
    assert again.keys() == clean.keys()
    for rel, data in clean.items():  # products identical to the clean run's, byte for byte
        if rel.parts[0] != "pairs":  # (the records hold timings)
            assert again[rel] == data, rel
    # a redo with settings that give fewer pairs leaves none of the old ones behind
    run_clip(clip / "clip.mp4", geometry, out, config=PipelineConfig(max_pairs=1))
    assert sorted(p.name for p in (out / "pairs").glob("*.json")) == ["000000.json"]
    assert not list(out.glob("*/000001.*"))


def test_a_belt_file_for_another_camera_is_refused(clip: Path, tmp_path: Path,
                                                   capsys) -> None:
    from dataclasses import replace

    import numpy as np

    from motionstereo.camera.formats import load_camera, save_camera
    from motionstereo.pipeline.run import load_inputs

    camera = load_camera(clip / "camera.yaml")
    same = load_inputs(clip / "camera.yaml", clip / "belt.yaml").camera
    np.testing.assert_array_equal(same.camera_matrix, camera.camera_matrix)
    K = np.array(camera.camera_matrix, float)
    K[0, 0] *= 1.1  # a camera with a 10 % longer lens, same size
    K[1, 1] *= 1.1
    other = save_camera(replace(camera, camera_matrix=K), tmp_path / "other.yaml")
    with pytest.raises(InputError, match=r"made for another camera .*focal length"):
        load_inputs(other, clip / "belt.yaml")
    assert load_inputs(other, clip / "belt.yaml", allow_other_camera=True) is not None
    code = main(["run", str(clip / "clip.mp4"), "--camera", str(other), "--belt",
                 str(clip / "belt.yaml"), "--out", str(tmp_path / "out"), "--no-models"])
    err = capsys.readouterr().err
    assert code == 1 and "another camera" in err and "--allow-other-camera" in err


def test_a_truncated_clip_says_which_frames_are_missing(clip: Path, tmp_path: Path) -> None:
    """A clip cut short whose index survives (moov atom first) decodes fewer frames than it
    declares: the run says so, it does not just look complete."""
    cut = truncated_copy(clip / "clip.mp4", tmp_path)
    summary = run_clip(cut, true_belt_geometry(clip), tmp_path / "out",
                       config=PipelineConfig(write_clouds=False))
    assert summary["frames"] < 5
    assert any("declares 5 frames" in w and "missing" in w for w in summary["warnings"])


def test_the_summary_says_when_the_models_stage_did_not_finish(clip: Path, tmp_path: Path,
                                                               monkeypatch) -> None:
    from motionstereo.reconstruct import model_files

    out = tmp_path / "out"

    def killed(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt  # the run is stopped during the models stage

    monkeypatch.setattr(model_files, "build_object_models", killed)
    code = main(["run", str(clip / "clip.mp4"), "--camera", str(clip / "camera.yaml"),
                 "--belt", str(clip / "belt.yaml"), "--out", str(out)])
    assert code == 130  # interrupted
    summary = json.loads((out / "summary.json").read_text())  # the pairs are, the run is not
    assert summary["pairs_complete"] and not summary["complete"]
    assert summary["models"] == "pending"
    monkeypatch.undo()
    assert main(["run", str(clip / "clip.mp4"), "--camera", str(clip / "camera.yaml"),
                 "--belt", str(clip / "belt.yaml"), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["models"] == "done" and summary["complete"]
    assert (out / "models" / "manifest.json").is_file()


def test_a_clip_without_pairs_says_why() -> None:
    import numpy as np

    from motionstereo.pipeline.run import no_pair_note

    backwards = no_pair_note(np.linspace(0, -300, 20), 62.0)
    assert "ran backwards" in backwards and "-300.0 mm" in backwards
    assert "did not move" in no_pair_note(np.zeros(10), 62.0)
    short = no_pair_note(np.linspace(0, 40, 5), 99.2, target_disparity_px=66.1)
    assert "40.0 mm" in short and "--target-disparity-px 66.1" in short
    assert "stopped" not in short


def test_a_belt_that_ran_backwards_is_said_so() -> None:
    import numpy as np

    from motionstereo.pipeline.run import belt_reversals, reversal_note

    # forward 20 mm a frame, back 30 mm over frames 4-6, a jitter of 0.1 mm, one step back
    position_mm = np.array([0, 20, 40, 60, 55, 40, 30, 35, 60, 80, 79.9, 60, 70.0])
    reversals = belt_reversals(position_mm)
    assert reversals == [(4, 7, pytest.approx(-30.0)), (11, 12, pytest.approx(-19.9))]
    note = reversal_note(reversals, list(range(100, 113)))
    assert "2 time(s): frames 104-106 (-30.0 mm), frame 111 (-19.9 mm)" in note
    assert belt_reversals(np.linspace(0.0, 100.0, 10)) == []


def test_pairs_longer_than_the_baseline_asked_for_are_said_so() -> None:
    from motionstereo.pipeline.run import long_baseline_note

    note = long_baseline_note([120.0, 123.99, 124.2], 62.0, 0.05)  # lab-sd at 5 fps: 124
    assert note is not None and "120.0-124.2 mm" in note and "62.0 mm" in note
    assert "baselines 124.0 mm" in long_baseline_note([123.97, 123.99], 62.0, 0.05)
    assert long_baseline_note([62.5, 64.0, 61.0], 62.0, 0.05) is None
    assert long_baseline_note([], 62.0, 0.05) is None


@pytest.mark.parametrize("fps", [-5.0, 0.0, float("nan")])
def test_an_image_folder_with_an_impossible_frame_rate_is_refused(tmp_path: Path,
                                                                  fps: float) -> None:
    import cv2
    import numpy as np

    from motionstereo.video.source import open_source

    cv2.imwrite(str(tmp_path / "000000.png"), np.zeros((8, 8), np.uint8))
    with pytest.raises(InputError, match="fps must be a positive number"):
        open_source(tmp_path, fps=fps)


def test_an_image_of_another_size_in_a_folder_is_named(tmp_path: Path) -> None:
    import cv2
    import numpy as np

    from motionstereo.video.source import open_source

    for i in range(3):
        cv2.imwrite(str(tmp_path / f"{i:06d}.png"), np.zeros((8, 12 if i != 1 else 10),
                                                             np.uint8))
    with pytest.raises(InputError, match=r"000001\.png is 10x8, the folder's images are 12x8"):
        list(open_source(tmp_path, fps=10.0))


@pytest.mark.slow
def test_run_reads_an_image_folder_timed_by_fps(clip: Path, tmp_path: Path, capsys) -> None:
    """The same clip as PNG frames: without a timing the error says what to give; with
    ``--fps`` the run's products equal the video's."""
    import cv2
    import numpy as np

    from motionstereo.video.source import open_source

    folder = tmp_path / "frames"
    folder.mkdir()
    for k, (_t, frame) in enumerate(open_source(clip / "clip.mp4")):
        cv2.imwrite(str(folder / f"frame_{k}.png"), frame)  # unpadded: read as numbers
    args = ["--camera", str(clip / "camera.yaml"), "--belt", str(clip / "belt.yaml"),
            "--no-models", "--no-clouds", "--max-pairs", "1"]
    assert main(["run", str(folder), *args, "--out", str(tmp_path / "none")]) == 1
    assert "needs a timing: --fps, --timestamps-from-names" in capsys.readouterr().err
    assert main(["run", str(folder), *args, "--fps", "30", "--out", str(tmp_path / "fps")]) == 0
    assert main(["run", str(clip / "clip.mp4"), *args, "--out", str(tmp_path / "video")]) == 0
    a, b = (np.load(tmp_path / name / "height_mm" / "000000.npy") for name in ("fps", "video"))
    np.testing.assert_array_equal(a, b)
    assert main(["run", str(clip / "clip.mp4"), *args, "--fps", "30",
                 "--out", str(tmp_path / "x")]) == 1
    assert "are for image folders" in capsys.readouterr().err
