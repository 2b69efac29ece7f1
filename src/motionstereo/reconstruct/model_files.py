"""The ``models`` stage: one fused 3D model, track measurements and new views per object.

Reads a finished monocular run (``OUT``) and writes::

    models/<track>.ply         fused model, float32 xyz mm in the object frame, colour,
                               confidence (see :mod:`motionstereo.reconstruct.models`)
    views/<track>/<view>.png   RGBA renderings of the model (transparent background)
    tracks.csv, tracks.json    per object: the per-pair measurements' median and IQR over
                               the pairs where the object is wholly in view, the model's,
                               and ``merged_pairs``: its pairs whose heights hold two or more
                               tops (objects touching, read as one; 0: none, "": a run made
                               before they were counted)
    models/manifest.json       settings, the run it was made from and the size and CRC-32
                               of every file above; a rerun with the same settings on the
                               same run skips the work when those files are intact
    summary.json               (the run's) "models": "pending" and "complete": false while
                               this stage works, "done" and true once its files are written

Memory stays bounded on long runs: a track's observations are held only until its last pair.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import logging
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from motionstereo.errors import InputError
from motionstereo.io.atomic import (
    size_and_crc32,
    write_image_atomic,
    write_json_atomic,
    write_text_atomic,
)
from motionstereo.io.lock import output_lock
from motionstereo.io.ply import write_ply
from motionstereo.io.product_list import MODELS_NEED, require_products
from motionstereo.io.products import load_grid, read_validity
from motionstereo.log import ProgressReporter
from motionstereo.reconstruct.measure import (
    labels_cut_by_view,
    track_feet,
    tracks_off_belt,
    unsupported_points,
)
from motionstereo.reconstruct.models import (
    ObjectModel,
    Observation,
    fuse_observations,
    measure_model,
)
from motionstereo.reconstruct.render import orbit_views, render_points
from motionstereo.segment.colour_edges import object_outlines
from motionstereo.stereo.result import FILLED, without_counterpart

_log = logging.getLogger(__name__)

TRACK_COLUMNS = [
    "track_id", "pairs", "first_frame", "last_frame", "whole_views", "length_mm",
    "length_iqr_mm", "width_mm", "width_iqr_mm", "max_height_mm", "max_height_iqr_mm",
    "volume_mm3", "volume_iqr_mm3", "model_points", "model_length_mm", "model_width_mm",
    "model_height_mm", "model_volume_mm3", "merged_pairs", "foot_height_mm",
    "resting_on_belt",
]
#: per-pair measurement -> the column of its spread over the track's whole views
_MEASURES = {"length_mm": "length_iqr_mm", "width_mm": "width_iqr_mm",
             "max_height_mm": "max_height_iqr_mm", "volume_mm3": "volume_iqr_mm3"}


def build_object_models(
    out_dir: str | Path,
    *,
    voxel_mm: float = 1.0,
    min_views: int = 3,
    support_mm: float = 4.0,
    min_height_mm: float = 2.0,
    measured_only: bool = True,
    min_points: int = 200,
    render: bool = True,
    azimuths_deg: tuple[float, ...] = (0, 45, 90, 135, 180, 225, 270, 315),
    elevations_deg: tuple[float, ...] = (45.0, 70.0),
    view_size_px: int = 320,
    force: bool = False,
    progress: Callable[[str, int, int | None], None] | None = None,
) -> dict[str, Any]:
    """Fuse, measure and render every tracked object of a finished monocular run.

    The run's folder is locked meanwhile (:func:`~motionstereo.io.lock.output_lock`): a run
    or another models stage writing there is refused, naming it. The run's ``summary.json``
    says ``"complete": false`` (``"models": "pending"``) while the models are made and is
    rewritten last of all, complete; a run whose pairs are finished but whose models stage
    was stopped (``"pairs_complete": true``) is accepted and finished.

    Args:
        out_dir: the run's output folder.
        voxel_mm: fusion voxel, mm.
        min_views: pairs that must confirm a point (see :func:`fuse_observations`).
        support_mm: the radius within which another pair's point confirms a point, mm.
        min_height_mm: lower points are belt.
        measured_only: leave out pixels the matcher filled by interpolation.
        min_points: tracks whose model has fewer points get no model file (noise, slivers).
        render: write the views.
        azimuths_deg, elevations_deg: the views' directions (see :func:`orbit_views`).
        view_size_px: width and height of each view.
        force: redo the work even when ``models/manifest.json`` says it is done.
        progress: ``progress("models", done_pairs, total_pairs)`` after each pair. None: a
            :class:`~motionstereo.log.ProgressReporter`, whose lines are INFO records of
            ``motionstereo.progress`` (shown where logging is configured).

    Returns:
        ``{"tracks": [...], "skipped": bool, ...}``, also written to ``tracks.json``.
    """
    out = Path(out_dir)
    if not out.is_dir():
        raise InputError("run folder not found", out)
    if (out / "summary.json").is_file():  # (no summary: the stage below says what is wrong)
        require_products(out, MODELS_NEED, stage="the models stage")
    # no callback: progress as log records (shown where logging is configured)
    with output_lock(out, command="models"), ProgressReporter("models") as own:
        return _build_object_models(
            out, voxel_mm=voxel_mm, min_views=min_views, support_mm=support_mm,
            min_height_mm=min_height_mm, measured_only=measured_only, min_points=min_points,
            render=render, azimuths_deg=azimuths_deg, elevations_deg=elevations_deg,
            view_size_px=view_size_px, force=force, progress=progress or own)


def _build_object_models(
    out: Path, *, voxel_mm: float, min_views: int, support_mm: float, min_height_mm: float,
    measured_only: bool, min_points: int, render: bool, azimuths_deg: tuple[float, ...],
    elevations_deg: tuple[float, ...], view_size_px: int, force: bool,
    progress: Callable[[str, int, int | None], None] | None,
) -> dict[str, Any]:
    """:func:`build_object_models` with the folder locked."""
    # settings are checked before anything of an earlier result is removed
    for name, value, ok, rule in (("voxel_mm", voxel_mm, voxel_mm > 0, "> 0"),
                                  ("support_mm", support_mm, support_mm > 0, "> 0"),
                                  ("min_views", min_views, min_views >= 1, ">= 1"),
                                  ("view_size_px", view_size_px, view_size_px >= 8, ">= 8")):
        if not ok:
            raise InputError(f"{name} must be {rule}, got {value}")
    if render:
        orbit_views(distance_mm=1.0, azimuths_deg=azimuths_deg, elevations_deg=elevations_deg,
                    size=(view_size_px, view_size_px))
    settings = {"voxel_mm": voxel_mm, "min_views": min_views, "support_mm": support_mm,
                "min_height_mm": min_height_mm,
                "measured_only": measured_only, "min_points": min_points, "render": render,
                "azimuths_deg": list(azimuths_deg), "elevations_deg": list(elevations_deg),
                "view_size_px": view_size_px}
    records, positions, grid, margin_px = _read_run(out)
    in_view = grid.in_view()
    notes = []
    if margin_px is None:
        margin_px = 0
        notes.append("this run was made before its segmentation margin was recorded: the "
                     "models take the margin's belt pixels as object, and its objects.csv "
                     "was measured the old way; rerun `motionstereo run` on it")
    identity = {"run": _run_identity(out), "settings": settings}
    manifest = out / "models" / "manifest.json"
    if not force and manifest.is_file() and (out / "tracks.json").is_file():
        damaged = _models_damaged(out, manifest, identity)
        if damaged is None:
            result = json.loads((out / "tracks.json").read_text())
            result["skipped"] = True
            _set_summary(out, models="done", complete=True)
            return result
        if damaged:
            _log.info("note: %s; redoing the models", damaged)
    _clear_models(out, manifest)
    ending = _tracks_ending(records)  # a track is fused after its last pair, then freed
    pending: dict[int, list[Observation]] = {}
    whole: dict[int, list[dict[str, Any]]] = {}
    frames: dict[int, list[int]] = {}
    merged: dict[int, int | None] = {}  # track -> its pairs with two or more tops
    off_belt, feet = tracks_off_belt(records), track_feet(records)
    tracks = []
    for done_pairs, rec in enumerate(records, start=1):
        pair, left = int(rec["pair"]), int(rec["left_frame"])
        if left not in positions:
            raise InputError(f"frames.csv has no belt position for frame {left}", out)
        arrays = _read_pair(out, pair, grid, measured_only)
        labels = arrays["labels"]
        border = labels_cut_by_view(labels, in_view & arrays["seen_in_both"])
        # the objects' own outlines, exactly as measured (pipeline.writer): from every
        # height written, filled ones too, whatever ``measured_only`` keeps for the points
        cores = object_outlines(labels, int(rec.get("margin_px", margin_px)), arrays["rgb"],
                                arrays["height_mm"])
        for obj in rec["objects"]:
            tid = int(obj["track_id"])
            frames.setdefault(tid, []).append(left)
            merged[tid] = (None if "peaks" not in obj or merged.get(tid, 0) is None
                           else merged.get(tid, 0) + (int(obj["peaks"]) >= 2))
            if tid not in border and tid not in off_belt:  # a scaled copy's sizes: not whole
                whole.setdefault(tid, []).append(obj)
            sel = (cores == tid) & arrays["valid"]
            sel[sel] = ~_floating(sel, cores, arrays, grid, in_view)
            pending.setdefault(tid, []).append(Observation(
                pair, arrays["xyz"][sel], arrays["rgb"][sel], arrays["confidence"][sel],
                positions[left]))
        for tid in [t for t in ending.get(pair, []) if t in pending]:
            model = fuse_observations(tid, pending.pop(tid), voxel_mm=voxel_mm,
                                      min_views=min_views, support_mm=support_mm,
                                      min_height_mm=min_height_mm)
            tracks.append(_finish_track(out, model, whole.get(tid, []), frames[tid],
                                        min_points=min_points, render=render,
                                        azimuths_deg=azimuths_deg,
                                        elevations_deg=elevations_deg,
                                        view_size_px=view_size_px))
            tracks[-1]["merged_pairs"] = merged[tid]
            tracks[-1]["foot_height_mm"] = (float(np.median(feet[tid])) if tid in feet
                                            else None)
            tracks[-1]["resting_on_belt"] = tid not in off_belt
            _log.debug("track %d: %d pair(s), %d model point(s)", tid, tracks[-1]["pairs"],
                       tracks[-1]["model_points"])
        if progress is not None:
            progress("models", done_pairs, len(records))
    tracks.sort(key=lambda t: t["track_id"])
    _write_tracks_csv(out / "tracks.csv", tracks)
    result = {"tracks": tracks, "settings": settings, "skipped": False, "notes": notes}
    write_json_atomic(out / "tracks.json", result, indent=1)
    files = sorted([*(out / "models").glob("*.ply"), *(out / "views").rglob("*.png"),
                    out / "tracks.csv", out / "tracks.json"])
    write_json_atomic(manifest, {**identity, "files": {
        str(f.relative_to(out)): size_and_crc32(f) for f in files if f.is_file()}})
    _set_summary(out, models="done", complete=True)  # last of all: the run is finished
    return result


def _clear_models(out: Path, manifest: Path) -> None:
    """Mark the run unfinished and remove an earlier models stage's files (a run stopped
    from here on must not look finished with its models; a redo may find other tracks)."""
    _set_summary(out, models="pending", complete=False)
    if manifest.exists():
        manifest.unlink()  # an interrupted redo must not look finished
    for stale in (out / "models").glob("*.ply"):
        stale.unlink()
    shutil.rmtree(out / "views", ignore_errors=True)
    (out / "models").mkdir(exist_ok=True)


def _tracks_ending(records: list[dict[str, Any]]) -> dict[int, list[int]]:
    """The tracks whose last pair each pair is: ``{pair: [track id, ...]}``."""
    last_pair = {}
    for rec in records:
        for obj in rec["objects"]:
            last_pair[int(obj["track_id"])] = int(rec["pair"])
    ending: dict[int, list[int]] = {}
    for tid, pair in last_pair.items():
        ending.setdefault(pair, []).append(tid)
    return ending


def _models_damaged(out: Path, manifest: Path, identity: dict[str, Any]) -> str | None:
    """None when ``manifest`` says models were made with ``identity`` and every file it
    lists is as written (size and CRC-32); else why not ("" when they are simply another
    run's or other settings')."""
    try:
        recorded = json.loads(manifest.read_text())
    except (OSError, ValueError):
        return "models/manifest.json is unreadable"
    if not isinstance(recorded, dict) or {k: recorded.get(k) for k in identity} != identity:
        return ""
    files = recorded.get("files")
    if not isinstance(files, dict):
        return "models/manifest.json lists no files (made by an older version)"
    for rel, expected in files.items():
        path = out / rel
        if not path.is_file():
            return f"{rel} is missing"
        if size_and_crc32(path) != expected:
            return f"{rel} changed since it was written"
    return None


def _set_summary(out: Path, **fields: Any) -> None:
    """Set ``fields`` in the run's ``summary.json`` (atomically), where they differ."""
    path = out / "summary.json"
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"unreadable summary: {exc}", path) from exc
    if isinstance(summary, dict) and any(summary.get(k) != v for k, v in fields.items()):
        write_json_atomic(path, {**summary, **fields}, indent=1)


