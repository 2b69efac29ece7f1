"""The belt's surface read by the unpainted match: cells against a known surface, the run's
surface over its pairs, and the warning on a rendered crowned belt (a scene built to break
"the belt is the calibrated plane"); and the same heights' spread, the run's matching
precision, on a lens out of focus (a scene built to break "the frames are sharp")."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.pipeline.belt_surface import (
    BELT_CELL_MIN_SHARE,
    BELT_NOISE_WARN_PX,
    BELT_SURFACE_WARN_MM,
    belt_noise_summary,
    belt_noise_warning,
    belt_spread_about_cells_mm,
    belt_surface_cells,
    belt_surface_summary,
    belt_surface_warning,
    cell_px,
)


def _tilted_belt(shape=(100, 160), *, slope_mm_px=0.02, noise_mm=0.8, seed=0):
    """Heights of a belt tilted along its rows, with noise, 2 % gross mismatches and NaNs."""
    rng = np.random.default_rng(seed)
    rows = np.arange(shape[0], dtype=np.float64)[:, None]
    truth = np.broadcast_to(slope_mm_px * rows, shape)
    h = truth + rng.normal(0.0, noise_mm, shape)
    wild = rng.random(shape) < 0.02
    h[wild] = rng.uniform(-60.0, 60.0, wild.sum())
    h[rng.random(shape) < 0.05] = np.nan
    return truth, h


def test_cells_read_a_tilted_belt_through_noise_and_mismatches() -> None:
    truth, h = _tilted_belt()
    belt = np.ones(h.shape, bool)
    belt[30:60, 40:90] = False  # an object
    cells = belt_surface_cells(h, belt, side_px=20)
    assert cells.shape == (5, 8)
    expected = np.array([truth[r * 20:(r + 1) * 20, 0].mean() for r in range(5)])
    finite = np.isfinite(cells)
    # the object's cells that keep a quarter of their belt still count; the clipped
    # mismatches move a cell by a little (their share beyond the belt's 1st-99th percentile)
    assert finite.sum() >= 36
    err = (cells - expected[:, None])[finite]
    assert np.abs(err).max() < 0.35 and abs(np.median(err)) < 0.1


def test_the_spread_about_the_cells_is_the_noise_whatever_the_belts_shape() -> None:
    for slope_mm_px in (0.0, 0.02):
        _, h = _tilted_belt(slope_mm_px=slope_mm_px, noise_mm=0.8, seed=1)
        belt = np.ones(h.shape, bool)
        belt[30:60, 40:90] = False
        cells = belt_surface_cells(h, belt, side_px=20)
        spread = belt_spread_about_cells_mm(h, belt, cells, side_px=20)
        # the robust spread of the noise (the 2 % mismatches barely move it), the tilt of
        # 2 mm over the rows left out (0.4 mm across a cell)
        assert spread == pytest.approx(0.8, rel=0.12), (slope_mm_px, spread)
    assert np.isnan(belt_spread_about_cells_mm(h, np.zeros_like(belt), cells, side_px=20))
    with pytest.raises(InputError, match="do not agree"):
        belt_spread_about_cells_mm(h, belt, cells[:-1], side_px=20)


def test_cells_with_too_little_belt_are_not_measured() -> None:
    h = np.zeros((40, 41), np.float32)
    belt = np.ones(h.shape, bool)
    belt[:20, :20] = False
    belt[:20, :20][::5, ::5] = True  # 16 of 400 pixels: under a quarter of the cell
    cells = belt_surface_cells(h, belt, side_px=20)
    assert cells.shape == (2, 3)
    assert np.isnan(cells[0, 0]) and np.isfinite(cells[1, 1])
    # the last column of cells is 1 px wide (20 px of a whole cell's 400): not a cell
    assert np.isnan(cells[:, 2]).all()
    assert np.isnan(belt_surface_cells(h, np.zeros_like(belt), side_px=20)).all()


def test_cells_refuse_bad_input() -> None:
    with pytest.raises(InputError, match="same 2-D shape"):
        belt_surface_cells(np.zeros((4, 4)), np.ones((4, 5), bool), side_px=2)
    with pytest.raises(InputError, match="at least 1 px"):
        belt_surface_cells(np.zeros((4, 4)), np.ones((4, 4), bool), side_px=0)
    with pytest.raises(InputError, match="positive"):
        cell_px(0.0)
    assert cell_px(0.6666, 0.5) == 17 and cell_px(0.01) == 4


def _record(grid: list[list[float | None]]) -> dict:
    return {"pair": 0, "belt_cells_mm": grid}


def test_the_runs_surface_is_each_cells_median_over_enough_pairs() -> None:
    records = [_record([[0.1, 2.0, None], [0.0, -1.0, 5.0]]),
               _record([[0.3, 2.4, None], [0.2, -1.2, None]]),
               _record([[0.2, 2.2, 7.0], [-0.1, -0.8, None]]),
               {"pair": 3}]  # a painted pair: no cells
    s = belt_surface_summary(records)
    assert s["measured"] and s["pairs"] == 3 and s["cells"] == 4
    assert s["cells_mm"] == [[0.2, 2.2, None], [0.0, -1.0, None]]
    assert s["level_mm"] == pytest.approx(0.1)
    assert s["lowest_from_level_mm"] == pytest.approx(-1.1)
    assert s["highest_from_level_mm"] == pytest.approx(2.1)
    assert "from -1.1 to +2.1 mm about its level over 4 cells" in belt_surface_warning(s)
    too_few = belt_surface_summary(records[:2])
    assert not too_few["measured"] and too_few["pairs"] == 2
    assert "3 pairs or more" in too_few["reason"]
    painted = belt_surface_summary([{"pair": 0}])
    assert not painted["measured"] and painted["pairs"] == 0
    assert "painted" in painted["reason"]
    assert belt_surface_warning({"measured": False, "pairs": 0}) is None
    flat = belt_surface_summary([_record([[0.0, BELT_SURFACE_WARN_MM - 0.1]])] * 3)
    assert belt_surface_warning(flat) is None
    with pytest.raises(InputError, match="different shapes"):
        belt_surface_summary([_record([[0.0]]), _record([[0.0, 1.0]])])


@pytest.mark.slow
def test_a_crowned_belt_is_warned_about_and_its_shape_read(tmp_path: Path) -> None:
    """``lab-sd`` on a belt crowned 12 mm across its 800 mm (its surface 12 (1 - (2y/W)^2)
    mm above the plane): across the ROI (about 450 mm of it) 4-5 mm from its middle to its
    sides, its objects read +3.3 mm (median error, +0.1 on the flat belt) and nothing said
    so. The travel is measured on the belt, so the level reads about 0 and the cells give
    the shape: a parabola across the rows of the aligned grid with (most of) the crown's
    curvature."""
    from motionstereo.pipeline.monocular import PipelineConfig
    from motionstereo.pipeline.run import make_segmenter_for, run_clip
    from motionstereo.synth import load_scene, render_clip
    from motionstereo.synth.truth import true_belt_geometry

    crown_mm, width_mm = 12.0, 800.0
    clip, out = tmp_path / "clip", tmp_path / "out"
    render_clip(load_scene("lab-sd", {"frames": 8, "belt": {"crown_mm": crown_mm,
                                                             "width_mm": width_mm}}), clip)
    geometry = true_belt_geometry(clip)
    summary = run_clip(clip / "clip.mp4", geometry, out, config=PipelineConfig(),
                       segmenter=make_segmenter_for("threshold", geometry))
    s = summary["belt_surface"]
    assert s["measured"] and s["pairs"] >= 4, s
    assert any(w.startswith("the belt is not flat") for w in summary["warnings"])
    cells = np.array(s["cells_mm"], np.float64)
    measured = np.isfinite(cells).any(axis=1)
    rows = np.array([np.nanmean(row) for row in cells[measured]])
    r = np.flatnonzero(measured).astype(np.float64)
    ok = np.ones(len(rows), bool)
    curvature = np.polyfit(r[ok], rows[ok], 2)[0]  # mm per cell row squared
    # the residual shift reads a smooth surface short (0.6-0.65 of it on lab-sd's texture)
    ratio = curvature / (-crown_mm * 4.0 / width_mm**2 * s["cell_mm"] ** 2)
    assert 0.5 < ratio < 1.05, ratio
    # each pair's record holds its cells (so a resumed run sums the same)
    record = json.loads((out / "pairs" / "000000.json").read_text())
    assert np.array(record["belt_cells_mm"], np.float64).shape == cells.shape
    # sharp frames: the surface warning is the belt's, not the frames' imprecision
    # (sharp flat belts read 0.035-0.042 px; the crown adds its slope within a cell)
    assert summary["belt_noise"]["median_px"] < BELT_NOISE_WARN_PX
    assert not any("imprecisely" in w for w in summary["warnings"])
    (surface,) = [w for w in summary["warnings"] if w.startswith("the belt is not flat")]
    assert "recalibrate the belt" in surface and "imprecisely" not in surface
    assert summary["edge_blur"]["median_px"] < 1.0  # sharp
    assert not any(w.startswith("the frames are soft") for w in summary["warnings"])


def test_the_runs_matching_precision_is_the_median_spread_and_warns_above_its_bound(
        ) -> None:
    records = [{"pair": i, "travel_px": 40.0, "belt_noise_px": v}
               for i, v in enumerate((0.05, 0.08, 0.09))]
    records.append({"pair": 3, "travel_px": 40.0})  # painted: not read
    s = belt_noise_summary(records, belt_distance_mm=800.0)
    assert s["pairs"] == 3 and s["median_px"] == 0.08 and s["max_px"] == 0.09
    assert s["median_mm"] == pytest.approx(0.08 * 800.0 / 40.0)  # Z_b / travel mm a px
    warning = belt_noise_warning(s)
    assert "0.080 px of disparity (1.6 mm)" in warning and "median of 3 pair(s)" in warning
    assert belt_noise_warning(belt_noise_summary(records[:1], belt_distance_mm=800.0)) is None
    painted = belt_noise_summary(records[3:], belt_distance_mm=800.0)
    assert painted["pairs"] == 0 and "painted" in painted["reason"]
    assert belt_noise_warning(painted) is None
    # a belt read as not flat on such frames says its shape may be theirs
    surface = {"measured": True, "pairs": 3, "cells": 4, "cell_mm": 50.0,
               "lowest_from_level_mm": -2.0, "highest_from_level_mm": 1.0}
    assert "check it on sharp footage" in belt_surface_warning(surface, noise=s)
    assert "check it" not in belt_surface_warning(surface)


@pytest.mark.slow
def test_a_lens_out_of_focus_is_warned_about_with_its_precision(tmp_path: Path) -> None:
    """``lab-sd`` through a lens defocused by 2.5 px (a Gaussian spread before the sensor,
    ``camera.defocus_px``): the belt's texture is soft, its own heights in the unpainted
    check scatter several times as much as on the sharp clip (0.043 px), and the run says
    its frames match imprecisely, with the spread in each pair's record; and that they are
    soft, from the blur of the pyramid's edges."""
    import csv

    from motionstereo.pipeline.monocular import PipelineConfig
    from motionstereo.pipeline.run import make_segmenter_for, run_clip
    from motionstereo.synth import load_scene, render_clip
    from motionstereo.synth.truth import true_belt_geometry

    clip, out = tmp_path / "clip", tmp_path / "out"
    render_clip(load_scene("lab-sd", {"frames": 8, "camera": {"defocus_px": 2.5}}), clip)
    geometry = true_belt_geometry(clip)
    summary = run_clip(clip / "clip.mp4", geometry, out, config=PipelineConfig(),
                       segmenter=make_segmenter_for("threshold", geometry))
    noise = summary["belt_noise"]
    assert noise["pairs"] == summary["pairs"] >= 4
    assert noise["median_px"] > 2 * BELT_NOISE_WARN_PX, noise
    (warned,) = [w for w in summary["warnings"] if w.startswith("the frames match imprecisely")]
    assert f"{noise['median_px']:.3f} px" in warned
    with open(out / "pairs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    read = [float(r["belt_noise_px"]) for r in rows]
    assert len(read) == summary["pairs"] and min(read) > BELT_NOISE_WARN_PX
    soft = [float(r["edge_blur_px"]) for r in rows if r["edge_blur_px"]]
    assert len(soft) == summary["edge_blur"]["pairs"] and min(soft) > 1.2
    # the pyramid's coloured edges read the blur too (1.77 px: its edges are no clean
    # steps, their shaded faces and texture within the ring; the sharp lab-sd reads 0.68)
    blur = summary["edge_blur"]
    assert blur["pairs"] >= 3 and 1.4 < blur["median_px"] < 3.2, blur
    assert any(w.startswith("the frames are soft") for w in summary["warnings"])


@pytest.mark.parametrize(("shape", "side_px", "share"),
                         [((353, 649), 33, 0.6), ((40, 57), 4, 0.3), ((9, 7), 10, 0.9)])
def test_the_cells_are_the_bincounts_of_the_clipped_heights(shape: tuple[int, int],
                                                             side_px: int, share: float) -> None:
    """The one pass gives, bit for bit, the cells of the formula it replaced: the belt
    pixels' cells and heights as arrays, clipped to the percentiles, ``np.bincount``-ed."""
    rng = np.random.default_rng(side_px)
    h = rng.normal(0.0, 1.5, shape).astype(np.float32)
    h[rng.random(shape) < 0.05] = np.nan
    h[rng.random(shape) < 0.01] = 40.0  # mismatches: clipped
    belt = rng.random(shape) < share
    rows, cols = -(-shape[0] // side_px), -(-shape[1] // side_px)
    use = belt & np.isfinite(h)
    r, c = np.nonzero(use)
    cell = (r // side_px) * cols + c // side_px
    values = h[use].astype(np.float64)
    lo, hi = np.percentile(values, [1, 99])
    values = np.clip(values, lo, hi)
    n = np.bincount(cell, minlength=rows * cols)
    total = np.bincount(cell, weights=values, minlength=rows * cols)
    want = np.full(rows * cols, np.nan, np.float32)
    ok = (n > 0) & (n >= BELT_CELL_MIN_SHARE * side_px * side_px)
    want[ok] = total[ok] / n[ok]
    got = belt_surface_cells(h, belt, side_px=side_px)
    assert got.shape == (rows, cols) and got.tobytes() == want.reshape(rows, cols).tobytes()
