"""Run the motion-stereo pipeline on a clip and write its products (the ``run`` command)."""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from motionstereo.errors import InputError
from motionstereo.io.atomic import write_json_atomic
from motionstereo.io.products import in_raw_view
from motionstereo.log import ProgressReporter
from motionstereo.pipeline.monocular import (
    KeptPair,
    MotionStereoPipeline,
    PipelineConfig,
    config_to_dict,
)
from motionstereo.pipeline.products import (
    OBJECT_CLOUD_MARGIN_MM,
    PRODUCTS_VERSION,
    ProductWriter,
)
from motionstereo.reconstruct.measure import measure_objects
from motionstereo.segment.base import label_cores, segmentation_margin_px
from motionstereo.stereo.result import without_counterpart
from motionstereo.video.source import FolderTiming

if TYPE_CHECKING:
    from motionstereo.belt.geometry import BeltGeometry
    from motionstereo.camera.model import CameraModel

_log = logging.getLogger(__name__)


def load_inputs(camera: str | Path | CameraModel, belt: str | Path | BeltGeometry, *,
                allow_other_camera: bool = False,
                override_hint: str = "--allow-other-camera") -> BeltGeometry:
    """The belt geometry with the given camera, from files (``camera.yaml``, ``belt.yaml``)
    or loaded objects.

    A belt file records the camera it was calibrated with (its embedded camera, or a copy of
    the camera it names in ``made_for_camera``); one made for another camera (other size,
    intrinsics, distortion or lens model) would give wrong heights with no other sign, so it
    is refused unless ``allow_other_camera`` (then :func:`run_clip` warns, in
    ``summary.json`` and on stderr).

    Args:
        camera: a camera file or a :class:`~motionstereo.camera.model.CameraModel`.
        belt: a belt file or a :class:`~motionstereo.belt.geometry.BeltGeometry`.
        allow_other_camera: use a belt made for another camera.
        override_hint: how the caller says ``allow_other_camera`` (named in the error).

    Raises:
        InputError: a file cannot be read, or the belt is for another camera.
    """
    from motionstereo.belt.geometry import BeltGeometry, check_belt_camera, load_belt
    from motionstereo.camera.formats import load_camera
    from motionstereo.camera.model import CameraModel

    cam = camera if isinstance(camera, CameraModel) else load_camera(camera)
    geometry = (replace(belt, camera=cam) if isinstance(belt, BeltGeometry)
                else load_belt(belt, camera=cam))
    check_belt_camera(geometry, belt=_named(belt), camera=_named(camera),
                      allow_other_camera=allow_other_camera, override_hint=override_hint)
    return geometry


def _named(thing: object) -> str:
    """A path as given, or the type of a loaded object."""
    return str(thing) if isinstance(thing, str | Path) else f"{type(thing).__name__} object"


def camera_difference(a: Any, b: Any) -> str:
    """How two camera models differ, in words ("" when they are the same camera); see
    :func:`motionstereo.belt.geometry.camera_difference`."""
    from motionstereo.belt.geometry import camera_difference as difference

    return difference(a, b)


def make_segmenter_for(
    name: str, geometry: Any, *, masks_dir: str | Path | None = None,
    onnx_model: str | Path | None = None,
) -> Any:
    """A segmenter by name, wired to the aligned frames of ``geometry`` (it segments the
    belt ROI)."""
    if name == "none":
        return None
    from motionstereo.segment.base import make_segmenter

    if name == "masks":
        if masks_dir is None:
            raise InputError("segmentation 'masks' needs --masks DIR")
        from motionstereo.belt.align import FrameAligner

        aligner = FrameAligner(geometry, crop_to_roi=True, interpolation=0)  # nearest
        return make_segmenter("masks", folder=masks_dir, to_aligned=aligner.align)
    if name == "onnx":
        if onnx_model is None:
            raise InputError("segmentation 'onnx' needs --onnx-model FILE")
        return make_segmenter("onnx", model_path=onnx_model, color_order="bgr")
    return make_segmenter(name, color_order="bgr")


