"""Run the motion-stereo pipeline on a clip and write its products (the ``run`` command)."""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from motionstereo.belt.align import FrameAligner
from motionstereo.belt.geometry import BeltGeometry, check_belt_camera, load_belt, save_belt
from motionstereo.belt.geometry import camera_difference as difference
from motionstereo.camera.formats import load_camera
from motionstereo.camera.model import CameraModel
from motionstereo.errors import InputError
from motionstereo.io.lock import output_lock
from motionstereo.io.product_list import (
    MODELS_NEED,
    PRODUCTS,
    require_products,
    resolve_products,
)
from motionstereo.io.products import in_raw_view
from motionstereo.log import ProgressReporter
from motionstereo.pipeline.belt_surface import (
    belt_noise_summary,
    belt_noise_warning,
    belt_surface_summary,
    belt_surface_warning,
)
from motionstereo.pipeline.edge_blur import edge_blur_summary, edge_blur_warning
from motionstereo.pipeline.feet_scale import (
    SCALE_FROM_FEET,
    SCALE_KEPT,
    SCALE_NONE,
    STATUS_UNANCHORED,
)
from motionstereo.pipeline.foreground import (
    NOISY_OUTLINE_MIN_TEXTURE_TO_NOISE,
    TEXTURED_BELT_MIN_STD_DN,
)
from motionstereo.pipeline.monocular import (
    KeptPair,
    MotionStereoPipeline,
    PipelineConfig,
    config_to_dict,
)
from motionstereo.pipeline.products import OBJECT_CLOUD_MARGIN_MM, PRODUCTS_VERSION, pair_record
from motionstereo.pipeline.writer import (
    Measuring,
    PairProducts,
    RunOutputs,
    RunWriter,
    same_settings,
)
from motionstereo.reconstruct.measure import (
    merged_objects_warning,
    never_whole_warning,
    objects_of_tracks,
    off_belt_warning,
    thin_parts_warning,
    tracks_off_belt,
)
from motionstereo.segment.base import make_segmenter, segmentation_margin_px
from motionstereo.segment.tracking import InstanceTracker
from motionstereo.video.fingerprint import clip_fingerprint
from motionstereo.video.interlace import InterlaceDecision, decide_interlace, raw_region
from motionstereo.video.source import FolderTiming, open_source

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
    return difference(a, b)


def make_segmenter_for(
    name: str, geometry: Any, *, masks_dir: str | Path | None = None,
    onnx_model: str | Path | None = None,
) -> Any:
    """A segmenter by name, wired to the aligned frames of ``geometry`` (it segments the
    belt ROI)."""
    if name == "none":
        return None

    if name == "masks":
        if masks_dir is None:
            raise InputError("segmentation 'masks' needs --masks DIR")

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
    outputs: RunOutputs | None = None,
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
        outputs: how the products are written (:class:`~motionstereo.pipeline.writer.
            RunOutputs`; None: the defaults): which per-pair products (``--products``, see
            :func:`~motionstereo.io.product_list.resolve_products`; ``summary.json`` lists
            them; a folder made with other products is redone) and the PNGs' compression
            (``--png-compression``: no result depends on it, so a folder made at another
            level resumes; ``summary.json`` records it under ``outputs``).

    Returns:
        The summary written to ``summary.json``.

    Raises:
        InputError: bad inputs, or another run is writing into ``out_dir`` (its lock,
            :func:`~motionstereo.io.lock.output_lock`, names the holder).
    """
    outputs = outputs or RunOutputs()
    written = resolve_products(outputs.products, (config or PipelineConfig()).clouds)
    if models_follow:  # refused before the folder is touched
        require_products(out_dir, MODELS_NEED, stage="the models stage", written=written,
                         hint=" or run without the models (--no-models, models=False)")
    with output_lock(out_dir, command="run"), ProgressReporter("run") as own:
        return _run_clip(clip, geometry, out_dir, config, segmenter, resume, progress or own,
                         inputs, workers, timing or FolderTiming(), models_follow,
                         replace(outputs, products=written))


def _run_clip(clip: str | Path, geometry: Any, out_dir: str | Path,
              config: PipelineConfig | None, segmenter: Any, resume: bool,
              progress: Callable[[str, int, int | None], None] | None,
              inputs: dict[str, str] | None, workers: int | None,
              timing: FolderTiming, models_follow: bool, outputs: RunOutputs
              ) -> dict[str, Any]:
    """:func:`run_clip` with the output folder locked (``outputs.products``: the products
    written, resolved)."""
    config = config or PipelineConfig()
    written = PRODUCTS if outputs.products is None else tuple(outputs.products)
    if "clouds" not in written and config.clouds != "none":
        config = replace(config, clouds="none", write_clouds=False)
    source = open_source(clip, **timing.as_kwargs())
    _check_source(source, geometry.camera, config, clip)
    resume = resume and _same_settings(Path(out_dir), clip, geometry, config, segmenter,
                                       timing, written)
    if resume and "foreground" not in written:  # a kept pair's track ids would be unknown
        resume = False
        _log.info("note: --products without foreground: every pair is redone")
    declared = getattr(source, "frame_count", None) or len(getattr(source, "files", ())) or None
    if progress is not None and declared:
        progress = _with_total(progress, declared)
    writer = RunWriter(out_dir, resume=resume, products=written, clouds=config.clouds,
                       png_compression=outputs.png_compression)
    save_belt(geometry, Path(out_dir) / "belt.yaml", embed_camera=True)
    pipeline = MotionStereoPipeline(geometry, config, segmenter=segmenter, progress=progress,
                                    workers=workers)
    x, y, w, h = pipeline.geometry.roi  # the belt and the room its tall objects need
    map_x = pipeline.aligner.map_x[y : y + h, x : x + w]
    map_y = pipeline.aligner.map_y[y : y + h, x : x + w]
    interlace = decide_interlace(source, config.interlace,
                                 region=raw_region(map_x, map_y, geometry.camera.image_size))
    if interlace.field_offset_s is not None:
        pipeline.read_fields(interlace.used, interlace.field_offset_s)
    K = pipeline.camera
    Kv = np.array([[K.focal_px, 0, K.principal_point_px[0]], [0, K.focal_px,
                   K.principal_point_px[1]], [0, 0, 1.0]])
    writer.files.write_grid(map_x, map_y, np.linalg.inv(Kv), geometry.belt_distance_mm,
                            raw_size_px=tuple(geometry.camera.image_size))
    # the aligned grid is top-down: its nadir is the aligned camera's principal point
    measuring = Measuring(pipeline.px_per_mm, float(geometry.belt_distance_mm),
                          config.max_height_mm,
                          in_raw_view(map_x, map_y, geometry.camera.image_size),
                          nadir_px=tuple(map(float, K.principal_point_px)))
    t1 = time.perf_counter()
    matched, match_time = _make_pairs(pipeline, source, writer.writing(
        measuring, background=pipeline.workers > 1), Path(out_dir))
    t_total = time.perf_counter() - t1
    return _finish_run(writer, RunTally(clip, inputs, config, segmenter, pipeline, geometry,
                                        matched, match_time, t_total,
                                        source.stats.bits_per_pixel(source.size), interlace),
                       models_follow)


def _check_source(source: Any, camera: Any, config: PipelineConfig, clip: str | Path) -> None:
    """Refuse frames of another size than the camera's, or a line time longer than a frame."""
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


