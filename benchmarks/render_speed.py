"""Renderer speed: seconds per frame of the built-in presets, on this machine.

Prints, per preset, the time to render one frame (image + exact truth) and two ratios
measured in the same process: against the issue's budget (1 s per 1280x720 frame) and against
the raw cost of Open3D's ray casting of the same number of rays (the floor of any exact
renderer). Run: ``.venv/bin/python benchmarks/render_speed.py [--frames 5]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import open3d as o3d

from motionstereo.synth import Renderer, load_scene


def raycast_floor_s(n_rays: int, repeats: int = 3) -> float:
    """Time to cast ``n_rays`` rays at a one-box scene (Open3D, same threads)."""
    scene = o3d.t.geometry.RaycastingScene()
    box = o3d.geometry.TriangleMesh.create_box(200, 200, 100)
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(box))
    rays = np.zeros((n_rays, 6), np.float32)
    rays[:, 0] = np.random.default_rng(0).uniform(-400, 600, n_rays)
    rays[:, 1] = 100
    rays[:, 2] = 750
    rays[:, 5] = -1
    t = o3d.core.Tensor(rays)
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        scene.cast_rays(t)
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=4)
    parser.add_argument("--presets", default="lab,lab-sd,sea,markers,chessboard-belt")
    args = parser.parse_args()
    print(f"{'preset':<18}{'size':>11}{'rays/px':>8}{'s/frame':>9}{'vs 1 s':>8}{'vs raycast':>11}")
    for name in args.presets.split(","):
        scene = load_scene(name, {"frames": args.frames})
        renderer = Renderer(scene)
        renderer.render(0.5)  # warm-up: ray tables
        t0 = time.perf_counter()
        for k in range(args.frames):
            renderer.render(0.5 + k / 30, frame_index=k)
        per_frame = (time.perf_counter() - t0) / args.frames
        w, h = renderer.camera.image_size
        rays = renderer.supersample**2 * renderer.blur_samples
        floor = raycast_floor_s(w * h * rays)
        print(f"{name:<18}{w:>6}x{h:<4}{rays:>8}{per_frame:>9.3f}{per_frame / 1.0:>8.2f}"
              f"{per_frame / floor:>11.1f}")


if __name__ == "__main__":
    main()
