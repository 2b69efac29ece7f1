"""A binocular run resumes as a monocular one does: the pairs an earlier run completed with the
same settings are kept (not matched), a damaged one is redone, and the products end as those
of a run from scratch; other settings redo every pair."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest

from motionstereo.pipeline.run_binocular import run_binocular
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry, true_rig


@pytest.fixture(scope="module")
def bino(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("bino")
    render_clip(load_scene("binocular", {"frames": 3, "camera": {
        "image_size": [640, 360], "focal_px": [500.0, 500.0],
        "principal_point_px": [320.9, 178.65], "motion_blur_samples": 1}}), folder)
    return folder


def _run(bino: Path, out: Path, **options: object) -> dict:
    return run_binocular(bino / "left.mp4", bino / "right.mp4", true_rig(bino),
                         true_belt_geometry(bino), out, **options)


def _products(out: Path) -> dict[str, bytes]:
    """Every per-pair product and table but those that record timings."""
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file() and p.parent.name != "pairs"
            and p.name not in ("summary.json", "pairs.csv", "run_settings.json", ".lock")}


@pytest.mark.slow
def test_a_binocular_rerun_keeps_the_finished_pairs(bino: Path, tmp_path: Path,
                                                    caplog) -> None:
    clean, out = tmp_path / "clean", tmp_path / "out"
    first = _run(bino, clean)
    assert first["pairs"] == 3 and first["pairs_matched_this_run"] == 3
    want = _products(clean)
    _run(bino, out)
    (out / "height_mm" / "000001.npy").unlink()  # a damaged pair: redone, the others kept
    with caplog.at_level(logging.INFO, logger="motionstereo"):
        again = _run(bino, out)
    assert "000001.npy is missing" in caplog.text
    assert again["pairs_matched_this_run"] == 1 and again["complete"]
    assert _products(out) == want  # the products of a run from scratch, byte for byte
    assert again["objects_found"] == first["objects_found"]
    assert _run(bino, out)["pairs_matched_this_run"] == 0
    # another setting: every pair is redone (and the folder holds what it asks for)
    other = _run(bino, out, products="heights,foreground")
    assert other["pairs_matched_this_run"] == 3 and other["products"] == ["heights",
                                                                         "foreground"]
    assert not list(out.glob("colour/*.png"))
    settings = json.loads((out / "run_settings.json").read_text())
    assert settings["mode"] == "binocular" and settings["products"] == ["heights", "foreground"]
    assert _run(bino, out, products="heights,foreground",
                resume=False)["pairs_matched_this_run"] == 3