def _make_pairs(pipeline: MotionStereoPipeline, source: Any, writer: RunWriter, out: Path
                ) -> tuple[int, float]:
    """Make every pair the run does not keep and hand it to ``writer``; the pairs matched
    and their matching time (s).

    The tracker stays here, in pair order; the products of a pair (PNG compression, PLY,
    NPY: they release the GIL) are written in the writer's thread while the next pairs are
    made.
    """
    tracker = InstanceTracker()
    matched, match_time = 0, 0.0
    last_left_position: float | None = None
    with writer:
        for result in pipeline.process(source, skip_pair=writer.is_done, yield_kept=True):
            shift = (0.0 if last_left_position is None
                     else result.pair.left.position_px - last_left_position)
            last_left_position = result.pair.left.position_px
            if isinstance(result, KeptPair):  # an earlier run's: its objects carry on
                tracker.update(_kept_labels(out, result.index) > 0, travel_px=shift)
                continue
            labels, _ = tracker.update(result.foreground, travel_px=shift)
            writer.submit(partial(_pair_products, result, labels))
            matched += 1
            match_time += result.timings_s["match"]
            if _log.isEnabledFor(logging.DEBUG):
                _log.debug("pair %d: frames %d-%d, baseline %.1f mm, %s, %s, %.0f %% valid, "
                           "match %.2f s", result.index, result.pair.right.index,
                           result.pair.left.index, result.baseline_mm, result.foreground_mode,
                           result.status, 100 * np.isfinite(result.disparity_px).mean(),
                           result.timings_s["match"])
    return matched, match_time


def _pair_products(result: Any, labels: np.ndarray) -> PairProducts:
    """What the writer measures and writes of a motion-stereo pair."""
    return PairProducts(result.index, result.reconstruction, result.confidence,
                        result.colour_bgr, result.validity, labels, result.margin_px,
                        pair_record(result))


@dataclass
class RunTally:
    """What a monocular run made, for its summary (:func:`run_summary`)."""

    clip: str | Path
    inputs: dict[str, str] | None
    config: PipelineConfig
    segmenter: Any
    pipeline: MotionStereoPipeline
    geometry: Any
    matched: int
    match_time_s: float
    total_s: float
    bits_per_pixel: float | None = None
    interlace: InterlaceDecision | None = None


def _finish_run(writer: RunWriter, tally: RunTally, models_follow: bool) -> dict[str, Any]:
    """``frames.csv``, the tables and ``summary.json`` of a finished monocular run."""
    motion = tally.pipeline.motion_summary()
    writer.files.write_frames(motion, tally.pipeline.px_per_mm)
    summary, foreground = run_summary(tally, motion, writer.files.kept_records(),
                                      has_first_pair=writer.files.has_record(0))
    summary = writer.finish(summary, models_follow=models_follow)
    if summary["pairs"] and not summary["objects_found"]:
        summary["notes"].append(f"no object found in any of the {summary['pairs']} pair(s): "
                                f"{foreground['reason']}")
        writer.files.write_summary(summary)
    return summary


