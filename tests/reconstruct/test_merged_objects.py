"""Two objects read as one (issues 13, 19): the separate tops of an object's heights.

Height maps with known shapes on an orthographic belt grid: two objects joined by a low band
must count two tops; a fish with a hump, a pyramid or a cylinder (noisy, with holes and a
fattened edge) must count one, at any scale of the grid.
"""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.reconstruct.measure import count_height_peaks, measure_objects

BELT_DISTANCE_MM = 1000.0


def grid(px_per_mm: float, size_mm: tuple[float, float] = (600.0, 300.0)
         ) -> tuple[np.ndarray, np.ndarray]:
    """Belt-frame ``x, y`` (mm) of each pixel of a grid ``size_mm`` large."""
    w, h = (round(s * px_per_mm) for s in size_mm)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64) / px_per_mm
    return xx, yy


def box(xx: np.ndarray, yy: np.ndarray, x0: float, x1: float, y0: float, y1: float,
        top: float) -> np.ndarray:
    return np.where((xx >= x0) & (xx < x1) & (yy >= y0) & (yy < y1), top, 0.0)


def cylinder(xx: np.ndarray, yy: np.ndarray, cx: float, cy: float, r: float,
             top: float) -> np.ndarray:
    return np.where((xx - cx) ** 2 + (yy - cy) ** 2 <= r * r, top, 0.0)


def fish(xx: np.ndarray, yy: np.ndarray, *, hump: bool = True) -> np.ndarray:
    """A fish-like body 200 x 50 x 40 mm along x from 100 mm: a rounded section, its head
    (35 mm) and hump (40 mm) 60 mm apart with a 30 mm saddle between, a low tail fin."""
    t = (xx - 100.0) / 200.0  # 0 at the snout, 1 at the tail's end
    half_width = 25.0 * np.sqrt(np.clip(np.sin(np.pi * np.clip(t, 0, 1) * 0.95), 0, 1))
    profile = np.interp(t, [0.0, 0.15, 0.3, 0.45, 0.6, 0.85, 1.0],
                        [5.0, 35.0, 30.0, 40.0 if hump else 32.0, 30.0, 8.0, 4.0])
    across = 1.0 - ((yy - 150.0) / np.maximum(half_width, 1e-6)) ** 2
    inside = (t >= 0) & (t <= 1) & (across > 0)
    return np.where(inside, profile * np.sqrt(np.clip(across, 0, 1)), 0.0)


