"""Helpers of the batch tests that the test modules import (a conftest cannot be imported
by name: ``from conftest import`` finds whichever conftest came first)."""

from __future__ import annotations

from pathlib import Path


def write_manifest(path: Path, clips: dict[str, Path], ids: dict[str, str] | None = None,
                   extra: str = "") -> Path:
    """A CSV manifest of ``clips`` (clip id -> folder) with metadata columns vessel and
    haul, and a start time for the first."""
    lines = ["clip,camera,belt,id,start_time,vessel,haul" + extra]
    for i, (clip_id, folder) in enumerate(clips.items()):
        start = "2026-03-01T06:12:00Z" if i == 0 else ""
        lines.append(f"{folder / 'clip.mp4'},{folder / 'camera.yaml'},{folder / 'belt.yaml'},"
                     f"{(ids or {}).get(clip_id, clip_id)},{start},Northern Star,{i + 1}")
    path.write_text("\n".join(lines) + "\n")
    return path
