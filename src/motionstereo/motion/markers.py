"""Belt motion from ArUco markers fixed on the belt (OpenCV 5 ``cv2.aruco.ArucoDetector``).

A marker's id is a belt-fixed identity, so the travel between two frames is the mean u-offset
of the corners of the markers seen in both (no matching ambiguity, no texture needed), and the
spread of the per-marker offsets is the uncertainty. :class:`MarkerBeltLocator` also keeps each
marker's belt coordinate from its first sighting, giving an absolute belt position per frame
that does not accumulate frame-to-frame error while any known marker is in view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from motionstereo.errors import InputError
from motionstereo.motion.estimate import STATIC_LABEL, Roi, TravelEstimate, as_float_gray, as_gray
from motionstereo.motion.marker_layout import (
    MarkerRows,
    marker_levels,
    quad_mask,
    quad_side,
    quad_window,
    visible_marker_pixels,
)
from motionstereo.motion.phase import refine_translation

SOURCE = "markers"

_REFINE = {
    "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
    "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
    "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
    "none": cv2.aruco.CORNER_REFINE_NONE,
}


@dataclass(frozen=True)
class MarkerObservation:
    """Markers detected in one aligned frame.

    Attributes:
        ids: ``(N,)`` int marker ids.
        corners_px: ``(N, 4, 2)`` float64 corner positions ``(u, v)`` in OpenCV's order.
        on_markers: ``(H, W)`` bool, the foreground pixels that are the kept markers
            themselves (a segmenter that calls a printed marker an object), to be read as
            belt; None when no foreground was given or none lay on a marker.
        touched_ids: ``(M,)`` int ids of the markers decoded whole but touched by the
            foreground beyond themselves (an object beside a marker, or a tag printed on an
            object): not used for the travel; :class:`MarkerMemory` tells which lie on the
            belt.
        touched_corners_px: ``(M, 4, 2)`` their corners.
    """

    ids: np.ndarray
    corners_px: np.ndarray
    on_markers: np.ndarray | None = None
    touched_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    touched_corners_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 2)))

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def as_dict(self) -> dict[int, np.ndarray]:
        """``{id: (4, 2) corners}``; a duplicated id (two markers alike) is left out."""
        ids, counts = np.unique(self.ids, return_counts=True)
        single = set(ids[counts == 1].tolist())
        return {int(i): c for i, c in zip(self.ids, self.corners_px, strict=True)
                if int(i) in single}


class MarkerDetector:
    """ArUco detection with sub-pixel corners.

    Args:
        dictionary: name of an OpenCV predefined dictionary, e.g. ``"DICT_4X4_100"``.
        refinement: corner refinement, ``"subpix"``, ``"contour"``, ``"apriltag"`` or
            ``"none"``.
        refine_window_px: half-size of the sub-pixel refinement window.
        pad_px: bright margin added around the frame before detection.
    """

    def __init__(
        self,
        dictionary: str = "DICT_4X4_100",
        *,
        refinement: str = "subpix",
        refine_window_px: int = 4,
        pad_px: int = 8,
    ) -> None:
        self.pad_px = int(pad_px)
        key = dictionary.upper()
        if not key.startswith("DICT_"):
            key = "DICT_" + key
        if not hasattr(cv2.aruco, key):
            raise InputError(f"unknown ArUco dictionary {dictionary!r}")
        if refinement not in _REFINE:
            raise InputError(f"unknown corner refinement {refinement!r} ({sorted(_REFINE)})")
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = _REFINE[refinement]
        params.cornerRefinementWinSize = int(refine_window_px)
        params.cornerRefinementMaxIterations = 50
        params.cornerRefinementMinAccuracy = 0.001
        self.dictionary = key
        self._patterns: dict[int, np.ndarray] = {}
        self._detector = cv2.aruco.ArucoDetector(
            cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, key)), params
        )

    def pattern(self, marker_id: int) -> np.ndarray | None:
        """``(S, S)`` uint8 image of marker ``marker_id`` (0 black, 255 white, 8 px a bit,
        its border included); None for an id beyond the dictionary."""
        if marker_id not in self._patterns:
            d = self._detector.getDictionary()
            if not 0 <= marker_id < len(d.bytesList):
                return None
            self._patterns[marker_id] = cv2.aruco.generateImageMarker(
                d, int(marker_id), 8 * (d.markerSize + 2))
        return self._patterns[marker_id]

    def detect(
        self,
        frame: np.ndarray,
        *,
        foreground: np.ndarray | None = None,
        roi: Roi | None = None,
    ) -> MarkerObservation:
        """Markers in one aligned frame; those whose centre lies outside the ROI, and those
        the foreground touches beyond the marker itself, are dropped (an object over a
        marker moves its apparent corners). A foreground region that lies within a marker
        (grown by :data:`MARKER_GROW` of its side) is the marker, seen by a segmenter as an
        object: the marker is kept and the region returned as ``on_markers``. Those dropped
        for the foreground's touch, decoded whole, are ``touched_ids``.

        Args:
            frame: ``(H, W)`` or ``(H, W, 3)`` aligned image.
            foreground: optional ``(H, W)`` map, non-zero on objects (a label map's
                ``STATIC_LABEL``, the static surroundings, is no object).
            roi: optional ``(x0, y0, w, h)``.

        Returns:
            The :class:`MarkerObservation`.
        """
        gray = as_gray(frame)
        # a bright frame around the image gives markers that touch the border (a tight ROI)
        # the quiet zone the detector needs; quads reaching the border itself are cut markers
        pad = int(self.pad_px)
        bright = int(np.percentile(gray, 95)) if gray.size else 255
        padded = cv2.copyMakeBorder(gray, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=bright)
        corners, ids, _ = self._detector.detectMarkers(padded)
        if ids is None or len(ids) == 0:
            return MarkerObservation(np.zeros(0, int), np.zeros((0, 4, 2)))
        ids = np.asarray(ids).ravel().astype(int)
        c = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2) - pad
        h, w = gray.shape
        inside = np.all((c[..., 0] >= 0.5) & (c[..., 0] <= w - 1.5)
                        & (c[..., 1] >= 0.5) & (c[..., 1] <= h - 1.5), axis=1)
        ids, c = ids[inside], c[inside]
        if roi is not None:  # markers along the belt's edges may reach past the ROI's inset
            x0, y0, rw, rh = (float(v) for v in roi)
            centre = c.mean(axis=1)
            keep = ((centre[:, 0] >= x0) & (centre[:, 0] < x0 + rw)
                    & (centre[:, 1] >= y0) & (centre[:, 1] < y0 + rh))
            ids, c = ids[keep], c[keep]
        if foreground is None or len(ids) == 0:
            return MarkerObservation(ids, c)
        keep, on_markers = markers_clear_of_objects(c, _objects(foreground))
        return MarkerObservation(ids[keep], c[keep], on_markers if on_markers.any() else None,
                                 ids[~keep], c[~keep])


#: the dictionaries ``"auto"`` looks for, each family's largest (its smaller dictionaries
#: are its first ids)
AUTO_DICTIONARIES = ("DICT_4X4_1000", "DICT_5X5_1000", "DICT_6X6_1000", "DICT_7X7_1000",
                     "DICT_ARUCO_ORIGINAL", "DICT_APRILTAG_36h11")
#: markers of one dictionary, with distinct ids, in a frame's ROI for ``"auto"`` to take
#: it: single codes turn up by chance on textured objects (one 4X4 code on a fish of
#: `sea-fish-round` in 2 of 12 frames, of `sea-fisheye` in 1; none on the textured belts of
#: `lab`, `lab-grey`, `mixed-grey` or `oblique`); the `markers` preset shows 14-16
AUTO_MIN_MARKERS = 4
#: ``"auto"`` looks at the first frames, then at one every this many (a search costs about
#: 30 ms at 1280x720: 3 in a 60-frame clip)
AUTO_FIRST_FRAMES = 2
AUTO_INTERVAL = 30


class MarkerSearch:
    """Finds which ArUco dictionary, if any, the belt's markers are printed in
    (:data:`AUTO_DICTIONARIES`, in one detection: ``detectMarkersMultiDict``).

    It looks at the first :data:`AUTO_FIRST_FRAMES` frames offered, then at one every
    :data:`AUTO_INTERVAL`, and takes a dictionary once a frame shows
    :data:`AUTO_MIN_MARKERS` of its markers (distinct ids) in the ROI. Markers fewer or
    sparser than that are not found: name their dictionary.

    Attributes:
        found: the dictionary's name, None until found.
        found_at: the number of the frame (counted from 0 as offered) it was found at.
        frames_searched: frames looked at.
    """

    def __init__(self) -> None:
        dictionaries = [cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
                        for name in AUTO_DICTIONARIES]
        self._detector = cv2.aruco.ArucoDetector(dictionaries[0],
                                                 cv2.aruco.DetectorParameters())
        self._detector.setDictionaries(dictionaries)
        self.found: str | None = None
        self.found_at: int | None = None
        self.frames_searched = 0
        self._offered = 0

    def offer(self, frame: np.ndarray, *, roi: Roi | None = None) -> str | None:
        """Look at the next frame (when on the schedule).

        Args:
            frame: ``(H, W)`` or ``(H, W, 3)`` aligned frame.
            roi: ``(x0, y0, w, h)`` of the belt; markers whose centre lies outside it are
                not counted.

        Returns:
            The dictionary found (this frame or earlier), or None.
        """
        k = self._offered
        self._offered += 1
        if self.found is not None or not (k < AUTO_FIRST_FRAMES or k % AUTO_INTERVAL == 0):
            return self.found
        self.frames_searched += 1
        corners, ids, _, which = self._detector.detectMarkersMultiDict(as_gray(frame))
        seen: dict[int, set[int]] = {}
        if ids is not None and len(ids):
            centres = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2).mean(axis=1)
            for (u, v), i, d in zip(centres, np.ravel(ids), np.ravel(which), strict=True):
                if roi is None or (roi[0] <= u < roi[0] + roi[2] and roi[1] <= v < roi[1] + roi[3]):
                    seen.setdefault(int(d), set()).add(int(i))
        for d, i in seen.items():
            if len(i) >= AUTO_MIN_MARKERS:
                self.found, self.found_at = AUTO_DICTIONARIES[d], k
                break
        return self.found


#: a foreground region within a marker's quad grown by this fraction of its side plus
#: :data:`MARKER_GROW_PX` is the marker itself: its quiet zone, blur and the segmenter's
#: margin reach that far
MARKER_GROW = 0.15
#: growth of a marker's quad beyond :data:`MARKER_GROW` of its side, px: the segmenter's
#: margin (3 px) and the motion blur along the travel (the `markers` preset at 640x360, 27 px
#: markers: their regions reached 4-6 px past the quad along the travel, 3 across)
MARKER_GROW_PX = 6


def _objects(foreground: np.ndarray) -> np.ndarray:
    """``(H, W)`` bool objects of a foreground map: a boolean map as it is; a label map's
    non-zero labels but ``STATIC_LABEL`` (the static surroundings)."""
    fg = np.asarray(foreground)
    return fg if fg.dtype == bool else (fg != 0) & (fg != STATIC_LABEL)


def markers_clear_of_objects(corners_px: np.ndarray, foreground: np.ndarray
                             ) -> tuple[np.ndarray, np.ndarray]:
    """Which markers no object touches, and the foreground that is the markers themselves.

    A marker is kept when every foreground region (8-connected) that reaches its quad or
    the two pixels around it lies inside the quad grown by :data:`MARKER_GROW` of its side
    and :data:`MARKER_GROW_PX`: such a region is the printed marker, not an object over it.

    Args:
        corners_px: ``(N, 4, 2)`` marker corners, px.
        foreground: ``(H, W)`` bool, non-belt pixels.

    Returns:
        ``(keep, on_markers)``: ``(N,)`` bool, and ``(H, W)`` bool, the foreground regions
        found to be kept markers.
    """
    fg = np.asarray(foreground, dtype=bool)
    on_markers = np.zeros(fg.shape, bool)
    keep = np.zeros(len(corners_px), bool)
    if not fg.any():
        keep[:] = True
        return keep, on_markers
    n, comp, stats, _ = cv2.connectedComponentsWithStats(fg.astype(np.uint8), connectivity=8)
    area = stats[:, cv2.CC_STAT_AREA]
    h, w = fg.shape
    regions: list[tuple[tuple[slice, slice], np.ndarray, np.ndarray]] = []
    for k, quad in enumerate(corners_px):
        grow = MARKER_GROW * quad_side(quad) + MARKER_GROW_PX
        x0, y0 = (max(int(v - grow) - 2, 0) for v in quad.min(axis=0))
        x1, y1 = (int(v + grow) + 3 for v in quad.max(axis=0))
        window = (slice(y0, min(y1, h)), slice(x0, min(x1, w)))
        local = quad - (x0, y0)
        shape = comp[window].shape
        grown = (quad_mask(shape, local, grow_px=grow) != 0) & fg[window]
        near = (quad_mask(shape, local, grow_px=2.0) != 0) & fg[window]
        touching = np.unique(comp[window][near])
        inside = np.bincount(comp[window][grown], minlength=n)
        if np.all(inside[touching] == area[touching]):
            keep[k] = True
            region = grown & np.isin(comp[window], touching)
            away = cv2.distanceTransform((quad_mask(shape, local) == 0).astype(np.uint8),
                                         cv2.DIST_L2, 3)
            regions.append((window, region, away))
    for window, region in _within_the_markers_reach(regions):
        on_markers[window] |= region
    return keep, on_markers


#: the foreground confined to a marker's reach is the marker's within the farthest its
#: fellow markers' regions reach, plus this (px); beyond, with at least
#: :data:`OWN_OBJECT_PX` pixels, it is an object of its own lying beside it
REACH_SLACK_PX = 2
#: (see :data:`REACH_SLACK_PX`)
OWN_OBJECT_PX = 6


def _within_the_markers_reach(
    regions: list[tuple[tuple[slice, slice], np.ndarray, np.ndarray]],
) -> list[tuple[tuple[slice, slice], np.ndarray]]:
    """The markers' regions ``(window, region, distance from the quad)`` cut to the reach
    that the markers' blur and the segmenter's margin give them all: the median over the
    markers of how far each region reaches (with 3 or more markers; otherwise the regions
    as they are). A small object lying beside a marker, joined to it, reaches further than
    the others' regions; its pixels beyond :data:`REACH_SLACK_PX` of theirs stay it."""
    if len(regions) < 3:
        return [(window, region) for window, region, _ in regions]
    reach = float(np.median([away[region].max() if region.any() else 0.0
                             for _, region, away in regions]))
    out = []
    for window, region, away in regions:
        beyond = region & (away > reach + REACH_SLACK_PX)
        if beyond.sum() >= OWN_OBJECT_PX:
            region = region & (away <= reach + 1)
        out.append((window, region))
    return out


