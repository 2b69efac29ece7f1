"""Helpers shared by the pipeline tests: rendered clips and a run's pairs.csv."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from motionstereo.synth import load_scene, render_clip

#: a belt without texture (the lab belt's texture replaced), for the plain-belt cases
PLAIN_BELT: dict[str, Any] = {
    "texture": {"kind": "plain", "mean": 0.82, "contrast": 0.01, "feature_mm": 4.0}}


def render_preset(folder: Path, preset: str, **overrides: Any) -> Path:
    """Render ``preset`` with scene ``overrides`` into ``folder``; returns ``folder``."""
    render_clip(load_scene(preset, overrides), folder)
    return folder


def read_pairs_csv(out: Path) -> list[dict[str, str]]:
    """The rows of a run's ``pairs.csv``."""
    with open(out / "pairs.csv", newline="") as fh:
        return list(csv.DictReader(fh))
