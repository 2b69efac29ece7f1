"""Long clips in overlapping segments, so one clip can use many workers.

A clip of ``N`` frames split every ``segment_frames`` frames gives segments that *own* the
frames ``[s_k, s_k+1)``: segment ``k`` makes the pairs whose later (left) frame it owns. It
also reads the ``overlap`` frames before ``s_k`` (the pipeline's lead-in,
:attr:`~motionstereo.pipeline.monocular.PipelineConfig.lead_in_frames`): they fill the
pair buffer, the belt odometry and the segmenter's running belt model as a run from the
clip's start would have, but make no pair. A pair's two frames are at most 63 frames apart
(the buffer holds 64), so the default overlap of 64 frames gives every owned pair the frames
it pairs with; the segmenter's running model (learn rate 0.5) has forgotten the lead-in's
start by then. The heights are then those of the whole clip up to float rounding (the belt
positions are sums started at another frame): measured on a 2000-frame clip, 67 of 70 pairs
bit for bit, the rest within 2.4e-7 mm (docs/batch.md).

No pair is lost or doubled at a seam, and this is checked, not assumed: each pair belongs to
exactly one segment (by its left frame), and a segment's lead-in records the pairs it
*would* have made (``lead_in_pairs`` in its ``summary.json``). When the lead-in's last such
pair is the very pair the previous segment made at that frame, the two pair buffers hold the
same frames from then on (a buffer keeps every frame from the pair's earlier frame to its
later one), so the segment's pairs are those of the whole clip. A seam that does not
synchronise (an overlap shorter than the pair span, a belt standing still over the whole
overlap) fails the clip with a message that says to raise ``--segment-overlap-frames``.

Track ids are per segment run; :func:`retrack` runs the pipeline's own
:class:`~motionstereo.segment.tracking.InstanceTracker` over the segments' stored
foreground labels in pair order, with the belt travel of ``frames.csv``, which gives the
track ids a run over the whole clip gives. With models (the default), :func:`merge_segments`
then joins the segments into ``<clip>/whole/``, one run folder of the whole clip (pairs
numbered through the clip, labels and records with the clip's track ids, belt positions
continued across the seams), and the models stage runs there: a track that crosses a seam
is one track with one fused model, as in a run over the whole clip (measured on the test
clip: the same per-pair columns, one model point of 28 919 and 0.004 % of a volume apart).
Without models, :func:`track_rows` gives the tracks' per-pair columns from the re-tracked
pairs, model columns empty.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from motionstereo.errors import InputError
from motionstereo.io.atomic import write_image_atomic, write_json_atomic, write_text_atomic
from motionstereo.io.products import load_grid, read_validity
from motionstereo.video.source import open_source

#: the default overlap: the pair buffer's reach (FrameBuffer's max_frames)
DEFAULT_OVERLAP_FRAMES = 64
#: ``segments.json`` beside a segmented clip's segment folders
PLAN_FILE = "segments.json"


@dataclass(frozen=True)
class Segment:
    """One segment of a clip.

    Attributes:
        index: its place in the clip (0, 1, ...).
        start_frame: the first frame it owns.
        stop_frame: the first frame it does not own (None: the clip's end).
        lead_in_frames: frames read before ``start_frame``.
    """

    index: int
    start_frame: int
    stop_frame: int | None
    lead_in_frames: int

    @property
    def name(self) -> str:
        """Its folder under ``<clip>/segments/``: the first frame it owns, eight digits."""
        return f"{self.start_frame:08d}"

    def settings(self) -> dict[str, Any]:
        """Its :class:`~motionstereo.pipeline.monocular.PipelineConfig` span."""
        return {"start_frame": self.start_frame, "stop_frame": self.stop_frame,
                "lead_in_frames": self.lead_in_frames}

    def describe(self) -> str:
        stop = "end" if self.stop_frame is None else str(self.stop_frame - 1)
        return f"segment {self.index} (frames {self.start_frame}-{stop})"


def plan_segments(frames: int, segment_frames: int, overlap_frames: int) -> list[Segment]:
    """Segments of about ``segment_frames`` frames (the last takes the remainder; one shorter
    than half a segment joins the one before).

    Args:
        frames: the clip's frames.
        segment_frames: frames each segment owns.
        overlap_frames: the lead-in of every segment but the first.

    Raises:
        InputError: ``segment_frames`` below 2 or ``overlap_frames`` below 1.
    """
    if isinstance(segment_frames, bool) or not isinstance(segment_frames, int) \
            or segment_frames < 2:
        raise InputError(f"--segment-frames must be an integer >= 2, got {segment_frames!r}")
    if isinstance(overlap_frames, bool) or not isinstance(overlap_frames, int) \
            or overlap_frames < 1:
        raise InputError(f"--segment-overlap-frames must be an integer >= 1, got "
                         f"{overlap_frames!r}")
    starts = list(range(0, max(1, frames), segment_frames))
    if len(starts) > 1 and frames - starts[-1] < segment_frames // 2:
        starts.pop()
    segments = []
    for i, start in enumerate(starts):
        stop = starts[i + 1] if i + 1 < len(starts) else None
        segments.append(Segment(i, start, stop, min(overlap_frames, start)))
    return segments


def count_frames(clip: str | Path, timing_kwargs: dict[str, Any] | None = None) -> int | None:
    """The frames a clip declares (a video's frame count, a folder's images); None when the
    container does not say (then counted from its packets, without decoding)."""
    source = open_source(clip, **(timing_kwargs or {}))
    declared = getattr(source, "frame_count", None) or len(getattr(source, "files", ()))
    if declared:
        return int(declared)
    try:
        import av

        with av.open(str(clip)) as container:
            stream = container.streams.video[0]
            return sum(1 for packet in container.demux(stream) if packet.size)
    except Exception:  # an unreadable clip fails in its run, with its reason
        return None


# --------------------------------------------------------------------------- seams
def check_seams(folders: list[Path], segments: list[Segment]) -> None:
    """Check that consecutive segments made the pairs of the whole clip at every seam.

    Args:
        folders: the finished segment runs, in order.
        segments: their plan.

    Raises:
        InputError: a seam where the segments' pair buffers did not synchronise (says which
            and what to do).
    """
    for k in range(1, len(segments)):
        seg, before = segments[k], folders[k - 1]
        summary = json.loads((folders[k] / "summary.json").read_text())
        lead = [tuple(p) for p in summary.get("lead_in_pairs", [])]
        if not lead:
            raise InputError(f"{seg.describe()}: its {seg.lead_in_frames}-frame lead-in "
                             "completed no pair (the belt moved less than a baseline over it), "
                             "so its first pairs may differ from the whole clip's: raise "
                             "--segment-overlap-frames")
        left, right = lead[-1]
        made = {int(r["left_frame"]): int(r["right_frame"]) for r in read_rows(before /
                                                                             "pairs.csv")}
        if made.get(left) != right:
            other = made.get(left)
            said = "no pair" if other is None else f"the pair {left}-{other}"
            raise InputError(f"{seg.describe()}: its lead-in ends with the pair {left}-{right} "
                             f"where the segment before made {said}, so the pairs after the "
                             f"seam at frame {seg.start_frame} may differ from the whole "
                             "clip's: raise --segment-overlap-frames")


# --------------------------------------------------------------------------- pooling
@dataclass
class RetrackedPair:
    """One pair of a segmented clip, numbered in the clip.

    Attributes:
        pair: its index in the clip (in left-frame order).
        folder: the segment run it is in.
        local_pair: its index there.
        left_frame: its later frame.
        status: its status in ``pairs.csv``.
        ids: the segment run's track id -> the clip's.
        whole: the clip's track ids seen whole in this pair.
        objects: its record's objects (``pairs/<pair>.json``), track ids the clip's.
    """

    pair: int
    folder: Path
    local_pair: int
    left_frame: int
    status: str
    ids: dict[int, int]
    whole: set[int]
    objects: list[dict[str, Any]]


def retrack(folders: list[Path], segments: list[Segment]) -> list[RetrackedPair]:
    """The pairs of a segmented clip with the track ids of a run over the whole clip.

    Args:
        folders: the finished segment runs, in order.
        segments: their plan.

    Returns:
        Every pair, in order.
    """
    from motionstereo.reconstruct.measure import labels_cut_by_view
    from motionstereo.segment.tracking import InstanceTracker
    from motionstereo.stereo.result import unmeasured_parts

    positions = np.cumsum(clip_travel_px(folders, segments))  # the odometry's sum
    tracker = InstanceTracker()  # as pipeline.run makes it
    out: list[RetrackedPair] = []
    last_position: float | None = None
    for folder in folders:
        in_view = load_grid(folder).in_view()
        for row in read_rows(folder / "pairs.csv"):
            local, left = int(row["pair"]), int(row["left_frame"])
            name = f"{local:06d}"
            path = folder / "foreground" / f"{name}.png"
            labels = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if labels is None:
                raise InputError("missing or unreadable foreground labels", path)
            position = float(positions[left])
            shift = 0.0 if last_position is None else position - last_position
            last_position = position
            new, _ = tracker.update(labels > 0, travel_px=shift)
            ids: dict[int, int] = {}
            for lid in np.unique(labels[labels > 0]):
                values, counts = np.unique(new[labels == lid], return_counts=True)
                ids[int(lid)] = int(values[np.argmax(counts)])
            record = json.loads((folder / "pairs" / f"{name}.json").read_text())
            validity = read_validity(folder, local, labels.shape)
            seen = np.ones(labels.shape, bool) if validity is None else \
                ~unmeasured_parts(validity)
            border = labels_cut_by_view(labels.astype(np.int64), in_view & seen)
            objects = []
            for obj in record.get("objects", []):
                obj = dict(obj)
                obj["track_id"] = ids.get(int(obj["track_id"]), int(obj["track_id"]))
                objects.append(obj)
            whole = {ids[lid] for lid in ids if lid not in border}
            out.append(RetrackedPair(len(out), folder, local, left, row.get("status", ""),
                                     ids, whole, objects))
    return out


def clip_travel_px(folders: list[Path], segments: list[Segment]) -> np.ndarray:
    """Belt travel into every frame of the clip (``frames.csv``'s ``travel_px``), each frame
    from the segment that owns it."""
    values: dict[int, float] = {}
    for folder, seg in zip(folders, segments, strict=True):
        for row in read_rows(folder / "frames.csv"):
            frame = int(row["frame"])
            owned = frame >= seg.start_frame and (seg.stop_frame is None
                                                  or frame < seg.stop_frame)
            if owned:
                values[frame] = float(row["travel_px"])
    n = max(values) + 1 if values else 0
    travel = np.zeros(n, np.float64)
    for frame, value in values.items():
        travel[frame] = value
    return travel


def track_rows(pairs: list[RetrackedPair]) -> list[dict[str, Any]]:
    """The clip's tracks from its re-tracked pairs, as the models stage counts them (pairs
    with status ok; medians and spreads over the pairs that see a track whole), without the
    model columns."""
    from motionstereo.reconstruct.measure import track_feet, tracks_off_belt
    from motionstereo.reconstruct.model_files import TRACK_COLUMNS

    seen = [{"objects": p.objects} for p in pairs if p.status == "ok"]
    off_belt, feet = tracks_off_belt(seen), track_feet(seen)
    measures = {"length_mm": "length_iqr_mm", "width_mm": "width_iqr_mm",
                "max_height_mm": "max_height_iqr_mm", "volume_mm3": "volume_iqr_mm3"}
    frames: dict[int, list[int]] = {}
    whole: dict[int, list[dict[str, Any]]] = {}
    for p in pairs:
        if p.status != "ok":
            continue
        for obj in p.objects:
            tid = int(obj["track_id"])
            frames.setdefault(tid, []).append(p.left_frame)
            if tid in p.whole and tid not in off_belt:
                whole.setdefault(tid, []).append(obj)
    rows = []
    for tid in sorted(frames):
        row: dict[str, Any] = dict.fromkeys(TRACK_COLUMNS)
        views = whole.get(tid, [])
        row.update(track_id=tid, pairs=len(frames[tid]), first_frame=min(frames[tid]),
                   last_frame=max(frames[tid]), whole_views=len(views), model_points=0,
                   foot_height_mm=float(np.median(feet[tid])) if tid in feet else None,
                   resting_on_belt=tid not in off_belt)
        for key, iqr_key in measures.items():
            values = np.array([float(o[key]) for o in views])
            if len(values):
                q1, q3 = np.percentile(values, [25, 75])
                row[key], row[iqr_key] = float(np.median(values)), float(q3 - q1)
        rows.append(row)
    return rows


def read_rows(path: Path) -> list[dict[str, str]]:
    """A CSV's rows as text."""
    try:
        with open(path, newline="") as fh:
            return list(csv.DictReader(fh))
    except OSError as exc:
        raise InputError(f"unreadable table ({exc.strerror or exc})", path) from exc


