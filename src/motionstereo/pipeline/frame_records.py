"""What a run keeps of every frame for its end of pass, in compact arrays.

The motion-stereo pass keeps three things of each frame it measures until the end of the run:
its recorded time stamp (the dropped-frame recovery of
:func:`~motionstereo.motion.tracker.recover_and_smooth` needs them all), its belt travel
estimate (the same recovery, and the smoothed belt track of ``frames.csv``) and its belt
texture (which foreground a pair gets). Kept as a Python list of floats and of
:class:`~motionstereo.motion.estimate.TravelEstimate` objects they cost about half a
kilobyte a frame, and the allocator's arenas grow in steps with them; here they are columns of
numpy arrays (:data:`BYTES_PER_FRAME` bytes a frame; capacity doubled as the run goes on)
and an estimate is made again from its row when it is asked for. A reason or note of an
estimate is kept once per distinct text (most frames have none).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import overload

import numpy as np

from motionstereo.motion.estimate import TravelEstimate

_COLUMNS: dict[str, type] = {
    "t_s": np.float64, "texture_dn": np.float64, "travel_px": np.float64, "dv_px": np.float64,
    "sigma_px": np.float64, "n_inliers": np.int64, "source": np.int16, "reason": np.int32,
    "flags": np.uint8,
}
#: what one frame costs in the columns (the capacity can be up to twice the frames)
BYTES_PER_FRAME = sum(np.dtype(t).itemsize for t in _COLUMNS.values())
_HAS_ESTIMATE, _OK = 1, 2
_FIRST_CAPACITY = 256


class FrameRecords:
    """The recorded time, the travel estimate and the belt texture of every frame, in order.

    Example:
        >>> records = FrameRecords()
        >>> records.append(0.0, None, 12.5)
        >>> len(records), records.times_s()[0], records.estimates[0]
        (1, 0.0, None)
    """

    def __init__(self) -> None:
        self._n = 0
        self._columns = {name: np.zeros(_FIRST_CAPACITY, dtype)
                         for name, dtype in _COLUMNS.items()}
        self._texts: list[str] = []  # the distinct sources and reasons, by number
        self._text_ids: dict[str, int] = {}
        self.estimates = _Estimates(self)

    def __len__(self) -> int:
        return self._n

    @property
    def nbytes(self) -> int:
        """Bytes held by the columns (the texts not counted)."""
        return sum(c.nbytes for c in self._columns.values())

    @property
    def distinct_texts(self) -> int:
        """Distinct sources and reasons kept."""
        return len(self._texts)

    def append(self, t_s: float, estimate: TravelEstimate | None, texture_dn: float) -> None:
        """Keep one frame's recorded time (s), travel estimate (None: none) and belt texture."""
        if self._n == len(self._columns["t_s"]):
            for name, column in self._columns.items():
                grown = np.zeros(2 * len(column), column.dtype)
                grown[: self._n] = column[: self._n]
                self._columns[name] = grown
        c, i = self._columns, self._n
        c["t_s"][i] = t_s
        c["texture_dn"][i] = texture_dn
        if estimate is None:
            c["flags"][i] = 0
        else:
            c["travel_px"][i] = estimate.travel_px
            c["dv_px"][i] = estimate.dv_px
            c["sigma_px"][i] = estimate.sigma_px
            c["n_inliers"][i] = estimate.n_inliers
            c["source"][i] = self._text_id(estimate.source)
            c["reason"][i] = self._text_id(estimate.reason)
            c["flags"][i] = _HAS_ESTIMATE | (_OK if estimate.ok else 0)
        self._n += 1

    def _text_id(self, text: str) -> int:
        found = self._text_ids.get(text)
        if found is None:
            found = self._text_ids[text] = len(self._texts)
            self._texts.append(text)
        return found

    def times_s(self) -> np.ndarray:
        """``(N,)`` recorded time stamps, s (a copy)."""
        return self._columns["t_s"][: self._n].copy()

    def texture_dn(self, i: int) -> float:
        """Frame ``i``'s belt texture."""
        if not 0 <= i < self._n:
            raise IndexError(f"frame record {i} of {self._n}")
        return float(self._columns["texture_dn"][i])

    def textures_dn(self) -> list[float]:
        """Every frame's belt texture."""
        return [float(x) for x in self._columns["texture_dn"][: self._n]]

    def estimate(self, i: int) -> TravelEstimate | None:
        """Frame ``i``'s travel estimate, made again from its row (equal to the one kept)."""
        if not 0 <= i < self._n:
            raise IndexError(f"frame record {i} of {self._n}")
        c = self._columns
        flags = int(c["flags"][i])
        if not flags & _HAS_ESTIMATE:
            return None
        return TravelEstimate(float(c["travel_px"][i]), float(c["dv_px"][i]),
                              float(c["sigma_px"][i]), int(c["n_inliers"][i]),
                              self._texts[int(c["source"][i])], bool(flags & _OK),
                              self._texts[int(c["reason"][i])])


class _Estimates(Sequence[TravelEstimate | None]):
    """The travel estimates of :class:`FrameRecords` as a read-only sequence."""

    def __init__(self, records: FrameRecords) -> None:
        self._records = records

    def __len__(self) -> int:
        return len(self._records)

    @overload
    def __getitem__(self, i: int) -> TravelEstimate | None: ...

    @overload
    def __getitem__(self, i: slice) -> list[TravelEstimate | None]: ...

    def __getitem__(self, i: int | slice) -> TravelEstimate | list[TravelEstimate | None] | None:
        if isinstance(i, slice):
            return [self._records.estimate(k) for k in range(*i.indices(len(self)))]
        n = len(self)
        if i < 0:
            i += n
        return self._records.estimate(i)

    def __iter__(self) -> Iterator[TravelEstimate | None]:
        for k in range(len(self)):
            yield self._records.estimate(k)
