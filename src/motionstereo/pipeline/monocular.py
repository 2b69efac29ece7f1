"""The motion-stereo pipeline: one camera over a moving belt -> depth, clouds, measurements.

One streaming pass over the clip with bounded memory (the FIFO holds the frames of one
baseline): align every frame to the belt, segment the foreground, measure the belt travel on
belt pixels, accumulate it (odometry; the Kalman tracker bridges failed measurements),
correct the rolling shutter with the speed over the last interval and feed the FIFO buffer;
every emitted pair is pre-processed (shift + belt painting), matched, post-processed (shift
added back, exact travel on the belt; on a belt without texture the baseline rescaled so the
objects rest on it) and reprojected to mm.
After the pass the frame timing is recovered (dropped frames, rewritten timestamps) and the
track smoothed (RTS) for the report; only numbers are kept for that.

Algorithms see only ``(t_s, frame)`` and arrays; :mod:`motionstereo.pipeline.products` writes.
"""

from __future__ import annotations

import math
import os
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Protocol

import cv2
import numba
import numpy as np

from motionstereo.belt.align import FrameAligner, with_object_room
from motionstereo.belt.fields import FieldWeaver, travel_ratios
from motionstereo.belt.rolling_shutter import correct_rolling_shutter
from motionstereo.errors import InputError
from motionstereo.motion.keypoints import KeypointTravelEstimator
from motionstereo.motion.loop import MotionRecord, StagedFrame, measure_frames, observe_frame
from motionstereo.motion.markers import MarkerDetector
from motionstereo.motion.measure import NOTE_KEYPOINTS_ON_OBJECTS, BeltMotion
from motionstereo.motion.odometry import BeltOdometry
from motionstereo.motion.scatter import BIAS_SHARE, TravelScatter
from motionstereo.motion.tracker import BeltTracker, recover_and_smooth
from motionstereo.pipeline._workers import map_in_order, resolve_workers, run_ahead
from motionstereo.pipeline.belt_surface import (
    UnpaintedBelt,
    belt_spread_about_cells_mm,
    belt_surface_cells,
    cell_px,
)
from motionstereo.pipeline.buffer import BufferedFrame, FrameBuffer, StereoPair
from motionstereo.pipeline.feet_scale import (
    FEET_MIN_CORRECTION_PX,
    SCALE_FROM_FEET,
    SCALE_KEPT,
    SCALE_NONE,
    STATUS_UNANCHORED,
    combined_contact,
    scale_note,
    stands_above,
    textured_pixels,
)
from motionstereo.pipeline.foreground import (
    FOREGROUND_MODES,
    REPEATING_TEXTURE_MIN_DN,
    ForegroundThresholds,
    SegmenterCheck,
    belt_consistent_rim,
    belt_is_textured,
    belt_texture_std_dn,
    dilated,
    eroded,
    geometric_foreground,
    half_area_u8,
    height_noise_mm,
    mask_box,
    moves_like_belt,
    refine_with_segmenter,
    region_heights_median,
    residual_shift_px,
    texture_and_noise_dn,
    tops_beyond_mask,
    unconfirmed_low_objects,
)
from motionstereo.pipeline.frame_records import FrameRecords
from motionstereo.pipeline.phantoms import parallax_verdicts, unseen_objects
from motionstereo.pipeline.preprocess import (
    PreparedPair,
    belt_texture,
    painted_with,
    prepare_pair,
    shift_right_image,
    without_right_counterpart,
)
from motionstereo.pipeline.static_content import (
    bridge_static_gaps,
    static_textured,
    without_small_regions,
)
from motionstereo.pipeline.surroundings import (
    KEPT_PAIRS,
    STILL_WINDOW_PX,
    SurroundingsBackground,
)
from motionstereo.reconstruct.belt_contact import ContactCorrection, belt_contact_travel
from motionstereo.reconstruct.reproject import (
    AlignedCamera,
    Reconstruction,
    disparity_to_height,
    height_to_disparity,
    reproject,
)
from motionstereo.segment.base import mask_cores, segmentation_margin_px
from motionstereo.stereo import result as vbits
from motionstereo.stereo.low_faces import smooth_low_faces
from motionstereo.stereo.matcher import DenseMatcher
from motionstereo.video.interlace import INTERLACE_MODES, field_frame


class ForegroundSegmenter(Protocol):
    """What the pipeline needs from a segmenter (see :mod:`motionstereo.segment`)."""

    def segment(
        self, frame: np.ndarray, *, frame_index: int, travel_px: float | None = None
    ) -> np.ndarray:
        """``(H, W)`` bool foreground (True = object) of an aligned frame."""
        ...

    def reset(self) -> None:
        """Forget state (before a new pass over the clip)."""
        ...


#: frames whose grey and half-size grey the geometric check keeps (a frame's second pair comes
#: as many pairs after its first as the pairs' frames lie apart: up to 7 frames apart hit)
_GREY_KEPT = 8
BELT_CONTACT_MODES = ("auto", "always", "off")
#: when objects the segmenter did not see are matched again at the baselines of the frames
#: between a pair's, and dropped as phantoms where their heights change
#: (:mod:`motionstereo.pipeline.phantoms`): ``"auto"`` only in pairs whose travels scatter
#: beyond their sigmas (an encoder at work: ``StereoPair.travel_scatter_px``), ``"always"``,
#: ``"off"``
PHANTOM_CHECK_MODES = ("auto", "always", "off")
#: what each pair's PLY cloud holds: every valid point, the objects' points (with a margin of
#: belt around them, see ``products.OBJECT_CLOUD_MARGIN_MM``), or no cloud at all
CLOUD_MODES = ("all", "objects", "none")
#: belt-ROI area SIFT detection is scaled to (see ``motion_detect_scale``)
_SIFT_DETECT_AREA_PX = 120_000
#: default SIFT feature cap: at 1280x720, 1000 instead of 1420 features cost 19 % less time
#: for 0.0074 instead of 0.0056 px RMS travel error on the rendered lab clip (limit 0.05)
_SIFT_MAX_FEATURES = 1000
#: frames between the SIFT checks of the dense belt tracking (about a second of video)
_KEYPOINT_INTERVAL = 30
#: extra depth searched below the belt when the baseline may be rescaled by belt contact, as a
#: fraction of the belt distance (objects' travel exceeds the belt's by their height / Z_b)
_CONTACT_MARGIN = 0.04
#: a contact floor this close to the bottom of the disparities searched (px) was cut off by
#: the search: the pair is matched again with the search reaching as low as the objects'
#: travel can be long (see :meth:`MotionStereoPipeline._widest_contact_margin`)
_FLOOR_AT_BOTTOM_PX = 1.0
#: narrowest strip the matcher is given when a pair is cropped to what needs matching
_MIN_MATCH_WIDTH_PX = 32
#: painted belt kept around the objects' box when only the box is matched, px
_MATCH_MARGIN_PX = 16
#: pixels of a region that did not move like the belt, outside every segmented object, that
#: make it something the segmenter missed (smaller: noise, compression, glints)
_MIN_UNEXPLAINED_PX = 40
#: belt around the objects the coarse match found that the full-resolution match sees
#: unpainted (their low parts, below what the coarse heights resolve), mm
_CANDIDATE_MARGIN_MM = 12.0
#: what reads below the belt in a pair's coarse heights (the heights turned upside down, found
#: like objects): seeds 8 mm below it over 1000 mm², grown to 4 mm below, no broad low seeds
#: (a belt plane a few mm off must not flag half the belt)
_BELOW_BELT_THRESHOLDS = ForegroundThresholds(seed_mm=8.0, grow_mm=4.0, min_seed_area_mm2=1000.0,
                                              low_seed_mm=8.0)
#: a region below the belt counts only where its coarse heights' 10th to 90th percentiles lie
#: within this much (mm) of each other (fitted to two clips: a pyramid sliding back, 11-15 mm;
#: a cylinder taller than searched, 28-75: docs/results.md, 2026-12-21, objects sliding)
_BELOW_BELT_MAX_SPREAD_MM = 20.0
#: full-resolution px from the view's edge (in either frame) within which the coarse, half-
#: resolution match's window reads past the edge
#: half-width (mm) below which a low region the coarse match did not find is a sliver
_LOW_CORE_MM = 8.0
_COARSE_EDGE_PX = 8
#: how far beyond the object seen on the belt an off-belt part's footprint may fall (the belt's
#: ROI margin, where the object also stands, and the height noise)
_FOOTPRINT_TOLERANCE_MM = 20.0
#: the widest band of static content over an object bridged across (mm on the belt): a
#: line of burnt-in text; broader static regions are left unmeasured
_STATIC_BRIDGE_MM = 30.0
#: an object wholly within a travel of static content over the belt, and this much more (px:
#: the matcher's window fattens what it reads there), is the content's noise
_STATIC_NEAR_MARGIN_PX = 8
#: a pair's earlier frame is moved back onto the later one's rows from this cross shift (px)
_MIN_CROSS_SHIFT_PX = 0.1
#: an interlaced pair is woven and matched again at its heights (_rewoven) where a point of
#: it moves this much beyond the belt between a frame's fields (px)
_REWEAVE_MIN_PX = 0.1
#: the largest speck (px) of pixels matched beyond the earlier frame's edge that may be a
#: mismatch (:func:`_unsupported_beyond_view`): an object's part beyond the edge is broader
_UNSUPPORTED_SPECK_PX = 16
#: ... the window (px, square) of the measured pixels around it ...
_UNSUPPORTED_WINDOW_PX = 9
#: ... and how far above all of them it is matched (px of disparity) to be one
_UNSUPPORTED_ABOVE_PX = 1.0
#: window of the static-surroundings test (px, square)
_STATIC_WINDOW_PX = 7
#: ... and of the test that an off-belt pixel moved, for the parts of objects beyond the belt
#: (px, square): the wider window's change reaches 3 px past a moving top's edge into plain
#: static surroundings, where the matcher's window gives them the top's height (oblique-sd:
#: the box's top beyond the belt's far edge, labelled 1-3 px past it, read 133-147 mm)
_MOVED_WINDOW_PX = 3
#: half-width of the matching window (the `motion` preset's 7x5 census): a counterpart this
#: close to the earlier frame's edge is compared with a window partly outside it
_WINDOW_EDGE_PX = 3
#: the matcher of the pairs matched with the colour foreground (a plain belt, painted), by
#: the pipeline's preset: ``motion-unlocked``'s fit to the census cost is unbiased on a
#: textured belt, but the weakly textured objects of a plain belt read better with the fit to
#: the SGM costs (`sea`: lost 3.19 %, IQR 7.98 mm; with the census fit 3.37 %, 8.30 mm;
#: docs/results.md, 2026-12-21)
PLAIN_BELT_PRESETS = {"motion-unlocked": "motion"}


@dataclass(frozen=True)
class PipelineConfig:
    """Tuning of the motion-stereo pipeline.

    Attributes:
        baseline_mm: target belt travel between the two frames of a pair.
        baseline_tolerance: a pair is emitted at ``baseline * (1 - tolerance)`` or more.
        preset: matcher preset (``motion``, ``default``, ``accurate``, ``mccnn-fast``...);
            with ``motion-unlocked``, the pairs matched with the colour foreground (a plain
            belt's, painted; or ``foreground="colour"``) use ``motion``
            (:data:`PLAIN_BELT_PRESETS`).
        min_height_mm, max_height_mm: heights searched (sets the disparity range, and the
            room beyond the belt where a tall object's top can show).
        paint_belt: paint belt pixels with the shared texture (zero residual disparity).
        markers: ArUco dictionary of belt markers, e.g. ``"DICT_4X4_100"``; ``"auto"``
            (default): looked for in the first frames and every 30th
            (:class:`~motionstereo.motion.markers.MarkerSearch`), used once found; None or
            ``"none"``: no markers. Markers found are belt, whatever the segmenter calls them.
        line_time_s: rolling-shutter line time (None or 0: global shutter).
        max_pairs: stop after this many pairs.
        motion_features: SIFT features per frame for the belt travel (None: one per 500 px
            of the belt ROI, within [700, 1000]).
        motion_detect_scale: SIFT runs on the frame resized by this factor (None: the
            belt ROI brought to about 0.12 Mpx, within [0.5, 1]: 0.8 at 640x360 and 0.5 at
            1280x720, 2x and 4-5x faster than full size with the same travel accuracy on the
            rendered lab clips; see ``KeypointTravelEstimator``).
        motion_cross_check: also run the dense estimator on every frame (slower).
        motion_keypoint_interval: on a textured belt the travel of each frame is tracked
            densely from the previous one's (:class:`~motionstereo.motion.dense_track.
            DenseTravelTracker`), with SIFT on two consecutive frames every this many frames
            as a check, and wherever the tracking fails; 0: SIFT on every frame (the
            published method).
        pair_stride: emit every k-th completed pair (long archive runs).
        min_confidence: disparities below this confidence are dropped.
        write_clouds: write a PLY per pair (False is ``clouds="none"``).
        clouds: what each pair's PLY holds (:data:`CLOUD_MODES`): ``"all"`` (default) every
            valid point, ``"objects"`` only the points of the objects (their track ids in
            ``foreground/<pair>.png``) and of the belt within a few mm of them, ``"none"``
            no cloud. Kept consistent with ``write_clouds`` (``write_clouds`` is False exactly
            when ``clouds`` is ``"none"``).
        target_disparity_px: the baseline as a belt disparity in aligned px instead (wins
            over ``baseline_mm``; e.g. 128 px for a camera high above the belt, where 62 mm
            would leave only a few pixels of disparity between the belt and an object).
        belt_contact: rescale each pair's baseline so the objects' lowest visible parts rest
            on the belt (:mod:`motionstereo.reconstruct.belt_contact`): ``"auto"`` when the
            pair's travel was measured on the objects (a belt without texture), ``"always"``
            or ``"off"``.
        belt_contact_percentile: the objects' floor is this percentile of their heights.
        phantom_check: when objects the segmenter did not see are tested for phantoms of a
            compressed video (:data:`PHANTOM_CHECK_MODES`): ``"auto"`` only in pairs whose
            travels scatter beyond their sigmas (on a clean clip a small object's height at a
            baseline a third as long reads half its height: it must not be judged by it).
        foreground: how a pair's objects are found (:mod:`motionstereo.pipeline.foreground`):
            ``"geometry"`` matches the pair without painting and takes the objects from their
            heights (the segmenter only refines outlines), ``"colour"`` paints what the
            segmenter calls belt and moves like the belt, ``"auto"`` (default) picks
            geometry for every pair whose two frames show a textured belt.
        foreground_seed_mm, foreground_grow_mm: hysteresis thresholds of the geometric
            foreground: an object stands ``seed_mm`` high somewhere and is grown into its
            connected parts above ``grow_mm``.
        start_frame, stop_frame: the span of the clip whose pairs are made: pairs whose later
            (left) frame lies in ``[start_frame, stop_frame)`` (``stop_frame`` None: to the
            clip's end). Frames keep their numbers in the clip; frames from ``stop_frame`` on
            are not read, frames before the lead-in are decoded and skipped. Pairs are
            numbered from 0 at the span's first pair.
        lead_in_frames: frames before ``start_frame`` that are read, aligned, segmented and
            measured (belt travel, buffer) but whose pairs are not made, so the span's pairs
            are those a run from the clip's start makes: with a lead-in of at least the
            buffer's reach (64 frames; a pair's frames are at most 63 apart) and the belt
            travel measured in the lead-in's frames, the same frames pair, with the same
            travel up to float rounding (used by ``motionstereo batch --segment-frames``).
        interlace: the video's fields (:data:`~motionstereo.video.interlace.INTERLACE_MODES`):
            ``"auto"`` (default) tells an interlaced clip from the belt's motion between a
            frame's fields and then makes each frame whole at its first field's instant
            (:meth:`MotionStereoPipeline.read_fields`); ``"progressive"``,
            ``"top-first"``, ``"bottom-first"`` say what the video is (a contradiction from
            the frames is a warning). See :mod:`motionstereo.video.interlace`.
    """

    baseline_mm: float = 62.0
    baseline_tolerance: float = 0.05
    preset: str = "motion"
    min_height_mm: float = -15.0
    max_height_mm: float = 200.0
    paint_belt: bool = True
    markers: str | None = "auto"
    line_time_s: float | None = None
    max_pairs: int | None = None
    pair_stride: int = 1
    min_confidence: float = 0.0
    write_clouds: bool = True
    clouds: str = "all"
    motion_features: int | None = None
    motion_detect_scale: float | None = None
    motion_cross_check: bool = False
    motion_keypoint_interval: int = _KEYPOINT_INTERVAL
    target_disparity_px: float | None = None
    belt_contact: str = "auto"
    belt_contact_percentile: float = 3.0
    phantom_check: str = "auto"
    foreground: str = "auto"
    foreground_seed_mm: float = 8.0
    foreground_grow_mm: float = 2.0
    start_frame: int = 0
    stop_frame: int | None = None
    lead_in_frames: int = 0
    interlace: str = "auto"

    @property
    def foreground_thresholds(self) -> ForegroundThresholds:
        """The hysteresis thresholds of the geometric foreground."""
        low = ForegroundThresholds.low_seed_mm
        return ForegroundThresholds(
            seed_mm=self.foreground_seed_mm, grow_mm=self.foreground_grow_mm,
            low_seed_mm=min(self.foreground_seed_mm, max(self.foreground_grow_mm, low)))

    def target_baseline_mm(self, px_per_mm: float) -> float:
        """The target baseline in mm on a belt imaged at ``px_per_mm``."""
        if self.target_disparity_px is not None:
            return float(self.target_disparity_px) / float(px_per_mm)
        return float(self.baseline_mm)

    def __post_init__(self) -> None:
        for name in ("baseline_mm", "baseline_tolerance", "min_height_mm", "max_height_mm",
                     "min_confidence", "belt_contact_percentile", "foreground_seed_mm",
                     "foreground_grow_mm"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise InputError(f"{name} must be a finite number, got {value!r}")
        for name in ("line_time_s", "target_disparity_px", "motion_detect_scale"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, int | float)
                                          and math.isfinite(value)):
                raise InputError(f"{name} must be a finite number, got {value!r}")
        if self.line_time_s is not None and self.line_time_s < 0:
            raise InputError(f"line_time_s (--line-time-s) must be >= 0 s, got "
                             f"{self.line_time_s}")
        if not 0 <= self.baseline_tolerance < 1:
            raise InputError(f"baseline_tolerance must lie in [0, 1), got "
                             f"{self.baseline_tolerance}")
        if self.max_pairs is not None and self.max_pairs < 1:
            raise InputError(f"max_pairs (--max-pairs) must be >= 1, got {self.max_pairs}")
        if not 0 <= self.belt_contact_percentile <= 50:
            raise InputError(f"belt_contact_percentile must lie in [0, 50], got "
                             f"{self.belt_contact_percentile}")
        if self.motion_detect_scale is not None and not 0.1 <= self.motion_detect_scale <= 1:
            raise InputError(f"motion_detect_scale must lie in [0.1, 1], got "
                             f"{self.motion_detect_scale}")
        if self.markers is not None and str(self.markers).lower() not in ("auto", "none"):
            try:
                MarkerDetector(self.markers)
            except InputError as exc:
                raise InputError(f"markers (--markers): {exc}; or 'auto', or 'none'") from exc
        if self.motion_features is not None and self.motion_features < 10:
            raise InputError(f"motion_features must be >= 10, got {self.motion_features}")
        interval = self.motion_keypoint_interval
        if isinstance(interval, bool) or not isinstance(interval, int) or interval < 0 \
                or interval == 1:
            raise InputError(f"motion_keypoint_interval must be 0 (SIFT on every frame) or an "
                             f"integer >= 2, got {interval!r}")
        if not self.baseline_mm > 0:
            raise InputError(f"baseline must be > 0 mm, got {self.baseline_mm}")
        if self.target_disparity_px is not None and not self.target_disparity_px > 0:
            raise InputError(f"target disparity must be > 0 px, got {self.target_disparity_px}")
        if self.belt_contact not in BELT_CONTACT_MODES:
            raise InputError(f"belt_contact must be one of {BELT_CONTACT_MODES}, "
                             f"got {self.belt_contact!r}")
        if self.interlace not in INTERLACE_MODES:
            raise InputError(f"interlace (--interlace) must be one of "
                             f"{', '.join(INTERLACE_MODES)}, got {self.interlace!r}")
        if self.phantom_check not in PHANTOM_CHECK_MODES:
            raise InputError(f"phantom_check must be one of {PHANTOM_CHECK_MODES}, "
                             f"got {self.phantom_check!r}")
        if not self.max_height_mm > self.min_height_mm:
            raise InputError("max_height_mm must exceed min_height_mm")
        if self.pair_stride < 1:
            raise InputError("pair_stride must be >= 1")
        if self.foreground not in FOREGROUND_MODES:
            raise InputError(f"foreground must be one of {FOREGROUND_MODES}, "
                             f"got {self.foreground!r}")
        self.foreground_thresholds  # noqa: B018 - checks the thresholds
        self._check_span()
        if self.clouds not in CLOUD_MODES:
            raise InputError(f"clouds must be one of {CLOUD_MODES}, got {self.clouds!r}")
        if not self.write_clouds and self.clouds == "objects":
            raise InputError("write_clouds=False (--no-clouds) contradicts clouds='objects'")
        if not self.write_clouds or self.clouds == "none":  # one meaning, one spelling
            object.__setattr__(self, "clouds", "none")
            object.__setattr__(self, "write_clouds", False)

    def _check_span(self) -> None:
        """``start_frame``, ``stop_frame`` and ``lead_in_frames`` are a span of the clip."""
        for name in ("start_frame", "stop_frame", "lead_in_frames"):
            value = getattr(self, name)
            if value is None and name == "stop_frame":
                continue
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise InputError(f"{name} must be an integer >= 0, got {value!r}")
        if self.stop_frame is not None and self.stop_frame <= self.start_frame:
            raise InputError(f"stop_frame ({self.stop_frame}) must exceed start_frame "
                             f"({self.start_frame})")
        if self.lead_in_frames > self.start_frame:
            raise InputError(f"lead_in_frames ({self.lead_in_frames}) reaches before the clip's "
                             f"first frame (start_frame {self.start_frame})")

    @property
    def first_frame_read(self) -> int:
        """The first frame the pipeline processes (the lead-in's)."""
        return self.start_frame - self.lead_in_frames


