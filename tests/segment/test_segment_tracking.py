"""Instance tracker: ids kept with the belt travel, new ids for new objects, retirement."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.segment import InstanceTracker, ThresholdSegmenter


def boxes_frame(h, w, boxes):
    """Bool mask with filled boxes ``(u0, v0, u1, v1)`` (floats are rounded)."""
    m = np.zeros((h, w), bool)
    for u0, v0, u1, v1 in boxes:
        m[round(v0) : round(v1), max(round(u0), 0) : max(round(u1), 0)] = True
    return m


def majority_id(labels, where):
    vals, counts = np.unique(labels[where], return_counts=True)
    return int(vals[np.argmax(counts)])


def test_ids_follow_the_belt_and_objects_leave():
    h, w, travel = 80, 200, 7.3
    tracker = InstanceTracker(min_area_px=10, max_missed=1)
    seen = []
    for k in range(40):
        dx = k * travel
        boxes = [(10 + dx, 10, 40 + dx, 30), (20 + dx, 45, 35 + dx, 70)]
        if k >= 5:
            boxes.append((dx - 5 * travel - 20, 30, dx - 5 * travel, 44))  # enters later
        labels, infos = tracker.update(boxes_frame(h, w, boxes), travel_px=travel)
        assert labels.dtype == np.int32 and labels.shape == (h, w)
        seen.append({i.id: i for i in infos})
    # the two first objects: ids 1 and 2 for as long as they are in view
    assert set(seen[0]) == {1, 2}
    for k in range(1, 20):
        present = {i for i, info in seen[k].items() if info.area_px > 0}
        assert {1, 2} <= present or k * travel + 10 > w - 31, k
    assert 3 not in seen[5] and seen[6][3].age_frames == 0 and seen[7][3].age_frames == 1
    assert seen[1][1].age_frames == 1 and seen[1][1].centroid[0] == pytest.approx(
        seen[0][1].centroid[0] + 7, abs=1.0
    )
    # once everything has left, no track is alive; ids were never reused
    assert seen[-1] == {} and tracker.active_ids == []
    assert max(max(s, default=0) for s in seen) == 3


def test_a_short_dropout_keeps_the_id():
    h, w = 60, 300
    tracker = InstanceTracker(min_area_px=10, max_missed=2)
    ids = []
    for k in range(6):
        dx = 12.0 * k
        box = [(20 + dx, 10, 60 + dx, 40)]
        mask = boxes_frame(h, w, box) if k != 2 else np.zeros((h, w), bool)
        _, infos = tracker.update(mask, travel_px=12.0)
        ids.append([i.id for i in infos])
    assert ids == [[1], [1], [], [1], [1], [1]]
    # without the belt travel the prediction misses a fast object and a new id appears
    blind = InstanceTracker(min_area_px=10)
    out = [
        blind.update(boxes_frame(h, w, [(20 + 45.0 * k, 10, 60 + 45.0 * k, 40)]))[1]
        for k in range(3)
    ]
    assert [o[0].id for o in out] == [1, 2, 3]


def test_touching_objects_and_instance_input(sea_clip):
    seg = ThresholdSegmenter(margin_px=2)
    tracker = InstanceTracker()
    split = InstanceTracker()
    per_frame, per_frame_split = [], []
    prev = None
    for fr in sea_clip[:3]:
        travel = None if prev is None else fr.position_px - prev
        prev = fr.position_px
        mask = seg.segment(fr.image, frame_index=fr.index)
        labels, infos = tracker.update(mask, travel_px=travel)
        truth = np.where(fr.objects, fr.ids, 0).astype(np.int32)
        labels_split, _ = split.update(mask, travel_px=travel, instance_labels=truth)
        objs = [int(o) for o in np.unique(fr.ids[fr.objects])]
        per_frame.append({o: majority_id(labels, fr.ids == o) for o in objs})
        per_frame_split.append({o: majority_id(labels_split, fr.ids == o) for o in objs})
        assert sum(i.area_px for i in infos) == (labels > 0).sum()
        for info in infos:
            u0, v0, u1, v1 = info.bbox
            assert (labels[v0:v1, u0:u1] == info.id).sum() == info.area_px
    # the same fish keeps its id over consecutive frames
    for a, b in itertools.pairwise(per_frame):
        for o in set(a) & set(b):
            assert a[o] == b[o] > 0
    # touching fish 3 and 4 are one component; every other fish is its own
    ids = per_frame[-1]
    assert ids[3] == ids[4]
    others = [ids[o] for o in ids if o not in (3, 4)]
    assert len(set(others)) == len(others) and ids[3] not in others
    # instances from a model separate them, and keep their ids too
    ids_split = per_frame_split[-1]
    assert len(set(ids_split.values())) == len(ids_split)
    for a, b in itertools.pairwise(per_frame_split):
        for o in set(a) & set(b):
            assert a[o] == b[o]


def test_bad_inputs():
    tracker = InstanceTracker()
    with pytest.raises(InputError):
        tracker.update(np.zeros((4, 4, 3), bool))
    with pytest.raises(InputError):
        tracker.update(np.zeros((8, 8), bool), instance_labels=np.zeros((8, 9), np.int32))
    with pytest.raises(InputError):
        tracker.update(np.zeros((8, 8), bool), instance_labels=np.zeros((8, 8), np.float32))
    with pytest.raises(InputError):
        tracker.update(np.zeros((8, 8), bool), travel_px=float("nan"))
    with pytest.raises(InputError):
        InstanceTracker(min_iou=2.0)
    with pytest.raises(InputError):
        InstanceTracker(connectivity=6)
    # a new frame size drops the tracks instead of failing (ids are not reused)
    tracker.update(np.ones((8, 8), bool))
    labels, infos = tracker.update(np.ones((10, 10), bool))
    assert infos[0].id == 2 and infos[0].touches_border and labels.max() == 2
    tracker.reset()
    assert tracker.update(np.ones((10, 10), bool))[1][0].id == 1
