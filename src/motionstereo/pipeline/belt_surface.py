"""Is the belt where its calibration says? The belt's surface read by the unpainted match.

Every height the pipeline reports is measured from the calibrated belt plane. A belt that is
not in that plane (a crowned or cupped belt, a bed that sags, a ``belt.yaml`` whose board
thickness was left out or that was made before the camera was knocked) shifts every height
by its offset there, and on a painted belt nothing shows it: the belt is set at the travel,
height 0, wherever it is. On a textured belt the geometric check compares each pair without
painting (:meth:`~motionstereo.pipeline.monocular.MotionStereoPipeline._low_broad_objects`:
the residual shift of the earlier frame moved by the travel), so its heights over the belt
away from the objects *are* the belt's surface. This module takes their mean on a grid of
cells fixed in the aligned image (the belt's shape is fixed in the world; its texture moves
through it) per pair, and their median over the run per cell, and says so when the belt is
not flat in its plane. The residual shift reads a smooth surface short: on ``lab-sd``
(texture of 2 mm at 0.67 px/mm) about two thirds of a crown's shape (0.65 times the truth,
cell by cell); a warning at :data:`BELT_SURFACE_WARN_MM` read is about 2.3 mm true.

The same heights say how precisely the pair's frames can be matched at all: their spread on
bare belt (:attr:`UnpaintedBelt.noise_px`). Soft frames (a lens out of focus, spray on the
housing, motion blur), sensor noise and heavy compression all widen it, and every height and
outline of the run is then less precise than the sharp renders' figures; the run says so
(:func:`belt_noise_warning`) instead of leaving it to a misleading symptom (a belt read as
not flat, regions below the belt).

Plain functions on arrays and records; the pipeline calls :func:`belt_surface_cells` per
pair, the run :func:`belt_surface_summary`, :func:`belt_noise_summary` and their warnings.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from motionstereo.errors import InputError
from motionstereo.pipeline.foreground import height_noise_mm

#: side of a cell on the belt, mm
BELT_CELL_MM = 50.0
#: the least share of a cell's pixels that must be belt with a height for it to count
BELT_CELL_MIN_SHARE = 0.25
#: the least number of pairs that measured a cell for the run's surface to count it
BELT_SURFACE_MIN_PAIRS = 3
#: a run warns when a cell of the belt's surface (its median over the pairs) stands this far
#: from the surface's level, mm: the heights are off by as much there
BELT_SURFACE_WARN_MM = 1.5
#: a run warns when the belt's own heights in the unpainted check scatter by this much or
#: more about their cells (the median over its pairs), px of disparity. Sharp renders of
#: textured belts read 0.035-0.045 px (`lab`, `lab-sd`, `lab-grey-sd`, `mixed-grey-sd`; at
#: most 0.055 in a pair); `lab-grey-sd` through a lens defocused by 1.5 px reads 0.076 px
#: (its pyramid 5 % long and 11 mm low at the apex), by 3 px 0.24 px (9 % of the object
#: pixels lost); dark noisy frames 0.087-0.11 px (docs/results.md, 2026-12-21, session 20)
BELT_NOISE_WARN_PX = 0.07


@dataclass(frozen=True)
class UnpaintedBelt:
    """The belt as one pair's unpainted check read it.

    Attributes:
        cells_mm: its height per cell (:func:`belt_surface_cells`), mm.
        noise_px: the robust spread of its heights about their cells'
            (:func:`belt_spread_about_cells_mm`) as disparity: mm times the travel over the
            belt's distance (the slope of height against disparity at the belt); how
            precisely the frames match (NaN: too little belt read).
    """

    cells_mm: np.ndarray
    noise_px: float


def cell_px(px_per_mm: float, scale: float = 0.5) -> int:
    """A cell's side in pixels of a grid ``scale`` times the aligned one (``px_per_mm``)."""
    if not (math.isfinite(px_per_mm) and px_per_mm > 0 and scale > 0):
        raise InputError(f"px_per_mm and scale must be positive, got {px_per_mm}, {scale}")
    return max(4, round(BELT_CELL_MM * px_per_mm * scale))