def run_clip(
    clip: str | Path,
    geometry: Any,
    out_dir: str | Path,
    *,
    config: PipelineConfig | None = None,
    segmenter: Any = None,
    resume: bool = True,
    progress: Callable[[str, int, int | None], None] | None = None,
    inputs: dict[str, str] | None = None,
    workers: int | None = None,
    timing: FolderTiming | None = None,
    models_follow: bool = False,
) -> dict[str, Any]:
    """Reconstruct every pair of a clip into ``out_dir``.

    Args:
        clip: video file or image folder.
        geometry: the belt geometry (with its camera).
        out_dir: output folder (layout in :mod:`motionstereo.pipeline.products`).
        config: pipeline configuration.
        segmenter: foreground segmenter (None: no segmentation).
        resume: keep pairs a previous run completed with the same clip, geometry, settings
            and segmenter (anything else changed: every pair is redone, with a note).
        progress: ``progress(stage, done, total)`` callback: ``("frames", done, total)``
            after each frame, ``total`` the frames the clip declares (None when unknown).
            None: a :class:`~motionstereo.log.ProgressReporter`, whose lines are INFO
            records of ``motionstereo.progress`` (shown where logging is configured).
        inputs: paths of the inputs, recorded in the summary.
        workers: threads that match pairs (see :class:`MotionStereoPipeline`); the
            products do not depend on it.
        timing: how an image folder's frames are timed (default: its ``timestamps.csv``).
        models_follow: the models stage
            (:func:`~motionstereo.reconstruct.model_files.build_object_models`) runs next:
            ``summary.json`` says ``"complete": false, "models": "pending"`` (and
            ``"pairs_complete": true``) until that stage rewrites it, last of all.

    Returns:
        The summary written to ``summary.json``.

    Raises:
        InputError: bad inputs, or another run is writing into ``out_dir`` (its lock,
            :func:`~motionstereo.io.lock.output_lock`, names the holder).
    """
    from motionstereo.io.lock import output_lock

    with output_lock(out_dir, command="run"), ProgressReporter("run") as own:
        return _run_clip(clip, geometry, out_dir, config, segmenter, resume, progress or own,
                         inputs, workers, timing or FolderTiming(), models_follow)


