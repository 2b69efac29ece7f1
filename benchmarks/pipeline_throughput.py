"""End-to-end motion-stereo throughput (decode included) at 640x360 and 1280x720.

For each resolution a short ``lab`` clip is rendered once (cached in ``--work``), then the
whole pipeline runs on it: decode, align, segment, belt motion, buffer, pre-processing,
matching, reprojection (products are not written, so disk speed is left out). The baseline
run in the same process is OpenCV's StereoSGBM (MODE_SGBM_3WAY, blockSize 5) on the same
prepared pairs (the crop the pipeline matches: the objects' box), i.e. what the matching step
would cost with OpenCV's matcher. ``host ms`` is SGBM on the whole prepared pairs: a measure
of the machine's speed at the time of the run, to compare runs on different (or busy) hosts.

Each configuration runs with one matching thread (everything serial: the stage times add up)
and with the default number (``auto``: pairs are matched in worker threads while the next
frames are decoded, aligned, segmented and measured).

Threads can only help as far as the machine has cores free: before each size the benchmark
prints ``cores free``, the speed-up of two threads doing two equal jobs that share nothing
(SHA-256 of a buffer, which releases the GIL) over one thread doing one: about 2 on an idle
machine with two cores, about 1 where another process takes the second core.

``cpu ms`` is the process's CPU time per pair over the timed pass (every thread's, OpenCV's
and numba's included): on a machine shared with other work the wall-clock figures swing with
the load, the CPU time much less, so two versions of the code compare better by it (run them
alternately; it still grows somewhat with the load, through shared caches and cores).

``--profile N`` prints the N largest own and cumulative times of cProfile over the timed pass
with one worker (after the warm-up pass: numba's kernels loaded), timed by the profiled
thread's CPU clock (``time.thread_time``: the load of a shared machine does not count), the
profile ``docs/performance.md`` keeps.

``--scene lab-grey`` runs the geometry-first clips (an object the segmenter cannot see) instead
of ``lab``; ``--scene sea`` the plain belt (colour foreground; 1280x720 only).

Run: ``.venv/bin/python benchmarks/pipeline_throughput.py [--presets motion,default]``.
Targets (issue 7): >= 10 pairs/s at 640x360 and >= 3 pairs/s at 1280x720 on 2 cores.
"""

from __future__ import annotations

import argparse
import cProfile
import hashlib
import math
import pstats
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from motionstereo.pipeline import monocular
from motionstereo.pipeline.monocular import MotionStereoPipeline, PipelineConfig
from motionstereo.pipeline.preprocess import shift_right_image
from motionstereo.pipeline.run import make_segmenter_for
from motionstereo.stereo.matcher import DenseMatcher
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry
from motionstereo.video.source import open_source

SIZES = {"640x360": "lab-sd", "1280x720": "lab"}
#: ``--scene``: the clips of each size (``lab-grey``: a grey pyramid on the belt's own
#: texture, which the segmenter cannot see: the geometry-first foreground; ``sea``: a plain
#: belt, the colour foreground, 1280x720 only)
SCENES = {"lab": SIZES, "lab-grey": {"640x360": "lab-grey-sd", "1280x720": "lab-grey"},
          "sea": {"1280x720": "sea"}}


def free_cores(threads: int = 2) -> float:
    """Speed-up of ``threads`` threads running ``threads`` equal, independent CPU jobs over
    one thread running one (how many cores this process gets right now)."""
    data = bytes(16 << 20)

    def job(_: int) -> None:
        for _ in range(6):
            hashlib.sha256(data).digest()

    t0 = time.perf_counter()
    job(0)
    one = time.perf_counter() - t0
    t0 = time.perf_counter()
    with ThreadPoolExecutor(threads) as pool:
        list(pool.map(job, range(threads)))
    return threads * one / (time.perf_counter() - t0)