#: a marker an object touches is printed on it (a tag on a parcel) when it moves further
#: than the belt since its first sighting by more than this many px along the travel (a
#: marker's centre, from its corners, scatters by up to 0.9 px at 27 px markers in H.264:
#: the `markers` preset at 640x360) ...
TOUCHED_TOLERANCE_PX = 1.0
#: ... plus this fraction of the belt's travel since: a point h above the belt, Z below the
#: camera, moves (Z / (Z - h)) times as far in the aligned image, so 0.006 is 4.5 mm at
#: Z 750 mm (a tag on a 50 mm parcel is told after 16 px of travel, on a 20 mm one after 48)
TOUCHED_TOLERANCE = 0.006
#: ... or when the foreground encloses it: this share of the ring around it, beyond its own
#: reach (:data:`MARKER_GROW`), is foreground (a marker beside an object has the object on
#: one side, two in a corner)
TOUCHED_ENCLOSED_SHARE = 0.6
#: the pixels of a touched marker on the belt that become belt: its quad grown by this
#: (px; its corners' precision and the blur), never the neighbour's pixels beyond
TOUCHED_GROW_PX = 2.0


@dataclass
class MarkerMemory:
    """What the markers of earlier frames tell about the current one.

    Markers lost from view (cut by the view's edge as they leave it, a marker under an
    object): each one's last quad moved by the belt's travel since (the markers seen in both
    of two frames give it). Their foreground, where confined to them, is the markers'
    (:func:`markers_clear_of_objects`).

    Markers an object touches (decoded whole, ``touched_ids``): one printed on an object (a
    tag on a parcel) stands above the belt, so it moves further than the belt
    (:data:`TOUCHED_TOLERANCE_PX`, :data:`TOUCHED_TOLERANCE`: then it stays the object's
    from then on), and the object's outline encloses it (:data:`TOUCHED_ENCLOSED_SHARE`).
    One that does neither lies on the belt beside the object, and its quad is belt.

    Markers an object hides in part (not decoded at all): where the layout of those decoded
    (:class:`~motionstereo.motion.marker_layout.MarkerRows`) puts one under an object, the
    object's pixels that look like its pattern are the marker
    (:func:`~motionstereo.motion.marker_layout.visible_marker_pixels`; given the frame and
    the detector that draws the patterns).

    Attributes:
        quads_px: ``{id: (4, 2)}`` predicted corners of the markers lost.
        touched_on_belt: ids of the touched markers on the belt (in the last frame).
        rows: the markers' layout.
        hidden_px: pixels found to be hidden markers' in the last frame.
    """

    quads_px: dict[int, np.ndarray] = field(default_factory=dict)
    touched_on_belt: set[int] = field(default_factory=set)
    rows: MarkerRows = field(default_factory=MarkerRows)
    hidden_px: int = 0
    _last: MarkerObservation | None = None
    #: the belt's position (u, v) since the layout was started, px
    _position: np.ndarray = field(default_factory=lambda: np.zeros(2))
    #: id -> (centre at its first sighting, the belt's travel since), px
    _touched: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    #: touched markers found to move further than the belt
    _raised: set[int] = field(default_factory=set)

    def reset(self) -> None:
        """Forget the markers (e.g. after a cut in the video)."""
        self.quads_px, self._last, self._touched = {}, None, {}
        self.touched_on_belt, self._raised = set(), set()
        self.rows.reset()
        self._position = np.zeros(2)

    def step(self, curr: MarkerObservation, foreground: np.ndarray | None, *,
             width_px: int, frame: np.ndarray | None = None,
             detector: MarkerDetector | None = None) -> MarkerObservation:
        """Advance to a new frame.

        Args:
            curr: its markers (:meth:`MarkerDetector.detect`).
            foreground: its ``(H, W)`` map, non-zero on objects (``STATIC_LABEL`` is none),
                or None.
            width_px: its width: quads wholly beyond it are forgotten.
            frame: its ``(H, W)`` grey image, to look for hidden markers in (None: none
                looked for).
            detector: the detector of ``curr``, which draws the markers' patterns.

        Returns:
            ``curr`` with the foreground on the lost markers, on the quads of the touched
            markers on the belt and on the hidden markers' visible parts added to
            ``on_markers``.
        """
        last, self._last = self._last, curr
        travel = travel_from_markers(last, curr) if last is not None else None
        shift = None if travel is None or not travel.ok else np.array(
            [travel.travel_px, travel.dv_px])
        if shift is None:
            self.quads_px, self._touched, self._raised = {}, {}, set()
            self.rows.reset()
            self._position = np.zeros(2)
        else:
            self._position = self._position + shift
        seen, touched = curr.as_dict(), _touched_quads(curr)
        # (a marker beside an object, decoded and found on the belt, places its row too)
        self.rows.learn({**seen, **{i: q for i, q in touched.items()
                                    if i in self.touched_on_belt}}, self._position)
        self._follow_touched(touched, shift)
        self._touched = {i: (c, t) for i, (c, t) in self._touched.items()
                         if -width_px <= c[0] + t[0] < 2 * width_px}
        self._raised &= set(self._touched)
        if shift is not None:
            last_quads = {**last.as_dict(), **{i: q for i, q in _touched_quads(last).items()
                                               if i in self.touched_on_belt}}
            moved = {i: q + shift for i, q in {**self.quads_px, **last_quads}.items()
                     if i not in seen and i not in touched}
            self.quads_px = {i: q for i, q in moved.items()
                             if q[:, 0].max() >= 0 and q[:, 0].min() < width_px}
        if foreground is None:
            return curr
        objects = _objects(foreground)
        beside = {i for i, q in touched.items()
                  if i not in self._raised and not _enclosed(objects, q)}
        self.touched_on_belt = {i for i in self.touched_on_belt if i in self.quads_px} | beside
        on_markers = np.zeros(objects.shape, bool)
        beside_quads = {i: q for i, q in {**self.quads_px, **touched}.items()
                        if i in self.touched_on_belt}
        for quad in beside_quads.values():
            window, grown = quad_window(objects.shape, quad, grow_px=TOUCHED_GROW_PX)
            on_markers[window] |= grown & objects[window]
        lost = {i: q for i, q in self.quads_px.items() if i not in self.touched_on_belt}
        if lost:
            keep, on_lost = markers_clear_of_objects(np.stack(list(lost.values())), objects)
            if keep.any():
                on_markers |= on_lost
        self.hidden_px = 0
        if frame is not None and detector is not None:
            gray = as_gray(frame)
            levels = _Levels(gray, seen)
            hidden = _patterns_in(self.rows.predict(self._position, set(seen) | set(touched)),
                                  objects, gray, detector, levels)
            self.hidden_px = int((hidden & ~on_markers).sum())
            # a touched marker's edges and margin, between it and the object beside it
            on_markers |= hidden | _patterns_in(beside_quads, objects, gray, detector, levels)
        if not on_markers.any():
            return curr
        if curr.on_markers is not None:
            on_markers |= curr.on_markers
        return replace(curr, on_markers=on_markers)

    def _follow_touched(self, touched: dict[int, np.ndarray], shift: np.ndarray | None
                        ) -> None:
        """Move the touched markers' tracks by the belt's ``shift`` (None: start afresh) and
        find those of the frame's ``touched`` (``{id: (4, 2)}``) that move further than the
        belt."""
        if shift is not None:
            self._touched = {i: (c, t + shift) for i, (c, t) in self._touched.items()}
        for i, quad in touched.items():
            centre = quad.mean(axis=0)
            if i not in self._touched:
                self._touched[i] = (centre, np.zeros(2))
                continue
            first, travelled = self._touched[i]
            ahead = abs(centre[0] - first[0] - travelled[0])
            if ahead > TOUCHED_TOLERANCE_PX + TOUCHED_TOLERANCE * abs(travelled[0]):
                self._raised.add(i)