def _run_clip(clip: str | Path, geometry: Any, out_dir: str | Path,
              config: PipelineConfig | None, segmenter: Any, resume: bool,
              progress: Callable[[str, int, int | None], None] | None,
              inputs: dict[str, str] | None, workers: int | None,
              timing: FolderTiming, models_follow: bool = False) -> dict[str, Any]:
    """:func:`run_clip` with the output folder locked."""
    from motionstereo.pipeline._workers import BackgroundCalls
    from motionstereo.segment.tracking import InstanceTracker
    from motionstereo.video.source import open_source

    config = config or PipelineConfig()
    camera = geometry.camera
    source = open_source(clip, **timing.as_kwargs())
    if source.size is None:  # an image folder: the first image of another size is named
        source.expect_size(camera.image_size, "the camera's frames")
    if source.size is not None and tuple(source.size) != tuple(camera.image_size):
        raise InputError(f"frames are {source.size[0]}x{source.size[1]} but the camera file is "
                         f"for {camera.width}x{camera.height}", clip)
    if config.line_time_s and source.nominal_fps:
        readout_s = config.line_time_s * camera.height
        if readout_s >= 1.0 / source.nominal_fps:
            raise InputError(f"line time {config.line_time_s:g} s x {camera.height} rows = "
                             f"{readout_s * 1e3:.1f} ms of readout, longer than a frame "
                             f"interval ({1e3 / source.nominal_fps:.1f} ms at "
                             f"{source.nominal_fps:g} fps): --line-time-s is wrong", clip)
    resume = resume and _same_settings(Path(out_dir), clip, geometry, config, segmenter,
                                       timing)
    declared = getattr(source, "frame_count", None) or len(getattr(source, "files", ())) or None
    if progress is not None and declared:
        progress = _with_total(progress, declared)
    writer = ProductWriter(out_dir, resume=resume)
    from motionstereo.belt.geometry import save_belt

    save_belt(geometry, Path(out_dir) / "belt.yaml", embed_camera=True)
    pipeline = MotionStereoPipeline(geometry, config, segmenter=segmenter, progress=progress,
                                    workers=workers)
    x, y, w, h = pipeline.geometry.roi  # the belt and the room its tall objects need
    K = pipeline.camera
    Kv = np.array([[K.focal_px, 0, K.principal_point_px[0]], [0, K.focal_px,
                   K.principal_point_px[1]], [0, 0, 1.0]])
    writer.write_grid(pipeline.aligner.map_x[y : y + h, x : x + w],
                      pipeline.aligner.map_y[y : y + h, x : x + w], np.linalg.inv(Kv),
                      geometry.belt_distance_mm,
                      raw_size_px=tuple(geometry.camera.image_size))
    in_view = in_raw_view(pipeline.aligner.map_x[y : y + h, x : x + w],
                          pipeline.aligner.map_y[y : y + h, x : x + w],
                          geometry.camera.image_size)
    tracker = InstanceTracker()
    matched = 0
    modes: dict[str, int] = {}
    disagreeing: list[int] = []
    low_unconfirmed: list[int] = []
    at_height_limit: dict[int, set[int]] = {}  # pair -> its objects whose top reads the limit
    missed_objects = 0
    statuses: dict[str, int] = {}
    match_time = 0.0
    last_left_position: float | None = None
    t1 = time.perf_counter()

    margin_px = segmentation_margin_px(segmenter)
    cloud_margin_px = round(OBJECT_CLOUD_MARGIN_MM * pipeline.px_per_mm)

    def measure_and_write(result: Any, labels: np.ndarray) -> None:
        objects = measure_objects(result.reconstruction.height_mm,
                                  label_cores(labels, result.margin_px),
                                  result.reconstruction.xyz_belt_mm,
                                  px_per_mm=pipeline.px_per_mm,
                                  belt_distance_mm=float(geometry.belt_distance_mm),
                                  in_view=in_view & ~without_counterpart(result.validity),
                                  height_limit_mm=config.max_height_mm,
                                  validity=result.validity)
        writer.write_pair(result, labels, objects, clouds=config.clouds,
                          cloud_margin_px=cloud_margin_px)

    # the products of a pair (PNG compression, PLY, NPY: they release the GIL) are written
    # in a thread while the next pairs are made; the tracker stays here, in pair order
    with BackgroundCalls(enabled=pipeline.workers > 1) as io:
        for result in pipeline.process(source, skip_pair=writer.is_done, yield_kept=True):
            shift = (0.0 if last_left_position is None
                     else result.pair.left.position_px - last_left_position)
            last_left_position = result.pair.left.position_px
            if isinstance(result, KeptPair):  # an earlier run's: its objects carry on
                tracker.update(_kept_labels(Path(out_dir), result.index) > 0, travel_px=shift)
                continue
            labels, _ = tracker.update(result.foreground, travel_px=shift)
            io.submit(measure_and_write, result, labels)
            matched += 1
            match_time += result.timings_s["match"]
            if _log.isEnabledFor(logging.DEBUG):
                _log.debug("pair %d: frames %d-%d, baseline %.1f mm, %s, %s, %.0f %% valid, "
                           "match %.2f s", result.index, result.pair.right.index,
                           result.pair.left.index, result.baseline_mm, result.foreground_mode,
                           result.status, 100 * np.isfinite(result.disparity_px).mean(),
                           result.timings_s["match"])
    t_total = time.perf_counter() - t1
    # what the folder holds: the pairs made now and those an earlier run made and this one kept
    for record in writer.kept_records():
        modes[record["foreground"]] = modes.get(record["foreground"], 0) + 1
        statuses[record["status"]] = statuses.get(record["status"], 0) + 1
        if record.get("segmentation_disagrees"):
            disagreeing.append(int(record["pair"]))
            missed_objects += int(record.get("segmenter_missed_objects", 0))
        if record.get("low_unconfirmed"):
            low_unconfirmed.append(int(record["pair"]))
        limited = {int(o["track_id"]) for o in record.get("objects", [])
                   if o.get("at_height_limit")}
        if limited:
            at_height_limit[int(record["pair"])] = limited
    motion = pipeline.motion_summary()
    writer.write_frames(motion, pipeline.px_per_mm)
    positions = np.array([f.position_px for f in motion.frames])
    travel_total_mm = float((positions.max() - positions.min()) / pipeline.px_per_mm)
    notes = []
    if not writer.has_record(0):
        notes.append(no_pair_note(positions / pipeline.px_per_mm,
                                  config.target_baseline_mm(pipeline.px_per_mm),
                                  target_disparity_px=config.target_disparity_px))
    stopped = int(sum(1 for f in motion.frames[1:] if abs(f.travel_px) < 0.05))
    foreground = _foreground_record(config, pipeline, modes, disagreeing, missed_objects)
    if low_unconfirmed:
        motion.warnings.append(
            f"in {len(low_unconfirmed)} pair(s) a broad region shifts like a low object "
            "(residual parallax after the belt's travel) but the match reads it below the "
            f"{config.foreground_seed_mm:g} mm seed: a flat object may be missing there (see "
            "the segmentation_check column of pairs.csv)")
    if at_height_limit:
        tracks = sorted(set().union(*at_height_limit.values()))
        motion.warnings.append(
            f"{len(tracks)} object(s) (track {', '.join(map(str, tracks[:8]))}"
            f"{', ...' if len(tracks) > 8 else ''}) reach the top of the heights searched "
            f"({config.max_height_mm:g} mm) in {len(at_height_limit)} pair(s): they may be "
            "taller than measured; rerun with a larger --max-height-mm (see the "
            "at_height_limit column of objects.csv)")
    from motionstereo.belt.geometry import check_belt_camera

    other_camera = check_belt_camera(geometry, belt=(inputs or {}).get("belt"),
                                     camera=(inputs or {}).get("camera"),
                                     allow_other_camera=True)
    if other_camera:  # allowed by the caller (load_inputs refuses it otherwise)
        motion.warnings.insert(0, other_camera)
    if disagreeing:
        warning = (f"segmentation and geometry disagree in {len(disagreeing)} of "
                   f"{sum(statuses.values())} pair(s) ({missed_objects} object(s) the segmenter "
                   "called belt were kept by their height); see the segmentation_check column "
                   "of pairs.csv")
        motion.warnings.append(warning)
    summary = {
        "clip": str(clip),
        "inputs": inputs or {},
        "config": config_to_dict(config),
        "target_baseline_mm": config.target_baseline_mm(pipeline.px_per_mm),
        "segmentation": type(segmenter).__name__ if segmenter is not None else "none",
        "segmentation_margin_px": margin_px,
        "clouds": {"mode": config.clouds, "object_margin_mm": OBJECT_CLOUD_MARGIN_MM},
        "foreground": foreground,
        "workers": pipeline.workers,
        "frames": len(motion.frames),
        "lead_in_pairs": [list(pair) for pair in pipeline.lead_in_pairs],
        "pairs_matched_this_run": matched,
        "status_counts": statuses,
        "frame_interval_s": motion.frame_interval_s,
        "dropped_frames": motion.n_dropped,
        "timestamps_rewritten": motion.timestamps_rewritten,
        "motion_sources": motion.counts,
        "stopped_frames": stopped,
        "belt_travel_total_mm": travel_total_mm,
        "px_per_mm": pipeline.px_per_mm,
        "belt_distance_mm": float(geometry.belt_distance_mm),
        "aligned_roi": list(pipeline.geometry.roi),
        "belt_roi": list(geometry.roi),
        "timings_s": {
            "total": t_total,
            "matching": match_time,
            "per_frame": t_total / max(1, len(motion.frames)),
            "pairs_per_s": matched / t_total if t_total > 0 and matched else 0.0,
            "stages": pipeline.stage_seconds,
        },
        "warnings": motion.warnings,
        "notes": notes,
    }
    summary = writer.finish(summary, models_follow=models_follow)
    if summary["pairs"] and not summary["objects_found"]:
        summary["notes"].append(f"no object found in any of the {summary['pairs']} pair(s): "
                                f"{foreground['reason']}")
        writer.write_summary(summary)
    return summary


