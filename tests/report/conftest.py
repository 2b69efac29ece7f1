"""One real run for the report tests: a rendered clip with three objects and dropped frames,
reconstructed by ``motionstereo run`` (models and report included) into a folder whose name
is hostile HTML."""

from __future__ import annotations

import pytest

from motionstereo.belt.geometry import save_belt
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry
from tests.helpers.report_runs import HOSTILE_NAME, ReportRun

_OBJECTS = [
    {"kind": "box", "size_mm": [120.0, 70.0, 40.0], "position_mm": [-330.0, -80.0],
     "yaw_deg": 20.0, "tint": [0.9, 0.5, 0.3]},
    {"kind": "fish", "size_mm": [200.0, 50.0, 40.0], "position_mm": [-420.0, 90.0],
     "yaw_deg": -30.0, "tint": [0.6, 0.7, 0.8]},
    {"kind": "pyramid", "size_mm": [150.0, 150.0, 100.0], "position_mm": [-560.0, -20.0],
     "yaw_deg": 35.0},
]


@pytest.fixture(scope="session")
def report_run(tmp_path_factory: pytest.TempPathFactory) -> ReportRun:
    """640x360, 14 frames, three objects crossing the view, a recorder that drops frames;
    ``motionstereo run`` with its models stage and report."""
    from motionstereo.cli import main

    root = tmp_path_factory.mktemp("report")
    clip = root / "clip"
    scene = load_scene("lab-sd", {"frames": 14, "objects": _OBJECTS,
                                  "camera": {"motion_blur_samples": 1},
                                  "recorder": {"drop_probability": 0.12, "max_burst": 1}})
    render_clip(scene, clip)
    save_belt(true_belt_geometry(clip), clip / "belt.yaml")
    run = ReportRun(clip, root / HOSTILE_NAME)
    assert main(["run", *run.cli_inputs(), "--out", str(run.out)]) == 0
    return run
