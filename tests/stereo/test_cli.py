"""``motionstereo match`` end to end on files."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from motionstereo.cli import main
from motionstereo.io.pfm import read_pfm
from motionstereo.stereo.result import VALID
from tests.helpers.stereo_pairs import synthetic_pair


def test_match_cli_writes_outputs(tmp_path: Path, capsys) -> None:
    left, right, gt = synthetic_pair(80, 160, 9.4, 0.0, seed=2)
    cv2.imwrite(str(tmp_path / "l.png"), left)
    cv2.imwrite(str(tmp_path / "r.png"), right)
    out = tmp_path / "out" / "disp.pfm"
    rc = main(
        [
            "match",
            str(tmp_path / "l.png"),
            str(tmp_path / "r.png"),
            "--disparities",
            "2:16",
            "--preset",
            "default",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    d = read_pfm(out)
    assert d.shape == (80, 160) and d.dtype == np.float32
    assert np.mean(np.abs(d - gt)[:, 24:] < 0.5) > 0.95
    colour = cv2.imread(str(tmp_path / "out" / "disp_color.png"))
    assert colour.shape == (80, 160, 3) and colour.std() > 0
    conf = cv2.imread(str(tmp_path / "out" / "disp_confidence.png"), cv2.IMREAD_UNCHANGED)
    assert conf.shape == (80, 160) and conf.dtype == np.uint8 and conf.max() > 0
    val = cv2.imread(str(tmp_path / "out" / "disp_validity.png"), cv2.IMREAD_UNCHANGED)
    assert val.dtype == np.uint16 and ((val & VALID) != 0).all()
    meta = json.loads((tmp_path / "out" / "disp_config.json").read_text())
    assert meta["min_disparity"] == 2 and meta["num_disparities"] == 16
    assert meta["config"]["cost"] == "census"
    assert "disp.pfm" in capsys.readouterr().out


def test_match_cli_errors(tmp_path: Path, capsys) -> None:
    img = np.zeros((10, 20), np.uint8)
    cv2.imwrite(str(tmp_path / "a.png"), img)
    cv2.imwrite(str(tmp_path / "b.png"), np.zeros((10, 22), np.uint8))
    base = ["match", str(tmp_path / "a.png")]
    assert (
        main(
            base
            + [str(tmp_path / "a.png"), "--disparities", "0:0", "--out", str(tmp_path / "o.pfm")]
        )
        == 1
    )
    assert "empty range" in capsys.readouterr().err
    assert (
        main(
            base
            + [str(tmp_path / "b.png"), "--disparities", "0:8", "--out", str(tmp_path / "o.pfm")]
        )
        == 1
    )
    assert "differ in size" in capsys.readouterr().err
    assert (
        main(
            base
            + [str(tmp_path / "nope.png"), "--disparities", "0:8", "--out", str(tmp_path / "o.pfm")]
        )
        == 1
    )
    assert "cannot read" in capsys.readouterr().err
    assert (
        main(
            base + [str(tmp_path / "a.png"), "--disparities", "x", "--out", str(tmp_path / "o.pfm")]
        )
        == 1
    )
    assert "MIN:NUM" in capsys.readouterr().err
    assert (
        main(
            base
            + [
                str(tmp_path / "a.png"),
                "--disparities",
                "0:8",
                "--preset",
                "zzz",
                "--out",
                str(tmp_path / "o.pfm"),
            ]
        )
        == 1
    )
    assert "unknown matcher preset" in capsys.readouterr().err
    assert not (tmp_path / "o.pfm").exists()


def test_match_cli_takes_a_negative_disparity_range(tmp_path: Path) -> None:
    """``--disparities -4:16`` (argparse alone takes ``-4:16`` for an option): a pair whose
    right image is shifted the other way, disparity -2.6, is matched in that range."""
    left, right, gt = synthetic_pair(80, 160, -2.6, 0.0, seed=3)
    cv2.imwrite(str(tmp_path / "l.png"), left)
    cv2.imwrite(str(tmp_path / "r.png"), right)
    out = tmp_path / "disp.pfm"
    assert main(["match", str(tmp_path / "l.png"), str(tmp_path / "r.png"),
                 "--disparities", "-4:16", "--out", str(out)]) == 0
    meta = json.loads((tmp_path / "disp_config.json").read_text())
    assert meta["min_disparity"] == -4 and meta["num_disparities"] == 16
    d = read_pfm(out)
    assert np.mean(np.abs(d - gt)[:, 8:-8] < 0.5) > 0.9
