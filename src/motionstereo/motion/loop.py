"""The belt-motion loop: one pass over a clip's frames, measuring the belt as it goes.

Each frame is aligned to the belt, given its label map (0 belt, 1..254 objects, 255 static
surroundings: what the estimators may use), observed (belt keypoints, markers), measured
against the previous frame (:class:`~motionstereo.motion.measure.BeltMotion`), and fed to the
causal Kalman tracker (:class:`~motionstereo.motion.tracker.BeltTracker`) and the odometer
(:class:`~motionstereo.motion.odometry.BeltOdometry`: the position as the sum of measured
travels, the tracker bridging frames without a measurement). One :class:`MotionRecord` comes
out per frame.

It is the loop of the ``belt-motion`` command, of the monocular pipeline (which buffers the
records' frames into stereo pairs) and of the binocular mode's belt-speed measurement. The
algorithms never see files: frames come in as ``(t_s, frame)`` items (:func:`measure_clip`),
or as :class:`StagedFrame` items whose first stages were done ahead, e.g. in a read-ahead
thread (:func:`measure_frames`, :func:`observe_frame`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import cv2
import numpy as np

from motionstereo.motion.estimate import TravelEstimate
from motionstereo.motion.measure import BeltMotion, FrameObservation, without_markers
from motionstereo.motion.odometry import BeltOdometry, OdometryState
from motionstereo.motion.tracker import BeltState, BeltTracker

#: ``labels(frame_index, aligned, travel_px)``: the ``(H, W)`` uint8 label map of an aligned
#: frame (0 belt, 1..254 objects, 255 static surroundings), or None for no foreground;
#: ``travel_px`` is the travel measured at the previous frame (None: not measured, or the
#: label map is made ahead of the measurement)
LabelFn = Callable[[int, np.ndarray, float | None], np.ndarray | None]


@dataclass(frozen=True)
class StagedFrame:
    """A frame on its way through the loop; the stages done so far have their fields set.

    Attributes:
        index: the frame's number in the clip.
        t_s: its recorded time, s.
        aligned: ``(H, W)`` or ``(H, W, 3)`` uint8 frame aligned to the belt.
        labels: ``(H, W)`` uint8 label map, None where not made yet (or none is used).
        gray: ``(H, W)`` uint8 grey version of ``aligned``, None where not made yet.
        observation: the frame's belt keypoints and markers, None where not made yet.
        seconds: wall-clock seconds spent on the frame so far, by stage (for reports only).
        payload: the caller's own data on the frame (e.g. made ahead with the label map),
            carried to the :class:`MotionRecord` untouched.
    """

    index: int
    t_s: float
    aligned: np.ndarray
    labels: np.ndarray | None = None
    gray: np.ndarray | None = None
    observation: FrameObservation | None = None
    seconds: dict[str, float] = field(default_factory=dict)
    payload: Any = None


@dataclass(frozen=True)
class MotionRecord:
    """One frame after the loop.

    Attributes:
        index: the frame's number in the clip.
        t_s: its recorded time, s.
        aligned: ``(H, W)`` or ``(H, W, 3)`` uint8 aligned frame.
        gray: ``(H, W)`` uint8 aligned grey frame the travel was measured on.
        labels: ``(H, W)`` uint8 label map given to the estimators (None: no foreground).
        estimate: travel since the previous frame, aligned px along the belt (None at the
            first frame; ``ok`` False where it failed).
        state: the causal tracker after this frame (None without a tracker).
        odometry: the odometer after this frame (None without one).
        seconds: wall-clock seconds by stage: those of the :class:`StagedFrame`, plus
            ``segment`` (the label map, where made here) and ``motion`` (observation,
            measurement, tracker and odometer).
        payload: the :class:`StagedFrame`'s ``payload``.
        markers: ``(H, W)`` bool, the regions of the segmenter's objects found to be printed
            belt markers (belt in ``labels``: proven belt, they move with it); None when
            there are none.
    """

    index: int
    t_s: float
    aligned: np.ndarray
    gray: np.ndarray
    labels: np.ndarray | None
    estimate: TravelEstimate | None
    state: BeltState | None
    odometry: OdometryState | None
    seconds: dict[str, float]
    payload: Any = None
    markers: np.ndarray | None = None

    @property
    def measured(self) -> bool:
        """Whether a travel was measured at this frame."""
        return self.estimate is not None and self.estimate.ok


def to_gray(image: np.ndarray) -> np.ndarray:
    """``(H, W)`` grey version of a ``(H, W)`` or ``(H, W, 3)`` BGR uint8 image."""
    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image


def label_frame(
    frame: StagedFrame, labels: LabelFn | None, *, travel_px: float | None = None
) -> StagedFrame:
    """``frame`` with its label map (made by ``labels`` unless it has one; its time added to
    ``seconds["segment"]``).

    Args:
        frame: the frame, with the stages done so far.
        labels: makes the label map (None: no foreground, unless ``frame`` has one).
        travel_px: the travel measured at the previous frame, for ``labels``.
    """
    if frame.labels is not None or labels is None:
        return frame
    t0 = time.perf_counter()
    label_map = labels(frame.index, frame.aligned, travel_px)
    seconds = dict(frame.seconds)
    seconds["segment"] = seconds.get("segment", 0.0) + time.perf_counter() - t0
    return replace(frame, labels=label_map, seconds=seconds)


def observe_frame(
    frame: StagedFrame, motion: BeltMotion, *, labels: LabelFn | None = None
) -> StagedFrame:
    """The stages before the measurement: label map, grey frame, observation (those not
    done yet); the label map's regions that are belt markers
    (:attr:`~motionstereo.motion.markers.MarkerObservation.on_markers`) become belt.

    It may run ahead of :func:`measure_frames` (in another thread, with a
    :class:`BeltMotion` only that thread observes with, see :meth:`BeltMotion.observe`)
    when the label map does not need the travel.

    Args:
        frame: the frame, with the stages done so far.
        motion: the estimator whose :meth:`~BeltMotion.observe` is used.
        labels: makes the label map (None: no foreground, unless ``frame`` has one).

    Returns:
        ``frame`` with ``labels``, ``gray`` and ``observation`` set.
    """
    frame = label_frame(frame, labels)
    gray = frame.gray if frame.gray is not None else to_gray(frame.aligned)
    observation = frame.observation
    if observation is None:
        observation = motion.observe(gray, foreground=frame.labels)
    # printed markers a segmenter called objects are belt (they move with it, flat)
    labels = without_markers(frame.labels, observation.markers)
    return replace(frame, labels=labels, gray=gray, observation=observation)


def measure_frames(
    frames: Iterable[StagedFrame],
    motion: BeltMotion,
    *,
    labels: LabelFn | None = None,
    tracker: BeltTracker | None = None,
    odometry: BeltOdometry | None = None,
) -> Iterator[MotionRecord]:
    """The loop over staged frames: finish their stages, measure, track, accumulate.

    Args:
        frames: the frames in clip order (aligned; later stages may be done already).
        motion: the travel estimator (its state carries from frame to frame).
        labels: makes the label maps the frames lack; it is given the travel measured at
            the previous frame.
        tracker: the causal tracker to step (None: none).
        odometry: the odometer to step (None: none); needs ``tracker`` (it bridges frames
            without a measurement with the tracker's prediction).

    Yields:
        One :class:`MotionRecord` per frame.

    Raises:
        ValueError: an odometer without a tracker.
    """
    if odometry is not None and tracker is None:
        raise ValueError("the odometer needs a tracker (to bridge frames without a travel)")
    last_travel: float | None = None
    last_t: float | None = None
    for frame in frames:
        staged = label_frame(frame, labels, travel_px=last_travel)
        t0 = time.perf_counter()
        staged = observe_frame(staged, motion)
        est = motion.measure(staged.gray, foreground=staged.labels,
                             observation=staged.observation)
        measured = est is not None and est.ok
        last_travel = est.travel_px if measured else None
        t_s = float(staged.t_s)
        state = tracker.step(t_s, est) if tracker is not None else None
        odo = None
        if odometry is not None and state is not None:
            odo = odometry.step(t_s - (last_t if last_t is not None else t_s),
                                est.travel_px if measured else state.travel_px,
                                est.sigma_px if measured else state.travel_sigma_px)
        last_t = t_s
        marks = staged.observation.markers if staged.observation is not None else None
        seconds = dict(staged.seconds)
        seconds["motion"] = seconds.get("motion", 0.0) + time.perf_counter() - t0
        yield MotionRecord(staged.index, t_s, staged.aligned, staged.gray, staged.labels,
                           est, state, odo, seconds, staged.payload,
                           marks.on_markers if marks is not None else None)


def measure_clip(
    frames: Iterable[tuple[float, np.ndarray]],
    motion: BeltMotion,
    *,
    align: Callable[[np.ndarray], np.ndarray],
    labels: LabelFn | None = None,
    tracker: BeltTracker | None = None,
    odometry: BeltOdometry | None = None,
    first_index: int = 0,
) -> Iterator[MotionRecord]:
    """The belt-motion loop over ``(t_s, frame)`` items: align, label, observe, measure,
    track, accumulate.

    Args:
        frames: ``(t_s, frame)`` in clip order: recorded time (s) and the raw ``(H, W)`` or
            ``(H, W, 3)`` uint8 frame.
        motion: the travel estimator.
        align: maps a raw frame to the aligned belt image (e.g.
            :meth:`~motionstereo.belt.align.FrameAligner.align`).
        labels: the label map of each aligned frame (None: no foreground).
        tracker, odometry: see :func:`measure_frames`.
        first_index: the clip's number of the first item.

    Yields:
        One :class:`MotionRecord` per frame; the ``seconds`` hold ``align`` too.
    """

    def staged() -> Iterator[StagedFrame]:
        for i, (t_s, raw) in enumerate(frames, start=first_index):
            t0 = time.perf_counter()
            aligned = align(raw)
            yield StagedFrame(i, float(t_s), aligned,
                              seconds={"align": time.perf_counter() - t0})

    yield from measure_frames(staged(), motion, labels=labels, tracker=tracker,
                              odometry=odometry)
