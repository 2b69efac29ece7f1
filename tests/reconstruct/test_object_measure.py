"""Per-pair object measurements against boxes ray-traced through a pinhole above the belt."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.reconstruct.measure import (
    EdgeReach,
    ObjectMeasurement,
    below_an_occluding_edge,
    measure_objects,
    thin_parts_warning,
    top_height_mm,
    unsupported_points,
)
from motionstereo.segment.base import disk, label_cores

BELT_DISTANCE_MM = 750.0
PX_PER_MM = 2.0


def trace_box(box_mm: tuple[float, float, float, float, float], shape=(240, 520),
              nadir_px=(160.0, 120.0)) -> tuple[np.ndarray, np.ndarray]:
    """Height map and belt-frame points of a box ``(x0, x1, y0, y1, height)`` on the belt.

    Each pixel's ray runs from the camera centre (``BELT_DISTANCE_MM`` above the nadir) to its
    point on the belt plane; it reports the height and ``x, y`` where it first enters the box
    (its top or a side facing the camera), else the belt.
    """
    x0, x1, y0, y1, top = box_mm
    vv, uu = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float64)
    px = (uu - nadir_px[0]) / PX_PER_MM  # belt-plane point of each pixel, mm from the nadir
    py = (nadir_px[1] - vv) / PX_PER_MM
    z = BELT_DISTANCE_MM
    # the ray: (px s, py s, z (1 - s)), s = 1 on the belt; slabs of the box in s
    with np.errstate(divide="ignore", invalid="ignore"):
        sx = np.sort(np.stack([x0 / px, x1 / px]), axis=0)
        sy = np.sort(np.stack([y0 / py, y1 / py]), axis=0)
    s_top = 1.0 - top / z
    enter = np.maximum.reduce([sx[0], sy[0], np.full(shape, s_top)])
    leave = np.minimum.reduce([sx[1], sy[1], np.ones(shape)])
    hit = enter <= leave
    s = np.where(hit, enter, 1.0)
    height = z * (1.0 - s)
    xyz = np.stack([px * s, py * s, height], axis=-1)
    return height, xyz


def test_a_box_off_the_nadir_measures_its_true_size() -> None:
    # 100 x 30 x 25 mm, 50-150 mm from the nadir: its pixels show it 3.4 % larger
    box = (50.0, 150.0, -20.0, 10.0, 25.0)
    height, xyz = trace_box(box)
    labels = (height > 0).astype(np.int32) * 4
    (m,) = measure_objects(height, labels, xyz, px_per_mm=PX_PER_MM,
                           belt_distance_mm=BELT_DISTANCE_MM, min_height_mm=0.5)
    assert m.track_id == 4
    u = np.nonzero(labels.any(axis=0))[0]
    assert (u.max() - u.min() + 1) / PX_PER_MM > 103.0  # what counting pixels would give
    assert m.length_mm == pytest.approx(100.0, abs=0.6)
    assert m.width_mm == pytest.approx(30.0, abs=0.6)
    assert m.max_height_mm == pytest.approx(25.0)
    # the sides seen from above add a thin strip at their heights, nothing more
    assert m.volume_mm3 == pytest.approx(100 * 30 * 25, rel=0.03)
    assert m.footprint_area_mm2 == pytest.approx(3000.0, rel=0.04)
    assert m.centroid_x_mm == pytest.approx(100.0, abs=1.0)
    assert m.centroid_y_mm == pytest.approx(-5.0, abs=1.0)
    assert m.valid_fraction == 1.0


def test_belt_fattened_onto_beside_a_tall_object_is_not_its_outline() -> None:
    """A 60 x 60 x 200 mm box whose top the matcher fattened 2 px onto the belt, read 5 mm
    high there (mixed-grey-sd showed 3-60 mm beside a 260 mm cylinder): those belt points lie
    up to 1.4x as far from the nadir as the top's edge; without the occluding-edge rule they
    stretched the box to 97 x 82 mm here. The ring beside the wall's foot stays (it is not
    below an edge): 1.6 mm more."""
    box = (40.0, 100.0, -30.0, 30.0, 200.0)
    height, xyz = trace_box(box)
    obj = height > 0
    ring = cv2_dilate(obj, 2) & ~obj
    height = np.where(ring, 5.0, height)
    # the belt point a 5 mm height puts each ring pixel at (its ray at 5 mm)
    z = BELT_DISTANCE_MM
    s = 1.0 - 5.0 / z
    vv, uu = np.nonzero(ring)
    xyz[vv, uu, 0] = (uu - 160.0) / PX_PER_MM * s
    xyz[vv, uu, 1] = (120.0 - vv) / PX_PER_MM * s
    xyz[vv, uu, 2] = 5.0
    labels = (obj | ring).astype(np.int32)
    (m,) = measure_objects(height, labels, xyz, px_per_mm=PX_PER_MM, belt_distance_mm=z)
    assert m.length_mm == pytest.approx(60.0, abs=2.0)
    assert m.width_mm == pytest.approx(60.0, abs=2.0)
    assert m.max_height_mm == pytest.approx(200.0)
    # a low object's rim is no occluding edge: a 20 mm box keeps its 2 px ring of 5 mm (what
    # the rule leaves to the foreground's own thresholds)
    low, xyz_low = trace_box((40.0, 100.0, -30.0, 30.0, 20.0))
    lo = low > 0
    ring_low = cv2_dilate(lo, 2) & ~lo
    low = np.where(ring_low, 5.0, low)
    (m_low,) = measure_objects(low, (lo | ring_low).astype(np.int32), xyz_low,
                               px_per_mm=PX_PER_MM, belt_distance_mm=z)
    assert m_low.length_mm > 60.5


def _belt_point_at(xyz: np.ndarray, pixels: np.ndarray, height_mm: np.ndarray) -> None:
    """Put ``pixels`` (bool) of ``xyz`` at the point their ray meets ``height_mm`` (each
    pixel's ray from a camera ``BELT_DISTANCE_MM`` above the nadir of :func:`trace_box`)."""
    vv, uu = np.nonzero(pixels)
    s = 1.0 - height_mm[vv, uu] / BELT_DISTANCE_MM
    xyz[vv, uu, 0] = (uu - 160.0) / PX_PER_MM * s
    xyz[vv, uu, 1] = (120.0 - vv) / PX_PER_MM * s
    xyz[vv, uu, 2] = height_mm[vv, uu]


def test_the_occluded_band_beside_a_tall_box_is_not_its_outline() -> None:
    """A 60 x 60 x 200 mm box with the belt its top hid in the earlier frame (62 mm of travel:
    a band 46 px wide left of the top) read as a ramp from 37 mm down to 3 mm, 4 px wider than
    the band (what lab-sd's 60 x 60 x 200 mm box showed: 3-37 mm, 4-19 px from its top, and a
    footprint of 121-135 x 77-96 mm). Without the pair's baseline the 3 px occluding-edge rule
    keeps most of the band; with it the box measures its true size."""
    height, xyz = trace_box((40.0, 100.0, -30.0, 30.0, 200.0))
    obj = height > 0
    top = height >= 199.0
    rows = np.nonzero(top.any(axis=1))[0]
    first = np.argmax(top, axis=1)  # each row's leftmost top pixel
    width_px = 46 + 4
    band = np.zeros_like(obj)
    ramp = np.zeros_like(height)
    for v in range(rows.min() - 2, rows.max() + 3):
        u0 = first[min(max(v, rows.min()), rows.max())]
        for k in range(1, width_px + 1):
            if not obj[v, u0 - k]:
                band[v, u0 - k] = True
                ramp[v, u0 - k] = 3.0 + 34.0 * (1.0 - (k - 1) / width_px)
    height = np.where(band, ramp, height)
    _belt_point_at(xyz, band, height)
    labels = (obj | band).astype(np.int32)
    kw = {"px_per_mm": PX_PER_MM, "belt_distance_mm": BELT_DISTANCE_MM}
    (old,) = measure_objects(height, labels, xyz, **kw)
    (m,) = measure_objects(height, labels, xyz, baseline_mm=62.0, **kw)
    assert old.length_mm > 75.0  # the band's far end stretches it
    assert m.length_mm == pytest.approx(60.0, abs=1.5)
    assert m.width_mm == pytest.approx(60.0, abs=1.5)
    # heights, volume and area are the labelled pixels' as before: only the outline changed
    assert (m.max_height_mm, m.volume_mm3, m.footprint_area_mm2) == (
        old.max_height_mm, old.volume_mm3, old.footprint_area_mm2)
    with pytest.raises(InputError, match="baseline_mm"):
        measure_objects(height, labels, xyz, baseline_mm=0.0, **kw)


def test_points_floating_over_the_belt_the_camera_sees_are_not_the_outline() -> None:
    """A 100 x 60 x 150 mm box seen obliquely (its near faces towards the nadir) with the
    belt at its near foot labelled and read at the top's height, 5 px wide (what a plain
    belt's unpainted rim read on oblique-sd: 130 mm, its points 115 mm before the box): the
    column under such a point would hide the belt the camera sees all along the segment
    towards the nadir. The traced box itself, its faces included, loses nothing."""
    nadir = (160.0, 120.0)
    height, xyz = trace_box((60.0, 160.0, -200.0, -140.0, 150.0), shape=(640, 620),
                            nadir_px=nadir)
    obj = height > 0
    kw = {"px_per_mm": PX_PER_MM, "belt_distance_mm": BELT_DISTANCE_MM}
    (clean,) = measure_objects(height, obj.astype(np.int32), xyz, **kw)
    (same,) = measure_objects(height, obj.astype(np.int32), xyz, nadir_px=nadir, **kw)
    assert (same.length_mm, same.width_mm) == (clean.length_mm, clean.width_mm)
    assert clean.length_mm == pytest.approx(100.0, abs=1.0)
    assert clean.width_mm == pytest.approx(60.0, abs=1.0)
    rows = np.nonzero(obj.any(axis=1))[0]
    rim = np.zeros_like(obj)
    cols = np.nonzero(obj[rows.min()])[0]
    rim[rows.min() - 5 : rows.min(), cols.min() : cols.max() + 1] = True  # towards the nadir
    assert not (rim & obj).any()
    height = np.where(rim, 130.0, height)
    _belt_point_at(xyz, rim, height)
    labels = (obj | rim).astype(np.int32)
    (old,) = measure_objects(height, labels, xyz, baseline_mm=60.0, **kw)
    (m,) = measure_objects(height, labels, xyz, baseline_mm=60.0, nadir_px=nadir, **kw)
    assert old.width_mm > 75.0  # the rim's points lie far before the box
    assert m.length_mm == pytest.approx(100.0, abs=1.0)
    assert m.width_mm == pytest.approx(60.0, abs=1.0)
    assert (m.max_height_mm, m.volume_mm3) == (old.max_height_mm, old.volume_mm3)
    # the rim floats; the box's points do not (but 2 of 57350 on the silhouette's edge,
    # whose segment runs along it), and neither does a rim point whose column leaves the
    # grid or the view (unknown) or is hidden by another object
    v, u = np.nonzero(labels)
    floating = unsupported_points(np.stack([v, u], axis=1), height[v, u], labels, nadir,
                                  BELT_DISTANCE_MM)
    assert floating[rim[v, u]].all() and floating[obj[v, u]].mean() < 1e-4
    other = np.where(rim | obj, labels, 2)
    assert not unsupported_points(np.stack([v, u], axis=1), height[v, u], other, nadir,
                                  BELT_DISTANCE_MM).any()
    assert not unsupported_points(np.array([[2, 300]]), np.array([130.0]), labels, nadir,
                                  BELT_DISTANCE_MM, np.zeros_like(obj)).any()


@pytest.mark.parametrize(("px_per_mm", "slope"), [(0.667, 1.48), (0.22, 1.48), (2.0, 1.0)])
def test_a_sloping_face_loses_nothing_to_the_occluded_band_rule(px_per_mm: float,
                                                                 slope: float) -> None:
    """A 140 mm square pyramid with 56-degree faces (lab's, at lab-sd's scale and at the sea
    rig's coarse one) and a 45-degree one: the far side of an occluding edge is only what
    drops faster than STEEP_FACE_SLOPE over the reach, so the outline is the same with the
    baseline as without."""
    half_mm = 140.0 / slope
    n = int(2 * half_mm * px_per_mm) + 20
    c = (n - 1) / 2.0
    vv, uu = np.mgrid[0:n, 0:n].astype(np.float64)
    x, y = (uu - c) / px_per_mm, (c - vv) / px_per_mm
    height = np.clip(140.0 - slope * np.maximum(abs(x), abs(y)), 0.0, None)
    xyz = np.stack([x, y, height], axis=-1)
    labels = (height > 0).astype(np.int32)
    kw = {"px_per_mm": px_per_mm, "belt_distance_mm": BELT_DISTANCE_MM}
    (old,) = measure_objects(height, labels, xyz, **kw)
    (m,) = measure_objects(height, labels, xyz, baseline_mm=62.0, **kw)
    assert (m.length_mm, m.width_mm) == (old.length_mm, old.width_mm)
    # no pixel of the faces is on the far side of an edge (without the slope rule: 260 and
    # 1684 of them on the 56-degree faces, the coarse grid's foot among them)
    edge = EdgeReach(px_per_mm, BELT_DISTANCE_MM, 62.0)
    assert not below_an_occluding_edge(height, edge).any()
    # the footprint starts at min_height_mm (3 mm) up the faces, or below where the band
    # under it is wider than LOW_PART_BAND_PX (a part of its own: measure.low_parts), and
    # never beyond the base
    tol = 3.0 / px_per_mm
    assert 2 * (140.0 - 3.0) / slope - tol <= m.length_mm <= 2 * 140.0 / slope + tol


def test_the_segmenters_margin_and_its_noise_do_not_count_as_object() -> None:
    box = (-40.0, 60.0, -15.0, 15.0, 25.0)
    height, xyz = trace_box(box)
    own = height > 0
    margin = 4
    labels = (cv2_dilate(own, margin)).astype(np.int32)  # what a segmenter hands on
    rng = np.random.default_rng(3)
    ring = labels.astype(bool) & ~own
    noisy = height.copy()
    noisy[ring] = rng.normal(0.0, 4.0, int(ring.sum()))  # belt heights: noise and fattening
    noisy[own & (rng.random(own.shape) < 0.002)] = 160.0  # a few mismatched pixels on top
    kwargs = {"px_per_mm": PX_PER_MM, "belt_distance_mm": BELT_DISTANCE_MM}
    (raw,) = measure_objects(noisy, labels, xyz, **kwargs)
    (m,) = measure_objects(noisy, label_cores(labels, margin), xyz, **kwargs)
    assert raw.length_mm > 102.5  # the margin's noisy pixels stretch the footprint
    assert m.length_mm == pytest.approx(100.0, abs=0.6)
    assert m.width_mm == pytest.approx(30.0, abs=0.6)
    assert m.max_height_mm == pytest.approx(25.0)  # the spikes do not set it
    assert m.volume_mm3 == pytest.approx(100 * 30 * 25, rel=0.04)


def _with_thin_tail(height_mm: np.ndarray, xyz: np.ndarray, rng: np.random.Generator,
                    tail_mm: float, noise_mm: float) -> np.ndarray:
    """A tail ``tail_mm`` thick, 25 x 30 mm, behind a box's end at x = 150 mm (what the
    box's top does not hide of it), read with ``noise_mm`` of noise per pixel (in place);
    returns its pixels."""
    x, y = xyz[..., 0], xyz[..., 1]
    tail = (x >= 150.0) & (x < 175.0) & (np.abs(y + 5.0) < 15.0) & (height_mm == 0)
    height_mm[tail] = tail_mm + rng.normal(0.0, noise_mm, int(tail.sum()))
    xyz[tail, 2] = height_mm[tail]
    return tail


def test_a_thin_tail_belongs_to_the_footprint_and_the_belt_margin_does_not() -> None:
    """A 2 mm tail read without bias (none of it reaches the footprint's 3 mm) is in the
    length as a region; a label stretched over belt that reads 0 (1 mm noise) is not."""
    height, xyz = trace_box((50.0, 150.0, -20.0, 10.0, 25.0))
    tail = _with_thin_tail(height, xyz, np.random.default_rng(7), 2.0, 0.25)
    assert not (height[tail] >= 3.0).any()
    labels = ((height > 0) | tail).astype(np.int32)
    kwargs = {"px_per_mm": PX_PER_MM, "belt_distance_mm": BELT_DISTANCE_MM}
    (m,) = measure_objects(height, labels, xyz, **kwargs)
    assert m.length_mm == pytest.approx(125.0, abs=1.0)  # 100 mm without the tail
    assert m.width_mm == pytest.approx(30.0, abs=0.6)
    # the same label over a tail that is belt: the box alone
    belt, xyz_belt = trace_box((50.0, 150.0, -20.0, 10.0, 25.0))
    flat = _with_thin_tail(belt, xyz_belt, np.random.default_rng(7), 0.0, 1.0)
    (b,) = measure_objects(belt, ((belt > 0) | flat).astype(np.int32), xyz_belt, **kwargs)
    assert b.length_mm == pytest.approx(100.0, abs=1.0)
    assert b.width_mm == pytest.approx(30.0, abs=0.6)


def test_the_belt_beside_a_tall_top_is_not_in_the_outline() -> None:
    """A 60 x 60 x 150 mm box off the nadir, outlined with a ring of belt around it (the
    segmenter's margin): beside its top, seen far from its footprint, that belt lies beyond an
    occluding edge and is no part of the object (a 60 x 150 mm cylinder at 1280x720 was
    outlined 61-118 mm long and warned about as having a thin part)."""
    import cv2

    height, xyz = trace_box((100.0, 160.0, -30.0, 30.0, 150.0), shape=(240, 560))
    ring = cv2.dilate((height > 0).astype(np.uint8), np.ones((9, 9), np.uint8))
    kw = {"px_per_mm": PX_PER_MM, "belt_distance_mm": BELT_DISTANCE_MM, "baseline_mm": 60.0,
          "nadir_px": (160.0, 120.0)}
    (m,) = measure_objects(height, ring.astype(np.int32), xyz, **kw)
    assert m.length_mm == pytest.approx(60.0, abs=1.5)
    assert m.outline_length_mm == pytest.approx(60.0, abs=4.0)
    assert thin_parts_warning([{"pair": 0, "objects": [{**m.to_dict(), "track_id": 1}]}]) is None


def test_a_tail_too_thin_to_measure_is_in_the_outline_and_said_so() -> None:
    """A tail fin 0.3 mm thick read with 0.5 mm of noise stands clear of the belt neither
    pixel by pixel nor as a region: the length is the body's, the outline's the whole
    object's, and the run's warning names the object."""
    height, xyz = trace_box((50.0, 150.0, -20.0, 10.0, 25.0))
    tail = _with_thin_tail(height, xyz, np.random.default_rng(7), 0.3, 0.5)
    labels = ((height > 0) | tail).astype(np.int32)
    kwargs = {"px_per_mm": PX_PER_MM, "belt_distance_mm": BELT_DISTANCE_MM}
    (m,) = measure_objects(height, labels, xyz, **kwargs)
    assert m.length_mm == pytest.approx(100.0, abs=1.0)
    assert m.outline_length_mm == pytest.approx(125.0, abs=1.0)
    assert m.outline_width_mm == pytest.approx(30.0, abs=0.6)
    box_only = (height > 3.0).astype(np.int32)
    (b,) = measure_objects(height, box_only, xyz, **kwargs)
    assert b.outline_length_mm == pytest.approx(b.length_mm, abs=1.0)

    def records(*views: ObjectMeasurement) -> list[dict]:
        return [{"pair": k, "objects": [{**v.to_dict(), "track_id": 3}]}
                for k, v in enumerate(views)]

    said = thin_parts_warning(records(m, m, b))
    assert said is not None and "1 object(s) (track 3)" in said
    assert thin_parts_warning(records(b, b, m)) is None  # one view in three: noise
    cut = replace(m, whole_in_view=False)
    assert thin_parts_warning(records(b, b, cut, cut, cut)) is None  # its whole views rule
    assert thin_parts_warning(records(cut, cut)) is None  # never whole: warned as such


def cv2_dilate(mask: np.ndarray, radius_px: int) -> np.ndarray:
    import cv2

    return cv2.dilate(mask.astype(np.uint8), disk(radius_px)).astype(bool)


def test_label_cores_undo_the_dilation_of_each_object() -> None:
    labels = np.zeros((60, 90), np.int32)
    labels[10:30, 10:40] = 1
    labels[10:30, 40:70] = 2  # touching its neighbour
    labels[40:60, 0:20] = 3  # cut by the image border
    dilated = np.zeros_like(labels)
    for k in (1, 2, 3):
        dilated[cv2_dilate(labels == k, 3) & (dilated == 0)] = k
    cores = label_cores(dilated, 3)
    for k in (1, 2, 3):
        got = np.argwhere(cores == k)
        want = np.argwhere(labels == k)
        # the extents come back; the boundary between touching objects loses 3 px each side
        assert got[:, 0].min() == want[:, 0].min() and got[:, 0].max() == want[:, 0].max()
        if k == 3:
            assert got[:, 1].min() == 0 and got[:, 0].max() == 59  # still touches the border
    assert cores[20, 15] == 1 and cores[20, 60] == 2
    assert cores[20, 39] == 1 and not cores[20, 40:46].any()  # the seam is given up
    np.testing.assert_array_equal(label_cores(dilated, 0), dilated)
    with pytest.raises(InputError, match="2-D integer"):
        label_cores(dilated.astype(np.float32), 3)
    with pytest.raises(InputError, match="margin_px"):
        label_cores(dilated, -1)


def test_measure_objects_rejects_bad_input() -> None:
    height, xyz = trace_box((0.0, 50.0, 0.0, 20.0, 10.0))
    labels = (height > 0).astype(np.int32)
    ok = {"px_per_mm": PX_PER_MM, "belt_distance_mm": BELT_DISTANCE_MM}
    with pytest.raises(InputError, match="differ"):
        measure_objects(height, labels[:-1], xyz, **ok)
    with pytest.raises(InputError, match="xyz_belt_mm"):
        measure_objects(height, labels, xyz[..., :2], **ok)
    with pytest.raises(InputError, match="belt_distance_mm"):
        measure_objects(height, labels, xyz, px_per_mm=PX_PER_MM, belt_distance_mm=0.0)
    with pytest.raises(InputError, match="nadir_px"):
        measure_objects(height, labels, xyz, **ok, nadir_px=(160.0, float("nan")))


def test_objects_cut_by_the_field_of_view_are_flagged() -> None:
    from motionstereo.reconstruct.measure import labels_cut_by_view
    from motionstereo.stereo.result import BORDER, VALID, without_counterpart

    labels = np.zeros((50, 80), np.int32)
    labels[10:20, 0:10] = 1  # at the grid's border
    labels[10:20, 22:30] = 2  # next to the part of the grid the camera does not see
    labels[30:40, 40:50] = 3  # inside
    labels[30:40, 60:70] = 4  # some pixels had no counterpart in the other frame
    in_view = np.ones(labels.shape, bool)
    in_view[:, 15:21] = False
    validity = np.full(labels.shape, VALID, np.uint16)
    validity[30:40, 60:62] = BORDER  # no match inside the other image
    validity[0:5, 0:5] = BORDER | VALID  # the matcher's range ran off the image: still matched
    seen = in_view & ~without_counterpart(validity)
    assert without_counterpart(validity).sum() == 20
    assert labels_cut_by_view(labels) == {1}
    assert labels_cut_by_view(labels, in_view) == {1}  # object 2 is one pixel away
    labels[10:20, 21] = 2
    assert labels_cut_by_view(labels, seen) == {1, 2, 4}
    height = np.where(labels > 0, 10.0, 0.0)
    vv, uu = np.mgrid[0:50, 0:80]
    xyz = np.stack([uu / PX_PER_MM, -vv / PX_PER_MM, height], axis=-1)
    got = {m.track_id: m.whole_in_view for m in measure_objects(
        height, labels, xyz, px_per_mm=PX_PER_MM, belt_distance_mm=BELT_DISTANCE_MM,
        min_area_px=20, in_view=seen)}
    assert got == {1: False, 2: False, 3: True, 4: False}
    with pytest.raises(InputError, match="in_view"):
        labels_cut_by_view(labels, in_view[:-1])
    # which grid pixels a 100 x 60 raw frame covers
    from motionstereo.io.products import in_raw_view

    mx = np.array([[-0.5, 0.0, 99.0, 99.5]], np.float32)
    my = np.array([[10.0, 59.0, 0.0, 30.0]], np.float32)
    assert in_raw_view(mx, my, (100, 60)).tolist() == [[False, True, True, False]]


def test_an_object_reading_the_height_limit_is_flagged() -> None:
    """The matcher cannot read past the heights it searched: an object whose top reads there
    may be taller, and says so; one well under the limit does not."""
    for top_mm, limited in ((199.0, True), (215.0, True), (150.0, False)):
        height, xyz = trace_box((50.0, 150.0, -20.0, 10.0, top_mm))
        labels = (height > 0).astype(np.int32)
        (m,) = measure_objects(height, labels, xyz, px_per_mm=PX_PER_MM,
                               belt_distance_mm=BELT_DISTANCE_MM, height_limit_mm=200.0)
        assert m.at_height_limit is limited, top_mm
        (free,) = measure_objects(height, labels, xyz, px_per_mm=PX_PER_MM,
                                  belt_distance_mm=BELT_DISTANCE_MM)
        assert not free.at_height_limit
    with pytest.raises(InputError, match="height_limit_mm"):
        measure_objects(height, labels, xyz, px_per_mm=PX_PER_MM,
                        belt_distance_mm=BELT_DISTANCE_MM, height_limit_mm=float("nan"))


def test_points_standing_in_front_of_their_object_are_not_the_outline() -> None:
    """A 100 x 60 x 150 mm box seen obliquely, the nadir facing its near face and between its
    ends (as on oblique-sd): the face read 6 mm high and its foot rounded to 15 mm, and a
    3 px strip of belt beside the face's two vertical edges read 20 mm above the face beside
    it (oblique-sd: belt beside the box's ends, 100-140 mm, its points 12-30 mm before the
    face). Their columns run up the face (labelled), so they are not over belt along most of
    their length, but their feet stand on belt in front of it: they leave the outline; the
    traced box loses none of its points to that rule."""
    nadir = (160.0, 120.0)
    height, xyz = trace_box((-50.0, 50.0, -200.0, -140.0, 150.0), shape=(640, 320),
                            nadir_px=nadir)
    obj = height > 0
    kw = {"px_per_mm": PX_PER_MM, "belt_distance_mm": BELT_DISTANCE_MM, "baseline_mm": 60.0}
    v, u = np.nonzero(obj)
    assert unsupported_points(np.stack([v, u], axis=1), height[v, u], obj.astype(np.int32),
                              nadir, BELT_DISTANCE_MM).sum() <= 2  # two silhouette corners
    face = obj & (height < 149.0)
    read = height.copy()
    read[face] = np.maximum(height[face] + 6.0, 15.0)
    strip = np.zeros_like(obj)
    for row in np.nonzero(face.any(axis=1))[0]:
        cols = np.nonzero(face[row])[0]
        for side in (slice(cols.min() - 3, cols.min()), slice(cols.max() + 1, cols.max() + 4)):
            strip[row, side] = True
            read[row, side] = min(read[row, cols.min()] + 20.0, 150.0)
    strip &= ~obj
    _belt_point_at(xyz, face | strip, read)
    labels = (obj | strip).astype(np.int32)
    (m,) = measure_objects(read, labels, xyz, nadir_px=nadir, **kw)
    # the rule before (more than half of the column over belt) kept them: 101.6 x 65.8 mm
    assert m.width_mm == pytest.approx(60.0, abs=1.0)
    assert m.length_mm == pytest.approx(100.0, abs=2.0)
    v, u = np.nonzero(strip)
    assert unsupported_points(np.stack([v, u], axis=1), read[v, u], labels, nadir,
                              BELT_DISTANCE_MM).mean() > 0.9


def test_points_floating_over_the_belt_do_not_set_the_maximum_height() -> None:
    """Belt labelled at a 150 mm box's near foot and read above its top, 170 mm over a 5 px
    strip (oblique-sd: belt beside the box's end, labelled, read 160-177 mm, set the box's
    maximum to 167-172 mm in 3 of its 31 whole views): those points float over the belt, so
    they set no maximum; the heights kept for the volume are unchanged."""
    nadir = (160.0, 120.0)
    height, xyz = trace_box((60.0, 160.0, -200.0, -140.0, 150.0), shape=(640, 620),
                            nadir_px=nadir)
    obj = height > 0
    rows = np.nonzero(obj.any(axis=1))[0]
    cols = np.nonzero(obj[rows.min()])[0]
    rim = np.zeros_like(obj)
    rim[rows.min() - 5 : rows.min(), cols.min() : cols.max() + 1] = True
    height = np.where(rim, 170.0, height)
    _belt_point_at(xyz, rim, height)
    labels = (obj | rim).astype(np.int32)
    kw = {"px_per_mm": PX_PER_MM, "belt_distance_mm": BELT_DISTANCE_MM, "baseline_mm": 60.0}
    (kept,) = measure_objects(height, labels, xyz, **kw)  # no nadir: nothing floats
    (m,) = measure_objects(height, labels, xyz, nadir_px=nadir, **kw)
    assert kept.max_height_mm == pytest.approx(170.0)
    assert m.max_height_mm == pytest.approx(150.0, abs=0.5)
    assert m.volume_mm3 == kept.volume_mm3


def _correlated_noise_mm(shape: tuple[int, int], sigma_mm: float, rng: np.random.Generator
                         ) -> np.ndarray:
    """Noise as a matcher's heights have it: correlated over its window (about 3 px)."""
    import cv2

    noise = cv2.GaussianBlur(rng.normal(size=shape).astype(np.float32), (0, 0), 1.5)
    return noise * (sigma_mm / float(noise.std()))


def _oblique_noisy_box(*, seed: int, noise_mm: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
    """A 100 x 60 x 150 mm box traced off the nadir (its faces towards the camera in view):
    its true heights and points, its pixels, its heights with correlated noise of
    ``noise_mm`` and the measurement's keywords."""
    nadir = (160.0, 120.0)
    height, xyz = trace_box((60.0, 160.0, -200.0, -140.0, 150.0), shape=(640, 620),
                            nadir_px=nadir)
    obj = height > 0
    noise = _correlated_noise_mm(height.shape, noise_mm, np.random.default_rng(seed))
    kw = {"px_per_mm": PX_PER_MM, "belt_distance_mm": BELT_DISTANCE_MM, "baseline_mm": 60.0,
          "nadir_px": nadir}
    return height, xyz, obj, np.where(obj, height + noise, 0.0), kw


def test_a_flat_top_reads_its_level_not_its_noise() -> None:
    """A 150 mm box seen obliquely (its faces towards the camera in view), its heights read
    with correlated noise (2.5 mm, the matcher's window): the maximum of the 5 px median
    takes the noise's tail (oblique-sd's box: +4.6 %, its top's median +1.2 mm); a flat top
    (most of the object's points within 8 % of its maximum) reads the median of that top."""
    _, xyz, obj, noisy, kw = _oblique_noisy_box(seed=5, noise_mm=2.5)
    (m,) = measure_objects(noisy, obj.astype(np.int32), xyz, **kw)
    import cv2

    peak = cv2.medianBlur(noisy.astype(np.float32), 5)
    assert peak[obj].max() > 154.5  # the old maximum: the noise's tail, 3 % high or more
    assert m.max_height_mm == pytest.approx(150.0, abs=1.0)


@pytest.mark.parametrize("shape", ["pyramid", "round"])
def test_pointed_and_round_tops_keep_their_maximum(shape: str) -> None:
    """A pyramid's apex and a round body's back (an ellipsoid's, a fish's) have few points
    near their maximum (about 0.6 % and 15 % within 8 % of it): they read it, noise and
    all, as before."""
    rng = np.random.default_rng(7)
    yy, xx = np.mgrid[-1.0:1.0:201j, -1.0:1.0:301j]
    if shape == "pyramid":
        height = 140.0 * np.clip(1.0 - np.maximum(np.abs(xx), np.abs(yy)), 0.0, None)
    else:
        height = 40.0 * np.sqrt(np.clip(1.0 - xx**2 - yy**2, 0.0, None))
    obj = height > 3.0
    noisy = height + _correlated_noise_mm(height.shape, 1.0, rng)
    assert top_height_mm(noisy[obj]) == float(noisy[obj].max())


def test_a_small_flat_top_keeps_its_maximum() -> None:
    """A 30 x 30 mm top (under FLAT_TOP_MIN_AREA_MM2) is the matcher's dome, its level read
    low by its smoothing (lab-sd's 50 mm cylinder, 40 mm tall: 810-950 mm² near its
    maximum, their median 36.6-38.4 mm, its maximum 39.0-40.6): it keeps its maximum; the
    same top 100 x 100 mm reads its level."""
    rng = np.random.default_rng(11)
    for side_mm, flat in ((30.0, False), (100.0, True)):
        side_px = int(side_mm * PX_PER_MM)
        noisy = 40.0 + _correlated_noise_mm((side_px, side_px), 0.5, rng)
        area = np.full(noisy.shape, 1.0 / PX_PER_MM**2)
        top = top_height_mm(noisy, area)
        if flat:
            assert top == pytest.approx(40.0, abs=0.3)
        else:
            assert top == float(noisy.max())


def test_a_low_flat_top_reads_its_level_through_wide_noise_and_patches() -> None:
    """An 80 x 60 mm top 25 mm up whose noise (1.5 mm, correlated) spreads wider than 8 % of
    its height, with two mismatched patches 5 mm over it by its edge (a dark 25 mm box at
    1280x720 read 28-30 mm, its top not found flat: 0-15 % of its points within 8 % of the
    maximum): it reads its level, as does the same top 40 mm up with patches."""
    rng = np.random.default_rng(13)
    h_px, w_px = int(60 * PX_PER_MM), int(80 * PX_PER_MM)
    area = np.full((h_px, w_px), 1.0 / PX_PER_MM**2)
    for level in (25.0, 40.0):
        heights = level + _correlated_noise_mm((h_px, w_px), 1.5, rng)
        heights[2:8, 10:18] += 5.0
        heights[-9:-2, -20:-12] += 5.0
        assert top_height_mm(heights, area) == pytest.approx(level, abs=0.4)


def test_a_low_round_back_keeps_its_maximum() -> None:
    """A round body 25-40 mm high (a small fish's back), whose band is the 3 mm floor, not 8 %
    of it: still no flat top."""
    rng = np.random.default_rng(17)
    yy, xx = np.mgrid[-1.0:1.0:201j, -1.0:1.0:301j]
    for top in (25.0, 30.0, 40.0):
        height = top * np.sqrt(np.clip(1.0 - xx**2 - yy**2, 0.0, None))
        obj = height > 3.0
        noisy = height + _correlated_noise_mm(height.shape, 0.5, rng)
        area = np.full(height.shape, 0.25)
        assert top_height_mm(noisy[obj], area[obj]) == float(noisy[obj].max())


def test_top_height_rejects_bad_input() -> None:
    with pytest.raises(InputError):
        top_height_mm(np.array([]))
    with pytest.raises(InputError):
        top_height_mm(np.ones(4), np.ones(3))


def test_a_box_seen_obliquely_measures_its_top_projected_down() -> None:
    """A 100 x 60 x 150 mm box 140-200 mm beside the nadir, its faces towards the camera in
    view, its heights read with correlated noise (3 mm, the matcher's window): a point's
    height error moves it along its ray, sideways by ``|x, y| / (Z - h)`` mm a mm, and the
    rectangle around all of its points takes the outermost of the faces' noise (oblique-sd's
    box: 4.6-9.4 mm a side, the medians over its test's pairs). Its flat top, placed at its
    level, stands over everything else it has: its length and width are the top's,
    projected down."""
    import cv2

    height, xyz, obj, noisy, kw = _oblique_noisy_box(seed=21, noise_mm=3.0)
    scale = (BELT_DISTANCE_MM - noisy) / (BELT_DISTANCE_MM - height)
    seen = np.concatenate([xyz[..., :2] * scale[..., None], noisy[..., None]], axis=-1)
    (m,) = measure_objects(noisy, obj.astype(np.int32), seen, **kw)
    (_, _), sides, _ = cv2.minAreaRect(seen[obj & (noisy >= 3.0)][:, :2].astype(np.float32))
    assert max(sides) > 102.5 and min(sides) > 64.0  # around every point: the noise's tail
    # the top's points: those within twice its noise (3 mm) of its level, the top 6 mm of
    # its near face with them, placed at the level 2 mm in front of it (200 mm off nadir)
    assert 99.5 < m.length_mm < 101.0
    assert 59.5 < m.width_mm < 62.5
    assert m.max_height_mm == pytest.approx(150.0, abs=1.0)


@pytest.mark.parametrize("plate_mm", [15.0, 25.0])
def test_a_low_plate_beside_a_flat_top_keeps_the_length(plate_mm: float) -> None:
    """The oblique box of the test above with a 6 mm plate joined to its end away from the
    nadir (one object; each ray takes the first surface it meets, so the box hides most of
    the plate): the plate is under 5 % of the points off the top, but it is a part, not the
    scattered noise of the faces and of the top's edges read low; the length takes it in
    (the top's rectangle alone read 100.4 mm for each plate)."""
    nadir, shape = (160.0, 120.0), (640, 620)
    box_h, box_xyz = trace_box((60.0, 160.0, -200.0, -140.0, 150.0), shape=shape,
                               nadir_px=nadir)
    plate_h, plate_xyz = trace_box((160.0, 160.0 + plate_mm, -200.0, -140.0, 6.0),
                                   shape=shape, nadir_px=nadir)
    on_plate = plate_h > box_h  # the higher surface is the nearer one on a ray
    height = np.where(on_plate, plate_h, box_h)
    xyz = np.where(on_plate[..., None], plate_xyz, box_xyz)
    obj = height > 0
    noisy = np.where(obj, height + _correlated_noise_mm(shape, 2.0, np.random.default_rng(5)),
                     0.0)
    scale = (BELT_DISTANCE_MM - noisy) / (BELT_DISTANCE_MM - height)
    seen = np.concatenate([xyz[..., :2] * scale[..., None], noisy[..., None]], axis=-1)
    kw = {"px_per_mm": PX_PER_MM, "belt_distance_mm": BELT_DISTANCE_MM, "baseline_mm": 60.0,
          "nadir_px": nadir}
    (m,) = measure_objects(noisy, obj.astype(np.int32), seen, **kw)
    assert m.length_mm == pytest.approx(100.0 + plate_mm, abs=1.5)
    assert 59.5 < m.width_mm < 62.5
    assert m.max_height_mm == pytest.approx(150.0, abs=1.0)


def _trace_frustum(base_mm: tuple[float, float], top_mm: tuple[float, float],
                   height_mm: float, shape=(300, 360), nadir_px=(180.0, 150.0)
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Height map and belt-frame points of a flat-topped frustum centred below the camera
    (its sloping faces all seen): each pixel's ray meets it where the height of the
    frustum's surface at the ray's point equals the ray's height."""
    vv, uu = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float64)
    px, py = (uu - nadir_px[0]) / PX_PER_MM, (nadir_px[1] - vv) / PX_PER_MM
    z = BELT_DISTANCE_MM
    h = np.zeros(shape)
    for _ in range(60):  # the ray's point at height h: (px, py) (Z - h) / Z
        x, y = px * (z - h) / z, py * (z - h) / z
        rise = np.minimum((base_mm[0] / 2 - np.abs(x)) / ((base_mm[0] - top_mm[0]) / 2),
                          (base_mm[1] / 2 - np.abs(y)) / ((base_mm[1] - top_mm[1]) / 2))
        h = height_mm * np.clip(rise, 0.0, 1.0)
    s = (z - h) / z
    return h, np.stack([px * s, py * s, h], axis=-1)


def test_a_flat_top_over_sloping_faces_keeps_the_outline_of_all_its_points() -> None:
    """A frustum (base 120 x 80 mm, top 90 x 50, 20 mm tall: its flat top is 47 % of it,
    read as its level; its faces slope at 53 degrees, no occluding edge) does not stand
    under its top: its faces slope out below it, their points far outside the top's
    rectangle at its level and along their rays; its length and width are those of all its
    points, its base's."""
    rng = np.random.default_rng(23)
    height, xyz = _trace_frustum((120.0, 80.0), (90.0, 50.0), 20.0)
    obj = height > 0
    noisy = np.where(obj, height + _correlated_noise_mm(height.shape, 0.3, rng), 0.0)
    (m,) = measure_objects(noisy, obj.astype(np.int32), xyz, px_per_mm=PX_PER_MM,
                           belt_distance_mm=BELT_DISTANCE_MM, baseline_mm=60.0,
                           nadir_px=(180.0, 150.0))
    assert m.max_height_mm == pytest.approx(20.0, abs=0.3)  # a flat top
    # the base less the 3 mm footprint threshold's rim: 3 / 20 of the faces' 15 mm run
    assert m.length_mm == pytest.approx(120.0 - 2 * 2.25, abs=1.5)
    assert m.width_mm == pytest.approx(80.0 - 2 * 2.25, abs=1.5)
