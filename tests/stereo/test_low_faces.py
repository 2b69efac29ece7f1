"""Low faces read as planes (``stereo.low_faces``), against a constructed scene with known
heights: a pyramid's noisy foot is averaged onto its planes, so the extent of its points
above 5 mm comes back to the truth's, while a box's rim, a thin fin and everything above
the low band keep the values read."""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.stereo.low_faces import low_face_surfaces, smooth_low_faces
from motionstereo.stereo.result import SMOOTHED, VALID

Z_MM = 750.0  # the belt's distance
BELT_PX = 82.67  # the lab rig's travel: about 0.11 px of disparity per mm of height
MM_PER_PX = 0.75  # the lab rig's belt pixel


def _disparity(height_mm: np.ndarray) -> np.ndarray:
    """The top-down grid's disparity of a point ``height_mm`` above the belt."""
    return BELT_PX * Z_MM / (Z_MM - height_mm)


def _height(disparity_px: np.ndarray) -> np.ndarray:
    return Z_MM * (1.0 - BELT_PX / disparity_px)


def _scene() -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """True heights (mm) of a 190 mm square pyramid 140 mm high (56-degree faces), a 70 mm
    box, a 3 px wide fin 12 mm high and a low dome 18 mm high (a fillet's rounded back), on
    a 400 x 700 px belt; the object mask; the parts."""
    vv, uu = np.mgrid[0:400, 0:700].astype(np.float64)
    half_px = 95.0 / MM_PER_PX
    cheb = np.maximum(np.abs(uu - 200.0), np.abs(vv - 200.0))
    pyramid = np.clip(140.0 * (1.0 - cheb / half_px), 0.0, None)
    box = (np.abs(uu - 520.0) <= 60) & (np.abs(vv - 120.0) <= 40)
    fin = (np.abs(uu - 520.0) <= 1) & (vv >= 250) & (vv <= 340)
    body = 18.0 * np.clip(1.0 - ((uu - 610.0) / 70.0) ** 2 - ((vv - 320.0) / 30.0) ** 2,
                          0.0, None)
    height = pyramid + 70.0 * box + 12.0 * fin + body
    objects = (pyramid > 0) | box | fin | (body > 0)
    return height, objects, {"pyramid": pyramid > 0, "box": box, "fin": fin, "body": body > 0}


def _extent_above_mm(height_mm: np.ndarray, part: np.ndarray, *, axis: int) -> float:
    """The extent of the part's pixels higher than 5 mm along ``axis``, mm."""
    index = np.nonzero((part & (height_mm > 5.0)).any(axis=1 - axis))[0]
    return float(index[-1] - index[0] + 1) * MM_PER_PX


def test_a_noisy_foot_is_averaged_onto_its_planes_and_steps_keep_their_values() -> None:
    height, objects, parts = _scene()
    rng = np.random.default_rng(13)
    truth = _disparity(height)
    # 0.08 px of matching noise on the objects (0.7 mm of height), none on the belt (which
    # the pipeline sets at the travel)
    read = truth + np.where(objects, rng.normal(0.0, 0.08, truth.shape), 0.0)
    smoothed = read.copy()
    validity = np.full(read.shape, VALID, np.uint16)
    changed = smooth_low_faces(smoothed, objects, BELT_PX, Z_MM, validity=validity)
    assert changed > 0
    # every pixel given a fitted value says so, and no other
    marked = (validity & SMOOTHED) != 0
    assert marked.sum() == changed and np.all(marked == (smoothed != read))
    assert np.all(validity & VALID) and not marked[~objects].any()
    with pytest.raises(InputError, match="validity"):
        smooth_low_faces(read.copy(), objects, BELT_PX, Z_MM, validity=validity[1:])
    pyramid = parts["pyramid"]
    foot = pyramid & (height > 3.0) & (height < 18.0) & (_height(truth) < 18.0)
    # the foot's planes: noise down (7 x 7 px of independent noise: 7x less), no bias
    before = _height(read[foot]) - height[foot]
    after = _height(smoothed[foot]) - height[foot]
    assert np.sqrt(np.mean(after ** 2)) < 0.35 * np.sqrt(np.mean(before ** 2))
    assert abs(float(np.mean(after))) < 0.05
    # the pyramid's extent above 5 mm (the truth's: 183.3 mm) is read within a pixel again
    # (the noisy foot's highest pixels had set it)
    true_mm = _extent_above_mm(height, pyramid, axis=1)
    read_mm = _extent_above_mm(_height(read), pyramid, axis=1)
    assert read_mm >= true_mm + 2 * MM_PER_PX
    for axis in (0, 1):
        assert abs(_extent_above_mm(_height(smoothed), pyramid, axis=axis)
                   - _extent_above_mm(height, pyramid, axis=axis)) <= MM_PER_PX
    # a curved back keeps its curvature (a window's mean would lower it 0.2 mm): no bias
    flank = parts["body"] & (height > 3.0)
    changed_flank = flank & (smoothed != read)
    assert changed_flank.sum() > 0.5 * flank.sum()
    flank_error = _height(smoothed[changed_flank]) - height[changed_flank]
    assert abs(float(np.mean(flank_error))) < 0.1
    # what is no smooth surface over the window keeps its values: the box's rim and top, the fin;
    # and so does everything above the low band (the pyramid's upper faces)
    for kept in (parts["box"], parts["fin"], pyramid & (height > 25.0)):
        np.testing.assert_array_equal(smoothed[kept], read[kept])
    # nothing outside the objects changes (the belt), nor a pixel whose window holds a gap
    np.testing.assert_array_equal(smoothed[~objects], read[~objects])
    gap = read.copy()
    gap[200, 200 - 120] = np.nan  # on the pyramid's foot, 7 mm high
    marked, _ = low_face_surfaces(gap, objects, BELT_PX, Z_MM)
    assert not marked[195:206, 75:86].any() and marked[200, 200 - 114]


