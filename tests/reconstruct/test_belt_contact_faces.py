"""Belt contact with faces seen obliquely (issue 19): a tall box far from the nadir shows the
face that looks towards the camera, its pixels spread evenly over the heights from the belt
to the top, so the 3rd percentile of the heights lies up that face (`oblique-sd`: the
baseline 1-1.5 % long, the tops 5-10 mm low). With the belt and the nadir the floor is
extrapolated along the face; objects whose faces are narrow in the image keep the percentile.

The box is traced through the aligned top-down view: a pixel ``P`` shows the highest point
of the box whose ray passes it, a point at height ``h`` above the belt point
``G = n + (P - n) (Z_b - h) / Z_b`` (``n``: the nadir).
"""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.reconstruct.belt_contact import (
    FACE_MIN_PX,
    belt_contact_travel,
    face_extent_px,
    feet_facing_nadir,
    object_foot_mm,
)

Z_B = 800.0
#: below the image, as on `oblique-sd` (the camera 45 degrees off vertical): the box's foot
#: lies 420 px from it
NADIR_PX = (100.0, 600.0)
TRAVEL_PX = 100.0


def _traced_box(height_mm: float, shape: tuple[int, int] = (220, 200), *,
                base_mm: float = 0.0, nadir_px: tuple[float, float] = NADIR_PX) -> np.ndarray:
    """Heights seen of a box on the belt (footprint columns 60-140, rows 140-180 of the
    belt plane; standing on nothing ``base_mm`` above it), NaN on the belt."""
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float64)
    seen = np.full(shape, np.nan)
    for h in np.linspace(base_mm, height_mm, 601):  # rising: the highest point hit stays
        s = (Z_B - h) / Z_B
        u, v = nadir_px[0] + (cols - nadir_px[0]) * s, nadir_px[1] + (rows - nadir_px[1]) * s
        inside = (u >= 60) & (u <= 140) & (v >= 140) & (v <= 180)
        seen[inside] = h
    return seen


def _measured(heights: np.ndarray, bias: float, noise_px: float) -> np.ndarray:
    """The heights a pipeline computes with a travel ``1 + bias`` times the belt's, from
    disparities with ``noise_px`` of noise."""
    disparity = TRAVEL_PX * Z_B / (Z_B - heights)
    disparity = disparity + np.random.default_rng(1).normal(0, noise_px, heights.shape)
    return Z_B - Z_B * TRAVEL_PX * (1 + bias) / disparity


def _top_error_mm(heights: np.ndarray, travel_px: float, top_mm: float) -> float:
    """Median error of the box's top when heights come from ``travel_px``."""
    top = heights >= top_mm - 1e-9
    fixed = Z_B - Z_B * travel_px / (TRAVEL_PX * Z_B / (Z_B - heights[top]))
    return float(np.median(fixed) - top_mm)


@pytest.mark.parametrize("noise_px", [0.0, 0.15])
def test_a_face_seen_obliquely_does_not_lift_the_floor(noise_px: float) -> None:
    truth = _traced_box(150.0)
    box = np.isfinite(truth)
    seen = _measured(truth, 0.24, noise_px)  # the travel measured on the tops: 24 % long
    belt, nadir = ~box, NADIR_PX
    plain = belt_contact_travel(seen, box, TRAVEL_PX * 1.24, Z_B)
    # the percentile alone sits up the face: the baseline long, the top low
    assert plain.travel_px / TRAVEL_PX - 1 > 0.007
    assert _top_error_mm(truth, plain.travel_px, 150.0) < -4.0
    faced = belt_contact_travel(seen, box, TRAVEL_PX * 1.24, Z_B, belt=belt, nadir_px=nadir)
    # the face is 97 px wide: a vertical face of 150 mm whose foot lies 420 px from the nadir
    assert faced.face_px == pytest.approx(420 * 150 / 650, rel=0.1)
    assert faced.applied and faced.travel_px == pytest.approx(TRAVEL_PX, rel=0.002)
    assert abs(_top_error_mm(truth, faced.travel_px, 150.0)) < 1.5
    # its uncertainty still covers that
    assert abs(faced.travel_px - TRAVEL_PX) < 2 * faced.travel_sigma_px


