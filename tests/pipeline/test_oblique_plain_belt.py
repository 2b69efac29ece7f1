"""Tall objects on a plain belt seen obliquely (`oblique-sd`, issue 19): the belt contact's
search reaches the belt, points floating over the belt leave the box's outline, the top
beyond the belt is the box's, and a pair with no measured travel is called unreliable.

On `oblique-sd` the belt's texture is about 1 DN after H.264, so its travel is measured on
the box (150 mm) and the cylinder (220 mm) riding on it: up to 24 % long. The belt-contact
correction puts the objects' lowest visible parts on the belt, but the disparities were
searched only 4 % of Z_b below the belt: its floor was cut off at about -68 mm, the
baseline stayed 13.75 % long and the box's top read 65 mm (2026-12-20). A floor at the bottom
of the search now has the pair matched again, searched as low as the objects' heights allow.
Checked against the renderer's truth: the true belt travel of each pair and the box's true
heights.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from motionstereo.io.products import load_grid
from motionstereo.pipeline import writer
from motionstereo.pipeline.monocular import (
    _MOVED_WINDOW_PX,
    _STATIC_WINDOW_PX,
    PipelineConfig,
    _static,
)
from motionstereo.pipeline.run import (
    UNRELIABLE_BASELINE_SHARE,
    make_segmenter_for,
    run_clip,
    unreliable_travel_warning,
)
from motionstereo.pipeline.surroundings import SurroundingsBackground
from motionstereo.reconstruct import model_files
from motionstereo.reconstruct.model_files import build_object_models
from motionstereo.segment import colour_edges
from motionstereo.segment.base import label_cores
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import load_truth, true_belt_geometry

#: frames skipped of the preset (the box and the cylinder move 20 mm a frame): the clip
#: starts where both are on the belt in view, as the preset's frames 24-31
SKIPPED_FRAMES = 24


def _true_travel_px(clip: Path, left: int, right: int, px_per_mm: float) -> float:
    """True belt travel between two frames at the sensor's middle row, aligned px."""
    truth = load_truth(clip)
    mid_row = truth.height_mm(left).shape[0] / 2
    return (truth.belt_mm_at_row(left, mid_row) - truth.belt_mm_at_row(right, mid_row)) * px_per_mm


def _oblique_scene(skipped_frames: int = SKIPPED_FRAMES) -> dict:
    scene = load_scene("oblique-sd", {"frames": 8, "camera": {"motion_blur_samples": 1}})
    speed_mm_s = float(scene["belt"]["speed"]["speed_mm_s"])
    step_mm = speed_mm_s / float(scene["camera"]["fps"]) * skipped_frames
    for obj in scene["objects"]:
        obj["position_mm"] = [obj["position_mm"][0] + step_mm, obj["position_mm"][1]]
    return scene


def _recording_outlines(monkeypatch: pytest.MonkeyPatch, module: Any
                        ) -> dict[bytes, list[tuple[np.ndarray, int]]]:
    """The outlines ``module`` takes for its objects, by the labels they came from, each
    with the number of pixels its colour edges took off the labels' cores."""
    taken: dict[bytes, list[tuple[np.ndarray, int]]] = {}

    def recorded(labels: np.ndarray, margin_px: int, *args: Any) -> np.ndarray:
        outlines = colour_edges.object_outlines(labels, margin_px, *args)
        moved = int((label_cores(labels, margin_px) > 0).sum() - (outlines > 0).sum())
        taken.setdefault(np.asarray(labels, np.int64).tobytes(), []).append((outlines, moved))
        return outlines

    monkeypatch.setattr(module, "object_outlines", recorded)
    return taken