def sgbm_seconds(pairs: list[tuple[np.ndarray, np.ndarray, int, int]]) -> float:
    """Seconds per pair of OpenCV SGBM 3WAY on the prepared pairs."""
    if not pairs:
        return float("nan")
    t0 = time.perf_counter()
    for left, right, min_d, num_d in pairs:
        num = int(np.ceil(num_d / 16) * 16)
        sgbm = cv2.StereoSGBM_create(minDisparity=min_d, numDisparities=num, blockSize=5,
                                     P1=8 * 3 * 25, P2=32 * 3 * 25, uniquenessRatio=10,
                                     speckleWindowSize=100, speckleRange=2,
                                     mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
        sgbm.compute(left, right)
    return (time.perf_counter() - t0) / len(pairs)


def _capture_prepared_pairs(matched: list) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """Record every whole pair the pipeline prepares (the left frame and the right one shifted
    by the travel's integer part: what it would match without cropping to the objects), with
    the index its own match will have among ``matched`` (the matcher's calls: a pair's coarse
    candidate match comes before it is prepared, its full match after)."""
    captured: list[tuple[np.ndarray, np.ndarray, int]] = []
    original = monocular.prepare_pair

    def spy(left: np.ndarray, right: np.ndarray, *args: Any, **kw: Any) -> Any:
        travel = args[2] if len(args) > 2 else kw["travel_px"]
        captured.append((left, shift_right_image(right, math.floor(travel)), len(matched)))
        return original(left, right, *args, **kw)

    monocular.prepare_pair = spy
    return captured


def _capture_matcher_inputs() -> list[tuple[np.ndarray, np.ndarray, int, int]]:
    """Record every prepared pair any ``DenseMatcher`` matches (for the SGBM baseline)."""
    captured: list[tuple[np.ndarray, np.ndarray, int, int]] = []
    original = DenseMatcher.match

    def spy(self: DenseMatcher, left: np.ndarray, right: np.ndarray, *, min_disparity: int,
            num_disparities: int, **kw: Any) -> Any:
        captured.append((left, right, min_disparity, num_disparities))
        return original(self, left, right, min_disparity=min_disparity,
                        num_disparities=num_disparities, **kw)

    DenseMatcher.match = spy  # type: ignore[method-assign]
    return captured


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("out/bench-throughput"))
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--presets", default="motion")
    parser.add_argument("--sizes", default=",".join(SIZES))
    parser.add_argument("--scene", default="lab", choices=sorted(SCENES),
                        help="the clips: lab (colour foreground after the geometric check), "
                             "lab-grey (geometry-first) or sea (a plain belt, 1280x720 only)")
    parser.add_argument("--workers", default="1,auto",
                        help="matching threads to run, comma-separated ('auto': the default)")
    parser.add_argument("--profile", type=int, default=0, metavar="N",
                        help="print the N largest own and cumulative times (cProfile) of the "
                             "1-worker pass")
    args = parser.parse_args()
    worker_counts = [None if w == "auto" else int(w) for w in args.workers.split(",")]
    captured = _capture_matcher_inputs()
    whole = _capture_prepared_pairs(captured)
    print(f"{'size':<10}{'preset':<16}{'workers':>8}{'pairs':>6}{'pairs/s':>9}{'ms/pair':>9}"
          f"{'cpu ms':>8}{'match ms':>10}{'SGBM ms':>9}{'match/SGBM':>11}{'host ms':>10}"
          "  stages (ms/frame)")
    sizes = args.sizes.split(",")
    if any(size not in SCENES[args.scene] for size in sizes):
        parser.error(f"--scene {args.scene} has clips of {', '.join(SCENES[args.scene])} only")
    for size in sizes:
        name = SCENES[args.scene][size]
        clip = args.work / name
        render_clip(load_scene(name, {"frames": args.frames}), clip, overwrite=False)
        geometry = true_belt_geometry(clip)
        print(f"{size} {name}: cores free {free_cores():.2f} (of 2)", flush=True)
        for preset in args.presets.split(","):
            for workers in worker_counts:
                pipe = MotionStereoPipeline(geometry, PipelineConfig(preset=preset),
                                            segmenter=make_segmenter_for("threshold", geometry),
                                            workers=workers)
                list(pipe.process(open_source(clip / "clip.mp4")))  # warm-up
                captured.clear()
                whole.clear()
                profile = (cProfile.Profile(time.thread_time) if args.profile and pipe.workers == 1
                           else None)
                t0 = time.perf_counter()
                c0 = time.process_time()
                if profile is not None:
                    profile.enable()
                n = sum(1 for _ in pipe.process(open_source(clip / "clip.mp4")))
                if profile is not None:
                    profile.disable()
                elapsed = time.perf_counter() - t0
                cpu = time.process_time() - c0
                frames = len(pipe._frames)
                match_s = pipe.stage_seconds.get("match", 0.0) / max(n, 1)
                pairs = list(captured)
                sgbm = sgbm_seconds(pairs)
                # host speed: SGBM on the whole prepared pairs, as the pipeline matched them
                # before it cropped to the objects (10-11 ms at 640x360 and 50-67 ms at
                # 1280x720 on the host of the README's first table)
                host = (sgbm_seconds([(left, right, *pairs[k][2:]) for left, right, k in whole
                                      if k < len(pairs)])
                        if pipe.workers == 1 else float("nan"))
                stages = " ".join(f"{k} {1e3 * v / frames:.0f}" for k, v in
                                  pipe.stage_seconds.items() if k != "match")
                print(f"{size:<10}{preset:<16}{pipe.workers:>8}{n:>6}{n / elapsed:>9.2f}"
                      f"{1e3 * elapsed / n:>9.0f}{1e3 * cpu / n:>8.0f}{1e3 * match_s:>10.0f}"
                      f"{1e3 * sgbm:>9.0f}"
                      f"{match_s / sgbm:>11.2f}{1e3 * host:>10.0f}  {stages}", flush=True)
                if profile is not None:
                    for key in ("tottime", "cumulative"):
                        pstats.Stats(profile).sort_stats(key).print_stats(args.profile)

if __name__ == "__main__":
    main()