def _kept_labels(out: Path, index: int) -> np.ndarray:
    """The track ids an earlier run wrote for pair ``index`` (``foreground/<pair>.png``), so
    a resumed run's tracker goes on as the run that wrote them did."""
    import cv2

    path = out / "foreground" / f"{index:06d}.png"
    labels = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if labels is None or labels.ndim != 2:
        raise InputError("unreadable track ids of a kept pair (rerun with --no-resume)", path)
    return labels


def no_pair_note(position_mm: np.ndarray, target_mm: float, *,
                 target_disparity_px: float | None = None) -> str:
    """Why a clip gave no stereo pair, in one line.

    Args:
        position_mm: the belt position of every frame (odometry), mm.
        target_mm: the baseline a pair needs, mm.
        target_disparity_px: the baseline as asked for in px, if it was.
    """
    pos = np.asarray(position_mm, float)
    if pos.size < 2:
        return f"no pair: the clip has {pos.size} frame(s); a pair needs two"
    net = float(pos[-1] - pos[0])
    span = float(pos.max() - pos.min())
    asked = (f"--target-disparity-px {target_disparity_px:g} = {target_mm:.1f} mm"
             if target_disparity_px is not None else f"the {target_mm:.1f} mm baseline")
    if span < 1.0:
        return f"no pair: the belt did not move in the whole clip ({span:.2f} mm): stopped?"
    if net < 0 and -net >= 0.5 * span:
        return (f"no pair: the belt ran backwards ({net:+.1f} mm over the clip); pairs need the "
                "belt moving along +u of the aligned frames: is the belt file's direction "
                "reversed?")
    return (f"no pair: the belt moved {span:.1f} mm in the whole clip, less than {asked} "
            "(a clip too short for the baseline, or a baseline too long for the clip)")