# --------------------------------------------------------------------------- fused models
#: the segmented clip's pairs as one run folder: ``<clip>/whole/``
WHOLE_DIR = "whole"
#: what ``whole/`` was made from (the segments' summaries and pair tables)
_MERGED_FILE = "merged.json"
#: a run folder's per-pair product folders that ``whole/`` links (foreground and pairs are
#: rewritten with the clip's track ids and pair numbers)
_SKIP_DIRS = {"models", "views", "pairs", "foreground"}


def merge_segments(clip_folder: Path, folders: list[Path], segments: list[Segment],
                   pairs: list[RetrackedPair] | None = None) -> Path:
    """``<clip>/whole/``: the segments' pairs as one run over the whole clip.

    Pairs numbered through the clip, their records and foreground labels with the clip's
    track ids (:func:`retrack`), their other products linked (hard links: no copy), and one
    ``frames.csv`` whose belt positions continue across the seams (each segment's positions
    shifted to the one before at the last frame both read). The models stage
    (:func:`~motionstereo.reconstruct.model_files.build_object_models`) then runs on it as on
    any run: a track that crosses a seam is one track with one fused model. Made again only
    when a segment's run changed (``whole/merged.json``).

    Args:
        clip_folder: the clip's folder under the batch root.
        folders: the finished segment runs, in order.
        segments: their plan.
        pairs: :func:`retrack`'s pairs (made here when not given).

    Returns:
        The ``whole/`` folder (its ``summary.json`` says ``pairs_complete``; the models stage
        marks it complete).
    """
    whole = clip_folder / WHOLE_DIR
    digest = hashlib.sha256()
    for folder in folders:
        for name in ("summary.json", "pairs.csv", "frames.csv"):
            digest.update((folder / name).read_bytes())
    made_from = {"segments": [str(f.relative_to(clip_folder)) for f in folders],
                 "sha256": digest.hexdigest()}
    try:
        if json.loads((whole / _MERGED_FILE).read_text()) == made_from:
            return whole  # the models stage checks its own files
    except (OSError, ValueError):
        pass
    if pairs is None:
        pairs = retrack(folders, segments)
    shutil.rmtree(whole, ignore_errors=True)
    whole.mkdir(parents=True)
    for sub in ("pairs", "foreground"):
        (whole / sub).mkdir()
    _link(folders[0] / "grid.npz", whole / "grid.npz")
    header, frame_rows = _joined_frames(folders, segments)
    write_text_atomic(whole / "frames.csv", _csv_text(header, frame_rows))
    pair_rows, object_rows = [], []
    by_folder: dict[Path, dict[int, RetrackedPair]] = {}
    for p in pairs:
        by_folder.setdefault(p.folder, {})[p.local_pair] = p
    for folder in folders:
        local_rows = {int(r["pair"]): r for r in read_rows(folder / "pairs.csv")}
        for local, p in sorted(by_folder.get(folder, {}).items()):
            pair_rows.append(dict(local_rows[local], pair=str(p.pair)))
            _write_whole_pair(whole, folder, local, p)
        for r in read_rows(folder / "objects.csv"):
            p = by_folder[folder][int(r["pair"])]
            object_rows.append(dict(r, pair=str(p.pair), track_id=str(
                p.ids.get(int(r["track_id"]), r["track_id"]))))
    for name, rows in (("pairs.csv", pair_rows), ("objects.csv", object_rows)):
        columns = _csv_header(folders[0] / name)
        write_text_atomic(whole / name, _csv_text(columns, rows))
    summary = _whole_summary(folders, segments, pairs=len(pair_rows), frames=len(frame_rows))
    write_json_atomic(whole / "summary.json", summary, indent=1)
    write_json_atomic(whole / _MERGED_FILE, made_from, indent=1)
    return whole


