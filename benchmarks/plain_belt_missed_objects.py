"""A plain belt whose objects the segmenter misses: the baseline and the objects, per pair.

Scenes (rendered into a temporary folder; `lab-sd` geometry, the belt plain near-white):

* ``edge``: a 260 x 60 x 35 mm grey fish yawed 70 degrees, about 40 % past the belt's edge,
  and an 80 x 80 x 180 mm orange box (6 frames, 3 pairs): the keypoints lie on the box's
  top, the objects' feet anchor the scale;
* ``nadir``: a 90 x 90 x 150 mm box under the camera (5 frames): nothing shows where it
  meets the belt, the pairs say their scale is unanchored;
* ``mark``: a flat printed label (1 mm) on the belt beside an 80 x 80 x 120 mm box (5
  frames): the keypoints lie on the label, the lowest textured part, and keep the travel.

Run: ``.venv/bin/python benchmarks/plain_belt_missed_objects.py [--scenes edge,nadir,mark]
[--segmentation none]``. Printed per pair: the baseline against the truth, its sigma, the
floor removed, status and ``scale_check``; per object of the truth: its pixels (true height
> 5 mm) lost (NaN or |error| > 20 mm), their median error and p95 of |error|, and the
``objects.csv`` rows nearest to it; then the run's warnings. Accuracy only: no timing.
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from pathlib import Path

import numpy as np

from motionstereo.io.products import load_grid
from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import make_segmenter_for, run_clip
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import load_truth, true_belt_geometry

TEXTURE = {"kind": "noise", "feature_mm": 2.0, "contrast": 0.3, "mean": 0.6}
PLAIN = {"kind": "plain", "mean": 0.85, "contrast": 0.01, "feature_mm": 4.0}
SCENES = {
    "edge": (6, [
        {"kind": "fish", "size_mm": [260.0, 60.0, 35.0], "position_mm": [-60.0, 205.0],
         "yaw_deg": 70.0, "tint": [0.5, 0.55, 0.6], "texture": TEXTURE},
        {"kind": "box", "size_mm": [80.0, 80.0, 180.0], "position_mm": [-60.0, -160.0],
         "tint": [0.9, 0.6, 0.4], "texture": TEXTURE}]),
    "nadir": (5, [
        {"kind": "box", "size_mm": [90.0, 90.0, 150.0], "position_mm": [0.0, 0.0],
         "tint": [0.9, 0.6, 0.4], "texture": TEXTURE}]),
    "mark": (5, [
        {"kind": "box", "size_mm": [200.0, 120.0, 1.0], "position_mm": [-40.0, 90.0],
         "tint": [0.8, 0.8, 0.8], "texture": TEXTURE},
        {"kind": "box", "size_mm": [80.0, 80.0, 120.0], "position_mm": [-60.0, -140.0],
         "tint": [0.9, 0.6, 0.4],
         "texture": {"kind": "noise", "feature_mm": 6.0, "contrast": 0.1, "mean": 0.6}}]),
}


def _pixels(truth, grid, out: Path, pair: int, left: int, n_objects: int) -> list[str]:
    est = np.load(out / "height_mm" / f"{pair:06d}.npy")
    true_h = grid.resample(truth.height_mm(left))
    ids = grid.resample(truth.mask(left))
    lines = []
    for oid in range(1, n_objects + 1):
        sel = (ids == oid) & (true_h > 5.0)
        if not sel.any():
            lines.append(f"    object {oid}: no pixel above 5 mm")
            continue
        err = (est - true_h)[sel]
        ok = np.isfinite(err) & (np.abs(np.nan_to_num(err, nan=1e9)) <= 20.0)
        fin = err[np.isfinite(err)]
        lines.append(f"    object {oid}: {int(sel.sum())} px, lost {100 * (1 - ok.mean()):.1f} %, "
                     f"median {np.median(fin):+.1f} mm, p95 |e| "
                     f"{np.percentile(np.abs(fin), 95):.1f} mm")
    return lines


def run_scene(name: str, base: Path, segmentation: str) -> None:
    frames, objects = SCENES[name]
    scene = load_scene("lab-sd", {"frames": frames, "camera": {"motion_blur_samples": 1},
                                  "belt": {"texture": PLAIN}, "objects": objects})
    clip = Path(render_clip(scene, base / f"clip-{name}"))
    geometry = true_belt_geometry(clip)
    out = base / f"run-{name}"
    segmenter = None if segmentation == "none" else make_segmenter_for(segmentation, geometry)
    summary = run_clip(clip / "clip.mp4", geometry, out, segmenter=segmenter,
                       config=PipelineConfig(write_clouds=False, max_height_mm=220.0))
    truth, grid = load_truth(clip), load_grid(out)
    row = truth.height_mm(0).shape[0] / 2
    rows = list(csv.DictReader(open(out / "objects.csv", newline="")))
    print(f"== {name} (segmentation {segmentation}): travel sources "
          f"{summary['motion_sources']}")
    for r in csv.DictReader(open(out / "pairs.csv", newline="")):
        pair, left, right = int(r["pair"]), int(r["left_frame"]), int(r["right_frame"])
        true_mm = truth.belt_mm_at_row(left, row) - truth.belt_mm_at_row(right, row)
        baseline = float(r["baseline_mm"])
        print(f"  pair {pair}: baseline {baseline:.2f} mm (truth {true_mm:.2f}, "
              f"{100 * (baseline / true_mm - 1):+.2f} %), sigma {r['baseline_sigma_px']} px, "
              f"floor {r['belt_contact_mm'] or '-'} mm, {r['status']}: "
              f"{r.get('scale_check') or '-'}")
        print("\n".join(_pixels(truth, grid, out, pair, left, len(objects))))
        for o in rows:
            if int(o["pair"]) == pair:
                print(f"    objects.csv track {o['track_id']}: {float(o['length_mm']):.1f} x "
                      f"{float(o['width_mm']):.1f} x {float(o['max_height_mm']):.1f} mm, "
                      f"y {float(o['centroid_y_mm']):+.0f}, whole {o['whole_in_view']}")
    for w in summary["warnings"]:
        print(f"  warning: {w}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", default="edge,nadir,mark")
    parser.add_argument("--segmentation", default="none", choices=["none", "threshold"])
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenes.split(","):
            run_scene(name, Path(tmp), args.segmentation)


if __name__ == "__main__":
    main()