def _enclosed(objects: np.ndarray, quad: np.ndarray) -> bool:
    """Whether the foreground ``objects`` (``(H, W)`` bool) covers
    :data:`TOUCHED_ENCLOSED_SHARE` of the ring around ``quad`` (``(4, 2)`` px) beyond the
    marker's own reach: a quarter of its side wide."""
    side = quad_side(quad)
    inner = MARKER_GROW * side + MARKER_GROW_PX
    outer = inner + 0.25 * side
    h, w = objects.shape
    x0, y0 = (max(int(v - outer) - 2, 0) for v in quad.min(axis=0))
    x1, y1 = (min(int(v + outer) + 3, n) for v, n in zip(quad.max(axis=0), (w, h), strict=True))
    if x1 <= x0 or y1 <= y0:
        return False
    local = quad - (x0, y0)
    shape = (y1 - y0, x1 - x0)
    ring = (quad_mask(shape, local, grow_px=outer) != 0) & (
        quad_mask(shape, local, grow_px=inner) == 0)
    return bool(ring.any()) and float(objects[y0:y1, x0:x1][ring].mean()) >= \
        TOUCHED_ENCLOSED_SHARE


class _Levels:
    """The black and white levels of a frame's decoded markers
    (:func:`~motionstereo.motion.marker_layout.marker_levels`), found when first asked for
    (most frames have no marker an object touches)."""

    def __init__(self, gray: np.ndarray, quads: dict[int, np.ndarray]) -> None:
        self._gray, self._quads = gray, quads
        self._levels: tuple[float, float] | None = None
        self._found = False

    def __call__(self) -> tuple[float, float] | None:
        if not self._found:
            self._levels, self._found = marker_levels(self._gray, self._quads), True
        return self._levels


