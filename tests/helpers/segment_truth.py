"""Rendered aligned belt clips with exact truth masks, and mask metrics, for the segment tests.

The camera looks straight down (no tilt, no distortion, belt along +u), so the raw frame is
already aligned; frames are cropped to the rows that see only belt and objects, as the
pipeline's aligned ROI would be. Rendering is the slow part, so every clip is rendered once
per session.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motionstereo.synth import Renderer, load_scene

STRAIGHT = {"tilt_deg": [0, 0], "belt_direction_deg": 0, "distortion": [0, 0, 0, 0, 0]}


@dataclass
class Frame:
    """One aligned frame and its truth.

    Attributes:
        index: capture index (``t = index / fps``).
        image: ``(H, W, 3)`` uint8 RGB.
        ids: ``(H, W)`` uint8 truth (0 belt, 1..254 objects).
        height_mm: ``(H, W)`` float32 truth height above the belt.
        position_px: belt travel at the frame's time, aligned pixels.
        crop: ``(r0, r1)`` rows of the raw frame kept.
    """

    index: int
    image: np.ndarray
    ids: np.ndarray
    height_mm: np.ndarray
    position_px: float
    crop: tuple[int, int]

    @property
    def objects(self) -> np.ndarray:
        """``(H, W)`` bool truth foreground."""
        return (self.ids > 0) & (self.ids < 255)


def render_clip(preset: str, indices: list[int], overrides: dict | None = None) -> list[Frame]:
    """Render captures ``indices`` of a straight-down version of ``preset``."""
    cam = dict(STRAIGHT)
    cam.update((overrides or {}).pop("camera", {}))
    scene = load_scene(preset, {"camera": cam, **(overrides or {})})
    renderer = Renderer(scene)
    f = float(scene["camera"]["focal_px"][0])
    z = float(scene["camera"]["height_mm"])
    frames = []
    crop = None
    for k in indices:
        t = k / renderer.fps
        image, truth = renderer.render(t)
        if crop is None:
            rows = np.flatnonzero((truth.mask != 255).all(axis=1))
            crop = (int(rows[0]), int(rows[-1]) + 1)
        r0, r1 = crop
        frames.append(
            Frame(
                k,
                image[r0:r1].copy(),
                truth.mask[r0:r1].copy(),
                truth.height_mm[r0:r1].copy(),
                float(renderer.profile.travel_mm(t)) * f / z,
                crop,
            )
        )
    return frames


def iou(pred: np.ndarray, truth: np.ndarray) -> float:
    """Intersection over union of two bool masks."""
    return float((pred & truth).sum() / max((pred | truth).sum(), 1))


def recall(pred: np.ndarray, truth: np.ndarray) -> float:
    """Share of the truth pixels that ``pred`` marks."""
    return float((pred & truth).sum() / max(truth.sum(), 1))
