"""Streaming belt-travel measurement: markers, keypoints, the dense cross-check and fallbacks.

:class:`BeltMotion` takes aligned frames one at a time (with optional foreground masks) and
returns the travel since the previous frame as a :class:`TravelEstimate`:

1. ArUco markers, when a dictionary is configured and markers are seen in both frames
   (refined by direct alignment of the marker patches);
2. SIFT + FLANN keypoints on the belt (the published method), cross-checked by the dense
   estimator started from the keypoints' travel: a disagreement beyond ``cross_check_px`` is
   noted in ``reason`` and the estimate with the smaller uncertainty is kept. With
   ``keypoint_interval`` N > 0, a belt whose travel was measured on the previous frame is
   tracked densely instead (:class:`~motionstereo.motion.dense_track.DenseTravelTracker`:
   every belt pixel of a sparse grid, the search narrowed to the previous travel): keypoints
   are detected on two consecutive frames every N frames to verify it (a disagreement beyond
   ``cross_check_px`` is noted, the estimate with the smaller uncertainty kept) and whenever
   the tracking fails (the frame is then measured as without tracking). A plain belt (too
   few keypoints on it) is likewise measured by the dense correlation checked against the
   previous frame's travel instead of the objects' keypoints (3 below) between the check's
   frames, wherever the previous travel passed that check and was not a zero shift;
3. the dense estimator alone (masked NCC + direct alignment) when the keypoints fail, with a
   warning (faint or white belt); on such a belt the result must agree with the objects
   riding on it when there are any, and a zero shift is not believed without them
   (compressed video locks onto static blocks);
4. the objects riding on the belt (foreground labels other than the static ``255``), with a
   warning and an uncertainty that covers their height bias (``source="objects"``; good for
   timing recovery, a few percent off as a baseline); without objects, the dense estimator on
   the belt rerun after removing the static background (median of the latest frames);
5. otherwise a failed estimate (``ok=False``) so the tracker predicts and the output says so.

Every fallback is logged through :mod:`warnings` once per kind and counted in
:attr:`BeltMotion.counts`.
"""

from __future__ import annotations

import math
import warnings
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np

from motionstereo.motion.dense_track import DenseTravelTracker
from motionstereo.motion.estimate import (
    STATIC_LABEL,
    Roi,
    TravelEstimate,
    as_gray,
    belt_pixels,
    same_frame,
)
from motionstereo.motion.keypoints import Features, KeypointTravelEstimator
from motionstereo.motion.markers import (
    MarkerDetector,
    MarkerMemory,
    MarkerObservation,
    MarkerSearch,
    refine_travel_on_markers,
    travel_from_markers,
)
from motionstereo.motion.phase import PhaseTravelEstimator
from motionstereo.motion.plain_belt import check_keypoints_on_belt

SOURCE_DENSE = "phase"
SOURCE_KEYPOINTS = "keypoints"
#: the note of a keypoint travel found to lie on objects (a plain belt, objects missed)
NOTE_KEYPOINTS_ON_OBJECTS = "keypoints on objects"
#: the note of a plain belt's travel checked against the previous frame's, not the objects'
NOTE_PLAIN_TRACKED = "plain belt tracked from the previous travel"


@dataclass(frozen=True)
class FrameObservation:
    """One frame's belt keypoints and markers (see :meth:`BeltMotion.observe`).

    Attributes:
        features: SIFT features on the belt, None when keypoints are not used.
        markers: ArUco marker observation, None without a marker dictionary.
        scene_features: SIFT features on the belt and the objects on it (all but the static
            surroundings), for the travel of the objects when the belt is too plain; None
            when the foreground is not a label map (the objects cannot be told apart).
    """

    features: Features | None
    markers: MarkerObservation | None
    scene_features: Features | None = None


def without_markers(foreground: np.ndarray | None, markers: MarkerObservation | None
                    ) -> np.ndarray | None:
    """``foreground`` with the regions that are printed belt markers
    (:attr:`MarkerObservation.on_markers`) set to 0 (belt); ``foreground`` itself when
    there are none.

    Args:
        foreground: ``(H, W)`` map, non-zero on objects, or None.
        markers: the frame's markers, or None.
    """
    if foreground is None or markers is None or markers.on_markers is None:
        return foreground
    cleared = np.array(foreground, copy=True)
    cleared[markers.on_markers] = 0
    return cleared


@dataclass(frozen=True)
class FallbackSettings:
    """Tuning of :class:`BeltMotion`'s fallbacks when the belt shows too little texture.

    Attributes:
        object_fallback: when the belt cannot be measured, measure the objects on it (needs
            label maps as foreground: 0 belt, ``STATIC_LABEL`` static surroundings, any other
            value an object; boolean and 0/1 masks cannot tell objects from surroundings, so
            they disable this fallback).
        object_bias: relative uncertainty given to object-based travel (height bias).
        static_px: a dense fallback travel below this (the belt too plain for keypoints) is
            rejected unless the objects on the belt confirm the stop: it may be a lock onto
            static compression artefacts.
        background_frames: the static background (median of the latest frames) removed
            before the plain-belt fallback; 0 disables it.
        background_min_ncc: NCC threshold of that fallback (faint textures correlate weakly).
    """

    object_fallback: bool = True
    object_bias: float = 0.05
    static_px: float = 0.3
    background_frames: int = 9
    background_min_ncc: float = 0.05


