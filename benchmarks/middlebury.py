"""Middlebury accuracy/speed benchmark: our matcher presets against OpenCV StereoSGBM.

Runs in one process on every scene of the shared Middlebury data (2014 quarter-size training
sets and the 2001-2006 sets), scores dense bad-2.0 / bad-1.0 (holes count as bad) and avgerr
over all pixels with ground truth, times each method (best of ``--repeat`` runs, after a warm-up
that compiles the numba kernels), and prints per-scene rows, averages and ratios to SGBM HH.
Also measures the ``motion`` preset's throughput on a 640x360 pair with 32 disparities.

Usage::

    .venv/bin/python benchmarks/middlebury.py [--data ../shared/data/middlebury]
        [--presets default,accurate,motion] [--scenes Teddy,ArtL] [--repeat 1]
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from motionstereo.errors import InputError
from motionstereo.evaluate.middlebury import evaluate_disparity, list_scenes, load_scene
from motionstereo.stereo import DenseMatcher, available_presets, preset_available

ROOT = Path(__file__).resolve().parents[1]

#: ``fn(left, right, min_disparity, num_disparities) -> disparity_px``
Method = Callable[[np.ndarray, np.ndarray, int, int], np.ndarray]


def sgbm(left: np.ndarray, right: np.ndarray, min_d: int, num_d: int, mode: int) -> np.ndarray:
    """OpenCV StereoSGBM with the issue's settings; float32 pixels, NaN where invalid."""
    m = cv2.StereoSGBM_create(
        minDisparity=min_d,
        numDisparities=num_d,
        blockSize=5,
        P1=8 * 3 * 25,
        P2=32 * 3 * 25,
        disp12MaxDiff=-1,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
        mode=mode,
    )
    raw = m.compute(left, right)
    disp = raw.astype(np.float32) / 16.0
    disp[raw < (min_d * 16)] = np.nan  # invalid = (minDisparity - 1) * 16
    return disp


def timed(fn, repeat: int):
    """``(result, best wall seconds, best process CPU seconds)`` over ``repeat`` runs."""
    best, best_cpu, out = math.inf, math.inf, None
    for _ in range(repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return out, best, best_cpu


def motion_throughput(preset: str = "motion", n_pairs: int = 40) -> dict[str, float]:
    """Pairs/s of a preset on a 640x360 video-like sequence, 32 disparities.

    Returns pairs per wall-clock second and per CPU second of this process, with frame keys
    (each frame's features computed once: ``video``) and without (``independent``).
    """
    rng = np.random.default_rng(0)
    base = cv2.GaussianBlur(rng.integers(0, 256, (360, 640 + 4 * n_pairs), np.uint8), (0, 0), 1.0)
    # the belt moves the content by +4 px per frame: the later frame is the left image, d = 4
    frames = [
        np.ascontiguousarray(base[:, 4 * (n_pairs - i) : 4 * (n_pairs - i) + 640])
        for i in range(n_pairs + 1)
    ]
    m = DenseMatcher(preset)
    m.match(frames[1], frames[0], min_disparity=0, num_disparities=32)  # warm-up
    out = {}
    for mode in ("video", "independent"):
        c0, t0 = time.process_time(), time.perf_counter()
        for i in range(n_pairs):
            keys = {"left_key": i + 1, "right_key": i} if mode == "video" else {}
            m.match(frames[i + 1], frames[i], min_disparity=0, num_disparities=32, **keys)
        out[f"{mode}_wall"] = n_pairs / (time.perf_counter() - t0)
        out[f"{mode}_cpu"] = n_pairs / max(time.process_time() - c0, 1e-9)
    # two threads, one matcher each, as the pipeline matches pairs (the kernels release the GIL)
    matchers = threading.local()

    def match(i: int) -> None:
        if not hasattr(matchers, "m"):
            matchers.m = DenseMatcher(preset)
        matchers.m.match(frames[i + 1], frames[i], min_disparity=0, num_disparities=32)

    with ThreadPoolExecutor(2) as pool:
        list(pool.map(match, range(2)))  # warm-up, one matcher per thread
        t0 = time.perf_counter()
        list(pool.map(match, range(n_pairs)))
        out["two_threads_wall"] = n_pairs / (time.perf_counter() - t0)
    return out


def _parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The command line (``--help`` lists it)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default=str(ROOT / "../shared/data/middlebury"))
    p.add_argument(
        "--presets",
        default=",".join(
            n
            # mccnn-accurate costs minutes per scene on a CPU: ask for it explicitly
            for n in ("default", "accurate", "motion", "mccnn-fast")
            if n in available_presets()
        ),
    )
    p.add_argument("--scenes", default="", help="comma-separated scene names (default: all)")
    p.add_argument("--repeat", type=int, default=1, help="timing runs per method (best kept)")
    p.add_argument("--no-throughput", action="store_true")
    return p.parse_args(argv)


def _available_presets(names: str) -> list[str]:
    """The comma-separated presets that this install can run (the others named on stderr)."""
    presets = []
    for name in [s for s in names.split(",") if s]:
        if preset_available(name):
            presets.append(name)
        else:
            print(f"# preset {name!r} not available, skipped", file=sys.stderr)
    return presets


def _scene_paths(data: str, scenes: str) -> list[Path]:
    """The scenes under ``data``: all, or those named (``Teddy`` or ``2003/Teddy``)."""
    wanted = {s for s in scenes.split(",") if s}
    return [
        q
        for q in list_scenes(data)
        if not wanted or q.name in wanted or f"{q.parent.name}/{q.name}" in wanted
    ]


