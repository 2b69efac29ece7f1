"""Binocular reconstruction of a pair of clips into a run folder (the library behind
``motionstereo run-binocular`` and :func:`motionstereo.reconstruct_binocular`).

The products have the monocular layout (height/depth maps, clouds in the belt frame of the
left camera, objects), on the rectified left grid. A run's tuning is a
:class:`BinocularConfig`; its ``time_offset_s`` compensates a right camera that exposes later
than the left one (unsynchronised USB cameras); the belt speed comes from ``belt_speed_mm_s``
or is measured on the left clip.

This module is the run (clips in, run folder out: settings, segmenter, writer, summary), as
:mod:`motionstereo.pipeline.run` is the monocular one; :mod:`motionstereo.pipeline.binocular`
is the pipeline it drives (rectify, match and reproject one pair), as
:mod:`motionstereo.pipeline.monocular` is the monocular one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from motionstereo.belt.align import FrameAligner
from motionstereo.belt.geometry import check_belt_camera, save_belt
from motionstereo.camera.rig import compensate_time_offset
from motionstereo.errors import InputError
from motionstereo.io.lock import output_lock
from motionstereo.io.product_list import resolve_products
from motionstereo.io.products import in_raw_view
from motionstereo.log import ProgressReporter
from motionstereo.motion.loop import measure_clip
from motionstereo.motion.measure import BeltMotion
from motionstereo.pipeline.binocular import BinocularPipeline, KeptBinocularPair
from motionstereo.pipeline.edge_blur import edge_blur_summary, edge_blur_warning
from motionstereo.pipeline.foreground import (
    ForegroundThresholds,
    SegmenterCheck,
    geometric_foreground,
    refine_with_segmenter,
)
from motionstereo.pipeline.products import (
    PRODUCTS_VERSION,
    check_png_compression,
    resolve_cloud_mode,
)
from motionstereo.pipeline.run import make_segmenter_for
from motionstereo.pipeline.writer import Measuring, PairProducts, RunWriter, same_settings
from motionstereo.reconstruct.measure import (
    merged_objects_warning,
    never_whole_warning,
    thin_parts_warning,
)
from motionstereo.segment.base import Segmenter, segmentation_margin_px
from motionstereo.segment.tracking import InstanceTracker
from motionstereo.video.fingerprint import clip_fingerprint
from motionstereo.video.interlace import INTERLACE_MODES, first_fields, raw_region
from motionstereo.video.pairing import pairing_tolerance_s
from motionstereo.video.source import FolderTiming, open_source

#: a pair whose belt (the median of its heights in view: the belt wherever objects cover
#: less than half the view) reads further than this from its plane has a wrong rig, belt
#: plane or time offset, and is said loudly (matching noise on the belt: IQR about 4 mm on
#: the rendered SD rig; a 2 ms offset at 620 mm/s: 15 mm)
BELT_LEVEL_LIMIT_MM = 4.0

_log = logging.getLogger(__name__)


#: the segmenters a binocular run takes by name (``"masks"`` reads masks of the aligned
#: monocular frames, not of the rectified left grid, and is refused)
SEGMENTATIONS = ("auto", "threshold", "belt-model", "onnx", "none")


@dataclass(frozen=True, kw_only=True)
class BinocularConfig:
    """Tuning of a binocular run (:func:`run_binocular`); checked when made.

    Attributes:
        preset: matcher preset (:class:`~motionstereo.stereo.matcher.DenseMatcher`).
        min_height_mm, max_height_mm: heights searched, mm above the belt plane (they set
            the disparity range); ``min_height_mm < max_height_mm``.
        time_offset_s: right exposure minus left exposure, s (0: synchronised cameras).
        belt_speed_mm_s: belt speed for the offset, mm/s (None: measured on the left clip
            when ``time_offset_s`` is not 0).
        stride: use every ``stride``-th frame pair (>= 1).
        max_pairs: stop after this many pairs (None: every pair).
        clouds: what each pair's PLY holds: ``"all"`` (None: the default) every valid
            point, ``"objects"`` the objects' points and the belt within
            :data:`~motionstereo.pipeline.products.OBJECT_CLOUD_MARGIN_MM` of them,
            ``"none"`` no cloud.
        write_clouds: write the PLY clouds (False is ``clouds="none"``).
        products: the per-pair products written (``--products``, comma-separated or a list,
            see :func:`~motionstereo.io.product_list.resolve_products`; None: all); a list is
            kept as a tuple.
        png_compression: zlib level of the product PNGs, 0-9 (``--png-compression``; None:
            the colour frame stored, the maps at 1; see
            :class:`~motionstereo.pipeline.writer.RunOutputs`). No result depends on it.
        workers: matching threads (>= 1; None: one per CPU, at most two; see
            :class:`~motionstereo.pipeline.binocular.BinocularPipeline`); the products are
            then written in a thread of their own. The results do not depend on it.
        segmentation: the segmenter that refines the objects, by name (:data:`SEGMENTATIONS`:
            ``"auto"`` is ``"threshold"``; ``"belt-model"``; ``"onnx"`` with ``onnx_model``;
            ``"none"`` or None: the heights alone), or a
            :class:`~motionstereo.segment.base.Segmenter`, used as it is (it learns from
            this run's frames: give each run its own). ``"masks"`` is refused: it reads
            masks of the aligned monocular frames, a binocular run's products are on the
            rectified left grid.
        onnx_model: the ONNX model file of ``segmentation="onnx"`` (only then).
        allow_other_camera: use a belt made for another camera than the rig's left one
            (recorded as a warning in the summary); otherwise that is an error.
        interlace: each clip's fields (:data:`~motionstereo.video.interlace.INTERLACE_MODES`;
            ``"auto"``: told from the belt's motion between a frame's fields). An interlaced
            clip's frames are each their first field made whole
            (:class:`~motionstereo.video.interlace.FirstFieldSource`: synchronised cameras
            keep their common instants; half the vertical resolution).

    Raises:
        InputError: a value of the wrong type or out of range, an unknown or refused
            segmentation, ``"onnx"`` without ``onnx_model`` (or a model without ``"onnx"``),
            or clouds and products that contradict each other.
    """

    preset: str = "default"
    min_height_mm: float = -15.0
    max_height_mm: float = 200.0
    time_offset_s: float = 0.0
    belt_speed_mm_s: float | None = None
    stride: int = 1
    max_pairs: int | None = None
    clouds: str | None = None
    write_clouds: bool = True
    products: str | tuple[str, ...] | None = None
    png_compression: int | None = None
    workers: int | None = None
    segmentation: str | Segmenter | None = "auto"
    onnx_model: str | Path | None = None
    allow_other_camera: bool = False
    interlace: str = "auto"

    def __post_init__(self) -> None:
        if not isinstance(self.preset, str) or not self.preset:
            raise InputError(f"preset must be a matcher preset's name, got {self.preset!r}")
        for name in ("min_height_mm", "max_height_mm", "time_offset_s"):
            _check_number(name, getattr(self, name))
        if not self.min_height_mm < self.max_height_mm:
            raise InputError(f"min_height_mm ({self.min_height_mm}) must be below "
                             f"max_height_mm ({self.max_height_mm})")
        if self.belt_speed_mm_s is not None:
            _check_number("belt_speed_mm_s", self.belt_speed_mm_s)
            if not self.belt_speed_mm_s > 0:
                raise InputError(f"belt_speed_mm_s must be > 0 mm/s, got {self.belt_speed_mm_s}")
        for name, lowest, optional in (("stride", 1, False), ("max_pairs", 1, True),
                                       ("workers", 1, True)):
            _check_count(name, getattr(self, name), lowest, optional=optional)
        for name in ("write_clouds", "allow_other_camera"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if self.products is not None and not isinstance(self.products, str):
            object.__setattr__(self, "products", tuple(self.products))
        _ = self.written_products  # the clouds and products agree
        check_png_compression(self.png_compression)
        if self.interlace not in INTERLACE_MODES:
            raise InputError(f"interlace must be one of {', '.join(INTERLACE_MODES)}, got "
                             f"{self.interlace!r}")
        self._check_segmentation()

    def _check_segmentation(self) -> None:
        """Refuse a segmentation a binocular run cannot use, and a stray ONNX model."""
        name = self.segmentation
        if name is not None and not isinstance(name, str):
            if not callable(getattr(name, "segment", None)):
                raise InputError(f"segmentation must be one of {', '.join(SEGMENTATIONS)} or a "
                                 f"segmenter (with a segment method), got {name!r}")
        elif name == "masks":
            raise InputError("segmentation 'masks' reads masks of the aligned monocular "
                             "frames; a binocular run's products are on the rectified left "
                             "grid")
        elif name is not None and name not in SEGMENTATIONS:
            raise InputError(f"unknown segmentation {name!r}; choose one of "
                             f"{', '.join(SEGMENTATIONS)}")
        if name == "onnx" and self.onnx_model is None:
            raise InputError("segmentation 'onnx' needs onnx_model (--onnx-model FILE)")
        if name != "onnx" and self.onnx_model is not None:
            raise InputError(f"onnx_model (--onnx-model) is read by segmentation 'onnx' "
                             f"only, not {name!r}")

    @property
    def written_products(self) -> tuple[str, ...]:
        """The per-pair products the run writes, in :data:`~motionstereo.io.product_list.
        PRODUCTS` order (without ``clouds`` when the cloud mode is ``"none"``)."""
        return resolve_products(self.products,
                                resolve_cloud_mode(self.clouds, self.write_clouds))

    @property
    def cloud_mode(self) -> str:
        """What each pair's PLY holds (``"none"`` also when ``products`` leaves them out)."""
        mode = resolve_cloud_mode(self.clouds, self.write_clouds)
        return mode if "clouds" in self.written_products else "none"

    def segmenter(self, belt: Any) -> Segmenter | None:
        """The segmenter ``segmentation`` names for the belt ``belt`` (an object as it is)."""
        name = self.segmentation
        if name is not None and not isinstance(name, str):
            return name
        name = "none" if name is None else name
        return make_segmenter_for("threshold" if name == "auto" else name, belt,
                                  onnx_model=self.onnx_model)


