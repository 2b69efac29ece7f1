"""Session fixtures: rendered aligned clips (see :mod:`segment_truth`), rendered once."""

from __future__ import annotations

import pytest

from motionstereo.synth import load_scene
from tests.helpers.segment_truth import Frame, render_clip


@pytest.fixture(scope="session")
def lab_clip() -> list[Frame]:
    """Four consecutive ``lab-sd`` frames (640x360, pyramid fully in view, 13.3 px/frame)."""
    return render_clip("lab-sd", [12, 13, 14, 15])


@pytest.fixture(scope="session")
def camo_clip() -> list[Frame]:
    """``lab-sd`` with the pyramid printed exactly like the belt (colour cannot find it)."""
    scene = load_scene("lab-sd")
    belt = scene["belt"]
    obj = dict(scene["objects"][0])
    obj["tint"] = list(belt["tint"])
    obj["texture"] = dict(belt["texture"])
    return render_clip("lab-sd", [12, 13, 14, 15], {"objects": [obj]})


@pytest.fixture(scope="session")
def sea_clip() -> list[Frame]:
    """Three consecutive ``sea`` frames at 640x360 (six fish, two touching) plus a later one."""
    camera = {
        "image_size": [640, 360],
        "focal_px": [280.0, 280.0],
        "principal_point_px": [320.0, 180.0],
    }
    return render_clip("sea", [20, 21, 22, 32], {"camera": camera})