def _patterns_in(quads: dict[int, np.ndarray], objects: np.ndarray, gray: np.ndarray,
                 detector: MarkerDetector, levels: _Levels) -> np.ndarray:
    """``(H, W)`` bool, the ``objects`` pixels that look like the markers ``quads`` (``{id:
    (4, 2)}``; :func:`~motionstereo.motion.marker_layout.visible_marker_pixels`)."""
    out = np.zeros(objects.shape, bool)
    for i, quad in quads.items():
        grow = MARKER_GROW * quad_side(quad) + MARKER_GROW_PX
        window, grown = quad_window(objects.shape, quad, grow_px=grow)
        if not (grown & objects[window]).any():
            continue  # (no object by it; or beyond the frame)
        pattern = detector.pattern(i)
        if pattern is None or levels() is None:
            continue
        found = visible_marker_pixels(gray, objects, quad, pattern, levels(), grow_px=grow)
        if found is not None:
            window, pixels = found
            out[window] |= pixels
    return out


def _touched_quads(observation: MarkerObservation) -> dict[int, np.ndarray]:
    """``{id: (4, 2)}`` of an observation's touched markers (a duplicated id left out)."""
    ids, counts = np.unique(observation.touched_ids, return_counts=True)
    single = set(ids[counts == 1].tolist())
    return {int(i): q for i, q in zip(observation.touched_ids,
                                      observation.touched_corners_px, strict=True)
            if int(i) in single}