def _check_number(name: str, value: Any) -> None:
    """Refuse a ``value`` that is not a finite number (a bool is not one)."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"{name} must be a finite number, got {value!r}")


def _check_count(name: str, value: Any, lowest: int, *, optional: bool) -> None:
    """Refuse a ``value`` that is not an integer >= ``lowest`` (None where ``optional``)."""
    if value is None and optional:
        return
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < lowest:
        raise InputError(f"{name} must be an integer >= {lowest}"
                         + (" or None" if optional else "") + f", got {value!r}")


def run_binocular(
    left: str | Path, right: str | Path, rig: Any, belt: Any, out: str | Path, *,
    config: BinocularConfig | None = None,
    progress: Callable[[str, int, int | None], None] | None = None,
    timing: FolderTiming | None = None, right_timing: FolderTiming | None = None,
    resume: bool = True, **settings: Any,
) -> dict[str, Any]:
    """Binocular reconstruction of a pair of clips into ``out`` (library entry point).

    Two videos are paired frame by frame; two image folders by time stamp (within half a
    frame interval), so a frame one recorder dropped does not shift every later pair.

    Each pair's objects are what stands above the belt (:func:`~motionstereo.pipeline.
    foreground.geometric_foreground`, the monocular geometric foreground) refined by the
    segmenter's mask of the rectified left frame (:func:`~motionstereo.pipeline.foreground.
    refine_with_segmenter`), labelled per pair (ids 1, 2, ... in each pair: a binocular run
    has no tracks).

    Args:
        left, right: the synchronised clips (videos or image folders) of the rig's cameras.
        rig: the calibrated :class:`~motionstereo.camera.rig.StereoRig`.
        belt: the left camera's belt geometry.
        out: output folder (the monocular layout).
        config: the run's tuning (None: the defaults of :class:`BinocularConfig`).
        progress: ``progress("pairs", done, total)`` after each pair, ``total`` from the
            frames the clips declare (None when unknown). None: a
            :class:`~motionstereo.log.ProgressReporter`, whose lines are INFO records of
            ``motionstereo.progress`` (shown where logging is configured).
        timing: how image folders are timed (default: their ``timestamps.csv``).
        right_timing: the right folder's timing when it differs (default: ``timing``).
        resume: keep the pairs an earlier run into ``out`` completed with the same clips,
            rig, belt and settings (``run_settings.json``; anything else changed: every pair
            is redone, with a note). A kept pair is not matched; its left frame is still
            shown to the segmenter, so the products are those of a run from scratch.
        **settings: fields of :class:`BinocularConfig` by name (``max_pairs=3``), over
            those of ``config``.

    Returns:
        The summary written to ``out/summary.json``.

    The output folder is locked meanwhile (:func:`~motionstereo.io.lock.output_lock`).

    Raises:
        InputError: a setting that is no field of :class:`BinocularConfig` or a bad value,
            unreadable clips, frames of another size than the rig's cameras, a belt made for
            another camera than the rig's left one, or no frame pair at all.
    """
    config = _config(config, settings)
    segmenter = config.segmenter(belt)
    with output_lock(out, command="run-binocular"), ProgressReporter("run-binocular") as own:
        return _run_binocular((left, right), (timing, right_timing), rig, belt, out, config,
                              segmenter=segmenter, progress=progress or own, resume=resume)


def _config(config: BinocularConfig | None, settings: dict[str, Any]) -> BinocularConfig:
    """``config`` (None: the defaults) with the fields ``settings`` names replaced."""
    config = config or BinocularConfig()
    fields = [f.name for f in dataclasses.fields(BinocularConfig)]
    unknown = sorted(set(settings) - set(fields))
    if unknown:
        raise InputError(f"unknown setting(s) {', '.join(map(repr, unknown))} of "
                         f"run_binocular; BinocularConfig's fields are {', '.join(fields)}")
    return dataclasses.replace(config, **settings) if settings else config


def _run_binocular(
    clips: tuple[str | Path, str | Path],
    timings: tuple[FolderTiming | None, FolderTiming | None], rig: Any, belt: Any,
    out: str | Path, config: BinocularConfig, *, segmenter: Segmenter | None,
    progress: Callable[[str, int, int | None], None] | None, resume: bool,
) -> dict[str, Any]:
    """:func:`run_binocular` with the output folder locked."""
    left, right = clips
    other_camera = check_belt_camera(replace(belt, camera=rig.left), belt="the belt geometry",
                                     camera="the rig's left camera",
                                     allow_other_camera=config.allow_other_camera)
    timing = timings[0] or FolderTiming()
    right_timing = timings[1] or timing
    time_offset_s, belt_speed_mm_s = config.time_offset_s, config.belt_speed_mm_s
    if time_offset_s and belt_speed_mm_s is None:
        belt_speed_mm_s = _measure_speed(left, belt, timing)
    rig_eff = compensate_time_offset(rig, belt.belt_direction, belt_speed_mm_s or 0.0,
                                     time_offset_s)
    pipe = BinocularPipeline(rig_eff, belt, preset=config.preset,
                             min_height_mm=config.min_height_mm,
                             max_height_mm=config.max_height_mm, workers=config.workers)
    sources = (open_source(left, **timing.as_kwargs()),
               open_source(right, **right_timing.as_kwargs()))
    pair_tolerance_s = pairing_tolerance_s(*sources)
    for source, camera, side in zip(sources, (rig.left, rig.right), ("left", "right"),
                                    strict=True):
        if source.size is not None and tuple(source.size) != tuple(camera.image_size):
            raise InputError(f"frames are {source.size[0]}x{source.size[1]} px, the rig's "
                             f"{side} camera is {camera.image_size[0]}x{camera.image_size[1]} px",
                             source.path)
    fields = [first_fields(source, config.interlace,
                           region=raw_region(mx, my, camera.image_size))
              for source, (mx, my), camera in zip(sources, pipe.rectification_maps,
                                                  (rig.left, rig.right), strict=True)]
    sources = tuple(source for source, _ in fields)
    interlace = {side: decision for side, (_, decision) in zip(("left", "right"), fields,
                                                               strict=True)}
    clouds, products = config.cloud_mode, config.written_products
    settings = binocular_settings((left, right), (timing, right_timing), pipe, belt, config,
                                  belt_speed_mm_s=belt_speed_mm_s, segmenter=segmenter)
    resume = resume and same_settings(Path(out), settings)
    writer = RunWriter(out, resume=resume, products=products, clouds=clouds,
                       png_compression=config.png_compression)
    save_belt(belt, Path(out) / "belt.yaml", embed_camera=True)
    (lx, ly), _ = pipe.rectification_maps
    rays_to_virtual = pipe.rotation_virtual_from_rectified @ np.linalg.inv(pipe.rig.P1[:, :3])
    writer.files.write_grid(lx, ly, rays_to_virtual, belt.belt_distance_mm,
                            raw_size_px=tuple(rig.left.image_size))
    measuring = Measuring(pipe.rig.focal_px / belt.belt_distance_mm, belt.belt_distance_mm,
                          pipe.max_height_mm, in_raw_view(lx, ly, rig.left.image_size))
    objects = BinocularObjects(segmenter, measuring)
    t0 = time.perf_counter()
    n = matched = 0
    stride, max_pairs = config.stride, config.max_pairs
    total = _expected_pairs(sources, stride, max_pairs)
    with writer.writing(measuring, background=pipe.workers > 1):
        for res in pipe.run(*sources, stride=stride, max_pairs=max_pairs,
                            pair_tolerance_s=pair_tolerance_s, skip_pair=writer.is_done):
            n += 1
            if isinstance(res, KeptBinocularPair):  # the segmenter still sees its frame
                writer.call(objects.keep, res)
            else:
                writer.submit(partial(objects.pair_products, res,
                                      round(pipe.rig.baseline_mm, 6)))
                matched += 1
            if progress is not None:
                progress("pairs", n, total if total is None or n <= total else None)
    elapsed = time.perf_counter() - t0
    if n == 0:
        raise InputError("no frame pairs could be read", left)
    kept = writer.files.kept_records()
    foreground, disagreement = objects.record(kept)
    blur = edge_blur_summary(kept)
    return writer.finish({
        "mode": "binocular", "left": str(left), "right": str(right),
        "baseline_mm": pipe.rig.baseline_mm, "rectified_focal_px": pipe.rig.focal_px,
        "time_offset_s": time_offset_s, "belt_speed_mm_s": belt_speed_mm_s,
        "disparity_range": list(pipe.disparity_range),
        "workers": pipe.workers,
        "pairs_matched_this_run": matched,
        "segmentation": type(segmenter).__name__ if segmenter is not None else "none",
        "segmentation_margin_px": segmentation_margin_px(segmenter),
        "foreground": foreground,
        "pairing": ("by frame index" if pipe.pairing is None else
                    f"by time stamp within {pair_tolerance_s * 1e3:.1f} ms"),
        "video_interlace": {side: d.to_dict() for side, d in interlace.items()},
        "notes": _pairing_notes(pipe) + [f"{side}: {line}" for side, d in interlace.items()
                                         for line in (d.note, d.undetermined) if line],
        "edge_blur": blur,
        "warnings": ([other_camera] if other_camera else []) + disagreement
        + [d.warning for d in interlace.values() if d.warning]
        + [w for w in [edge_blur_warning(blur)] if w],
        "clip_fingerprints": {"left": clip_fingerprint(left), "right": clip_fingerprint(right)},
        "timings_s": {"total": elapsed,
                      "pairs_per_s": matched / elapsed if elapsed > 0 else 0.0},
    })


def binocular_settings(clips: tuple[str | Path, str | Path],
                       timings: tuple[FolderTiming, FolderTiming], pipe: BinocularPipeline,
                       belt: Any, config: BinocularConfig, *, belt_speed_mm_s: float | None,
                       segmenter: Segmenter | None) -> dict[str, Any]:
    """What ``OUT/run_settings.json`` records for a binocular run (a rerun with the same
    keeps the pairs made; see :func:`~motionstereo.pipeline.writer.same_settings`).

    The rig is recorded as a digest of its rectification maps and its rectified projections
    (intrinsics, distortion, extrinsics and the time-offset compensation all end up there);
    an ONNX segmenter's model as its path and the digest of its bytes.

    Args:
        clips: the left and right clips.
        timings: how the left and right image folders are timed.
        pipe: the run's pipeline (its rig has the time offset compensated).
        belt: the left camera's belt geometry.
        config: the run's tuning.
        belt_speed_mm_s: the belt speed the offset was compensated with (given or measured).
        segmenter: the run's segmenter (None: none).
    """
    digest = hashlib.sha256()
    for xy in pipe.rectification_maps:
        for m in xy:
            digest.update(np.ascontiguousarray(m).tobytes())
    digest.update(np.ascontiguousarray(pipe.rig.P1, np.float64).tobytes())
    digest.update(np.ascontiguousarray(pipe.rig.P2, np.float64).tobytes())
    settings = {
        "mode": "binocular",
        "clip": str(Path(clips[0]).resolve()),
        "right_clip": str(Path(clips[1]).resolve()),
        "clip_fingerprint": clip_fingerprint(clips[0]),
        "right_clip_fingerprint": clip_fingerprint(clips[1]),
        "folder_timing": asdict(timings[0]),
        "right_folder_timing": asdict(timings[1]),
        "rig_sha256": digest.hexdigest(),
        "homography": np.round(np.asarray(belt.homography, float), 9).tolist(),
        "belt_distance_mm": round(float(belt.belt_distance_mm), 6),
        "preset": pipe.preset,
        "min_height_mm": pipe.min_height_mm, "max_height_mm": pipe.max_height_mm,
        "time_offset_s": config.time_offset_s, "belt_speed_mm_s": belt_speed_mm_s,
        "stride": config.stride, "max_pairs": config.max_pairs, "clouds": config.cloud_mode,
        "segmenter": type(segmenter).__name__ if segmenter is not None else None,
        "segmentation_margin_px": segmentation_margin_px(segmenter),
        "products": list(config.written_products),
        "products_version": PRODUCTS_VERSION,
    }
    if config.interlace != "auto":  # (auto follows the clip, whose fingerprint is here)
        settings["interlace"] = config.interlace
    if config.onnx_model is not None:  # absent otherwise: earlier records stay the same
        model = Path(config.onnx_model)
        settings["onnx_model"] = {"path": str(model.resolve()),
                                  "sha256": _file_sha256(model)}
    return json.loads(json.dumps(settings))  # tuples -> lists, as read back


class BinocularObjects:
    """A binocular pair's objects, found as the monocular geometric foreground finds them.

    What stands above the belt (:func:`~motionstereo.pipeline.foreground.
    geometric_foreground`, its default thresholds) refined by the segmenter's mask of the
    rectified left frame (:func:`~motionstereo.pipeline.foreground.refine_with_segmenter`),
    then labelled (:class:`~motionstereo.segment.tracking.InstanceTracker` on the pair alone:
    ids 1, 2, ... per pair). Called in pair order (a segmenter may learn the belt).

    Args:
        segmenter: the segmenter (None: the heights alone).
        measuring: the run's :class:`~motionstereo.pipeline.writer.Measuring`.
    """

    def __init__(self, segmenter: Any, measuring: Measuring) -> None:
        self.segmenter = segmenter
        self.measuring = measuring
        self.thresholds = ForegroundThresholds()
        self.margin_px = segmentation_margin_px(segmenter)
        self.min_object_px = round(self.thresholds.min_seed_area_mm2 * measuring.px_per_mm ** 2)

    def labels(self, index: int, height_mm: np.ndarray, colour_bgr: np.ndarray
               ) -> tuple[np.ndarray, SegmenterCheck]:
        """``(H, W)`` object ids of a pair (0 = belt) and how far the segmenter agreed."""
        region = self.measuring.in_view
        found, _ = geometric_foreground(height_mm, region, px_per_mm=self.measuring.px_per_mm,
                                        thresholds=self.thresholds)
        if self.segmenter is None:
            foreground, check = found, SegmenterCheck()
        else:
            segmented = np.asarray(self.segmenter.segment(colour_bgr, frame_index=index,
                                                          travel_px=None), bool) & region
            foreground, check = refine_with_segmenter(found, segmented,
                                                      margin_px=self.margin_px,
                                                      min_missed_px=self.min_object_px)
        labels, _ = InstanceTracker().update(foreground)
        return labels, check

    def keep(self, kept: KeptBinocularPair) -> None:
        """A kept pair: its frame goes through the segmenter as it did in the run that made
        it (a segmenter may learn the belt from every frame)."""
        if self.segmenter is not None:
            self.segmenter.segment(kept.colour_bgr, frame_index=kept.index, travel_px=None)

    def pair_products(self, res: Any, baseline_mm: float) -> PairProducts:
        """What the writer measures and writes of a binocular pair."""
        labels, check = self.labels(res.index, res.reconstruction.height_mm, res.colour_bgr)
        mode = "geometry" if self.segmenter is None else "geometry+colour"
        level = belt_level_mm(res.reconstruction.height_mm, self.measuring.in_view)
        return PairProducts(res.index, res.reconstruction, res.confidence, res.colour_bgr,
                            res.validity, labels, 0, {
                                "left_frame": res.frame, "right_frame": res.frame,
                                "baseline_mm": baseline_mm,
                                "match_s": round(res.timings_s["match"], 4),
                                "timings_s": res.timings_s, "foreground": mode,
                                "segmentation_check": check.describe(),
                                "segmenter_missed_objects": check.missed_objects,
                                "segmentation_disagrees": check.disagrees,
                                "belt_level_mm": level})

    def record(self, records: list[dict[str, Any]]) -> tuple[dict[str, Any], list[str]]:
        """How the objects were found (``summary.json``'s ``foreground``) and the warning of
        pairs where segmenter and heights disagreed, from the folder's pair records (those
        made now and those kept)."""
        disagreeing = [int(r["pair"]) for r in records if r.get("segmentation_disagrees")]
        missed = sum(int(r.get("segmenter_missed_objects", 0)) for r in records
                     if r.get("segmentation_disagrees"))
        record = {"mode": "geometry",
                  "reason": "binocular: objects are what stands above the belt"
                            + (", refined by the segmenter" if self.segmenter is not None
                               else ""),
                  "seed_mm": self.thresholds.seed_mm, "grow_mm": self.thresholds.grow_mm,
                  "pairs_disagreeing": disagreeing, "objects_missed_by_segmenter": missed}
        warnings = [] if not disagreeing else [
            f"segmentation and geometry disagree in {len(disagreeing)} of {len(records)} "
            f"pair(s) ({missed} object(s) the segmenter called belt were kept by their "
            "height); see the segmentation_check column of pairs.csv"]
        levels = {int(r["pair"]): float(r["belt_level_mm"]) for r in records
                  if isinstance(r.get("belt_level_mm"), (int, float))}
        off = sorted(p for p, v in levels.items() if abs(v) > BELT_LEVEL_LIMIT_MM)
        record["pairs_belt_off_plane"] = off
        warnings.extend(w for w in (merged_objects_warning(records), thin_parts_warning(records),
                                    never_whole_warning(records)) if w)
        if off:
            worst = max((levels[p] for p in off), key=abs)
            warnings.append(
                f"the belt reads {worst:+.1f} mm off its plane in {len(off)} of "
                f"{len(records)} pair(s) (limit {BELT_LEVEL_LIMIT_MM:g} mm; belt_level_mm in "
                "pairs/*.json): the rig, the belt plane (belt.yaml) or --time-offset-s is "
                "wrong (a time offset dt moves the belt by its speed times dt), or objects "
                "cover most of the view; the heights and objects of those pairs are not to "
                "be trusted")
        return record, warnings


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


def belt_level_mm(height_mm: np.ndarray, in_view: np.ndarray) -> float | None:
    """Where a binocular pair puts the belt: the median of its finite heights in view (mm
    above the belt plane; about 0 for a right rig, belt and time offset, unless objects
    cover more than half the view; None without heights).

    Args:
        height_mm: ``(H, W)`` heights of the pair, NaN where unmatched.
        in_view: ``(H, W)`` bool, the pixels the camera sees.
    """
    values = height_mm[in_view & np.isfinite(height_mm)]
    if values.size == 0:
        return None
    return round(float(np.median(values)), 3)


def _file_sha256(path: Path) -> str:
    """The SHA-256 of a file's bytes (read in 1 MiB blocks).

    Raises:
        InputError: the file cannot be read.
    """
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                digest.update(block)
    except OSError as exc:
        raise InputError(f"cannot read the ONNX model: {exc.strerror or exc}", path) from exc
    return digest.hexdigest()
