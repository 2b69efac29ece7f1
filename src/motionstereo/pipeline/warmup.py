"""Compile the numba kernels of a default ``motionstereo run`` once, e.g. right after install.

numba keeps every compiled kernel in a cache beside its source (``__pycache__``), so only the
first process after an install compiles: about 15-20 s on this project's 2-vCPU machines for a
default ``run``, paid by the user's first run, later runs load the cache (about 0.6 s). ``python
-m motionstereo.pipeline.warmup`` pays it at install time instead: it runs the default pipeline
(``motion`` preset, threshold segmenter, dense belt tracking with its SIFT start, the geometric
check and the painted match, reprojection, measurements and every product writer) on a few
synthetic frames of a textured belt carrying a box, in memory and a temporary folder.

Only the kernels of a default run are made: other presets (float costs, MC-CNN), binocular
runs and the renderer compile on their first use.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import cv2
import numpy as np

from motionstereo.belt.geometry import geometry_from_plane
from motionstereo.camera.model import CameraModel
from motionstereo.io.products import in_raw_view
from motionstereo.pipeline.monocular import MotionStereoPipeline, PipelineConfig
from motionstereo.pipeline.products import ProductWriter
from motionstereo.pipeline.run import make_segmenter_for
from motionstereo.reconstruct.measure import measure_objects
from motionstereo.segment.base import label_cores
from motionstereo.segment.threshold import hysteresis

#: synthetic rig: a camera straight above the belt
_SIZE_PX = (320, 240)
_FOCAL_PX = 300.0
_BELT_DISTANCE_MM = 600.0
#: belt travel per frame, px of the raw frame (the box moves by more: it stands higher)
_TRAVEL_PX = 9.0
_FRAMES = 9


def _frames() -> list[tuple[float, np.ndarray]]:
    """A textured belt moving along +u with a 60 mm high box on it (parallax as the camera
    sees it: the box's top moves ``Z_b / (Z_b - h)`` times as far), BGR uint8."""
    w, h = _SIZE_PX
    rng = np.random.default_rng(18)
    span = w + int(_TRAVEL_PX * _FRAMES * 1.2) + 64
    belt = cv2.GaussianBlur(rng.normal(128, 45, (h, span)).astype(np.float32), (0, 0), 1.2)
    top = cv2.GaussianBlur(rng.normal(90, 40, (60, 70)).astype(np.float32), (0, 0), 1.2)
    gain = _BELT_DISTANCE_MM / (_BELT_DISTANCE_MM - 60.0)
    out = []
    for k in range(_FRAMES):
        x0 = span - w - round(k * _TRAVEL_PX)
        frame = belt[:, x0 : x0 + w].copy()
        bx = round(40 + k * _TRAVEL_PX * gain)
        if bx + top.shape[1] < w:
            frame[90 : 90 + top.shape[0], bx : bx + top.shape[1]] = top
        grey = np.clip(frame, 0, 255).astype(np.uint8)
        out.append((k / 30.0, cv2.merge([grey, grey, (grey * 0.9).astype(np.uint8)])))
    return out


def warm_up() -> tuple[float, int]:
    """Run the default pipeline and its writers on the synthetic frames.

    Returns:
        ``(seconds, pairs)``: how long it took (the compile time on a fresh install, the
        cache's load time after) and how many pairs it made and wrote.
    """
    t0 = time.perf_counter()
    w, h = _SIZE_PX
    camera = CameraModel(np.array([[_FOCAL_PX, 0, w / 2], [0, _FOCAL_PX, h / 2], [0, 0, 1]]),
                         np.zeros(5), (w, h))
    geometry = geometry_from_plane(camera, np.array([0.0, 0.0, 1.0]), _BELT_DISTANCE_MM,
                                   np.array([1.0, 0.0, 0.0]))
    # a pair every third frame (the default baseline in the travel's units)
    config = PipelineConfig(target_disparity_px=3 * _TRAVEL_PX * geometry.px_per_mm
                            * _BELT_DISTANCE_MM / _FOCAL_PX)
    pipe = MotionStereoPipeline(geometry, config, segmenter=make_segmenter_for(
        "threshold", geometry), workers=1)
    x, y, rw, rh = pipe.geometry.roi
    in_view = in_raw_view(pipe.aligner.map_x[y : y + rh, x : x + rw],
                          pipe.aligner.map_y[y : y + rh, x : x + rw], camera.image_size)
    pairs = 0
    with tempfile.TemporaryDirectory() as folder:
        writer = ProductWriter(folder, resume=False)
        for result in pipe.process(_frames()):
            pairs += 1
            labels = cv2.connectedComponents(result.foreground.astype(np.uint8))[1]
            objects = measure_objects(result.reconstruction.height_mm,
                                      label_cores(labels, result.margin_px),
                                      result.reconstruction.xyz_belt_mm,
                                      px_per_mm=pipe.px_per_mm,
                                      belt_distance_mm=_BELT_DISTANCE_MM, in_view=in_view)
            writer.write_pair(result, labels, objects, clouds="all")
            writer.write_pair(result, labels, objects, clouds="objects", cloud_margin_px=3)
    # the segmenter's flood runs only where a pixel passes k_high, which the synthetic
    # frames' plain objects may not give: compiled on a frame that has one
    hysteresis(np.array([[0.0, 10.0, 5.0]], np.float32), 4.0, 9.0)
    return time.perf_counter() - t0, pairs


def main(argv: list[str] | None = None) -> int:
    """``python -m motionstereo.pipeline.warmup``: compile (or load) the kernels, say how long
    it took."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.parse_args(argv)
    seconds, pairs = warm_up()
    print(f"motionstereo: numba kernels of a default run ready ({seconds:.1f} s, {pairs} "
          "synthetic pairs)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
