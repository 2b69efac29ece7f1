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

Plain functions on arrays and records; the pipeline calls :func:`belt_surface_cells` per
pair, the run :func:`belt_surface_summary` and :func:`belt_surface_warning`.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numba
import numpy as np

from motionstereo.errors import InputError

#: side of a cell on the belt, mm
BELT_CELL_MM = 50.0
#: the least share of a cell's pixels that must be belt with a height for it to count
BELT_CELL_MIN_SHARE = 0.25
#: the least number of pairs that measured a cell for the run's surface to count it
BELT_SURFACE_MIN_PAIRS = 3
#: a run warns when a cell of the belt's surface (its median over the pairs) stands this far
#: from the surface's level, mm: the heights are off by as much there
BELT_SURFACE_WARN_MM = 1.5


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
                         limit_mm: float = BELT_SURFACE_WARN_MM) -> str | None:
    """The run's warning when the belt's surface (:func:`belt_surface_summary`) stands more
    than ``limit_mm`` off the calibrated plane in a cell; None when it does not or was not
    measured."""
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
            "(made before the camera moved); recalibrate the belt")