def _record_tallies(records: list[dict[str, Any]]) -> dict[str, Any]:
    """What the folder's pair records say (the pairs made now and those kept)."""
    modes: dict[str, int] = {}
    statuses: dict[str, int] = {}
    disagreeing: list[int] = []
    low_unconfirmed: list[int] = []
    at_height_limit: dict[int, set[int]] = {}  # pair -> its objects whose top reads the limit
    missed_objects = 0
    # pairs whose travel came from keypoints off a plain belt's texture, by what scaled them
    scale: dict[str, list[int]] = {"from_objects_feet": [], "kept": [], "unanchored": []}
    for record in records:
        key = {SCALE_FROM_FEET: "from_objects_feet", SCALE_KEPT: "kept",
               SCALE_NONE: "unanchored"}.get(record.get("scale_from", ""))
        if key:
            scale[key].append(int(record["pair"]))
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
    return {"modes": modes, "statuses": statuses, "disagreeing": disagreeing,
            "low_unconfirmed": low_unconfirmed, "at_height_limit": at_height_limit,
            "missed_objects": missed_objects, "records": records,
            "scale": scale, "belt_surface": belt_surface_summary(records)}


def scale_warnings(scale: dict[str, list[int]]) -> list[str]:
    """The run's warnings about pairs whose travel came from keypoints off a plain belt's
    texture (``scale_check`` of ``pairs.csv``): scaled by the objects' feet, kept, or not
    anchored at all."""
    out = []
    for key, what in (("unanchored", "nothing anchors their scale (status "
                       f"'{STATUS_UNANCHORED}'): their heights and sizes are not to be "
                       "trusted"),
                      ("from_objects_feet", "their scale comes from where those objects meet "
                       "the belt (belt_contact_mm), less certain than a belt's travel"),
                      ("kept", "they lie lowest, under objects standing above them (marks on "
                       "the belt, or objects too low to tell from it), so their travel is "
                       "kept")):
        pairs = scale[key]
        if pairs:
            listed = ", ".join(map(str, pairs[:8])) + (", ..." if len(pairs) > 8 else "")
            out.append(f"the belt travel of {len(pairs)} pair(s) (pair {listed}) was measured "
                       "on keypoints off the plain belt's texture (objects the segmenter "
                       f"missed, or marks on the belt); {what} (see the scale_check column "
                       "of pairs.csv)")
    return out


#: a pair whose baseline's uncertainty exceeds this share of it has no usable belt travel
#: (e.g. predicted by the tracker across frames where nothing could be measured)
UNRELIABLE_BASELINE_SHARE = 0.1


def _baseline_shares(records: list[dict[str, Any]], px_per_mm: float,
                     where: Callable[[float], bool]) -> tuple[list[int], float] | None:
    """The ``ok`` pairs whose ``baseline_sigma_px / baseline`` (NaN and inf included)
    passes ``where``, and the largest such share; None when there is none."""
    shares: dict[int, float] = {}
    for record in records:
        sigma_px, baseline_mm = record.get("baseline_sigma_px"), record.get("baseline_mm")
        if not isinstance(sigma_px, int | float) or not isinstance(baseline_mm, int | float) \
                or not baseline_mm > 0 or record.get("status", "ok") != "ok":
            continue
        share = float(sigma_px) / (float(baseline_mm) * px_per_mm)
        if where(share):
            shares[int(record["pair"])] = share
    return (sorted(shares), max(shares.values())) if shares else None


def _listed(pairs: list[int]) -> str:
    """The first 8 pair numbers, then "..."."""
    return ", ".join(map(str, pairs[:8])) + (", ..." if len(pairs) > 8 else "")


def unreliable_travel_warning(records: list[dict[str, Any]], px_per_mm: float) -> str | None:
    """The run's warning about pairs whose baseline is uncertain by more than
    :data:`UNRELIABLE_BASELINE_SHARE` of itself (``baseline_sigma_px`` of ``pairs.csv``):
    their heights and sizes rest on no measured belt travel. None when there is none."""
    found = _baseline_shares(records, px_per_mm,
                             lambda share: not share <= UNRELIABLE_BASELINE_SHARE)  # NaN, inf
    if found is None:
        return None
    pairs, worst = found
    return (f"the belt travel of {len(pairs)} pair(s) (pair {_listed(pairs)}) is unreliable: "
            f"its uncertainty is up to {100 * worst:.3g} % of the travel (baseline_sigma_px "
            "of pairs.csv; no belt travel was measured between their frames, or only a poor "
            "one); their heights and sizes are not to be trusted")


#: a pair's heights are uncertain when its baseline's uncertainty, times the belt's
#: distance, exceeds this (mm): a travel error of a share ``e`` of the travel moves every
#: height by about ``e`` times the point's distance from the camera (0.2 % of the travel
#: is 1.5 mm at 750 mm; `sea` 2.2-2.6 mm, the `markers` preset's pyramid without its
#: markers 2.7-3.7; two boxes on that plain belt, their feet hidden from straight above,
#: 6.2-11.2 mm, for heights 22 % low)
UNCERTAIN_HEIGHT_MM = 5.0


