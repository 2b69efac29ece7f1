"""``motionstereo calibrate-camera`` end to end."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest

from motionstereo.camera.formats import load_camera
from motionstereo.cli import main

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"


@pytest.mark.skipif(not DATA.is_dir(), reason="shared data not present")
def test_cli_fisheye(tmp_path: Path, capsys) -> None:
    out, report = tmp_path / "camera.yaml", tmp_path / "report.json"
    rc = main(
        [
            "calibrate-camera",
            str(DATA / "fisheye-ros"),
            "--board",
            "8x6",
            "--square-mm",
            "1",
            "--fisheye",
            "--out",
            str(out),
            "--report",
            str(report),
            "--coverage-png",
            str(tmp_path / "coverage.png"),
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "per-view RMS" in text and "coverage" in text and "warning:" in text
    cam = load_camera(out)
    assert cam.model == "fisheye"
    doc = json.loads(report.read_text())
    assert len(doc["per_view_rms_px"]) >= 20 and "corners_reached" in doc
    fig = cv2.imread(str(tmp_path / "coverage.png"))
    assert fig is not None and fig.shape[1] == 800 and fig[..., 1].max() > 150


def test_cli_errors(tmp_path: Path, capsys) -> None:
    rc = main(
        [
            "calibrate-camera",
            str(tmp_path),
            "--board",
            "9x6",
            "--square-mm",
            "25",
            "--out",
            str(tmp_path / "c.yaml"),
        ]
    )
    assert rc == 1 and "no images found" in capsys.readouterr().err
    rc = main(
        [
            "calibrate-camera",
            str(tmp_path),
            "--board",
            "nine",
            "--square-mm",
            "25",
            "--out",
            str(tmp_path / "c.yaml"),
        ]
    )
    assert rc == 1 and "--board" in capsys.readouterr().err