@pytest.mark.slow
def test_oblique_box_heights_with_the_travel_measured_on_tall_objects(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    clip, out = tmp_path / "clip", tmp_path / "out"
    render_clip(_oblique_scene(), clip)
    geometry = true_belt_geometry(clip)
    config = PipelineConfig(max_height_mm=250.0, write_clouds=False)
    measured = _recording_outlines(monkeypatch, writer)
    modelled = _recording_outlines(monkeypatch, model_files)
    summary = run_clip(clip / "clip.mp4", geometry, out, config=config,
                       segmenter=make_segmenter_for("threshold", geometry))
    assert summary["complete"] and summary["pairs"] >= 4
    assert not any("is unreliable" in w for w in summary["warnings"])
    truth, grid = load_truth(clip), load_grid(out)
    errors, tops = [], []
    for r in csv.DictReader(open(out / "pairs.csv", newline="")):
        left, right = int(r["left_frame"]), int(r["right_frame"])
        true_px = _true_travel_px(clip, left, right, geometry.px_per_mm)
        # the travel measured on the objects is long by their heights' share ...
        assert float(r["travel_px"]) / true_px - 1 > 0.1, (r, true_px)
        # ... the belt contact takes it back (it stayed 13.75 % long, cut off by the search)
        baseline_px = float(r["baseline_mm"]) * geometry.px_per_mm
        assert r["belt_contact_mm"] != "" and float(r["belt_contact_mm"]) < -100.0, r
        assert abs(baseline_px / true_px - 1) < 0.025, (r, true_px)
        est = np.load(out / "height_mm" / f"{int(r['pair']):06d}.npy")
        t_height = grid.resample(truth.height_mm(left))
        box = (grid.resample(truth.mask(left)) == 1) & (t_height > 2.0) & np.isfinite(est)
        errors.append((est - t_height)[box])
        tops.append(float(np.median(est[box & (t_height > 148.0)])))
    e = np.concatenate(errors)
    p95 = float(np.percentile(np.abs(e), 95))
    print(f"oblique box: median {np.median(e):+.2f} mm, p95 |e| {p95:.2f} mm, tops {tops}")
    # the box's top (150 mm) read 65 mm, then 2-6 mm low: the contact's 3rd percentile sat
    # up the face the box shows the camera (its heights spread evenly from the belt up, its
    # foot rounded by the matcher), the baselines 1-1.5 % long; the floor is now
    # extrapolated along that face (reconstruct.belt_contact): 148.9-151.2 mm
    assert all(147.0 < top < 153.0 for top in tops), tops
    assert p95 < 11.0  # 100 mm, then 12-13; the target is 5 mm (issue 19)
    boxes = [o for o in csv.DictReader(open(out / "objects.csv"))
             if float(o["max_height_mm"]) > 100.0]
    heights = [float(o["max_height_mm"]) for o in boxes]
    # the maximum (of the heights median-filtered over 5 px) read the top's noise above it:
    # +2.5..+5.2 % (153.7-157.7 mm); a flat top now reads its level, the median of the
    # points near its maximum (measure.top_height_mm): 149.0-151.6 mm
    assert heights and all(0.98 < h / 150.0 < 1.02 for h in heights), heights
    # the belt at the box's near foot, labelled and read near the top's height (a plain
    # belt's unpainted rim), put points 100-150 mm before the box: it read 207-255 mm
    # across (150) and 274-307 mm along (200, the view's edge cuts it); those points float
    # over belt the camera sees and leave the outline (143-188 x 196-240 mm; the top read
    # 5-10 mm low then, but with it at its height the 64-frame clip's box is still 185 mm
    # across, 188 before: the excess is not the top's height)
    sizes = [(float(o["length_mm"]), float(o["width_mm"])) for o in boxes]
    # every view here is cut by the belt ROI's end; since the grid reaches past it (issue
    # 19.1) the views hold the box's part there too, where a plain belt's mismatches can
    # join: 184-229 mm wide, 221-252 long (143-188 x 196-240 when the grid's end cut them);
    # with the contact's baseline right as well, one of the five read 273 x 227 mm (these
    # views are parts, not whole: their sizes are not claimed; the medians are the check);
    # the belt beside the box's ends read at its face's height, and the face's foot read
    # high, stood 12-40 mm in front of the face, held up by nothing but belt at their feet:
    # medians 231.0 x 185.9 mm with them, 219.8 x 180.9 without; the plain surroundings
    # 2-3 px past the top's far edge (beyond the belt) were labelled with the top's height
    # (the painting's 7 px window called them moved): 219.8 x 164.0 without them
    # the rectangle around all of the box's points took the outermost of its faces' noise
    # and of the belt its outline carried: 215.6-225.2 x 160.1-171.6 mm (medians 219.4 x
    # 163.3, +9.7 / +8.9 %); its flat top stands over all else it has, and its top seen
    # from above, projected down, is its length and width (measure.top_points): at its
    # level, 205.5-209.7 x 153.7-157.8 (medians 207.6 x 156.6: the upper 4 mm of the faces
    # it shows the camera, placed at the level, stood 4-5 mm in front of them); with the
    # points below the level on its sides facing the nadir where measured, 204.0-209.0 x
    # 150.7-154.4 (medians 206.7 x 153.9, +3.4 / +2.6 %; issue 19's 2 %: W met on the
    # 64-frame clip, L not: the top's heights fattened down its end face, 2-5 mm, and the
    # belt past its ends inside the segmenter's outline read at the top's level); with the
    # outlines at their colour edges where they read the top's level (segment.colour_edges)
    # 204.0-209.0 x 150.7-154.4 (medians 207.3 x 153.6: these early views' ends hold
    # little such belt; the 64-frame clip's box 207.4 -> 204.1 mm long)
    length_mm = float(np.median([length for length, _ in sizes]))
    width_mm = float(np.median([w for _, w in sizes]))
    assert abs(length_mm / 200.0 - 1) < 0.045 and abs(width_mm / 150.0 - 1) < 0.035, sizes
    assert all(abs(length / 200.0 - 1) < 0.055 and abs(w / 150.0 - 1) < 0.04
               for length, w in sizes), sizes
    whole = [(float(o["length_mm"]), float(o["width_mm"])) for o in boxes
             if o["whole_in_view"] == "True"]
    assert whole and all(abs(length / 200.0 - 1) < 0.055 and abs(w / 150.0 - 1) < 0.04
                         for length, w in whole), whole
    # the top beyond the belt's far edge is the box's: looked for at the travel measured on
    # the tops it read 0-3 mm and 18 % of the top was left out; at the contact's baseline
    # 7-12 % is
    shares = []
    for r in csv.DictReader(open(out / "pairs.csv", newline="")):
        left, pair = int(r["left_frame"]), int(r["pair"])
        labels = cv2.imread(str(out / "foreground" / f"{pair:06d}.png"), cv2.IMREAD_UNCHANGED)
        top = ((grid.resample(truth.mask(left)) == 1)
               & (grid.resample(truth.height_mm(left)) > 145.0))
        shares.append(float(np.mean(labels[top] > 0)))
    assert all(share > 0.86 for share in shares), shares
    # the box's model fused over the pairs leaves the floating points out too (281 x 230 mm
    # with them, 208 x 172 without; its views are parts, cut by the grid's end)
    (track,) = [t for t in build_object_models(out, min_views=2, render=False)["tracks"]
                if t["model_height_mm"] and t["model_height_mm"] > 100.0]
    assert track["model_width_mm"] < 200.0 and track["model_length_mm"] < 250.0, track
    _assert_the_same_outlines(measured, modelled)


def _assert_the_same_outlines(measured: dict[bytes, list[tuple[np.ndarray, int]]],
                              modelled: dict[bytes, list[tuple[np.ndarray, int]]]) -> None:
    """The models took each pair's objects with the outlines it was measured on, to the
    pixel (filled heights included, which the models' points leave out), and the colour
    edges moved some of those outlines in."""
    assert modelled.keys() == measured.keys() and len(measured) >= 4
    for labels, taken in modelled.items():
        assert all(np.array_equal(o, measured[labels][0][0]) for o, _ in taken)
    assert sum(v[0][1] for v in measured.values()) > 0


def test_plain_surroundings_beside_a_moving_top_are_still() -> None:
    """A textured top moving along its own edge (a box's far edge along the travel, past the
    belt) beside plain static surroundings (H.264's +/-1 DN): the surroundings 2 px or more
    past the edge did not change, so they are no part of the object there. The painting's
    wider window reached 3 px past the edge, where the matcher's window gives those pixels
    the top's height (oblique-sd: labelled 1-3 px past the box's top, read 133-147 mm, its
    far side read 14 mm wide, 9 with them left out)."""
    rng = np.random.default_rng(3)
    edge, travel = 40, 23
    texture = cv2.GaussianBlur(rng.normal(size=(80, 200 + travel)).astype(np.float32), (0, 0), 1.0)
    top = 150.0 + 40.0 * texture / texture.std()
    later, earlier = top[:, :200].copy(), top[:, travel:].copy()
    for frame in (later, earlier):
        frame[:edge] = 64.0 + rng.normal(0.0, 1.0, (edge, 200))  # static, plain (noise only)
    later, earlier = (np.clip(f, 0, 255).astype(np.uint8) for f in (later, earlier))
    still = _static(later, earlier, window_px=_MOVED_WINDOW_PX)
    assert still[: edge - 2].all()  # 2 px past the edge and beyond
    assert still[edge:].mean() < 0.01  # the moving top is not still
    wide = _static(later, earlier, window_px=_STATIC_WINDOW_PX)
    assert not wide[edge - 2 : edge].any()  # the wider window: 2-3 px of surroundings moved
    assert np.mean(~wide[edge - 3]) > 0.5


def test_the_band_a_top_uncovers_beyond_the_belt_shows_the_surroundings() -> None:
    """A textured top moving past the belt's far edge over plain static surroundings (H.264's
    +/-1 DN): behind its trailing end lies the band it uncovered between the pair's frames.
    That band changed (the top was there in the earlier frame), so the pair's own test calls
    it moved, and the matcher gave the surround shown there a height whose point fell on the
    box (oblique-sd: 9-14 px behind the box's trailing end read 84-111 mm, the box 183-233 mm
    wide in 5 of its 31 whole views). The surroundings' background, learnt where nothing
    moved in the frames before, tells it: the band reads the background, the top does not."""
    rng = np.random.default_rng(5)
    rows, cols, top_px, step_px, pair_frames = 40, 260, 90, 12, 3
    texture = cv2.GaussianBlur(rng.normal(size=(rows, 2 * cols)).astype(np.float32), (0, 0), 1.0)
    texture = 150.0 + 40.0 * texture / texture.std()
    surround = 64.0 + 6.0 * np.linspace(0, 1, cols)[None, :]  # plain, a little vignetting
    background = SurroundingsBackground([(0, rows)])
    frames = []
    for k in range(16):
        frame = surround + rng.normal(0.0, 1.0, (rows, cols))
        start = -top_px + step_px * k  # the top enters from the left, moving along +u
        c0, c1 = max(start, 0), min(start + top_px, cols)
        if c1 > c0:  # the top's texture moves with it
            frame[:, c0:c1] = texture[:, c0 - start + 200 : c1 - start + 200]
        frames.append(np.clip(frame, 0, 255).astype(np.uint8))
        background.observe(frames[-1])
        background.keep_for(k)
    left_index = 15
    left, right = frames[left_index], frames[left_index - pair_frames]
    end = -top_px + step_px * left_index  # the top's trailing end in the later frame
    band = slice(end - step_px * pair_frames + 2, end - 2)  # uncovered since the earlier one
    moved = ~_static(left, right, window_px=_MOVED_WINDOW_PX)
    assert moved[:, band].mean() > 0.9  # the pair's test calls the band moved: no help
    shows = background.shows_background(left_index, left, left.shape)
    assert shows[2:-2, band].mean() > 0.95
    assert not shows[:, end + 2 : end + top_px - 2].any()  # the top is not the background
    assert shows[2:-2, end + top_px + 2 :].mean() > 0.95  # nor the surroundings ahead of it
    # nothing is the background before it was learnt, nor for a frame it was not kept for
    assert not SurroundingsBackground([(0, rows)]).shows_background(0, left, left.shape).any()
    assert not background.shows_background(99, left, left.shape).any()


def test_a_pair_with_no_measured_travel_is_called_unreliable() -> None:
    px_per_mm = 0.615
    ok = {"pair": 1, "status": "ok", "baseline_mm": 60.0, "baseline_sigma_px": 0.2}
    # the tracker's prediction across frames where nothing was measured (oblique-sd's first
    # pair: 37 px predicted for a true 234 px, sigma 1333 px)
    predicted = {"pair": 0, "status": "ok", "baseline_mm": 60.8, "baseline_sigma_px": 1333.3}
    limit = {"pair": 2, "status": "ok", "baseline_mm": 100.0,
             "baseline_sigma_px": UNRELIABLE_BASELINE_SHARE * 100.0 * px_per_mm * 0.99}
    unknown = {"pair": 3, "status": "ok", "baseline_mm": 60.0, "baseline_sigma_px": float("inf")}
    failed = {"pair": 4, "status": "failed", "baseline_mm": 0.0, "baseline_sigma_px": ""}
    assert unreliable_travel_warning([ok, limit, failed], px_per_mm) is None
    warning = unreliable_travel_warning([ok, predicted, limit, unknown, failed], px_per_mm)
    assert warning is not None
    assert "2 pair(s) (pair 0, 3) is unreliable" in warning
    assert "not to be trusted" in warning and "baseline_sigma_px" in warning


def _shown_whole(truth: Any, frame: int, object_id: int) -> bool:
    """The object is in the (raw) frame and touches none of its borders."""
    mask = truth.mask(frame) == object_id
    return bool(mask.any()) and not (mask[0].any() or mask[-1].any() or mask[:, 0].any()
                                     or mask[:, -1].any())


@pytest.mark.slow
def test_a_tall_box_past_the_belt_rois_end_is_whole(tmp_path: Path) -> None:
    """`oblique-sd`'s frames 29-36: the box (150 mm) is wholly in view, its top past the belt
    ROI's end along the belt, which the belt's near edge sets (where the view is
    narrowest); the cylinder (220 mm) is still entering the view. The processing grid
    reached along the belt only as far as the ROI: its end cut the box in 4 of the 5 pairs.
    It now reaches as far as a 250 mm object above the ROI shows: the box is whole in most
    pairs, and an object is called whole only where both frames show all of it."""
    clip, out = tmp_path / "clip", tmp_path / "out"
    render_clip(_oblique_scene(skipped_frames=29), clip)
    geometry = true_belt_geometry(clip)
    config = PipelineConfig(max_height_mm=250.0, write_clouds=False)
    summary = run_clip(clip / "clip.mp4", geometry, out, config=config,
                       segmenter=make_segmenter_for("threshold", geometry))
    assert summary["complete"] and summary["pairs"] >= 4
    room_x, _, room_w, _ = summary["aligned_roi"]
    belt_x, _, belt_w, _ = summary["belt_roi"]
    assert room_x < belt_x - 100 and room_x + room_w > belt_x + belt_w + 100
    truth = load_truth(clip)
    frames = {r["pair"]: (int(r["left_frame"]), int(r["right_frame"]))
              for r in csv.DictReader(open(out / "pairs.csv", newline=""))}
    whole_box = 0
    for o in csv.DictReader(open(out / "objects.csv", newline="")):
        if o["whole_in_view"] != "True":
            continue
        top = float(o["max_height_mm"])
        object_id = 1 if abs(top / 150.0 - 1) < 0.1 else 2 if abs(top / 220.0 - 1) < 0.1 else 0
        assert object_id, o  # a whole object is the box or the cylinder
        left, right = frames[o["pair"]]
        # never whole where a frame does not show all of it (the cylinder is entering)
        assert _shown_whole(truth, left, object_id), o
        assert _shown_whole(truth, right, object_id), o
        whole_box += object_id == 1
    assert whole_box >= 3, whole_box  # 1 of 5 pairs before (cut by the grid's end)


def test_specks_beside_a_top_past_the_end_and_the_belt_do_not_cut_it() -> None:
    """What is cut beyond the ROI's end next to an object is carried over the segmenter's
    margin onto its core (``_cut_at_ends_to_cores``). Off the belt's rows there (past the
    end and across the belt at once) `oblique-sd`'s cylinder was cut in pairs 21 and 27,
    which the camera saw whole, by 1-2 pixels beside its top (the surroundings it uncovered,
    read near its height, marked as a part hanging past the belt): a speck is no longer
    carried there; a region of an object's size is, and on the belt's rows any cut is."""
    from types import SimpleNamespace

    from motionstereo.pipeline.monocular import MotionStereoPipeline
    from motionstereo.segment.base import label_cores
    from motionstereo.stereo import result as vbits

    shape, margin = (120, 200), 3
    off_belt = np.ones(shape, bool)
    off_belt[60:, 100:] = False  # the belt ROI: rows 60 on, columns 100 on
    ends = np.zeros(shape, bool)
    ends[60:, :100] = True  # past the end, on the belt's rows
    past = np.zeros(shape, bool)
    past[60:, 99] = True
    columns = off_belt.copy()
    columns[:, 100:] = False
    fake = SimpleNamespace(_past_ends=past, _ends_columns=columns, _belt_ends=ends,
                           _min_object_px=57)

    def cut_core(cut: np.ndarray) -> bool:
        foreground = np.zeros(shape, bool)
        foreground[10:50, 30:70] = True  # a top past the end and beyond the belt's far edge
        foreground[50:100, 60:130] = True  # its body on the belt
        validity = np.full(shape, vbits.VALID, np.uint16)
        validity[cut] |= vbits.CUT_OFF_BELT
        MotionStereoPipeline._cut_at_ends_to_cores(fake, validity, foreground, margin)
        core = label_cores(foreground.astype(np.int32), margin) > 0
        ring = cv2.dilate(core.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        return bool(((validity[ring] & vbits.CUT_OFF_BELT) != 0).any())

    speck = np.zeros(shape, bool)
    speck[20:22, 29] = True  # 2 px just beside the top
    assert not cut_core(speck)  # it cut the object before
    region = np.zeros(shape, bool)
    region[15:45, 20:30] = True  # 300 px of the top unmeasured beside it
    assert cut_core(region)
    on_belt = np.zeros(shape, bool)
    on_belt[70, 59] = True  # one pixel at the object's foot past the end, on the belt's rows
    assert cut_core(on_belt)
    unseen = np.zeros(shape, bool)
    assert not cut_core(unseen)



def test_the_margin_of_belt_at_the_rois_end_does_not_cut_an_object() -> None:
    """An object the ROI's end cuts is marked cut where it stands at the end's column with
    what is just past the end neither its part nor belt (``_mark_cut_at_ends``). It stood
    wherever its outline reached the end column, and the outline holds the segmenter's
    margin of belt: behind a tall object the belt it hid in the earlier frame reads at its
    height past the end (occluded, filled from it), and `oblique-sd`'s box (pairs 7-9) and
    cylinder (pair 22), which the camera saw whole, were cut where only the margin of their
    rounded outlines reached the end. The object now stands at the end where its core (the
    outline less the margin, taken as going on past the end) does: one going on past the
    end is still cut, and so is one whose straight side lies within the margin of the end
    (there the margin is not told from the core: not fixed)."""
    from types import SimpleNamespace

    from motionstereo.pipeline.monocular import MotionStereoPipeline
    from motionstereo.stereo import result as vbits

    shape, margin = (120, 200), 3
    belt_box = (slice(40, 120), slice(100, 200))  # the belt ROI: rows 40 on, columns 100 on
    past = np.zeros(shape, bool)
    past[belt_box[0], 99] = True  # the column just past the ROI's end
    fake = SimpleNamespace(_past_ends=past, _belt_box=belt_box,
                           config=SimpleNamespace(foreground_grow_mm=2.0))
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin + 1,) * 2)

    def marked(seen: np.ndarray) -> int:
        """Pixels marked cut beside an object the segmenter saw at ``seen``, its outline
        with the margin, cut at the ROI's end; past the end the belt it hid in the earlier
        frame (columns 92-99) is filled at its height."""
        outline = cv2.dilate(seen.astype(np.uint8), disk).astype(bool)
        on_belt = outline.copy()
        on_belt[:, :100] = False
        heights = np.zeros(shape, np.float32)
        heights[outline] = 130.0
        heights[50:100, 92:100] = 130.0
        validity = np.full(shape, vbits.VALID, np.uint16)
        validity[50:100, 92:100] |= vbits.OCCLUDED | vbits.FILLED
        MotionStereoPipeline._mark_cut_at_ends(fake, on_belt, on_belt, heights, validity,
                                               margin)
        return int(np.count_nonzero(validity & vbits.CUT_OFF_BELT))

    v, u = np.mgrid[:shape[0], :shape[1]]
    round_at = lambda first: (v - 75) ** 2 + (u - first - 20) ** 2 <= 20 ** 2  # noqa: E731
    assert marked(round_at(103)) == 0  # 3 px from the end: cut before
    assert marked(round_at(90)) > 0  # going on past the end
    side = np.zeros(shape, bool)
    side[60:90, 102:160] = True
    assert marked(side) > 0  # a straight side 2 px from the end