def uncertain_heights_warning(records: list[dict[str, Any]], px_per_mm: float,
                              belt_distance_mm: float) -> str | None:
    """The run's warning about pairs whose heights the baseline's uncertainty
    (``baseline_sigma_px`` of ``pairs.csv``) leaves uncertain by more than
    :data:`UNCERTAIN_HEIGHT_MM`; pairs beyond :data:`UNRELIABLE_BASELINE_SHARE` are
    :func:`unreliable_travel_warning`'s. None when there is none."""
    found = _baseline_shares(
        records, px_per_mm, lambda share: share <= UNRELIABLE_BASELINE_SHARE
        and share * belt_distance_mm > UNCERTAIN_HEIGHT_MM)
    if found is None:
        return None
    pairs, share = found
    return (f"the heights of {len(pairs)} pair(s) (pair {_listed(pairs)}) are uncertain by "
            f"up to {share * belt_distance_mm:.2g} mm: their belt travel is uncertain by up "
            f"to {100 * share:.2g} % (baseline_sigma_px of pairs.csv): on a plain belt it is "
            "measured on the objects, and where their contact with the belt is hidden (a box "
            "seen from straight above) it cannot be corrected well; markers fixed to the "
            "belt give its travel")


def static_content_warning(records: list[dict[str, Any]], belt_area_px: int) -> str | None:
    """The run's warning about static content over the belt (``static_px`` of
    ``pairs.csv``: pixels whose view of the belt a burnt-in overlay, a fixed structure or
    dirt on the lens hid), with the largest share of the belt it hid in a pair. None when
    no pair had any."""
    counts = [int(r["static_px"]) for r in records
              if isinstance(r.get("static_px"), int) and r["static_px"] > 0]
    if not counts:
        return None
    share = 100.0 * max(counts) / max(belt_area_px, 1)
    dropped = sum(int(r.get("static_objects_dropped") or 0) for r in records)
    return (f"static content over the belt in {len(counts)} of {len(records)} pair(s), up "
            f"to {share:.2g} % of the belt (a burnt-in overlay, a fixed structure over the "
            "belt or dirt on the lens: textured, and still while the belt moved): nothing "
            "under it is measured (validity bit STATIC, static_px in pairs.csv); objects it "
            "hides in part are not whole, and thin bands of it across an object are "
            "interpolated" + (
                f"; {dropped} object(s) lying wholly beside it within a travel were dropped "
                "as its noise (a real object there is hidden in that pair: "
                "static_objects_dropped in pairs/<pair>.json)" if dropped else ""))


def below_belt_warning(records: list[dict[str, Any]]) -> str | None:
    """The run's warning about regions that read below the belt (``below_belt_mm2`` of
    ``pairs.csv``, validity bit ``BELOW_BELT``); None when no pair had one."""
    areas = [float(r["below_belt_mm2"]) for r in records
             if isinstance(r.get("below_belt_mm2"), int | float) and r["below_belt_mm2"] > 0]
    if not areas:
        return None
    return (f"in {len(areas)} of {len(records)} pair(s) a region of up to {max(areas):.0f} mm² "
            "reads more than 8 mm below the belt, which nothing resting on it can: an object "
            "that slid back over the belt between the frames (a vessel's roll; one sliding "
            "forward reads too high instead), a belt that sags, or a wrong belt plane; it is "
            "not measured (validity bit BELOW_BELT, below_belt_mm2 in pairs.csv) and an "
            "object there is not whole")


#: below this many compressed bits per pixel a textured belt's video is heavily compressed
#: (H.264 at 640x360 on lab-sd's belt: 0.73 as rendered, 0.19 at CRF 24, 0.11 at CRF 28,
#: 0.056 at CRF 32; docs/results.md, 2026-12-21, compressed archives)
LOW_BITS_PER_PIXEL = 0.08


def compression_warning(bits_per_pixel: float | None, belt_texture_dn: list[float],
                        textured_by_repetition: int = 0) -> str:
    """The warning for a video compressed so hard that its belt's texture cannot be trusted
    to the sub-pixel ('' when it is not, when the belt is plain, which compresses well
    losslessly, or when the input is an image folder). The belt counts as textured by its
    local spread, or where pairs were found textured because their fine detail repeats at
    the travel (``textured_by_repetition`` of them: a dim belt under sensor noise)."""
    if bits_per_pixel is None or not belt_texture_dn:
        return ""
    if bits_per_pixel >= LOW_BITS_PER_PIXEL:
        return ""
    if float(np.median(belt_texture_dn)) < TEXTURED_BELT_MIN_STD_DN \
            and not textured_by_repetition:
        return ""
    return (f"the video is compressed to {bits_per_pixel:.3f} bits per pixel over a textured "
            "belt (a low-bitrate recording): the encoder moves blocks of texture by its own "
            "quantised motion and drops fine texture, so heights are noisier and the belt "
            "travel reads short (rendered at 0.056: height p95 12 mm against 5, travel "
            "0.4 % short, phantom objects up to 40 mm in 2 pairs of 9); small or low "
            "objects need care, and a higher-bitrate export helps (video_bits_per_pixel "
            "in summary.json)")


