"""Binocular reconstruction of a pair of clips into a run folder (the library behind
``motionstereo run-binocular`` and :func:`motionstereo.reconstruct_binocular`).

The products have the monocular layout (height/depth maps, clouds in the belt frame of the
left camera, objects), on the rectified left grid. ``time_offset_s`` compensates a right
camera that exposes later than the left one (unsynchronised USB cameras); the belt speed comes
from ``belt_speed_mm_s`` or is measured on the left clip.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from motionstereo.errors import InputError
from motionstereo.log import ProgressReporter
from motionstereo.video.pairing import pairing_tolerance_s
from motionstereo.video.source import FolderTiming

_log = logging.getLogger(__name__)


def run_binocular(
    left: str | Path, right: str | Path, rig: Any, belt: Any, out: str | Path, *,
    preset: str = "default", min_height_mm: float = -15.0, max_height_mm: float = 200.0,
    time_offset_s: float = 0.0, belt_speed_mm_s: float | None = None, stride: int = 1,
    max_pairs: int | None = None, write_clouds: bool = True, clouds: str | None = None,
    workers: int | None = None,
    progress: Callable[[str, int, int | None], None] | None = None,
    timing: FolderTiming | None = None, right_timing: FolderTiming | None = None,
    allow_other_camera: bool = False,
) -> dict[str, Any]:
    """Binocular reconstruction of a pair of clips into ``out`` (library entry point).

    Two videos are paired frame by frame; two image folders by time stamp (within half a
    frame interval), so a frame one recorder dropped does not shift every later pair.

    Args:
        left, right: the synchronised clips (videos or image folders) of the rig's cameras.
        rig: the calibrated :class:`~motionstereo.camera.rig.StereoRig`.
        belt: the left camera's belt geometry.
        out: output folder (the monocular layout).
        preset: matcher preset.
        min_height_mm, max_height_mm: heights searched.
        time_offset_s: right exposure minus left exposure, s.
        belt_speed_mm_s: belt speed for the offset (None: measured on the left clip).
        stride: use every ``stride``-th frame pair.
        max_pairs: stop after this many pairs.
        write_clouds: write the PLY clouds (False is ``clouds="none"``).
        clouds: what each pair's PLY holds: ``"all"`` (default) every valid point,
            ``"objects"`` the objects' points and the belt within
            :data:`~motionstereo.pipeline.products.OBJECT_CLOUD_MARGIN_MM` of them, ``"none"``
            no cloud.
        workers: matching threads (see :class:`~motionstereo.pipeline.binocular.
            BinocularPipeline`); the products are then written in a thread of their own.
        progress: ``progress("pairs", done, total)`` after each pair, ``total`` from the
            frames the clips declare (None when unknown). None: a
            :class:`~motionstereo.log.ProgressReporter`, whose lines are INFO records of
            ``motionstereo.progress`` (shown where logging is configured).
        timing: how image folders are timed (default: their ``timestamps.csv``).
        right_timing: the right folder's timing when it differs (default: ``timing``).
        allow_other_camera: use a belt made for another camera than the rig's left one
            (recorded as a warning in the summary); otherwise that is an error.

    Returns:
        The summary written to ``out/summary.json``.

    The output folder is locked meanwhile (:func:`~motionstereo.io.lock.output_lock`).

    Raises:
        InputError: unreadable clips, frames of another size than the rig's cameras, a belt
            made for another camera than the rig's left one, or no frame pair at all.
    """
    from motionstereo.io.lock import output_lock
    from motionstereo.pipeline.products import resolve_cloud_mode

    mode = resolve_cloud_mode(clouds, write_clouds)
    with output_lock(out, command="run-binocular"), ProgressReporter("run-binocular") as own:
        return _run_binocular(
            left, right, rig, belt, out, preset=preset, min_height_mm=min_height_mm,
            max_height_mm=max_height_mm, time_offset_s=time_offset_s,
            belt_speed_mm_s=belt_speed_mm_s, stride=stride, max_pairs=max_pairs,
            clouds=mode, workers=workers, progress=progress or own,
            timing=timing, right_timing=right_timing, allow_other_camera=allow_other_camera)


def _run_binocular(
    left: str | Path, right: str | Path, rig: Any, belt: Any, out: str | Path, *,
    preset: str, min_height_mm: float, max_height_mm: float, time_offset_s: float,
    belt_speed_mm_s: float | None, stride: int, max_pairs: int | None, clouds: str,
    workers: int | None, progress: Callable[[str, int, int | None], None] | None,
    timing: FolderTiming | None, right_timing: FolderTiming | None,
    allow_other_camera: bool = False,
) -> dict[str, Any]:
    """:func:`run_binocular` with the output folder locked."""
    from dataclasses import replace

    from motionstereo.belt.geometry import check_belt_camera

    other_camera = check_belt_camera(replace(belt, camera=rig.left), belt="the belt geometry",
                                     camera="the rig's left camera",
                                     allow_other_camera=allow_other_camera)
    import numpy as np
    from scipy import ndimage

    from motionstereo.belt.geometry import save_belt
    from motionstereo.camera.rig import compensate_time_offset
    from motionstereo.io.products import in_raw_view
    from motionstereo.pipeline._workers import BackgroundCalls
    from motionstereo.pipeline.binocular import BinocularPipeline
    from motionstereo.pipeline.products import OBJECT_CLOUD_MARGIN_MM, ProductWriter
    from motionstereo.reconstruct.measure import measure_objects
    from motionstereo.stereo.result import without_counterpart
    from motionstereo.video.fingerprint import clip_fingerprint
    from motionstereo.video.source import open_source

    timing = timing or FolderTiming()
    right_timing = right_timing or timing
    if time_offset_s and belt_speed_mm_s is None:
        belt_speed_mm_s = _measure_speed(left, belt, timing)
    rig_eff = compensate_time_offset(rig, belt.belt_direction, belt_speed_mm_s or 0.0,
                                     time_offset_s)
    pipe = BinocularPipeline(rig_eff, belt, preset=preset, min_height_mm=min_height_mm,
                             max_height_mm=max_height_mm, workers=workers)
    sources = (open_source(left, **timing.as_kwargs()),
               open_source(right, **right_timing.as_kwargs()))
    pair_tolerance_s = pairing_tolerance_s(*sources)
    for source, camera, side in zip(sources, (rig.left, rig.right), ("left", "right"),
                                    strict=True):
        if source.size is not None and tuple(source.size) != tuple(camera.image_size):
            raise InputError(f"frames are {source.size[0]}x{source.size[1]} px, the rig's "
                             f"{side} camera is {camera.image_size[0]}x{camera.image_size[1]} px",
                             source.path)
    writer = ProductWriter(out)
    save_belt(belt, Path(out) / "belt.yaml", embed_camera=True)
    (lx, ly), _ = pipe._maps
    writer.write_grid(lx, ly, pipe._R_virtual_from_rect @ np.linalg.inv(pipe.rig.P1[:, :3]),
                      belt.belt_distance_mm, raw_size_px=tuple(rig.left.image_size))
    in_view = in_raw_view(lx, ly, rig.left.image_size)
    px_per_mm = pipe.rig.focal_px / belt.belt_distance_mm
    cloud_margin_px = round(OBJECT_CLOUD_MARGIN_MM * px_per_mm)

    def measure_and_write(res: Any) -> None:
        fg = np.nan_to_num(res.reconstruction.height_mm, nan=0.0) > 5.0  # objects: > 5 mm
        labels, _ = ndimage.label(fg, structure=np.ones((3, 3)))  # one id per object, per pair
        objects = measure_objects(res.reconstruction.height_mm, labels,
                                  res.reconstruction.xyz_belt_mm, px_per_mm=px_per_mm,
                                  belt_distance_mm=belt.belt_distance_mm,
                                  in_view=in_view & ~without_counterpart(res.validity),
                                  height_limit_mm=pipe.max_height_mm)
        writer.write_arrays(res.index, res.reconstruction, res.confidence, res.colour_bgr,
                            labels, objects, clouds=clouds, cloud_margin_px=cloud_margin_px,
                            validity=res.validity, record={
                                "left_frame": res.frame, "right_frame": res.frame,
                                "baseline_mm": round(pipe.rig.baseline_mm, 6),
                                "match_s": round(res.timings_s["match"], 4),
                                "timings_s": res.timings_s})

    t0 = time.perf_counter()
    n = 0
    total = _expected_pairs(sources, stride, max_pairs)
    # products (PNG, NPY, PLY: their writers release the GIL) are written in a thread while
    # the next pairs are matched; the files are the same as with one thread
    with BackgroundCalls(enabled=pipe.workers > 1) as io:
        for res in pipe.run(*sources, stride=stride, max_pairs=max_pairs,
                            pair_tolerance_s=pair_tolerance_s):
            io.submit(measure_and_write, res)
            n += 1
            if progress is not None:
                progress("pairs", n, total if total is None or n <= total else None)
    elapsed = time.perf_counter() - t0
    if n == 0:
        raise InputError("no frame pairs could be read", left)
    return writer.finish({
        "mode": "binocular", "left": str(left), "right": str(right),
        "baseline_mm": pipe.rig.baseline_mm, "rectified_focal_px": pipe.rig.focal_px,
        "time_offset_s": time_offset_s, "belt_speed_mm_s": belt_speed_mm_s,
        "disparity_range": list(pipe._range),
        "workers": pipe.workers,
        "clouds": {"mode": clouds, "object_margin_mm": OBJECT_CLOUD_MARGIN_MM},
        "pairing": ("by frame index" if pipe.pairing is None else
                    f"by time stamp within {pair_tolerance_s * 1e3:.1f} ms"),
        "notes": _pairing_notes(pipe),
        "warnings": [other_camera] if other_camera else [],
        "clip_fingerprints": {"left": clip_fingerprint(left), "right": clip_fingerprint(right)},
        "timings_s": {"total": elapsed, "pairs_per_s": n / elapsed if elapsed > 0 else 0.0},
    })


def _expected_pairs(sources: tuple[Any, Any], stride: int, max_pairs: int | None
                    ) -> int | None:
    """The pairs the clips' declared frame counts give (None when a count is unknown)."""
    counts = [getattr(s, "frame_count", None) or len(getattr(s, "files", ())) for s in sources]
    if not all(counts):
        return max_pairs
    pairs = math.ceil(min(counts) / stride)
    return min(pairs, max_pairs) if max_pairs is not None else pairs


