"""Foreground masks from a folder of image files made elsewhere (one per frame).

The masks are in raw-image coordinates (the camera's frames as recorded); a callable passed
in maps them to aligned coordinates (the pipeline passes its ``FrameAligner`` built with
nearest-neighbour interpolation, so that labels are not blended). A mask file may be binary
(any value above ``threshold`` is foreground) or an instance label image (8- or 16-bit, 0 =
belt, each other value one object): with ``instances=True`` (or automatically when a file holds
more than two values) the labels are kept in ``last_labels`` for the tracker.

This is the only segmenter that reads files.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from motionstereo.errors import InputError
from motionstereo.segment.base import check_frame, check_number, finish_mask


class ExternalMaskSegmenter:
    """Reads ``folder / pattern.format(index=frame_index)`` for every frame.

    Args:
        folder: the mask folder.
        pattern: file name of frame ``index``: a ``str.format`` pattern with ``{index}``
            (default ``"{index:06d}.png"``) or a printf pattern such as ``"mask_%05d.png"``.
        to_aligned: maps a raw-coordinate ``(H_raw, W_raw)`` mask (uint8 or uint16) to the
            aligned ``(H, W)`` one; ``None`` if the masks are already aligned.
        threshold: mask values above this are foreground.
        instances: treat the files as instance label images (``None``: when a file holds
            more than two distinct values).
        invert: the files mark the belt rather than the objects.
        margin_px: radius of a conservative dilation (0 = the masks as given).
        min_area_px: components smaller than this are dropped (0 = keep all).
    """

    #: whether :meth:`segment` uses ``travel_px`` (if not, frames may be segmented ahead)
    uses_travel = False

    def __init__(
        self,
        folder: str | Path,
        *,
        pattern: str = "{index:06d}.png",
        to_aligned: Callable[[np.ndarray], np.ndarray] | None = None,
        threshold: float = 0,
        instances: bool | None = None,
        invert: bool = False,
        margin_px: int = 0,
        min_area_px: int = 0,
    ) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise InputError("mask folder does not exist", self.folder)
        if not isinstance(pattern, str) or ("{" not in pattern and "%" not in pattern):
            raise InputError(
                f"mask pattern must contain '{{index...}}' or a '%d' field, got {pattern!r}",
                "segmenter",
            )
        self.pattern = pattern
        self._name(0)  # a malformed pattern fails now, not at the first frame
        if to_aligned is not None and not callable(to_aligned):
            raise InputError("to_aligned must be callable", "segmenter")
        self.to_aligned = to_aligned
        self.threshold = float(check_number(threshold, "threshold", minimum=0))
        self.instances = instances
        self.invert = bool(invert)
        self.margin_px = int(check_number(margin_px, "margin_px", minimum=0, integer=True))
        self.min_area_px = int(check_number(min_area_px, "min_area_px", minimum=0, integer=True))
        self.last_labels: np.ndarray | None = None

    def reset(self) -> None:
        """Nothing is carried between frames."""
        self.last_labels = None

    def path_for(self, frame_index: int) -> Path:
        """The mask file of a frame."""
        return self.folder / self._name(frame_index)

    def _name(self, index: int) -> str:
        try:
            if "{" in self.pattern:
                return self.pattern.format(index=int(index))
            return self.pattern % int(index)
        except (KeyError, IndexError, ValueError, TypeError) as exc:
            raise InputError(f"bad mask file pattern {self.pattern!r}: {exc}", "segmenter") from exc

    def segment(
        self, frame: np.ndarray, *, frame_index: int, travel_px: float | None = None
    ) -> np.ndarray:
        """Foreground mask of the frame's mask file, in aligned coordinates.

        Args:
            frame: the ``(H, W, 3)`` aligned frame (only its size is used).
            frame_index: names the file.
            travel_px: not used.

        Returns:
            ``(H, W)`` bool mask.

        Raises:
            InputError: the file is missing or unreadable, or does not map to the frame size.
        """
        image = check_frame(frame)
        h, w = image.shape[:2]
        path = self.path_for(frame_index)
        if not path.is_file():
            raise InputError(f"no mask file for frame {frame_index}", path)
        raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise InputError("cannot read the mask image", path)
        if raw.ndim == 3:
            raw = raw[:, :, 0] if raw.shape[2] in (1, 3, 4) else raw.max(axis=2)
        if raw.dtype not in (np.uint8, np.uint16):
            raw = raw.astype(np.uint16)
        if self.invert:
            raw = (raw <= self.threshold).astype(np.uint8)
        aligned = raw if self.to_aligned is None else self.to_aligned(raw)
        aligned = np.asarray(aligned)
        if aligned.ndim == 3:
            aligned = aligned[:, :, 0]
        if aligned.shape != (h, w):
            hint = "" if self.to_aligned is not None else " (pass to_aligned for raw-frame masks)"
            raise InputError(
                f"mask is {aligned.shape[1]}x{aligned.shape[0]} after mapping, the aligned frame"
                f" is {w}x{h}{hint}",
                path,
            )
        fg = aligned > (0 if self.invert else self.threshold)
        instances = self.instances
        if instances is None:
            instances = not self.invert and len(np.unique(aligned)) > 2
        kept = finish_mask(fg, holes=False, min_area_px=self.min_area_px)
        mask = finish_mask(kept, holes=False, margin_px=self.margin_px)
        if instances:
            labels = np.where(kept, aligned, 0).astype(np.int32)
            self.last_labels = labels
        else:
            self.last_labels = None
        return mask
