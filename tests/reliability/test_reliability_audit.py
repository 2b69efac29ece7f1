"""Issue 15, audited case by case: what the first pass left open, each now a test.

The summary is written last of all (after the models stage); the models stage verifies its
own products before it skips; products no record lists are removed; a full disk names the
file even where the kernel's error names none (the lock too); two processes never hold one
folder; ``evaluate`` matches the run against the fingerprints the renderer recorded (and a
binocular run's); a video without a declared frame count is checked against its declared
duration; a belt file remembers the camera it was made for even when it only names a camera
file; numbers inside text options (``--roi``, ``--roi-corners``, ``--corners``,
``--azimuths-deg``) are checked; ``match`` fails loudly when a side product cannot be
written.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import socket
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from motionstereo.belt.geometry import load_belt, save_belt
from motionstereo.camera.formats import load_camera, save_camera
from motionstereo.cli import main
from motionstereo.errors import InputError
from motionstereo.io.lock import LOCK_NAME
from motionstereo.synth.truth import true_belt_geometry
from tests.helpers.reliability_clips import calibrated_clip


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return calibrated_clip(tmp_path_factory.mktemp("clip"), 5)


def _argv(clip: Path, out: Path, *extra: str, belt: Path | None = None,
          camera: Path | None = None) -> list[str]:
    return ["run", str(clip / "clip.mp4"), "--camera", str(camera or clip / "camera.yaml"),
            "--belt", str(belt or clip / "belt.yaml"), "--out", str(out), "--no-report", *extra]


@pytest.fixture(scope="module")
def finished(clip: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished run of ``clip`` with its models (copy it before changing it)."""
    out = tmp_path_factory.mktemp("finished") / "out"
    assert main(_argv(clip, out, "--no-clouds")) == 0
    return out


def _copy(run: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(run, tmp_path / "out"))


def _one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if "error" in line]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


