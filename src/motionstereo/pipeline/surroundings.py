"""What the static surroundings beyond the belt look like (issue 19): a background image of
the room's rows beyond the belt, learnt frame by frame where nothing moved there.

A tall object seen obliquely shows its top beyond the belt's edge, over the surroundings; its
parts there are the pixels that moved between the pair's two frames and whose heights put
them over the object (:meth:`~motionstereo.pipeline.monocular.MotionStereoPipeline.
_with_parts_off_belt`). The band of surroundings a top uncovers between the two frames moved
by that test too (the top was there in the earlier frame), and the matcher gives the plain
surround shown there now a height whose point can fall on the object: on ``oblique-sd`` a
strip 9-14 px behind the box's trailing end read 84-111 mm (truth: the surroundings) and set
the box's width to 183-233 mm in 5 of its 31 whole views. No test of one pair's frames tells
it from the top; the surroundings' own look does. Each frame's pixels that did not change
over its last three frames (:data:`STILL_WINDOW_PX`) show what is static there: their grey
is kept as the background; a pixel of a later frame that reads the background (the same test
against it) shows the surroundings, not an object's part.

The background is learnt in the frames' order (the pipeline's front end, one thread), and
each pair is given the one as of its later frame: the same run gives the same pairs.
"""

from __future__ import annotations

from collections import OrderedDict

import cv2
import numpy as np

#: the window (px, square) of the tests that a pixel did not change: the finer one of the
#: parts beyond the belt (``monocular._MOVED_WINDOW_PX``)
STILL_WINDOW_PX = 3
#: mean |grey difference| over the window below which a pixel did not change (DN), as for
#: the static surroundings (``monocular._static``)
STILL_DIFFERENCE_DN = 3.0
#: the window (px, square) of the test that a pixel reads the background (dark spots of a
#: textured top as grey as the surroundings beside them read it by chance: 10-30 px of
#: ``oblique-sd``'s cylinder top a pair, in specks of a few pixels, which the pipeline drops;
#: over 5x5 the band behind a top and the rim past its far edge were missed in places)
BACKGROUND_WINDOW_PX = 3
#: pairs whose backgrounds are kept at least (more than the pipeline has in flight: at most
#: its workers and one more)
KEPT_PAIRS = 4


def _grey(image: np.ndarray) -> np.ndarray:
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


def _unchanged(a: np.ndarray, b: np.ndarray, window_px: int = STILL_WINDOW_PX) -> np.ndarray:
    """``(H, W)`` bool: the window's mean |a - b| is below :data:`STILL_DIFFERENCE_DN`."""
    diff = cv2.absdiff(a, b).astype(np.float32)
    return cv2.blur(diff, (window_px, window_px)) < STILL_DIFFERENCE_DN


class SurroundingsBackground:
    """The background of the room's row bands beyond the belt, learnt frame by frame.

    Args:
        bands: ``(y0, y1)`` row bands of the aligned frames holding the room beyond the belt
            (the rest is never looked at).
        keep_pairs: how many of the last pairs keep their background (:meth:`keep_for`):
            more than are matched at once.
    """

    def __init__(self, bands: list[tuple[int, int]], keep_pairs: int = KEPT_PAIRS) -> None:
        self.bands = [(int(y0), int(y1)) for y0, y1 in bands if y1 > y0]
        self.keep_pairs = max(int(keep_pairs), 1)
        self.reset()

    def reset(self) -> None:
        """Forget what was learnt (a new run)."""
        self._last: list[np.ndarray] | None = None
        self._was_still: list[np.ndarray] | None = None
        self._background: list[np.ndarray] = []
        self._known: list[np.ndarray] = []
        self._at: OrderedDict[int, tuple[list[np.ndarray], list[np.ndarray]]] = OrderedDict()

    def observe(self, image: np.ndarray) -> None:
        """Learn from the next frame (aligned, in the clip's order): where its bands did not
        change over the last three frames, they show the background (over two frames only,
        a textured top moving along sometimes repeats by chance: 20-30 px of ``oblique-sd``'s
        cylinder top a pair then read the background)."""
        grey = [_grey(image)[y0:y1].copy() for y0, y1 in self.bands]
        if self._last is None:
            self._background = [np.zeros_like(g) for g in grey]
            self._known = [np.zeros(g.shape, bool) for g in grey]
            self._was_still = [np.zeros(g.shape, bool) for g in grey]
        else:
            assert self._was_still is not None
            for g, last, was, bg, known in zip(grey, self._last, self._was_still,
                                               self._background, self._known, strict=True):
                still = _unchanged(g, last)
                both = still & was
                bg[both] = g[both]
                known |= both
                was[:] = still
        self._last = grey

    def keep_for(self, index: int) -> None:
        """Keep the background as it is now for the pair whose later frame is ``index``."""
        self._at[int(index)] = ([b.copy() for b in self._background],
                                [k.copy() for k in self._known])
        while len(self._at) > self.keep_pairs:
            self._at.popitem(last=False)

    def shows_background(self, index: int, image: np.ndarray, shape: tuple[int, int]
                         ) -> np.ndarray:
        """``shape`` bool: the pixels of the bands of frame ``index`` (``image``, aligned)
        that read the background kept for it (:meth:`keep_for`), over
        :data:`BACKGROUND_WINDOW_PX`; none where it was not kept or is not known."""
        out = np.zeros(shape, bool)
        kept = self._at.get(int(index))
        if kept is None:
            return out
        grey = _grey(image)
        for (y0, y1), bg, known in zip(self.bands, *kept, strict=True):
            out[y0:y1] = known & _unchanged(grey[y0:y1], bg, BACKGROUND_WINDOW_PX)
        return out