def test_a_low_object_keeps_the_percentile() -> None:
    """A 25 mm box at the same place shows a face 14 px wide, within the matcher's rounding of
    its foot: the floor is the percentile's, as without the nadir."""
    truth = _traced_box(25.0)
    box = np.isfinite(truth)
    seen = _measured(truth, 0.03, 0.1)
    plain = belt_contact_travel(seen, box, TRAVEL_PX * 1.03, Z_B)
    faced = belt_contact_travel(seen, box, TRAVEL_PX * 1.03, Z_B, belt=~box, nadir_px=NADIR_PX)
    assert faced.face_px < FACE_MIN_PX
    assert faced.travel_px == plain.travel_px and faced.floor_height_mm == plain.floor_height_mm


def test_the_feet_are_the_outline_facing_the_nadir() -> None:
    truth = _traced_box(150.0)
    box = np.isfinite(truth)
    feet = feet_facing_nadir(box, ~box, NADIR_PX)
    rows, cols = np.nonzero(feet)
    # the face's foot is the box's footprint edge nearest the nadir (row 180), not the top's
    # far edge (row 34); of the silhouette's slanted sides only the steps of their staircase
    # (one pixel in ten rows, whose neighbour below is belt) count too
    on_foot = (rows == 180) & (cols >= 60) & (cols <= 140)
    assert on_foot.sum() == 81 and (~on_foot).sum() <= 20 and rows.min() > 34
    assert np.all(truth[rows[on_foot], cols[on_foot]] < 1.0)
    assert face_extent_px(feet, 150.0, NADIR_PX, Z_B) == pytest.approx(420 * 150 / 650, rel=0.02)
    assert face_extent_px(np.zeros_like(feet), 150.0, NADIR_PX, Z_B) == 0.0
    with pytest.raises(InputError):
        feet_facing_nadir(box, ~box[:10], NADIR_PX)
    with pytest.raises(InputError):
        belt_contact_travel(truth, box, 100.0, Z_B, belt=~box)


def test_the_extrapolation_follows_the_percentile() -> None:
    """With the 10th percentile the line through it and the 30th reaches the belt too (to
    0.4 %: a vertical face's heights spread a little less evenly further up it, ``h = Z_b s /
    (D + s)`` at ``s`` px from its foot); the 10th percentile alone leaves it 3.8 % long."""
    truth = _traced_box(150.0)
    box = np.isfinite(truth)
    seen = _measured(truth, 0.24, 0.0)
    plain = belt_contact_travel(seen, box, TRAVEL_PX * 1.24, Z_B, percentile=10.0)
    faced = belt_contact_travel(seen, box, TRAVEL_PX * 1.24, Z_B, percentile=10.0,
                                belt=~box, nadir_px=NADIR_PX)
    assert plain.travel_px / TRAVEL_PX - 1 > 0.03
    assert faced.travel_px == pytest.approx(TRAVEL_PX, rel=0.005)


@pytest.mark.parametrize("base_mm", [0.0, 23.4, -12.0])
def test_the_feet_of_a_box_seen_obliquely_are_where_it_stands(base_mm: float) -> None:
    """A box standing on nothing ``base_mm`` above the belt (how a box sliding with the
    travel at 20 mm/s on a 620 mm/s belt reads under a camera 750 mm up) shows its face from
    there: its feet read that height, through the matcher's noise."""
    truth = _traced_box(150.0 + base_mm, base_mm=base_mm)
    box = np.isfinite(truth)
    seen = _measured(truth, 0.0, 0.1)
    foot = object_foot_mm(seen, box, ~box, NADIR_PX, Z_B)
    assert foot is not None and abs(foot - base_mm) < 2.0


def test_no_feet_where_no_face_is_seen_or_the_heights_step_up() -> None:
    # from above (the nadir over the box): its faces are a few px, its lowest heights its top
    above = _traced_box(150.0, nadir_px=(100.0, 160.0))
    assert object_foot_mm(above, np.isfinite(above), ~np.isfinite(above), (100.0, 160.0),
                          Z_B) is None
    # heights that step from the belt at the outline straight up to the top: no ramp to
    # extrapolate along (which would put the floor below the belt), the percentile stands
    truth = _traced_box(150.0)
    box = np.isfinite(truth)
    rim = box & (np.cumsum(box, axis=1) <= 6)  # the outline's 6 px read at the belt
    stepped = np.where(rim, 0.0, np.where(box, np.maximum(truth, 100.0), np.nan))
    assert 0.03 < rim.sum() / box.sum() < 0.09  # the 3rd percentile at 0, the 9th at 100
    assert object_foot_mm(stepped, box, ~box, NADIR_PX, Z_B) == pytest.approx(0.0, abs=0.01)
