"""Acceptance on the renderer's ``chessboard-intrinsics`` clips (both lens models).

The presets are rendered at half resolution (focal length halved with the image, so the same
field of view and board poses) and without supersampling, to keep the test fast.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from motionstereo.camera.calibrate import BoardSpec, calibrate_camera
from motionstereo.camera.formats import load_camera
from tests.helpers.camera_synth_truth import truth_projected_error_px

synth_scene = pytest.importorskip("motionstereo.synth.scene")
synth_clip = pytest.importorskip("motionstereo.synth.clip")


def _render(preset: str, out: Path) -> Path:
    base = synth_scene.load_scene(preset)
    cam = base["camera"]
    overrides = {
        "frames": 20,
        "camera": {
            "image_size": [cam["image_size"][0] // 2, cam["image_size"][1] // 2],
            "focal_px": [f / 2 for f in cam["focal_px"]],
            "principal_point_px": [(c + 0.5) / 2 - 0.5 for c in cam["principal_point_px"]],
            "supersample": 1,
        },
    }
    return synth_clip.render_clip(synth_scene.load_scene(preset, overrides), out)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("preset", "model"),
    [("chessboard-intrinsics", "pinhole"), ("chessboard-intrinsics-fisheye", "fisheye")],
)
def test_chessboard_intrinsics(tmp_path: Path, preset: str, model: str) -> None:
    clip = _render(preset, tmp_path / preset)
    truth = load_camera(clip / "camera.yaml")
    assert truth.model == model
    res = calibrate_camera(clip / "clip.mp4", BoardSpec(9, 6, 25.0), model=model)
    assert len(res.views) >= 15
    for est, true in zip(res.camera.focal_px, truth.focal_px, strict=True):
        assert est == pytest.approx(true, rel=0.003)
    assert truth_projected_error_px(res, truth, clip) < 0.2