def phantom_tally(records: list[dict[str, Any]]) -> dict[str, Any]:
    """The phantoms the pairs dropped (``phantoms_dropped`` of their records): ``objects``,
    ``px`` and the ``pairs`` that had any."""
    pairs = [int(r["pair"]) for r in records if r.get("phantoms_dropped")]
    return {"objects": sum(int(r.get("phantoms_dropped") or 0) for r in records),
            "px": sum(int(r.get("phantom_px") or 0) for r in records), "pairs": pairs}


def compression_artefact_warnings(records: list[dict[str, Any]],
                                  scatter_ratio: float) -> list[str]:
    """The run's warnings about what a compressed video's encoder did, as the pairs found
    it: phantom objects dropped (:mod:`motionstereo.pipeline.phantoms`), and belt travels
    scattering from frame to frame ``scatter_ratio`` times beyond their sigmas, which
    widened the pairs' travel sigmas (:mod:`motionstereo.motion.scatter`)."""
    out = []
    phantoms = phantom_tally(records)
    if phantoms["objects"]:
        pairs = phantoms["pairs"]
        listed = ", ".join(map(str, pairs[:8])) + (", ..." if len(pairs) > 8 else "")
        out.append(
            f"{phantoms['objects']} object candidate(s) ({phantoms['px']} px) in "
            f"{len(pairs)} pair(s) (pair {listed}) were dropped as phantoms: the segmenter "
            "did not see them, and matched again with a frame between the pair's their "
            "heights changed with the baseline (a real object's height stays the same; a "
            "block of belt texture an encoder displaced does not); see the "
            "segmentation_check column of pairs.csv and phantoms_dropped in summary.json")
    widened = [float(r["travel_scatter_px"]) for r in records
               if isinstance(r.get("travel_scatter_px"), int | float)]
    if widened:
        out.append(
            f"the measured belt travels scatter from frame to frame up to "
            f"{scatter_ratio:.0f} times more than their own uncertainties say (a compressed "
            "video's encoder moving the belt's texture by its own motion, or a belt that "
            f"shakes): the travel sigma of {len(widened)} pair(s) was widened by up to "
            f"{max(widened):.3g} px per frame of the pair (travel_sigma_px of pairs.csv, "
            "travel_scatter_px in pairs/<pair>.json); their heights may be biased by as "
            "much")
    return out


def noisy_belt_warning(texture_noise_dn: list[tuple[float, float]]) -> str:
    """The warning for a clip matched by geometry on a dim, noisy belt whose repeating texture
    stands less than :data:`~motionstereo.pipeline.foreground.NOISY_OUTLINE_MIN_TEXTURE_TO_NOISE`
    times above the sensor noise (the median over those pairs; '' when not, or none): the
    objects' outlines may take in noisy belt."""
    if not texture_noise_dn:
        return ""
    texture, noise = (np.asarray(v, float) for v in zip(*texture_noise_dn, strict=True))
    ratio = float(np.median(texture / np.maximum(noise, 1e-6)))
    if ratio >= NOISY_OUTLINE_MIN_TEXTURE_TO_NOISE:
        return ""
    return (f"the belt's texture repeats at only {ratio:.2f} times the frames' sensor noise "
            f"({float(np.median(texture)):.1f} against {float(np.median(noise)):.1f} DN, "
            f"median of {texture.size} pair(s); under {NOISY_OUTLINE_MIN_TEXTURE_TO_NOISE:g}: "
            "dark, noisy frames): the belt beside the objects cannot all be told from them, "
            "so their outlines may take in noisy belt and read long or wide (rendered at "
            "1.4-1.7 times: a 220 mm box 250-273 mm long in 1-3 of 26 views, a 190 mm "
            "pyramid 208 mm in 1 of 3); more light or less gain helps (foreground.noisy_belt "
            "in summary.json)")