def _link(src: Path, dst: Path) -> None:
    """Hard-link ``src`` to ``dst`` (a copy across file systems)."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dst)
    except OSError:  # another file system
        shutil.copyfile(src, dst)


def _joined_frames(folders: list[Path], segments: list[Segment]
                   ) -> tuple[list[str], list[dict[str, str]]]:
    """The header and rows of the whole clip's ``frames.csv``: each frame from the segment
    that owns it, belt positions continued across the seams."""
    header: list[str] = []
    frame_rows: list[dict[str, str]] = []
    offset_mm = 0.0
    previous: dict[int, float] = {}
    for folder, seg in zip(folders, segments, strict=True):
        rows = read_rows(folder / "frames.csv")
        header = header or _csv_header(folder / "frames.csv")
        mine = {int(r["frame"]): float(r["position_mm"]) for r in rows}
        shared = seg.start_frame - 1
        if seg.index > 0:
            if shared not in mine or shared not in previous:
                raise InputError(f"{seg.describe()}: frame {shared} is not in both segments' "
                                 "frames.csv: its belt positions cannot be joined", folder)
            offset_mm = previous[shared] - mine[shared]
        previous = {f: p + offset_mm for f, p in mine.items()}
        for r in rows:
            frame = int(r["frame"])
            if frame >= seg.start_frame and (seg.stop_frame is None or frame < seg.stop_frame):
                frame_rows.append(dict(r, position_mm=f"{previous[frame]:.4f}"))
    return header, frame_rows


def _write_whole_pair(whole: Path, folder: Path, local: int, p: RetrackedPair) -> None:
    """Pair ``local`` of the segment run ``folder`` as pair ``p.pair`` of ``whole/``: its
    record and labels with the clip's track ids, its other products linked."""
    name, new = f"{local:06d}", f"{p.pair:06d}"
    record = json.loads((folder / "pairs" / f"{name}.json").read_text())
    record.update(pair=p.pair, objects=p.objects)
    write_json_atomic(whole / "pairs" / f"{new}.json", record, indent=1)
    labels = cv2.imread(str(folder / "foreground" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
    if labels is None:
        raise InputError("missing or unreadable foreground labels",
                         folder / "foreground" / f"{name}.png")
    top = max(p.ids.values(), default=0)
    relabelled = np.zeros(labels.shape, np.uint16 if top > 255 else labels.dtype)
    for lid, tid in p.ids.items():
        relabelled[labels == lid] = tid
    write_image_atomic(whole / "foreground" / f"{new}.png", relabelled)
    for sub in folder.iterdir():
        if sub.is_dir() and sub.name not in _SKIP_DIRS:
            for src in sub.glob(f"{name}.*"):
                _link(src, whole / sub.name / f"{new}{src.suffix}")


def _whole_summary(folders: list[Path], segments: list[Segment], *, pairs: int, frames: int
                   ) -> dict[str, Any]:
    """``whole/summary.json``: the first segment's, with the clip's counts."""
    summary = json.loads((folders[0] / "summary.json").read_text())
    summaries = [json.loads((f / "summary.json").read_text()) for f in folders]
    summary.update(
        pairs=pairs, objects_found=sum(int(s.get("objects_found", 0)) for s in summaries),
        frames=frames, complete=False, pairs_complete=True, models="pending",
        segmented={"segments": [s.describe() for s in segments],
                   "note": "made by motionstereo batch from the segment runs in "
                           "../segments/: pairs and track ids of the whole clip"})
    for key in ("lead_in_pairs", "start_frame", "stop_frame"):
        summary.pop(key, None)
    return summary


def _csv_header(path: Path) -> list[str]:
    with open(path, newline="") as fh:
        return next(csv.reader(fh), [])


def _csv_text(columns: list[str], rows: list[dict[str, str]]) -> str:
    fh = io.StringIO(newline="")
    w = csv.DictWriter(fh, columns, restval="", extrasaction="ignore")
    w.writeheader()
    w.writerows(rows)
    return fh.getvalue()