@dataclass
class FrameMotion:
    """Pass-1 result for one frame."""

    index: int
    t_recorded_s: float
    t_s: float
    travel_px: float
    sigma_px: float
    source: str
    dropped_before: int
    position_px: float
    position_sigma_px: float
    speed_px_s: float
    note: str = ""


@dataclass
class PairResult:
    """One reconstructed pair (arrays on the ROI-cropped aligned grid of the left frame)."""

    index: int
    pair: StereoPair
    baseline_mm: float
    disparity_px: np.ndarray
    confidence: np.ndarray
    validity: np.ndarray
    reconstruction: Reconstruction
    foreground: np.ndarray
    colour_bgr: np.ndarray
    timings_s: dict[str, float]
    status: str = "ok"
    belt_contact: ContactCorrection | None = None
    foreground_mode: str = "colour"
    check: SegmenterCheck = field(default_factory=SegmenterCheck)
    margin_px: int = 0
    scale_check: str = ""
    scale_from: str = ""
    static_objects_dropped: int = 0
    #: area of the regions that read below the belt (``BELOW_BELT``), mm² on the belt plane
    below_belt_mm2: float = 0.0
    #: the belt's height in cells fixed in the aligned image, by the geometric check's
    #: unpainted match (:func:`~motionstereo.pipeline.belt_surface.belt_surface_cells`;
    #: None: not matched unpainted), mm from the calibrated plane
    belt_cells_mm: np.ndarray | None = None
    #: the spread of the belt's own heights in the same unpainted check, px of disparity
    #: (:attr:`UnpaintedBelt.noise_px`; None where not run)
    belt_noise_px: float | None = None


@dataclass(frozen=True)
class KeptPair:
    """A pair an earlier run already wrote (``skip_pair`` said so): not matched, yielded by
    :meth:`MotionStereoPipeline.process` with ``yield_kept`` so the caller can carry its
    stored results forward (the track ids of the pairs after it depend on it).

    Attributes:
        index: the pair's index.
        pair: its two frames (``pair.left.position_px`` is the belt position).
    """

    index: int
    pair: StereoPair


@dataclass
class MotionSummary:
    """What pass 1 found."""

    frames: list[FrameMotion]
    frame_interval_s: float
    n_dropped: int
    timestamps_rewritten: bool
    counts: dict[str, int]
    warnings: list[str] = field(default_factory=list)
    repeated_frames: list[int] = field(default_factory=list)


def _belt_fields(belt: UnpaintedBelt | None) -> dict[str, Any]:
    """A :class:`PairResult`'s fields of the belt its unpainted check read (None: not run)."""
    if belt is None:
        return {"belt_cells_mm": None, "belt_noise_px": None}
    noise = float(belt.noise_px)
    return {"belt_cells_mm": belt.cells_mm, "belt_noise_px": noise if math.isfinite(noise)
            else None}


def _segment(segmenter: ForegroundSegmenter | None, image: np.ndarray, index: int,
             travel: float | None, not_belt: np.ndarray,
             belt_box: tuple[slice, slice]) -> np.ndarray:
    """The segmenter's mask of the belt ROI (``belt_box`` of the frame: a segmenter learns
    the belt's look from what it is given), everything else not belt."""
    fg = np.ones(image.shape[:2], bool)
    if segmenter is None:
        fg[belt_box] = False
    else:
        belt = image[belt_box]
        mask = np.asarray(segmenter.segment(belt, frame_index=index, travel_px=travel), bool)
        if mask.shape != belt.shape[:2]:
            raise InputError(f"segmenter returned a mask of shape {mask.shape}, expected "
                             f"{belt.shape[:2]}")
        fg[belt_box] = mask
    return fg | not_belt


@dataclass(frozen=True)
class _PairSetup:
    """What :meth:`MotionStereoPipeline.match_pair` decides about a pair before matching it.

    Attributes:
        travel: the pair's belt travel, px.
        mode: the foreground mode (``"geometry"``, ``"colour"`` or ``"colour+checked"``).
        geometric: the objects are what stands above the belt (matched without painting).
        paint: the belt is painted (colour foreground with ``paint_belt``).
        checked: a colour match of a pair whose heights the segmenter saw all objects of.
        segmented: the segmenter's foreground on the belt.
        static_off_belt: the static surroundings beyond the belt (painted like the belt).
        still_off_belt: the pixels beyond the belt that did not change between the frames
            by the finer test (:data:`_MOVED_WINDOW_PX`): never an object's part there.
        static_over_belt: textured content over the belt that did not move (a burnt-in
            overlay, a fixed structure, dirt on the lens), and the belt whose counterpart it
            hides: never an object, not measured.
        static_content: of those, the content itself (flattened in both frames).
        baseline_mm: the travel in mm.
        use_contact: the belt-contact correction applies.
        d_lo_px, d_hi_px: disparities of the lowest and highest heights measured.
    """

    travel: float
    mode: str
    geometric: bool
    paint: bool
    checked: bool
    segmented: np.ndarray
    static_off_belt: np.ndarray
    still_off_belt: np.ndarray
    static_over_belt: np.ndarray
    static_content: np.ndarray
    baseline_mm: float
    use_contact: bool
    d_lo_px: float
    d_hi_px: float



def _warning_text(caught: warnings.WarningMessage) -> str:
    """A caught warning as the run reports it: its message; a numerical one (NumPy's
    ``RuntimeWarning``: NaN or overflow somewhere, a bug rather than a property of the
    clip) also says so and where it arose, so it reads as what it is."""
    if issubclass(caught.category, RuntimeWarning):
        return (f"numerical warning (a defect, please report it): {caught.message} "
                f"({os.path.basename(caught.filename)}:{caught.lineno})")
    return str(caught.message)

@dataclass
class _FieldReading:
    """How an interlaced video's frames are made whole (:meth:`MotionStereoPipeline.
    read_fields`): the weaver, the second field's offset (s) and the raw frames waiting
    for their belt speed."""

    weaver: FieldWeaver
    offset_s: float
    raw: dict[int, np.ndarray] = field(default_factory=dict)


def _broad_parts(mask: np.ndarray, core_px: int) -> np.ndarray:
    """The 8-connected parts of ``mask`` (``(H, W)`` bool) that keep a pixel after an
    erosion by a disk of radius ``core_px``: broad regions, whole, without the thin slivers
    (a coarse object's low rim). Labelled on the mask's box: the same parts as on the
    whole frame."""
    if not mask.any():
        return mask
    core = eroded(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * core_px + 1,) * 2))
    box = mask_box(mask, 0)
    n, regions = cv2.connectedComponents(mask[box].astype(np.uint8), connectivity=8)
    broad_part = np.zeros(n, bool)
    broad_part[np.unique(regions[core[box]])] = True
    broad_part[0] = False
    out = np.zeros_like(mask)
    out[box] = broad_part[regions]
    return out