def _run_warnings(tally: RunTally, motion: Any, t: dict[str, Any]) -> list[str]:
    """The run's warnings: the motion's, then what the pair records and inputs say."""
    config, warnings = tally.config, motion.warnings
    if motion.repeated_frames:
        listed = ", ".join(map(str, motion.repeated_frames[:8]))
        warnings.append(
            f"{len(motion.repeated_frames)} frame(s) repeat the previous capture (frame "
            f"{listed}{', ...' if len(motion.repeated_frames) > 8 else ''}; a recorder "
            "filling its constant frame rate): each is given its predecessor's time, and "
            "the capture it stands in for counts as dropped (see the note column of "
            "frames.csv)")
    warnings.extend(w for w in (
        unreliable_travel_warning(t["records"], tally.pipeline.px_per_mm),
        uncertain_heights_warning(t["records"], tally.pipeline.px_per_mm,
                                  float(tally.geometry.belt_distance_mm))) if w)
    warnings.extend(scale_warnings(t["scale"]))
    if t["low_unconfirmed"]:
        warnings.append(
            f"in {len(t['low_unconfirmed'])} pair(s) a broad region shifts like a low object "
            "(residual parallax after the belt's travel) but the match reads it below the "
            f"{config.foreground_seed_mm:g} mm seed: a flat object may be missing there (see "
            "the segmentation_check column of pairs.csv)")
    shifted = [abs(float(r["cross_shift_px"])) for r in t["records"]
               if isinstance(r.get("cross_shift_px"), int | float) and r["cross_shift_px"]]
    if shifted:
        warnings.append(
            f"the earlier frame of {len(shifted)} pair(s) was moved back onto the later "
            f"one's rows by up to {max(shifted):.2g} px (the belt moved across its direction "
            "between them: a camera shaken on its mount, or a belt direction off in belt.yaml;"
            " cross_shift_px in pairs/<pair>.json)")
    compressed = compression_warning(tally.bits_per_pixel, tally.pipeline.belt_texture_dn,
                                     tally.pipeline.noisy_textured_pairs)
    if compressed:
        warnings.append(compressed)
    warnings.extend(compression_artefact_warnings(t["records"],
                                                  tally.pipeline.travel_scatter.max_ratio))
    warnings.extend(w for w in (
        below_belt_warning(t["records"]), off_belt_warning(tracks_off_belt(t["records"])),
        noisy_belt_warning(tally.pipeline.noisy_texture_and_noise_dn),
        belt_noise_warning(t["belt_noise"]), edge_blur_warning(t["edge_blur"]),
        belt_surface_warning(t["belt_surface"], noise=t["belt_noise"]),
        static_content_warning(t["records"], tally.pipeline.belt_area_px)) if w)
    warnings.extend(w for w in (merged_objects_warning(t["records"]),
                                thin_parts_warning(t["records"]),
                                never_whole_warning(t["records"])) if w)
    if t["at_height_limit"]:
        tracks = list(set().union(*t["at_height_limit"].values()))
        warnings.append(
            f"{objects_of_tracks(tracks)} reach the top of the heights searched "
            f"({config.max_height_mm:g} mm) in {len(t['at_height_limit'])} pair(s): they may "
            "be taller than measured; rerun with a larger --max-height-mm (see the "
            "at_height_limit column of objects.csv)")
    other_camera = check_belt_camera(tally.geometry, belt=(tally.inputs or {}).get("belt"),
                                     camera=(tally.inputs or {}).get("camera"),
                                     allow_other_camera=True)
    if other_camera:  # allowed by the caller (load_inputs refuses it otherwise)
        warnings.insert(0, other_camera)
    if t["disagreeing"]:
        warnings.append(
            f"segmentation and geometry disagree in {len(t['disagreeing'])} of "
            f"{sum(t['statuses'].values())} pair(s) ({t['missed_objects']} object(s) the "
            "segmenter called belt were kept by their height); see the segmentation_check "
            "column of pairs.csv")
    return warnings


def run_summary(tally: RunTally, motion: Any, records: list[dict[str, Any]], *,
                has_first_pair: bool) -> tuple[dict[str, Any], dict[str, Any]]:
    """The summary of a monocular run (before :meth:`RunWriter.finish` adds the counts and
    products) and its ``foreground`` record.

    Args:
        tally: what the run made.
        motion: the pipeline's :class:`~motionstereo.pipeline.monocular.MotionSummary`.
        records: the records of the pairs the folder holds for this run.
        has_first_pair: whether pair 0 exists (else a note says why there is no pair).
    """
    config, pipeline = tally.config, tally.pipeline
    t = _record_tallies(records)
    t["belt_noise"] = belt_noise_summary(records,
                                         belt_distance_mm=float(tally.geometry.belt_distance_mm))
    t["edge_blur"] = edge_blur_summary(records)
    positions = np.array([f.position_px for f in motion.frames])
    notes = []
    if not has_first_pair:
        notes.append(no_pair_note(positions / pipeline.px_per_mm,
                                  config.target_baseline_mm(pipeline.px_per_mm),
                                  target_disparity_px=config.target_disparity_px))
    reversals = belt_reversals(positions / pipeline.px_per_mm)
    if reversals and has_first_pair:
        notes.append(reversal_note(reversals, [f.index for f in motion.frames]))
    longer = long_baseline_note([float(r["baseline_mm"]) for r in records],
                                config.target_baseline_mm(pipeline.px_per_mm),
                                config.baseline_tolerance)
    if longer:
        notes.append(longer)
    foreground = _foreground_record(config, pipeline, t["modes"], t["disagreeing"],
                                    t["missed_objects"])
    phantoms = phantom_tally(records)
    if phantoms["objects"]:  # (absent when none: the clean runs' summaries stay as they were)
        foreground["phantoms_dropped"] = phantoms
    warnings = _run_warnings(tally, motion, t)
    markers = pipeline.belt_markers
    if markers.get("found_at_frame") is not None:
        notes.append(f"belt markers found ({markers['dictionary']}, from frame "
                     f"{markers['found_at_frame']}): the belt's travel is measured on them, "
                     "and they are belt, not objects")
    if tally.interlace is not None:
        notes.extend(n for n in [tally.interlace.note] if n)
        warnings.extend(w for w in [tally.interlace.warning] if w)
        if tally.interlace.undetermined and records:  # the belt moved after all
            warnings.append(tally.interlace.undetermined)
    n_frames = len(motion.frames)
    summary = {
        "clip": str(tally.clip),
        "inputs": tally.inputs or {},
        "config": config_to_dict(config),
        "target_baseline_mm": config.target_baseline_mm(pipeline.px_per_mm),
        "segmentation": (type(tally.segmenter).__name__ if tally.segmenter is not None
                         else "none"),
        "segmentation_margin_px": segmentation_margin_px(tally.segmenter),
        "clouds": {"mode": config.clouds, "object_margin_mm": OBJECT_CLOUD_MARGIN_MM},
        "foreground": foreground,
        "workers": pipeline.workers,
        "frames": n_frames,
        "lead_in_pairs": [list(pair) for pair in pipeline.lead_in_pairs],
        "pairs_matched_this_run": tally.matched,
        "status_counts": t["statuses"],
        "frame_interval_s": motion.frame_interval_s,
        "dropped_frames": motion.n_dropped,
        "repeated_frames": len(motion.repeated_frames),
        "video_bits_per_pixel": (None if tally.bits_per_pixel is None
                                 else round(tally.bits_per_pixel, 4)),
        "video_interlace": None if tally.interlace is None else tally.interlace.to_dict(),
        "unmoved_frames_not_paired": len(pipeline.unmoved_frames),
        "pairs_with_regions_below_belt": sum(
            1 for r in t["records"] if float(r.get("below_belt_mm2") or 0.0) > 0),
        "objects_not_resting_on_belt": len(tracks_off_belt(t["records"])),
        "belt_surface": t["belt_surface"],
        "belt_noise": t["belt_noise"],
        "edge_blur": t["edge_blur"],
        "timestamps_rewritten": motion.timestamps_rewritten,
        "motion_sources": motion.counts,
        "belt_markers": markers,
        "scale_from_objects": t["scale"],
        "stopped_frames": int(sum(1 for f in motion.frames[1:] if abs(f.travel_px) < 0.05)),
        "reversed_frames": int(sum(stop - start for start, stop, _ in reversals)),
        "belt_travel_total_mm": float((positions.max() - positions.min()) / pipeline.px_per_mm),
        "px_per_mm": pipeline.px_per_mm,
        "belt_distance_mm": float(tally.geometry.belt_distance_mm),
        "aligned_roi": list(pipeline.geometry.roi),
        "belt_roi": list(tally.geometry.roi),
        "timings_s": {
            "total": tally.total_s,
            "matching": tally.match_time_s,
            "per_frame": tally.total_s / max(1, n_frames),
            "pairs_per_s": (tally.matched / tally.total_s if tally.total_s > 0 and tally.matched
                            else 0.0),
            "stages": pipeline.stage_seconds,
        },
        "warnings": warnings,
        "notes": notes,
    }
    return summary, foreground


