"""A whole ``motionstereo run`` against what a user would try first: decode + OpenCV SGBM.

Issue 18's first target: the whole ``motionstereo run`` (default settings, products written,
no models) of a 60-frame 1280x720 ``lab`` clip takes at most 1.5x as long as decoding that clip
with OpenCV and matching the same pairs (``pairs.csv``: each pair's two frames, the later one
as the left image) with ``cv2.StereoSGBM`` in ``MODE_SGBM_3WAY`` at 112 disparities, block 5,
on the decoded colour frames. Both are measured in this process's machine, back to back, the
run as a subprocess (start-up, imports and numba's cache loading included), ``--repeat`` times
alternately; the ratio of the medians is printed, and the run's own per-stage timings
(``summary.json``). Each line also gives the CPU seconds of both (the run's from the
child's resource usage, the reference's from this process's CPU time, every thread's): on a
machine shared with other work their ratio swings much less than the wall-clock one.

Run: ``.venv/bin/python benchmarks/run_vs_sgbm.py [--frames 60] [--preset lab] [--workers N]``.
"""

from __future__ import annotations

import argparse
import csv
import json
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from motionstereo.belt.geometry import save_belt
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry
from pipeline_throughput import free_cores  # benchmarks/ is the script's folder


def decode_seconds(clip: Path) -> tuple[float, list[np.ndarray]]:
    """Seconds to decode every frame of ``clip`` with OpenCV, and the frames."""
    t0 = time.perf_counter()
    cap = cv2.VideoCapture(str(clip))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    return time.perf_counter() - t0, frames


def sgbm_seconds(frames: list[np.ndarray], pairs: list[tuple[int, int]]) -> float:
    """Seconds for SGBM 3WAY, 112 disparities, on the pairs (left = later frame)."""
    sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=112, blockSize=5,
                                 P1=8 * 3 * 25, P2=32 * 3 * 25, uniquenessRatio=10,
                                 speckleWindowSize=100, speckleRange=2,
                                 mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    t0 = time.perf_counter()
    for left, right in pairs:
        sgbm.compute(frames[left], frames[right])
    return time.perf_counter() - t0


def _children_cpu_seconds() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_seconds(clip_dir: Path, out: Path, extra: list[str]) -> tuple[float, float, dict]:
    """Wall and CPU seconds of ``motionstereo run`` on the clip (a fresh output folder) and
    its summary."""
    if out.exists():
        shutil.rmtree(out)
    exe = Path(sys.executable).parent / "motionstereo"
    cmd = [str(exe), "-q", "run", str(clip_dir / "clip.mp4"), "--camera",
           str(clip_dir / "camera.yaml"), "--belt", str(clip_dir / "belt.yaml"), "--out",
           str(out), "--no-models", *extra]
    t0 = time.perf_counter()
    c0 = _children_cpu_seconds()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    elapsed = time.perf_counter() - t0
    cpu = _children_cpu_seconds() - c0
    return elapsed, cpu, json.loads((out / "summary.json").read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("out/bench-run-vs-sgbm"))
    parser.add_argument("--preset", default="lab")
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--workers", default=None, help="--workers of the run (default: its own)")
    parser.add_argument("--no-report", action="store_true", help="run with --no-report")
    args = parser.parse_args()
    clip_dir = args.work / f"{args.preset}-{args.frames}"
    render_clip(load_scene(args.preset, {"frames": args.frames}), clip_dir, overwrite=False)
    save_belt(true_belt_geometry(clip_dir), clip_dir / "belt.yaml")
    extra = (["--workers", args.workers] if args.workers else []) + (
        ["--no-report"] if args.no_report else [])
    runs, refs, decodes, cpu_ratios = [], [], [], []
    summary: dict = {}
    for k in range(args.repeat):
        run_s, run_cpu, summary = run_seconds(clip_dir, args.work / "run", extra)
        with open(args.work / "run" / "pairs.csv", newline="") as fh:
            pairs = [(int(r["left_frame"]), int(r["right_frame"])) for r in csv.DictReader(fh)]
        c0 = time.process_time()
        dec_s, frames = decode_seconds(clip_dir / "clip.mp4")
        ref_s = dec_s + sgbm_seconds(frames, pairs)
        ref_cpu = time.process_time() - c0
        runs.append(run_s)
        refs.append(ref_s)
        decodes.append(dec_s)
        cpu_ratios.append(run_cpu / ref_cpu)
        print(f"repeat {k}: run {run_s:.2f} s ({len(pairs)} pairs), decode {dec_s:.2f} s + "
              f"SGBM {ref_s - dec_s:.2f} s = {ref_s:.2f} s; ratio {run_s / ref_s:.2f}; "
              f"CPU run {run_cpu:.2f} s, reference {ref_cpu:.2f} s, ratio "
              f"{run_cpu / ref_cpu:.2f}; cores free {free_cores():.2f} (of 2)", flush=True)
    run_m, ref_m = statistics.median(runs), statistics.median(refs)
    print(f"median CPU ratio {statistics.median(cpu_ratios):.2f}")
    stages = summary.get("timings_s", {}).get("stages", {})
    n_frames = max(summary.get("frames", 1), 1)
    print(f"median: run {run_m:.2f} s, decode + SGBM 3WAY {ref_m:.2f} s "
          f"(decode {statistics.median(decodes):.2f} s): ratio {run_m / ref_m:.2f} (target <= 1.5)")
    print("run stages (ms/frame): " + " ".join(f"{k} {1e3 * v / n_frames:.0f}"
                                               for k, v in stages.items()))


if __name__ == "__main__":
    main()
