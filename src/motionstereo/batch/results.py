"""The batch's own files: ``ROOT/batch.csv`` and the pooled tables.

``batch.csv`` has one row per clip, rewritten (whole, atomically) at every change:

| column | meaning |
|---|---|
| ``clip_id`` | the clip's folder under ``ROOT`` |
| ``status`` | ``queued``, ``running``, ``done`` or ``failed`` |
| ``reason`` | why it failed, one line ("" otherwise) |
| ``duration_s`` | the run's time (a segmented clip: its segments' times added up) |
| ``pairs``, ``objects``, ``tracks`` | what the run made (a segmented clip: over its segments) |
| ``peak_rss_mb`` | the worker's peak resident memory during the clip, MiB (segments: the largest) |
| ``segments`` | the clip's segments (1: not split) |
| ``tries`` | attempts in this batch (a worker that died is tried again) |
| ``worker`` | where it ran last (``pid 1234``, a Dask worker's address) |
| ``note`` | e.g. "finished by an earlier batch", "segmented: models fused over the whole clip" |
| ``clip`` | the clip's path |

The pooled tables put every finished clip's rows together, in the manifest's order:
``tracks.csv`` (a run's ``tracks.csv`` rows) and ``objects.csv`` (its ``objects.csv``), each
row led by ``clip_id``, the clip's metadata columns and its time in the clip
(``clip_t_s``: the left frame's corrected time; ``first_t_s``/``last_t_s`` for a track) and,
when the manifest gives the clip's ``start_time``, the absolute time (``time``,
``first_time``, ``last_time``, ISO 8601). ``objects.parquet`` holds the same objects when
pyarrow is installed.
"""

from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

from motionstereo.batch.manifest import ClipEntry
from motionstereo.batch.segments import RetrackedPair, Segment, read_rows, retrack, track_rows
from motionstereo.errors import InputError
from motionstereo.io.atomic import write_bytes_atomic, write_text_atomic

STATUS_FILE = "batch.csv"
STATUS_COLUMNS = ["clip_id", "status", "reason", "duration_s", "pairs", "objects", "tracks",
                  "peak_rss_mb", "segments", "tries", "worker", "note", "clip"]
STATUSES = ("queued", "running", "done", "failed")


@dataclass
class ClipStatus:
    """A clip's row of ``batch.csv``."""

    clip_id: str
    clip: str
    status: str = "queued"
    reason: str = ""
    duration_s: float | None = None
    pairs: int | None = None
    objects: int | None = None
    tracks: int | None = None
    peak_rss_mb: float | None = None
    segments: int = 1
    tries: int = 0
    worker: str = ""
    note: str = ""
    #: per task key: its latest result (segments)
    results: dict[str, dict[str, Any]] = field(default_factory=dict)

    def row(self) -> list[str]:
        def num(value: float | None, digits: int) -> str:
            return "" if value is None else f"{value:.{digits}f}"

        return [self.clip_id, self.status, self.reason, num(self.duration_s, 2),
                "" if self.pairs is None else str(self.pairs),
                "" if self.objects is None else str(self.objects),
                "" if self.tracks is None else str(self.tracks),
                num(self.peak_rss_mb, 1), str(self.segments), str(self.tries), self.worker,
                self.note, self.clip]


def write_status(root: Path, statuses: list[ClipStatus]) -> Path:
    """``ROOT/batch.csv``, whole."""
    fh = io.StringIO(newline="")
    w = csv.writer(fh)
    w.writerow(STATUS_COLUMNS)
    for s in statuses:
        w.writerow([_one_line(v) for v in s.row()])
    return write_text_atomic(root / STATUS_FILE, fh.getvalue())


def read_status(root: Path) -> dict[str, dict[str, str]]:
    """The rows of an earlier ``batch.csv`` by clip id ({} when there is none or it cannot
    be read: the run folders decide what is finished)."""
    path = root / STATUS_FILE
    if not path.is_file():
        return {}
    try:
        rows = read_rows(path)
    except (InputError, csv.Error, UnicodeDecodeError):
        return {}
    return {r["clip_id"]: r for r in rows if r.get("clip_id")}


def _one_line(value: str) -> str:
    return " ".join(str(value).split())


# --------------------------------------------------------------------------- pooled tables
@dataclass
class FinishedClip:
    """What the pooled tables take from one finished clip.

    Attributes:
        entry: the clip.
        folders: its run folder, or its segments' run folders in order.
        segments: a segmented clip's plan (None for a clip run whole).
    """

    entry: ClipEntry
    folders: list[Path]
    segments: list[Segment] | None = None


