"""Static content over the belt (a burnt-in CCTV clock, a fixed bar, dirt on the lens): it
stays put while the belt moves, so a pair matches it nowhere in the disparities searched and
its noise read as objects. It must be found, left unmeasured, and never become an object."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import run_clip, static_content_warning
from motionstereo.pipeline.static_content import bridge_static_gaps, static_textured
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry
from tests.helpers.pipeline_runs import burn_in_clock, read_pairs_csv

TRAVEL_PX = 23


def _belt(shape: tuple[int, int], seed: int = 1) -> np.ndarray:
    """A random belt texture (features of a few px), uint8."""
    rng = np.random.default_rng(seed)
    noise = cv2.GaussianBlur(rng.normal(0, 1, shape).astype(np.float32), (0, 0), 1.2)
    return np.clip(128 + 40 * noise / noise.std(), 0, 255).astype(np.uint8)


def _moving_pair(static: np.ndarray | None, box: tuple[slice, slice], *, gain: float = 1.0
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The later and earlier frame of a belt moved by TRAVEL_PX along the rows, with
    ``static`` pasted into both at ``box`` and the later frame's brightness scaled."""
    belt = _belt((120, 300 + TRAVEL_PX))
    later, earlier = belt[:, :300].copy(), belt[:, TRAVEL_PX:].copy()
    if static is not None:
        later[box] = earlier[box] = static
    later = np.clip(later * gain, 0, 255).astype(np.uint8)
    return later, earlier


def test_text_that_stays_put_over_a_moving_belt_is_found_and_nothing_else() -> None:
    """A 14 x 120 px block of high-contrast "text" is the same in both frames while the belt
    under and around it moves by 23 px; the later frame is 8 % brighter (flicker)."""
    box = (slice(50, 64), slice(90, 210))
    text = np.where(_belt((14, 120), seed=7) > 128, 230, 20).astype(np.uint8)
    later, earlier = _moving_pair(text, box, gain=1.08)
    found = static_textured(later, earlier, TRAVEL_PX)
    inside = np.zeros(found.shape, bool)
    inside[52:62, 92:208] = True
    assert found[inside].mean() > 0.95
    near = cv2.dilate(inside.astype(np.uint8), np.ones((15, 15), np.uint8)).astype(bool)
    assert not found[~near].any()
    # the same belt without the block: nothing is static
    later, earlier = _moving_pair(None, box, gain=1.08)
    assert not static_textured(later, earlier, TRAVEL_PX).any()


def test_a_pattern_that_runs_along_the_travel_is_not_called_static() -> None:
    """Grooves along the belt (every row constant) look the same after any travel: the test
    cannot tell, and must not call them static."""
    grooves = np.repeat(_belt((120, 1))[:, :1], 300, axis=1)
    assert not static_textured(grooves, grooves.copy(), TRAVEL_PX).any()


def test_a_region_limits_where_static_content_is_looked_for() -> None:
    box = (slice(50, 64), slice(90, 210))
    text = np.where(_belt((14, 120), seed=7) > 128, 230, 20).astype(np.uint8)
    later, earlier = _moving_pair(text, box)
    region = np.zeros(later.shape, bool)
    region[:, 150:] = True
    found = static_textured(later, earlier, TRAVEL_PX, region=region)
    assert found[:, 165:205].any() and not found[:, :150].any()
    with pytest.raises(InputError, match="shapes"):
        static_textured(later, earlier[:, :-1], TRAVEL_PX)


def test_a_bar_across_the_belt_is_static_up_to_the_belt_edges() -> None:
    """A textured bar crosses the belt (region: rows 20-99) and the room beyond it. No test
    window fits within 5 px of the belt's edges; before, the bar's 3 px there stayed
    unmarked, were matched (noise) and made 1-3 phantom objects a pair beside the bar on
    lab-sd. The bar is static up to the belt's edges, and nothing beside it is."""
    bar = (slice(None), slice(120, 150))
    texture = np.where(_belt((120, 30), seed=5) > 128, 220, 30).astype(np.uint8)
    later, earlier = _moving_pair(texture, bar)
    region = np.zeros(later.shape, bool)
    region[20:100] = True
    found = static_textured(later, earlier, TRAVEL_PX, region=region)
    assert found[20:100, 122:148].all()
    assert not found[~region].any()
    assert not found[:, :110].any() and not found[:, 160:].any()


def test_a_smooth_bar_whose_edges_are_static_is_static_inside() -> None:
    """A smooth painted bar (grey 200, texture std 1 DN: under the texture test) over a
    moving belt of lab-sd's contrast (std 12 DN): only the bar's edges against the belt
    pass the test; its inside, which did not change either, is static too (before, it was
    matched and read as an object at the height limit). The belt is not."""
    belt = (128 + 0.3 * (_belt((120, 300 + TRAVEL_PX)).astype(np.float32) - 128))
    smooth = 200 + (_belt((120, 50), seed=6).astype(np.float32) - 128) / 40
    later, earlier = belt[:, :300].copy(), belt[:, TRAVEL_PX:].copy()
    later[:, 120:170] = earlier[:, 120:170] = smooth
    later = np.clip(later * 1.05, 0, 255).astype(np.uint8)  # flicker
    found = static_textured(later, earlier.astype(np.uint8), TRAVEL_PX)
    assert found[12:108, 118:172].all()
    assert not found[:, :105].any() and not found[:, 185:].any()


