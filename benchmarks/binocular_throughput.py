"""Binocular throughput (decode, rectification, matching, reprojection) at 640x360 and 1280x720.

For each resolution a ``binocular`` clip (the lab scene seen by two cameras 62 mm apart)
is rendered once (cached in ``--work``); then :class:`~motionstereo.pipeline.binocular.
BinocularPipeline` runs on it with one matching thread and with the default number (``auto``:
both clips decoded in a read-ahead thread, pairs matched in worker threads). Products are not
written. The baseline, run in the same process on the same rectified pairs and disparity
range, is OpenCV's StereoSGBM (MODE_SGBM_3WAY, blockSize 5, single call per pair).
``pairs/s`` counts every pair; ``steady`` leaves out each matching thread's first two pairs,
which allocate its work buffers, as a long run does once.

Unlike motion stereo, a binocular pair has no painted belt: the whole rectified frame is
matched, over the disparity range of the belt and the height range.

Run: ``.venv/bin/python benchmarks/binocular_throughput.py [--presets default,motion]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from motionstereo.pipeline.binocular import BinocularPipeline
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry, true_rig
from motionstereo.video.source import open_source

SIZES = {
    "640x360": {"image_size": [640, 360], "focal_px": [500.0, 500.0],
                "principal_point_px": [320.9, 178.65]},
    "1280x720": {},
}


def sgbm_seconds(pairs: list[tuple[np.ndarray, np.ndarray]], min_d: int, num_d: int) -> float:
    """Seconds per pair of OpenCV SGBM 3WAY on rectified pairs (best of two passes)."""
    num = int(np.ceil(num_d / 16) * 16)
    sgbm = cv2.StereoSGBM_create(minDisparity=min_d, numDisparities=num, blockSize=5,
                                 P1=8 * 3 * 25, P2=32 * 3 * 25, uniquenessRatio=10,
                                 speckleWindowSize=100, speckleRange=2,
                                 mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    best = float("inf")
    for _ in range(2):
        t0 = time.perf_counter()
        for left, right in pairs:
            sgbm.compute(left, right)
        best = min(best, (time.perf_counter() - t0) / len(pairs))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("out/bench-binocular"))
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--presets", default="default")
    parser.add_argument("--sizes", default=",".join(SIZES))
    parser.add_argument("--workers", default="1,auto",
                        help="matching threads to run, comma-separated ('auto': the default)")
    args = parser.parse_args()
    worker_counts = [None if w == "auto" else int(w) for w in args.workers.split(",")]
    print(f"{'size':<10}{'preset':<10}{'workers':>8}{'pairs':>6}{'disp':>6}{'pairs/s':>9}"
          f"{'steady':>8}{'match ms':>10}{'SGBM ms':>9}{'match/SGBM':>11}{'rectify ms':>11}"
          f"{'reproject ms':>13}")
    for size in args.sizes.split(","):
        clip = args.work / size
        camera = SIZES[size]
        render_clip(load_scene("binocular", {"frames": args.frames, "camera": camera}
                               if camera else {"frames": args.frames}), clip, overwrite=False)
        rig, belt = true_rig(clip), true_belt_geometry(clip)
        left = list(open_source(clip / "left.mp4"))
        right = list(open_source(clip / "right.mp4"))
        for preset in args.presets.split(","):
            for workers in worker_counts:
                pipe = BinocularPipeline(rig, belt, preset=preset, workers=workers)
                list(pipe.run(left[:2], right[:2]))  # warm-up: compile
                t0 = time.perf_counter()
                results, done_s = [], []
                for res in pipe.run(open_source(clip / "left.mp4"),
                                    open_source(clip / "right.mp4")):
                    results.append(res)
                    done_s.append(time.perf_counter())
                elapsed = done_s[-1] - t0
                n = len(results)
                # each matching thread's first pair allocates its work buffers (hundreds of MB
                # at 1280x720): a long run pays that once, so the steady rate leaves them out
                skip = 2 * pipe.workers
                steady = ((n - skip) / (done_s[-1] - done_s[skip - 1]) if n > skip + 1
                          else float("nan"))
                mean = {k: 1e3 * np.mean([r.timings_s[k] for r in results])
                        for k in ("rectify", "match", "reproject")}
                (lx, ly), (rx, ry) = pipe.rectification_maps
                rectified = [(cv2.remap(fl, lx, ly, cv2.INTER_LINEAR),
                              cv2.remap(fr, rx, ry, cv2.INTER_LINEAR))
                             for (_, fl), (_, fr) in zip(left, right, strict=True)]
                sgbm = 1e3 * sgbm_seconds(rectified, *pipe.disparity_range)
                print(f"{size:<10}{preset:<10}{pipe.workers:>8}{n:>6}{pipe.disparity_range[1]:>6}"
                      f"{n / elapsed:>9.2f}{steady:>8.2f}{mean['match']:>10.0f}{sgbm:>9.0f}"
                      f"{mean['match'] / sgbm:>11.2f}{mean['rectify']:>11.1f}"
                      f"{mean['reproject']:>13.1f}", flush=True)


if __name__ == "__main__":
    main()