def write_pooled(root: Path, clips: list[FinishedClip]) -> dict[str, Path]:
    """``ROOT/tracks.csv``, ``ROOT/objects.csv`` (and ``objects.parquet`` with pyarrow).

    The rows are written clip by clip (a segmented clip re-tracked when its turn comes), so
    memory does not grow with the archive; each table replaces the old one whole at the end.

    Args:
        root: the batch root.
        clips: the finished clips, in the manifest's order.

    Returns:
        The tables written, by name.
    """
    from motionstereo.reconstruct.model_files import TRACK_COLUMNS

    metadata: list[str] = []
    track_columns: list[str] = []
    object_columns: list[str] = []
    for clip in clips:
        metadata += [k for k in clip.entry.metadata if k not in metadata]
        t_cols = list(TRACK_COLUMNS) if clip.segments is not None else \
            _header(clip.folders[0] / "tracks.csv")
        track_columns += [c for c in t_cols if c not in track_columns]
        for folder in clip.folders:
            object_columns += [c for c in _header(folder / "objects.csv")
                               if c not in object_columns]
    lead = ["clip_id", *metadata]
    paths = {"tracks.csv": root / "tracks.csv", "objects.csv": root / "objects.csv"}
    columns = {"tracks.csv": [*lead, "first_t_s", "last_t_s", "first_time", "last_time",
                              *track_columns],
               "objects.csv": [*lead, "clip_t_s", "time", *object_columns]}
    parts = {name: path.with_name(path.name + ".part") for name, path in paths.items()}
    try:
        with open(parts["tracks.csv"], "w", newline="") as t_fh, \
                open(parts["objects.csv"], "w", newline="") as o_fh:
            writers = {"tracks.csv": csv.DictWriter(t_fh, columns["tracks.csv"], restval=""),
                       "objects.csv": csv.DictWriter(o_fh, columns["objects.csv"],
                                                     restval="")}
            for w in writers.values():
                w.writeheader()
            for clip in clips:
                t_rows, o_rows = _clip_rows(clip)
                writers["tracks.csv"].writerows(t_rows)
                writers["objects.csv"].writerows(o_rows)
        for name, path in paths.items():
            os.replace(parts[name], path)
    finally:
        for part in parts.values():
            part.unlink(missing_ok=True)
    written = dict(paths)
    parquet = root / "objects.parquet"
    if _have_pyarrow():
        written["objects.parquet"] = write_parquet(paths["objects.csv"], parquet,
                                                   text_columns=[*lead, "time"])
    else:
        parquet.unlink(missing_ok=True)  # an older one would not hold these clips
    return written


def _clip_rows(clip: FinishedClip) -> tuple[list[dict[str, str]], list[dict[str, str]]]:
    """A finished clip's pooled track and object rows."""
    entry = clip.entry
    times = _frame_times(clip.folders)
    lead = {"clip_id": entry.clip_id, **entry.metadata}

    def at(frame: str | int) -> tuple[str, str]:
        t = times.get(int(frame))
        if t is None:
            return "", ""
        return t, absolute_time(entry.start_time, float(t))

    if clip.segments is None:
        folder = clip.folders[0]
        run_tracks = read_rows(folder / "tracks.csv") if (folder / "tracks.csv").is_file() \
            else []
        source: list[tuple[Path, dict[int, RetrackedPair] | None]] = [(folder, None)]
    else:
        pairs = retrack(clip.folders, clip.segments)
        run_tracks = [{k: _cell(v) for k, v in row.items()} for row in track_rows(pairs)]
        source = [(folder, {p.local_pair: p for p in pairs if p.folder == folder})
                  for folder in clip.folders]
    o_rows = []
    for folder, by_local in source:
        for row in read_rows(folder / "objects.csv"):
            if by_local is not None:
                p = by_local[int(row["pair"])]
                row = dict(row, pair=str(p.pair),
                           track_id=str(p.ids.get(int(row["track_id"]), row["track_id"])))
            t, absolute = at(row["left_frame"])
            o_rows.append({**lead, "clip_t_s": t, "time": absolute, **row})
    t_rows = []
    for row in run_tracks:
        first_t, first_abs = at(row["first_frame"])
        last_t, last_abs = at(row["last_frame"])
        t_rows.append({**lead, "first_t_s": first_t, "last_t_s": last_t,
                       "first_time": first_abs, "last_time": last_abs, **row})
    return t_rows, o_rows


def _cell(value: Any) -> str:
    """A computed track value as the models stage writes it (3 decimals)."""
    if value is None:
        return ""
    if isinstance(value, float):
        return str(round(value, 3))
    return str(value)


def _frame_times(folders: list[Path]) -> dict[int, str]:
    """Frame -> corrected time in the clip (``frames.csv``'s ``t_s``, as written); a frame in
    two segments (a lead-in) takes the time of the segment that owns it (the later one's
    lead-in comes first in its folder, so the earlier segment's value is kept)."""
    times: dict[int, str] = {}
    for folder in folders:
        for row in read_rows(folder / "frames.csv"):
            times.setdefault(int(row["frame"]), row["t_s"])
    return times


def _header(path: Path) -> list[str]:
    if not path.is_file():
        return []
    with open(path, newline="") as fh:
        return next(csv.reader(fh), [])


def _have_pyarrow() -> bool:
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return False
    return True


def write_parquet(csv_path: Path, path: Path, *, text_columns: list[str]) -> Path:
    """The pooled objects as Parquet: ``text_columns`` as text, ``True``/``False`` columns as
    booleans, columns of numbers as numbers (empty cells: null)."""
    import pandas as pd

    raw = pd.read_csv(csv_path, dtype=str, keep_default_na=False)
    table = pd.DataFrame(index=raw.index)
    for column in raw.columns:
        values = raw[column]
        filled = values[values != ""]
        if column in text_columns or filled.empty:
            table[column] = values
        elif set(filled) <= {"True", "False"}:
            table[column] = values.map({"True": True, "False": False, "": None}).astype(
                "boolean")
        else:
            numbers = pd.to_numeric(values.mask(values == ""), errors="coerce")
            if numbers[values != ""].isna().any():
                table[column] = values
            elif (numbers.dropna() % 1 == 0).all() and column in ("pair", "left_frame",
                                                                  "track_id"):
                table[column] = numbers.astype("Int64")
            else:
                table[column] = numbers.astype("float64")
    buffer = io.BytesIO()
    table.to_parquet(buffer, index=False)
    return write_bytes_atomic(path, buffer.getvalue())


def absolute_time(start: datetime | None, t_s: float) -> str:
    """``start + t_s`` in ISO 8601 ("" without a start)."""
    return "" if start is None else (start + timedelta(seconds=t_s)).isoformat()