def travel_from_markers(
    prev: MarkerObservation,
    curr: MarkerObservation,
    *,
    min_markers: int = 1,
    max_dv_px: float = 2.0,
    corner_sigma_px: float = 0.05,
) -> TravelEstimate:
    """Travel between two frames from the markers seen in both.

    Args:
        prev: markers of the earlier frame.
        curr: markers of the later frame.
        min_markers: fewer common markers and the estimate fails.
        max_dv_px: markers whose v-offset differs from the median by more are dropped (a
            misdetection or a marker under an object's edge).
        corner_sigma_px: assumed corner precision, the floor of the uncertainty.

    Returns:
        A :class:`TravelEstimate` with ``source="markers"``; ``n_inliers`` counts corners.
    """
    a, b = prev.as_dict(), curr.as_dict()
    common = sorted(set(a) & set(b))
    if len(common) < min_markers:
        return TravelEstimate.failed(SOURCE, f"{len(common)} marker(s) seen in both frames")
    offs = np.array([(b[i] - a[i]) for i in common])  # (M, 4, 2)
    per_marker = offs.mean(axis=1)
    dv_med = np.median(per_marker[:, 1])
    good = np.abs(per_marker[:, 1] - dv_med) <= max_dv_px
    du_med = np.median(per_marker[good, 0]) if good.any() else 0.0
    # a marker whose du disagrees strongly with the rest (misidentified) is dropped too
    if good.sum() >= 3:
        mad = 1.4826 * np.median(np.abs(per_marker[good, 0] - du_med))
        good &= np.abs(per_marker[:, 0] - du_med) <= max(5 * mad, 0.5)
    if good.sum() < min_markers:
        return TravelEstimate.failed(SOURCE, "markers disagree in v")
    corners = offs[good].reshape(-1, 2)
    du = float(corners[:, 0].mean())
    dv = float(corners[:, 1].mean())
    m = int(good.sum())
    if m >= 3:
        sigma = float(per_marker[good, 0].std(ddof=1)) / math.sqrt(m)
    else:
        sigma = float(corners[:, 0].std(ddof=1)) / math.sqrt(len(corners))
    sigma = max(sigma, corner_sigma_px / math.sqrt(len(corners)))
    return TravelEstimate(du, dv, sigma, len(corners), SOURCE, True)