def _kept_labels(out: Path, index: int) -> np.ndarray:
    """The track ids an earlier run wrote for pair ``index`` (``foreground/<pair>.png``), so
    a resumed run's tracker goes on as the run that wrote them did."""
    path = out / "foreground" / f"{index:06d}.png"
    labels = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if labels is None or labels.ndim != 2:
        raise InputError("unreadable track ids of a kept pair (rerun with --no-resume)", path)
    return labels


#: a frame whose belt moved backwards by more than this (mm) ran in reverse: the measured
#: travel's noise is 0.001-0.01 px, a recorder's jitter well under this
REVERSE_MIN_MM = 0.5


def belt_reversals(position_mm: np.ndarray) -> list[tuple[int, int, float]]:
    """The stretches where the belt ran backwards.

    Args:
        position_mm: the belt position of every frame (odometry), shape ``(N,)``, mm.

    Returns:
        ``(first, stop, travel_mm)`` per stretch: the frames ``first .. stop - 1`` (indices
        into ``position_mm``) each moved back more than :data:`REVERSE_MIN_MM` from the frame
        before, ``travel_mm`` (< 0) the belt's travel over the stretch.
    """
    position_mm = np.asarray(position_mm, float)
    step = np.diff(position_mm)
    back = np.concatenate([[False], step < -REVERSE_MIN_MM, [False]])
    edges = np.flatnonzero(np.diff(back.astype(np.int8))) + 1  # first reversed, first not
    return [(int(a), int(b), float(position_mm[b - 1] - position_mm[a - 1]))
            for a, b in zip(edges[::2], edges[1::2], strict=True)]


def reversal_note(reversals: list[tuple[int, int, float]], frame_indices: list[int]) -> str:
    """One line saying where the belt ran backwards (:func:`belt_reversals`) and what the
    run did about it; ``frame_indices`` are the clip's frame numbers of the positions."""
    spans = ", ".join(
        (f"frame {frame_indices[a]}" if b == a + 1
         else f"frames {frame_indices[a]}-{frame_indices[b - 1]}") + f" ({travel:+.1f} mm)"
        for a, b, travel in reversals)
    return (f"the belt ran backwards {len(reversals)} time(s): {spans}; no pair is made "
            "while it runs backwards, nor until it is past the last pair's later frame again "
            "(that belt was measured then)")


