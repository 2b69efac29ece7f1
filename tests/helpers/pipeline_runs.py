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


def burn_in_clock(clip: Path, folder: Path, *, rows: tuple[float, ...] = (0.5,),
                  gain_jitter: float = 0.0, seed: int = 0) -> Path:
    """A rendered clip's frames with a CCTV-style clock and camera name burnt in (white
    text with a dark outline at each share of the frame's height in ``rows``, the seconds
    ticking with the clip's time stamps) and, with ``gain_jitter``, each frame's brightness
    scaled by up to that share (flicker), written as PNGs with a ``timestamps.csv`` of the
    clip's recorded times; returns ``folder``."""
    import cv2
    import numpy as np

    with open(clip / "truth" / "frames.csv", newline="") as fh:
        times_s = [float(r["t_recorded_s"]) for r in csv.DictReader(fh)]
    capture = cv2.VideoCapture(str(clip / "clip.mp4"))
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    lines = ["file,t_s"]
    for index, t_s in enumerate(times_s):
        ok, frame = capture.read()
        if not ok:
            raise RuntimeError(f"{clip / 'clip.mp4'}: frame {index} unreadable")
        image = np.clip(frame * (1.0 + rng.uniform(-gain_jitter, gain_jitter)), 0, 255)
        image = image.astype(np.uint8)
        h, w = image.shape[:2]
        text = f"2026-12-21 03:00:{14 + int(t_s):02d} CAM2 VESSEL 1234"
        for share in rows:
            ink = np.zeros((h, w), np.uint8)
            cv2.putText(ink, text, (int(0.03 * w), int(share * h)), cv2.FONT_HERSHEY_SIMPLEX,
                        0.4 * w / 640, 255, 1, cv2.LINE_AA)
            outline = cv2.dilate(ink, np.ones((3, 3), np.uint8)).astype(np.float32) / 255
            image = (image * (1.0 - outline[..., None])).astype(np.uint8)
            image = np.maximum(image, ink[..., None])
        name = f"{index:06d}.png"
        cv2.imwrite(str(folder / name), image)
        lines.append(f"{name},{t_s:.9f}")
    capture.release()
    (folder / "timestamps.csv").write_text("\n".join(lines) + "\n")
    return folder


def run_default(source: Path, clip: Path, out: Path) -> dict:
    """``source`` (a video or image folder of the rendered ``clip``) run as the default
    command would, with the render's exact belt geometry and the threshold segmenter, no
    clouds; returns the summary."""
    from motionstereo.pipeline.monocular import PipelineConfig
    from motionstereo.pipeline.run import make_segmenter_for, run_clip
    from motionstereo.synth.truth import true_belt_geometry

    geometry = true_belt_geometry(clip)
    return run_clip(source, geometry, out, config=PipelineConfig(write_clouds=False),
                    segmenter=make_segmenter_for("threshold", geometry))