def _foreground_record(config: PipelineConfig, pipeline: MotionStereoPipeline,
                       modes: dict[str, int], disagreeing: list[int], missed: int
                       ) -> dict[str, Any]:
    """How the objects were found, and why (for ``summary.json``)."""
    from motionstereo.pipeline.foreground import TEXTURED_BELT_MIN_STD_DN

    texture = np.asarray(pipeline.belt_texture_dn, float)
    median = float(np.median(texture)) if texture.size else 0.0
    if config.foreground != "auto":
        reason = f"--foreground {config.foreground} was asked for"
    elif not modes.get("colour"):
        reason = (f"the belt shows texture (median local spread {median:.1f} DN >= "
                  f"{TEXTURED_BELT_MIN_STD_DN:g}): objects are what stands above it")
        if modes.get("geometry+colour"):
            reason += ("; in the pairs where the segmenter saw every such object "
                       "(geometry+colour), its painted match was kept")
    elif not modes.get("geometry") and not modes.get("geometry+colour"):
        reason = (f"the belt is plain (median local spread {median:.1f} DN < "
                  f"{TEXTURED_BELT_MIN_STD_DN:g}): colour segmentation with belt painting, "
                  "painted only where the belt also moves like the belt")
    else:
        reason = ("the belt's texture varies along the clip: each pair uses geometry where "
                  "both its frames show texture, colour elsewhere")
    return {
        "mode": config.foreground,
        "pairs_by_mode": modes,
        "reason": reason,
        "belt_texture_dn": {"median": median,
                            "min": float(texture.min()) if texture.size else 0.0,
                            "max": float(texture.max()) if texture.size else 0.0,
                            "textured_from": TEXTURED_BELT_MIN_STD_DN},
        "seed_mm": config.foreground_seed_mm,
        "grow_mm": config.foreground_grow_mm,
        "pairs_disagreeing": disagreeing,
        "objects_missed_by_segmenter": missed,
    }