def long_baseline_note(baselines_mm: list[float], target_mm: float, tolerance: float
                       ) -> str | None:
    """A note when most pairs' baselines exceed the one asked for beyond its tolerance: the
    belt moved farther than that between consecutive frames (a low frame rate, a fast belt),
    so each pair is two consecutive frames; None otherwise (or without pairs)."""
    if not baselines_mm or np.median(baselines_mm) <= target_mm * (1.0 + tolerance):
        return None
    low, high = f"{min(baselines_mm):.1f}", f"{max(baselines_mm):.1f}"
    return (f"the belt moved farther between frames than the {target_mm:.1f} mm baseline "
            f"asked for (+{tolerance:.0%}): pairs are consecutive frames, their baselines "
            f"{low if low == high else low + '-' + high} mm (pairs.csv); a low frame rate "
            "or a fast belt (heights stay right; more of the belt beside tall objects is hidden "
            "in one frame)")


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
    texture = np.asarray(pipeline.belt_texture_dn, float)
    median = float(np.median(texture)) if texture.size else 0.0
    if config.foreground != "auto":
        reason = f"--foreground {config.foreground} was asked for"
    elif not modes.get("colour") and pipeline.noisy_textured_pairs and \
            median < TEXTURED_BELT_MIN_STD_DN:
        reason = (f"the belt's local spread reads plain ({median:.1f} DN < "
                  f"{TEXTURED_BELT_MIN_STD_DN:g}: dark or noisy frames), but its texture "
                  f"repeats from frame to frame at the travel in "
                  f"{pipeline.noisy_textured_pairs} pair(s): objects are what stands above it")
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
    record = {
        "mode": config.foreground,
        "pairs_by_mode": modes,
        "reason": reason,
        "belt_texture_dn": {"median": median,
                            "min": float(texture.min()) if texture.size else 0.0,
                            "max": float(texture.max()) if texture.size else 0.0,
                            "textured_from": TEXTURED_BELT_MIN_STD_DN},
        "pairs_textured_by_repeating_texture": pipeline.noisy_textured_pairs,
        "seed_mm": config.foreground_seed_mm,
        "grow_mm": config.foreground_grow_mm,
        "pairs_disagreeing": disagreeing,
        "objects_missed_by_segmenter": missed,
    }
    if pipeline.noisy_textured_pairs:
        record["noisy_belt"] = _noisy_belt_record(pipeline.noisy_texture_and_noise_dn)
    return record


def _noisy_belt_record(texture_noise_dn: list[tuple[float, float]]) -> dict[str, Any]:
    """The repeating texture and the sensor noise of the pairs matched by geometry on a belt
    whose local spread reads plain (``summary.json``'s ``foreground.noisy_belt``)."""
    texture, noise = (np.asarray(v, float) for v in zip(*texture_noise_dn, strict=True))
    ratio = texture / np.maximum(noise, 1e-6)
    return {"repeating_texture_dn": {"median": float(np.median(texture)),
                                     "min": float(texture.min())},
            "sensor_noise_dn": {"median": float(np.median(noise)), "max": float(noise.max())},
            "texture_to_noise": {"median": float(np.median(ratio)),
                                 "min": float(ratio.min()),
                                 "warned_below": NOISY_OUTLINE_MIN_TEXTURE_TO_NOISE},
            "outlines_may_be_inflated": bool(noisy_belt_warning(texture_noise_dn))}


def _with_total(progress: Callable[[str, int, int | None], None], total: int
                ) -> Callable[[str, int, int | None], None]:
    """``progress`` told ``total`` where the pipeline does not know it."""

    def report(stage: str, done: int, known: int | None) -> None:
        progress(stage, done, known if known is not None else total)

    return report


def run_settings(clip: str | Path, geometry: Any, config: PipelineConfig, segmenter: Any,
                 timing: FolderTiming | None = None,
                 products: Iterable[str] | None = None) -> dict[str, Any]:
    """What ``OUT/run_settings.json`` records for a run of ``clip`` with these inputs: a folder
    whose file holds the same and whose ``summary.json`` says ``complete`` holds that run
    (``motionstereo batch`` skips it).

    Args:
        clip: video file or image folder.
        geometry: the belt geometry (with its camera).
        config: pipeline configuration.
        segmenter: foreground segmenter (None: no segmentation).
        timing: how an image folder's frames are timed (default: its ``timestamps.csv``).
        products: the per-pair products written (None: all); recorded only when not all
            (what every run wrote before ``--products``), so a run with others is redone.

    Returns:
        The record, as it reads back from JSON (lists, not tuples).
    """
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
    written = resolve_products(products, config.clouds)
    if written != resolve_products(None, config.clouds):
        settings["products"] = list(written)
    return json.loads(json.dumps(settings))  # tuples -> lists, as read back


def _same_settings(out: Path, clip: str | Path, geometry: Any, config: PipelineConfig,
                   segmenter: Any, timing: FolderTiming, products: Iterable[str]) -> bool:
    """Record this run's settings in ``OUT``; False when an earlier run there used others."""
    settings = run_settings(clip, geometry, config, segmenter, timing, products)
    return same_settings(out, settings, upgrade=_upgrade_settings)


def _upgrade_settings(previous: dict[str, Any]) -> None:
    """An older settings record as it reads now."""
    old = previous.get("config")
    if isinstance(old, dict) and "clouds" not in old:  # made before --clouds: all or none
        old["clouds"] = "all" if old.get("write_clouds", True) else "none"