@dataclass
class MarkerBeltLocator:
    """Absolute belt position from markers with belt-fixed ids.

    Each marker's belt coordinate (its corners' u minus the belt position) is fixed at its first
    sighting; the position of a later frame is the mean over known markers of
    ``u - belt_coordinate``. New markers are learnt from the position that the known ones give,
    so the position stays consistent as markers enter and leave the view.

    Attributes:
        belt_coords_px: ``{id: (4, 2)}`` corner coordinates in the belt frame (px at position
            0, i.e. the image of the first frame).
    """

    belt_coords_px: dict[int, np.ndarray] = field(default_factory=dict)
    corner_sigma_px: float = 0.05

    def update(
        self, observation: MarkerObservation, *, position_px: float | None = None
    ) -> tuple[float, float, int]:
        """Locate the belt in one frame and learn the new markers.

        Args:
            observation: the frame's markers.
            position_px: the belt position to learn new markers from when no known marker is
                in view (e.g. the tracker's prediction); ignored otherwise.

        Returns:
            ``(position_px, sigma_px, n_known)``; position NaN when no known marker is in
            view and ``position_px`` was not given.
        """
        obs = observation.as_dict()
        known = [i for i in obs if i in self.belt_coords_px]
        if known:
            per = np.array([(obs[i][:, 0] - self.belt_coords_px[i][:, 0]).mean() for i in known])
            pos = float(per.mean())
            if len(per) >= 3:
                sigma = float(per.std(ddof=1)) / math.sqrt(len(per))
            else:
                sigma = self.corner_sigma_px / math.sqrt(2 * len(per))
            sigma = max(sigma, self.corner_sigma_px / math.sqrt(4 * len(per)))
        elif not self.belt_coords_px and position_px is None:
            pos, sigma = 0.0, 0.0  # the first frame defines the origin
        elif position_px is not None:
            pos, sigma = float(position_px), math.nan
        else:
            return math.nan, math.inf, 0
        for i, quad in obs.items():
            if i not in self.belt_coords_px:
                coords = quad.copy()
                coords[:, 0] -= pos
                self.belt_coords_px[i] = coords
        return pos, sigma, len(known)