def belt_surface_cells(height_mm: np.ndarray, belt: np.ndarray, *, side_px: int
                       ) -> np.ndarray:
    """The belt's height in each cell of a grid: the mean height of its belt pixels, the
    heights first clipped to the 1st-99th percentiles of all the belt's (mismatches off).

    A mean, not a median: a matcher's disparities may cluster at sub-pixel steps (the
    coarse match's, 0.7-0.8 mm of height apart on ``lab-sd``), and a median snaps to one.

    Args:
        height_mm: ``(H, W)`` heights above the calibrated plane of an unpainted match, mm
            (NaN: not matched).
        belt: ``(H, W)`` bool, pixels known to be belt (away from every object, on the belt,
            matched with data in both frames).
        side_px: a cell's side, px; the cells start at pixel ``(0, 0)`` (the last row and
            column of cells may be partial).

    Returns:
        ``(ceil(H / side_px), ceil(W / side_px))`` float32, mm; NaN where fewer pixels
        than :data:`BELT_CELL_MIN_SHARE` of a whole cell's are belt with a height.
    """
    h = np.asarray(height_mm)
    if h.ndim != 2 or belt.shape != h.shape:
        raise InputError(f"heights {h.shape} and belt mask {belt.shape} must be the same 2-D "
                         "shape")
    if side_px < 1:
        raise InputError(f"a cell needs at least 1 px, got {side_px}")
    rows, cols = -(-h.shape[0] // side_px), -(-h.shape[1] // side_px)
    use = belt & np.isfinite(h)
    out = np.full(rows * cols, np.nan, np.float32)
    if not use.any():
        return out.reshape(rows, cols)
    lo, hi = np.percentile(h[use].astype(np.float64), [1, 99])
    n, total = _cell_sums(h, use, side_px, cols, rows * cols, float(lo), float(hi))
    # of a whole cell: a sliver of a partial cell at the image's edge (its last columns,
    # where the coarse match reads up to 1.3 mm high) does not count
    ok = (n > 0) & (n >= BELT_CELL_MIN_SHARE * side_px * side_px)
    out[ok] = total[ok] / n[ok]
    return out.reshape(rows, cols)


def belt_spread_about_cells_mm(height_mm: np.ndarray, belt: np.ndarray, cells_mm: np.ndarray,
                               *, side_px: int) -> float:
    """How far the belt's heights scatter about their cell's height: the robust spread
    (1.4826 MAD) of each belt pixel's height less its cell's (:func:`belt_surface_cells`).
    The belt's own shape (a crown, a tilt: smooth over a cell) is left out; what remains is
    the match's imprecision.

    Args:
        height_mm: ``(H, W)`` heights, mm (NaN: not matched).
        belt: ``(H, W)`` bool, the belt pixels the cells were taken over.
        cells_mm: the cells of those heights (:func:`belt_surface_cells`, ``side_px``).
        side_px: a cell's side, px.

    Returns:
        mm; NaN where fewer than 100 pixels lie in measured cells.
    """
    h = np.asarray(height_mm)
    if h.shape != belt.shape or cells_mm.shape != (-(-h.shape[0] // side_px),
                                                   -(-h.shape[1] // side_px)):
        raise InputError(f"heights {h.shape}, belt {belt.shape} and cells {cells_mm.shape} "
                         f"of {side_px} px do not agree")
    # each pixel's cell's height (float32, NaN where the cell was not measured), taken off
    cell_of_pixel = np.repeat(np.repeat(cells_mm.astype(np.float32), side_px, axis=0),
                              side_px, axis=1)[: h.shape[0], : h.shape[1]]
    residual = np.asarray(h, np.float32) - cell_of_pixel
    use = np.asarray(belt, bool) & np.isfinite(residual)
    if np.count_nonzero(use) < 100:
        return math.nan
    return height_noise_mm(residual, use)


@numba.njit(cache=True, nogil=True)
def _cell_sums(h, use, side, cols, cells, lo, hi):  # pragma: no cover - numba
    """Per cell the count of the ``use`` pixels and the sum of their heights (float64)
    clipped to ``lo .. hi``, in one pass over the image: ``np.bincount`` of their cells
    (their heights as weights, ``np.clip``-ped), whose sums run in the same (raster) order,
    without the pixels' coordinates, cells and values as arrays."""
    n = np.zeros(cells, np.int64)
    total = np.zeros(cells, np.float64)
    height, width = h.shape
    for y in range(height):
        base = (y // side) * cols
        for x in range(width):
            if use[y, x]:
                cell = base + x // side
                n[cell] += 1
                total[cell] += min(max(np.float64(h[y, x]), lo), hi)
    return n, total


def belt_surface_summary(records: list[dict[str, Any]], *, cell_mm: float = BELT_CELL_MM,
                         min_pairs: int = BELT_SURFACE_MIN_PAIRS) -> dict[str, Any]:
    """The run's belt surface: per cell the median over the pairs of ``belt_cells_mm`` (each
    pair's :func:`belt_surface_cells`, as nested lists with None for NaN), where at least
    ``min_pairs`` pairs measured the cell.

    Returns:
        ``{"measured": False, "pairs": n, "reason": ...}`` when no cell was measured by
        enough pairs (the reason says which: no pair read the belt, as on a plain belt,
        painted, not matched; or too few pairs read each cell); else also ``cell_mm``,
        ``level_mm`` (the median of the cells), ``lowest_from_level_mm``,
        ``highest_from_level_mm`` (the cells' extremes less the level), ``cells`` (how
        many), ``cells_mm`` (the grid, None where not measured), mm from the calibrated
        plane. The level itself says little: the travel is measured on the belt, so a belt
        standing off its plane as a whole moves as far as the belt does and reads about 0
        (its baseline is then off by the offset's share of Z_b, its heights by as little);
        the cells' differences are its shape.
    """
    # None (JSON's NaN) reads as NaN in a float array
    grids = [np.asarray(r["belt_cells_mm"], np.float64) for r in records
             if r.get("belt_cells_mm")]
    shapes = {g.shape for g in grids}
    if len(shapes) > 1:  # a grid is fixed by the run's aligned image: never mixed
        raise InputError(f"the pairs' belt cells have different shapes {sorted(shapes)}")
    if not grids:
        return {"measured": False, "pairs": 0,
                "reason": "no pair read the belt's surface (a plain belt is painted, not "
                          "matched; or every pair was matched with the belt painted)"}
    stack = np.stack(grids)
    count = np.isfinite(stack).sum(axis=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a cell no pair measured
        surface = np.nanmedian(stack, axis=0)
    surface[count < min_pairs] = np.nan
    good = np.isfinite(surface)
    if not good.any():
        return {"measured": False, "pairs": len(grids),
                "reason": f"no cell of the belt was read by {min_pairs} pairs or more"}
    values = surface[good]
    level = float(np.median(values))
    return {
        "measured": True, "pairs": len(grids), "cell_mm": cell_mm,
        "level_mm": round(level, 3),
        "lowest_from_level_mm": round(float(values.min()) - level, 3),
        "highest_from_level_mm": round(float(values.max()) - level, 3),
        "cells": int(good.sum()),
        "cells_mm": [[None if not math.isfinite(v) else round(float(v), 2) for v in row]
                     for row in surface],
    }


def belt_surface_warning(summary: dict[str, Any], *,
                         limit_mm: float = BELT_SURFACE_WARN_MM,
                         noise: dict[str, Any] | None = None) -> str | None:
    """The run's warning when the belt's surface (:func:`belt_surface_summary`) stands more
    than ``limit_mm`` off the calibrated plane in a cell; None when it does not or was not
    measured. Given the run's :func:`belt_noise_summary` and frames that match imprecisely
    (:func:`belt_noise_warning`), it says the shape may be theirs rather than the belt's."""
    if not summary.get("measured"):
        return None
    low, high = summary["lowest_from_level_mm"], summary["highest_from_level_mm"]
    if max(abs(low), abs(high)) <= limit_mm:
        return None
    return (f"the belt is not flat in its calibrated plane: away from the objects its surface "
            f"reads from {low:+.1f} to {high:+.1f} mm about its level over "
            f"{summary['cells']} cells of {summary['cell_mm']:g} mm (the unpainted match of "
            f"{summary['pairs']} pairs; belt_surface in summary.json); every height is "
            "measured from the plane, so objects read off by as much where they lie: a belt "
            "that is not flat (crowned, cupped, sagging) or a belt.yaml tilted against it "
            "(made before the camera moved); recalibrate the belt"
            + ("; but these frames match imprecisely (see that warning): the shape may be "
               "theirs, so check it on sharp footage first"
               if noise is not None and belt_noise_warning(noise) else ""))


def belt_noise_summary(records: list[dict[str, Any]], *, belt_distance_mm: float,
                       warn_px: float = BELT_NOISE_WARN_PX) -> dict[str, Any]:
    """The run's matching precision: the pairs' ``belt_noise_px`` (:class:`UnpaintedBelt`).

    Args:
        records: the pairs' records (``belt_noise_px`` where the check ran, ``travel_px``).
        belt_distance_mm: camera centre to belt, mm (to give the spread as height).
        warn_px: the median from which the run warns (:func:`belt_noise_warning`).

    Returns:
        ``{"pairs": 0, "reason": ...}`` when no pair read it (a plain belt is painted);
        else ``pairs``, ``median_px``, ``max_px``, ``median_mm`` (each pair's spread as
        height at the belt, their median) and ``warn_from_px``.
    """
    read = [(float(r["belt_noise_px"]), float(r["travel_px"])) for r in records
            if isinstance(r.get("belt_noise_px"), int | float)
            and math.isfinite(r["belt_noise_px"]) and float(r.get("travel_px") or 0) > 0]
    if not read:
        return {"pairs": 0, "reason": "no pair matched the belt unpainted (a plain belt is "
                                      "painted, not matched)"}
    noise = np.array([n for n, _ in read])
    noise_mm = np.array([n * belt_distance_mm / t for n, t in read])
    return {"pairs": len(read), "median_px": round(float(np.median(noise)), 4),
            "max_px": round(float(noise.max()), 4),
            "median_mm": round(float(np.median(noise_mm)), 3), "warn_from_px": warn_px}


def belt_noise_warning(summary: dict[str, Any]) -> str | None:
    """The run's warning when its frames match imprecisely (:func:`belt_noise_summary`'s
    median at ``warn_from_px`` or more); None when they do not or it was not read."""
    if not summary.get("pairs") or summary["median_px"] < summary["warn_from_px"]:
        return None
    return (f"the frames match imprecisely: the belt's own heights scatter by "
            f"{summary['median_px']:.3f} px of disparity ({summary['median_mm']:.1f} mm) in "
            f"the median of {summary['pairs']} pair(s), where sharp frames of a textured belt "
            "read 0.035-0.045 px: soft frames (a lens out of focus, spray on the housing, "
            "motion blur), sensor noise or heavy compression; every height is less precise "
            "and outlines may read wide (belt_noise_px in pairs.csv, belt_noise in "
            "summary.json)")
