"""CPU time of the pipeline's per-pair work (prepare, match, reproject) on the same pairs.

The pairs of a short ``lab`` clip are measured once (one streaming pass, as
``pipeline_throughput.py`` renders and caches it), then ``MotionStereoPipeline.match_pair``
runs on each of them ``--repeat`` times in this one thread. Each call is timed by the
process's CPU time (every thread's: OpenCV's pool included) and by the wall clock, with the
prepare / match / reproject split of its own timings (wall). On a machine shared with other
work the wall-clock times swing with the load; the CPU time much less, so two versions of the
code compare by running this script alternately on each and reading the CPU medians (it still
grows somewhat with the load, through shared caches and cores).

Run: ``.venv/bin/python benchmarks/prepare_cpu.py [--size 1280x720] [--repeat 5]
[--scene lab-grey] [--presets motion,motion-unlocked]`` (several presets run in turn, round by
round, on the same pairs; their CPU medians are given as ratios against the first).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from motionstereo.pipeline.monocular import MotionStereoPipeline, PipelineConfig
from motionstereo.pipeline.run import make_segmenter_for
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry
from motionstereo.video.source import open_source

SIZES = {"640x360": "lab-sd", "1280x720": "lab"}
#: ``--scene``: the clips of each size (``lab-grey``: a grey pyramid on the belt's own
#: texture, which the segmenter cannot see: the geometry-first foreground; ``sea``: a plain
#: belt, the colour foreground, 1280x720 only)
SCENES = {"lab": SIZES, "lab-grey": {"640x360": "lab-grey-sd", "1280x720": "lab-grey"},
          "sea": {"1280x720": "sea"}}


def measured_pairs(pipe: MotionStereoPipeline, clip: Path) -> list[tuple[int, object]]:
    """``(index, pair)`` of every pair one streaming pass matches (matched as it goes)."""
    pairs: list[tuple[int, object]] = []
    original = pipe._match_or_keep

    def spy(index: int, pair: object) -> object:
        pairs.append((index, pair))
        return original(index, pair)

    pipe._match_or_keep = spy  # type: ignore[method-assign]
    list(pipe.process(open_source(clip / "clip.mp4")))
    pipe._match_or_keep = original  # type: ignore[method-assign]
    return pairs


def main() -> None:
    """Print each preset's per-pair times and the CPU ratio against the first."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("out/bench-throughput"))
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--size", default="1280x720", choices=sorted(SIZES))
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--scene", default="lab", choices=sorted(SCENES),
                        help="the clips: lab, lab-grey (geometry-first) or sea (a plain belt, "
                             "1280x720 only)")
    parser.add_argument("--presets", default="motion",
                        help="matcher presets, comma-separated, run in turn on the same pairs "
                             "(e.g. motion,motion-unlocked); ratios are against the first")
    args = parser.parse_args()
    if args.size not in SCENES[args.scene]:
        parser.error(f"--scene {args.scene} has no {args.size} clip")
    name = SCENES[args.scene][args.size]
    clip = args.work / name
    render_clip(load_scene(name, {"frames": args.frames}), clip, overwrite=False)
    geometry = true_belt_geometry(clip)
    presets = args.presets.split(",")
    pipes = {p: MotionStereoPipeline(geometry, PipelineConfig(preset=p),
                                     segmenter=make_segmenter_for("threshold", geometry), workers=1)
             for p in presets}
    # each pipeline's own streaming pass (the same pairs), also its warm-up: kernels, buffers
    pairs = {p: measured_pairs(pipe, clip) for p, pipe in pipes.items()}
    cpu: dict[str, list[float]] = {p: [] for p in presets}
    wall: dict[str, list[float]] = {p: [] for p in presets}
    stages = {p: {"prepare": [], "match": [], "reproject": []} for p in presets}
    for _ in range(args.repeat):  # the presets alternate: each round runs every one
        for preset, pipe in pipes.items():
            for index, pair in pairs[preset]:
                c0, t0 = time.process_time(), time.perf_counter()
                result = pipe.match_pair(index, pair)  # type: ignore[arg-type]
                cpu[preset].append(time.process_time() - c0)
                wall[preset].append(time.perf_counter() - t0)
                for key, values in stages[preset].items():
                    values.append(result.timings_s[key])
    base = statistics.median(cpu[presets[0]])
    for preset in presets:
        med = statistics.median(cpu[preset])
        print(f"{args.size} {name} {preset}: {len(pairs[preset])} pairs x {args.repeat}: "
              f"per pair CPU median {1e3 * med:.1f} ms "
              f"(mean {1e3 * statistics.fmean(cpu[preset]):.1f}, "
              f"{med / base:.3f} x {presets[0]}), wall median "
              f"{1e3 * statistics.median(wall[preset]):.1f} ms; wall medians "
              + " ".join(f"{k} {1e3 * statistics.median(v):.1f}"
                         for k, v in stages[preset].items()),
              flush=True)


if __name__ == "__main__":
    main()
