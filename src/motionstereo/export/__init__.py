"""A finished run's detections and objects in other tools' formats (``motionstereo export``).

- :func:`export_viame_csv`: the VIAME / DIVE detection CSV (fisheries review tools): one row
  per object per pair, the track id as the detection id, the box (and outline polygon) in
  the camera's own image pixels, the length in mm, species ``object``.
- :func:`export_coco`: COCO detection JSON: the images are the run's left aligned frames
  (``colour/<pair>.png``), one annotation per object per pair with its box, area and mask
  (uncompressed RLE) from ``foreground/<pair>.png``, and the measurements (``length_mm``,
  ``width_mm``, ``height_mm``, ``volume_ml``, ``track_id``...).
- :func:`export_ply_objects`: one PLY per object: each track's fused model when ``motionstereo
  models`` ran on this run, else each object of each pair cut from the pair's cloud.

Every number comes from the run's own files: the measurements from ``objects.csv``, the
outlines from ``foreground/<pair>.png`` (less the segmenter's safety margin, as the
measurements take them), the camera pixels from ``grid.npz``'s maps. A run that did not
finish, or lacks a product a format needs, is an :class:`~motionstereo.errors.InputError`
that names what is missing and how to make it.

Coordinates: image ``(x, y)`` with the origin at the top-left *corner* of the top-left pixel
(the convention of VIAME, DIVE and COCO; a pixel ``(u, v)`` of the run, centre at integers,
spans ``[u, u + 1] x [v, v + 1]``).
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from motionstereo import __version__
from motionstereo.api import Reconstruction
from motionstereo.errors import InputError
from motionstereo.io.atomic import write_bytes_atomic, write_json_atomic, write_text_atomic
from motionstereo.io.ply import read_ply, write_ply
from motionstereo.io.product_list import PRODUCTS, products_written, require_products
from motionstereo.io.products import load_grid
from motionstereo.video.source import ImageFolderSource

__all__ = ["FORMATS", "export_coco", "export_ply_objects", "export_run", "export_viame_csv"]

#: format -> default output, relative to the run folder
FORMATS: dict[str, str] = {"viame-csv": "export/viame.csv", "coco": "export/coco.json",
                           "ply-objects": "export/ply-objects"}
#: which image the VIAME boxes are in: the camera's frames, or the run's aligned frames
IMAGES = ("camera", "aligned")
#: the DIVE/VIAME header row (DIVE writes these cells; its reader skips rows starting '#')
VIAME_HEADER = ["# 1: Detection or Track-id", "2: Video or Image Identifier",
                "3: Unique Frame Identifier", "4-7: Img-bbox(TL_x", "TL_y", "BR_x", "BR_y)",
                "8: Detection or Length Confidence", "9: Target Length (0 or -1 if invalid)",
                "10-11+: Repeated Species", "Confidence Pairs or Attributes"]
SPECIES = "object"


def export_run(out: str | Path, fmt: str, output: str | Path | None = None, *,
               image: str = "camera") -> Path:
    """Export a finished run in ``fmt`` (one of :data:`FORMATS`).

    Args:
        out: the run folder.
        fmt: ``"viame-csv"``, ``"coco"`` or ``"ply-objects"``.
        output: the file (a folder for ``ply-objects``); default ``OUT/`` + :data:`FORMATS`.
        image: ``viame-csv`` only: ``"camera"`` or ``"aligned"`` (see
            :func:`export_viame_csv`).

    Returns:
        What was written (the folder for ``ply-objects``).

    Raises:
        InputError: an unknown format, an unfinished run, or a missing product.
    """
    if fmt not in FORMATS:
        raise InputError(f"unknown export format {fmt!r}; the formats are "
                         f"{', '.join(FORMATS)}")
    if fmt == "viame-csv":
        return export_viame_csv(out, output, image=image)
    if image != "camera":
        raise InputError(f"--image is for viame-csv; {fmt} has its own frames")
    if fmt == "coco":
        return export_coco(out, output)
    return export_ply_objects(out, output)["folder"]


# ---------------------------------------------------------------------------------- VIAME
def export_viame_csv(out: str | Path, path: str | Path | None = None, *,
                     image: str = "camera") -> Path:
    """Write the run's detections as a VIAME / DIVE CSV.

    One row per object per pair (``objects.csv``): ``1`` the track id (a binocular run, whose
    labels are per pair: a detection number, the label in ``(atr) pair_label``), ``2`` the image,
    ``3`` its frame number, ``4-7`` the box ``TL_x, TL_y, BR_x, BR_y`` (px), ``8`` the
    detection confidence (1), ``9`` the length in mm (``-1`` when the object is not wholly in
    view: its length is cut short, and stays in ``(atr) measured_length_mm``), ``10-11``
    ``object, 1``, then the attributes ``(atr) pair``, ``width_mm``, ``max_height_mm``,
    ``volume_ml``, ``whole_in_view``, ``measured_length_mm`` and the outline
    ``(poly) x1 y1 x2 y2 ...``. The comment rows say which images the boxes refer to.

    Args:
        out: the run folder.
        path: the CSV (default ``OUT/export/viame.csv``).
        image: ``"camera"`` (default): boxes in the camera's own frames (raw, distorted image
            pixels, mapped back through ``grid.npz``), column 2 the image file (an image
            folder) or the frame's recorded time ``HH:MM:SS.ffffff`` (a video), column 3
            the clip's frame number (the pair's left frame). ``"aligned"``: boxes in the
            run's left aligned frames ``colour/<pair>.png`` (column 2 their names, column 3
            their position in name order: load the ``colour`` folder as an image sequence).

    Returns:
        The CSV written.

    Raises:
        InputError: an unfinished run, a bad ``image``, or a missing product.
    """
    if image not in IMAGES:
        raise InputError(f"image must be one of {', '.join(IMAGES)}, got {image!r}")
    run = _Run(out)
    run.need(("foreground",) if image == "camera" else ("foreground", "colour"), "viame-csv")
    path = Path(path) if path is not None else run.out / FORMATS["viame-csv"]
    camera = image == "camera"
    frames = run.camera_frames() if camera else None
    fps = run.fps()
    fh = io.StringIO(newline="")
    w = csv.writer(fh, lineterminator="\n")
    w.writerow(VIAME_HEADER)
    w.writerow(["# metadata", *([f"fps: {fps:.6g}"] if fps else []),
                f'exported_by: "motionstereo {_version()}"', f"run: {run.out}"])
    if camera:
        assert frames is not None
        w.writerow([f"# motionstereo: boxes and (poly) outlines in pixels of the camera's own "
                    f"frames of {frames.source} (raw image, lens distortion included; origin "
                    "the top-left corner of the image); column 3 = the clip's frame number "
                    f"(the pair's left frame); column 2 = {frames.kind}; length (column 9) in "
                    "mm, -1 where the object is not wholly in view"])
    else:
        w.writerow(["# motionstereo: boxes and (poly) outlines in pixels of the run's left "
                    "aligned frames colour/<pair>.png (the belt seen from above; origin the "
                    "top-left corner); column 3 = the frame's position in name order; length "
                    "(column 9) in mm, -1 where the object is not wholly in view"])
    if not run.tracked:
        w.writerow(["# motionstereo: a binocular run does not track objects: column 1 numbers "
                    "the detections, (atr) pair_label is the object's label in its pair"])
    detections = 0
    for position, pair in enumerate(run.pairs):
        objects = run.objects_of(pair)
        if not objects:
            continue
        labels = run.labels(pair)
        record = run.records[pair]
        if camera:
            assert frames is not None
            frame = int(record["left_frame"])
            ident, number = frames.name(frame), frame
        else:
            ident, number = f"{pair:06d}.png", position
        for obj in objects:
            mask = run.mask(labels, pair, int(obj["track_id"]))
            if camera:
                box = run.camera_map.box(mask)
                outline = run.camera_map.points(_outline(mask))
            else:
                box = _aligned_box(mask)
                outline = _outline(mask) + 0.5
            whole = bool(obj["whole_in_view"])
            length = float(obj["length_mm"])
            w.writerow([
                int(obj["track_id"]) if run.tracked else detections + 1, ident, number,
                *(_num(v, 2) for v in box), 1.0,
                _num(length, 4) if whole and math.isfinite(length) else -1, SPECIES, 1.0,
                f"(atr) pair {pair}",
                *([] if run.tracked else [f"(atr) pair_label {int(obj['track_id'])}"]),
                f"(atr) width_mm {_num(obj['width_mm'], 4)}",
                f"(atr) max_height_mm {_num(obj['max_height_mm'], 4)}",
                f"(atr) volume_ml {_num(float(obj['volume_mm3']) / 1000.0, 4)}",
                f"(atr) whole_in_view {'true' if whole else 'false'}",
                f"(atr) measured_length_mm {_num(length, 4)}",
                "(poly) " + " ".join(f"{_num(x, 1)} {_num(y, 1)}" for x, y in outline),
            ])
            detections += 1
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, fh.getvalue())
    return path


# ----------------------------------------------------------------------------------- COCO
def export_coco(out: str | Path, path: str | Path | None = None) -> Path:
    """Write the run's objects as a COCO detection JSON.

    ``images``: one per pair, ``colour/<pair>.png`` (``file_name`` relative to the run
    folder), with ``pair``, ``left_frame`` and ``right_frame``. ``annotations``: one per
    object per pair: ``bbox`` ``[x, y, w, h]`` and ``area`` (pixels) of its mask in that
    image, ``segmentation`` the mask as uncompressed RLE (``{"size": [h, w], "counts":
    [...]}``, column-major, starting with a run of zeros), ``iscrowd`` 0, ``category_id`` 1
    (``object``); and the measurements of ``objects.csv``: ``length_mm``, ``width_mm``,
    ``height_mm`` (the maximum), ``mean_height_mm``, ``volume_ml``, ``footprint_area_mm2``,
    ``track_id`` (None for a binocular run, whose labels are per pair: ``pair_label``),
    ``pair_label``, ``whole_in_view``, and ``bbox_camera_px`` (``[x1, y1, x2, y2]`` in the
    camera's own frame, when ``grid.npz`` maps there).

    Args:
        out: the run folder.
        path: the JSON (default ``OUT/export/coco.json``).

    Returns:
        The JSON written.

    Raises:
        InputError: an unfinished run or a missing product.
    """
    run = _Run(out)
    run.need(("colour", "foreground"), "coco")
    path = Path(path) if path is not None else run.out / FORMATS["coco"]
    images, annotations = [], []
    for pair in run.pairs:
        colour = run.out / "colour" / f"{pair:06d}.png"
        if not colour.is_file():
            raise InputError(f"colour/{pair:06d}.png is missing: run `motionstereo run` into "
                             "this folder again with the same settings to remake the pair",
                             run.out)
        labels = run.labels(pair)
        record = run.records[pair]
        image_id = pair + 1
        images.append({"id": image_id, "file_name": f"colour/{pair:06d}.png",
                       "width": int(labels.shape[1]), "height": int(labels.shape[0]),
                       "pair": pair, "left_frame": int(record["left_frame"]),
                       "right_frame": int(record["right_frame"])})
        for obj in run.objects_of(pair):
            mask = run.mask(labels, pair, int(obj["track_id"]))
            x0, y0, x1, y1 = _aligned_box(mask)
            ann = {"id": len(annotations) + 1, "image_id": image_id, "category_id": 1,
                   "bbox": [x0, y0, x1 - x0, y1 - y0], "area": int(mask.sum()),
                   "segmentation": rle_encode(mask), "iscrowd": 0,
                   "track_id": int(obj["track_id"]) if run.tracked else None,
                   "pair_label": int(obj["track_id"]), "pair": pair,
                   "length_mm": float(obj["length_mm"]), "width_mm": float(obj["width_mm"]),
                   "height_mm": float(obj["max_height_mm"]),
                   "mean_height_mm": float(obj["mean_height_mm"]),
                   "volume_ml": float(obj["volume_mm3"]) / 1000.0,
                   "footprint_area_mm2": float(obj["footprint_area_mm2"]),
                   "whole_in_view": bool(obj["whole_in_view"])}
            if run.has_grid:
                ann["bbox_camera_px"] = [round(v, 2) for v in run.camera_map.box(mask)]
            annotations.append(ann)
    coco = {
        "info": {"description": f"motionstereo run {run.out}: objects on the belt, one "
                 "annotation per object per stereo pair", "version": _version(),
                 "contributor": "motionstereo export", "url": "",
                 "date_created": run.summary_time(),
                 "images": "the left aligned frames of the pairs (the belt seen from above); "
                 "file_name relative to the run folder"},
        "licenses": [],
        "images": images,
        "annotations": annotations,
        "categories": [{"id": 1, "name": SPECIES, "supercategory": SPECIES}],
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, coco, indent=1)
    return path


def rle_encode(mask: np.ndarray) -> dict[str, Any]:
    """COCO's uncompressed RLE of a bool mask: ``{"size": [h, w], "counts": [...]}``, runs
    in column-major order, the first a run of zeros (0 when the first pixel is set)."""
    m = np.asarray(mask, bool)
    flat = m.ravel(order="F").astype(np.int8)
    if flat.size == 0:
        return {"size": list(m.shape), "counts": []}
    change = np.flatnonzero(np.diff(flat)) + 1
    counts = np.diff(np.concatenate([[0], change, [flat.size]])).tolist()
    if flat[0]:
        counts = [0, *counts]
    return {"size": [int(m.shape[0]), int(m.shape[1])], "counts": [int(c) for c in counts]}


def rle_decode(rle: dict[str, Any]) -> np.ndarray:
    """The bool mask of :func:`rle_encode`'s RLE."""
    h, w = rle["size"]
    values = np.zeros(len(rle["counts"]), bool)
    values[1::2] = True
    flat = np.repeat(values, rle["counts"])
    if flat.size != h * w:
        raise InputError(f"RLE counts sum to {flat.size}, the mask has {h * w} pixels")
    return flat.reshape((h, w), order="F")


# ------------------------------------------------------------------------------------ PLY
def export_ply_objects(out: str | Path, folder: str | Path | None = None) -> dict[str, Any]:
    """Write one PLY per object.

    When ``motionstereo models`` ran on this run (its models are this run's), each track's
    fused model: ``track_<id>.ply``, float32 xyz in the object's own frame (origin on the
    belt below its footprint centre, mm), colour, confidence. Otherwise each object of each
    pair cut from the pair's cloud (``clouds/<pair>.ply``; any ``--clouds`` but ``none``):
    ``track_<id>_pair_<pair>.ply``, its points in the belt frame of the pair's left frame,
    a cloud point belonging to the object whose pixel in ``foreground/<pair>.png`` (its
    projection through ``grid.npz``) carries its track id. ``manifest.json`` in the folder
    lists the files, their source and frame. Earlier exports' ``track_*.ply`` there are
    replaced.

    Args:
        out: the run folder.
        folder: where to write (default ``OUT/export/ply-objects``).

    Returns:
        The manifest: ``{"folder", "source": "models" | "clouds", "files": [...], ...}``.

    Raises:
        InputError: an unfinished run, or neither current models nor clouds (how to make
            either is in the message).
    """
    run = _Run(out)
    dest = Path(folder) if folder is not None else run.out / FORMATS["ply-objects"]
    models_note = run.rec.models_missing()
    files: list[dict[str, Any]] = []
    skipped: list[dict[str, Any]] = []
    if models_note is None:
        source = "models"
        frame = "object frame: origin on the belt below the object's footprint centre, mm"
        planned = _planned_from_models(run, skipped)
    else:
        source = "clouds"
        frame = "belt frame of the pair's left frame: x along the travel, y across, z up, mm"
        planned = _planned_from_clouds(run, models_note, skipped)
    dest.mkdir(parents=True, exist_ok=True)
    for stale in dest.glob("track_*.ply"):
        stale.unlink()
    for name, data, tid, pair, extra in planned:
        if data is not None:
            write_bytes_atomic(dest / name, data)
            points = extra
        else:
            cloud, keep = extra
            write_ply(dest / name, cloud["xyz_mm"][keep], cloud["colour_rgb"][keep],
                      cloud["confidence"][keep])
            points = int(keep.sum())
        files.append({"file": name, "track_id": tid, **({} if pair is None else
                                                          {"pair": pair}), "points": points})
    manifest = {"folder": str(dest), "run": str(run.out), "source": source, "frame": frame,
                "units": "mm", "files": files, "skipped": skipped,
                **({} if models_note is None else {"why_not_models": models_note})}
    write_json_atomic(dest / "manifest.json", manifest, indent=1)
    return {**manifest, "folder": dest}


def _planned_from_models(run: _Run, skipped: list[dict[str, Any]]) -> list[tuple]:
    """The files of each track's fused model: (name, bytes, track id, None, points)."""
    tracks = _read_json(run.out / "tracks.json")
    rows = tracks.get("tracks", []) if isinstance(tracks, dict) else []
    planned = []
    for row in rows:
        if not row.get("model"):
            skipped.append({"track_id": row.get("track_id"),
                            "reason": "its model has too few points"})
            continue
        cloud = read_ply(run.out / row["model"])  # checks it before anything is replaced
        planned.append((f"track_{int(row['track_id']):06d}.ply",
                        (run.out / row["model"]).read_bytes(), int(row["track_id"]), None,
                        len(cloud["xyz_mm"])))
    return planned


def _planned_from_clouds(run: _Run, models_note: str, skipped: list[dict[str, Any]]
                         ) -> list[tuple]:
    """Each object of each pair cut from its cloud: (name, None, track id, pair,
    (cloud, point mask))."""
    if "clouds" in run.products:  # without: the message below says what to do
        run.need(("foreground",), "ply-objects from the clouds")
    have = [p for p in run.pairs if (run.out / "clouds" / f"{p:06d}.ply").is_file()]
    wanted = [p for p in run.pairs if run.objects_of(p)]
    if not have:
        mode = run.rec.summary.get("clouds", {}).get("mode", "none")
        others = [p for p in PRODUCTS if p != "clouds"]
        made = (f"--clouds {mode}" if list(run.products) == others
                else f"--products {','.join(run.products)}")
        raise InputError(
            f"no per-object models ({models_note}) and no clouds (the run was made with "
            f"{made}): run `motionstereo models {run.out}`, or rerun "
            "`motionstereo run` into this folder with --clouds objects (and clouds in "
            "--products)", run.out)
    lacking = [p for p in wanted if p not in have]
    if lacking:
        raise InputError(f"clouds/{lacking[0]:06d}.ply is missing ({len(lacking)} pair(s) "
                         "with objects have no cloud): rerun `motionstereo run` into this "
                         f"folder, or run `motionstereo models {run.out}`", run.out)
    planned = []
    inv = np.linalg.inv(run.grid.pixel_to_ray)
    for pair in wanted:
        cloud = read_ply(run.out / "clouds" / f"{pair:06d}.ply")
        labels = run.raw_labels(pair)
        u, v = _pixels_of(cloud["xyz_mm"], inv, run.grid.belt_distance_mm)
        inside = (u >= 0) & (u < labels.shape[1]) & (v >= 0) & (v < labels.shape[0])
        ids = np.zeros(len(u), np.int64)
        ids[inside] = labels[v[inside], u[inside]]
        for obj in run.objects_of(pair):
            tid = int(obj["track_id"])
            keep = ids == tid
            if not keep.any():
                skipped.append({"track_id": tid, "pair": pair,
                                "reason": "no cloud point on its pixels"})
                continue
            name = f"track_{tid:06d}_pair_{pair:06d}.ply"
            planned.append((name, None, tid, pair, (cloud, keep)))
    return planned


def _pixels_of(xyz_mm: np.ndarray, ray_to_pixel: np.ndarray, belt_distance_mm: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """The output pixel ``(u, v)`` each belt-frame point was reconstructed at (the inverse
    of ``grid.npz``'s rays: ``P = (x, -y, Z_b - z)`` projected by ``inv(pixel_to_ray)``)."""
    p = np.asarray(xyz_mm, np.float64)
    ray = np.stack([p[:, 0], -p[:, 1], belt_distance_mm - p[:, 2]], axis=1) @ ray_to_pixel.T
    with np.errstate(divide="ignore", invalid="ignore"):
        u = ray[:, 0] / ray[:, 2]
        v = ray[:, 1] / ray[:, 2]
    ok = np.isfinite(u) & np.isfinite(v)
    ui = np.full(len(p), -1, np.int64)
    vi = np.full(len(p), -1, np.int64)
    ui[ok], vi[ok] = np.rint(u[ok]).astype(np.int64), np.rint(v[ok]).astype(np.int64)
    return ui, vi


# ---------------------------------------------------------------------------------- a run
class _Run:
    """What the exports read of a finished run."""

    def __init__(self, out: str | Path) -> None:
        self.rec = Reconstruction.open(out)  # refuses an unfinished run, saying why
        self.out = self.rec.out
        #: whether track ids follow an object across pairs (a binocular run labels each pair)
        self.tracked = not self.rec.binocular
        table = self.rec.objects
        self._objects: dict[int, list[dict[str, Any]]] = {}
        for row in table.to_dict("records"):
            self._objects.setdefault(int(row["pair"]), []).append(row)
        self.pairs = [int(p) for p in self.rec.pairs["pair"].tolist()]
        self.records: dict[int, dict[str, Any]] = {}
        for pair in self.pairs:
            path = self.out / "pairs" / f"{pair:06d}.json"
            record = _read_json(path)
            if not isinstance(record, dict) or "left_frame" not in record:
                raise InputError("missing or unreadable pair record: run `motionstereo run` "
                                 "into this folder again with the same settings", path)
            self.records[pair] = record

    @property
    def products(self) -> tuple[str, ...]:
        """The per-pair products the run wrote (``--products``)."""
        return products_written(self.out)

    def need(self, products: tuple[str, ...], fmt: str) -> None:
        """Refuse, in one line naming them and ``--products``, an export whose products the
        run did not write."""
        require_products(self.out, products, stage=f"export {fmt}", written=self.products)

    def objects_of(self, pair: int) -> list[dict[str, Any]]:
        """The pair's rows of ``objects.csv``."""
        return self._objects.get(pair, [])

    def raw_labels(self, pair: int) -> np.ndarray:
        """``foreground/<pair>.png``: the track ids."""
        path = self.out / "foreground" / f"{pair:06d}.png"
        labels = cv2.imread(str(path), cv2.IMREAD_UNCHANGED) if path.is_file() else None
        if labels is None or labels.ndim != 2:
            raise InputError(f"foreground/{pair:06d}.png is missing or unreadable: run "
                             "`motionstereo run` into this folder again with the same "
                             "settings to remake the pair", self.out)
        return labels.astype(np.int64)

    def labels(self, pair: int) -> np.ndarray:
        """The objects' outlines as measured: the track ids less the segmenter's margin."""
        from motionstereo.segment.base import label_cores

        margin = int(self.records[pair].get("margin_px") or 0)
        return label_cores(self.raw_labels(pair), margin)

    def mask(self, labels: np.ndarray, pair: int, track_id: int) -> np.ndarray:
        """The pixels of one object (its whole label where the margin took all of it)."""
        mask = labels == track_id
        if not mask.any():
            mask = self.raw_labels(pair) == track_id
        if not mask.any():
            raise InputError(f"foreground/{pair:06d}.png has no pixel of track {track_id}, "
                             "which objects.csv lists: the products do not belong together; "
                             "rerun `motionstereo run --no-resume` into this folder", self.out)
        return mask

    @property
    def has_grid(self) -> bool:
        return (self.out / "grid.npz").is_file()

    @cached_property
    def grid(self) -> Any:
        if not self.has_grid:
            raise InputError("grid.npz is missing (it maps the run's pixels to the camera's): "
                             "rerun `motionstereo run` into this folder, or export with "
                             "--image aligned", self.out)
        return load_grid(self.out)

    @cached_property
    def camera_map(self) -> _CameraMap:
        return _CameraMap(self.grid.map_x, self.grid.map_y, self.grid.raw_size_px)

    def fps(self) -> float | None:
        interval = self.rec.summary.get("frame_interval_s")
        try:
            return 1.0 / float(interval) if interval and float(interval) > 0 else None
        except (TypeError, ValueError):
            return None

    def summary_time(self) -> str:
        return time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(
            (self.out / "summary.json").stat().st_mtime))

    def camera_frames(self) -> _CameraFrames:
        """How the camera's frames are named in column 2 of the VIAME CSV."""
        summary = self.rec.summary
        settings = _read_json(self.out / "run_settings.json")
        clip = ((settings.get("clip") if isinstance(settings, dict) else None)
                or summary.get("clip") or summary.get("left"))
        if not clip:
            raise InputError("summary.json names no clip: export with --image aligned",
                             self.out)
        clip = Path(clip)
        times = _frame_times(self.out / "frames.csv")
        if clip.is_dir() or (not clip.exists() and not clip.suffix):
            return _CameraFrames.of_folder(clip, times, self._folder_timing(), self.out)
        if times:
            return _CameraFrames(str(clip), "the frame's recorded time HH:MM:SS.ffffff in "
                                 "the video", {f: _timestamp(t) for f, t in times.items()},
                                 clip.name)
        return _CameraFrames(str(clip), "the video's file name (no frame times recorded)",
                             {}, clip.name)

    def _folder_timing(self) -> dict[str, Any]:
        settings = _read_json(self.out / "run_settings.json")
        timing = settings.get("folder_timing") if isinstance(settings, dict) else None
        return timing if isinstance(timing, dict) else {}


@dataclass
class _CameraFrames:
    """Column 2 of the VIAME CSV for each of the clip's frame numbers."""

    source: str
    kind: str
    names: dict[int, str]
    default: str

    def name(self, frame: int) -> str:
        return self.names.get(frame, self.default)

    @classmethod
    def of_folder(cls, folder: Path, times: dict[int, float], timing: dict[str, Any],
                  out: Path) -> _CameraFrames:
        """An image folder's frames: each frame's image, matched by its time stamp (or, for
        a run without frame times, counted in the folder's time order)."""
        try:
            source = ImageFolderSource(folder, **{k: timing.get(k) for k in
                                                  ("fps", "timestamps_csv",
                                                   "timestamps_from_names")})
        except InputError as exc:
            raise InputError(f"the run's image folder cannot be listed again ({exc}): the "
                             "images' names are needed for --image camera; export with "
                             "--image aligned", out) from None
        files = [p.name for p in source.files]
        if not times:
            return cls(str(folder), "the image's file name (frames counted in the folder's "
                       "time order)", dict(enumerate(files)), "")
        t = np.asarray(source.times_s, np.float64)
        names = {}
        for frame, t_s in times.items():
            i = int(np.argmin(np.abs(t - t_s)))
            if abs(t[i] - t_s) > 2e-6:  # frames.csv keeps microseconds
                raise InputError(f"frame {frame} (t = {t_s:.6f} s) matches no image of "
                                 f"{folder} any more: export with --image aligned", out)
            names[frame] = files[i]
        return cls(str(folder), "the image's file name", names, "")


class _CameraMap:
    """Output pixels -> the camera's raw image pixels, by ``grid.npz``'s maps."""

    def __init__(self, map_x: np.ndarray, map_y: np.ndarray,
                 raw_size_px: tuple[int, int] | None) -> None:
        self.map_x = np.asarray(map_x, np.float64)
        self.map_y = np.asarray(map_y, np.float64)
        self.raw_size_px = raw_size_px

    @cached_property
    def _corners(self) -> tuple[np.ndarray, np.ndarray]:
        """``(H + 1, W + 1)`` raw coordinates of the output pixels' corners: the mean of
        the four pixel centres around each, extrapolated linearly at the border."""
        return _corner_grid(self.map_x), _corner_grid(self.map_y)

    def box(self, mask: np.ndarray) -> tuple[float, float, float, float]:
        """``(TL_x, TL_y, BR_x, BR_y)`` of a mask's pixels in the raw image (origin its
        top-left corner), cut to the image when its size is known."""
        h, w = mask.shape
        corner = np.zeros((h + 1, w + 1), bool)
        corner[:-1, :-1] |= mask
        corner[1:, :-1] |= mask
        corner[:-1, 1:] |= mask
        corner[1:, 1:] |= mask
        cx, cy = self._corners
        xs, ys = cx[corner] + 0.5, cy[corner] + 0.5
        x0, y0, x1, y1 = float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max())
        if self.raw_size_px is not None:
            rw, rh = self.raw_size_px
            x0, x1 = min(max(x0, 0.0), rw), min(max(x1, 0.0), rw)
            y0, y1 = min(max(y0, 0.0), rh), min(max(y1, 0.0), rh)
        return x0, y0, x1, y1

    def points(self, uv: np.ndarray) -> np.ndarray:
        """``(N, 2)`` output pixel centres -> raw image points (origin its top-left
        corner), bilinear in the maps."""
        if len(uv) == 0:
            return np.zeros((0, 2))
        pts = np.asarray(uv, np.float32).reshape(1, -1, 2)
        x = cv2.remap(self.map_x.astype(np.float32), pts[..., 0], pts[..., 1],
                      cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        y = cv2.remap(self.map_y.astype(np.float32), pts[..., 0], pts[..., 1],
                      cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return np.stack([x.ravel(), y.ravel()], axis=1).astype(np.float64) + 0.5


def _corner_grid(values: np.ndarray) -> np.ndarray:
    """``(H + 1, W + 1)`` values at the corners of an ``(H, W)`` grid of pixel centres."""
    v = np.asarray(values, np.float64)
    if v.shape[0] > 1:
        v = np.vstack([2 * v[:1] - v[1:2], v, 2 * v[-1:] - v[-2:-1]])
    else:
        v = np.vstack([v, v, v])
    if v.shape[1] > 1:
        v = np.hstack([2 * v[:, :1] - v[:, 1:2], v, 2 * v[:, -1:] - v[:, -2:-1]])
    else:
        v = np.hstack([v, v, v])
    return 0.25 * (v[:-1, :-1] + v[1:, :-1] + v[:-1, 1:] + v[1:, 1:])


def _aligned_box(mask: np.ndarray) -> tuple[int, int, int, int]:
    """``(x0, y0, x1, y1)`` of a mask's pixels, pixel edges (``x1 = last column + 1``)."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    return int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1


def _outline(mask: np.ndarray) -> np.ndarray:
    """``(N, 2)`` pixel centres ``(u, v)`` of the outline of the mask's largest part,
    simplified to within half a pixel."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return np.zeros((0, 2))
    largest = max(contours, key=lambda c: (cv2.contourArea(c), len(c)))
    return cv2.approxPolyDP(largest, 0.5, True).reshape(-1, 2).astype(np.float64)


def _frame_times(path: Path) -> dict[int, float]:
    """``frames.csv``: frame number -> recorded time (s); empty when there is none."""
    if not path.is_file():
        return {}
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            return {int(r["frame"]): float(r["t_recorded_s"]) for r in csv.DictReader(fh)}
    except (OSError, KeyError, ValueError, UnicodeDecodeError) as exc:
        raise InputError(f"unreadable frames table: {exc}", path) from None


def _timestamp(t_s: float) -> str:
    """``HH:MM:SS.ffffff`` of a time in seconds (DIVE's spelling of a video time)."""
    micro = round(t_s * 1e6)
    seconds, micro = divmod(micro, 1_000_000)
    minutes, seconds = divmod(seconds, 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours:02d}:{minutes:02d}:{seconds:02d}.{micro:06d}"


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _num(value: Any, digits: int) -> float | int:
    """A number rounded for a text file (integers stay integers)."""
    v = float(value)
    return int(v) if v.is_integer() else round(v, digits)


def _version() -> str:
    return __version__