def _methods(presets: list[str]) -> dict[str, Method]:
    """``name -> fn(left, right, min_d, num_d) -> disparity_px``: SGBM HH and 3-way, then
    each preset that can be built here (the others named on stderr)."""
    methods: dict[str, Method] = {
        "sgbm-hh": lambda L, R, a, b: sgbm(L, R, a, b, cv2.STEREO_SGBM_MODE_HH),
        "sgbm-3way": lambda L, R, a, b: sgbm(L, R, a, b, cv2.STEREO_SGBM_MODE_SGBM_3WAY),
    }
    for name in presets:
        try:
            matcher = DenseMatcher(name)
        except (InputError, ImportError) as exc:
            print(f"# preset {name!r} cannot run here, skipped: {exc}", file=sys.stderr)
            continue
        methods[name] = (
            lambda m: (
                lambda L, R, a, b: m.match(L, R, min_disparity=a, num_disparities=b).disparity_px
            )
        )(matcher)
    return methods


def _score_scenes(paths: list[Path], methods: dict[str, Method], repeat: int
                  ) -> dict[str, list[tuple[float, ...]]]:
    """Every method on every scene, one printed row each; ``method -> rows`` of
    ``(bad2.0, bad1.0, avgerr, time_s, cpu_s, weight)``."""
    rows: dict[str, list[tuple[float, ...]]] = {m: [] for m in methods}
    print(
        f"{'scene':24s} {'method':16s} {'bad2.0':>7s} {'bad1.0':>7s} {'avgerr':>7s} "
        f"{'time_s':>7s} {'cpu_s':>7s} {'Mpx*D':>7s}"
    )
    for path in paths:
        sc = load_scene(path)
        num_d = int(math.ceil(sc.ndisp / 16.0) * 16)
        for mname, fn in methods.items():
            disp, t, tc = timed(lambda: fn(sc.left, sc.right, 0, num_d), repeat)  # noqa: B023
            met = evaluate_disparity(disp, sc.gt_disparity, max_disparity=float(sc.ndisp))
            rows[mname].append(
                (met.bad_dense[2.0], met.bad_dense[1.0], met.avgerr, t, tc, sc.weight)
            )
            print(
                f"{sc.name:24s} {mname:16s} {met.bad_dense[2.0]:7.4f} "
                f"{met.bad_dense[1.0]:7.4f} {met.avgerr:7.3f} {t:7.3f} {tc:7.3f} "
                f"{sc.left.shape[0] * sc.left.shape[1] * num_d / 1e6:7.1f}",
                flush=True,
            )
    return rows


def _print_averages(rows: dict[str, list[tuple[float, ...]]], n_scenes: int) -> None:
    """The weighted averages of each method and its ratios to SGBM HH."""
    print("\naverage over", n_scenes, "scenes (MiddEval3 training weights; others 1.0)")
    print(
        f"{'method':16s} {'bad2.0':>7s} {'bad1.0':>7s} {'avgerr':>7s} {'time_s':>7s} "
        f"{'cpu_s':>7s} {'bad2/HH':>8s} {'time/HH':>8s} {'cpu/HH':>8s}"
    )
    avg = {}
    for mname, r in rows.items():
        a = np.array(r)
        w = a[:, 5] / a[:, 5].sum()
        avg[mname] = (a[:, :5] * w[:, None]).sum(0)
    hh = avg["sgbm-hh"]
    for mname, (b2, b1, ae, t, tc) in avg.items():
        print(
            f"{mname:16s} {b2:7.4f} {b1:7.4f} {ae:7.3f} {t:7.3f} {tc:7.3f} {b2 / hh[0]:8.3f} "
            f"{t / hh[3]:8.3f} {tc / hh[4]:8.3f}"
        )
    print("(time = wall clock, cpu = CPU seconds of this process; SGBM may use 2 threads)")


def _print_throughput(presets: list[str]) -> None:
    """The motion presets' pairs/s (:func:`motion_throughput`), those asked for."""
    for name in ("motion", "motion-precise"):
        if name in presets:
            r = motion_throughput(name)
            print(
                f"\n{name} preset, 640x360, 32 disparities, pairs/s: video (per-frame feature "
                f"cache) {r['video_wall']:.1f} wall, {r['video_cpu']:.1f} per CPU-s; "
                f"independent pairs {r['independent_wall']:.1f} wall, "
                f"{r['independent_cpu']:.1f} per CPU-s; two threads "
                f"{r['two_threads_wall']:.1f} wall"
            )


def main(argv: list[str] | None = None) -> int:
    """Score and time every method on the scenes, then the averages and throughput.

    Args:
        argv: the command line (default: ``sys.argv[1:]``).

    Returns:
        0, or 1 when no scene was found.
    """
    args = _parse_args(argv)
    presets = _available_presets(args.presets)
    paths = _scene_paths(args.data, args.scenes)
    methods = _methods(presets)
    # warm-up: compile every kernel once on a small pair
    if paths:
        s0 = load_scene(paths[0])
        for fn in methods.values():
            fn(s0.left[:64, :160], s0.right[:64, :160], 0, 32)
    rows = _score_scenes(paths, methods, args.repeat)
    if not paths:
        print("no scenes found", file=sys.stderr)
        return 1
    _print_averages(rows, len(paths))
    if not args.no_throughput:
        _print_throughput(presets)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