def _pairing_notes(pipe: Any) -> list[str]:
    """Notes on frames that were not paired."""
    notes = []
    if pipe.pairing is not None and pipe.pairing.note():
        notes.append(pipe.pairing.note())
    if pipe.ended_first is not None:
        notes.append(f"the {pipe.ended_first} clip has only {pipe.frames_in_shorter} frame(s); "
                     "the other clip's later frames were not used")
    return notes


def _measure_speed(left: str | Path, belt: Any, timing: FolderTiming) -> float:
    """Median belt speed (mm/s) of the left clip, from the belt-motion loop
    (:func:`~motionstereo.motion.loop.measure_clip`) over its first frames: the median of
    the first 10 measured travels over the median interval between their frames."""
    import numpy as np

    from motionstereo.belt.align import FrameAligner
    from motionstereo.motion.loop import measure_clip
    from motionstereo.motion.measure import BeltMotion
    from motionstereo.video.source import open_source

    aligner = FrameAligner(belt, crop_to_roi=True)
    records = measure_clip(open_source(left, **timing.as_kwargs()), BeltMotion(cross_check=False),
                           align=aligner.align)
    times, travel = [], []
    for record in records:
        if record.measured:
            travel.append(record.estimate.travel_px)
            times.append(record.t_s)
        if len(travel) >= 10:
            break
    records.close()
    if not travel:
        raise InputError("cannot measure the belt speed on the left clip; give "
                         "--belt-speed-mm-s", left)
    dt = np.median(np.diff(times)) if len(times) > 1 else 1.0 / 30
    return float(np.median(travel) / belt.px_per_mm / dt)
