"""Resident memory over a long clip: flat after warm-up, and throughput against a short run.

A long 640x360 ``lab-sd`` clip (default 10 000 frames, 5.6 min at 30 fps) with a steady
stream of objects (a pyramid, a box or a fish every ``--spacing-mm`` of belt, two or three in
view at a time) is rendered once into ``--cache`` (default ``out/bench-cache``; kept for the
next run) in chunks of frames, each chunk by a renderer holding only the objects it can see,
so rendering stays linear in the frames. The clip is then reconstructed with
:func:`motionstereo.reconstruct` (the library call of ``run`` and ``batch``; models fused at
the end, no clouds unless ``--clouds``) while this process's resident memory is sampled
every 100 frames (from the run's progress callback). Printed: RSS at the end of the warm-up
(``--warmup-frames``, default 500), its largest growth after that (target < 5 %), the peak,
and the pairs/s of the long run against a run of the first ``--short-frames`` (100) frames of
the same clip in the same process (target: within 10 %).

Each sample's line also gives the process's CPU time (all threads) and the CPU seconds a
frame took since the last sample: on a shared machine whose load changes by the minute, the
CPU per frame, not the wall time, says whether a long run slows down.

Run: ``.venv/bin/python benchmarks/batch_memory.py [--frames 10000] [--cache DIR]``
(``--loop-frames 2000``: render 2000 frames and replay them up to ``--frames``: re-encoded
into one long clip, or with ``--replay`` decoded again at every replay, see
:class:`ReplaySource`). The
render takes about a second per frame on a busy 2-core machine (``--frames 2000`` for a
quicker check); the products go to a temporary folder (about 1.5 MB a pair without clouds)
removed at the end unless ``--out`` names one.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import shutil
import tempfile
import time
from fractions import Fraction
from pathlib import Path
from typing import Any

from motionstereo.batch.tasks import reset_peak_rss, rss_mb

#: the view's half-width at the belt, mm (640 px at f = 500 px, 750 mm up) plus an object
_REACH_MM = 480.0 + 300.0
_KINDS = (
    {"kind": "pyramid", "size_mm": [150.0, 150.0, 100.0]},
    {"kind": "box", "size_mm": [120.0, 80.0, 50.0], "tint": [0.9, 0.5, 0.3]},
    {"kind": "fish", "size_mm": [220.0, 60.0, 45.0], "tint": [0.6, 0.7, 0.8]},
)


def objects_for(frames: int, spacing_mm: float, speed_mm_s: float, fps: float
                ) -> list[dict[str, Any]]:
    """One object every ``spacing_mm`` of belt, entering the view one after the other."""
    travel_mm = frames / fps * speed_mm_s
    out = []
    k = 0
    while 520.0 + k * spacing_mm < travel_mm + _REACH_MM:
        kind = dict(_KINDS[k % len(_KINDS)])
        y = (-90.0, 0.0, 90.0)[(k // 3) % 3]
        kind.update(position_mm=[-520.0 - k * spacing_mm, y], yaw_deg=(37.0 * k) % 180.0)
        out.append(kind)
        k += 1
    return out


def render_long_clip(folder: Path, frames: int, *, spacing_mm: float, chunk: int = 100
                     ) -> Path:
    """``folder/clip.mp4`` (and ``camera.yaml``, ``belt.yaml``), unless already there."""
    spec = {"frames": frames, "spacing_mm": spacing_mm, "preset": "lab-sd", "version": 1}
    done = folder / "DONE.json"
    if done.is_file() and json.loads(done.read_text()) == spec:
        return folder  # (the renderer, and Open3D's memory, not even imported)
    import av

    from motionstereo.belt.geometry import save_belt
    from motionstereo.synth import load_scene, render_clip
    from motionstereo.synth.renderer import Renderer
    from motionstereo.synth.truth import true_belt_geometry

    base = {"camera": {"motion_blur_samples": 1}, "truth": {"depth": False, "height": False,
                                                            "mask": False}}
    scene = load_scene("lab-sd", {**base, "frames": 2})
    render_clip(scene, folder)  # camera.yaml and the truth the belt file is made from
    save_belt(true_belt_geometry(folder), folder / "belt.yaml", embed_camera=True)
    fps = float(scene["camera"]["fps"])
    speed = float(scene["belt"]["speed"]["speed_mm_s"])
    objects = objects_for(frames, spacing_mm, speed, fps)
    tmp = folder / "clip.mp4.part"
    container = av.open(str(tmp), "w", format="mp4")
    stream = container.add_stream("libx264", rate=Fraction(fps).limit_denominator(1001))
    stream.width, stream.height = scene["camera"]["image_size"]
    stream.pix_fmt = "yuv420p"
    stream.options = {"crf": "14", "preset": "fast"}
    t0 = time.perf_counter()
    for start in range(0, frames, chunk):
        stop = min(frames, start + chunk)
        s0, s1 = start / fps * speed, stop / fps * speed
        near = [o for o in objects if o["position_mm"][0] + s1 > -_REACH_MM
                and o["position_mm"][0] + s0 < _REACH_MM]
        renderer = Renderer(load_scene("lab-sd", {**base, "frames": frames, "objects": near,
                                                  "seed": start}))
        for i in range(start, stop):
            image, _ = renderer.render(i / fps, frame_index=i)
            frame = av.VideoFrame.from_ndarray(image, format="rgb24")
            frame.pts = i
            for packet in stream.encode(frame):
                container.mux(packet)
        rate = stop / (time.perf_counter() - t0)
        print(f"  rendered {stop}/{frames} frames ({rate:.1f} frames/s)", flush=True)
    for packet in stream.encode():
        container.mux(packet)
    container.close()
    tmp.replace(folder / "clip.mp4")
    done.write_text(json.dumps(spec))
    return folder


def loop_clip(source: Path, folder: Path, frames: int) -> Path:
    """``folder/clip.mp4``: ``source``'s clip played over and over until ``frames`` frames, with
    time stamps that keep increasing (frame ``i`` at ``i / fps``), unless already there.

    Rendering 10 000 frames takes hours on a busy 2-core machine; decoding and re-encoding a
    rendered loop takes a minute. At every replay the scene jumps back to the loop's first
    frame (the belt's pattern and the objects jump, not its time): the odometry sees one bad
    frame there and recovers, like a cut in a real recording. What the memory check needs (a
    run over ``frames`` frames, every one decoded, paired and measured) is the same.
    """
    spec = {"frames": frames, "loop_of": str(source.resolve()), "version": 1}
    done = folder / "DONE.json"
    if done.is_file() and json.loads(done.read_text()) == spec:
        return folder
    import av

    folder.mkdir(parents=True, exist_ok=True)
    for name in ("camera.yaml", "belt.yaml"):
        shutil.copyfile(source / name, folder / name)
    tmp = folder / "clip.mp4.part"
    out = av.open(str(tmp), "w", format="mp4")
    stream = None
    written = 0
    t0 = time.perf_counter()
    while written < frames:
        with av.open(str(source / "clip.mp4")) as src:
            video = src.streams.video[0]
            if stream is None:
                stream = out.add_stream("libx264", rate=video.average_rate)
                stream.width, stream.height = video.width, video.height
                stream.pix_fmt = "yuv420p"
                stream.options = {"crf": "14", "preset": "fast"}
            for frame in src.decode(video):
                if written >= frames:
                    break
                copy = av.VideoFrame.from_ndarray(frame.to_ndarray(format="rgb24"),
                                                  format="rgb24")
                copy.pts = written
                for packet in stream.encode(copy):
                    out.mux(packet)
                written += 1
        print(f"  looped {written}/{frames} frames ({written / (time.perf_counter() - t0):.0f}"
              " frames/s)", flush=True)
    assert stream is not None
    for packet in stream.encode():
        out.mux(packet)
    out.close()
    tmp.replace(folder / "clip.mp4")
    done.write_text(json.dumps(spec))
    return folder


class ReplaySource:
    """A video source that plays ``source``'s frames over and over up to ``frames`` frames, each
    replay decoded again from the file, with time stamps that keep increasing (replay ``k``'s
    frames shifted by ``k`` times the loop's length).

    What :func:`loop_clip` makes without its re-encoding (25 minutes for 10 000 frames on a
    loaded 2-core machine): every one of the ``frames`` frames is decoded (from the short
    file), aligned, paired and measured by the same library call; only the decoder's input is
    the short file again. The scene jumps back at every replay, as in :func:`loop_clip`.
    """

    def __init__(self, source: Any, frames: int) -> None:
        self._source = source
        self.frames = int(frames)
        self.size = source.size
        self.nominal_fps = source.nominal_fps
        self.frame_count = self.frames
        self.stats = source.stats

    def __getattr__(self, name: str) -> Any:
        return getattr(self._source, name)

    def __iter__(self) -> Any:
        written, offset_s = 0, 0.0
        period_s = 1.0 / float(self.nominal_fps)
        while written < self.frames:
            last_s = None
            for t_s, frame in self._source:
                if written >= self.frames:
                    return
                last_s = float(t_s)
                yield offset_s + last_s, frame
                written += 1
            if last_s is None:
                raise RuntimeError("ReplaySource: the clip has no frame")
            offset_s += last_s + period_s
            self.stats = self._source.stats


def replaying(frames: int) -> Any:
    """Make ``motionstereo``'s runs open every clip as a :class:`ReplaySource` of ``frames``
    frames (this benchmark's process only); returns what undoes it."""
    import motionstereo.pipeline.run as run_module

    opened = run_module.open_source

    def open_replayed(path: Any, **kwargs: Any) -> ReplaySource:
        return ReplaySource(opened(path, **kwargs), frames)

    run_module.open_source = open_replayed

    def undo() -> None:
        run_module.open_source = opened

    return undo


class _MallInfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in (
        "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
        "fordblks", "keepcost")]


def heap_mb() -> tuple[float, float] | None:
    """glibc's heap over all its arenas: (MiB in use, MiB free but kept), or None (not
    glibc). Tells what grows: what the program holds, or the allocator's free holes."""
    try:
        call = ctypes.CDLL(None).mallinfo2
    except (OSError, AttributeError):
        return None
    call.restype = _MallInfo2
    info = call()
    return (info.uordblks + info.hblkhd) / 2**20, info.fordblks / 2**20


def trim_heap() -> bool:
    """Hand glibc's free heap pages back to the system (``malloc_trim(0)``); False: not glibc."""
    try:
        return bool(ctypes.CDLL(None).malloc_trim(0))
    except (OSError, AttributeError):
        return False


def run_sampled(clip: Path, out: Path, *, every: int, trim_every: int | None = None,
                **settings: Any) -> dict[str, Any]:
    """Reconstruct ``clip`` into ``out`` with RSS samples every ``every`` frames (and, with
    ``trim_every``, the free heap handed back every so many frames, before the sample)."""
    import motionstereo

    samples: list[tuple[int, float]] = []
    cpu: list[tuple[int, float, float]] = []  # frame, wall s, process CPU s (all threads)

    def progress(stage: str, done: int, total: int | None) -> None:
        if stage == "frames" and trim_every and done % trim_every == 0:
            trim_heap()
        if stage == "frames" and done % every == 0:
            samples.append((done, rss_mb() or 0.0))
            cpu.append((done, time.perf_counter() - t0, time.process_time() - c0))
            rate = ""
            if len(cpu) > 1:
                (f0, w0, p0), (f1, w1, p1) = cpu[-2], cpu[-1]
                rate = (f", last {f1 - f0} frames: {(p1 - p0) / (f1 - f0):.3f} CPU s/frame, "
                        f"{(f1 - f0) / max(w1 - w0, 1e-9):.2f} frames/s")
            heap = heap_mb()
            held = "" if heap is None else (f" (heap: {heap[0]:.0f} MiB in use, "
                                            f"{heap[1]:.0f} MiB free in its arenas)")
            # printed as taken: a run cut short still tells its curve
            print(f"  frame {done}: rss {samples[-1][1]:.0f} MiB{held} at {cpu[-1][1]:.0f} s "
                  f"wall, {cpu[-1][2]:.0f} s CPU{rate}", flush=True)

    reset_peak_rss()
    t0 = time.perf_counter()
    c0 = time.process_time()
    rec = motionstereo.reconstruct(clip / "clip.mp4", camera=clip / "camera.yaml",
                                   belt=clip / "belt.yaml", out=out, progress=progress,
                                   resume=False, **settings)
    seconds = time.perf_counter() - t0
    cpu_s = time.process_time() - c0
    pairs = int(rec.summary["pairs"])
    return {"samples": samples, "pairs": pairs, "seconds": seconds, "cpu_s": cpu_s,
            "cpu_s_per_pair": cpu_s / pairs if pairs else float("nan"),
            "pairs_per_s": pairs / seconds if seconds else 0.0,
            "pipeline_pairs_per_s": rec.summary["timings_s"]["pairs_per_s"],
            "peak_mb": rss_mb(peak=True)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=10_000)
    parser.add_argument("--cache", type=Path, default=Path("out/bench-cache"))
    parser.add_argument("--spacing-mm", type=float, default=450.0)
    parser.add_argument("--warmup-frames", type=int, default=500)
    parser.add_argument("--short-frames", type=int, default=100)
    parser.add_argument("--every", type=int, default=100, help="RSS sample interval, frames")
    parser.add_argument("--clouds", default="none", choices=["all", "objects", "none"])
    parser.add_argument("--no-models", action="store_true")
    parser.add_argument("--workers", type=int, default=None, help="matching threads")
    parser.add_argument("--out", type=Path, help="keep the products here")
    parser.add_argument("--loop-frames", type=int, default=None,
                        help="render only this many frames and replay them, time stamps "
                        "increasing, up to --frames (see loop_clip)")
    parser.add_argument("--replay", action="store_true",
                        help="with --loop-frames: decode the rendered frames again at each "
                        "replay instead of re-encoding a long clip (see ReplaySource)")
    parser.add_argument("--trim-every", type=int, default=None,
                        help="hand the free heap back to the system (glibc malloc_trim) every "
                        "so many frames: tells what of the growth is the allocator's holes")
    args = parser.parse_args()

    if args.replay and args.loop_frames is not None and args.loop_frames < args.frames:
        clip = render_long_clip(args.cache / f"long-{args.loop_frames}", args.loop_frames,
                                spacing_mm=args.spacing_mm)
        replaying(args.frames)
        print(f"clip: the {args.loop_frames} rendered frames decoded again and replayed up to "
              f"{args.frames}")
    elif args.loop_frames is not None and args.loop_frames < args.frames:
        loop = render_long_clip(args.cache / f"long-{args.loop_frames}", args.loop_frames,
                                spacing_mm=args.spacing_mm)
        clip = loop_clip(loop, args.cache / f"long-{args.frames}-loop{args.loop_frames}",
                         args.frames)
        print(f"clip: the {args.loop_frames} rendered frames replayed up to {args.frames}")
    else:
        clip = render_long_clip(args.cache / f"long-{args.frames}", args.frames,
                                spacing_mm=args.spacing_mm)
    settings = {"clouds": args.clouds, "models": not args.no_models, "workers": args.workers,
                "trim_every": args.trim_every}
    work = Path(tempfile.mkdtemp(prefix="batch-memory-"))
    try:
        short = run_sampled(clip, work / "short", every=args.every, stop_frame=args.short_frames,
                            **settings)
        shutil.rmtree(work / "short")
        print(f"short run: {short['pairs']} pairs in {short['seconds']:.1f} s, "
              f"{short['cpu_s']:.1f} CPU s ({short['pairs_per_s']:.2f} pairs/s end to end, "
              f"{short['pipeline_pairs_per_s']:.2f} in the pipeline's pass, "
              f"{short['cpu_s_per_pair']:.3f} CPU s a pair)", flush=True)
        long = run_sampled(clip, args.out or work / "long", every=args.every, **settings)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    samples = long["samples"]
    after = [(f, mb) for f, mb in samples if f >= args.warmup_frames]
    if not after:
        raise SystemExit(f"no sample after the {args.warmup_frames}-frame warm-up: use a longer "
                         "--frames")
    ref = after[0][1]
    worst = max(mb for _, mb in after)
    growth = (worst - ref) / ref
    print(f"clip: {args.frames} frames at 640x360, {long['pairs']} pairs -> {clip}")
    listed = " ".join(f"{mb:.0f}" for _, mb in samples)
    print(f"rss (MiB) every {args.every} frames: {listed}")
    print(f"rss after the {args.warmup_frames}-frame warm-up: {ref:.0f} MiB; largest later "
          f"{worst:.0f} MiB: growth {100 * growth:+.1f} % (target < 5 %); process peak "
          f"{long['peak_mb']:.0f} MiB")
    for key, what in (("pipeline_pairs_per_s", "the pipeline's pass (summary.json)"),
                      ("pairs_per_s", "end to end, models included")):
        ratio = long[key] / short[key] if short[key] else float("nan")
        print(f"throughput, {what}: {long[key]:.2f} pairs/s over {args.frames} frames, "
              f"{short[key]:.2f} over the first {args.short_frames}: ratio {ratio:.3f} "
              "(target >= 0.9)")
    ratio = short["cpu_s_per_pair"] / long["cpu_s_per_pair"]
    print(f"CPU per pair, end to end: {long['cpu_s_per_pair']:.3f} s over {args.frames} frames, "
          f"{short['cpu_s_per_pair']:.3f} over the first {args.short_frames}: throughput ratio "
          f"{ratio:.3f} (the measure that a loaded machine disturbs least)")


if __name__ == "__main__":
    main()
