"""Printed belt markers are belt: a segmenter that calls them objects is overruled where the
foreground is confined to a marker (seen, or lost from view as it leaves it), and on the
quad of a marker an object lies beside, never where an object covers one or on a tag printed
on an object; ``"auto"`` finds the markers' dictionary.

The frames are drawn here: markers of known ids at known places on a plain belt, shifted by
a known travel, with a foreground that is what a colour threshold makes of them (their dark
cells) plus, where a test needs one, an object of its own.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from motionstereo.motion.markers import (
    AUTO_FIRST_FRAMES,
    AUTO_INTERVAL,
    MarkerDetector,
    MarkerMemory,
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
    detector, lost = MarkerDetector("DICT_4X4_100"), MarkerMemory()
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


def _with_object(frame: np.ndarray, box: tuple[int, int, int, int], *, tag: int | None = None,
                 tag_at: tuple[int, int] = (0, 0)) -> np.ndarray:
    """``frame`` with a dark object ``(x0, y0, x1, y1)`` drawn on it, and on that a marker
    ``tag`` (4X4_100) at ``tag_at`` when given."""
    out = frame.copy()
    x0, y0, x1, y1 = box
    out[y0:y1, x0:x1] = 90
    if tag is not None:
        d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_100)
        u, v = tag_at
        # a white quiet zone around it, as printed on a label
        out[v - 8 : v + SIDE_PX + 8, u - 8 : u + SIDE_PX + 8] = BELT_DN
        out[v : v + SIDE_PX, u : u + SIDE_PX] = (
            cv2.aruco.generateImageMarker(d, tag, SIDE_PX) * 0.75 + 30).astype(np.uint8)
    return out


def _segmented(frame: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    """A segmenter's labels: the dark cells, and the object ``box`` whole, grown by a 3 px
    margin (which joins the object to a marker 3 px beside it)."""
    labels = _threshold_labels(frame)
    x0, y0, x1, y1 = box
    labels[y0:y1, x0:x1] = 1
    return cv2.dilate(labels, np.ones((7, 7), np.uint8))


def test_a_marker_an_object_lies_beside_is_belt_and_the_object_keeps_its_own_pixels() -> None:
    """Marker 2 (x 260..308 at the start) with an object 3 px beside it: their regions
    join, so the marker is not used for the travel, yet its quad is belt in every frame,
    and none of the object's pixels is."""
    detector, memory = MarkerDetector("DICT_4X4_100"), MarkerMemory()
    for k in range(6):
        box = (311 + 7 * k, 30, 368 + 7 * k, 110)
        frame = _with_object(_belt(7 * k), box)
        labels = _segmented(frame, box)
        obs = memory.step(detector.detect(frame, foreground=labels), labels, width_px=640)
        assert 2 not in obs.ids.tolist() and obs.touched_ids.tolist() == [2], k
        quad = np.zeros_like(labels)
        quad[40:88, 260 + 7 * k : 308 + 7 * k] = 1
        assert obs.on_markers is not None
        # every labelled pixel of the quad is belt (the marker's light cells were already)
        assert (obs.on_markers | (labels == 0))[quad != 0].all(), k
        x0, y0, x1, y1 = box
        assert not obs.on_markers[y0:y1, x0:x1].any(), k
    assert memory.touched_on_belt == {2}


def test_a_tag_printed_on_an_object_stays_the_objects() -> None:
    """Two parcels with tag 7 on them, moving 8 px a frame on a belt moving 7 (a parcel
    about 90 mm tall under a camera 750 mm up): one tag in the middle of its parcel (the
    outline encloses it: the object's from the first frame), one at its parcel's edge (not
    enclosed: taken for belt until it has run ahead of the belt, from the second frame)."""
    for tag_u, box_x0, first_judged in ((330, 300, 0), (322, 300, 2)):
        detector, memory = MarkerDetector("DICT_4X4_100"), MarkerMemory()
        for k in range(6):
            box = (box_x0 + 8 * k, 30, box_x0 + 120 + 8 * k, 170)
            if tag_u - box_x0 < 30:  # at the edge: the parcel lies to its right only
                box = (tag_u + SIDE_PX + 8 + 8 * k, 30, tag_u + 160 + 8 * k, 170)
            frame = _with_object(_belt(7 * k, ids=range(2)), box, tag=7,
                                 tag_at=(tag_u + 8 * k, 60))
            labels = _segmented(frame, box)
            labels[52 : 60 + SIDE_PX + 8, tag_u - 8 + 8 * k : tag_u + SIDE_PX + 8 + 8 * k] = 1
            obs = memory.step(detector.detect(frame, foreground=labels), labels, width_px=640)
            assert obs.touched_ids.tolist() == [7], (tag_u, k)
            tag = np.zeros(labels.shape, bool)
            tag[60 : 60 + SIDE_PX, tag_u + 8 * k : tag_u + SIDE_PX + 8 * k] = True
            if k >= first_judged:
                assert obs.on_markers is None or not (obs.on_markers & tag).any(), (tag_u, k)
        assert 7 not in memory.touched_on_belt