def noisy(height: np.ndarray, seed: int = 0, sigma_mm: float = 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = height + np.where(height > 0, rng.normal(0.0, sigma_mm, height.shape), 0.0)
    return out


def peaks(height: np.ndarray, px_per_mm: float) -> int:
    return count_height_peaks(height, height > 3.0, px_per_mm=px_per_mm, min_height_mm=3.0)


def box_and_cylinder(xx: np.ndarray, yy: np.ndarray, *, bridge_mm: float) -> np.ndarray:
    """The oblique preset's pair: a 200 x 150 x 150 mm box and a 100 mm x 250 mm cylinder 40
    mm behind it, the gap between them read as a band ramping from ``bridge_mm`` at the
    cylinder to 70 % of the box's top (an occluded band filled up to the box)."""
    h = box(xx, yy, 100.0, 300.0, 75.0, 225.0, 150.0)
    h = np.maximum(h, cylinder(xx, yy, 390.0, 150.0, 50.0, 250.0))
    band = (xx >= 300.0) & (xx < 345.0) & (yy >= 110.0) & (yy < 190.0)
    ramp = bridge_mm + (105.0 - bridge_mm) * (345.0 - xx) / 45.0
    return np.where(band & (h == 0), ramp, h)


@pytest.mark.parametrize("px_per_mm", [0.5, 1.0, 1.5])
def test_two_objects_joined_by_a_low_band_count_two_tops(px_per_mm: float) -> None:
    xx, yy = grid(px_per_mm)
    assert peaks(noisy(box_and_cylinder(xx, yy, bridge_mm=20.0)), px_per_mm) == 2
    # two 150 mm boxes touching through a 40 mm high, 30 mm long ledge
    two = np.maximum(box(xx, yy, 50.0, 250.0, 50.0, 200.0, 150.0),
                     box(xx, yy, 280.0, 480.0, 50.0, 200.0, 150.0))
    two = np.maximum(two, box(xx, yy, 250.0, 280.0, 100.0, 150.0, 40.0))
    assert peaks(noisy(two, 1), px_per_mm) == 2
    # three mussel-sized bodies (40 x 25 x 25 mm) in a row joined by 5 mm bridges
    small = sum(box(xx, yy, x, x + 40.0, 100.0, 125.0, 25.0) for x in (100.0, 150.0, 200.0))
    small = np.maximum(small, box(xx, yy, 100.0, 240.0, 108.0, 116.0, 5.0))
    assert peaks(noisy(small, 2, 0.5), px_per_mm) == 3


def test_a_band_ramping_almost_to_the_lower_top_is_one_object() -> None:
    # the saddle above half the box's height: nothing says two objects (a shoulder)
    xx, yy = grid(1.0)
    assert peaks(box_and_cylinder(xx, yy, bridge_mm=100.0), 1.0) == 1


@pytest.mark.parametrize("px_per_mm", [0.5, 1.0, 1.5])
def test_single_objects_count_one_top(px_per_mm: float) -> None:
    xx, yy = grid(px_per_mm)
    assert peaks(noisy(fish(xx, yy)), px_per_mm) == 1
    assert peaks(noisy(fish(xx, yy, hump=False), 3), px_per_mm) == 1
    # a pyramid 190 mm square, 150 mm high
    pyramid = np.clip(150.0 * (1.0 - np.maximum(abs(xx - 300.0), abs(yy - 150.0)) / 95.0),
                      0.0, None)
    assert peaks(noisy(pyramid, 4), px_per_mm) == 1
    # a 250 mm cylinder with a band fattened onto the belt beside it, ramping up to 95 mm
    cyl = cylinder(xx, yy, 300.0, 150.0, 50.0, 250.0)
    fat = (xx >= 230.0) & (xx < 250.0) & (abs(yy - 150.0) < 40.0)
    cyl = np.where(fat, 3.0 + 92.0 * (xx - 230.0) / 20.0, cyl)
    assert peaks(noisy(cyl, 5, 2.0), px_per_mm) == 1


def test_holes_in_a_top_do_not_split_it_but_a_wide_gap_does() -> None:
    xx, yy = grid(1.0)
    top = box(xx, yy, 100.0, 400.0, 50.0, 250.0, 150.0)
    holed = top.copy()
    holed[(xx >= 240.0) & (xx < 243.0) & (yy >= 50.0)] = np.nan  # a 3 mm stripe across it
    assert count_height_peaks(holed, top > 0, px_per_mm=1.0) == 1
    # a 40 mm gap of invalid pixels is no evidence of one object: its two halves stay two
    gapped = top.copy()
    gapped[(xx >= 230.0) & (xx < 270.0) & (yy >= 50.0)] = np.nan
    assert count_height_peaks(gapped, top > 0, px_per_mm=1.0) == 2


def test_measure_objects_reports_the_tops_of_each_object() -> None:
    px_per_mm = 1.0
    xx, yy = grid(px_per_mm)
    merged = box_and_cylinder(xx, yy, bridge_mm=20.0)
    single = fish(xx, yy)
    # the fish in its own label below the pair (moved 0 mm: on its own grid rows)
    height = np.concatenate([merged, single], axis=0)
    labels = np.concatenate([(merged > 0) * 1, (single > 0) * 2], axis=0).astype(np.int32)
    xyz = np.stack([np.concatenate([xx, xx]), np.concatenate([yy, yy + 300.0]), height], -1)
    got = {m.track_id: m for m in measure_objects(height, labels, xyz, px_per_mm=px_per_mm,
                                                  belt_distance_mm=BELT_DISTANCE_MM)}
    assert got[1].peaks == 2 and got[2].peaks == 1
    assert got[1].to_dict()["peaks"] == 2