class MotionStereoPipeline:
    """Monocular motion stereo over a clip.

    The frames are processed over the belt's ROI widened to where an object up to
    ``config.max_height_mm`` can show (:func:`~motionstereo.belt.align.object_room_roi`):
    ``geometry`` has that room as its ROI, ``belt_geometry`` is the one given, and
    ``off_belt`` marks the room's pixels beyond the belt ROI: across the belt (the
    surroundings, where only the objects' tall parts are measured) and along it, beyond the
    ROI's ends (the belt goes on there, but its statistics, the travel, texture, segmenter
    and belt contact, are taken on the ROI only; an object's part there is found by its
    heights like a top beyond the belt's edge, and an object the ROI's end cuts whose part
    beyond is not found is not whole).

    Args:
        geometry: :class:`~motionstereo.belt.geometry.BeltGeometry` (with its camera; its ROI
            is the belt's).
        config: :class:`PipelineConfig`.
        segmenter: foreground segmenter (None: everything is belt, no painting of objects).
        progress: called as ``progress(stage, done, total_or_None)``.
        workers: threads that match pairs while the next frames are aligned, segmented and
            measured (None: one per CPU, at most 2; 1: everything in the calling thread).
            The results do not depend on it: each pair is matched on its own, in its own
            thread's matcher, and the pairs come out in order.
    """

    def __init__(
        self,
        geometry: Any,
        config: PipelineConfig | None = None,
        *,
        segmenter: ForegroundSegmenter | None = None,
        progress: Callable[[str, int, int | None], None] | None = None,
        workers: int | None = None,
    ) -> None:

        self.config = config or PipelineConfig()
        self.segmenter = segmenter
        self.progress = progress
        self.workers = resolve_workers(workers)
        bx, by, bw, bh = geometry.roi
        if bw < 16 or bh < 16:
            raise InputError(f"belt ROI {geometry.roi} is too small to match")
        self.belt_geometry = geometry
        # the frames are processed over the room tall objects need; the belt is its ROI
        self.aligner = with_object_room(FrameAligner(geometry), self.config.max_height_mm)
        self.geometry = geometry = self.aligner.geometry
        self.camera = AlignedCamera.from_geometry(geometry, crop_to_roi=True)
        self.px_per_mm = float(geometry.px_per_mm)
        x, y, w, h = geometry.roi
        self.outside = ~self.aligner.valid_mask[y : y + h, x : x + w]
        self._belt_box = (slice(by - y, by - y + bh), slice(bx - x, bx - x + bw))
        self.off_belt = np.ones((h, w), bool)
        self.off_belt[self._belt_box] = False
        self.off_belt &= ~self.outside
        self._not_belt = self.outside | self.off_belt
        #: the room's pixels beyond the belt ROI's ends along the belt (rows of the belt), and
        #: the columns just beyond the ends, where an object the ROI cuts goes on
        self._belt_ends, self._past_ends = _beyond_the_ends(self.off_belt, self._belt_box)
        self._ends_columns = self.off_belt.copy()
        self._ends_columns[:, self._belt_box[1]] = False
        #: the grid's area without the room along the belt: the belt keypoints' count and
        #: scale do not depend on it (belt statistics stay on the belt)
        self._room_across_px = int(h * bw)
        self._local = threading.local()
        self.matcher = self._matcher()  # fails early on an unknown preset
        self._texture: np.ndarray | None = None
        self._texture_lock = threading.Lock()
        self._usable_cache: dict[Any, np.ndarray] = {}
        self._inside_cache: np.ndarray | None = None
        #: (frame image, its grey, that at half size) of the last frames (_grey_and_half),
        #: and (frame image, its grey) (_grey)
        self._grey_cache: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._grey_frames: list[tuple[np.ndarray, np.ndarray]] = []
        self._grey_lock = threading.Lock()
        # row bands holding the room beyond the belt, widened by _static's window
        self._off_belt_bands = _row_bands(self.off_belt, _STATIC_WINDOW_PX // 2)
        #: what the static surroundings across the belt look like, learnt frame by frame
        self._surroundings = SurroundingsBackground(
            _row_bands(self.off_belt & ~self._belt_ends, STILL_WINDOW_PX // 2),
            keep_pairs=max(KEPT_PAIRS, self.workers + 3))
        self._frame0 = 0  # the clip's number of the first frame processed (see process)
        #: ``(left, right)`` frames of the pairs the lead-in's frames completed (not made): a
        #: run over the clip from its start made the same pair at the same frame exactly when
        #: their buffers agree from then on (see ``PipelineConfig.lead_in_frames``)
        self.lead_in_pairs: list[tuple[int, int]] = []
        #: frames that completed no pair: the belt had not moved since the last pair's
        #: later frame (stood still, or a repeated capture; see ``FrameBuffer``)
        self.unmoved_frames: list[int] = []
        #: the per-frame travels' scatter beyond their sigmas (:meth:`_with_scatter`)
        self.travel_scatter = TravelScatter()
        self._last_t_s: float | None = None
        # the pairs (frames) matched the geometric way because their belt's texture repeats
        # between their frames although its local spread reads plain (pair_foreground_mode):
        # that texture and the frames' sensor noise, DN
        self._noisy_textured: dict[tuple[int, int], tuple[float, float]] = {}
        self._row_time: np.ndarray | None = None
        self._fields: _FieldReading | None = None
        if self.config.line_time_s:
            # the raw row each aligned pixel comes from sets its exposure offset
            self._row_time = self.aligner.map_y[y : y + h, x : x + w].astype(np.float64)
            self._row_time = np.clip(self._row_time, 0, None) * float(self.config.line_time_s)
            # reference instant = the mean exposure time of the belt: the travel measured on
            # belt points refers to it, so baselines between corrected frames stay exact while
            # the belt changes speed (a row-0 reference would be off by dv * mean row time)
            self._row_time -= float(np.mean(self._row_time[~self._not_belt]))

    def read_fields(self, order: str, field_offset_s: float) -> None:
        """Read an interlaced video field by field (see :mod:`motionstereo.video.interlace`):
        every frame is made whole at its first field's instant, its second field moved back
        along the belt by the travel over ``field_offset_s``
        (:class:`~motionstereo.belt.fields.FieldWeaver`); motion, segmentation and labels
        come from the first field alone (made a whole frame). Each pair is then woven again
        at its heights and matched again (:meth:`_matched_again`).

        Args:
            order: ``"top-first"`` or ``"bottom-first"``.
            field_offset_s: the second field's exposure after the first's, s (> 0).
        """
        if order not in ("top-first", "bottom-first"):
            raise InputError(f"a field order is top-first or bottom-first, got {order!r}")
        if not (math.isfinite(field_offset_s) and field_offset_s > 0):
            raise InputError(f"the second field's offset must be > 0 s, got {field_offset_s}")
        parity = 0 if order == "top-first" else 1
        self._fields = _FieldReading(FieldWeaver(self.aligner, parity), float(field_offset_s))

    def _matcher(self, *, coarse: bool = False, plain_belt: bool = False) -> Any:
        """The calling thread's matcher (a matcher keeps per-call work buffers); the coarse
        one (half-resolution candidates) keeps its own, of its own sizes; ``plain_belt``: the
        one for pairs matched with a plain belt painted (:data:`PLAIN_BELT_PRESETS`)."""
        preset = self.config.preset
        if plain_belt:
            preset = PLAIN_BELT_PRESETS.get(preset, preset)
        name = "coarse_matcher" if coarse else f"matcher-{preset}"
        matcher = getattr(self._local, name, None)
        if matcher is None:

            matcher = DenseMatcher(preset)
            setattr(self._local, name, matcher)
        return matcher

    # ------------------------------------------------------------------ streaming
    def process(
        self,
        frames: Iterable[tuple[float, np.ndarray]],
        *,
        skip_pair: Callable[[int], bool] | None = None,
        yield_kept: bool = False,
    ) -> Iterator[PairResult | KeptPair]:
        """One streaming pass: motion, buffering and matching, frame by frame.

        Each frame is aligned and segmented once; its belt travel since the previous frame is
        measured on belt pixels; the odometer (:class:`~motionstereo.motion.odometry.
        BeltOdometry`: the sum of measured travels, the causal Kalman tracker bridging frames
        without a measurement) feeds the FIFO buffer, so a baseline is the measured travel
        between its two frames and never the lagging filter's. A dropped frame needs no special
        case for the baseline: the travel across the gap is measured like any other; the
        rolling-shutter speed allows for it. After the pass, :meth:`motion_summary` recovers
        the frame timing and smooths the track for the report.

        With ``workers > 1`` the work overlaps in threads (see :meth:`_front_end`): pairs are
        matched in a pool while the next frames are read, segmented and measured; the pairs
        and every number in them are the same as with one thread.

        Args:
            frames: ``(t_s, frame)`` in clip order (raw, distorted frames); with several
                workers they are iterated in a read-ahead thread.
            skip_pair: ``skip_pair(pair_index)`` True for pairs already written (resume).
            yield_kept: also yield a :class:`KeptPair` for each pair ``skip_pair`` kept, in
                its place in the order.

        Yields:
            One :class:`PairResult` per emitted pair (and, with ``yield_kept``, a
            :class:`KeptPair` per kept one).
        """

        cfg = self.config
        n_features = cfg.motion_features or min(_SIFT_MAX_FEATURES,
                                                 max(700, self._room_across_px // 500))
        scale = cfg.motion_detect_scale or min(1.0, max(0.5, math.sqrt(
            _SIFT_DETECT_AREA_PX / self._room_across_px)))
        keypoints = KeypointTravelEstimator(n_features=n_features, detect_scale=scale)
        self._motion = _OnBeltColumns(
            BeltMotion(marker_dictionary=cfg.markers, keypoints=keypoints,
                       cross_check=cfg.motion_cross_check,
                       keypoint_interval=cfg.motion_keypoint_interval), self._belt_box[1])
        # live: the run's smoothed track is made again at its end (motion_summary)
        self._tracker = BeltTracker(px_per_mm=self.px_per_mm, keep_history=False)
        odometry = BeltOdometry()
        self._frames = FrameRecords()  # each frame's time, travel and texture, compact
        self._frame0 = cfg.first_frame_read  # the clip's number of the first frame processed
        self.lead_in_pairs: list[tuple[int, int]] = []
        self.stage_seconds: dict[str, float] = {}
        buffer = FrameBuffer(cfg.target_baseline_mm(self.px_per_mm) * self.px_per_mm,
                             tolerance=cfg.baseline_tolerance)
        self.unmoved_frames = buffer.unmoved_frames  # filled as the frames come
        self.travel_scatter = TravelScatter()
        self._last_t_s = None
        self._surroundings.reset()
        if self.segmenter is not None:
            self.segmenter.reset()
        self._completed = self._emitted = 0
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            pairs = self._front_end(frames, buffer, odometry, skip_pair, yield_kept)
            for result in map_in_order(self._match_or_keep, pairs, workers=self.workers):
                yield result if isinstance(result, KeptPair) else self._finished(result)
            self._warnings = sorted({_warning_text(w) for w in caught})
        if len(self._frames) < 2:
            if cfg.first_frame_read:
                raise InputError(f"the clip has {len(self._frames)} frame(s) from frame "
                                 f"{cfg.first_frame_read} on (start_frame - lead_in_frames); "
                                 "motion stereo needs two")
            raise InputError(f"the clip has {len(self._frames)} frame(s); motion stereo needs two")

    def _front_end(
        self,
        frames: Iterable[tuple[float, np.ndarray]],
        buffer: FrameBuffer,
        odometry: Any,
        skip_pair: Callable[[int], bool] | None,
        yield_kept: bool = False,
    ) -> Iterator[tuple[int, StereoPair | KeptPair]]:
        """Align, segment and measure each frame; yield ``(pair_index, pair)`` to match (a
        :class:`KeptPair` for a kept one, with ``yield_kept``).

        With several workers and a segmenter that does not use the belt travel, decoding,
        alignment and segmentation run in one read-ahead thread and the belt keypoint
        detection in a second, so this thread only matches keypoints and buffers.
        """
        ahead = self.workers > 1 and (
            self.segmenter is None or not getattr(self.segmenter, "uses_travel", True))
        stream: Iterator[StagedFrame] = self._aligned_frames(frames, segment=ahead)
        if ahead:
            stream = run_ahead(self._observed_frames(run_ahead(stream, depth=2)), depth=2)
        try:
            yield from self._measured_pairs(stream, buffer, odometry, skip_pair, yield_kept)
        finally:
            stream.close()  # stops the read-ahead threads when the caller stops early

    def _measured_pairs(
        self,
        stream: Iterator[StagedFrame],
        buffer: FrameBuffer,
        odometry: Any,
        skip_pair: Callable[[int], bool] | None,
        yield_kept: bool = False,
    ) -> Iterator[tuple[int, StereoPair | KeptPair]]:
        """Segment (unless done ahead), measure the belt travel (the belt-motion loop,
        :func:`~motionstereo.motion.loop.measure_frames`) and buffer each frame."""
        cfg = self.config
        records = measure_frames(stream, self._motion, labels=self._labels,
                                 tracker=self._tracker, odometry=odometry)
        try:
            for record in records:
                pair = self._buffered(record, buffer)
                if pair is None:
                    continue
                if pair.left.index < cfg.start_frame:  # the lead-in's: recorded, not made
                    self.lead_in_pairs.append((pair.left.index, pair.right.index))
                    continue
                self._completed += 1
                if (self._completed - 1) % cfg.pair_stride:
                    continue
                index = self._emitted
                self._emitted += 1
                if cfg.max_pairs is not None and index >= cfg.max_pairs:
                    break
                if skip_pair is None or not skip_pair(index):
                    yield index, pair
                elif yield_kept:
                    yield index, KeptPair(index, pair)
        finally:
            records.close()

    def _buffered(self, record: MotionRecord, buffer: FrameBuffer) -> StereoPair | None:
        """Keep a measured frame's motion, correct its rolling shutter and buffer it;
        returns the pair it completes (None: none, or the frame is not buffered)."""
        for stage, dt in record.seconds.items():
            self._tick(stage, dt)
        i, odo = record.index, record.odometry
        texture = record.payload  # measured ahead, with the observation (see _observed_frames)
        if texture is None:
            t0 = time.perf_counter()
            texture = belt_texture_std_dn(record.gray, record.labels == 0)
            self._tick("motion", time.perf_counter() - t0)
        self._frames.append(record.t_s, record.estimate, texture)
        est, last_t = record.estimate, self._last_t_s
        measured = est is not None and est.ok
        self.travel_scatter.add(record.t_s - last_t if last_t is not None else 0.0,
                                est.travel_px if measured else None,
                                est.sigma_px if measured else None,
                                est.source if measured else "")
        self._last_t_s = record.t_s
        # the label map is 255 off the belt and the segmenter's 0 belt / 1 object on it:
        # non-zero is the foreground of _segment (objects and all that is not belt)
        aligned, fg, markers = record.aligned, record.labels != 0, record.markers
        fields = None
        if self._fields is not None:  # (the labels stay the first field's: outlines made
            # on the woven frame read 2-4 px wider on lab-sd)
            aligned, fields = self._woven(i, aligned, odo)
        if self._row_time is not None:
            if not odo.speed_known:
                # no speed yet to undo this frame's shear: measured, never paired
                return None

            aligned = correct_rolling_shutter(aligned, self._row_time, odo.speed_px_s)
            fg, markers = (None if m is None else correct_rolling_shutter(
                m.astype(np.uint8), self._row_time, odo.speed_px_s,
                interpolation=cv2.INTER_NEAREST).astype(bool) for m in (fg, markers))
        if self._surroundings.bands:
            self._surroundings.observe(aligned)
        pair = buffer.push(BufferedFrame(i, record.t_s, aligned, fg, odo.position_px,
                                         odo.position_sigma_px, fields, markers))
        if pair is not None:
            if self._surroundings.bands:
                self._surroundings.keep_for(pair.left.index)
            pair = self._aligned_across(self._with_scatter(pair))
        if self.progress is not None:
            self.progress("frames", i + 1, None)
        return pair

    def _woven(self, index: int, first: np.ndarray, odometry: Any
               ) -> tuple[np.ndarray, tuple[np.ndarray, float] | None]:
        """Frame ``index`` made whole from its two fields (:meth:`read_fields`), aligned: the
        second moved back by the belt's travel over the field offset (the belt's speed over
        the last interval); the first field's frame alone where no speed is known yet.

        Returns:
            The aligned frame, and its raw frame with the travel between its fields (for
            :meth:`_rewoven`; the travel NaN where no speed was known, None where there is
            no raw frame).
        """
        fields = self._fields
        raw = fields.raw.pop(index, None)
        for earlier in [k for k in list(fields.raw) if k < index]:  # frames never buffered
            del fields.raw[earlier]
        if raw is None:
            return first, None
        if not odometry.speed_known:
            return first, (raw, math.nan)
        travel = float(odometry.speed_px_s * fields.offset_s)
        return self.aligner.align(fields.weaver.weave(raw, travel)), (raw, travel)

    def _rewoven(self, pair: StereoPair, disparity: np.ndarray) -> StereoPair | None:
        """The pair with both frames woven again, each second-field pixel moved back by its
        own point's travel between the fields (its disparity's share of the belt's:
        :func:`~motionstereo.belt.fields.travel_ratios`) rather than the belt's; None where
        the video is progressive, or nothing in the pair moves :data:`_REWEAVE_MIN_PX` or
        more beyond the belt between the fields (no object: the same frames). A frame read
        before any speed was known (the clip's first: its first field alone) is woven at the
        pair's mean speed."""
        travels = self._field_travels(pair)
        if travels is None:
            return None
        later, earlier = travel_ratios(disparity, pair.travel_px)
        if pair.left.fields[1] == travels[0] and pair.right.fields[1] == travels[1]:
            beyond = max(float(np.max(np.abs(ratio - 1.0))) * t
                         for t, ratio in zip(travels, (later, earlier), strict=True))
            if not beyond >= _REWEAVE_MIN_PX:
                return None
        origin = self.geometry.roi[:2]
        frames = []
        for frame, ratio, travel in ((pair.left, later, travels[0]),
                                     (pair.right, earlier, travels[1])):
            raw = frame.fields[0]
            image = self.aligner.align(self._fields.weaver.weave_at(raw, travel, ratio, origin))
            if self._row_time is not None:
                image = correct_rolling_shutter(image, self._row_time,
                                                travel / self._fields.offset_s)
            frames.append(replace(frame, image=image))
        right = frames[1]
        if pair.cross_shift_px:
            right = replace(right, image=_moved_across(right.image, pair.cross_shift_px))
        return replace(pair, left=frames[0], right=right)

    def _field_travels(self, pair: StereoPair) -> tuple[float, float] | None:
        """The belt's travel between the fields of a pair's (later, earlier) frame, px: as
        each was woven, or at the pair's mean speed where no speed was known when it was
        read; None for progressive frames (or a pair without a duration)."""
        if self._fields is None or pair.left.fields is None or pair.right.fields is None:
            return None
        duration_s = pair.left.t_s - pair.right.t_s
        speed = pair.travel_px / duration_s if duration_s > 0 else math.nan
        later, earlier = (t if math.isfinite(t) else speed * self._fields.offset_s
                          for t in (pair.left.fields[1], pair.right.fields[1]))
        if not (math.isfinite(later) and math.isfinite(earlier)):
            return None
        return later, earlier

    def _with_scatter(self, pair: StereoPair) -> StereoPair:
        """The pair with its travel sigma widened by the per-frame scatter of the measured
        travels that their sigmas do not explain (:class:`~motionstereo.motion.scatter.
        TravelScatter`: a compressed video's encoder drift) and a bias as large, times its
        frames (the drift is common to consecutive frames: their errors add up); unchanged
        where there is none."""
        excess = self.travel_scatter.excess_px()
        if not excess > 0:
            return pair
        # the scatter, and a bias common to the frames as large (BIAS_SHARE: the scatter
        # cannot show it), over each of the pair's frames
        spread = (excess * math.hypot(1.0, BIAS_SHARE)
                  * max(pair.left.index - pair.right.index, 1))
        return replace(pair, travel_sigma_px=math.hypot(pair.travel_sigma_px, spread),
                       travel_scatter_px=excess)

    def cross_shift_px(self, pair: StereoPair) -> tuple[float, float]:
        """How far the belt moved across its direction (along the aligned rows' normal, px)
        between a pair's frames: the sum of the measured per-frame shifts (``dv_px``;
        frames without a measurement count as 0). A camera shaken on its mount, or a belt
        direction a little off, moves the earlier frame off the later one's rows.

        Returns:
            ``(shift px, its uncertainty px)``: the travels' sigmas stand for the shifts'
            (the same measurement, in the other direction).
        """
        f0 = self._frame0
        between = self._frames.estimates[pair.right.index + 1 - f0 : pair.left.index + 1 - f0]
        measured = [e for e in between
                    if e is not None and e.ok and math.isfinite(e.dv_px)]
        return (float(sum(e.dv_px for e in measured)),
                math.sqrt(sum(min(e.sigma_px, 1e6) ** 2 for e in measured)))

    def _aligned_across(self, pair: StereoPair) -> StereoPair:
        """The pair with its earlier frame moved back onto the later one's rows (sub-pixel,
        cubic; its foreground nearest) where :meth:`cross_shift_px` is
        ``_MIN_CROSS_SHIFT_PX`` or more and three times its uncertainty: the matcher searches
        along rows only (a pixel off made lab-sd's height p95 4.7 -> 19.9 mm). The travels'
        scatter beyond their sigmas (``travel_scatter_px``: a compressed video's drift,
        which moved lab-sd's rows by 0.10-0.13 px at CRF 28-32) widens the shift's
        uncertainty as it widens the travel's."""
        dv, sigma = self.cross_shift_px(pair)
        sigma = math.hypot(sigma, pair.travel_scatter_px
                           * max(pair.left.index - pair.right.index, 1))
        if not abs(dv) >= max(_MIN_CROSS_SHIFT_PX, 3.0 * sigma):
            return pair
        right = pair.right
        h, w = right.image.shape[:2]
        move = np.float32([[1.0, 0.0, 0.0], [0.0, 1.0, dv]])
        image = _moved_across(right.image, dv)
        foreground = cv2.warpAffine(right.foreground.astype(np.uint8), move, (w, h),
                                    flags=cv2.INTER_NEAREST,
                                    borderMode=cv2.BORDER_REPLICATE).astype(bool)
        return replace(pair, right=replace(right, image=image, foreground=foreground),
                       cross_shift_px=dv)

    def _aligned_frames(
        self, frames: Iterable[tuple[float, np.ndarray]], *, segment: bool
    ) -> Iterator[StagedFrame]:
        """Decode and align each frame of the span and its lead-in (and make its label map,
        where ``segment``); frames before are decoded and skipped, the rest is not read."""
        first, stop = self.config.first_frame_read, self.config.stop_frame
        clock = time.perf_counter()
        for i, (t_s, raw) in enumerate(frames):
            if stop is not None and i >= stop:
                break
            if i < first:
                clock = time.perf_counter()
                continue
            now = time.perf_counter()
            if self._fields is None:
                aligned = self.aligner.align(raw)
            else:  # the first field's frame goes on; the raw frame waits for its speed
                aligned = self.aligner.align(
                    field_frame(raw, self._fields.weaver.first_parity))
                self._fields.raw[i] = raw
            t_a = time.perf_counter()
            seconds = {"decode": now - clock, "align": t_a - now}
            labels = None
            if segment:
                labels = self._labels(i, aligned, None)
                seconds["segment"] = time.perf_counter() - t_a
            yield StagedFrame(i, float(t_s), aligned, labels, seconds=seconds)
            clock = time.perf_counter()

    def _observed_frames(self, stream: Iterable[StagedFrame]) -> Iterator[StagedFrame]:
        """Detect the belt keypoints (and markers) of frames with their label maps, and
        measure their belt texture (the ``payload``)."""
        for frame in stream:
            t0 = time.perf_counter()
            observed = observe_frame(frame, self._motion)
            texture = belt_texture_std_dn(observed.gray, observed.labels == 0)
            observed = replace(observed, payload=texture)
            observed.seconds["detect"] = time.perf_counter() - t0
            yield observed

    def _labels(self, index: int, aligned: np.ndarray, travel_px: float | None
                ) -> np.ndarray:
        """The label map of an aligned frame for the motion estimators: 255 (static) where
        it is not belt, the segmenter's 0 (belt) / 1 (object) on the belt."""
        fg = _segment(self.segmenter, aligned, index, travel_px, self._not_belt,
                      self._belt_box)
        return np.where(self._not_belt, np.uint8(255), fg.astype(np.uint8))

    @property
    def belt_markers(self) -> dict[str, Any]:
        """The belt's markers: the dictionary asked for (``config.markers``), the one used
        (None: none, or none found), and with ``"auto"`` the frames looked at and the
        frame (counted from the first processed) the dictionary was found at."""
        motion = getattr(self, "_motion", None)
        record: dict[str, Any] = {"mode": self.config.markers,
                                  "dictionary": None if motion is None
                                  else motion.marker_dictionary}
        search = None if motion is None else motion.marker_search
        if search is not None:
            record["frames_searched"] = search.frames_searched
            record["found_at_frame"] = search.found_at
        return record

    @property
    def belt_area_px(self) -> int:
        """Pixels of the aligned grid on the belt."""
        return int(np.count_nonzero(~self._not_belt))

    @property
    def noisy_textured_pairs(self) -> int:
        """Pairs matched the geometric way because their belt's texture repeats between
        their frames although its local spread reads plain (:meth:`pair_foreground_mode`)."""
        return len(self._noisy_textured)

    @property
    def noisy_texture_and_noise_dn(self) -> list[tuple[float, float]]:
        """The repeating texture and the sensor noise (DN,
        :func:`~motionstereo.pipeline.foreground.texture_and_noise_dn`) of each pair counted
        in :attr:`noisy_textured_pairs`."""
        return list(self._noisy_textured.values())

    @property
    def belt_texture_dn(self) -> list[float]:
        """Belt texture (:func:`~motionstereo.pipeline.foreground.belt_texture_std_dn`) of
        every frame seen so far."""
        return self._frames.textures_dn()

    def _finished(self, result: PairResult) -> PairResult:
        """Account a matched pair's stage times (in the consuming thread)."""
        for stage, seconds in result.timings_s.items():
            self._tick(stage, seconds)
        return result

    def _tick(self, stage: str, seconds: float) -> None:
        self.stage_seconds[stage] = self.stage_seconds.get(stage, 0.0) + seconds

    def motion_summary(self) -> MotionSummary:
        """Timing recovery and the smoothed belt track of the frames :meth:`process` saw."""

        recorded = self._frames.times_s()
        times, estimates = recorded.tolist(), list(self._frames.estimates)
        timing, states = recover_and_smooth(recorded, estimates,
                                            px_per_mm=self.px_per_mm)
        out = []
        repeated = (np.zeros(len(estimates), bool) if timing.repeated is None
                    else timing.repeated)
        unmoved = set(self.unmoved_frames)
        for i, (e, s) in enumerate(zip(estimates, states, strict=True)):
            measured = e is not None and e.ok
            note = e.reason if e is not None else ""
            if repeated[i]:
                note = "repeats the previous capture" + (f"; {note}" if note else "")
            if self._frame0 + i in unmoved:
                note = (f"{note}; " if note else "") + \
                    "the belt had not moved since the last pair's frame: no pair made"
            out.append(FrameMotion(
                index=self._frame0 + i, t_recorded_s=times[i],
                t_s=float(timing.corrected_t_s[i]),
                travel_px=float(e.travel_px) if measured else float(s.travel_px if i else 0.0),
                sigma_px=float(e.sigma_px) if measured else float(s.travel_sigma_px),
                source=(e.source if measured else ("start" if i == 0 else "predicted")),
                dropped_before=int(timing.dropped_before[i]),
                position_px=float(s.position_px), position_sigma_px=float(s.position_sigma_px),
                speed_px_s=float(s.speed_px_s), note=note,
            ))
        return MotionSummary(out, float(timing.frame_interval_s), int(timing.n_dropped),
                             bool(timing.timestamps_rewritten), dict(self._motion.counts),
                             self._warnings,
                             [self._frame0 + int(i) for i in np.flatnonzero(repeated)])

    def _travel_from_objects(self, pair: StereoPair) -> bool:
        """Whether any travel between the pair's frames was measured on the objects."""
        return any(e.source == "objects" for e in self._measured_between(pair))

    def _measured_between(self, pair: StereoPair) -> list[Any]:
        """The measured travels between the pair's frames."""
        f0 = self._frame0
        between = self._frames.estimates[pair.right.index + 1 - f0 : pair.left.index + 1 - f0]
        return [e for e in between if e is not None and e.ok]

    def _travel_on_missed_objects(self, pair: StereoPair) -> bool:
        """Whether a travel between the pair's frames came from keypoints that lay on objects
        the segmenter missed (a plain belt: :mod:`motionstereo.motion.plain_belt`)."""
        return any(e.source == "objects" and e.reason.startswith(NOTE_KEYPOINTS_ON_OBJECTS)
                   for e in self._measured_between(pair))

    def _match_scaled_by_feet(self, index: int, pair: StereoPair) -> PairResult:
        """:meth:`match_pair` of a pair whose travel came from objects the segmenter missed:
        the scale from the objects' feet (:meth:`_feet_contact`), then the pair matched at
        that travel; without an anchor matched at the measured travel, its status
        :data:`~motionstereo.pipeline.feet_scale.STATUS_UNANCHORED`
        (see :mod:`motionstereo.pipeline.feet_scale`)."""
        t0 = time.perf_counter()
        feet, lowest = self._feet_contact(pair)
        feet_s = time.perf_counter() - t0
        mode = self.pair_foreground_mode(pair)
        if not feet.applied:
            result = self.match_pair(index, pair, mode=mode)
            if not lowest:
                result.status = STATUS_UNANCHORED
        else:
            scaled = replace(pair, travel_px=feet.travel_px,
                             travel_sigma_px=feet.travel_sigma_px)
            result = self.match_pair(index, scaled, mode=mode)
            result.belt_contact = combined_contact(pair.travel_px, feet, result.belt_contact,
                                                   self.camera.belt_distance_mm)
            result.pair = pair
        result.scale_check = scale_note(pair.travel_px, feet, lowest=lowest)
        result.scale_from = (SCALE_FROM_FEET if feet.applied else
                             SCALE_KEPT if lowest else SCALE_NONE)
        result.timings_s["prepare"] += feet_s  # the unpainted match is part of its work
        return result

    def _feet_contact(self, pair: StereoPair) -> tuple[ContactCorrection, bool]:
        """The belt contact of the objects' textured pixels, matched unpainted over the
        disparities from the deepest the objects' travel can put the belt to the height
        limit (see :mod:`motionstereo.pipeline.feet_scale`).

        Returns:
            ``(the contact, whether the keypoints lie on the lowest textured parts)``: a
            contact not applied, with textured parts standing clearly above the travel
            (:func:`~motionstereo.pipeline.feet_scale.stands_above`), says the keypoints lie
            on marks of the belt or on objects within ``FEET_MIN_CORRECTION_PX`` of it.
        """
        cfg = self.config
        setup = self._pair_setup(pair, "colour", contact_margin=self._widest_contact_margin())
        setup = replace(setup, paint=False, segmented=~self.outside)
        prepared, offset, min_d, num_d = self._prepared_for_match(pair, setup, None, None)
        residual, confidence, validity = self._match_visible(
            prepared, min_d, num_d, plain_belt=setup.mode == "colour")
        disparity, _ = self._without_unseen(residual, confidence, validity, prepared, offset,
                                            geometric=False)
        heights = disparity_to_height(disparity, self.camera, baseline_mm=setup.baseline_mm)
        measured = ((validity & vbits.VALID) > 0) & ((validity & vbits.FILLED) == 0)
        # on the belt only: beyond it the static surroundings' texture (and the belt's edges,
        # along the travel) match at any disparity
        on_belt = ~self._not_belt
        objects = textured_pixels(pair.left.image, on_belt) & on_belt & measured
        contact = belt_contact_travel(heights, objects, setup.travel,
                                      self.camera.belt_distance_mm,
                                      percentile=cfg.belt_contact_percentile)
        if contact.applied and self._floor_cut_off(setup, contact, offset + min_d):
            return replace(contact, travel_px=setup.travel, applied=False,
                           reason=f"the objects' floor ({contact.floor_height_mm:+.0f} mm) "
                           "lies at the bottom of the heights searched"), False
        lowest = stands_above(disparity, objects, setup.travel)
        if contact.applied and setup.travel - contact.travel_px < FEET_MIN_CORRECTION_PX:
            return replace(contact, travel_px=setup.travel, applied=False,
                           reason=f"the objects' floor ({contact.floor_height_mm:+.0f} mm) "
                           f"lies {setup.travel - contact.travel_px:.2f} px below the "
                           f"measured travel, less than {FEET_MIN_CORRECTION_PX:g} px: at this "
                           "resolution the matcher's noise, not the objects' feet"), lowest
        if contact.applied and contact.floor_height_mm > -2 * contact.floor_sigma_mm:
            # the lowest textured parts move (nearly) at the keypoints' travel: nothing
            # lower shows where the objects meet the belt
            return replace(contact, travel_px=setup.travel, applied=False,
                           reason=f"the objects' floor reads {contact.floor_height_mm:+.1f} "
                           f"+- {contact.floor_sigma_mm:.1f} mm, not clearly below the "
                           "travel's: no part of them is seen meeting the belt"), lowest
        return contact, lowest and not contact.applied

    def pair_foreground_mode(self, pair: StereoPair) -> str:
        """``"geometry"`` or ``"colour"``: how the objects of ``pair`` are found.

        ``auto`` re-checks every pair: geometry when both of its frames showed a textured
        belt (:func:`~motionstereo.pipeline.foreground.belt_is_textured`), or when the
        belt's texture repeats from one frame to the other at the travel
        (:func:`~motionstereo.pipeline.foreground.texture_and_noise_dn`: a dark, noisy
        clip of a textured belt, whose local spread reads plain); else colour. The pairs
        decided by the second test are counted in :attr:`noisy_textured_pairs`.
        """
        mode = self.config.foreground
        if mode != "auto":
            return mode
        seen = self._frames
        frames = (pair.right.index - self._frame0, pair.left.index - self._frame0)
        if all(0 <= i < len(seen) and belt_is_textured(seen.texture_dn(i)) for i in frames):
            return "geometry"
        shift = round(pair.travel_px)
        belt = ~pair.left.foreground & ~self._not_belt & ~shift_right_image(
            pair.right.foreground.astype(np.uint8), shift).astype(bool)
        texture_noise = texture_and_noise_dn(pair.left.image, pair.right.image, pair.travel_px,
                                             belt)
        if texture_noise[0] >= REPEATING_TEXTURE_MIN_DN:
            self._noisy_textured[(pair.left.index, pair.right.index)] = texture_noise
            return "geometry"
        return "colour"

    def _match_or_keep(self, index: int, pair: StereoPair | KeptPair) -> PairResult | KeptPair:
        """:meth:`match_pair`, or a kept pair as it is."""
        if isinstance(pair, KeptPair):
            return pair
        result = self.match_pair(index, pair)
        if self._fields is None:
            return result
        return self._matched_again(result)

    def _matched_again(self, result: PairResult) -> PairResult:
        """An interlaced pair matched again with its frames woven at their own heights
        (:meth:`_rewoven`, from the first match's disparities); the result as it was where
        the frames were not woven. Its timings hold both matches and the weave."""
        t0 = time.perf_counter()
        pair = self._rewoven(result.pair, result.disparity_px)
        if pair is None:
            return result
        weave_s = time.perf_counter() - t0
        again = self.match_pair(result.index, pair)
        for stage, seconds in result.timings_s.items():
            again.timings_s[stage] = again.timings_s.get(stage, 0.0) + seconds
        again.timings_s["prepare"] += weave_s
        return again

    def match_pair(self, index: int, pair: StereoPair, *, mode: str | None = None,
                   contact_margin: float | None = None) -> PairResult:
        """Pre-process, match and reproject one pair; find its objects.

        With the geometric foreground the pair is matched without painting and its objects
        are what stands above the belt (refined by the segmenter); with the colour foreground
        the belt is painted where the segmenter calls it belt *and* it moves like the belt,
        and the heights of what did not move like the belt decide whether it is an object.
        Either way every pixel outside the objects is belt, at exactly the travel. In
        ``auto``, a pair on a textured belt whose segmenter saw every object its heights show
        is then matched the colour way (its painted match keeps thin low parts, such as fish
        tails, that an unpainted match smooths into the belt); one where the segmenter missed
        an object keeps the geometric foreground.

        With the belt-contact correction the disparities are searched down to
        ``contact_margin`` x Z_b below the belt (default ``_CONTACT_MARGIN``); a pair whose
        objects' floor lies at the bottom of that search (cut off: tall objects on a plain
        belt) is matched again with the widest margin the objects' heights allow. A pair
        whose travel came from keypoints off a plain belt's texture (objects the segmenter
        missed) is scaled by the objects' feet first (:meth:`_match_scaled_by_feet`).
        """
        if mode is None and self.config.belt_contact != "off" \
                and self._travel_on_missed_objects(pair):
            return self._match_scaled_by_feet(index, pair)
        t0 = time.perf_counter()
        setup = self._pair_setup(pair, mode or self.pair_foreground_mode(pair),
                                 contact_margin=contact_margin)
        candidates = coarse = low_broad = below = unpainted_belt = None
        if setup.geometric:
            candidates, coarse, low_broad, saw_all, below, unpainted_belt = \
                self._height_candidates(pair, setup)
            if saw_all:
                # the segmenter saw every object the heights show: its painted match keeps
                # thin low parts (tails) that an unpainted match smooths into the belt
                # the check's coarse match and residual shift are part of this pair's work
                check_s = time.perf_counter() - t0
                checked_result = self.match_pair(index, pair, mode="colour+checked",
                                                 contact_margin=contact_margin)
                checked_result.timings_s["prepare"] += check_s
                return replace(checked_result, **_belt_fields(unpainted_belt))
        # (a pair the heights checked needs no test of what moves like the belt)
        unpainted = (self._moving_on_their_own(pair, setup.segmented)
                     & ~setup.static_over_belt if setup.paint and not setup.checked else None)
        prepared, offset, min_d, num_d = self._prepared_for_match(pair, setup, candidates,
                                                                  unpainted)
        t1 = time.perf_counter()
        residual, confidence, validity = self._match_visible(
            prepared, min_d, num_d, plain_belt=setup.mode == "colour")
        t2 = time.perf_counter()
        disparity, right_has_data = self._without_unseen(residual, confidence, validity,
                                                         prepared, offset,
                                                         geometric=setup.geometric)
        unobserved = self._without_static(setup, disparity, confidence, validity)
        # the match beyond the belt, kept for the objects' parts there at the contact's scale
        kept = ((disparity.copy(), confidence.copy(), validity.copy())
                if setup.use_contact and self.off_belt.any() else None)
        foreground, check, margin = self._pair_objects(setup, disparity, validity, candidates,
                                                       coarse, low_broad, unpainted)
        if setup.geometric and self._checks_phantoms(pair):
            foreground, check = self._without_phantoms(pair, setup, disparity, foreground,
                                                       check)
        foreground = self._bridged_static(setup, disparity, confidence, validity, foreground,
                                          unobserved)
        foreground, near_static = self._without_objects_of_static(
            setup, disparity, confidence, validity, foreground, unobserved)
        below_mm2 = self._blank_below_belt(below, disparity, confidence, validity, unobserved)
        if below_mm2:
            foreground &= ~below
        # the heights stay the match's wherever the objects were (belt at the travel only
        # beyond them): a rim proven belt leaves the outline, not the height map
        belt = self._belt_at_travel(setup, disparity, confidence, validity, foreground,
                                    right_has_data, reach_px=min_d + num_d,
                                    unobserved=unobserved)
        if setup.geometric or setup.checked:  # a textured belt: its rims can be proven belt
            foreground = self._outlines_at_belt(pair, setup.travel, disparity, foreground,
                                                margin)
        self._without_surroundings(disparity, confidence, validity, foreground)
        recon, contact, baseline_mm = self._reprojected(setup, disparity, validity, foreground,
                                                        belt)
        if kept is not None and contact is not None and contact.applied:
            foreground, recon = self._parts_off_belt_rescaled(setup, kept, foreground,
                                                              (disparity, confidence, validity),
                                                              baseline_mm, recon, margin)
        self._cut_at_ends_to_cores(validity, foreground, margin)
        t3 = time.perf_counter()
        if contact_margin is None and self._floor_cut_off(setup, contact, offset + min_d):
            wider = self.match_pair(index, pair, mode=setup.mode,
                                    contact_margin=self._widest_contact_margin())
            wider.timings_s["prepare"] += t3 - t0  # the first match is part of its work
            return wider
        return PairResult(
            index=index, pair=pair, baseline_mm=baseline_mm, belt_contact=contact,
            disparity_px=disparity.astype(np.float32), confidence=confidence,
            validity=validity, reconstruction=recon,
            foreground=foreground, colour_bgr=pair.left.image,
            timings_s={"prepare": t1 - t0, "match": t2 - t1, "reproject": t3 - t2},
            foreground_mode="geometry+colour" if setup.checked else setup.mode, check=check,
            margin_px=margin, static_objects_dropped=near_static, below_belt_mm2=below_mm2,
            **_belt_fields(unpainted_belt),
        )

    def _floor_cut_off(self, setup: _PairSetup, contact: ContactCorrection | None,
                       bottom_px: float) -> bool:
        """Whether the belt-contact floor of a pair lies at the bottom of the disparities
        searched, ``bottom_px`` (the belt the objects stand on may lie below it)."""
        if contact is None or not np.isfinite(contact.floor_height_mm) \
                or contact.floor_height_mm >= 0:
            return False
        z_b = self.camera.belt_distance_mm
        floor_px = setup.travel * z_b / (z_b - contact.floor_height_mm)
        return bool(floor_px < bottom_px + _FLOOR_AT_BOTTOM_PX)

    def _widest_contact_margin(self) -> float:
        """The depth below the belt (a fraction of Z_b) that the objects' travel can put
        the belt at: objects up to ``max_height_mm`` move at most ``Z_b / (Z_b - h_max)``
        times faster than the belt, so the belt reads down to ``-h_max Z_b / (Z_b - h_max)``
        (at least ``_CONTACT_MARGIN``; at most 1, i.e. -Z_b: ``h_max`` counts up to
        ``Z_b / 2``)."""
        z_b = self.camera.belt_distance_mm
        h_max = min(float(self.config.max_height_mm), 0.5 * z_b)
        return max(_CONTACT_MARGIN, h_max / (z_b - h_max))

    def _pair_setup(self, pair: StereoPair, mode: str, *,
                    contact_margin: float | None = None) -> _PairSetup:
        """What :meth:`match_pair` decides about ``pair`` before matching it in ``mode``
        (the belt texture made for its size if not yet); ``contact_margin``: how far below
        the belt the disparities are searched with the belt-contact correction (a fraction
        of Z_b; default ``_CONTACT_MARGIN``)."""
        cfg = self.config
        travel = pair.travel_px
        geometric = mode == "geometry"
        # the static surroundings beyond the belt are painted like the belt (their noise
        # would otherwise run along the matcher's paths into the belt beside them)
        static_off_belt, still_off_belt = self._static_off_belt(pair)
        static_content, static_over_belt = self._static_over_belt(pair)
        segmented = pair.left.foreground & ~self._not_belt & ~static_over_belt
        with self._texture_lock:
            if self._texture is None or self._texture.shape != pair.left.image.shape:
                self._texture = _room_texture(pair.left.image.shape, self._belt_box[1])
        baseline_mm = travel / self.px_per_mm
        use_contact = cfg.belt_contact == "always" or (
            cfg.belt_contact == "auto" and self._travel_from_objects(pair))
        z_belt = self.camera.belt_distance_mm
        margin = _CONTACT_MARGIN if contact_margin is None else contact_margin
        min_height = cfg.min_height_mm - (margin * z_belt if use_contact else 0.0)
        d_lo = float(height_to_disparity(min_height, self.camera, baseline_mm=baseline_mm))
        d_hi = float(height_to_disparity(cfg.max_height_mm, self.camera, baseline_mm=baseline_mm))
        return _PairSetup(travel=travel, mode=mode, geometric=geometric,
                          paint=cfg.paint_belt and not geometric,
                          checked=mode == "colour+checked", segmented=segmented,
                          static_off_belt=static_off_belt, still_off_belt=still_off_belt,
                          static_over_belt=static_over_belt,
                          static_content=static_content, baseline_mm=baseline_mm,
                          use_contact=use_contact, d_lo_px=d_lo, d_hi_px=d_hi)

    def _height_candidates(self, pair: StereoPair, setup: _PairSetup
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, bool,
                                      np.ndarray, UnpaintedBelt | None]:
        """The geometric foreground's coarse candidates (:meth:`_candidates`), whether the
        pair is to be matched the colour way instead (``auto``: the segmenter saw every object
        the coarse heights show), what reads below the belt (:meth:`_below_belt`; a pair
        with such a region stays geometric) and the belt as the residual shift reads it
        (:meth:`_unpainted_belt`).

        Returns:
            ``(candidates, coarse objects, low broad objects, segmenter saw them all,
            below the belt, the belt as the residual shift read it or None)``.
        """
        cfg = self.config
        travel = setup.travel
        static = setup.static_off_belt | setup.static_over_belt
        candidates, coarse, low_broad, coarse_mm, unpainted_belt = self._candidates(
            pair, setup.d_lo_px - travel, setup.d_hi_px - travel, static)
        below = (self._below_belt(coarse_mm, travel, static) if not setup.use_contact
                 else np.zeros(candidates.shape, bool))
        _, coarse_check = refine_with_segmenter(coarse & ~self.off_belt, setup.segmented,
                                                margin_px=self.segmenter_margin_px,
                                                min_missed_px=self._min_object_px)
        saw_all = bool(cfg.foreground == "auto" and cfg.paint_belt and setup.segmented.any()
                       and coarse_check.missed_objects == 0)
        if saw_all:
            saw_all = tops_beyond_mask(coarse & ~self.off_belt, coarse_mm, setup.segmented,
                                       px_per_mm=self.px_per_mm,
                                       min_height_mm=cfg.foreground_thresholds.grow_mm,
                                       height_step_px=2) == 0
        return candidates, coarse, low_broad, saw_all and not below.any(), below, unpainted_belt

    def _below_belt(self, coarse_mm: np.ndarray, travel: float, static: np.ndarray
                    ) -> np.ndarray:
        """``(H, W)`` bool: the broad regions whose coarse heights read below the belt.

        Nothing resting on the belt reads below it. Such a region moved against the belt
        between the frames: an object that slid back over it (a vessel's roll; one that
        slides *with* the belt reads too high, like a taller object at rest, and only its
        contact with the belt, where visible, shows it), or the belt sags under a load, or
        its plane is wrong. Found like objects, on the heights turned upside down
        (:data:`_BELOW_BELT_THRESHOLDS`), on the belt only.

        Args:
            coarse_mm: the half-resolution heights of :meth:`_candidates`, mm.
            travel: the pair's travel, px.
            static: ``(H, W)`` bool static content (never counted).
        """
        size = coarse_mm.shape[::-1]
        half, _ = geometric_foreground(-coarse_mm, self._inside_half(size),
                                       px_per_mm=self.px_per_mm / 2,
                                       thresholds=_BELOW_BELT_THRESHOLDS)
        below = np.zeros(static.shape, bool)
        if not half.any():
            return below
        # what moved against the belt reads coherently low (a pyramid sliding back: its
        # coarse heights' 10th to 90th percentile span 11-15 mm); an object taller than the
        # heights searched matches anywhere in the search, below the belt too, and those
        # regions span 28-75 mm (a 260 mm cylinder under a 200 mm limit): such an object is
        # said so by at_height_limit, not taken for something below the belt
        n, regions = cv2.connectedComponents(half.astype(np.uint8), connectivity=8)
        coherent = np.zeros(n, bool)
        for k in range(1, n):
            values = coarse_mm[(regions == k) & np.isfinite(coarse_mm)]
            if values.size:
                p10, p90 = np.percentile(values, [10, 90])
                coherent[k] = p90 - p10 <= _BELOW_BELT_MAX_SPREAD_MM
        half = coherent[regions]
        if not half.any():
            return below
        below[: 2 * size[1], : 2 * size[0]] = cv2.resize(
            half.astype(np.uint8), (2 * size[0], 2 * size[1]),
            interpolation=cv2.INTER_NEAREST).astype(bool)
        # on the belt only: beyond its edges (the room for tall objects) the static
        # surroundings a tall top uncovers read at no travel, far "below" it
        return below & self._coarse_usable(math.ceil(travel)) & ~static & ~self._not_belt

    def _prepared_for_match(self, pair: StereoPair, setup: _PairSetup,
                            candidates: np.ndarray | None, unpainted: np.ndarray | None
                            ) -> tuple[Any, float, int, int]:
        """The part of the pair to match, prepared (:func:`prepare_pair`; None: nothing to
        match), and its disparity search.

        Returns:
            ``(prepared pair or None, disparity offset px, min_d, num_d)``: the matched
            residual plus the offset is the disparity.
        """
        cfg = self.config
        travel, geometric, paint = setup.travel, setup.geometric, setup.paint
        # the right (earlier) frame is shifted by the travel's integer part, or by the exact
        # travel (geometry: the belt at a residual of exactly 0)
        shift_px = math.floor(travel)
        offset = float(travel) if geometric else float(shift_px)
        min_d = math.floor(setup.d_lo_px - offset) - 1
        num_d = max(4, math.ceil(setup.d_hi_px - offset) + 2 - min_d)
        to_match = (setup.segmented if unpainted is None
                    else setup.segmented | (unpainted & ~self.outside))
        crop = paint
        if geometric:
            assert candidates is not None
            to_match, crop = candidates, True
        to_match = to_match | self._room_near(to_match)
        # only the part that is matched is prepared (the same pixels as preparing the whole)
        box = self._match_box(to_match, shift_px, min_d, num_d, crop_to_objects=crop)
        if box is None:
            return None, offset, min_d, num_d
        static = setup.static_off_belt | setup.static_over_belt
        prepared = prepare_pair(pair.left.image, pair.right.image,
                                pair.left.foreground & ~static,
                                pair.right.foreground & ~static, travel,
                                paint_belt=paint, texture=self._texture,
                                never_paint=self._not_painted(unpainted, shift_px),
                                subpixel=geometric, window=box)
        if geometric and cfg.paint_belt:
            assert candidates is not None
            prepared = _paint_proven_belt(prepared, candidates, self._texture,
                                          reach_px=min_d + num_d)
        if setup.static_content.any():
            prepared = _with_static_flattened(prepared, setup.static_content, travel)
        return prepared, offset, min_d, num_d

    def _not_painted(self, unpainted: np.ndarray | None, shift_px: int) -> np.ndarray | None:
        """What :func:`~motionstereo.pipeline.preprocess.prepare_pair` paints in neither
        frame: ``unpainted`` and, with room beyond the belt ROI's ends, the pixels there and
        those whose counterpart (the earlier frame shifted by ``shift_px``) lies there: no
        segmenter tells the belt there from the objects, so it is never painted, nor is what
        it is matched with (a painted belt pixel met the real belt there: on lab-sd a wrong
        match 222 mm high at the pyramid's trailing foot)."""
        if not self._belt_ends.any():
            return unpainted
        ends = self._belt_ends | shift_right_image(self._belt_ends.astype(np.uint8),
                                                   shift_px).astype(bool)
        return ends if unpainted is None else ends | unpainted

    def _without_unseen(self, residual: np.ndarray, confidence: np.ndarray,
                        validity: np.ndarray, prepared: Any, offset: float, *,
                        geometric: bool) -> tuple[np.ndarray, np.ndarray]:
        """The disparity of a matched residual, without the pixels whose counterpart the
        earlier frame does not show (NaN, BORDER) and, with the geometric foreground, those
        whose counterpart lies within the window's reach of its edge (FILLED from inside);
        ``confidence`` and ``validity`` marked in place.

        Returns:
            ``(disparity px float64, the shifted earlier frame's pixels with data)``.
        """
        disparity = residual.astype(np.float64) + offset
        right_has_data = self._right_has_data(math.ceil(offset))
        # only the rows matched hold disparities (the others are NaN: never unseen)
        rows = (prepared.window[0] if prepared is not None and prepared.window is not None
                else slice(None))
        unseen = np.zeros(residual.shape, bool)
        if prepared is not None:
            unseen[rows] = without_right_counterpart(residual[rows], right_has_data[rows])
        mismatched = _unsupported_beyond_view(residual, unseen, right_has_data)
        unseen &= ~mismatched
        # (the border bit of the matcher's first columns goes too: they are not cut)
        _mark(mismatched, disparity, np.nan, confidence, 0.0, validity, vbits.MISMATCH,
              vbits.VALID | vbits.BORDER)
        _mark(unseen, disparity, np.nan, confidence, 0.0, validity, vbits.BORDER, vbits.VALID)
        if geometric:
            # a counterpart within the matching window's reach of the earlier frame's edge
            # was compared with a window partly outside it (on lab-grey such pixels read
            # 15-20 mm RMS): it takes the value of the nearest measured pixel inside, FILLED
            edge = np.zeros(residual.shape, bool)
            if prepared is not None:
                edge[rows] = without_right_counterpart(
                    residual[rows], _eroded_from_left(right_has_data[rows], _WINDOW_EDGE_PX))
            edge &= ~unseen
            _fill_from_the_right(disparity, edge, reach_px=2 * _WINDOW_EDGE_PX + 2)
            confidence[edge] = 0.0
            validity[edge] |= vbits.FILLED
        return disparity, right_has_data

    def _pair_objects(self, setup: _PairSetup, disparity: np.ndarray, validity: np.ndarray,
                      candidates: np.ndarray | None, coarse: np.ndarray | None,
                      low_broad: np.ndarray | None, unpainted: np.ndarray | None
                      ) -> tuple[np.ndarray, SegmenterCheck, int]:
        """The pair's objects: what stands above the belt refined by the segmenter
        (geometric), the segmented pixels plus what did not move like the belt and stands
        above it (colour), or the segmented pixels; with their parts off the belt.

        Returns:
            ``(foreground, segmenter check, margin px of the outlines)``.
        """
        cfg = self.config
        foreground, check, margin = setup.segmented, SegmenterCheck(), self.segmenter_margin_px
        if setup.geometric:
            assert candidates is not None and coarse is not None
            # the heights are read on the candidates only (the whole frame's took 5 ms)
            heights = np.full(disparity.shape, np.nan, np.float32)
            box = mask_box(candidates)
            if box is not None:
                heights[box] = disparity_to_height(disparity[box], self.camera,
                                                   baseline_mm=setup.baseline_mm)
            ring = candidates & ~dilated(coarse, np.ones((5, 5), np.uint8))
            noise = height_noise_mm(heights, ring) if ring.sum() > 200 else None
            found, _ = geometric_foreground(heights, candidates, px_per_mm=self.px_per_mm,
                                            thresholds=cfg.foreground_thresholds,
                                            noise_mm=noise)
            foreground, check = refine_with_segmenter(found & ~self.off_belt, setup.segmented,
                                                      margin_px=margin,
                                                      min_missed_px=self._min_object_px)
            check = replace(check, **unconfirmed_low_objects(low_broad, foreground))
            margin = 0  # the outlines are the heights', the segmenter's margin is taken off
        elif unpainted is not None and unpainted.any():
            foreground, check = self._objects_among_unpainted(
                disparity, setup.baseline_mm, setup.segmented, unpainted & ~self._not_belt)
        foreground = self._with_parts_off_belt(foreground, setup.still_off_belt, disparity,
                                               validity, setup.baseline_mm, margin)
        return foreground, check, margin

    def _checks_phantoms(self, pair: StereoPair) -> bool:
        """Whether the pair's unseen objects are tested for phantoms (``phantom_check``)."""
        mode = self.config.phantom_check
        return mode == "always" or (mode == "auto" and pair.travel_scatter_px > 0)

    def _without_phantoms(self, pair: StereoPair, setup: _PairSetup, disparity: np.ndarray,
                          foreground: np.ndarray, check: SegmenterCheck
                          ) -> tuple[np.ndarray, SegmenterCheck]:
        """The objects without the phantoms among those the segmenter did not see (and the
        broad parts of seen ones beyond its mask): heights that change with the baseline
        (:mod:`motionstereo.pipeline.phantoms`; the other baselines are those of the frames
        between the pair's, ``pair.between``), counted in the check (``phantoms_dropped``,
        ``phantom_px``; a dropped object is no longer one the segmenter missed)."""
        unseen, whole = unseen_objects(foreground, setup.segmented, min_px=self._min_object_px,
                                core_px=max(1, round(_LOW_CORE_MM * self.px_per_mm)))
        box = mask_box(unseen > 0)
        between = [f for f in pair.between if pair.travel_from(f) >= 1.0]
        if box is None or not between:
            return foreground, check
        heights = np.full(disparity.shape, np.nan, np.float32)
        heights[box] = disparity_to_height(disparity[box], self.camera,
                                           baseline_mm=setup.baseline_mm)
        verdicts = parallax_verdicts(unseen, heights, [
            self._heights_from(pair, frame, unseen > 0) for frame in between])
        dropped = [v for v in verdicts if v.phantom]
        if not dropped:
            return foreground, check
        phantom = np.isin(unseen, [v.label for v in dropped])
        px = sum(v.pixels for v in dropped)
        missed = [v for v in dropped if v.label <= whole]  # (not the parts of seen objects)
        return foreground & ~phantom, replace(
            check, missed_objects=max(check.missed_objects - len(missed), 0),
            missed_px=max(check.missed_px - sum(v.pixels for v in missed), 0),
            phantoms_dropped=len(dropped), phantom_px=px)

    def _heights_from(self, pair: StereoPair, frame: BufferedFrame, objects: np.ndarray
                      ) -> np.ndarray:
        """Heights (mm, NaN where not measured) of ``objects`` matched again, unpainted,
        with ``frame``, one of the frames between the pair's (``pair.between``; moved onto
        the later frame's rows like the pair's earlier one: :meth:`_aligned_across`)."""
        cfg = self.config
        second = self._aligned_across(replace(pair, right=frame,
                                              travel_px=pair.travel_from(frame),
                                              cross_shift_px=0.0))
        travel = second.travel_px
        baseline_mm = travel / self.px_per_mm
        d_lo = float(height_to_disparity(cfg.min_height_mm, self.camera, baseline_mm=baseline_mm))
        d_hi = float(height_to_disparity(cfg.max_height_mm, self.camera, baseline_mm=baseline_mm))
        min_d = math.floor(d_lo - travel) - 1
        num_d = max(4, math.ceil(d_hi - travel) + 2 - min_d)
        box = self._match_box(objects | self._room_near(objects), math.floor(travel), min_d,
                              num_d, crop_to_objects=True)
        heights = np.full(objects.shape, np.nan, np.float32)
        if box is None:
            return heights
        prepared = prepare_pair(second.left.image, second.right.image, second.left.foreground,
                                second.right.foreground, travel, paint_belt=False,
                                subpixel=True, window=box)
        residual, confidence, validity = self._match_visible(prepared, min_d, num_d)
        disparity, _ = self._without_unseen(residual, confidence, validity, prepared, travel,
                                            geometric=True)
        heights[box] = disparity_to_height(disparity[box], self.camera,
                                           baseline_mm=baseline_mm)
        return heights

    def _outlines_at_belt(self, pair: StereoPair, travel: float, disparity: np.ndarray,
                          foreground: np.ndarray, margin_px: int) -> np.ndarray:
        """The objects without the pixels of their rims that are belt
        (:func:`~motionstereo.pipeline.foreground.belt_consistent_rim`: the matcher's window
        fattened the objects onto them); with a segmenter's margin around the outlines, the
        rims of its cores are tested and the margin is kept around what is left. A pair whose
        belt reads plain but whose texture repeats between its frames (a dim, noisy belt:
        :meth:`pair_foreground_mode`) is tested the way sensor noise needs (``noisy``)."""
        core = foreground
        if margin_px > 0:
            core = mask_cores(foreground, margin_px)
        noisy = (pair.left.index, pair.right.index) in self._noisy_textured
        rim = belt_consistent_rim(self._grey(pair.left.image), self._grey(pair.right.image),
                                  travel, disparity, core,
                                  px_per_mm=self.px_per_mm,
                                  belt_distance_mm=self.camera.belt_distance_mm,
                                  min_piece_px=self._min_object_px,
                                  noisy=noisy) & ~self._not_belt
        if not rim.any():
            return foreground
        if margin_px <= 0:
            return foreground & ~rim
        disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin_px + 1,) * 2)
        return foreground & dilated(core & ~rim, disk)

    def _belt_at_travel(self, setup: _PairSetup, disparity: np.ndarray,
                        confidence: np.ndarray, validity: np.ndarray, foreground: np.ndarray,
                        right_has_data: np.ndarray, *, reach_px: int,
                        unobserved: np.ndarray | None = None) -> np.ndarray | None:
        """Set every belt pixel outside the objects at exactly the travel (in place), with the
        geometric foreground only the proven belt (compared with the earlier frame); never
        the ``unobserved`` pixels (static content over the belt hides it).

        Returns:
            The belt pixels set, None when the belt is matched as it is (colour, unpainted).
        """
        if not (setup.geometric or setup.paint):
            return None
        belt = ~foreground & ~self._not_belt
        if unobserved is not None:
            belt &= ~unobserved
        if setup.geometric:
            # proven belt only: a pixel whose belt match lies outside the earlier frame
            # was never compared with it, and may be an object entering the view
            # the shifted earlier frame's columns with data (a whole cubic support)
            seen = right_has_data & (np.arange(right_has_data.shape[1])
                                     >= math.ceil(setup.travel) + 1)
            seen[:, 1:] &= seen[:, :-1]  # the sub-pixel part of the travel
            seen &= ~_entering_band(foreground, seen, reach_px)
            never_compared = belt & ~seen
            _mark(never_compared, disparity, np.nan, confidence, 0.0, validity, vbits.BORDER,
                  vbits.VALID)
            belt &= seen
        # the belt is exactly at the travel
        _mark(belt, disparity, setup.travel, confidence, 1.0, validity, vbits.VALID)
        return belt

    def _without_surroundings(self, disparity: np.ndarray, confidence: np.ndarray,
                              validity: np.ndarray, foreground: np.ndarray) -> None:
        """Blank (in place) what lies outside the image, the surroundings off the belt
        (OFF_BELT) and, with ``min_confidence``, the pixels matched less confidently."""
        disparity[self.outside] = np.nan
        # off the belt only the objects' parts are measured: the rest is the surroundings
        surroundings = self.off_belt & ~foreground
        _mark(surroundings, disparity, np.nan, confidence, 0.0, validity, vbits.OFF_BELT,
              vbits.VALID)
        if self.config.min_confidence > 0:
            disparity[confidence < self.config.min_confidence] = np.nan

    def _reprojected(self, setup: _PairSetup, disparity: np.ndarray, validity: np.ndarray,
                     foreground: np.ndarray, belt: np.ndarray | None
                     ) -> tuple[Reconstruction, ContactCorrection | None, float]:
        """Reproject the disparity, the objects' low faces read as the smooth surfaces
        they are first (in place, validity bit ``SMOOTHED``:
        :mod:`motionstereo.stereo.low_faces`); with the belt-contact correction the objects'
        feet set the travel (the belt pixels ``belt`` moved to it in place) and it is
        reprojected again.
        The aligned grid is top-down, its nadir the aligned camera's principal point: the
        correction is given it and the belt (the pixels of the belt outside the objects) to
        find the faces seen at the objects' feet (:mod:`motionstereo.reconstruct.belt_contact`).

        Returns:
            ``(reconstruction, belt-contact correction or None, baseline mm)``.
        """
        cfg = self.config
        baseline_mm = setup.baseline_mm
        if setup.geometric or setup.checked:  # a textured belt: the objects' feet matched
            # the objects' low faces read as the smooth surfaces they are, where they are
            smooth_low_faces(disparity, foreground, setup.travel, self.camera.belt_distance_mm,
                             validity=validity)
        recon = reproject(disparity, self.camera, baseline_mm=baseline_mm)
        contact = None
        if setup.use_contact:
            measured = ((validity & vbits.VALID) > 0) & ((validity & vbits.FILLED) == 0)
            # the objects' feet on the belt ROI, matched with the ROI of the earlier frame (a
            # belt statistic: not beyond its ends); the belt and the nadir: faces seen
            # obliquely at the objects' feet (their heights spread evenly from the belt up)
            # have the floor extrapolated along them
            ends = self._not_painted(None, math.floor(setup.travel))
            on_roi = foreground & measured if ends is None else foreground & measured & ~ends
            contact = belt_contact_travel(
                recon.height_mm, on_roi, setup.travel,
                self.camera.belt_distance_mm, percentile=cfg.belt_contact_percentile,
                belt=~foreground & ~self._not_belt,
                nadir_px=tuple(map(float, self.camera.principal_point_px)))
            if contact.applied:
                baseline_mm = contact.travel_px / self.px_per_mm
                if belt is not None:
                    disparity[belt] = contact.travel_px
                recon = reproject(disparity, self.camera, baseline_mm=baseline_mm)
        return recon, contact, baseline_mm

    def _candidates(self, pair: StereoPair, residual_lo_px: float, residual_hi_px: float,
                    static: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                               UnpaintedBelt | None]:
        """Where objects may be: a half-resolution unpainted match of the whole pair.

        Both frames are taken to grey at half resolution and the earlier one is shifted by
        the exact travel; the heights of their match give the objects
        (:func:`geometric_foreground` at half the scale). The candidates are those grown by
        ``_CANDIDATE_MARGIN_MM`` (their low parts, which the coarse heights do not resolve)
        and a few pixels: the only part the full-resolution match needs to see unpainted.

        Args:
            pair: the stereo pair.
            residual_lo_px, residual_hi_px: disparities searched minus the travel
                (full-resolution px).
            static: ``(H, W)`` bool, static surroundings: given the same grey in both frames
                (they match at the travel, as belt, instead of as noise), never candidates.

        Returns:
            ``(H, W)`` bool candidates, the coarse objects and, of those, the broad low ones
            only the residual shift showed (:meth:`_low_broad_objects`), and the coarse
            heights (mm, float32, NaN where not matched; at half resolution: pixel
            ``(r, c)`` of the others lies in ``(r // 2, c // 2)``), and the belt as the
            residual shift read it (:meth:`_low_broad_objects`; None where not run).
        """
        travel = pair.travel_px
        h, w = pair.left.image.shape[:2]
        found = np.zeros((h, w), bool)
        size = (w // 2, h // 2)
        found_mm = np.full(size[::-1], np.nan, np.float32)
        (grey_l, left), (grey_r, right) = (self._grey_and_half(im, size)
                                           for im in (pair.left.image, pair.right.image))
        grey = [grey_l, grey_r]
        M = np.array([[1.0, 0.0, travel / 2], [0.0, 1.0, 0.0]])
        shifted = None
        if travel / 2 >= 2 and self.px_per_mm >= 1.2:
            # the residual shift (_low_broad_objects) warps the same half frame by the same
            # travel with the edge replicated: the two warps differ only in the first columns,
            # whose cubic support lies left of the frame (a strip from column 0 gives those
            # pixels exactly as the whole warp does), so the frame is warped once
            shifted = cv2.warpAffine(right, M, size, flags=cv2.INTER_CUBIC,
                                     borderMode=cv2.BORDER_REPLICATE)
            edge = min(size[0], math.ceil(travel / 2) + 3)
            halves = (left, right, shifted)
            right = shifted.copy()
            right[:, :edge] = cv2.warpAffine(halves[1], M, (edge, size[1]),
                                             flags=cv2.INTER_CUBIC,
                                             borderMode=cv2.BORDER_CONSTANT)
        else:
            halves = (left, right, None)
            right = cv2.warpAffine(right, M, size, flags=cv2.INTER_CUBIC,
                                   borderMode=cv2.BORDER_CONSTANT)
        if static.any():
            still = cv2.resize(static.astype(np.uint8), size,
                               interpolation=cv2.INTER_NEAREST).astype(bool)
            right[still] = left[still]
        lo = math.floor(residual_lo_px / 2) - 1
        num = max(4, math.ceil(residual_hi_px / 2) + 2 - lo)
        x0 = max(0, math.ceil(travel / 2) + 2 + min(lo, 0))  # no data left of it
        if size[0] - x0 < _MIN_MATCH_WIDTH_PX // 2 or size[1] < 8:
            return found, found, found, found_mm, None
        result = self._matcher(coarse=True).match(left[:, x0:], right[:, x0:],
                                                  min_disparity=lo, num_disparities=num)
        heights = disparity_to_height(travel + 2.0 * result.disparity_px.astype(np.float64),
                                      self.camera, baseline_mm=travel / self.px_per_mm)
        inside = self._inside_half(size)[:, x0:]
        coarse, _ = geometric_foreground(heights, inside, px_per_mm=self.px_per_mm / 2,
                                         thresholds=self.config.foreground_thresholds)
        half = np.zeros(size[::-1], np.uint8)
        half[:, x0:] = coarse
        found[: 2 * size[1], : 2 * size[0]] = cv2.resize(
            half, (2 * size[0], 2 * size[1]), interpolation=cv2.INTER_NEAREST).astype(bool)
        found_mm[:, x0:] = heights
        # where either frame's matching window reaches past the camera's view, the coarse
        # heights are noise (the view's edges are slanted: no column bound removes them)
        usable = self._coarse_usable(math.ceil(travel)) & ~static
        found &= usable
        # the broad low regions the coarse match missed, but not the thin slivers a coarse
        # object leaves of the region it sits in (its low rim): what survives an erosion by
        # _LOW_CORE_MM is broad, and its whole connected part of the region is kept
        broad, unpainted_belt = self._low_broad_objects(grey[0], grey[1], travel, usable, found,
                                                    halves=halves)
        low = _broad_parts(broad & ~found, max(1, round(_LOW_CORE_MM * self.px_per_mm)))
        found |= broad
        if not found.any():
            return found, found, found, found_mm, unpainted_belt
        r = round(_CANDIDATE_MARGIN_MM * self.px_per_mm) + 4
        disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        candidates = dilated(found, disk)
        return candidates & ~self.outside & ~static, found, low, found_mm, unpainted_belt

    def _grey_and_half(self, image: np.ndarray, size: tuple[int, int]
                       ) -> tuple[np.ndarray, np.ndarray]:
        """A frame in grey and that brought to ``size`` (``cv2.INTER_AREA``), kept for the
        :data:`_GREY_KEPT` frames last made: every frame is the later frame of one pair and
        the earlier one of another, as many pairs later as the pair's frames lie apart (3 on
        ``lab``: the 4 kept before missed every time, each pair adding both its frames)."""
        with self._grey_lock:
            for kept, grey, half in self._grey_cache:
                if kept is image and half.shape == size[::-1]:
                    return grey, half
        grey = self._grey(image)
        if size == (grey.shape[1] // 2, grey.shape[0] // 2) and grey.dtype == np.uint8:
            half = half_area_u8(grey)  # the same pixels, serially
        else:
            half = cv2.resize(grey, size, interpolation=cv2.INTER_AREA)
        half.flags.writeable = False  # shared by the frame's two pairs
        with self._grey_lock:
            self._grey_cache.append((image, grey, half))
            del self._grey_cache[:-_GREY_KEPT]
        return grey, half

    def _grey(self, image: np.ndarray) -> np.ndarray:
        """An aligned frame in grey (``cv2.COLOR_BGR2GRAY``; a grey frame as it is), kept
        for the :data:`_GREY_KEPT` frames last converted: the pair's stages that test grey
        levels (the coarse match, the static tests, the surroundings' background, the rim
        test) share one conversion of each frame (read-only)."""
        if image.ndim == 2:
            return image
        with self._grey_lock:
            for kept, grey in self._grey_frames:
                if kept is image:
                    return grey
        grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        grey.flags.writeable = False
        with self._grey_lock:
            self._grey_frames.append((image, grey))
            del self._grey_frames[:-_GREY_KEPT]
        return grey

    def _inside_half(self, size: tuple[int, int]) -> np.ndarray:
        """The camera's view (``~outside``) at ``size`` (nearest), kept."""
        inside = self._inside_cache
        if inside is None or inside.shape != size[::-1]:
            inside = cv2.resize((~self.outside).astype(np.uint8), size,
                                interpolation=cv2.INTER_NEAREST).astype(bool)
            inside.flags.writeable = False
            self._inside_cache = inside
        return inside

    def _static_off_belt(self, pair: StereoPair) -> tuple[np.ndarray, np.ndarray]:
        """The room's pixels beyond the belt that did not change between the pair's frames
        (:func:`_static`, taken on the bands of rows beyond the belt only, with the test's
        window of belt rows around them: the same pixels); kept for the pair's second pass
        (``colour+checked``) in the same thread.

        Returns:
            ``(static, still)``, ``(H, W)`` bool each: by the window of
            :data:`_STATIC_WINDOW_PX` (the surroundings painted like the belt) and by that of
            :data:`_MOVED_WINDOW_PX` (no part of an object beyond the belt).
        """
        cached = getattr(self._local, "static", None)
        if cached is not None and cached[0] is pair:
            return cached[1]
        static = np.zeros(self.off_belt.shape, bool)
        still = np.zeros(self.off_belt.shape, bool)
        grey_l, grey_r = self._grey(pair.left.image), self._grey(pair.right.image)
        for y0, y1 in self._off_belt_bands:
            left, right = grey_l[y0:y1], grey_r[y0:y1]
            static[y0:y1] = _static(left, right)
            still[y0:y1] = _static(left, right, window_px=_MOVED_WINDOW_PX)
        static &= self.off_belt
        # ... and those across the belt that read the surroundings' background (a band a
        # top uncovered between the frames changed, but shows the surroundings: no part of
        # the object), in regions of the smallest object's size or more (a textured top's
        # dark specks read it by chance); not on the belt's rows past its ends, where the
        # belt goes on
        shows = self._surroundings.shows_background(pair.left.index, grey_l,
                                                    self.off_belt.shape)
        still |= _without_specks(shows & ~self._belt_ends, self._min_object_px)
        still &= self.off_belt
        self._local.static = (pair, (static, still))
        return static, still

    def _static_over_belt(self, pair: StereoPair) -> tuple[np.ndarray, np.ndarray]:
        """Textured content over the belt that did not move between the pair's frames
        (:func:`~motionstereo.pipeline.static_content.static_textured`), and that with the
        belt whose counterpart in the earlier frame it hides (the content moved on by the
        travel); kept for the pair's second pass like :meth:`_static_off_belt`.

        Returns:
            ``(content, content and the belt it hides)``, ``(H, W)`` bool each.
        """
        cached = getattr(self._local, "static_over", None)
        if cached is not None and cached[0] is pair:
            return cached[1]
        content = static_textured(self._grey(pair.left.image), self._grey(pair.right.image),
                                  pair.travel_px,
                                  region=~self._not_belt)
        hidden = content | (_moved_on(content, pair.travel_px) & ~self._not_belt)
        self._local.static_over = (pair, (content, hidden))
        return content, hidden

    def _without_static(self, setup: _PairSetup, disparity: np.ndarray,
                        confidence: np.ndarray, validity: np.ndarray) -> np.ndarray:
        """Blank (in place) the static content over the belt: NaN, ``STATIC``, not valid.

        Returns:
            ``(H, W)`` bool, the pixels blanked.
        """
        static = setup.static_over_belt
        if static.any():
            _mark(static, disparity, np.nan, confidence, 0.0, validity, vbits.STATIC,
                  vbits.VALID)
        return static.copy()

    def _bridged_static(self, setup: _PairSetup, disparity: np.ndarray,
                        confidence: np.ndarray, validity: np.ndarray, foreground: np.ndarray,
                        unobserved: np.ndarray) -> np.ndarray:
        """The objects with the thin bands of static content across them bridged
        (:func:`~motionstereo.pipeline.static_content.bridge_static_gaps`: their disparity
        interpolated, ``FILLED``), so that a line of text over an object neither splits it
        nor cuts it short; broader static regions stay unmeasured (an object reaching one
        is not seen whole)."""
        if not unobserved.any() or not foreground.any():
            return foreground
        max_gap = max(2, round(_STATIC_BRIDGE_MM * self.px_per_mm))
        bridged = bridge_static_gaps(disparity, unobserved, foreground, max_gap_px=max_gap)
        if not bridged.any():
            return foreground
        confidence[bridged] = 0.0
        validity[bridged] |= vbits.VALID | vbits.FILLED
        unobserved &= ~bridged
        return foreground | bridged

    def _blank_below_belt(self, below: np.ndarray | None, disparity: np.ndarray,
                          confidence: np.ndarray, validity: np.ndarray,
                          unobserved: np.ndarray) -> float:
        """Blank (in place) what reads below the belt (:meth:`_below_belt`): NaN,
        ``BELOW_BELT``, not valid, ``unobserved`` (not made belt at the travel, where it
        would vanish into the belt); returns its area, mm² on the belt plane."""
        if below is None or not below.any():
            return 0.0
        disparity[below] = np.nan
        confidence[below] = 0.0
        validity[below] = (validity[below] | vbits.BELOW_BELT) & ~vbits.VALID
        unobserved |= below
        return round(float(np.count_nonzero(below)) / self.px_per_mm ** 2, 1)

    def _without_objects_of_static(self, setup: _PairSetup, disparity: np.ndarray,
                                   confidence: np.ndarray, validity: np.ndarray,
                                   foreground: np.ndarray, unobserved: np.ndarray
                                   ) -> tuple[np.ndarray, int]:
        """The objects without those that touch static content over the belt and lie
        wholly within a travel and ``_STATIC_NEAR_MARGIN_PX`` of it along the rows, and
        within that margin across them, on the belt, and how many were dropped; their
        pixels are blanked (in place) and marked ``STATIC`` and ``unobserved``, like the
        content.

        Such an "object" is what the static test left of the content (the plain inside of a
        smooth bar, a stretch of its edge) or the belt beside it, whose counterpart in the
        earlier frame the content hides: its match is noise, and it read as objects at the
        height limit. A real object that shows only there in a pair is hidden in that pair.
        """
        static = setup.static_over_belt
        if not static.any() or not foreground.any():
            return foreground, 0
        # along the rows (the travel) a travel and the margin, across them the margin only:
        # an object crossed by a line of text reaches beyond it across the rows
        reach = (2 * _STATIC_NEAR_MARGIN_PX + 1,
                 2 * (math.ceil(setup.travel) + _STATIC_NEAR_MARGIN_PX) + 1)
        near = cv2.dilate(static.astype(np.uint8), np.ones(reach, np.uint8)).astype(bool)
        touching = cv2.dilate(static.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        n, labels = cv2.connectedComponents(foreground.astype(np.uint8), connectivity=8)
        if n <= 1:
            return foreground, 0
        # (on the belt: an object's parts beyond it join it through the belt)
        far = np.bincount(labels[foreground & ~near & ~self._not_belt], minlength=n) > 0
        touches = np.bincount(labels[foreground & touching], minlength=n) > 0
        drop = touches & ~far
        drop[0] = False
        if not drop.any():
            return foreground, 0
        hidden = drop[labels]
        disparity[hidden] = np.nan
        confidence[hidden] = 0.0
        validity[hidden] = (validity[hidden] | vbits.STATIC) & ~vbits.VALID
        unobserved |= hidden
        return foreground & ~hidden, int(np.count_nonzero(drop))

    def _right_has_data(self, shift_px: int) -> np.ndarray:
        """The camera's view in the earlier frame shifted by ``shift_px``, kept per shift."""
        cache = self._usable_cache
        key = ("right", shift_px)
        seen = cache.get(key)
        if seen is None:
            seen = shift_right_image((~self.outside).astype(np.uint8), shift_px).astype(bool)
            seen.flags.writeable = False
            if len(cache) >= 16:
                cache.clear()
            cache[key] = seen
        return seen

    def _coarse_usable(self, shift_px: int) -> np.ndarray:
        """Pixels whose coarse matching window lies inside the camera's view in both frames
        (the earlier one shifted by ``shift_px``), kept per shift: it depends on nothing else."""
        cache = self._usable_cache
        usable = cache.get(shift_px)
        if usable is None:
            seen = (~self.outside).astype(np.uint8)
            seen &= shift_right_image(seen, shift_px)
            usable = cv2.erode(seen, np.ones((2 * _COARSE_EDGE_PX + 1,) * 2, np.uint8)
                               ).astype(bool)
            usable.flags.writeable = False
            if len(cache) >= 16:
                cache.clear()
            cache[shift_px] = usable
        return usable

    def _low_broad_objects(self, left: np.ndarray, right: np.ndarray, travel: float,
                           region: np.ndarray, objects: np.ndarray, *,
                           halves: tuple[np.ndarray, ...] | None = None
                           ) -> tuple[np.ndarray, UnpaintedBelt]:
        """Broad objects too low for the coarse match (a 6 mm sheet reads 0.33 px of parallax
        at 640x360, under its half-resolution precision): the residual shift of the earlier
        frame, shifted by the exact travel
        (:func:`~motionstereo.pipeline.foreground.residual_shift_px`), as heights; only broad
        low seeds count (``low_seed_mm`` over ``low_seed_area_mm2``). Above 1.2 px/mm it
        runs at half resolution (the parallax of a low object is then still a third of a
        pixel at 6 mm), at a quarter of the cost. The height noise that raises the low seed is
        taken on the belt away from the ``objects`` the coarse match found: the residual shift
        is meaningless on a tall object (far beyond a pixel), and a tall object filling more of
        the view must not raise the threshold a low one is held to.

        ``halves``: ``(left, right, shifted)``, the two frames already brought to half size
        (``cv2.INTER_AREA``) as the coarse match made them, and the right one shifted by the
        travel (edge replicated) or None, so they are not made twice.

        Returns:
            ``(H, W)`` bool, the broad low objects, and the belt as the same heights read it
            (:class:`UnpaintedBelt`: its surface, :func:`belt_surface_cells` on the belt away
            from the ``objects``, where the residual shift has no pixel-locking and the coarse
            match's sub-pixel steps read a 12 mm crown as 5 mm; and their spread there)."""
        scale = 0.5 if self.px_per_mm >= 1.2 else 1.0
        h, w = left.shape
        shifted = None
        if scale != 1.0:
            size = (w // 2, h // 2)
            if halves is None:
                halves = (*(cv2.resize(g, size, interpolation=cv2.INTER_AREA)
                            for g in (left, right)), None)
            left, right, shifted = halves
            small = cv2.resize(region.astype(np.uint8), size,
                               interpolation=cv2.INTER_NEAREST).astype(bool)
        else:
            size, small = (w, h), region
        if shifted is None:
            M = np.array([[1.0, 0.0, travel * scale], [0.0, 1.0, 0.0]])
            shifted = cv2.warpAffine(right, M, size, flags=cv2.INTER_CUBIC,
                                     borderMode=cv2.BORDER_REPLICATE)
        dx = residual_shift_px(left, shifted, iterations=2).astype(np.float64) / scale
        heights = disparity_to_height(travel + dx, self.camera,
                                      baseline_mm=travel / self.px_per_mm)
        near = dilated(objects, np.ones((2 * _COARSE_EDGE_PX + 1,) * 2, np.uint8)
                       ).astype(np.uint8)
        if scale != 1.0:
            near = cv2.resize(near, size, interpolation=cv2.INTER_NEAREST)
        heights = heights.astype(np.float32)
        # the same filtered heights the objects are found on (made once)
        filtered = region_heights_median(heights, small)
        noise = height_noise_mm(filtered, small & ~near.astype(bool))
        low_only = replace(self.config.foreground_thresholds, seed_mm=np.inf)
        found, _ = geometric_foreground(heights, small, px_per_mm=self.px_per_mm * scale,
                                        thresholds=low_only, noise_mm=noise,
                                        filtered_mm=filtered)
        belt = self._unpainted_belt(heights, small, objects, scale, travel)
        if scale == 1.0:
            return found, belt
        full = np.zeros((h, w), bool)
        full[: 2 * size[1], : 2 * size[0]] = cv2.resize(
            found.astype(np.uint8), (2 * size[0], 2 * size[1]),
            interpolation=cv2.INTER_NEAREST).astype(bool)
        return full & region, belt

    def _unpainted_belt(self, heights: np.ndarray, region: np.ndarray, objects: np.ndarray,
                        scale: float, travel: float) -> UnpaintedBelt:
        """The belt as the heights at ``scale`` times the aligned grid read it, over the
        ``region`` (at that scale) on the belt, away from the ``objects`` (full resolution)
        by their candidates' margin and a coarse window: its height per cell
        (:func:`belt_surface_cells`) and the spread about them, as disparity at the
        ``travel`` (:func:`belt_spread_about_cells_mm`)."""
        size = heights.shape[::-1]
        r = round((_CANDIDATE_MARGIN_MM * self.px_per_mm + _COARSE_EDGE_PX) * scale)
        square = np.ones((2 * r + 1, 2 * r + 1), np.uint8)  # separable: cheap
        near = (objects | self._not_belt).astype(np.uint8)
        if scale != 1.0:
            near = cv2.resize(near, size, interpolation=cv2.INTER_NEAREST)
        belt = region & (cv2.dilate(near, square) == 0)
        side_px = cell_px(self.px_per_mm, scale)
        cells = belt_surface_cells(heights, belt, side_px=side_px)
        spread_mm = belt_spread_about_cells_mm(heights, belt, cells, side_px=side_px)
        return UnpaintedBelt(cells, spread_mm * travel / self.camera.belt_distance_mm)

    def _room_near(self, objects: np.ndarray) -> np.ndarray:
        """The off-belt pixels where the tall parts of the belt's objects can show: their box
        lifted to the maximum height (spread about the nadir by ``Z_b / (Z_b - h)``), where
        it leaves the belt (nothing for objects whose lifted box stays on it)."""
        near = objects & ~self.off_belt
        if not self.off_belt.any() or not near.any():
            return np.zeros_like(objects)
        rows = np.flatnonzero(near.any(1))
        cols = np.flatnonzero(near.any(0))
        z_b = self.camera.belt_distance_mm
        scale = z_b / max(z_b - self.config.max_height_mm, 1e-6)
        cx, cy = self.camera.principal_point_px
        us = cx + (np.array([cols[0], cols[-1] + 1]) - cx) * scale
        vs = cy + (np.array([rows[0], rows[-1] + 1]) - cy) * scale
        u0, u1 = min(cols[0], math.floor(us.min())), max(cols[-1] + 1, math.ceil(us.max()))
        v0, v1 = min(rows[0], math.floor(vs.min())), max(rows[-1] + 1, math.ceil(vs.max()))
        box = np.zeros_like(objects)
        box[max(0, v0 - 2): max(0, v1 + 2), max(0, u0 - 2): max(0, u1 + 2)] = True
        return box & self.off_belt

    def _with_parts_off_belt(self, foreground: np.ndarray, static: np.ndarray,
                             disparity: np.ndarray, validity: np.ndarray, baseline_mm: float,
                             margin_px: int) -> np.ndarray:
        """The objects on the belt with their parts that show beyond it (a tall object's top
        under an oblique camera).

        An off-belt pixel is such a part when four things hold: it stands above the belt,
        measured (not filled); it moved between the two frames (the surroundings are static:
        their matches are noise; ``static`` is the finer test of
        :meth:`_static_off_belt`, whose window stays out of the plain surroundings past a
        moving top's edge); and the point its height puts it at lies over the object
        (a point of an object, followed down towards the nadir by ``Z_b / (Z_b - h)``, lands
        on the object's footprint, and the camera sees the object wherever its footprint
        is). It must also join an object on the belt. Off-belt pixels that fail are the
        surroundings: no height, :data:`~motionstereo.stereo.result.OFF_BELT`. ``margin_px``
        is the margin of belt around the objects' outlines (:meth:`_mark_cut_at_ends`).
        """
        on_belt = foreground & ~self.off_belt
        if not self.off_belt.any() or not on_belt.any():
            return on_belt
        # heights on the rows beyond the belt only (the rest is never looked at)
        heights = np.full(disparity.shape, np.nan, np.float32)
        for y0, y1 in self._off_belt_bands:
            heights[y0:y1] = disparity_to_height(disparity[y0:y1], self.camera,
                                                 baseline_mm=baseline_mm)
        with np.errstate(invalid="ignore"):
            above = self.off_belt & (heights > self.config.foreground_grow_mm)
        above &= ((validity & vbits.VALID) > 0) & ((validity & vbits.FILLED) == 0)
        if not above.any():
            return on_belt
        above &= ~static
        # the belt position under each pixel's point: towards the nadir by Z_b / (Z_b - h)
        v, u = np.nonzero(above)
        z_b = self.camera.belt_distance_mm
        ratio = (z_b - heights[v, u]) / z_b
        cx, cy = self.camera.principal_point_px
        bx = cx + (u - cx) * ratio
        by = cy + (v - cy) * ratio
        r = round(_FOOTPRINT_TOLERANCE_MM * self.px_per_mm) + 2
        disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        over_object = dilated(on_belt, disk)
        iy = np.clip(np.round(by).astype(int), 0, over_object.shape[0] - 1)
        ix = np.clip(np.round(bx).astype(int), 0, over_object.shape[1] - 1)
        candidates = above.copy()
        above[v, u] = over_object[iy, ix]
        n, labels = cv2.connectedComponents((on_belt | above).astype(np.uint8), connectivity=8)
        joined = np.zeros(n, bool)
        joined[np.unique(labels[on_belt])] = True
        joined[0] = False
        parts = on_belt | (above & joined[labels])
        # beyond the ROI's ends the belt goes on: nothing hangs past its edge there, and what
        # stands above it but not over an object is a plain belt's mismatch (the band an
        # object left between the frames); an object the end cuts is told at the end's line
        self._mark_cut_off_belt(parts, candidates & ~above & ~self._belt_ends, validity)
        self._mark_cut_at_ends(on_belt, parts, heights, validity, margin_px)
        return parts

    def _mark_cut_at_ends(self, on_belt: np.ndarray, parts: np.ndarray, heights: np.ndarray,
                          validity: np.ndarray, margin_px: int) -> None:
        """Mark (in place, :data:`~motionstereo.stereo.result.CUT_OFF_BELT`) the pixels just
        beyond the belt ROI's ends along the belt next to an object standing there (its
        pixels at the ROI's last column above ``foreground_grow_mm``) that are neither part of
        it nor belt (matched, or filled, at most ``foreground_grow_mm`` high): the object
        goes on past the end unmeasured, so that it is not called whole. (At a box's foot
        on ``oblique-sd`` the matcher fills a few such pixels at 0 mm.)

        The object stands at the end where its core does (its outline less the margin of
        ``margin_px`` of belt around it, the end's column taken as going on past the end):
        the margin a segmenter adds is belt, and behind a tall object the belt it hid in the
        earlier frame reads at its height past the end (occluded or mismatched, filled from
        it): where only the margin of a rounded outline reached the end, ``oblique-sd``'s box
        (pairs 7-9) and cylinder (pair 22) were cut although the camera saw them whole.
        (Along a side within the margin of the end the core is not told from the margin:
        such an object is still cut.)"""
        if not self._past_ends.any():
            return
        grow = self.config.foreground_grow_mm
        core = on_belt
        if margin_px > 0:
            disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin_px + 1,) * 2)
            core = np.zeros_like(on_belt)
            core[self._belt_box] = cv2.erode(on_belt[self._belt_box].astype(np.uint8), disk,
                                             borderType=cv2.BORDER_REPLICATE).astype(bool)
        with np.errstate(invalid="ignore"):
            standing = core & (heights > grow)
            belt = ((validity & vbits.VALID) > 0) & (heights <= grow)
        beside = dilated(standing, np.ones((3, 3), np.uint8))
        cut = self._past_ends & beside & ~parts & ~belt
        validity[cut] |= vbits.CUT_OFF_BELT

    def _cut_at_ends_to_cores(self, validity: np.ndarray, foreground: np.ndarray,
                              margin_px: int) -> None:
        """Carry (in place) what is unmeasured beyond the ROI's ends next to an object (cut
        there, :meth:`_mark_cut_at_ends`, or without a counterpart in the earlier frame) over
        the objects' margin of ``margin_px`` around their outlines, marked
        :data:`~motionstereo.stereo.result.CUT_OFF_BELT`, so that it reaches the cores the
        objects are measured on (:func:`~motionstereo.segment.base.label_cores` erodes every
        outline by the margin, also the parts there, which the heights outline: on
        ``oblique-sd`` a box entering the view past the ROI's end was called whole). Off the
        belt's rows there (past an end and across the belt at once) a cut mark is carried
        only from a region of the smallest object's size or more (a part standing there
        over no object the heights found, such as a top whose foot lies past the end): a
        few pixels beside a tall top (the surroundings it uncovered between the frames, read
        near its height) are mismatches, and cut ``oblique-sd``'s cylinder in pairs 21 and
        27, which the camera saw whole."""
        if margin_px <= 0 or not self._past_ends.any():
            return
        hanging = self._ends_columns & ~self._belt_ends & ~foreground & (
            (validity & vbits.CUT_OFF_BELT) != 0)
        cut = ~foreground & (
            (self._belt_ends & ((validity & vbits.CUT_OFF_BELT) != 0))
            | (self._ends_columns & vbits.without_counterpart(validity))
            | _without_specks(hanging, self._min_object_px))
        if cut.any():
            reach = cv2.getStructuringElement(
                cv2.MORPH_ELLIPSE, (2 * margin_px + 1, 2 * margin_px + 1))
            validity[dilated(cut, reach) & foreground] |= vbits.CUT_OFF_BELT

    def _parts_off_belt_rescaled(self, setup: _PairSetup,
                                 kept: tuple[np.ndarray, np.ndarray, np.ndarray],
                                 foreground: np.ndarray,
                                 match: tuple[np.ndarray, np.ndarray, np.ndarray],
                                 baseline_mm: float, recon: Reconstruction,
                                 margin_px: int) -> tuple[np.ndarray, Reconstruction]:
        """The objects with their parts beyond the belt found again at the baseline the belt
        contact set (:meth:`_with_parts_off_belt` on the match ``kept`` before the
        surroundings were blanked), and the reconstruction with them.

        The parts were first looked for at the pair's travel; with the travel measured on
        the objects riding on a plain belt it is that of their tops (24 % long on
        oblique-sd), so a 150 mm top beyond the belt read 0-3 mm and a 220 mm one 85 mm,
        not above the belt or not over the object: the tops were cut off the objects. The
        baseline and every other pixel stay as they are; the parts found now join the
        objects (with their match: ``match`` is the pair's disparity, confidence and
        validity, changed in place), and the pixels that stand above the belt but not over
        an object are marked :data:`~motionstereo.stereo.result.CUT_OFF_BELT` where they
        join one. ``margin_px``: the margin of belt around the objects' outlines.
        """
        k_disparity, k_confidence, k_validity = kept
        disparity, confidence, validity = match
        parts = self._with_parts_off_belt(foreground & ~self.off_belt, setup.still_off_belt,
                                          k_disparity, k_validity, baseline_mm, margin_px)
        new = parts & ~foreground
        # beyond the ROI's ends the match at this baseline decides what is cut
        validity[self._past_ends & ~foreground] &= ~vbits.CUT_OFF_BELT
        cut = ((k_validity & vbits.CUT_OFF_BELT) != 0) & ~foreground & ~new
        validity[cut] |= vbits.CUT_OFF_BELT
        if not new.any():
            return foreground, recon
        disparity[new] = k_disparity[new]
        confidence[new] = k_confidence[new]
        validity[new] = k_validity[new]
        return foreground | new, reproject(disparity, self.camera, baseline_mm=baseline_mm)

    @staticmethod
    def _mark_cut_off_belt(objects: np.ndarray, rejected: np.ndarray, validity: np.ndarray
                           ) -> None:
        """Mark (in place, :data:`~motionstereo.stereo.result.CUT_OFF_BELT`) the off-belt
        pixels that stand above the belt and moved but whose points do not lie over an
        object, where they join one: a part hanging past the belt's edge, left unmeasured,
        so that the object is not called whole."""
        if not rejected.any():
            return
        n, labels = cv2.connectedComponents((objects | rejected).astype(np.uint8),
                                            connectivity=8)
        joined = np.zeros(n, bool)
        joined[np.unique(labels[objects])] = True
        joined[0] = False
        cut = rejected & joined[labels]
        validity[cut] |= vbits.CUT_OFF_BELT

    @property
    def _min_object_px(self) -> int:
        """The smallest object the heights can find, in aligned px."""
        return round(self.config.foreground_thresholds.min_seed_area_mm2 * self.px_per_mm ** 2)

    @property
    def segmenter_margin_px(self) -> int:
        """The safety margin the segmenter grows its masks by (px)."""

        return segmentation_margin_px(self.segmenter)

    def _moving_on_their_own(self, pair: StereoPair, segmented: np.ndarray) -> np.ndarray:
        """Pixels the segmenter left to the belt that do not move like the belt (never paint).

        Differences the segmented objects explain (their own pixels, and the belt they cover
        in the other frame) are left to them; what remains, in regions of some size, is
        something the segmenter missed.
        """
        shift = math.floor(pair.travel_px)
        right = shift_right_image(pair.right.image, shift)
        right_fg = shift_right_image(pair.right.foreground.astype(np.uint8), shift).astype(bool)
        region = shift_right_image(np.ones(right_fg.shape, np.uint8), shift).astype(bool)
        region &= ~self._not_belt
        explained = segmented | right_fg
        # printed markers move with the belt, their sharp edges differ by the codec's ringing
        for frame, s in ((pair.left, 0), (pair.right, shift)):
            if frame.markers is not None:
                explained |= shift_right_image(frame.markers.astype(np.uint8), s).astype(bool)
        explained = dilated(explained, np.ones((5, 5), np.uint8))
        # (their differences are taken out before the comparison's band-pass spreads them)
        moves = moves_like_belt(pair.left.image, right, pair.travel_px - shift, region,
                                explained=explained)
        differs = ~moves & region
        if not differs.any():
            return np.zeros_like(differs)
        # the regions on the differing pixels' box: the same regions as on the whole frame
        box = mask_box(differs)
        unexplained = differs[box] & ~explained[box]
        n, labels = cv2.connectedComponents(differs[box].astype(np.uint8), connectivity=8)
        count = np.bincount(labels[unexplained], minlength=n)
        keep = count >= _MIN_UNEXPLAINED_PX
        keep[0] = False
        out = np.zeros_like(differs)
        out[box] = keep[labels]
        return out

    def _objects_among_unpainted(
        self, disparity: np.ndarray, baseline_mm: float, segmented: np.ndarray,
        unpainted: np.ndarray,
    ) -> tuple[np.ndarray, SegmenterCheck]:
        """The segmented objects plus what the heights of unpainted pixels show."""
        heights = reproject(disparity, self.camera, baseline_mm=baseline_mm).height_mm
        # the region is what did not move like the belt, mostly object: no noise measure
        found, _ = geometric_foreground(heights, unpainted, px_per_mm=self.px_per_mm,
                                        thresholds=self.config.foreground_thresholds,
                                        noise_mm=0.0)
        n, labels = cv2.connectedComponents(found.astype(np.uint8), connectivity=8)
        touching = np.zeros(n, bool)
        touching[np.unique(labels[found & segmented])] = True
        missed = [k for k in range(1, n) if not touching[k]]
        missed_px = int(np.isin(labels, missed).sum()) if missed else 0
        check = SegmenterCheck(missed_objects=len(missed), missed_px=missed_px,
                               unpainted_px=int((unpainted & ~segmented).sum()))
        return segmented | found, check

    def _match_box(self, objects: np.ndarray, shift_px: int, min_d: int, num_d: int, *,
                   crop_to_objects: bool) -> tuple[slice, slice] | None:
        """The part of a pair that holds something to measure: ``(rows, cols)`` slices of the
        frames, None for nothing to match.

        Two savings, both exact for what the pipeline keeps:

        - The first ``shift_px`` columns of the shifted right frame are empty, so left pixels
          left of ``shift_px + min(min_d, 0)`` have no possible match; they are not matched
          (and their garbage no longer runs along the SGM paths).
        - With the belt painted (``crop_to_objects``), every belt pixel's disparity is the
          travel, whatever the matcher says; only the objects' bounding box needs matching,
          widened by the
          disparity range (their matches in the right frame) and by ``_MATCH_MARGIN_PX`` of
          painted belt on every side, which anchors the SGM paths as the whole frame did.

        Args:
            objects: ``(H, W)`` bool, the left frame's object pixels inside the ROI.
            shift_px: the integer part of the right frame's shift.
            min_d, num_d: residual disparity range.
            crop_to_objects: match only the objects' box (the belt is painted).
        """
        h, w = objects.shape
        x0, x1, y0, y1 = max(0, shift_px + min(min_d, 0)), w, 0, h
        if crop_to_objects:
            rows = np.flatnonzero(objects.any(axis=1))
            if rows.size == 0:
                return None
            cols = np.flatnonzero(objects.any(axis=0))
            m = _MATCH_MARGIN_PX
            y0, y1 = max(0, int(rows[0]) - m), min(h, int(rows[-1]) + 1 + m)
            x0 = max(x0, int(cols[0]) - max(min_d + num_d - 1, 0) - m)
            x1 = min(w, int(cols[-1]) + 1 + max(-min_d, 0) + m)
        if x1 - x0 < _MIN_MATCH_WIDTH_PX:
            x0, x1 = max(0, x1 - _MIN_MATCH_WIDTH_PX), min(w, max(x1, _MIN_MATCH_WIDTH_PX))
        if y1 - y0 < _MIN_MATCH_WIDTH_PX:
            y0, y1 = max(0, y1 - _MIN_MATCH_WIDTH_PX), min(h, max(y1, _MIN_MATCH_WIDTH_PX))
        return slice(y0, y1), slice(x0, x1)

    def _match_visible(self, prepared: Any, min_d: int, num_d: int, *,
                       plain_belt: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Match the part of a pair :meth:`_match_box` chose (prepared for it, or None);
        ``plain_belt``: with the matcher of a plain, painted belt (:meth:`_matcher`).

        Returns:
            Residual disparity (float32, NaN invalid), confidence and validity, full size;
            pixels not matched are NaN with the BORDER bit.
        """
        h, w = self.outside.shape
        disparity = np.full((h, w), np.nan, np.float32)
        confidence = np.zeros((h, w), np.float32)
        validity = np.full((h, w), vbits.BORDER, np.uint16)
        if prepared is None:
            return disparity, confidence, validity
        result = self._matcher(plain_belt=plain_belt).match(
            prepared.left, prepared.right, min_disparity=min_d, num_disparities=num_d)
        box = prepared.window if prepared.window is not None else (slice(0, h), slice(0, w))
        disparity[box] = result.disparity_px
        confidence[box] = result.confidence
        validity[box] = result.validity
        return disparity, confidence, validity


def _moved_across(image: np.ndarray, dv_px: float) -> np.ndarray:
    """``image`` moved ``dv_px`` down its columns (sub-pixel, cubic; the border replicated)."""
    h, w = image.shape[:2]
    move = np.float32([[1.0, 0.0, 0.0], [0.0, 1.0, dv_px]])
    return cv2.warpAffine(image, move, (w, h), flags=cv2.INTER_CUBIC,
                          borderMode=cv2.BORDER_REPLICATE)


def _paint_proven_belt(prepared: Any, candidates: np.ndarray, texture: np.ndarray, *,
                       reach_px: int) -> Any:
    """Paint the belt of a sub-pixel-shifted pair wherever no object can be.

    The left frame is painted outside the candidates; the right frame also where a
    candidate's counterpart may lie (up to ``reach_px`` to its left), so every object pixel
    meets its own image in the other frame and the belt around it anchors the SGM paths at a
    residual of exactly 0, as painting does for the colour foreground. ``candidates`` and
    ``texture`` are whole frames; the pair may be a window of them (``prepared.window``).
    """

    reach = max(int(reach_px), 0) + 2
    kernel = np.zeros((1, 2 * reach + 1), np.uint8)
    kernel[0, reach:] = 1  # a pixel is covered when a candidate lies up to reach to its right
    right_keep = dilated(candidates, kernel, anchor=(reach, 0))
    box = prepared.window if prepared.window is not None else (slice(None), slice(None))
    texture, candidates, right_keep = texture[box], candidates[box], right_keep[box]
    left_paint, right_paint = ~candidates, ~right_keep & prepared.right_valid
    left = painted_with(prepared.left, texture, left_paint)
    right = painted_with(prepared.right, texture, right_paint)
    return PreparedPair(left, right, prepared.shift_px, left_paint, prepared.right_valid,
                        offset_px=prepared.offset_px, window=prepared.window)


def _moved_on(mask: np.ndarray, travel_px: float) -> np.ndarray:
    """``mask`` moved ``travel_px`` along the rows (its integer part and one more pixel,
    for the sub-pixel part): where the shifted earlier frame shows what ``mask`` marks."""
    shift = math.floor(travel_px)
    out = np.zeros_like(mask)
    if mask.any() and 0 <= shift < mask.shape[1] - 1:
        out[:, shift:] = mask[:, : mask.shape[1] - shift]
        out[:, shift + 1:] |= mask[:, : mask.shape[1] - shift - 1]
    return out


def _with_static_flattened(prepared: Any, content: np.ndarray, travel_px: float) -> Any:
    """The prepared pair with static content over the belt made one flat grey in both
    frames (the earlier one shifted as prepared): no texture, so the matcher's paths bridge
    it from what lies around instead of reading the content's own match (nowhere in the
    disparities searched) or a painted belt into the objects beside it. ``content`` is a
    whole frame; the pair may be a window of it."""
    rows, cols = prepared.window if prepared.window is not None else (slice(None),) * 2
    in_left = content[rows, cols]
    in_right = _moved_on(content, travel_px)[rows, cols]
    if not (in_left.any() or in_right.any()):
        return prepared
    left, right = prepared.left.copy(), prepared.right.copy()
    grey = np.median(left[~in_left], axis=0) if (~in_left).any() else 128
    left[in_left] = np.asarray(grey, np.uint8)
    right[in_right] = np.asarray(grey, np.uint8)
    return replace(prepared, left=left, right=right)


def _static(left: np.ndarray, right: np.ndarray, *, window_px: int = _STATIC_WINDOW_PX,
            max_difference_dn: float = 3.0) -> np.ndarray:
    """``(H, W)`` bool: pixels whose neighbourhood did not change between two frames (the
    surroundings; textureless parts of anything are static by this test too)."""
    grey = [im if im.ndim == 2 else cv2.cvtColor(im, cv2.COLOR_BGR2GRAY) for im in (left, right)]
    diff = cv2.absdiff(grey[0], grey[1]).astype(np.float32)
    return cv2.blur(diff, (window_px, window_px)) < max_difference_dn


def _fill_from_the_right(disparity: np.ndarray, holes: np.ndarray, *, reach_px: int) -> None:
    """Give each ``holes`` pixel the disparity of the nearest pixel to its right (within
    ``reach_px``) that is not a hole, in place; NaN where there is none."""
    rows = np.flatnonzero(holes.any(axis=1))
    if not rows.size:
        return
    cols = np.flatnonzero(holes[rows[0] : rows[-1] + 1].any(axis=0))
    # only the holes' box and the reach to its right take part (the whole frame per step
    # cost 13 ms per 1280x720 pair); a view, so the fill is in place
    box = (slice(rows[0], rows[-1] + 1),
           slice(cols[0], min(disparity.shape[1], cols[-1] + 1 + reach_px)))
    disparity, holes = disparity[box], holes[box]
    disparity[holes] = np.nan
    todo = holes.copy()
    for k in range(1, reach_px + 1):
        if not todo.any():
            break
        source = np.full(disparity.shape, np.nan)
        source[:, :-k] = np.where(holes[:, k:], np.nan, disparity[:, k:])
        take = todo & np.isfinite(source)
        disparity[take] = source[take]
        todo &= ~take


def _eroded_from_left(mask: np.ndarray, px: int) -> np.ndarray:
    """``mask`` without the first ``px`` columns of each of its runs along the rows."""
    out = mask.copy()
    for i in range(1, px + 1):
        out[:, i:] &= mask[:, :-i]
        out[:, :i] = False
    return out


def _entering_band(foreground: np.ndarray, seen: np.ndarray, reach_px: int) -> np.ndarray:
    """Pixels next to the earlier frame's edge that may belong to an object entering the view.

    Along the rows an object touching it spans, the first ``reach_px`` columns where the
    earlier frame has data are ambiguous: a part of the object up to the highest height
    searched would have its counterpart outside the earlier frame, and the matcher would find
    it "on the belt". Those pixels are left unknown, not called belt.

    Args:
        foreground: ``(H, W)`` bool objects found.
        seen: ``(H, W)`` bool, pixels whose belt match lies in the earlier frame.
        reach_px: largest residual disparity searched, px.

    Returns:
        ``(H, W)`` bool, the ambiguous pixels.
    """
    h, w = seen.shape
    first = np.argmax(seen, axis=1)  # first column with data, per row
    cols = np.arange(w)[None, :]
    band = seen & (cols < first[:, None] + max(int(reach_px), 0) + 2)
    touching = (foreground & (cols < first[:, None] + max(int(reach_px), 0) + 4)).any(axis=1)
    if not touching.any():
        return np.zeros_like(seen)
    rows = np.flatnonzero(touching)
    near = np.zeros(h, bool)
    near[max(0, rows.min() - 2) : rows.max() + 3] = True
    return band & near[:, None]


def config_to_dict(config: PipelineConfig) -> dict:
    """The resolved configuration, for ``summary.json``."""
    return asdict(config)


class _OnBeltColumns:
    """A :class:`~motionstereo.motion.measure.BeltMotion` that sees only the belt ROI's
    columns of each aligned frame (and of its label map): the belt travel is measured on
    the belt, whatever room the grid has along it (the estimators' windows and their
    dense, phase and object fallbacks would otherwise see a wider frame, and the travel
    moved by hundredths of a pixel). A travel is a difference of positions: the same in
    both. Everything else is the wrapped estimator's."""

    def __init__(self, motion: BeltMotion, columns: slice) -> None:
        self.motion = motion
        self.columns = columns

    def __getattr__(self, name: str) -> Any:
        return getattr(self.motion, name)

    def _crop(self, image: np.ndarray | None) -> np.ndarray | None:
        if image is None or (self.columns.start == 0 and self.columns.stop == image.shape[1]):
            return image
        return np.ascontiguousarray(image[:, self.columns])

    def observe(self, frame: np.ndarray, *, foreground: np.ndarray | None = None) -> Any:
        """:meth:`BeltMotion.observe` of the belt's columns; the markers' ``on_markers``
        made the whole frame's (it clears the frame's label map), their corners stay the
        columns' (the travel's)."""
        observation = self.motion.observe(self._crop(frame), foreground=self._crop(foreground))
        marks = observation.markers
        if marks is None or marks.on_markers is None or marks.on_markers.shape == frame.shape[:2]:
            return observation
        whole = np.zeros(frame.shape[:2], bool)
        whole[:, self.columns] = marks.on_markers
        return replace(observation, markers=replace(marks, on_markers=whole))

    def measure(self, frame: np.ndarray, *, foreground: np.ndarray | None = None,
                observation: Any = None) -> Any:
        """:meth:`BeltMotion.measure` of the belt's columns."""
        return self.motion.measure(self._crop(frame), foreground=self._crop(foreground),
                                   observation=observation)


def _unsupported_beyond_view(residual: np.ndarray, unseen: np.ndarray,
                             right_has_data: np.ndarray) -> np.ndarray:
    """``(H, W)`` bool: the specks of ``unseen`` (pixels whose match lies beyond the earlier
    frame's edge; at most :data:`_UNSUPPORTED_SPECK_PX` together) matched more than
    :data:`_UNSUPPORTED_ABOVE_PX` above every measured pixel within
    :data:`_UNSUPPORTED_WINDOW_PX` of them, and whose counterpart at the highest of those
    (``right_has_data``: the earlier frame's pixels with data, as matched) the earlier frame
    does show: mismatches, not points it does not show. An object entering the view is cut
    where its measured pixels beside the edge read its heights too; by the 1280x720
    ``markers`` pyramid's steep face, 19 px from where the shifted earlier frame begins,
    two pixels read 180 mm among faces of 10-100 mm and had the pyramid, which both frames
    see whole, called cut."""
    out = np.zeros(unseen.shape, bool)
    box = mask_box(unseen, _UNSUPPORTED_WINDOW_PX // 2)
    if box is None:
        return out
    sub, seen = residual[box], unseen[box]
    _, labels, stats, _ = cv2.connectedComponentsWithStats(seen.astype(np.uint8),
                                                           connectivity=8)
    speck = stats[:, cv2.CC_STAT_AREA] <= _UNSUPPORTED_SPECK_PX
    speck[0] = False
    if not speck.any():
        return out
    measured = np.where(np.isfinite(sub) & ~seen, sub, -np.inf).astype(np.float32)
    around = cv2.dilate(measured, np.ones((_UNSUPPORTED_WINDOW_PX,) * 2, np.uint8))
    with np.errstate(invalid="ignore"):
        above = speck[labels] & np.isfinite(around) & (sub > around + _UNSUPPORTED_ABOVE_PX)
    if not above.any():
        return out
    # (on the box's whole rows: the counterpart may lie left of the box)
    rows, cols = box
    at_neighbours = np.full((above.shape[0], unseen.shape[1]), np.nan, np.float32)
    in_box = at_neighbours[:, cols]  # a view
    in_box[above] = around[above]
    shown = ~without_right_counterpart(at_neighbours, right_has_data[rows])
    out[box] = above & shown[:, cols]
    return out


def _mark(mask: np.ndarray, disparity: np.ndarray, value: float, confidence: np.ndarray,
          confidence_value: float, validity: np.ndarray, set_bits: int,
          clear_bits: int = 0) -> None:
    """In place, where ``mask``: ``disparity[mask] = value``, ``confidence[mask] =
    confidence_value`` and ``validity[mask] = (validity[mask] | set_bits) & ~clear_bits``,
    in one pass (numpy's three masked assignments each find the mask's pixels again: 2-20x
    the time on a 1280x720 frame). The values are cast to the arrays' types as numpy casts
    them; arrays that are not C-contiguous (views) take numpy's assignments.

    Args:
        mask: ``(H, W)`` bool.
        disparity, confidence, validity: ``(H, W)`` arrays (float, float, integer bits).
        value, confidence_value: what the mask's pixels get.
        set_bits, clear_bits: the validity bits set, then cleared.
    """
    arrays = (mask, disparity, confidence, validity)
    if any(a.shape != mask.shape for a in arrays) or mask.dtype != bool:
        raise InputError(f"_mark: a bool mask and arrays of its shape needed, got "
                         f"{[(a.dtype, a.shape) for a in arrays]}")
    keep_bits = np.invert(validity.dtype.type(clear_bits))
    if all(a.flags.c_contiguous for a in arrays) and validity.dtype.kind in "ui":
        _mark_kernel(mask, disparity, disparity.dtype.type(value), confidence,
                     confidence.dtype.type(confidence_value), validity,
                     validity.dtype.type(set_bits), keep_bits)
        return
    disparity[mask] = value
    confidence[mask] = confidence_value
    validity[mask] = (validity[mask] | set_bits) & keep_bits


@numba.njit(cache=True, nogil=True)
def _mark_kernel(mask, disparity, value, confidence, confidence_value, validity, set_bits,
                 keep_bits):  # pragma: no cover - numba
    """:func:`_mark`'s pass (C-contiguous arrays: their flat views)."""
    m = mask.reshape(-1)
    d = disparity.reshape(-1)
    c = confidence.reshape(-1)
    v = validity.reshape(-1)
    for i in range(m.size):
        if m[i]:
            d[i] = value
            c[i] = confidence_value
            v[i] = (v[i] | set_bits) & keep_bits


def _without_specks(mask: np.ndarray, min_px: int) -> np.ndarray:
    """``mask`` less its 8-connected regions smaller than ``min_px`` pixels
    (:func:`~motionstereo.pipeline.static_content.without_small_regions`)."""
    return without_small_regions(mask, min_px)


def _row_bands(mask: np.ndarray, half_px: int) -> list[tuple[int, int]]:
    """``(y0, y1)`` bands of the rows holding ``mask``, each widened by ``half_px`` rows."""
    rows = np.flatnonzero(mask.any(axis=1))
    runs = np.split(rows, np.flatnonzero(np.diff(rows) > 1) + 1) if rows.size else []
    h = mask.shape[0]
    return [(max(0, int(r[0]) - half_px), min(h, int(r[-1]) + 1 + half_px)) for r in runs]


def _beyond_the_ends(off_belt: np.ndarray, belt_box: tuple[slice, slice]
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The room's pixels beyond the belt ROI's ends along the belt (on the belt's rows), and
    those of the column just beyond each end (where an object the ROI's end cuts goes on).

    Args:
        off_belt: ``(H, W)`` bool, the room's pixels beyond the belt ROI, in view.
        belt_box: the belt ROI's ``(rows, columns)`` slices in the room.

    Returns:
        ``(ends, past_ends)``, ``(H, W)`` bool each (all False when the room's columns are
        the ROI's).
    """
    rows, cols = belt_box
    ends = np.zeros_like(off_belt)
    ends[rows] = off_belt[rows]
    past = np.zeros_like(off_belt)
    for column in (cols.start - 1, cols.stop):
        if 0 <= column < off_belt.shape[1]:
            past[rows, column] = off_belt[rows, column]
    return ends, past


def _room_texture(shape: tuple[int, ...], belt_columns: slice) -> np.ndarray:
    """The texture the belt is painted with (:func:`~motionstereo.pipeline.preprocess.
    belt_texture`) on a room of ``shape``: over the belt ROI's columns the one a room of
    their width gets, so that the room along the belt beyond the ROI's ends changes nothing
    of the painted belt on the ROI (nor the matches there)."""
    texture = belt_texture(shape)
    width = belt_columns.stop - belt_columns.start
    if width < shape[1]:
        texture[:, belt_columns] = belt_texture((shape[0], width, *shape[2:]))
    return texture