def marker_regions(shape: tuple[int, int], observation: MarkerObservation, ids: list[int],
                   *, margin_px: int = 3) -> np.ndarray:
    """Boolean map covering the given markers' quads grown by ``margin_px`` (their white
    border carries the edges that locate them)."""
    m = np.zeros(shape, np.uint8)
    obs = observation.as_dict()
    for i in ids:
        quad = obs[i]
        c = quad.mean(axis=0)
        grown = c + (quad - c) * (1 + 2 * margin_px / max(np.ptp(quad[:, 0]), 1.0))
        cv2.fillConvexPoly(m, np.rint(grown).astype(np.int32), 1)
    return m != 0


def refine_travel_on_markers(
    prev_frame: np.ndarray,
    curr_frame: np.ndarray,
    prev: MarkerObservation,
    curr: MarkerObservation,
    coarse: TravelEstimate,
    *,
    margin_px: int = 3,
) -> TravelEstimate:
    """Refine a marker travel by direct (Gauss-Newton) alignment of the marker patches.

    The corner detector is biased by the corners' sub-pixel phase; aligning every pixel of the
    markers' patches is not. Falls back to ``coarse`` when the alignment fails or wanders.

    Args:
        prev_frame, curr_frame: the two aligned frames.
        prev, curr: their marker observations.
        coarse: the corner-based estimate (:func:`travel_from_markers`).
        margin_px: patch margin around each marker quad.

    Returns:
        The refined :class:`TravelEstimate` (``source="markers"``).
    """
    if not coarse.ok:
        return coarse
    common = sorted(set(prev.as_dict()) & set(curr.as_dict()))
    a = as_float_gray(prev_frame, "prev_frame")
    b = as_float_gray(curr_frame, "curr_frame")
    vp = marker_regions(a.shape, prev, common, margin_px=margin_px)
    vc = marker_regions(b.shape, curr, common, margin_px=margin_px)
    d, cov, _n, _ = refine_translation(a, b, vp, vc, (coarse.travel_px, coarse.dv_px))
    if not np.all(np.isfinite(cov)) or abs(d[0] - coarse.travel_px) > 0.5:
        return coarse
    sigma = max(float(math.sqrt(max(cov[0, 0], 0.0))), 0.005)
    return TravelEstimate(float(d[0]), float(d[1]), sigma, coarse.n_inliers, SOURCE, True,
                          "refined on marker patches")
