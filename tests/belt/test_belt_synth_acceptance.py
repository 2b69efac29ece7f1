"""Acceptance on the renderer's ``chessboard-belt`` clip: the lab rig, a 10-degree tilted
camera, and a belt running diagonally (30 degrees) through the image.

Rendered at half resolution (focal length halved with the image) without supersampling and
with a faster belt, so the board crosses the view in 16 frames and the test stays fast.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from motionstereo.belt.estimate import estimate_from_board_clip
from motionstereo.belt.geometry import load_belt
from motionstereo.camera.calibrate import BoardSpec
from motionstereo.camera.formats import load_camera
from motionstereo.cli import main
from tests.helpers.belt_truth_check import score_against_truth

synth_scene = pytest.importorskip("motionstereo.synth.scene")
synth_clip = pytest.importorskip("motionstereo.synth.clip")


def _render(out: Path, **camera: object) -> Path:
    base = synth_scene.load_scene("chessboard-belt")["camera"]
    overrides = {
        "frames": 16,
        "camera": {
            "image_size": [base["image_size"][0] // 2, base["image_size"][1] // 2],
            "focal_px": [f / 2 for f in base["focal_px"]],
            "principal_point_px": [(c + 0.5) / 2 - 0.5 for c in base["principal_point_px"]],
            "supersample": 1,
            "motion_blur_samples": 1,
            **camera,
        },
        "belt": {
            "speed": {"profile": "constant", "speed_mm_s": 1200.0},
            "chessboard": {
                "inner_corners": [9, 6],
                "square_mm": 25.0,
                "position_mm": [-300.0, 0.0],
                "yaw_deg": 0.0,
            },
        },
    }
    return synth_clip.render_clip(synth_scene.load_scene("chessboard-belt", overrides), out)


CASES = {
    "lab": {},
    "tilted-diagonal": {"tilt_deg": [10.0, 0.0], "belt_direction_deg": 30.0},
}


@pytest.fixture(scope="module", params=list(CASES))
def clip(request, tmp_path_factory) -> Path:
    return _render(tmp_path_factory.mktemp(request.param), **CASES[request.param])


@pytest.mark.slow
def test_chessboard_belt(clip: Path) -> None:
    camera = load_camera(clip / "camera.yaml")
    geo = estimate_from_board_clip(clip / "clip.mp4", camera, BoardSpec(9, 6, 25.0))
    sc = score_against_truth(geo, clip / "truth" / "rig.json")
    assert sc["u_span_px"] > 0.8 * camera.width  # points tracked across the full width
    assert sc["drift_px"] < 0.05
    assert abs(sc["scale_rel_err"]) < 0.002  # the aligned image has the scale it claims
    assert abs(sc["px_per_mm_rel_err"]) < 0.002  # and it is the renderer's f / Z_b
    assert abs(sc["zb_err_mm"]) < 1.0
    _, _, w, h = geo.roi
    assert w > 0.5 * camera.width and h > 0.3 * camera.height


@pytest.mark.slow
def test_cli_calibrate_belt(clip: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "belt.yaml"
    rc = main(
        [
            "calibrate-belt",
            str(clip / "clip.mp4"),
            "--camera",
            str(clip / "camera.yaml"),
            "--board",
            "9x6",
            "--square-mm",
            "25",
            "--out",
            str(out),
            "--preview",
            str(tmp_path / "aligned.png"),
        ]
    )
    assert rc == 0 and (tmp_path / "aligned.png").is_file()
    assert "belt distance" in capsys.readouterr().out
    geo = load_belt(out)
    assert abs(score_against_truth(geo, clip / "truth" / "rig.json")["zb_err_mm"]) < 1.0
