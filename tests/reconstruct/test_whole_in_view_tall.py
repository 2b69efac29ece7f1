"""at_height_limit and whole_in_view of tall objects (issue 19.1).

An object taller than the heights searched (``--max-height-mm``) has a top whose disparity the
match cannot reach: it reads whatever fitted best below the limit (a 260 mm cylinder searched
to 200 mm on mixed-grey-sd read 183-197 mm), so its peak alone does not show the limit; the
share of its pixels that matched on an edge of the range does.
"""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.reconstruct.measure import OUT_OF_RANGE_SHARE, measure_objects
from motionstereo.stereo.result import OUT_OF_RANGE, VALID

Z_MM = 750.0
PX_PER_MM = 0.8
SHAPE = (300, 480)
NADIR = (240.0, 150.0)


def trace_box(x0: float, x1: float, y0: float, y1: float, top: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """Height and belt-frame points where each pixel's ray first enters a box on the belt."""
    vv, uu = np.mgrid[0 : SHAPE[0], 0 : SHAPE[1]].astype(np.float64)
    px = (uu - NADIR[0]) / PX_PER_MM
    py = (NADIR[1] - vv) / PX_PER_MM
    with np.errstate(divide="ignore", invalid="ignore"):
        sx = np.sort(np.stack([x0 / px, x1 / px]), axis=0)
        sy = np.sort(np.stack([y0 / py, y1 / py]), axis=0)
    enter = np.maximum.reduce([sx[0], sy[0], np.full(SHAPE, 1.0 - top / Z_MM)])
    leave = np.minimum.reduce([sx[1], sy[1], np.ones(SHAPE)])
    s = np.where(enter <= leave, enter, 1.0)
    height = Z_MM * (1.0 - s)
    return height, np.stack([px * s, py * s, height], axis=-1)


def test_an_object_taller_than_the_heights_searched_is_at_the_limit() -> None:
    """Its top matched nothing the search could reach: what fitted best reads below the
    limit, and some of its pixels sit on an edge of the range (OUT_OF_RANGE)."""
    height, xyz = trace_box(-30.0, 30.0, -30.0, 30.0, 190.0)  # what the match made of it
    labels = (height > 0).astype(np.int32)
    validity = np.where(labels > 0, VALID, 0).astype(np.uint16)
    kw = dict(px_per_mm=PX_PER_MM, belt_distance_mm=Z_MM, height_limit_mm=200.0)
    (clean,) = measure_objects(height, labels, xyz, validity=validity, **kw)
    assert not clean.at_height_limit and clean.whole_in_view
    v, u = np.nonzero(labels)
    share = int(np.ceil(OUT_OF_RANGE_SHARE * len(v))) + 1
    validity[v[::len(v) // share][:share], u[::len(v) // share][:share]] |= OUT_OF_RANGE
    (m,) = measure_objects(height, labels, xyz, validity=validity, **kw)
    assert m.at_height_limit
    assert m.max_height_mm == pytest.approx(190.0, abs=1.0)
    # a few edge matches (an occluding edge) do not make it so
    few = np.where(labels > 0, VALID, 0).astype(np.uint16)
    few[v[:3], u[:3]] |= OUT_OF_RANGE
    (ok,) = measure_objects(height, labels, xyz, validity=few, **kw)
    assert not ok.at_height_limit


TEXTURE = {"kind": "noise", "feature_mm": 2.0, "contrast": 0.16, "mean": 0.5}


def _truth_whole(truth, frame: int, oid: int) -> bool:
    """The object shows in the raw frame and touches none of its borders."""
    m = truth.mask(frame) == oid
    return bool(m.any()) and not (m[0].any() or m[-1].any() or m[:, 0].any()
                                  or m[:, -1].any())


@pytest.mark.slow
def test_a_cylinder_taller_than_searched_is_at_the_limit_and_whole_pairs_read_it(
    tmp_path,
) -> None:
    """issue 19.1's unseen scene: mixed-grey-sd, a 260 mm cylinder (textured like the belt)
    and a 12 mm tray. Searched to the default 200 mm, every row of the cylinder says it may be
    taller (before: 183-197 mm, whole, not at the limit, in 14 of 37 pairs); searched to 300
    mm, the pairs the run calls whole are those the camera sees it wholly in, at 260 mm."""
    import csv

    from motionstereo.api import reconstruct
    from motionstereo.synth import load_scene, render_clip
    from motionstereo.synth.truth import load_truth, true_belt_geometry

    scene = load_scene("mixed-grey-sd", {"frames": 22, "objects": [
        {"kind": "cylinder", "size_mm": [100.0, 260.0], "position_mm": [-200.0, 60.0],
         "texture": TEXTURE, "tint": [0.8, 0.8, 0.8]},
        {"kind": "box", "size_mm": [200.0, 150.0, 12.0], "position_mm": [-520.0, -40.0],
         "yaw_deg": 15.0, "texture": TEXTURE, "tint": [0.8, 0.8, 0.8]}]})
    clip = render_clip(scene, tmp_path / "clip")
    geometry = true_belt_geometry(clip)
    truth = load_truth(clip)
    for limit in (200.0, 300.0):
        out = tmp_path / f"run{limit:.0f}"
        reconstruct(clip / "clip.mp4", camera=geometry.camera, belt=geometry, out=out,
                    models=False, report=False, max_height_mm=limit, workers=1)
        with open(out / "pairs.csv", newline="") as fh:
            frames = {r["pair"]: (int(r["left_frame"]), int(r["right_frame"]))
                      for r in csv.DictReader(fh)}
        with open(out / "objects.csv", newline="") as fh:
            rows = [r for r in csv.DictReader(fh)]
        # the tracker numbers the cylinder first: it enters the view first
        cylinder = [r for r in rows if r["track_id"] == "1"]
        assert len(cylinder) >= 10
        for r in cylinder:
            left, right = frames[r["pair"]]
            if limit == 200.0:
                assert r["at_height_limit"] == "True", r
                continue
            if r["whole_in_view"] == "True":
                assert _truth_whole(truth, left, 1) and _truth_whole(truth, right, 1), r
        if limit == 300.0:
            whole = [r for r in cylinder if r["whole_in_view"] == "True"]
            heights = np.array([float(r["max_height_mm"]) for r in whole])
            assert np.median(heights) == pytest.approx(260.0, abs=3.0), heights
            # single pairs read up to 20 mm high (matcher fattening at the top's rim, kept by
            # the peak's 5 px median): most are within 5 mm
            assert np.mean(np.abs(heights - 260.0) <= 5.0) >= 0.75, heights
            seen = [r for r in cylinder if _truth_whole(truth, frames[r["pair"]][0], 1)
                    and _truth_whole(truth, frames[r["pair"]][1], 1)]
            assert len(whole) >= 0.8 * len(seen) > 0
