"""Cost of counting each object's separate tops (issues 13, 19) in ``measure_objects``.

Times :func:`~motionstereo.reconstruct.measure.measure_objects` on a synthetic pair (a 200 x
150 x 150 mm box joined to a 250 mm cylinder by a ramp, a fish-like body, a pyramid; noisy
heights) with and without :func:`~motionstereo.reconstruct.measure.count_height_peaks`, in the
same process, and prints the ratio. Or, given a run folder, on that run's pairs.
Run: ``PYTHONPATH=src .venv/bin/python benchmarks/peak_count.py [--px-per-mm 1.0] [RUN]``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import numpy as np

import motionstereo.reconstruct.measure as measure

BELT_DISTANCE_MM = 1000.0


def synthetic_pair(px_per_mm: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Heights, labels and belt-frame points of three objects on a 900 x 400 mm grid."""
    w, h = round(900 * px_per_mm), round(400 * px_per_mm)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64) / px_per_mm
    heights = np.where((abs(xx - 200) < 100) & (abs(yy - 150) < 75), 150.0, 0.0)
    heights = np.maximum(heights, np.where(np.hypot(xx - 390, yy - 150) < 50, 250.0, 0.0))
    band = (xx >= 300) & (xx < 342) & (abs(yy - 150) < 40) & (heights == 0)
    heights = np.where(band, 20.0 + 85.0 * (340 - xx) / 40.0, heights)
    body = 1.0 - ((xx - 620) / 100.0) ** 2 - ((yy - 120) / 25.0) ** 2
    heights = np.maximum(heights, np.where(body > 0, 40.0 * np.sqrt(np.clip(body, 0, 1)), 0))
    pyramid = 150.0 * (1.0 - np.maximum(abs(xx - 760), abs(yy - 300)) / 95.0)
    heights = np.maximum(heights, np.clip(pyramid, 0.0, None))
    heights += np.where(heights > 0, np.random.default_rng(0).normal(0, 1, heights.shape), 0)
    _, labels = cv2.connectedComponents((heights > 2.0).astype(np.uint8))
    return heights, labels.astype(np.int32), np.stack([xx, yy, heights], axis=-1)


def run_pairs(out: Path) -> tuple[list[tuple[np.ndarray, np.ndarray, np.ndarray]], float, float]:
    """The pairs of a finished run (heights, label cores, points), its px/mm and Z_b."""
    from motionstereo.io.products import load_grid
    from motionstereo.segment.base import label_cores

    summary = json.loads((out / "summary.json").read_text())
    grid, items = load_grid(out), []
    for path in sorted((out / "height_mm").glob("*.npy")):
        height = np.load(path)
        labels = cv2.imread(str(out / "foreground" / f"{path.stem}.png"), cv2.IMREAD_UNCHANGED)
        items.append((height, label_cores(labels.astype(np.int64),
                                          int(summary["segmentation_margin_px"])),
                      grid.xyz_belt_mm(np.nan_to_num(height))))
    return items, float(summary["px_per_mm"]), float(summary["belt_distance_mm"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", nargs="?", help="a run folder (default: the synthetic pair)")
    parser.add_argument("--px-per-mm", type=float, default=1.0)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    if args.run:
        items, px_per_mm, z_mm = run_pairs(Path(args.run))
    else:
        items, px_per_mm, z_mm = [synthetic_pair(args.px_per_mm)], args.px_per_mm, \
            BELT_DISTANCE_MM

    def once() -> float:
        t0 = time.perf_counter()
        for height, labels, xyz in items:
            measure.measure_objects(height, labels, xyz, px_per_mm=px_per_mm,
                                    belt_distance_mm=z_mm)
        return (time.perf_counter() - t0) / len(items)

    real = measure.count_height_peaks
    once()  # compiles the kernel (cached afterwards)
    with_s, without_s = [], []
    for _ in range(args.repeats):
        measure.count_height_peaks = real
        with_s.append(once())
        measure.count_height_peaks = lambda *a, **k: 1
        without_s.append(once())
    measure.count_height_peaks = real
    print(f"{len(items)} pair(s) at {px_per_mm:.3f} px/mm: measure_objects "
          f"{1e3 * min(without_s):.1f} ms a pair without the peak count, "
          f"{1e3 * min(with_s):.1f} ms with it ({min(with_s) / min(without_s):.2f}x, "
          f"best of {args.repeats})")


if __name__ == "__main__":
    main()
