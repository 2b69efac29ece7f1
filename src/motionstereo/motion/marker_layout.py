"""Belt markers an object hides in part: where they are, from the layout of those decoded,
and which of their pixels are still the marker, from its pattern.

A marker an object partly covers is not decoded, and a segmenter takes its visible part,
joined to the object, for the object's: on a plain belt its heights scatter about the belt's
level by a few mm, as a thin part's would, so the object reads long. Markers are printed in
rows, ids in sequence at a fixed spacing: :class:`MarkerRows` learns each row from the
markers decoded (their belt coordinates) and predicts the quads of those hidden.
:func:`visible_marker_pixels` then compares the frame with the hidden marker's pattern (its
dictionary draws it): the pixels that look like it, black cells and white, are the marker;
the object over it does not look like it.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import cv2
import numpy as np

#: a row's markers lie within this fraction of a marker's side of its fitted line
ROW_TOLERANCE = 0.2
#: a row is fitted from at least this many markers
ROW_MIN_MARKERS = 3
#: hidden ids are predicted this many places beyond a row's first and last decoded ids
ROW_EXTRAPOLATE = 2
#: the rows are fitted to the markers seen in this many frames, each one's belt centre the
#: mean of as many sightings (the belt's position, summed from frame to frame, drifts)
ROW_MEMORY_FRAMES = 60
#: a pixel matches the pattern when its 3x3 mean difference from it is within this fraction
#: of the black-to-white contrast
MATCH_TOLERANCE = 0.15
#: ... and beyond the quad, where the pattern is the belt's flat level (an object as light
#: as the white cells is rarely as flat as the belt)
RING_TOLERANCE = 0.06
#: the layout's quad is moved by up to this (px: whole pixels, then half pixels about the
#: best) to fit the frame best
ALIGN_PX = 1.5
#: a region of matching pixels is the marker's when it holds this fraction of the marker's
#: area on black cells and as much on white (a dark or a light object over a marker matches
#: one kind of cell only)
MATCH_MIN_SHARE = 0.02


def quad_side(quad: np.ndarray) -> float:
    """A marker's side in the image, px: the larger extent of its ``(4, 2)`` corners (at
    least 1)."""
    return max(float(np.ptp(quad[:, 0])), float(np.ptp(quad[:, 1])), 1.0)


def quad_mask(shape: tuple[int, int], quad: np.ndarray, *, grow_px: float = 0.0
              ) -> np.ndarray:
    """``(H, W)`` uint8, 1 inside ``quad`` (``(4, 2)`` px) grown about its centre by
    ``grow_px`` on each side."""
    m = np.zeros(shape, np.uint8)
    if grow_px:
        centre = quad.mean(axis=0)
        half = 0.5 * quad_side(quad)
        quad = centre + (quad - centre) * (1.0 + grow_px / half)
    cv2.fillConvexPoly(m, np.rint(quad).astype(np.int32), 1)
    return m


def quad_window(shape: tuple[int, int], quad: np.ndarray, *, grow_px: float = 0.0
                ) -> tuple[tuple[slice, slice], np.ndarray]:
    """The window of an ``(H, W)`` image around ``quad`` (``(4, 2)`` px) grown by
    ``grow_px``, cut to the image, and the grown quad's ``bool`` mask in it (empty beyond
    the image)."""
    h, w = shape
    x0, y0 = (min(max(int(v - grow_px) - 2, 0), n) for v, n in zip(quad.min(axis=0), (w, h),
                                                                   strict=True))
    x1, y1 = (min(max(int(v + grow_px) + 3, 0), n) for v, n in zip(quad.max(axis=0), (w, h),
                                                                   strict=True))
    window = (slice(y0, y1), slice(x0, x1))
    if y1 <= y0 or x1 <= x0:
        return window, np.zeros((max(y1 - y0, 0), max(x1 - x0, 0)), bool)
    return window, quad_mask((y1 - y0, x1 - x0), quad - (x0, y0), grow_px=grow_px) != 0


@dataclass
class MarkerRows:
    """The belt's markers as rows of ids in sequence at a fixed spacing, in belt
    coordinates (px in the aligned frame at belt position 0).

    Attributes:
        centres_px: ``{id: (2,)}`` each decoded marker's mean belt centre (of its recent
            sightings).
        shapes_px: ``{id: (4, 2)}`` its corners about its centre.
    """

    centres_px: dict[int, np.ndarray] = field(default_factory=dict)
    shapes_px: dict[int, np.ndarray] = field(default_factory=dict)
    _seen: dict[int, int] = field(default_factory=dict)
    #: the number of the frame (:meth:`learn` call) each id was last seen in
    _last: dict[int, int] = field(default_factory=dict)
    _frames: int = 0

    def reset(self) -> None:
        """Forget the layout."""
        self.centres_px, self.shapes_px, self._seen, self._last = {}, {}, {}, {}
        self._frames = 0

    def learn(self, quads_px: dict[int, np.ndarray], position_px: np.ndarray) -> None:
        """Add decoded markers seen with the belt at ``position_px`` (``(2,)`` u, v).

        A marker's belt centre is the mean of its last :data:`ROW_MEMORY_FRAMES` sightings
        (the position, summed from frame to frame, drifts); one seen again half a side or
        more from it starts afresh (the belt's loop has brought it round again).

        Args:
            quads_px: ``{id: (4, 2)}`` their corners in the frame.
            position_px: the belt's position in that frame.
        """
        self._frames += 1
        for i, quad in quads_px.items():
            centre = quad.mean(axis=0)
            belt = centre - position_px
            n = min(self._seen.get(i, 0), ROW_MEMORY_FRAMES)
            side = quad_side(quad)
            if n and np.hypot(*(belt - self.centres_px[i])) < 0.5 * side:
                self.centres_px[i] = (self.centres_px[i] * n + belt) / (n + 1)
                self.shapes_px[i] = (self.shapes_px[i] * n + (quad - centre)) / (n + 1)
            else:
                self.centres_px[i], self.shapes_px[i], n = belt, quad - centre, 0
            self._seen[i], self._last[i] = n + 1, self._frames

    def predict(self, position_px: np.ndarray, exclude: set[int]) -> dict[int, np.ndarray]:
        """The quads of the markers the rows hold that are not in ``exclude``.

        Args:
            position_px: the belt's position in the frame, ``(2,)`` u, v.
            exclude: ids decoded in the frame.

        Returns:
            ``{id: (4, 2)}`` predicted corners in the frame.
        """
        groups = self._groups()
        rows = self._rows(groups)
        if not rows:
            return {}
        recent = self._recent()
        known = np.stack([self.centres_px[i] for i in recent])
        placed: dict[int, list[tuple[bool, np.ndarray]]] = {}
        for group, ids, fit_u, fit_v, shape in rows:
            side = quad_side(shape)
            spacing = abs(float(fit_u[0]))
            # the rest of its row: beyond a run's end, where a strip's ids start again, lie
            # other ids (hidden ones too)
            others = [self.centres_px[i][0] for i in groups[group] if i not in ids]
            spans = [(min(others) - 0.5 * spacing, max(others) + 0.5 * spacing)] if others else []
            lo, hi = min(ids) - ROW_EXTRAPOLATE, max(ids) + ROW_EXTRAPOLATE
            for j in range(max(lo, 0), hi + 1):
                if j in exclude or (j in recent and j not in ids):
                    continue
                belt = np.array([np.polyval(fit_u, j), np.polyval(fit_v, j)])
                within = min(ids) <= j <= max(ids)
                if not within and (any(a <= belt[0] <= b for a, b in spans) or (
                        j not in recent and np.hypot(*(known - belt).T).min() < side)):
                    continue
                placed.setdefault(j, []).append((within, belt + position_px + shape))
        out: dict[int, np.ndarray] = {}
        for j, places in placed.items():
            # an id two runs place: the one it lies within, or none (ambiguous)
            inside = [quad for within, quad in places if within]
            if len(inside) == 1 or (not inside and len(places) == 1):
                out[j] = inside[0] if inside else places[0][1]
        return out

    def _groups(self) -> list[list[int]]:
        """The recent markers in rows: within a side of each other across the travel."""
        recent = self._recent()
        if len(recent) < ROW_MIN_MARKERS:
            return []
        side = float(np.median([quad_side(self.shapes_px[i]) for i in recent]))
        order = sorted(recent, key=lambda i: self.centres_px[i][1])
        groups: list[list[int]] = [[order[0]]]
        for i in order[1:]:
            if self.centres_px[i][1] - self.centres_px[groups[-1][-1]][1] > side:
                groups.append([])
            groups[-1].append(i)
        return groups

    def _rows(self, groups: list[list[int]]
              ) -> list[tuple[int, list[int], np.ndarray, np.ndarray, np.ndarray]]:
        """``(row, ids, u fit, v fit, mean shape)`` of each run of the rows ``groups``: ids
        in sequence at a fixed spacing (a line in id fits their centres within
        :data:`ROW_TOLERANCE` of a side). A row whose ids start again (a belt loop's strip:
        ..., 36, 37, 0, 1, ...) has two runs."""
        rows = []
        for row, ids in ((k, run) for k, g in enumerate(groups) for run in self._runs(g)):
            if len(ids) < ROW_MIN_MARKERS:
                continue
            x = np.array(ids, dtype=np.float64)
            c = np.stack([self.centres_px[i] for i in ids])
            fit_u, fit_v = np.polyfit(x, c[:, 0], 1), np.polyfit(x, c[:, 1], 1)
            off = np.hypot(c[:, 0] - np.polyval(fit_u, x), c[:, 1] - np.polyval(fit_v, x))
            shape = np.mean([self.shapes_px[i] for i in ids], axis=0)
            side = quad_side(shape)
            if off.max() <= ROW_TOLERANCE * side and abs(fit_u[0]) >= side:
                rows.append((row, sorted(ids), fit_u, fit_v, shape))
        return rows

    def _recent(self) -> list[int]:
        """The ids seen within the last :data:`ROW_MEMORY_FRAMES` frames."""
        return [i for i, last in self._last.items()
                if self._frames - last < ROW_MEMORY_FRAMES]

    def _runs(self, ids: list[int]) -> list[list[int]]:
        """A row's ids along the travel, split where they stop rising (or falling) with it."""
        along = sorted(ids, key=lambda i: self.centres_px[i][0])
        steps = np.diff(along)
        if not len(steps):
            return [along]
        rising = np.median(np.sign(steps)) >= 0
        runs = [[along[0]]]
        for prev, i in itertools.pairwise(along):
            if (i > prev) != rising or i == prev:
                runs.append([])
            runs[-1].append(i)
        return runs


def marker_levels(gray: np.ndarray, quads_px: dict[int, np.ndarray]
                  ) -> tuple[float, float] | None:
    """The black and white levels (DN) of the decoded markers ``quads_px`` in ``gray``:
    the 5th and 95th percentiles of their pixels; None without markers."""
    if not quads_px:
        return None
    values = []
    h, w = gray.shape
    for quad in quads_px.values():
        x0, y0 = (max(int(v), 0) for v in quad.min(axis=0))
        x1, y1 = (min(int(v) + 2, n) for v, n in zip(quad.max(axis=0), (w, h), strict=True))
        if x1 <= x0 or y1 <= y0:
            continue
        inside = quad_mask((y1 - y0, x1 - x0), quad - (x0, y0)) != 0
        values.append(gray[y0:y1, x0:x1][inside])
    if not values:
        return None
    black, white = np.percentile(np.concatenate(values), [5, 95])
    return (float(black), float(white)) if white - black > 20 else None


def visible_marker_pixels(gray: np.ndarray, objects: np.ndarray, quad: np.ndarray,
                          pattern: np.ndarray, levels: tuple[float, float], *,
                          grow_px: float, align_px: float = ALIGN_PX
                          ) -> tuple[tuple[slice, slice], np.ndarray] | None:
    """The ``objects`` pixels around a hidden marker that are the marker.

    The marker's pattern is drawn into its quad at the frame's black and white levels (the
    belt's own level, the median of the ring, beyond it up to ``grow_px``), blurred a
    little and moved by up to ``align_px`` to fit the frame best (the layout's quad is
    good to a pixel or so). The object over the marker is what does not look like it,
    reached from the object's pixels beyond the grown quad (or a cell's area of it, an
    object lying on the marker: :func:`_object_over`); what is left, in regions holding
    black cells and white (:data:`MATCH_MIN_SHARE`), is the marker, with its blurred edges
    and the segmenter's margin around it.

    Args:
        gray: ``(H, W)`` frame.
        objects: ``(H, W)`` bool foreground.
        quad: ``(4, 2)`` the marker's predicted corners.
        pattern: ``(S, S)`` uint8 the marker's image (0 black, 255 white, its border bits
            included).
        levels: ``(black, white)`` DN (:func:`marker_levels`).
        grow_px: how far around the quad to look.
        align_px: how far to move the pattern to fit, px (in half pixels).

    Returns:
        ``(window, pixels)``: the window's slices and its ``bool`` pixels that are the
        marker; None where the quad lies beyond the frame.
    """
    h, w = gray.shape
    x0, y0 = (int(v - grow_px - align_px) - 2 for v in quad.min(axis=0))
    x1, y1 = (int(v + grow_px + align_px) + 3 for v in quad.max(axis=0))
    if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
        return None
    window = (slice(y0, y1), slice(x0, x1))
    shape = (y1 - y0, x1 - x0)
    obj = objects[window] & (quad_mask(shape, quad - (x0, y0), grow_px=grow_px) != 0)
    if not obj.any():
        return window, np.zeros(shape, bool)
    g = gray[window].astype(np.float32)
    drawn = _best_drawn(g, obj, quad - (x0, y0), pattern, levels, grow_px=grow_px,
                        align_px=align_px)
    local, cells, like, unlike = drawn
    grown = quad_mask(shape, local, grow_px=grow_px) != 0
    inside = quad_mask(shape, local) != 0
    obj = objects[window] & grown
    like, unlike = like & obj, _without_specks(unlike & obj, 4)
    k3 = np.ones((3, 3), np.uint8)
    beyond = cv2.dilate((objects[window] & ~grown).astype(np.uint8), k3) != 0
    over = _object_over(like, unlike, beyond, cell_px=_cell_px(quad, pattern))
    rest = obj & ~over
    # the marker: regions of what is left (its cells' boundaries bridged) holding black
    # cells and white
    least = MATCH_MIN_SHARE * float(inside.sum())
    n, comp = cv2.connectedComponents(cv2.dilate((like & rest).astype(np.uint8), k3),
                                      connectivity=8)
    on_black = np.bincount(comp[like & rest & inside & (cells < 0.5)], minlength=n)
    on_white = np.bincount(comp[like & rest & inside & (cells >= 0.5)], minlength=n)
    keep = (on_black >= least) & (on_white >= least)
    keep[0] = False
    marker = keep[comp] & rest
    # with what else is left beside it: its blurred edges, the segmenter's margin around it
    n, comp = cv2.connectedComponents(rest.astype(np.uint8), connectivity=8)
    joined = np.zeros(n, bool)
    joined[np.unique(comp[marker])] = True
    joined[0] = False
    return window, joined[comp]


def _object_over(like: np.ndarray, unlike: np.ndarray, beyond: np.ndarray, *, cell_px: int
                 ) -> np.ndarray:
    """The object over a hidden marker, of :func:`visible_marker_pixels`' window: the pixels
    unlike the pattern, closed a cell and a half wide (the pieces of the object over cells
    it does not look like, joined across those it does: a dark object over black cells),
    in regions that reach the object's pixels ``beyond`` the grown quad or hold a cell's
    area unlike it (an object of its own lying on the marker), grown over the pattern's
    boundaries beside them."""
    cell = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3 * cell_px + 1,) * 2)
    closed = cv2.morphologyEx(unlike.astype(np.uint8), cv2.MORPH_CLOSE, cell)
    n, comp = cv2.connectedComponents(closed, connectivity=8)
    reached = np.zeros(n, bool)
    reached[np.unique(comp[beyond & (closed != 0)])] = True
    reached |= np.bincount(comp[unlike], minlength=n) >= cell_px**2
    reached[0] = False
    over = reached[comp]
    return over | ((cv2.dilate(over.astype(np.uint8), np.ones((3, 3), np.uint8)) != 0) & ~like)