def test_bad_inputs_are_refused_clearly() -> None:
    d = np.full((20, 20), BELT_PX)
    with pytest.raises(InputError, match="same 2-D shape"):
        low_face_surfaces(d, np.ones((20, 21), bool), BELT_PX, Z_MM)
    with pytest.raises(InputError, match="belt_px > 0"):
        low_face_surfaces(d, np.ones((20, 20), bool), 0.0, Z_MM)
    with pytest.raises(InputError, match="ceiling_mm"):
        low_face_surfaces(d, np.ones((20, 20), bool), BELT_PX, 10.0)


def _smoothed_on_the_whole_frame(d: np.ndarray, objects: np.ndarray, validity: np.ndarray
                                 ) -> int:
    """``smooth_low_faces`` as it was (session 19): the low pixels, the copy of the values
    and the writes on the whole frame, the fit on the low pixels' box."""
    import cv2

    from motionstereo.stereo import low_faces

    radius = low_faces.LOW_FACE_RADIUS_PX
    changed = np.zeros(d.shape, bool)
    values = np.asarray(d, np.float64).copy()
    ceiling_px = (BELT_PX * Z_MM / (Z_MM - low_faces.LOW_FACE_CEILING_MM) - BELT_PX)
    with np.errstate(invalid="ignore"):
        low = objects & np.isfinite(d) & (d - BELT_PX <= ceiling_px)
    rows, cols = np.nonzero(low.any(axis=1))[0], np.nonzero(low.any(axis=0))[0]
    if len(rows):
        box = (slice(max(rows[0] - radius, 0), rows[-1] + radius + 1),
               slice(max(cols[0] - radius, 0), cols[-1] + radius + 1))
        crop = d[box]
        finite = np.isfinite(crop)
        r = np.where(finite, crop - BELT_PX, 0.0).astype(np.float64)

        def mean(a: np.ndarray) -> np.ndarray:
            return cv2.boxFilter(a, cv2.CV_64F, (2 * radius + 1,) * 2, normalize=True,
                                 borderType=cv2.BORDER_CONSTANT)

        vv, uu = np.mgrid[0:crop.shape[0], 0:crop.shape[1]].astype(np.float64)
        full = mean(finite.astype(np.float64)) > 1.0 - 1e-9
        fitted, residual2 = low_faces._quadratic_fit(r, uu, vv, radius, mean)
        changed[box] = low[box] & full & (
            residual2 <= low_faces.LOW_FACE_MAX_RESIDUAL_PX ** 2)
        values[box] = np.where(changed[box], fitted + BELT_PX, values[box])
    d[changed] = values[changed]
    validity[changed] |= SMOOTHED
    return int(changed.sum())


@pytest.mark.parametrize("shift", [(0, 0), (-190, 0), (0, -190), (150, 300)])
def test_the_low_pixels_box_changes_what_the_whole_frame_did(shift: tuple[int, int]) -> None:
    """Worked on the low pixels' box only, the pixels changed, their values (float64 and
    float32 disparities), the validity bits and the count are those of the whole-frame
    version, with objects at the frame's edges (the scene rolled onto them), holes and
    none low."""
    height, objects, _ = _scene()
    height, objects = (np.roll(a, shift, axis=(0, 1)) for a in (height, objects))
    rng = np.random.default_rng(sum(shift) + 500)
    read = _disparity(height) + np.where(objects, rng.normal(0.0, 0.08, height.shape), 0.0)
    read[rng.random(read.shape) < 0.002] = np.nan
    for dtype in (np.float64, np.float32):
        for mask in (objects, objects & (height > 30.0), np.zeros_like(objects)):
            d = read.astype(dtype)
            want, got = d.copy(), d.copy()
            want_bits = np.full(d.shape, VALID, np.uint16)
            got_bits = want_bits.copy()
            count = _smoothed_on_the_whole_frame(want, mask, want_bits)
            assert smooth_low_faces(got, mask, BELT_PX, Z_MM, validity=got_bits) == count
            assert got.tobytes() == want.tobytes() and np.array_equal(got_bits, want_bits)
            if mask is objects and dtype is np.float64:
                assert count > 1000
