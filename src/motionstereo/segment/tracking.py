"""Instance tracking across aligned frames, using the known belt travel.

Every frame's foreground is split into instances (the 8-connected components of the mask, or
the instances a model gives: touching objects stay one component unless a model separates
them). The previous frame's instances are moved by the belt travel along +u (objects ride on
the belt) and matched to the current ones greedily by intersection over union; an instance
that matches nothing gets a new id, and a track that matches nothing for more than
``max_missed`` frames, or whose predicted position has left the frame, is retired. While a
track is missed it keeps moving with the belt, so a momentary drop-out (or two objects
touching for a few frames) does not change its id.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from motionstereo.errors import InputError
from motionstereo.segment.base import check_number


@dataclass(frozen=True)
class InstanceInfo:
    """One tracked instance in the current frame.

    Attributes:
        id: track id (stable across frames, >= 1).
        area_px: pixels in the current frame.
        bbox: ``(u0, v0, u1, v1)`` half-open pixel box.
        centroid: ``(u, v)`` mean pixel position.
        age_frames: updates since the track was created (0 = new in this frame).
        touches_border: the instance touches the image border (it may be cut off).
    """

    id: int
    area_px: int
    bbox: tuple[int, int, int, int]
    centroid: tuple[float, float]
    age_frames: int
    touches_border: bool


class InstanceTracker:
    """Keeps instance ids across frames by predicting positions with the belt travel.

    Args:
        min_iou: smallest IoU of a predicted track and a current instance that matches.
        min_area_px: instances smaller than this are ignored (labelled 0).
        max_missed: frames a track may go unmatched before it is retired.
        connectivity: 4 or 8, for splitting the mask into components.
    """

    def __init__(
        self,
        *,
        min_iou: float = 0.2,
        min_area_px: int = 32,
        max_missed: int = 2,
        connectivity: int = 8,
    ) -> None:
        self.min_iou = float(check_number(min_iou, "min_iou", minimum=0, maximum=1))
        self.min_area_px = int(check_number(min_area_px, "min_area_px", minimum=1, integer=True))
        self.max_missed = int(check_number(max_missed, "max_missed", minimum=0, integer=True))
        if connectivity not in (4, 8):
            raise InputError(f"connectivity must be 4 or 8, got {connectivity!r}", "tracker")
        self.connectivity = int(connectivity)
        self.reset()

    def reset(self) -> None:
        """Forget all tracks (ids restart at 1)."""
        self._drop_tracks()
        self._next_id = 1

    def _drop_tracks(self) -> None:
        self._state: np.ndarray | None = None  # int32 track ids incl. missed tracks
        self._missed: dict[int, int] = {}  # alive track -> frames missed in a row
        self._age: dict[int, int] = {}

    @property
    def active_ids(self) -> list[int]:
        """Ids of the tracks currently alive (seen or briefly missed)."""
        return sorted(self._missed)

    def update(
        self,
        mask: np.ndarray,
        *,
        travel_px: float | None = None,
        instance_labels: np.ndarray | None = None,
    ) -> tuple[np.ndarray, list[InstanceInfo]]:
        """Label one frame's foreground with track ids.

        Args:
            mask: ``(H, W)`` bool foreground of the aligned frame.
            travel_px: belt travel along +u since the previous update, aligned pixels
                (``None`` = 0).
            instance_labels: optional ``(H, W)`` integer instances from the segmenter (0 =
                none); foreground pixels outside every instance form extra instances by
                connectivity.

        Returns:
            ``(labels, infos)``: ``(H, W)`` int32 track ids (0 = belt or ignored) and one
            :class:`InstanceInfo` per instance, sorted by id.
        """
        mask = self._check(mask, "mask")
        h, w = mask.shape
        shift = 0.0 if travel_px is None else float(check_number(travel_px, "travel_px"))
        comps, n = self._components(mask, instance_labels)

        if self._state is not None and self._state.shape != (h, w):
            self._drop_tracks()  # a new frame size: nothing can be matched (ids not reused)
        pred = None if self._state is None else _shift_int(self._state, round(shift))

        assign = np.zeros(n + 1, np.int64)  # component -> track id
        matched_tracks: set[int] = set()
        if pred is not None and n > 0:
            both = (pred > 0) & (comps > 0)
            if both.any():
                key = pred[both].astype(np.int64) * (n + 1) + comps[both]
                pairs, inter = np.unique(key, return_counts=True)
                tid, cid = pairs // (n + 1), pairs % (n + 1)
                pred_area = np.bincount(pred.ravel(), minlength=int(tid.max()) + 1)
                comp_area = np.bincount(comps.ravel(), minlength=n + 1)
                iou = inter / (pred_area[tid] + comp_area[cid] - inter)
                for k in np.argsort(-iou, kind="stable"):
                    t, c = int(tid[k]), int(cid[k])
                    if iou[k] < self.min_iou:
                        break
                    if assign[c] or t in matched_tracks:
                        continue
                    assign[c] = t
                    matched_tracks.add(t)
        for c in range(1, n + 1):
            if not assign[c]:
                assign[c] = self._next_id
                self._age[self._next_id] = -1
                self._missed[self._next_id] = 0
                self._next_id += 1
        labels = assign[comps].astype(np.int32)

        # carry unmatched tracks forward (missed), retire the stale and the departed
        state = labels.copy()
        current = {int(t) for t in assign[1:]}
        for t in list(self._missed):
            if t in current:
                self._missed[t] = 0
                self._age[t] += 1
                continue
            self._missed[t] += 1
            where = None if pred is None else (pred == t) & (state == 0)
            if self._missed[t] > self.max_missed or where is None or not where.any():
                del self._missed[t]
                del self._age[t]
                continue
            state[where] = t
        self._state = state
        return labels, self._infos(comps, n, assign, h, w)

    # ------------------------------------------------------------------ internals
    def _check(self, arr: np.ndarray, name: str) -> np.ndarray:
        if not isinstance(arr, np.ndarray) or arr.ndim != 2 or arr.size == 0:
            shape = getattr(arr, "shape", None)
            raise InputError(f"expected an (H, W) array, got shape {shape}", name)
        return arr.astype(bool) if name == "mask" else arr

    def _components(
        self, mask: np.ndarray, instance_labels: np.ndarray | None
    ) -> tuple[np.ndarray, int]:
        """Compact instance image ``1..n`` of the mask (small instances dropped)."""
        if instance_labels is not None:
            inst = self._check(instance_labels, "instance_labels")
            if inst.shape != mask.shape:
                raise InputError(
                    f"shape {inst.shape} differs from the mask's {mask.shape}", "instance_labels"
                )
            if not np.issubdtype(inst.dtype, np.integer):
                raise InputError(f"expected integer labels, got {inst.dtype}", "instance_labels")
            inst = np.where(mask, inst, 0).astype(np.int64)
            values, comps = np.unique(inst, return_inverse=True)
            comps = comps.reshape(mask.shape).astype(np.int32)
            if values[0] != 0:  # no belt at all: unique() numbered the first instance 0
                comps += 1
            rest = mask & (comps == 0)
            if rest.any():
                _, extra = cv2.connectedComponents(
                    rest.astype(np.uint8), connectivity=self.connectivity
                )
                comps = np.where(extra > 0, extra + comps.max(), comps).astype(np.int32)
        else:
            _, comps = cv2.connectedComponents(
                mask.astype(np.uint8), connectivity=self.connectivity
            )
            comps = comps.astype(np.int32)
        area = np.bincount(comps.ravel())
        keep = area >= self.min_area_px
        keep[0] = False
        remap = np.zeros(len(area), np.int32)
        remap[keep] = np.arange(1, int(keep.sum()) + 1, dtype=np.int32)
        return remap[comps], int(keep.sum())

    def _infos(
        self, comps: np.ndarray, n: int, assign: np.ndarray, h: int, w: int
    ) -> list[InstanceInfo]:
        if n == 0:
            return []
        area = np.bincount(comps.ravel(), minlength=n + 1)
        vv, uu = np.indices((h, w))
        su = np.bincount(comps.ravel(), weights=uu.ravel(), minlength=n + 1)
        sv = np.bincount(comps.ravel(), weights=vv.ravel(), minlength=n + 1)
        infos = []
        for c, sl in enumerate(ndimage.find_objects(comps), start=1):
            if sl is None:
                continue
            v0, v1, u0, u1 = sl[0].start, sl[0].stop, sl[1].start, sl[1].stop
            t = int(assign[c])
            infos.append(
                InstanceInfo(
                    id=t,
                    area_px=int(area[c]),
                    bbox=(int(u0), int(v0), int(u1), int(v1)),
                    centroid=(float(su[c] / area[c]), float(sv[c] / area[c])),
                    age_frames=int(self._age.get(t, 0)),
                    touches_border=bool(u0 == 0 or v0 == 0 or u1 == w or v1 == h),
                )
            )
        return sorted(infos, key=lambda i: i.id)


def _shift_int(image: np.ndarray, shift: int) -> np.ndarray:
    """``out[:, u] = image[:, u - shift]`` with zeros where there is no source."""
    out = np.zeros_like(image)
    w = image.shape[1]
    if shift >= w or shift <= -w:
        return out
    if shift >= 0:
        out[:, shift:] = image[:, : w - shift]
    else:
        out[:, :shift] = image[:, -shift:]
    return out