def _read_run(out: Path) -> tuple[list[dict[str, Any]], dict[int, float], Any, int | None]:
    """Pair records (status ok, in order), belt position per frame, the output grid, and the
    segmenter's margin (None for runs written before it was recorded)."""
    summary_path = out / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    if not (summary.get("complete") or summary.get("pairs_complete")):
        raise InputError("the run is incomplete (summary.json missing or not complete)", out)
    frames_csv = out / "frames.csv"
    if not frames_csv.is_file():
        raise InputError("no frames.csv: object models need the belt position of every frame "
                         "(a monocular run)", out)
    positions = {}
    with open(frames_csv, newline="") as fh:
        for row in csv.DictReader(fh):
            try:
                positions[int(row["frame"])] = float(row["position_mm"])
            except (KeyError, ValueError) as exc:
                raise InputError(f"bad row {row}: {exc}", frames_csv) from exc
    records = []
    for path in sorted((out / "pairs").glob("*.json")):
        rec = json.loads(path.read_text())
        if rec.get("status") == "ok":
            records.append(rec)
    margin = summary.get("segmentation_margin_px")
    return records, positions, load_grid(out), None if margin is None else int(margin)


def _run_identity(out: Path) -> str:
    """What the models are made from: the run's summary (less the models stage's own
    state, which it sets), frames and pairs."""
    h = hashlib.sha256()
    for name in ("summary.json", "frames.csv", "pairs.csv"):
        path = out / name
        if not path.is_file():
            continue
        data = path.read_bytes()
        if name == "summary.json":
            try:
                summary = json.loads(data)
                for key in ("models", "complete"):  # set by the models stage itself
                    summary.pop(key, None)
                data = json.dumps(summary, sort_keys=True).encode()
            except ValueError:
                pass
        h.update(data)
    return h.hexdigest()


