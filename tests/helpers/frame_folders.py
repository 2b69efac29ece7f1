"""A rendered clip's frames, spoilt the way a recorder or a mount spoils real footage,
written as an image folder with the recorder's time stamps (``timestamps.csv``)."""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np


def spoilt_frames(clip: Path, folder: Path,
                  spoil: Callable[[int, np.ndarray], np.ndarray]) -> Path:
    """Write ``spoil(index, frame)`` of every frame of ``clip/clip.mp4`` to ``folder`` as
    PNGs, with the truth's recorded times; returns ``folder``."""
    with open(clip / "truth" / "frames.csv", newline="") as fh:
        truth = list(csv.DictReader(fh))
    capture = cv2.VideoCapture(str(clip / "clip.mp4"))
    frames = [capture.read()[1] for _ in truth]
    folder.mkdir(parents=True, exist_ok=True)
    lines = ["file,t_s"]
    for i, row in enumerate(truth):
        cv2.imwrite(str(folder / f"{i:06d}.png"), spoil(i, frames[i]))
        lines.append(f"{i:06d}.png,{row['t_recorded_s']}")
    (folder / "timestamps.csv").write_text("\n".join(lines) + "\n")
    return folder
