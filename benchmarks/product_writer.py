"""The product writer: CPU per pair and bytes per pair at each ``--png-compression``, and how
much of it holds Python's GIL (whether it can overlap the next pair's compute).

A short ``lab`` clip (1280x720 by default; cached in ``--work``) is run through the pipeline
once and its pairs kept in memory; then each pair's measure-and-write step (what
:class:`~motionstereo.pipeline.writer.RunWriter` runs in its thread: the objects measured,
every product written into a scratch folder) is timed in this thread's CPU clock, for every
setting in turn, ``--repeat`` rounds alternated. The baseline is the writer as it was before
``--png-compression`` (every PNG with OpenCV's default parameters: zlib level 1, RLE
strategy, ``sub`` filter), run in the same process and the same rounds; the ratios are to it.

``GIL share``: the writer step runs while a second thread spins pure Python (it needs the GIL
all the time); the probe's iteration rate during the writer over its rate alone (measured
just before, in the same round). Two controls calibrate it at the machine's load of the
moment: SHA-256 of a large buffer (releases the GIL: the probe is held back only by the
cores it shares) and a pure-Python loop (holds it). ``GIL held`` places the writer between
them: 0 = like SHA-256, 1 = like pure Python.

``--whole-runs N``: also N alternated rounds of a whole ``run_clip`` of the clip (2 workers,
every product, no models) with the writer before and the default one: the process's CPU
seconds (every thread) and wall seconds of each.

Run: ``.venv/bin/python benchmarks/product_writer.py [--size 1280x720] [--pairs 4]``.
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from motionstereo.io.product_list import PRODUCTS
from motionstereo.io.products import in_raw_view
from motionstereo.pipeline.monocular import MotionStereoPipeline, PipelineConfig
from motionstereo.pipeline.run import _pair_products, make_segmenter_for
from motionstereo.pipeline.writer import Measuring, RunWriter
from motionstereo.segment.tracking import InstanceTracker
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry
from motionstereo.video.source import open_source
from pipeline_throughput import free_cores  # benchmarks/ is the script's folder

SCENES = {"640x360": "lab-sd", "1280x720": "lab"}
#: the settings timed: ``--png-compression`` values (None: the default), and the baseline
SETTINGS: dict[str, Any] = {"before (OpenCV default)": "opencv", "default": None, "0": 0,
                            "1": 1, "6": 6, "9": 9}


def _pairs(clip: Path, n: int) -> tuple[list[Any], Measuring]:
    """The first ``n`` pairs of the clip, as the run hands them to its writer."""
    geometry = true_belt_geometry(clip)
    pipe = MotionStereoPipeline(geometry, PipelineConfig(max_pairs=n),
                                segmenter=make_segmenter_for("threshold", geometry), workers=1)
    tracker, made, last = InstanceTracker(), [], None
    for result in pipe.process(open_source(clip / "clip.mp4")):
        shift = 0.0 if last is None else result.pair.left.position_px - last
        last = result.pair.left.position_px
        labels, _ = tracker.update(result.foreground, travel_px=shift)
        made.append(_pair_products(result, labels))
    x, y, w, h = pipe.geometry.roi
    view = in_raw_view(pipe.aligner.map_x[y : y + h, x : x + w],
                       pipe.aligner.map_y[y : y + h, x : x + w], geometry.camera.image_size)
    return made, Measuring(pipe.px_per_mm, float(geometry.belt_distance_mm),
                           200.0, view)


def _writer(out: Path, setting: Any) -> RunWriter:
    if out.exists():
        shutil.rmtree(out)
    writer = RunWriter(out, resume=False, products=PRODUCTS, clouds="all",
                       png_compression=None if setting == "opencv" else setting)
    if setting == "opencv":  # the writer before --png-compression
        writer.files._png_maps = writer.files._png_colour = []
    return writer


def _write_all(writer: RunWriter, pairs: list[Any], measuring: Measuring) -> float:
    """Thread CPU seconds of measuring and writing every pair."""
    writer._measuring = measuring
    t0 = time.thread_time()
    for pair in pairs:
        writer._measure_and_write(lambda pair=pair: pair)
    return time.thread_time() - t0


def _probe_rate(seconds: float | None = None, stop: threading.Event | None = None) -> float:
    """Iterations per second of a pure-Python loop (for ``seconds``, or until ``stop``)."""
    n, t0 = 0, time.perf_counter()
    while True:
        for _ in range(2000):
            n += 1
        elapsed = time.perf_counter() - t0
        if (stop is not None and stop.is_set()) or (seconds is not None and elapsed >= seconds):
            return n / elapsed


def _gil_share(writer: RunWriter, pairs: list[Any], measuring: Measuring) -> float:
    """The probe's rate while the writer runs, over its rate alone just before."""
    t0 = time.perf_counter()
    _write_all(writer, pairs, measuring)
    alone = _probe_rate(seconds=time.perf_counter() - t0)
    stop, rates = threading.Event(), []
    probe = threading.Thread(target=lambda: rates.append(_probe_rate(stop=stop)))
    probe.start()
    _write_all(writer, pairs, measuring)
    stop.set()
    probe.join()
    return rates[0] / alone