def _floating(sel: np.ndarray, cores: np.ndarray, arrays: dict[str, np.ndarray], grid: Any,
              in_view: np.ndarray) -> np.ndarray:
    """Which of an object's points ``sel`` (bool image) float over belt the camera sees
    (:func:`~motionstereo.reconstruct.measure.unsupported_points`: mismatches, such as a
    plain belt's unpainted rim given a top's height), on a top-down grid (rays whose depth
    does not depend on the pixel); none on another grid."""
    rays = np.asarray(grid.pixel_to_ray, dtype=np.float64)
    rows, cols = np.nonzero(sel)
    if not np.allclose(rays[2, :2], 0.0, atol=1e-12 * abs(rays[2, 2])) or rows.size == 0:
        return np.zeros(rows.size, bool)
    return unsupported_points(np.stack([rows, cols], axis=1), arrays["xyz"][rows, cols, 2],
                              cores, grid.principal_point_px, grid.belt_distance_mm,
                              in_view & arrays["seen_in_both"])


def _read_pair(out: Path, pair: int, grid: Any, measured_only: bool) -> dict[str, np.ndarray]:
    name = f"{pair:06d}"
    height = np.load(out / "height_mm" / f"{name}.npy")
    images = {}
    for sub, flag in (("foreground", cv2.IMREAD_UNCHANGED), ("colour", cv2.IMREAD_COLOR),
                      ("confidence", cv2.IMREAD_UNCHANGED)):
        path = out / sub / f"{name}.png"
        img = cv2.imread(str(path), flag)
        if img is None or img.shape[:2] != height.shape:
            raise InputError(f"unreadable image or not {height.shape[1]}x{height.shape[0]}", path)
        images[sub] = img
    valid = np.isfinite(height)
    seen = np.ones(height.shape, bool)
    validity = read_validity(out, pair, height.shape)  # None: the run wrote no validity maps
    if validity is not None:
        if measured_only:
            valid &= (validity & int(FILLED)) == 0  # not filled by interpolation
        seen = ~without_counterpart(validity)
    return {"labels": images["foreground"].astype(np.int64), "valid": valid, "height_mm": height,
            "seen_in_both": seen,
            "xyz": grid.xyz_belt_mm(np.nan_to_num(height)),
            "rgb": images["colour"][..., ::-1], "confidence": images["confidence"] / 255.0}