def _is_label_map(foreground: np.ndarray | None) -> bool:
    """Whether a foreground can tell objects from static surroundings (see
    :attr:`FallbackSettings.object_fallback`)."""
    return foreground is not None and np.asarray(foreground).dtype != bool



def _belt_and_scene_features(keypoints: KeypointTravelEstimator, frame: np.ndarray,
                             foreground: np.ndarray | None, roi: Roi | None, *,
                             with_scene: bool) -> tuple[Features, Features | None]:
    """A frame's belt features and, ``with_scene`` (a plain belt: the objects' keypoints
    may be its travel) and given a label map, its scene's (everything but the static
    surroundings), from one detection (the same features as two detections, see
    :meth:`KeypointTravelEstimator.features_and_subset`); None for the scene otherwise."""
    if with_scene and _is_label_map(foreground):
        scene, feats = keypoints.features_and_subset(
            frame, foreground=np.asarray(foreground) == STATIC_LABEL,
            subset_foreground=foreground, roi=roi)
        return feats, scene
    return keypoints.features(frame, foreground=foreground, roi=roi), None

class BeltMotion:
    """Frame-to-frame belt travel of a stream of aligned frames.

    Args:
        roi: ``(x0, y0, w, h)`` measurement region of the aligned image (default: all).
        marker_dictionary: ArUco dictionary of belt markers (e.g. ``"DICT_4X4_100"``);
            ``"auto"``: looked for (:class:`~motionstereo.motion.markers.MarkerSearch`) and
            used once found (:attr:`marker_dictionary`); None or ``"none"`` disables
            markers.
        use_keypoints: try SIFT + FLANN keypoints.
        cross_check: run the dense estimator from the keypoints' travel as a cross-check.
        cross_check_px: disagreement (px) that is reported in ``reason``.
        travel_range_px: ``(min, max)`` plausible travel per frame, px.
        keypoints: a configured :class:`KeypointTravelEstimator` (default settings if None).
        phase: a configured :class:`PhaseTravelEstimator` (default settings if None).
        fallbacks: the tuning of the fallbacks on a plain belt (:class:`FallbackSettings`;
            its defaults if None): the objects' travel, the zero-shift test, the static
            background removed.
        keypoint_interval: 0 (default): keypoints on every frame. N > 0: track the belt
            densely from the previous frame's travel wherever it was measured on the belt,
            with keypoints on two consecutive frames every N frames (a check) and wherever
            the tracking fails; on a plain belt the dense correlation is checked against the
            previous frame's travel between the check's frames instead of against the
            objects' keypoints (:meth:`_plain_tracked`).
        dense_tracker: a configured :class:`DenseTravelTracker` (default settings if None).
    """

    def __init__(
        self,
        *,
        roi: Roi | None = None,
        marker_dictionary: str | None = None,
        use_keypoints: bool = True,
        cross_check: bool = True,
        cross_check_px: float = 0.1,
        travel_range_px: tuple[float, float] = (-1e9, 1e9),
        keypoints: KeypointTravelEstimator | None = None,
        phase: PhaseTravelEstimator | None = None,
        fallbacks: FallbackSettings | None = None,
        keypoint_interval: int = 0,
        dense_tracker: DenseTravelTracker | None = None,
    ) -> None:
        if isinstance(keypoint_interval, bool) or not isinstance(keypoint_interval, int) \
                or keypoint_interval < 0 or keypoint_interval == 1:
            raise ValueError(f"keypoint_interval must be 0 or an integer >= 2, got "
                             f"{keypoint_interval!r}")
        self.keypoint_interval = keypoint_interval
        self.dense_tracker = dense_tracker or DenseTravelTracker()
        self.fallbacks = fallbacks = fallbacks or FallbackSettings()
        self.background_min_ncc = float(fallbacks.background_min_ncc)
        self.static_px = float(fallbacks.static_px)
        self.object_fallback = bool(fallbacks.object_fallback)
        self.object_bias = float(fallbacks.object_bias)
        self.roi = roi
        name = (marker_dictionary or "none").lower()
        self.marker_search = MarkerSearch() if name == "auto" else None
        self.markers = (MarkerDetector(marker_dictionary) if name not in ("auto", "none")
                        else None)
        self._marker_memory = MarkerMemory()
        self.use_keypoints = bool(use_keypoints)
        self.cross_check = bool(cross_check)
        self.cross_check_px = float(cross_check_px)
        self.keypoints = keypoints or KeypointTravelEstimator(travel_range_px=travel_range_px)
        self.phase = phase or PhaseTravelEstimator(travel_range_px=travel_range_px)
        self.background_frames = int(fallbacks.background_frames)
        self._recent: deque[np.ndarray] = deque(maxlen=max(self.background_frames, 1))
        self.counts: Counter[str] = Counter()
        self._warned: set[str] = set()
        self._prev: tuple[np.ndarray, np.ndarray | None, Features | None,
                          MarkerObservation | None, Features | None] | None = None
        # (copies of a frame and its foreground, keypoints on its objects): the later frame of
        # one object measurement is the earlier frame of the next
        self._object_features: tuple[np.ndarray, np.ndarray | None, Features] | None = None
        self._belt_looked_plain = False  # a speed hint of observe()
        self._observed = 0  # frames observe() saw since the last reset (its schedule)
        # the belt travel of the previous frame, where it was measured on the belt: the
        # dense tracker's prediction (None: measure the next frame without tracking)
        self._tracked_from: float | None = None
        # a plain belt's previous travel, checked (see _predictions): the prediction that
        # its correlation is checked against instead of the objects' keypoints
        self._plain_from: float | None = None
        self._own_keypoints: KeypointTravelEstimator | None = None
        self._plain_seen = False  # the speed hint of _detect (observe's, in this thread)
        # a plain belt's coarse correlation peak at (nearly) zero shift on the last frame it
        # was correlated, while its objects moved: static content (see _dense_travel)
        self._locked_px: float | None = None
        self._on_check = True  # whether this frame is on the keypoints' schedule

    def _warn(self, key: str, message: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            warnings.warn(message, stacklevel=3)

    def reset(self) -> None:
        """Forget the previous frame (e.g. after a cut in the video)."""
        self._prev = None
        self._object_features = None
        self._belt_looked_plain = False
        self._observed = 0
        self._tracked_from = self._plain_from = self._locked_px = None
        self._plain_seen = False
        self._recent.clear()
        self._marker_memory.reset()

    @property
    def marker_dictionary(self) -> str | None:
        """The ArUco dictionary the markers are detected in (None: none, or not found yet)."""
        return self.markers.dictionary if self.markers is not None else None

    def observe(
        self, frame: np.ndarray, *, foreground: np.ndarray | None = None
    ) -> FrameObservation:
        """What this frame shows of the belt: its keypoints and markers.

        It keeps nothing that changes a result, so a stream may observe frames ahead, in
        another thread, and hand each observation to :meth:`measure` (one thread per
        estimator object: OpenCV's detectors are not shared between threads). It keeps one
        speed hint: after a frame whose belt showed too few keypoints to be measured (a plain
        belt), the next frame's keypoints on the objects come out of the same detection (the
        objects' travel will be needed; the features are those a separate detection finds).
        With ``keypoint_interval`` N > 0 it detects keypoints only on the frames of the
        check (two consecutive frames every N, counted from the first since :meth:`reset`),
        on a textured belt and a plain one alike; :meth:`measure` detects on the others
        itself when it needs them (the same features). Markers: with ``"auto"`` it looks
        for their dictionary on its schedule (:class:`~motionstereo.motion.markers.
        MarkerSearch`); the foreground on the markers seen and on those lost from view since
        (:class:`~motionstereo.motion.markers.MarkerMemory`: frames must be observed in
        order) is the observation's ``markers.on_markers``, belt to the keypoints.

        Args:
            frame: ``(H, W)`` or ``(H, W, 3)`` aligned frame.
            foreground: optional ``(H, W)`` map, non-zero on objects.
        """
        feats = scene = None
        scheduled = (self.keypoint_interval == 0
                     or self._observed % self.keypoint_interval in (0, 1))
        self._observed += 1
        if self.marker_search is not None and self.markers is None:
            found = self.marker_search.offer(frame, roi=self.roi)
            if found is not None:
                self.markers = MarkerDetector(found)
        marks = None
        if self.markers is not None:
            marks = self.markers.detect(frame, foreground=foreground, roi=self.roi)
            marks = self._marker_memory.step(marks, foreground, width_px=np.shape(frame)[1],
                                             frame=frame, detector=self.markers)
        foreground = without_markers(foreground, marks)
        if self.use_keypoints and scheduled:
            feats, scene = _belt_and_scene_features(
                self.keypoints, frame, foreground, self.roi,
                with_scene=self._belt_looked_plain and self.object_fallback)
            self._belt_looked_plain = len(feats) < self.keypoints.min_inliers
        return FrameObservation(feats, marks, scene)

    def measure(
        self,
        frame: np.ndarray,
        *,
        foreground: np.ndarray | None = None,
        observation: FrameObservation | None = None,
    ) -> TravelEstimate | None:
        """Travel from the previous frame to this one.

        Args:
            frame: ``(H, W)`` or ``(H, W, 3)`` aligned frame.
            foreground: optional ``(H, W)`` map, non-zero on objects (and anything that is not
                belt).
            observation: this frame's :meth:`observe` result, when already made (made here
                otherwise).

        Returns:
            The estimate, or None for the first frame.
        """
        if observation is None:
            observation = self.observe(frame, foreground=foreground)
        feats, marks = observation.features, observation.markers
        prev = self._prev
        self._prev = (frame, foreground, feats, marks, observation.scene_features)
        if self.background_frames > 0:
            self._recent.append(np.asarray(frame, dtype=np.float32) if np.ndim(frame) == 2
                                else np.asarray(frame, dtype=np.float32).mean(axis=2))
        if prev is None:
            return None
        p_frame, p_fg, p_feats, p_marks, p_scene = prev
        scenes = (p_scene, observation.scene_features)
        if feats is not None:  # the hint of _detect, as observe() has it
            self._plain_seen = len(feats) < self.keypoints.min_inliers
        tracked = plain = None
        off_check = feats is None or p_feats is None  # a frame off the keypoints' schedule
        if self.keypoint_interval and not (marks is not None and p_marks is not None):
            if self._tracked_from is not None:
                tracked = self.dense_tracker.estimate_frames(
                    p_frame, frame, predicted_px=self._tracked_from, foreground_prev=p_fg,
                    foreground_curr=foreground, roi=self.roi)
            elif self._plain_from is not None and off_check:
                plain = self._plain_tracked(p_frame, frame, p_fg, foreground, self._plain_from)
        if tracked is not None and tracked.ok and off_check:
            result = tracked
        elif plain is not None:
            result = plain
        else:
            if self.keypoint_interval and self.use_keypoints:
                # the frames observe() did not detect (off its schedule): the same features
                scene = observation.scene_features
                if p_feats is None:
                    p_feats, p_scene = self._detect(p_frame, p_fg)
                if feats is None:
                    feats, scene = self._detect(frame, foreground)
                    self._prev = (frame, foreground, feats, marks, scene)
                scenes = (p_scene, scene)
            self._on_check = not off_check or not self.keypoint_interval
            result = self._estimate(p_frame, frame, p_fg, foreground, p_feats, feats, p_marks,
                                    marks, scenes, tracked=tracked)
        if not result.reason.startswith("fallback"):
            self._locked_px = None  # not a plain belt's fallback: the lock is not kept
        self._tracked_from, self._plain_from = self._predictions(
            result, plain is not None or (feats is not None
                                          and len(feats) < self.keypoints.min_inliers))
        self.counts[result.source if result.ok else "failed"] += 1
        return result

    def _predictions(self, result: TravelEstimate, plain_belt: bool
                     ) -> tuple[float | None, float | None]:
        """The next frame's predictions from this frame's travel ``result``: ``(the dense
        tracker's on a textured belt, the plain belt's correlation's)``, each None where the
        next frame is measured without it. A plain belt (``plain_belt``: its keypoints too
        few to measure it) is predicted from a correlation that passed the plain belt's
        guard (checked against the objects, or not a zero shift) or was itself predicted,
        never from a (near) zero travel: a stop, or a correlation locked onto static
        compression blocks, is measured in full on every frame."""
        if not result.ok or result.source not in (SOURCE_KEYPOINTS, SOURCE_DENSE, "markers"):
            return None, None
        if result.reason.startswith(NOTE_PLAIN_TRACKED):
            return None, result.travel_px
        if not result.reason.startswith("fallback"):
            return result.travel_px, None
        guarded = (result.source == SOURCE_DENSE and result.reason.startswith("fallback; ")
                   and abs(result.travel_px) >= self.static_px)
        return None, result.travel_px if guarded and plain_belt else None

    def _plain_tracked(self, p_frame: np.ndarray, frame: np.ndarray,
                       p_fg: np.ndarray | None, fg: np.ndarray | None,
                       predicted_px: float) -> TravelEstimate | None:
        """A plain belt's travel without keypoints (``keypoint_interval`` N > 0, a frame
        off their schedule): the dense correlation checked against the previous frame's
        travel ``predicted_px`` instead of the objects' (their keypoints are detected only on
        the check's frames, two every N, and wherever this fails), within the tolerance the
        objects' travel would give it (3 ``object_bias`` of the travel, at least
        ``static_px``). None where the correlation fails or disagrees (a belt that stops,
        speeds up or jumps: the frame is then measured in full)."""
        tolerance = max(3.0 * self.object_bias * abs(predicted_px), self.static_px)
        est = self.phase.estimate_frames(p_frame, frame, foreground_prev=p_fg,
                                         foreground_curr=fg, roi=self.roi,
                                         expected_px=(predicted_px, tolerance))
        if not est.ok or abs(est.travel_px - predicted_px) > tolerance:
            return None
        note = (f"{NOTE_PLAIN_TRACKED} {predicted_px:+.2f} px (within {tolerance:.2f} px)")
        return TravelEstimate(est.travel_px, est.dv_px, est.sigma_px, est.n_inliers,
                              est.source, True, f"{note}; {est.reason}" if est.reason else note)

    def _detect(self, frame: np.ndarray, foreground: np.ndarray | None
                ) -> tuple[Features, Features | None]:
        """The belt keypoints :meth:`observe` would have found, detected in this thread (by
        an estimator of its own: detectors are not shared between threads), and after a
        plain-looking belt those on its objects too, out of the same detection (as
        :meth:`observe` finds them; None otherwise).

        Returns:
            ``(the belt's features, the scene's or None)``.
        """
        if self._own_keypoints is None:
            self._own_keypoints = self.keypoints.copy()
        feats, scene = _belt_and_scene_features(
            self._own_keypoints, frame, foreground, self.roi,
            with_scene=self._plain_seen and self.object_fallback)
        self._plain_seen = len(feats) < self.keypoints.min_inliers
        return feats, scene

    def _estimate(
        self,
        p_frame: np.ndarray,
        frame: np.ndarray,
        p_fg: np.ndarray | None,
        fg: np.ndarray | None,
        p_feats: Features | None,
        feats: Features | None,
        p_marks: MarkerObservation | None,
        marks: MarkerObservation | None,
        scenes: tuple[Features | None, Features | None] = (None, None),
        *,
        tracked: TravelEstimate | None = None,
    ) -> TravelEstimate:
        """The travel between two frames: markers, keypoints (cross-checked), then the
        fallbacks of :meth:`_fallback_travel`; ``tracked`` is the dense tracking's estimate
        of this frame, which the keypoints check."""
        notes: list[str] = []
        if marks is not None and p_marks is not None:
            est = self._marker_travel(p_frame, frame, p_marks, marks, notes)
            if est is not None:
                return est
        if feats is not None and p_feats is not None:
            est = self._keypoint_travel(p_frame, frame, p_fg, fg, p_feats, feats, notes,
                                        tracked=tracked)
            if est is not None:
                return est
        return self._fallback_travel(p_frame, frame, p_fg, fg, scenes, notes)

    def _marker_travel(
        self, p_frame: np.ndarray, frame: np.ndarray, p_marks: MarkerObservation,
        marks: MarkerObservation, notes: list[str],
    ) -> TravelEstimate | None:
        """The travel of the markers seen in both frames (refined on their patches), or None
        with the reason appended to ``notes`` (and warned once)."""
        coarse = travel_from_markers(p_marks, marks)
        if coarse.ok:
            return refine_travel_on_markers(p_frame, frame, p_marks, marks, coarse)
        notes.append(f"markers: {coarse.reason}")
        self._warn("markers", f"belt markers not usable in some frames ({coarse.reason})")
        return None

    def _keypoint_travel(
        self, p_frame: np.ndarray, frame: np.ndarray, p_fg: np.ndarray | None,
        fg: np.ndarray | None, p_feats: Features, feats: Features, notes: list[str],
        *, tracked: TravelEstimate | None = None,
    ) -> TravelEstimate | None:
        """The keypoints' travel, checking the dense tracking's (``tracked``) or, without it,
        cross-checked by the dense estimator started from it; None when the keypoints fail
        (the reason appended to ``notes`` and warned once). A travel kept from keypoints
        that lie on a plain belt's objects is theirs (:meth:`_on_missed_objects`)."""
        kp, inliers_px = self.keypoints.estimate_with_inliers(p_feats, feats)
        est = self._checked_keypoint_travel(p_frame, frame, p_fg, fg, kp, notes,
                                            tracked=tracked, inliers_px=inliers_px)
        if est is not None and est.source == SOURCE_KEYPOINTS:
            missed = self._on_missed_objects(frame, fg, est, inliers_px)
            if missed is not None and abs(missed.travel_px) < self.static_px:
                return self._moving_objects(p_frame, frame, p_fg, fg, missed) or missed
            return missed or est
        return est

    def _moving_objects(self, p_frame: np.ndarray, frame: np.ndarray,
                        p_fg: np.ndarray | None, fg: np.ndarray | None,
                        still: TravelEstimate) -> TravelEstimate | None:
        """The objects' travel (:meth:`_objects_or_fail`) when a plain belt's keypoints all
        lie, at zero shift, on texture the belt does not have (``still``) while the labelled
        objects move: that texture is static content over the belt (a guard bar), not
        objects; None when the objects do not move either (a stop)."""
        obj = self._objects_or_fail(p_frame, frame, p_fg, fg)
        if not obj.ok or abs(obj.travel_px) < self.static_px:
            return None
        self._warn("static keypoints", "the belt is plain and its only keypoints stay put "
                   "while the objects on it move (static content over the belt?): the "
                   "travel is the objects' (source 'objects')")
        note = (f"{still.n_inliers} keypoints on the belt at zero shift, the objects moved "
                "(static content over the belt?)")
        return TravelEstimate(obj.travel_px, obj.dv_px, obj.sigma_px, obj.n_inliers,
                              "objects", True, f"{note}; {obj.reason}" if obj.reason else note)

    def _checked_keypoint_travel(
        self, p_frame: np.ndarray, frame: np.ndarray, p_fg: np.ndarray | None,
        fg: np.ndarray | None, kp: TravelEstimate, notes: list[str],
        *, tracked: TravelEstimate | None = None, inliers_px: np.ndarray | None = None,
    ) -> TravelEstimate | None:
        """:meth:`_keypoint_travel` of the keypoints' estimate ``kp`` (its inliers at
        ``inliers_px``), before the test of where its inliers lie."""
        if kp.ok and tracked is not None and tracked.ok:
            # the check of the dense tracking, every keypoint_interval frames
            diff = tracked.travel_px - kp.travel_px
            if abs(diff) > self.cross_check_px:
                best = tracked if tracked.sigma_px < kp.sigma_px else kp
                self._warn("tracking", "dense belt tracking and keypoints disagree in some "
                           "frames (see the notes in frames.csv)")
                return TravelEstimate(best.travel_px, best.dv_px, best.sigma_px,
                                      best.n_inliers, best.source, True,
                                      f"dense tracking and keypoints disagree by "
                                      f"{diff:+.3f} px (kept {best.source})")
            return tracked
        if kp.ok and tracked is not None:
            kp = TravelEstimate(kp.travel_px, kp.dv_px, kp.sigma_px, kp.n_inliers, kp.source,
                                True, f"dense tracking: {tracked.reason}")
        if kp.ok:
            return kp if not self.cross_check else self._cross_checked(
                p_frame, frame, p_fg, fg, kp, inliers_px)
        notes.append(f"keypoints: {kp.reason}")
        self._warn("keypoints", f"keypoints failed on the belt ({kp.reason}); "
                   "falling back to dense correlation (plain belt? consider markers)")
        return None

    def _on_missed_objects(self, frame: np.ndarray, fg: np.ndarray | None,
                           kp: TravelEstimate, inliers_px: np.ndarray) -> TravelEstimate | None:
        """The keypoints' travel as the objects' (source ``"objects"``, its uncertainty
        covering their height bias) when its inliers lie on a plain belt's non-belt texture
        (:func:`~motionstereo.motion.plain_belt.check_keypoints_on_belt`: objects the
        segmenter missed), warned once; None when they lie on the belt."""
        gray = as_gray(frame)
        belt = belt_pixels(gray.shape, foreground=fg, roi=self.roi,
                           dilate_px=self.keypoints.mask_margin_px)
        check = check_keypoints_on_belt(gray, belt, inliers_px)
        if not check.on_objects:
            return None
        self._warn("missed objects", "the belt is plain, yet keypoints were found on it in "
                   "some frames: they lie on texture the belt does not have, objects the "
                   "segmenter missed (or marks on the belt), so their travel is taken as the "
                   "objects' (biased by their height; source 'objects', see the notes in "
                   "frames.csv), not the belt's")
        sigma = max(kp.sigma_px, self.object_bias * abs(kp.travel_px))
        note = f"{NOTE_KEYPOINTS_ON_OBJECTS}: {check.describe()}"
        return TravelEstimate(kp.travel_px, kp.dv_px, sigma, kp.n_inliers, "objects", True,
                              f"{note}; {kp.reason}" if kp.reason else note)

    def _cross_checked(
        self, p_frame: np.ndarray, frame: np.ndarray, p_fg: np.ndarray | None,
        fg: np.ndarray | None, kp: TravelEstimate, inliers_px: np.ndarray | None = None,
    ) -> TravelEstimate:
        """The keypoints' travel ``kp`` cross-checked by the dense estimator started from it:
        a disagreement beyond ``cross_check_px`` is noted. Where the two agree within their
        uncertainties the one with the smaller is kept. Where they do not, one is biased by
        the objects riding on the belt: the dense correlation, which averages every pixel it
        is given, when the keypoints (their histogram mode) lie on the belt; the keypoints
        when they lie on a plain belt's objects (:meth:`_on_missed_objects`' test). The other
        is kept; the keypoints' with their uncertainty widened to half the disagreement.
        (`lab-sd` through ``belt-motion`` without masks: the dense travel, 0.10-0.13 px long
        on one frame, 40 of its sigmas, was kept as the smaller uncertainty; on `sea` the
        dense travel, on the belt's faint texture, is the one kept.)"""
        dense = self.phase.estimate_frames(
            p_frame, frame, foreground_prev=p_fg, foreground_curr=fg, roi=self.roi,
            initial_px=kp.travel_px,
        )
        if not dense.ok:
            return kp
        diff = dense.travel_px - kp.travel_px
        if abs(diff) <= self.cross_check_px:
            return kp
        consistent = abs(diff) <= 3.0 * math.hypot(dense.sigma_px, kp.sigma_px)
        if consistent:
            best = dense if dense.sigma_px < kp.sigma_px else kp
        else:
            on_objects = inliers_px is not None and check_keypoints_on_belt(
                as_gray(frame), belt_pixels(np.shape(frame)[:2], foreground=fg, roi=self.roi,
                                            dilate_px=self.keypoints.mask_margin_px),
                inliers_px).on_objects
            best = dense if on_objects else kp
        sigma = best.sigma_px
        if best is kp and not consistent:
            sigma = max(kp.sigma_px, abs(diff) / 2)
        note = f"keypoints and dense disagree by {diff:+.3f} px (kept {best.source})"
        return TravelEstimate(best.travel_px, best.dv_px, sigma, best.n_inliers, best.source,
                              True, note)

    def _fallback_travel(
        self, p_frame: np.ndarray, frame: np.ndarray, p_fg: np.ndarray | None,
        fg: np.ndarray | None, scenes: tuple[Features | None, Features | None],
        notes: list[str],
    ) -> TravelEstimate:
        """The travel when markers and keypoints gave none (``notes`` says why; empty: they
        were not used): the dense estimator (checked against the objects on a plain belt),
        then the objects, then the belt with its static background removed; a failed
        estimate (every reason in it) when all fail."""
        dense, obj = self._dense_travel(p_frame, frame, p_fg, fg, scenes, notes)
        if dense.ok:
            if notes:
                return TravelEstimate(dense.travel_px, dense.dv_px, dense.sigma_px,
                                      dense.n_inliers, dense.source, True,
                                      "fallback; " + "; ".join(notes))
            return dense
        notes.append(f"phase: {dense.reason}")
        # objects before the background-removed belt: a slow belt leaves its own texture in
        # the median background, objects are only biased by their height (a few percent)
        if obj is None:
            obj = self._objects_or_fail(p_frame, frame, p_fg, fg, scenes)
        if obj.ok:
            self._warn("objects", "the belt itself shows no usable texture in some "
                       "frames; their travel is measured on the objects riding on it "
                       "(biased by the objects' height, source 'objects')")
            if obj.reason:
                notes.append(f"objects: {obj.reason}")
            return TravelEstimate(obj.travel_px, obj.dv_px, obj.sigma_px, obj.n_inliers,
                                  "objects", True, "fallback; " + "; ".join(notes))
        notes.append(f"objects: {obj.reason}")
        faint = self._faint_belt_travel(p_frame, frame, p_fg, fg)
        if faint.ok:
            self._warn("faint", "the belt is too plain for keypoints; its travel is measured "
                       "by correlation after removing the static background (source "
                       "'phase', larger uncertainty)")
            return TravelEstimate(faint.travel_px, faint.dv_px, faint.sigma_px,
                                  faint.n_inliers, faint.source, True,
                                  "fallback, static background removed; " + "; ".join(notes))
        notes.append(f"background-removed: {faint.reason}")
        self._warn("failed", "belt travel could not be measured in some frames "
                   f"({'; '.join(notes)}); the tracker predicts through them")
        return TravelEstimate.failed("none", "; ".join(notes))

    def _dense_travel(
        self, p_frame: np.ndarray, frame: np.ndarray, p_fg: np.ndarray | None,
        fg: np.ndarray | None, scenes: tuple[Features | None, Features | None],
        notes: list[str],
    ) -> tuple[TravelEstimate, TravelEstimate | None]:
        """The dense estimator's travel; after failed markers or keypoints (``notes``) it
        must agree with the objects' travel, or without objects not be a zero shift.

        Returns:
            ``(dense estimate, the objects' estimate when it was made, else None)``.
        """
        obj: TravelEstimate | None = None
        expected: tuple[float, float] | None = None
        if notes:
            # a belt too plain for keypoints, in compressed video, correlates with static
            # content (skipped blocks copy the previous frame) and reads (nearly) zero: with
            # objects on the belt the dense travel must agree with theirs, without them a zero
            # is not believed. The objects go first, so that a dense search that cannot agree
            # stops before its costly fine alignment.
            obj = self._objects_or_fail(p_frame, frame, p_fg, fg, scenes)
            if obj.ok:
                expected = (obj.travel_px, max(3 * obj.sigma_px, 0.1))
        if expected is not None and self._locked_px is not None and not self._on_check:
            return TravelEstimate.failed(
                SOURCE_DENSE, f"not correlated between the checks: locked at "
                f"{self._locked_px:+.2f} px (static content?) while the objects moved"), obj
        dense = self.phase.estimate_frames(
            p_frame, frame, foreground_prev=p_fg, foreground_curr=fg, roi=self.roi,
            expected_px=expected,
        )
        if notes and self.keypoint_interval:
            self._locked_px = self._static_lock(dense, expected)
        if dense.ok and notes:
            if expected is not None:
                if abs(dense.travel_px - expected[0]) > expected[1]:
                    dense = TravelEstimate.failed(
                        SOURCE_DENSE, f"dense travel {dense.travel_px:+.2f} px on a plain belt "
                        f"disagrees with the objects' {expected[0]:+.2f} px (static lock?)")
            elif abs(dense.travel_px) < self.static_px:
                dense = TravelEstimate.failed(
                    SOURCE_DENSE, f"zero shift ({dense.travel_px:+.2f} px) on a plain belt is "
                    "a stop or a compression artefact; nothing confirms a stop")
        return dense, obj

    def _static_lock(self, dense: TravelEstimate,
                     expected: tuple[float, float] | None) -> float | None:
        """The coarse peak of a plain belt's correlation that locked at (nearly) zero shift
        (below ``static_px``) while its objects moved (``expected``, at least ``static_px``)
        and so failed, else None: with ``keypoint_interval`` N > 0 the frames up to the next
        check are not correlated (the static content it locked onto, a camera's fixed pattern
        or a codec's copied blocks, stays; the objects' travel is what the frame gets either
        way), from the check's frames on it is again."""
        coarse = self.phase.last_coarse_px
        if (dense.ok or expected is None or not math.isfinite(coarse)
                or abs(coarse) >= self.static_px or abs(expected[0]) < self.static_px):
            return None
        return coarse

    def _objects_or_fail(
        self, p_frame: np.ndarray, frame: np.ndarray, p_fg: np.ndarray | None,
        fg: np.ndarray | None, scenes: tuple[Features | None, Features | None] = (None, None),
    ) -> TravelEstimate:
        if not self.object_fallback or (p_fg is None and fg is None):
            return TravelEstimate.failed("objects", "no object masks")
        return self._objects_travel(p_frame, frame, p_fg, fg, scenes)

    def _faint_belt_travel(
        self, p_frame: np.ndarray, frame: np.ndarray, p_fg: np.ndarray | None,
        fg: np.ndarray | None,
    ) -> TravelEstimate:
        """Dense travel after subtracting the median of the latest frames.

        Shading, vignetting, fixed-pattern noise and blocks the codec copied from frame to
        frame are static and dominate the correlation of a plain belt (it then locks at zero);
        the median of frames over which the belt moved keeps only them.
        """
        if self.background_frames <= 0 or len(self._recent) < min(5, self.background_frames):
            return TravelEstimate.failed(SOURCE_DENSE, "too few frames for a background")
        bg = np.median(np.stack(list(self._recent)), axis=0)

        def gray(f):
            a = np.asarray(f, dtype=np.float32)
            return a if a.ndim == 2 else a.mean(axis=2)

        a = gray(p_frame) - bg
        b = gray(frame) - bg
        est = PhaseTravelEstimator(
            travel_range_px=self.phase.travel_range_px, min_ncc=self.background_min_ncc,
            highpass_px=self.phase.highpass_px, max_texture_sigma_px=0.25,
        ).estimate_frames(a, b, foreground_prev=p_fg, foreground_curr=fg, roi=self.roi)
        if est.ok and abs(est.travel_px) < self.static_px:
            return TravelEstimate.failed(SOURCE_DENSE, "still locked at zero shift")
        if est.ok:  # the formal error understates it ~4x on faint belts (measured, renderer)
            est = TravelEstimate(est.travel_px, est.dv_px, 4.0 * est.sigma_px, est.n_inliers,
                                 est.source, True, est.reason)
        return est

    def _objects_travel(
        self, p_frame: np.ndarray, frame: np.ndarray, p_fg: np.ndarray | None,
        fg: np.ndarray | None, scenes: tuple[Features | None, Features | None] = (None, None),
    ) -> TravelEstimate:
        """Travel of the objects (foreground) when the belt has no texture.

        Only label value ``STATIC_LABEL`` (static surroundings) stays excluded; the result is
        inflated by ``object_bias`` of the travel (objects stand above the belt and move
        faster in the image).
        """
        def static(m):
            return None if m is None else (np.asarray(m) == STATIC_LABEL)

        def has_objects(m):
            # a boolean mask cannot tell objects from static surroundings; a label map can,
            # even when its only object is labelled 1
            if not _is_label_map(m):
                return False
            a = np.asarray(m)
            return a.size > 0 and bool(np.any((a > 0) & (a != STATIC_LABEL)))

        if not (has_objects(p_fg) and has_objects(fg)):
            return TravelEstimate.failed("objects", "no labelled objects in view")

        s0, s1 = static(p_fg), static(fg)
        # the features come from observe() where it detected them with the belt's, else from
        # the previous object measurement, else from a detection here: the same either way
        f0, f1 = scenes
        if f0 is None:
            cached = self._object_features
            if (cached is not None and same_frame(cached[0], np.asarray(p_frame))
                    and same_frame(cached[1], np.asarray(p_fg))):
                f0 = cached[2]
            else:
                f0 = self.keypoints.features(p_frame, foreground=s0, roi=self.roi)
        if f1 is None:
            f1 = self.keypoints.features(frame, foreground=s1, roi=self.roi)
            self._object_features = (np.array(frame), np.array(fg), f1)
        est = self.keypoints.estimate(f0, f1)
        if not est.ok:
            est = self.phase.estimate_frames(p_frame, frame, foreground_prev=s0,
                                             foreground_curr=s1, roi=self.roi)
        if not est.ok:
            return est
        sigma = max(est.sigma_px, self.object_bias * abs(est.travel_px))
        return TravelEstimate(est.travel_px, est.dv_px, sigma, est.n_inliers, "objects", True,
                              est.reason)