def _control_share(job: Any, seconds: float) -> float:
    """The probe's share (:func:`_gil_share`) beside ``job(seconds)`` instead of the writer."""
    alone = _probe_rate(seconds=seconds)
    stop, rates = threading.Event(), []
    probe = threading.Thread(target=lambda: rates.append(_probe_rate(stop=stop)))
    probe.start()
    job(seconds)
    stop.set()
    probe.join()
    return rates[0] / alone


def _sha_for(seconds: float) -> None:
    data = bytes(8 << 20)
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        hashlib.sha256(data).digest()


def _python_for(seconds: float) -> None:
    _probe_rate(seconds=seconds)


def _whole_runs(clip: Path, rounds: int) -> None:
    """Alternated whole runs of ``clip`` with the writer before and the default one."""
    from motionstereo.pipeline import products as product_module
    from motionstereo.pipeline.run import run_clip

    geometry = true_belt_geometry(clip)
    original = product_module.png_params
    times: dict[str, list[tuple[float, float]]] = {"before (OpenCV default)": [], "default": []}
    with tempfile.TemporaryDirectory() as scratch:
        for _ in range(rounds):
            for name in times:
                product_module.png_params = ((lambda level, colour=False: [])
                                             if name.startswith("before") else original)
                out = Path(scratch) / "run"
                shutil.rmtree(out, ignore_errors=True)
                t0, c0 = time.perf_counter(), time.process_time()
                summary = run_clip(clip / "clip.mp4", geometry, out, workers=2,
                                   segmenter=make_segmenter_for("threshold", geometry))
                times[name].append((time.process_time() - c0, time.perf_counter() - t0))
    product_module.png_params = original
    pairs = summary["pairs"]
    base = statistics.median(c for c, _ in times["before (OpenCV default)"])
    for name, runs in times.items():
        cpu = statistics.median(c for c, _ in runs)
        print(f"whole run, {name:<24} {pairs} pairs: cpu ms/pair {1e3 * cpu / pairs:.0f} "
              f"(ratio {cpu / base:.2f}); rounds cpu s "
              + ", ".join(f"{c:.1f}" for c, _ in runs) + "; wall s "
              + ", ".join(f"{w:.1f}" for _, w in runs), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("out/bench-writer"))
    parser.add_argument("--size", default="1280x720", choices=sorted(SCENES))
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--pairs", type=int, default=4)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--no-gil", action="store_true", help="skip the GIL probe")
    parser.add_argument("--whole-runs", type=int, default=0, metavar="N")
    parser.add_argument("--settings", default=",".join(SETTINGS),
                        help="the settings timed (names of the table's first column)")
    args = parser.parse_args()
    clip = args.work / SCENES[args.size]
    render_clip(load_scene(SCENES[args.size], {"frames": args.frames}), clip, overwrite=False)
    pairs, measuring = _pairs(clip, args.pairs)
    print(f"{args.size}: {len(pairs)} pairs; cores free {free_cores():.2f} (of 2)", flush=True)
    if args.whole_runs:
        _whole_runs(clip, args.whole_runs)
    names = ["before (OpenCV default)", *(n for n in args.settings.split(",")
                                          if n in SETTINGS and not n.startswith("before"))]
    cpu: dict[str, list[float]] = {k: [] for k in names}
    gil: dict[str, list[float]] = {k: [] for k in names}
    controls: dict[str, list[float]] = {"sha256": [], "python": []}
    size: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as scratch:
        for _ in range(args.repeat):
            for name in names:
                out = Path(scratch) / "out"
                writer = _writer(out, SETTINGS[name])
                cpu[name].append(_write_all(writer, pairs, measuring) / len(pairs))
                size[name] = sum(p.stat().st_size for p in out.rglob("*.png")) / len(pairs)
                if not args.no_gil:
                    gil[name].append(_gil_share(_writer(out, SETTINGS[name]), pairs, measuring))
            if not args.no_gil:
                controls["sha256"].append(_control_share(_sha_for, 1.0))
                controls["python"].append(_control_share(_python_for, 1.0))
    base = statistics.median(cpu[names[0]])
    free_share = statistics.median(controls["sha256"]) if not args.no_gil else float("nan")
    held_share = statistics.median(controls["python"]) if not args.no_gil else float("nan")
    if not args.no_gil:
        print(f"GIL share of the controls: SHA-256 {free_share:.2f}, pure Python "
              f"{held_share:.2f}")
    print(f"{'setting':<24}{'cpu ms/pair':>12}{'ratio':>7}{'PNG MB/pair':>13}{'GIL share':>11}"
          f"{'GIL held':>10}   (cpu: median of the rounds; every product, clouds included)")
    for name in names:
        med = statistics.median(cpu[name])
        share = statistics.median(gil[name]) if gil[name] else float("nan")
        held = (free_share - share) / (free_share - held_share)
        print(f"{name:<24}{1e3 * med:>12.1f}{med / base:>7.2f}{size[name] / 1e6:>13.2f}"
              f"{share:>11.2f}{held:>10.2f}   rounds: "
              + ", ".join(f"{1e3 * c:.0f}" for c in cpu[name]))


if __name__ == "__main__":
    main()