def test_a_thin_static_band_across_an_object_is_bridged_a_broad_one_is_not() -> None:
    rows, cols = np.mgrid[0:60, 0:80].astype(np.float64)
    plane = 30.0 + 0.2 * rows + 0.1 * cols
    foreground = np.zeros(plane.shape, bool)
    foreground[10:50, 20:60] = True
    static = np.zeros(plane.shape, bool)
    static[28:33, :] = True  # 5 rows across the object and the belt beside it
    static[:, 70:] = True  # a broad region on the belt
    disparity = np.where(static, np.nan, plane)
    bridged = bridge_static_gaps(disparity, static, foreground, max_gap_px=8)
    assert (bridged == (static & foreground)).all()
    np.testing.assert_allclose(disparity[bridged], plane[bridged], atol=1e-9)
    assert np.isnan(disparity[static & ~foreground]).all()
    narrow = np.where(static, np.nan, plane)
    assert not bridge_static_gaps(narrow, static, foreground, max_gap_px=4).any()


def test_static_content_warning_counts_the_pairs_and_the_share_of_the_belt() -> None:
    records = [{"pair": 0, "static_px": 500}, {"pair": 1, "static_px": 0},
               {"pair": 2, "static_px": 1000}]
    warned = static_content_warning(records, belt_area_px=10_000)
    assert warned is not None and warned.startswith("static content over the belt in 2 of 3")
    assert "up to 10 % of the belt" in warned and "dropped" not in warned
    assert static_content_warning(records[1:2], belt_area_px=10_000) is None
    # objects dropped beside it as its noise are counted: a real one there would be hidden
    records[2]["static_objects_dropped"] = 2
    assert "2 object(s) lying wholly beside it" in static_content_warning(records, 10_000)


def _with_guard_bars(folder: Path) -> None:
    """Paste two static guard bars across the belt into every frame of ``folder`` (PNGs):
    a textured one (columns 420-450) and a smooth painted one (520-570, texture std about
    3 DN: under the texture test's 5 DN, its edges against the belt above it)."""
    rng = np.random.default_rng(4)
    textured = cv2.GaussianBlur((rng.random((360, 30, 3)) * 220 + 20).astype(np.uint8),
                                (0, 0), 0.8)
    faint = cv2.GaussianBlur(rng.normal(0, 1, (360, 50)).astype(np.float32), (0, 0), 0.8)
    faint = np.clip(150 + 4.5 * faint / faint.std(), 0, 255).astype(np.uint8)
    for path in sorted(folder.glob("*.png")):
        image = cv2.imread(str(path))
        image[:, 420:450] = textured
        image[:, 520:570] = faint[..., None]
        cv2.imwrite(str(path), image)


@pytest.mark.slow  # a render and a run: about 15 s on the shared 2 CPUs
def test_a_burnt_in_clock_and_guard_bars_make_no_objects_and_hide_what_is_under_them(
        tmp_path: Path) -> None:
    """lab-sd with two 100 x 80 x 40 mm boxes; a CCTV clock burnt into every frame crosses
    one box and runs over the belt, the frames flicker by up to 5 %, and two static guard
    bars cross the belt downstream of the boxes, one textured, one smooth. Before, the
    clock's line read as 2-3 extra objects 36-59 mm high, each "whole"; the textured bar's
    rims at the belt's edges made 1-3 phantom objects a pair beside it, and the smooth bar
    (only its edges found static) an object at the height limit. Now every pair holds the
    two boxes only, the crossed one not whole, and the run warns."""
    texture = {"kind": "noise", "feature_mm": 2.0, "contrast": 0.3, "mean": 0.6}
    box = {"kind": "box", "size_mm": [100.0, 80.0, 40.0], "tint": [0.9, 0.6, 0.4],
           "texture": texture}
    clip = render_clip(load_scene("lab-sd", {
        "frames": 6, "camera": {"motion_blur_samples": 1},
        "objects": [{**box, "position_mm": [-150.0, 0.0]},
                    {**box, "position_mm": [-150.0, -140.0]}]}), tmp_path / "clip")
    frames = burn_in_clock(clip, tmp_path / "frames", gain_jitter=0.05)
    _with_guard_bars(frames)
    out = tmp_path / "run"
    summary = run_clip(frames, true_belt_geometry(clip), out,
                       config=PipelineConfig(write_clouds=False, max_height_mm=100.0))
    assert summary["pairs"] >= 2
    with open(out / "objects.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    for pair in range(summary["pairs"]):
        objects = [r for r in rows if int(r["pair"]) == pair]
        assert len(objects) == 2, objects  # the boxes, nothing else
        crossed, free = sorted(objects, key=lambda r: -float(r["centroid_y_mm"]))
        assert abs(float(crossed["centroid_y_mm"])) < 15.0
        assert crossed["whole_in_view"] == "False"
        assert free["whole_in_view"] == "True"
        for r in objects:
            assert abs(float(r["max_height_mm"]) - 40.0) < 4.0, r
    for r in read_pairs_csv(out):
        assert int(r["static_px"]) > 1000 + 80 * 250, r  # the clock, the bars (80 px wide)
    assert any(w.startswith("static content over the belt in") for w in summary["warnings"])