@pytest.mark.parametrize(("object_dn", "lost_px"), [(30, 8), (90, 0), (235, 8)])
def test_the_visible_part_of_a_marker_an_object_hides_in_part_is_belt(object_dn: int,
                                                                      lost_px: int) -> None:
    """Marker 2 (x 260..308 at the start) half under an object: not decoded, its visible
    half joined to the object by the segmenter. Its quad comes from the row of the others
    (ids 0..4 every 120 px), and the pixels that look like its pattern are belt; none of
    a grey object's. One as dark as the marker's black cells (30 DN) or as light as its
    white ones (235 DN for 221) may lose where it lies over them within a cell (8 px) of
    its edge: there it looks like the marker."""
    detector, memory = MarkerDetector("DICT_4X4_100"), MarkerMemory()
    for k in range(4):
        box = (286 + 7 * k, 30, 345 + 7 * k, 100)
        frame = _belt(7 * k)
        frame[box[1] : box[3], box[0] : box[2]] = object_dn
        labels = _segmented(frame, box)
        obs = memory.step(detector.detect(frame, foreground=labels), labels, width_px=640,
                          frame=frame, detector=detector)
        assert sorted(obs.ids.tolist()) == [0, 1, 3, 4], k
        visible = np.zeros(labels.shape, bool)
        visible[40:88, 260 + 7 * k : 284 + 7 * k] = True
        visible &= labels != 0
        assert obs.on_markers is not None, k
        assert obs.on_markers[visible].mean() > 0.9, (k, obs.on_markers[visible].mean())
        x0, y0, x1, y1 = box
        assert not obs.on_markers[y0:y1, x0 + lost_px : x1].any(), k
        assert memory.hidden_px > 0


def test_a_small_object_lying_on_a_hidden_marker_stays_an_object() -> None:
    """A 14 px grey object (DN 120) on marker 2's middle: the marker is not decoded and the
    segmenter joins the object to the marker's dark cells around it. The marker's visible
    cells are belt; the object, joined to nothing beyond the marker, does not vanish."""
    detector, memory = MarkerDetector("DICT_4X4_100"), MarkerMemory()
    for k in range(3):
        frame = _belt(7 * k)
        x0 = 277 + 7 * k
        frame[57:71, x0 : x0 + 14] = 120
        labels = cv2.dilate(_threshold_labels(frame), np.ones((7, 7), np.uint8))
        obs = memory.step(detector.detect(frame, foreground=labels), labels, width_px=640,
                          frame=frame, detector=detector)
        assert 2 not in obs.ids.tolist(), k
        assert obs.on_markers is not None and memory.hidden_px > 0, k
        assert not obs.on_markers[57:71, x0 : x0 + 14].any(), k


def test_a_small_object_beside_a_marker_within_its_reach_stays_an_object() -> None:
    """An 8 x 30 px object (DN 120) 2 px beside marker 2 (x 260..308): joined to the
    marker's cells by the segmenter's margin and all within the marker's reach (its quad
    grown by MARKER_GROW of its side and MARKER_GROW_PX), so the whole region was taken for
    the marker and the object vanished (2026-12-22). The other markers' regions reach 3 px
    past their quads: beyond that the object stays one."""
    frame = _belt()
    frame[45:75, 310:318] = 120
    labels = cv2.dilate(_threshold_labels(frame), np.ones((7, 7), np.uint8))
    obs = MarkerDetector("DICT_4X4_100").detect(frame, foreground=labels)
    assert 2 in obs.ids.tolist()
    assert obs.on_markers is not None
    assert not obs.on_markers[45:75, 313:318].any()
    assert (labels[45:75, 313:318] != 0).all()
    # the markers' own labelled pixels are belt, those of marker 2 too
    for k in range(5):
        quad = np.zeros(labels.shape, bool)
        quad[40:88, 20 + 120 * k : 68 + 120 * k] = True
        assert obs.on_markers[quad & (labels != 0)].all(), k
