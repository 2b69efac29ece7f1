"""Fish heights on a plain belt (issue 19.4): where the error comes from, against the truth.

Renders the first ``--frames`` frames of ``sea-fish-round`` and/or ``sea`` (optionally at
another H.264 quality, ``--crf``; the presets use 28) into a temporary folder, runs the
pipeline with the `sea` settings and the renderer's exact geometry (``target_disparity_px``
130, ``max_height_mm`` 120, the clip's line time, the threshold segmenter, every
``--stride``-th pair) and scores the fish pixels (true height > 2 mm), per pair and pooled:

* ``median`` / ``p95``: the height error and the 95th percentile of its absolute value, mm;
* ``at true travel``: the same heights recomputed with the true belt travel instead of the
  pair's baseline (what the matcher alone gives: the belt-contact floor taken out);
* ``disparity``: the fish's disparity error against the truth at the true travel, px
  (median, IQR), and by distance from the fish's outline;
* ``baseline``: the pair's baseline against the true travel (what the contact floor gives).

Run: ``.venv/bin/python benchmarks/plain_belt_heights.py [--scenes sea-fish-round,sea]
[--frames 24] [--stride 2] [--crf 8]``. Accuracy only: no timing. It measures the per-pair,
pooled and outline-distance figures of docs/results.md (2026-12-21: plain-belt heights, the
matcher's part); that section's matcher variants, floors and pair correlations were
measured offline on the same runs' prepared pairs and products.
"""

from __future__ import annotations

import argparse
import csv
import json
import tempfile
from pathlib import Path

import numpy as np

from motionstereo.io.products import load_grid
from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import make_segmenter_for, run_clip
from motionstereo.reconstruct.reproject import AlignedCamera
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import load_truth, true_belt_geometry

#: bands of distance from the fish's outline the disparity error is split into, px
DISTANCE_BANDS_PX = ((0.0, 1.5), (1.5, 4.0), (4.0, 10.0), (10.0, np.inf))


def _true_travel_px(truth, left: int, right: int, px_per_mm: float) -> float:
    """True belt travel between two delivered frames at the sensor's middle row, px."""
    mid_row = truth.height_mm(left).shape[0] / 2
    return (truth.belt_mm_at_row(left, mid_row) - truth.belt_mm_at_row(right, mid_row)) \
        * px_per_mm


def _iqr(values: np.ndarray) -> float:
    q75, q25 = np.percentile(values, [75, 25])
    return float(q75 - q25)


def score_run(clip: Path, out: Path) -> dict[str, np.ndarray]:
    """Print the per-pair lines of a finished run; return the pooled errors."""
    import cv2

    truth, grid = load_truth(clip), load_grid(out)
    geometry = true_belt_geometry(clip)
    z_b = AlignedCamera.from_geometry(geometry).belt_distance_mm
    pooled: dict[str, list[np.ndarray]] = {"height": [], "true_travel": [], "disparity": []}
    bands: list[list[np.ndarray]] = [[] for _ in DISTANCE_BANDS_PX]
    for row in csv.DictReader(open(out / "pairs.csv", newline="")):
        left, right, pair = int(row["left_frame"]), int(row["right_frame"]), int(row["pair"])
        true_px = _true_travel_px(truth, left, right, geometry.px_per_mm)
        base_px = float(row["baseline_mm"]) * geometry.px_per_mm
        est = np.load(out / "height_mm" / f"{pair:06d}.npy").astype(np.float64)
        t_height = grid.resample(truth.height_mm(left))
        t_mask = grid.resample(truth.mask(left))
        fish = (t_mask > 0) & (t_mask < 255) & (t_height > 2.0)
        ok = fish & np.isfinite(est)
        d_est = base_px * z_b / (z_b - est)
        d_err = (d_est - true_px * z_b / (z_b - t_height))[ok]
        h_err = (est - t_height)[ok]
        h_true = (z_b - true_px * z_b / d_est - t_height)[ok]
        dist = cv2.distanceTransform(fish.astype(np.uint8), cv2.DIST_L2, 3)[ok]
        for band, (lo, hi) in zip(bands, DISTANCE_BANDS_PX, strict=True):
            band.append(d_err[(dist > lo) & (dist <= hi)])
        pooled["height"].append(h_err)
        pooled["true_travel"].append(h_true)
        pooled["disparity"].append(d_err)
        print(f"  pair {pair:3d}  travel {float(row['travel_px']) / true_px - 1:+.2%}  "
              f"baseline {base_px / true_px - 1:+.3%} ({base_px - true_px:+.2f} px, sigma "
              f"{float(row['baseline_sigma_px']):.2f})  median {np.median(h_err):+.2f} mm  "
              f"p95 {np.percentile(np.abs(h_err), 95):5.1f} mm  at true travel "
              f"{np.median(h_true):+.2f} mm  disparity {np.median(d_err):+.3f} px "
              f"(IQR {_iqr(d_err):.2f})")
    out_arrays = {k: np.concatenate(v) for k, v in pooled.items()}
    for (lo, hi), band in zip(DISTANCE_BANDS_PX, bands, strict=True):
        values = np.concatenate(band)
        print(f"  outline distance ({lo:g}, {hi:g}] px: disparity median "
              f"{np.median(values):+.3f} px, IQR {_iqr(values):.2f}, p95 of abs. "
              f"{np.percentile(np.abs(values), 95):.2f} px ({values.size} px)")
    return out_arrays


def main() -> None:
    """Render, run and print."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", default="sea-fish-round,sea")
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--stride", type=int, default=2)
    parser.add_argument("--crf", type=int, default=None,
                        help="H.264 quality of the render (the presets: 28)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenes.split(","):
            overrides: dict = {"frames": args.frames}
            if args.crf is not None:
                overrides["recorder"] = {"crf": args.crf}
            clip, out = Path(tmp) / name / "clip", Path(tmp) / name / "out"
            render_clip(load_scene(name, overrides), clip)
            geometry = true_belt_geometry(clip)
            rig = json.loads((clip / "truth" / "rig.json").read_text())
            config = PipelineConfig(target_disparity_px=130.0, max_height_mm=120.0,
                                    line_time_s=float(rig["line_time_s"]),
                                    pair_stride=args.stride, write_clouds=False)
            run_clip(clip / "clip.mp4", geometry, out, config=config,
                     segmenter=make_segmenter_for("threshold", geometry), workers=1)
            crf = "" if args.crf is None else f", crf {args.crf}"
            print(f"{name} ({args.frames} frames{crf}):")
            e = score_run(clip, out)
            print(f"  all pairs: median {np.median(e['height']):+.2f} mm, p95 of abs. "
                  f"{np.percentile(np.abs(e['height']), 95):.2f} mm; at true travel "
                  f"{np.median(e['true_travel']):+.2f} mm (p95 "
                  f"{np.percentile(np.abs(e['true_travel']), 95):.2f}); disparity "
                  f"{np.median(e['disparity']):+.3f} px (IQR {_iqr(e['disparity']):.2f})")


if __name__ == "__main__":
    main()