def _best_drawn(g: np.ndarray, obj: np.ndarray, local: np.ndarray, pattern: np.ndarray,
                levels: tuple[float, float], *, grow_px: float, align_px: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The marker's pattern drawn at ``local`` moved by the offset within ``align_px`` at
    which most of the ``obj`` pixels look like it: whole pixels first, then half pixels
    about the best.

    Returns:
        ``(quad, cells, like, unlike)``: the moved quad, the pattern's ``(h, w)`` float
        cells (0 black, 1 white; 1 around the quad), and the pixels on the cores of its
        dark and light areas (a pixel from their boundaries, where the blurred pattern
        passes every grey) that look like it and that do not.
    """
    whole = np.arange(-np.floor(align_px), np.floor(align_px) + 0.5)
    tried: dict[tuple[float, float], tuple] = {}

    def best_of(offsets: list[tuple[float, float]]) -> tuple:
        for offset in offsets:
            if offset not in tried and max(abs(offset[0]), abs(offset[1])) <= align_px:
                tried[offset] = _drawn(g, obj, local + offset, pattern, levels, grow_px)
        return max(tried.items(), key=lambda item: item[1][0])

    (bx, by), _ = best_of([(float(dx), float(dy)) for dx, dy in itertools.product(whole, whole)])
    _, best = best_of([(bx + dx, by + dy) for dx, dy in itertools.product((-0.5, 0.0, 0.5),
                                                                           repeat=2)])
    return best[1], best[2], best[3], best[4]


def _drawn(g: np.ndarray, obj: np.ndarray, quad: np.ndarray, pattern: np.ndarray,
           levels: tuple[float, float], grow_px: float) -> tuple:
    """``(score, quad, cells, like, unlike)`` of :func:`_best_drawn` at ``quad``; the score
    is how many ``obj`` pixels look like the pattern."""
    black, white = levels
    s = float(pattern.shape[0])
    src = np.array([[-0.5, -0.5], [s - 0.5, -0.5], [s - 0.5, s - 0.5], [-0.5, s - 0.5]],
                   np.float32)
    k3 = np.ones((3, 3), np.uint8)
    shape = g.shape
    inside = quad_mask(shape, quad) != 0
    grown = quad_mask(shape, quad, grow_px=grow_px) != 0
    warp = cv2.getPerspectiveTransform(src, quad.astype(np.float32))
    cells = cv2.warpPerspective(pattern, warp, (shape[1], shape[0]), flags=cv2.INTER_AREA,
                                borderValue=255).astype(np.float32) / 255.0
    ring = grown & ~(quad_mask(shape, quad, grow_px=2.0) != 0)
    belt = float(np.median(g[ring])) if ring.any() else white
    expected = np.where(inside, black + (white - black) * cells, belt).astype(np.float32)
    expected = cv2.GaussianBlur(expected, (0, 0), 0.8)
    diff = cv2.blur(np.abs(g - expected), (3, 3))
    tolerance = np.where(inside, MATCH_TOLERANCE, RING_TOLERANCE) * (white - black)
    dark = inside & (cells < 0.5) if belt > 0.5 * (black + white) else ~(
        inside & (cells >= 0.5))
    core = (cv2.erode(dark.astype(np.uint8), k3) != 0) | (
        cv2.erode((~dark).astype(np.uint8), k3) != 0)
    like = core & (diff < tolerance) & grown
    return int((like & obj).sum()), quad, cells, like, core & ~like & grown


def _without_specks(mask: np.ndarray, min_px: int) -> np.ndarray:
    """``mask`` without its 8-connected pieces smaller than ``min_px``."""
    _, comp, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    big = stats[:, cv2.CC_STAT_AREA] >= min_px
    big[0] = False
    return big[comp]


def _cell_px(quad: np.ndarray, pattern: np.ndarray) -> int:
    """A marker's bit (cell) size in the frame, px, rounded up: ``pattern`` draws 8 px a
    bit."""
    return int(np.ceil(quad_side(quad) * 8.0 / pattern.shape[0]))