def _with_total(progress: Callable[[str, int, int | None], None], total: int
                ) -> Callable[[str, int, int | None], None]:
    """``progress`` told ``total`` where the pipeline does not know it."""

    def report(stage: str, done: int, known: int | None) -> None:
        progress(stage, done, known if known is not None else total)

    return report


_SETTINGS_FILE = "run_settings.json"


def run_settings(clip: str | Path, geometry: Any, config: PipelineConfig, segmenter: Any,
                 timing: FolderTiming | None = None) -> dict[str, Any]:
    """What ``OUT/run_settings.json`` records for a run of ``clip`` with these inputs: a folder
    whose file holds the same and whose ``summary.json`` says ``complete`` holds that run
    (``motionstereo batch`` skips it).

    Args:
        clip: video file or image folder.
        geometry: the belt geometry (with its camera).
        config: pipeline configuration.
        segmenter: foreground segmenter (None: no segmentation).
        timing: how an image folder's frames are timed (default: its ``timestamps.csv``).

    Returns:
        The record, as it reads back from JSON (lists, not tuples).
    """
    import json

    from motionstereo.video.fingerprint import clip_fingerprint

    clip_path = Path(clip)
    stat = clip_path.stat() if clip_path.is_file() else None
    settings = {
        "clip": str(clip_path.resolve()),
        "clip_bytes": stat.st_size if stat else None,
        "clip_mtime_ns": stat.st_mtime_ns if stat else None,
        "clip_fingerprint": clip_fingerprint(clip_path),
        "folder_timing": dataclasses.asdict(timing or FolderTiming()),
        "homography": np.round(np.asarray(geometry.homography, float), 9).tolist(),
        "belt_distance_mm": round(float(geometry.belt_distance_mm), 6),
        "roi": list(geometry.roi),
        "config": config_to_dict(config),
        "segmenter": type(segmenter).__name__ if segmenter is not None else None,
        "segmentation_margin_px": segmentation_margin_px(segmenter),
        "products_version": PRODUCTS_VERSION,
    }
    return json.loads(json.dumps(settings))  # tuples -> lists, as read back


def _same_settings(out: Path, clip: str | Path, geometry: Any, config: PipelineConfig,
                   segmenter: Any, timing: FolderTiming) -> bool:
    """Record this run's settings in ``OUT``; False when an earlier run there used others."""
    import json

    settings = run_settings(clip, geometry, config, segmenter, timing)
    path = out / _SETTINGS_FILE
    previous = None
    if path.is_file():
        try:
            previous = json.loads(path.read_text())
        except (OSError, ValueError):
            previous = None
    old = previous.get("config") if isinstance(previous, dict) else None
    if isinstance(old, dict) and "clouds" not in old:  # made before --clouds: all or none
        old["clouds"] = "all" if old.get("write_clouds", True) else "none"
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, settings, indent=1)  # whole or not at all
    same = previous == settings
    if previous is not None and not same and any((out / "pairs").glob("*.json")):
        changed = sorted(k for k in settings if settings.get(k) != previous.get(k))
        _log.info("note: %s holds a run with other settings (%s); redoing every pair", out,
                  ", ".join(changed))
    return same