# ---------------------------------------------------------------- (2) summary written last
@pytest.mark.slow  # ~10 s here: a run with models, or a render
def test_the_summary_is_complete_only_after_the_models_stage(
    clip: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """While the models stage runs, summary.json says it is not complete; a run stopped in
    the middle of that stage stays not complete (and evaluate says why), and ``models``
    finishes it."""
    from motionstereo.reconstruct import model_files

    seen = []
    real_build = model_files.build_object_models

    def watching(out: Path, **kwargs: object) -> dict:
        seen.append(_summary(Path(out)))  # what a kill at the stage's start would leave
        return real_build(out, **kwargs)

    def killed(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt  # stopped while the first track's model is written

    monkeypatch.setattr(model_files, "build_object_models", watching)
    monkeypatch.setattr(model_files, "_finish_track", killed)
    out = tmp_path / "out"
    assert main(_argv(clip, out, "--no-clouds")) == 130
    assert seen and seen[0]["complete"] is False and seen[0]["models"] == "pending"
    assert seen[0]["pairs_complete"] is True
    state = _summary(out)
    assert state["complete"] is False and state["models"] == "pending"
    assert not (out / "models" / "manifest.json").exists()
    capsys.readouterr()
    assert main(["evaluate", str(out), "--truth", str(clip)]) == 1
    assert "models stage did not finish" in _one_error_line(capsys.readouterr().err)
    monkeypatch.undo()
    assert main(["models", str(out), "--no-views"]) == 0
    state = _summary(out)
    assert state["complete"] is True and state["models"] == "done"
    assert (out / "models" / "manifest.json").is_file() and (out / "tracks.csv").is_file()


@pytest.mark.slow
def test_a_run_without_models_is_complete_at_once(finished: Path, clip: Path,
                                                  tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main(_argv(clip, out, "--no-clouds", "--no-models", "--max-pairs", "1")) == 0
    state = _summary(out)
    assert state["complete"] is True and "models" not in state
    state = _summary(finished)  # with its models: complete, and the models say done
    assert state["complete"] is True and state["models"] == "done"


# ------------------------------------------------ (2) the models stage checks its products
def test_the_models_stage_redoes_missing_or_damaged_models(finished: Path, tmp_path: Path,
                                                           caplog: pytest.LogCaptureFixture
                                                           ) -> None:
    import logging

    from motionstereo.reconstruct.model_files import build_object_models

    out = _copy(finished, tmp_path)
    models = sorted((out / "models").glob("*.ply"))
    views = sorted((out / "views").rglob("*.png"))
    assert models and views
    clean = {p: p.read_bytes() for p in [*models, *views, out / "tracks.csv"]}
    assert build_object_models(out)["skipped"]  # intact: nothing to do
    models[0].unlink()
    views[-1].write_bytes(b"\0" * views[-1].stat().st_size)
    with caplog.at_level(logging.INFO, logger="motionstereo"):
        result = build_object_models(out)
    assert not result["skipped"]
    assert f"{models[0].relative_to(out)} is missing" in caplog.text
    for path, data in clean.items():  # remade as they were
        assert path.read_bytes() == data, path
    assert build_object_models(out)["skipped"]


# -------------------------------------------- (2) products of pairs that no record lists
def test_a_rerun_removes_products_no_record_lists(finished: Path, clip: Path,
                                                  tmp_path: Path) -> None:
    """A run killed between a pair's products and its record leaves products that name no
    pair of the folder, and half-written ``.part`` files: a rerun leaves none of them."""
    out = _copy(finished, tmp_path)
    before = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    strays = [out / "height_mm" / "000009.npy", out / "colour" / "000009.png",
              out / "clouds" / "000009.ply", out / "depth_mm" / "000000.png.part",
              out / "pairs" / "000009.json.part"]
    (out / "clouds").mkdir(exist_ok=True)
    for stray in strays:
        stray.write_bytes(b"left by a killed run")
    assert main(_argv(clip, out, "--no-clouds")) == 0
    assert not [s for s in strays if s.exists()]
    after = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    assert after == before


# ---------------------------------------------------------- (5) a full disk names the file
def test_a_full_disk_names_the_file_the_kernel_does_not(
    clip: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """write() on a full disk fails with ENOSPC and no file name; the one error line still
    names the file, for a product and for the lock."""
    import motionstereo.io.atomic as atomic
    import motionstereo.io.lock as lock

    def full(path: Path, data: bytes) -> None:
        with open(path, "wb") as fh:
            fh.write(data[:1])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # as write(2) reports it

    monkeypatch.setattr(atomic, "_write", full)
    out = tmp_path / "out"
    assert main(_argv(clip, out, "--no-models")) == 1
    line = _one_error_line(capsys.readouterr().err)
    assert "disk is full" in line and f"{out}{os.sep}" in line
    assert not list(out.rglob("*.part")) and not (out / LOCK_NAME).exists()
    monkeypatch.undo()

    def no_space(*args: object, **kwargs: object) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(lock.json, "dump", no_space)
    other = tmp_path / "other"
    assert main(_argv(clip, other, "--no-models")) == 1
    line = _one_error_line(capsys.readouterr().err)
    assert str(other / LOCK_NAME) in line and "disk is full" in line
    assert list(other.iterdir()) == []  # no empty lock (nor its temporary file) behind


# ------------------------------------------------------------- (1) one holder at a time
_HOLDER = textwrap.dedent("""
    import os, pathlib, sys, time
    import motionstereo.io.lock as lock
    from motionstereo.errors import InputError
    from motionstereo.io.lock import output_lock
    folder, log, ready, n = sys.argv[1], sys.argv[2], pathlib.Path(sys.argv[3]), int(sys.argv[4])
    read = lock._read
    def slow_read(path):  # a slow file system: what was read may be old when acted on
        holder = read(path)
        time.sleep(0.05)
        return holder
    lock._read = slow_read
    (ready / str(os.getpid())).touch()
    while len(list(ready.iterdir())) < n:  # all imported: start together
        pass
    try:
        with output_lock(folder):
            with open(log, "a") as fh:
                fh.write("in\\n")
            time.sleep(2.0)  # longer than the others take to try
    except InputError:
        with open(log, "a") as fh:
            fh.write("refused\\n")
""")


@pytest.mark.parametrize("stale", [False, True])
def test_processes_starting_together_never_share_a_folder(tmp_path: Path,
                                                          stale: bool) -> None:
    """Six processes take one folder's lock at the same instant (with a stale lock there
    or none), on a file system slow enough that a lock read may be stale when acted on:
    exactly one holds it, the others are refused."""
    folder = tmp_path / "out"
    folder.mkdir()
    if stale:  # a killed run's lock: every process finds it stale at once
        dead = subprocess.Popen([sys.executable, "-c", "pass"])
        dead.wait()
        (folder / LOCK_NAME).write_text(json.dumps({"pid": dead.pid,
                                                    "host": socket.gethostname()}))
    log, ready = tmp_path / "log", tmp_path / "ready"
    ready.mkdir()
    procs = [subprocess.Popen([sys.executable, "-c", _HOLDER, str(folder), str(log),
                               str(ready), "6"]) for _ in range(6)]
    for proc in procs:
        assert proc.wait(timeout=60) == 0
    lines = log.read_text().split()
    assert sorted(lines) == ["in", *["refused"] * 5], lines
    assert not (folder / LOCK_NAME).exists() and list(folder.iterdir()) == []


def test_evaluate_holds_the_folder_and_a_rerun_drops_old_scores(
    finished: Path, clip: Path, tmp_path: Path,
) -> None:
    from motionstereo.evaluate.reconstruction import evaluate_run

    out = _copy(finished, tmp_path)
    (out / LOCK_NAME).write_text(json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                             "command": "run"}))
    with pytest.raises(InputError, match="another run is writing here"):
        evaluate_run(out, clip, cloud_pairs=0)
    (out / LOCK_NAME).unlink()
    evaluate_run(out, clip, cloud_pairs=0)
    assert (out / "evaluation.json").is_file()
    # other settings redo the pairs: the scores of the old products must go with them
    assert main(_argv(clip, out, "--no-clouds", "--no-models", "--max-pairs", "1")) == 0
    assert not (out / "evaluation.json").exists()


# --------------------------------------------------- (4) the truth's recorded fingerprints
def test_the_renderer_records_its_clips_fingerprints(clip: Path) -> None:
    from motionstereo.video.fingerprint import clip_fingerprint

    recorded = json.loads((clip / "truth" / "clips.json").read_text())
    assert recorded == {"clip.mp4": clip_fingerprint(clip / "clip.mp4")}
    assert recorded["clip.mp4"].startswith("sha256:")


@pytest.mark.slow  # ~10 s here: a run with models, or a render
def test_evaluate_trusts_the_fingerprints_the_renderer_recorded(
    finished: Path, clip: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    """A truth folder whose video was deleted still belongs to the run; one whose video was
    replaced by the run's clip does not (its frames are another clip's)."""
    from motionstereo.evaluate.reconstruction import check_truth_belongs
    from motionstereo.synth import load_scene, render_clip

    out = _copy(finished, tmp_path)
    slim = tmp_path / "slim"
    shutil.copytree(clip / "truth", slim / "truth")  # the truth without its video
    record = check_truth_belongs(out, slim)
    assert record["matches"] is True
    assert record["truth_fingerprints_from"] == "recorded by the renderer"
    other = render_clip(load_scene("lab-sd", {"frames": 5, "seed": 11}), tmp_path / "other")
    shutil.copy(clip / "clip.mp4", other / "clip.mp4")  # the run's clip, another truth
    assert main(["evaluate", str(out), "--truth", str(other)]) == 1
    line = _one_error_line(capsys.readouterr().err)
    assert "another clip" in line and "recorded by the renderer" in line
    (other / "truth" / "clips.json").unlink()  # an older render: computed from its video
    assert check_truth_belongs(out, other)["truth_fingerprints_from"] == (
        "computed from the folder's videos")
    (other / "truth" / "clips.json").write_text("[1, 2]")
    with pytest.raises(InputError, match=r"clips\.json: must map each video"):
        check_truth_belongs(out, other)


@pytest.mark.slow
def test_a_binocular_run_is_checked_against_its_truth(clip: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    from motionstereo.pipeline.run_binocular import run_binocular
    from motionstereo.synth import load_scene, render_clip
    from motionstereo.synth.truth import true_rig

    bino = render_clip(load_scene("binocular", {"frames": 2, "camera": {
        "image_size": [320, 180], "focal_px": [250.0, 250.0],
        "principal_point_px": [160.4, 89.3]}}), tmp_path / "bino")
    out = tmp_path / "out"
    summary = run_binocular(bino / "left.mp4", bino / "right.mp4", true_rig(bino),
                            true_belt_geometry(bino), out, max_pairs=1, clouds="none")
    recorded = json.loads((bino / "truth" / "clips.json").read_text())
    assert summary["clip_fingerprints"]["left"] == recorded["left.mp4"]
    capsys.readouterr()
    assert main(["evaluate", str(out), "--truth", str(clip)]) == 1  # the monocular clip's
    assert "another clip" in _one_error_line(capsys.readouterr().err)
    assert main(["evaluate", str(out), "--truth", str(bino), "--json"]) == 0
    assert json.loads((out / "evaluation.json").read_text())["truth"]["matches"] is True


# -------------------------------------------- (6) a video that declares only its duration
@pytest.fixture(scope="module")
def matroska(clip: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The clip remuxed to Matroska (which declares a duration, not a frame count), whole
    and cut where its fourth frame begins."""
    import av

    folder = tmp_path_factory.mktemp("mkv")
    whole, cut = folder / "clip.mkv", folder / "cut.mkv"
    with av.open(str(clip / "clip.mp4")) as src, av.open(str(whole), "w") as dst:
        stream = dst.add_stream_from_template(src.streams.video[0])
        for packet in src.demux(src.streams.video[0]):
            if packet.dts is not None:
                packet.stream = stream
                dst.mux(packet)
    with av.open(str(whole)) as container:
        assert not container.streams.video[0].frames  # no count: the duration must do
        starts = [p.pos for p in container.demux(container.streams.video[0]) if p.size]
    cut.write_bytes(whole.read_bytes()[: starts[3]])
    return whole, cut


def test_a_cut_video_without_a_frame_count_says_which_frames_are_missing(
    matroska: tuple[Path, Path], clip: Path, tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    import warnings

    from motionstereo.video.source import open_source

    whole, cut = matroska
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the whole file: no warning
        assert len(list(open_source(whole))) == 5
    out = tmp_path / "out"
    code = main(["run", str(cut), "--camera", str(clip / "camera.yaml"), "--belt",
                 str(clip / "belt.yaml"), "--out", str(out), "--no-models", "--no-report"])
    assert code == 0
    err = capsys.readouterr().err
    summary = _summary(out)
    assert summary["frames"] == 3
    missing = [w for w in summary["warnings"] if "declares 0.1" in w and "missing" in w]
    assert len(missing) == 1, summary["warnings"]
    assert "about 2 frame(s), 3-4, are missing" in missing[0] and str(cut) in missing[0]
    assert missing[0] in err


# --------------------------------------------------- (7) the camera a belt was made for
def _longer_lens(camera_path: Path, out: Path) -> Path:
    camera = load_camera(camera_path)
    K = np.array(camera.camera_matrix, float)
    K[0, 0] *= 1.1
    K[1, 1] *= 1.1
    return save_camera(replace(camera, camera_matrix=K), out)


def test_a_belt_naming_a_camera_file_remembers_the_camera(clip: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]
                                                          ) -> None:
    """The camera file a belt names is overwritten by another calibration: the belt still
    knows the camera it was made for, so the new camera is refused and the old one is not."""
    camera = shutil.copy(clip / "camera.yaml", tmp_path / "camera.yaml")
    belt = save_belt(true_belt_geometry(clip).with_camera_path(camera), tmp_path / "belt.yaml")
    assert "made_for_camera" in belt.read_text()
    _longer_lens(clip / "camera.yaml", Path(camera))  # recalibrated over the same file
    assert main(_argv(clip, tmp_path / "a", "--no-models", belt=belt, camera=Path(camera))) == 1
    line = _one_error_line(capsys.readouterr().err)
    assert "made for another camera" in line and "focal length 500.0 vs 550.0" in line
    geo = load_belt(belt)  # read alone: the camera it names now, and the one it was made for
    assert geo.camera.focal_px[0] == pytest.approx(550.0)
    assert geo.calibrated_camera.focal_px[0] == pytest.approx(500.0)


def test_a_belt_for_another_camera_allowed_is_a_warning_everywhere(
    clip: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    other = _longer_lens(clip / "camera.yaml", tmp_path / "other.yaml")
    out = tmp_path / "out"
    assert main(_argv(clip, out, "--no-models", "--no-clouds", "--max-pairs", "1",
                      "--allow-other-camera", camera=other)) == 0
    err = capsys.readouterr().err
    warning = [w for w in _summary(out)["warnings"] if "made for another camera" in w]
    assert len(warning) == 1 and "--allow-other-camera" in warning[0] and warning[0] in err
    # the run's own belt.yaml keeps the camera it was made for: it does not launder it
    assert load_belt(out / "belt.yaml").calibrated_camera.focal_px[0] == pytest.approx(500.0)
    argv = ["belt-motion", str(clip / "clip.mp4"), "--camera", str(other), "--belt",
            str(clip / "belt.yaml"), "--out", str(tmp_path / "m.csv"), "--max-frames", "2"]
    assert main(argv) == 1
    assert "another camera" in _one_error_line(capsys.readouterr().err)
    assert main([*argv, "--allow-other-camera"]) == 0
    assert "made for another camera" in capsys.readouterr().err


def test_run_binocular_refuses_a_belt_for_another_camera(clip: Path, tmp_path: Path) -> None:
    import cv2

    from motionstereo.camera.rig import StereoRig
    from motionstereo.pipeline.run_binocular import run_binocular

    cam = load_camera(_longer_lens(clip / "camera.yaml", tmp_path / "other.yaml"))
    R, T = np.eye(3), np.array([[-60.0], [0.0], [0.0]])
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(cam.camera_matrix, cam.dist_coeffs,
                                                cam.camera_matrix, cam.dist_coeffs,
                                                cam.image_size, R, T, alpha=0)
    rig = StereoRig(left=cam, right=cam, R=R, T=T.ravel(), R1=R1, R2=R2, P1=P1, P2=P2, Q=Q,
                    rectified_size=cam.image_size, rms_px=0.3)
    with pytest.raises(InputError, match=r"made for another camera .*focal length"):
        run_binocular(clip / "clip.mp4", clip / "clip.mp4", rig, true_belt_geometry(clip),
                      tmp_path / "out")


# ------------------------------------------------- (3) numbers inside text options
@pytest.mark.parametrize(("extra", "option", "problem"), [
    (["--roi", "0,0,nan,4"], "--roi", "finite"),
    (["--roi", "1e999,0,5,5"], "--roi", "finite"),
    (["--roi", "a,b,c,d"], "--roi", "numbers"),
    (["--roi", "0,0,-5,5"], "--roi", "w, h >= 1"),
    (["--roi", "0,0,5000,5"], "--roi", "does not lie inside the aligned image"),
    (["--roi-corners", "1,2,3,4,5,6,7,nan"], "--roi-corners", "finite"),
    (["--roi-corners", "0,0,0,0,0,0,0,0"], "--roi-corners", "enclose no part"),
    (["--roi-corners", "x"], "--roi-corners", "need 8 numbers"),
])
def test_calibrate_belt_checks_the_numbers_in_its_text_options(
    clip: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str],
    option: str, problem: str,
) -> None:
    out = tmp_path / "belt.yaml"
    argv = ["calibrate-belt", "--camera", str(clip / "camera.yaml"), "--corners",
            "10,10,600,10,600,300,10,300", "--belt-width-mm", "600", "--out", str(out)]
    assert main([*argv, *extra]) == 1
    line = _one_error_line(capsys.readouterr().err)
    assert f"{option}:" in line and problem in line
    assert not out.exists()


@pytest.mark.parametrize("value", ["nan,3", "inf", "10,1e999"])
def test_models_checks_its_angles(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                  value: str) -> None:
    assert main(["models", str(tmp_path), "--azimuths-deg", value]) == 1
    line = _one_error_line(capsys.readouterr().err)
    assert "--azimuths-deg" in line and "finite" in line


# --------------------------------------------------- (5) outputs that cannot be written
def test_match_fails_when_a_side_product_cannot_be_written(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]
                                                           ) -> None:
    import cv2

    image = np.random.default_rng(0).integers(0, 255, (40, 64), np.uint8)
    for name in ("l.png", "r.png"):
        cv2.imwrite(str(tmp_path / name), image)
    (tmp_path / "d_color.png").mkdir()  # where the colour map goes: cv2.imwrite said False
    assert main(["match", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "--disparities",
                 "0:8", "--out", str(tmp_path / "d.pfm")]) == 1
    assert "d_color.png" in _one_error_line(capsys.readouterr().err)


def test_an_output_folder_that_is_a_file_or_forbidden_is_named(
    clip: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    a_file = tmp_path / "a-file"
    a_file.write_text("not a folder")
    assert main(_argv(clip, a_file, "--no-models")) == 1
    assert f"{a_file}: is a file, not a folder" in _one_error_line(capsys.readouterr().err)
    # (tests run as root here, so a folder without write permission is simulated)
    real_mkdir = Path.mkdir

    def forbidden(self: Path, *args: object, **kwargs: object) -> None:
        if self == tmp_path / "locked" / "out":
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(self))
        real_mkdir(self, *args, **kwargs)

    monkeypatch.setattr(Path, "mkdir", forbidden)
    assert main(_argv(clip, tmp_path / "locked" / "out", "--no-models")) == 1
    line = _one_error_line(capsys.readouterr().err)
    assert str(tmp_path / "locked" / "out") in line and "no permission to write" in line


def test_an_image_folder_whose_first_image_is_of_another_size_names_it(
    clip: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    """The folder's first image sets no standard: the camera's size does (the run said only
    'frame is 600x360, the camera is 640x360', naming nothing)."""
    import cv2

    folder = tmp_path / "frames"
    folder.mkdir()
    for i, width in enumerate((600, 640, 640)):
        cv2.imwrite(str(folder / f"{i:06d}.png"), np.zeros((360, width, 3), np.uint8))
    argv = ["--camera", str(clip / "camera.yaml"), "--belt", str(clip / "belt.yaml"),
            "--fps", "30"]
    assert main(["run", str(folder), *argv, "--out", str(tmp_path / "out"), "--no-models"]) == 1
    line = _one_error_line(capsys.readouterr().err)
    assert "image 000000.png is 600x360, the camera's frames are 640x360" in line
    assert str(folder) in line
    argv = ["belt-motion", str(folder), *argv, "--out", str(tmp_path / "m.csv")]
    assert main(argv) == 1
    assert "image 000000.png is 600x360" in _one_error_line(capsys.readouterr().err)
