"""Printed belt markers are belt: a segmenter that calls them objects is overruled where the
foreground is confined to a marker (seen, or lost from view as it leaves it), never where an
object touches one; ``"auto"`` finds the markers' dictionary.

The frames are drawn here: markers of known ids at known places on a plain belt, shifted by
a known travel, with a foreground that is what a colour threshold makes of them (their dark
cells) plus, where a test needs one, an object of its own.
"""

from __future__ import annotations

import cv2
import numpy as np

from motionstereo.motion.markers import (
    AUTO_FIRST_FRAMES,
    AUTO_INTERVAL,
    LostMarkers,
    MarkerDetector,
    MarkerSearch,
)
from motionstereo.motion.measure import STATIC_LABEL, BeltMotion

SIDE_PX = 48
BELT_DN = 210


def _belt(shift_px: int = 0, *, width: int = 640, dictionary: int = cv2.aruco.DICT_4X4_100,
          ids: range = range(5)) -> np.ndarray:
    """A plain belt 200 px tall with a row of markers every 120 px, moved by ``shift_px``."""
    d = cv2.aruco.getPredefinedDictionary(dictionary)
    belt = np.full((200, width + 1000), BELT_DN, np.uint8)
    for k in ids:
        x0 = 500 + 20 + 120 * k + shift_px
        belt[40 : 40 + SIDE_PX, x0 : x0 + SIDE_PX] = (
            cv2.aruco.generateImageMarker(d, k, SIDE_PX) * 0.75 + 30).astype(np.uint8)
    return cv2.GaussianBlur(belt[:, 500 : 500 + width], (0, 0), 0.7)


def _threshold_labels(frame: np.ndarray) -> np.ndarray:
    """What a colour segmenter makes of the markers: their dark cells are objects (1)."""
    return (frame < BELT_DN - 40).astype(np.uint8)


def test_markers_a_segmenter_calls_objects_are_kept_and_their_pixels_are_belt() -> None:
    frame = _belt()
    labels = _threshold_labels(frame)
    assert labels.sum() > 5 * 200  # the segmenter took every marker for an object
    obs = MarkerDetector("DICT_4X4_100").detect(frame, foreground=labels)
    assert sorted(obs.ids.tolist()) == [0, 1, 2, 3, 4]
    assert obs.on_markers is not None
    # every dark pixel the segmenter labelled is a marker's, and only those
    assert np.array_equal(obs.on_markers, labels != 0)


def test_a_marker_an_object_touches_stays_the_objects() -> None:
    frame = _belt()
    labels = _threshold_labels(frame)
    # an object lying over the corner of marker 2 (x 260..308), reaching beyond it
    cv2.circle(labels, (300, 40), 30, 1, -1)
    frame = frame.copy()
    cv2.circle(frame, (300, 40), 30, 90, -1)
    obs = MarkerDetector("DICT_4X4_100").detect(frame, foreground=labels)
    assert 2 not in obs.ids.tolist()
    assert obs.on_markers is not None
    object_px = np.zeros_like(labels)
    cv2.circle(object_px, (300, 40), 30, 1, -1)
    assert not (obs.on_markers & (object_px != 0)).any()
    # the static surroundings' label is no object: a marker beside them is kept
    labels_static = _threshold_labels(_belt())
    labels_static[:, 620:] = STATIC_LABEL
    kept = MarkerDetector("DICT_4X4_100").detect(_belt(), foreground=labels_static)
    assert sorted(kept.ids.tolist()) == [0, 1, 2, 3, 4]


def test_markers_leaving_the_view_stay_belt() -> None:
    """Marker 4 (x 500..548) leaves the 560 px view at 12 px a frame: cut by the edge it is
    not decoded, and its part in view is predicted from its last sighting."""
    detector, lost = MarkerDetector("DICT_4X4_100"), LostMarkers()
    cut_frames = 0
    for k in range(8):
        frame = _belt(12 * k, width=560)
        labels = _threshold_labels(frame)
        obs = lost.step(detector.detect(frame, foreground=labels), labels, width_px=560)
        x4 = 20 + 120 * 4 + 12 * k
        if x4 + SIDE_PX > 560 and x4 < 560:  # marker 4 is cut by the view's edge
            cut_frames += 1
            assert 4 not in obs.ids.tolist()
            cut = labels[:, x4:] != 0
            assert cut.any() and obs.on_markers is not None
            assert obs.on_markers[:, x4:][cut].all(), k
        assert obs.on_markers is None or not (obs.on_markers & (labels == 0)).any()
    assert cut_frames >= 3


def test_auto_finds_the_dictionary_and_ignores_single_codes() -> None:
    search = MarkerSearch()
    assert search.offer(_belt(dictionary=cv2.aruco.DICT_5X5_100)) == "DICT_5X5_1000"
    assert search.found_at == 0
    lone = MarkerSearch()
    for _ in range(AUTO_INTERVAL + 2):
        assert lone.offer(_belt(ids=range(1))) is None
    # the first frames and then one every AUTO_INTERVAL are looked at
    assert lone.frames_searched == AUTO_FIRST_FRAMES + 1


def test_belt_motion_auto_measures_travel_on_the_markers() -> None:
    motion = BeltMotion(marker_dictionary="auto", use_keypoints=False)
    estimates = []
    for k in range(4):
        frame = _belt(7 * k)
        estimates.append(motion.measure(frame, foreground=_threshold_labels(frame)))
    assert motion.marker_dictionary == "DICT_4X4_1000"
    for est in estimates[1:]:
        assert est.ok and est.source == "markers"
        assert abs(est.travel_px - 7.0) < 0.05


def test_the_runs_belt_columns_give_markers_in_the_whole_frames_coordinates() -> None:
    """The run measures the travel on the belt ROI's columns of a wider grid
    (``_OnBeltColumns``): the markers' pixels come back in the whole frame, where the label
    map they clear lies."""
    from motionstereo.pipeline.monocular import _OnBeltColumns

    belt = _belt(width=640)
    frame = np.full((200, 840), BELT_DN, np.uint8)
    frame[:, 100:740] = belt
    labels = _threshold_labels(frame)
    columns = _OnBeltColumns(BeltMotion(marker_dictionary="DICT_4X4_100"), slice(100, 740))
    obs = columns.observe(frame, foreground=labels)
    assert sorted(obs.markers.ids.tolist()) == [0, 1, 2, 3, 4]
    assert obs.markers.on_markers.shape == frame.shape
    assert np.array_equal(obs.markers.on_markers, labels != 0)