def _finish_track(out: Path, model: ObjectModel, whole_views: list[dict[str, Any]],
                  frames: list[int], *, min_points: int, render: bool,
                  azimuths_deg: tuple[float, ...], elevations_deg: tuple[float, ...],
                  view_size_px: int) -> dict[str, Any]:
    row: dict[str, Any] = {"track_id": model.track_id, "pairs": len(model.pairs),
                           "first_frame": min(frames), "last_frame": max(frames),
                           "whole_views": len(whole_views)}
    for key, iqr_key in _MEASURES.items():
        values = np.array([float(o[key]) for o in whole_views])
        if len(values):
            q1, q3 = np.percentile(values, [25, 75])
            row[key], row[iqr_key] = float(np.median(values)), float(q3 - q1)
        else:
            row[key] = row[iqr_key] = None
    size = measure_model(model) if len(model) >= min_points else None
    row["model_points"] = len(model) if size else 0
    row["model_length_mm"] = size.length_mm if size else None
    row["model_width_mm"] = size.width_mm if size else None
    row["model_height_mm"] = size.height_mm if size else None
    row["model_volume_mm3"] = size.volume_mm3 if size else None
    row["origin_belt_mm"] = model.origin_belt_mm.tolist()
    row["model"] = None
    row["views"] = []
    if size is None:
        return row
    name = f"{model.track_id:06d}"
    write_ply(out / "models" / f"{name}.ply", model.xyz_mm, model.colour_rgb, model.confidence)
    row["model"] = f"models/{name}.ply"
    if render:
        target = np.array([0.0, 0.0, 0.5 * size.height_mm])
        radius = float(np.max(np.linalg.norm(model.xyz_mm - target, axis=1)))
        focal = 0.8 * view_size_px  # a field of view of about 64 degrees
        # the bounding sphere fills 95 % of the half-width from every direction
        half_angle = np.arctan(0.95 * 0.5 * view_size_px / focal)
        distance = radius / np.sin(half_angle)
        view_dir = out / "views" / name
        view_dir.mkdir(parents=True, exist_ok=True)
        for view in orbit_views(distance_mm=distance, azimuths_deg=azimuths_deg,
                                elevations_deg=elevations_deg, target_mm=target,
                                focal_px=focal, size=(view_size_px, view_size_px)):
            image = render_points(model.xyz_mm, model.colour_rgb, view,
                                  point_radius_mm=0.75 * model.voxel_mm)
            path = view_dir / f"{view.name}.png"
            bgra = image.rgba[..., [2, 1, 0, 3]]
            write_image_atomic(path, bgra)
            row["views"].append(f"views/{name}/{view.name}.png")
    return row


def _write_tracks_csv(path: Path, tracks: list[dict[str, Any]]) -> None:
    fh = io.StringIO(newline="")
    w = csv.writer(fh)
    w.writerow(TRACK_COLUMNS)
    for t in tracks:
        w.writerow(["" if t[c] is None else (round(t[c], 3) if isinstance(t[c], float)
                                              else t[c]) for c in TRACK_COLUMNS])
    write_text_atomic(path, fh.getvalue())
