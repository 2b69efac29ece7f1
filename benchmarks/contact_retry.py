"""Cost of matching a pair again when its belt-contact floor was cut off by the search.

On a plain belt with tall objects (`oblique-sd`) the travel measured on the objects is up to
24 % long; the belt-contact floor then lies below the disparities searched (4 % of Z_b below
the belt) and the pair is matched again, searched as low as ``max_height_mm`` allows
(``MotionStereoPipeline.match_pair``). This runs the same clip twice in one process, the
retry off (the floor test disabled) and on, and prints the pairs' summed stage times, the
wall time and their ratios. Run:
``PYTHONPATH=src .venv/bin/python benchmarks/contact_retry.py [--frames 40] [--work DIR]``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import motionstereo.pipeline.monocular as monocular
from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import make_segmenter_for, run_clip
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry


def stage_seconds(out: Path) -> dict[str, float]:
    """The run's pairs' ``timings_s``, summed by stage."""
    total: dict[str, float] = {}
    for path in sorted((out / "pairs").glob("*.json")):
        for stage, s in json.loads(path.read_text())["timings_s"].items():
            total[stage] = total.get(stage, 0.0) + float(s)
    return total


def timed_run(clip: Path, out: Path, *, retry: bool) -> tuple[float, dict[str, float]]:
    """Wall seconds and stage seconds of one run, with or without the retry."""
    saved = monocular._FLOOR_AT_BOTTOM_PX
    monocular._FLOOR_AT_BOTTOM_PX = saved if retry else float("-inf")
    try:
        geometry = true_belt_geometry(clip)
        config = PipelineConfig(max_height_mm=250.0, write_clouds=False)
        t0 = time.perf_counter()
        run_clip(clip / "clip.mp4", geometry, out, config=config,
                 segmenter=make_segmenter_for("threshold", geometry))
        return time.perf_counter() - t0, stage_seconds(out)
    finally:
        monocular._FLOOR_AT_BOTTOM_PX = saved


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--work", type=Path, default=None,
                        help="folder for the clip and runs (default: a temporary one)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        clip = work / f"oblique-sd-{args.frames}"
        if not (clip / "DONE").exists():
            render_clip(load_scene("oblique-sd", {"frames": args.frames}), clip)
        timed_run(clip, work / "warm", retry=True)  # numba kernels, caches
        runs = {}
        for i, retry in enumerate((False, True, False, True)):
            name = "retry" if retry else "off"
            wall, stages = timed_run(clip, work / f"run-{i}-{name}", retry=retry)
            best = runs.get(name)
            if best is None or wall < best[0]:
                runs[name] = (wall, stages)
        (off_wall, off), (on_wall, on) = runs["off"], runs["retry"]
        print(f"oblique-sd, {args.frames} frames (best of 2 each, same process)")
        print(f"  wall: off {off_wall:.2f} s, retry {on_wall:.2f} s, "
              f"ratio {on_wall / off_wall:.2f}")
        for stage in sorted(set(off) | set(on)):
            a, b = off.get(stage, 0.0), on.get(stage, 0.0)
            print(f"  {stage:>10}: off {a:.2f} s, retry {b:.2f} s, "
                  f"ratio {b / a if a else float('nan'):.2f}")


if __name__ == "__main__":
    main()
