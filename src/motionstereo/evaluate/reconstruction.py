"""Score a reconstruction (``motionstereo run`` output) against a rendered clip's truth.

The published protocol and more:

* per-pixel height error on objects and on the belt (median, IQR, 95th percentile of |e|, RMS,
  coverage = fraction of truth object pixels with a height);
* cloud-to-CAD distance: each object's points against its true mesh placed at the left
  frame's pose, refined by ICP (the published "after registration"), distances point-to-mesh
  (Open3D ``RaycastingScene.compute_distance``, exact); median, IQR, max after statistical
  outlier removal;
* object bounding box (footprint minimum-area rectangle and maximum height) vs truth;
* precision over consecutive pairs: IQR of the z error near the optical centre, and the
  spread of the bounding box.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from motionstereo.errors import InputError
from motionstereo.io.atomic import write_json_atomic
from motionstereo.io.lock import output_lock
from motionstereo.io.ply import read_ply
from motionstereo.io.product_list import require_products
from motionstereo.io.products import OutputGrid, load_grid, read_validity
from motionstereo.stereo.result import FILLED
from motionstereo.synth.scene import BeltProfile
from motionstereo.synth.truth import load_truth
from motionstereo.video.fingerprint import clip_fingerprint


@dataclass(frozen=True)
class ErrorStats:
    """Robust statistics of an error sample (mm)."""

    n: int
    median: float
    iqr: float
    p95_abs: float
    rms: float

    @classmethod
    def of(cls, errors: np.ndarray) -> ErrorStats:
        e = np.asarray(errors, dtype=np.float64)
        e = e[np.isfinite(e)]
        if e.size == 0:
            return cls(0, float("nan"), float("nan"), float("nan"), float("nan"))
        q1, q3 = np.percentile(e, [25, 75])
        return cls(int(e.size), float(np.median(e)), float(q3 - q1),
                   float(np.percentile(np.abs(e), 95)), float(np.sqrt(np.mean(e * e))))

    def to_dict(self) -> dict[str, float]:
        return {"n": self.n, "median_mm": self.median, "iqr_mm": self.iqr,
                "p95_abs_mm": self.p95_abs, "rms_mm": self.rms}


_MESH_SAMPLE_SEED = 20261220


def _read_pairs(out: Path) -> list[dict[str, str]]:
    """The rows of a complete run's ``pairs.csv``, each with an integer ``pair`` and
    ``left_frame`` and a numeric ``baseline_mm``."""
    path = out / "pairs.csv"
    if not path.is_file():
        raise InputError("not a motionstereo run (no pairs.csv)", out)
    summary = out / "summary.json"
    if not summary.is_file():
        raise InputError("the run is incomplete (summary.json missing or not complete)", out)
    try:
        state = json.loads(summary.read_bytes().decode("utf-8"))
        complete, models = state.get("complete"), state.get("models")
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError, AttributeError) as exc:
        raise InputError(f"not a run summary ({exc})", summary) from exc
    if not complete and models == "pending":
        raise InputError("the run is incomplete: its models stage did not finish (run "
                         f"`motionstereo models {out}`, or the run again)", out)
    if not complete:
        raise InputError("the run is incomplete (summary.json missing or not complete)", out)
    try:
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"not a readable CSV ({exc})", path) from exc
    for line, row in enumerate(rows, start=2):
        try:
            int(row["pair"]), int(row["left_frame"]), float(row["baseline_mm"])
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"line {line}: bad pair, left_frame or baseline_mm ({exc})",
                             path) from exc
    return rows


#: an object pixel is "lost" when truly higher than this, and its height is missing, more
#: than _LOST_ERROR_MM off, or below _LOST_READ_AS_BELT_MM (read as belt)
_LOST_MIN_TRUE_MM = 5.0
#: the per-pair box compared with the truth's takes the points higher than this
_BOX_MIN_HEIGHT_MM = 5.0
_LOST_ERROR_MM = 20.0
_LOST_READ_AS_BELT_MM = 2.0


def lost_pixels(height_mm: np.ndarray, true_height_mm: np.ndarray) -> np.ndarray:
    """Pixels whose height is lost: missing (NaN), more than 20 mm off, or read below 2 mm
    (as belt); any one of the three."""
    error = np.abs(np.nan_to_num(height_mm - true_height_mm, nan=np.inf))
    with np.errstate(invalid="ignore"):
        read_as_belt = ~(height_mm >= _LOST_READ_AS_BELT_MM)
    return (error > _LOST_ERROR_MM) | read_as_belt


def evaluate_run(
    out_dir: str | Path,
    truth_dir: str | Path,
    *,
    cloud_pairs: int = 30,
    centre_radius_frac: float = 0.2,
    min_object_height_mm: float = 2.0,
    force: bool = False,
) -> dict[str, Any]:
    """Compare a run with the truth of the clip it was made from.

    The truth must belong to the run: the fingerprint of the clip the run recorded
    (``run_settings.json``) must be that of a clip in ``truth_dir``; the truth used is
    recorded in the result (and ``evaluation.json``).

    Args:
        out_dir: the run's output folder.
        truth_dir: the rendered clip folder (with ``truth/``).
        cloud_pairs: pairs whose clouds are registered to the CAD meshes (the most central).
        centre_radius_frac: "near the optical centre" = within this fraction of the aligned
            image width of the principal point.
        min_object_height_mm: object points lower than this are left out of clouds/boxes.
        force: score even a truth whose clip is not the run's (recorded as such).

    Returns:
        Nested dictionary of metrics (also written to ``OUT/evaluation.json``).
    """
    out = Path(out_dir)
    if not out.is_dir():
        raise InputError("run folder not found", out)
    if (out / "summary.json").is_file():  # what it scores: the heights and the objects
        require_products(out, ("heights", "foreground"), stage="evaluate")
    with output_lock(out, command="evaluate"):  # no run may rewrite it meanwhile
        return _evaluate_run(out, truth_dir, cloud_pairs=cloud_pairs,
                             centre_radius_frac=centre_radius_frac,
                             min_object_height_mm=min_object_height_mm, force=force)


def _evaluate_run(out: Path, truth_dir: str | Path, *, cloud_pairs: int,
                  centre_radius_frac: float, min_object_height_mm: float, force: bool
                  ) -> dict[str, Any]:
    """:func:`evaluate_run` with the run's folder locked."""
    pairs = _read_pairs(out)
    truth_record = check_truth_belongs(out, truth_dir, force=force)
    truth = load_truth(truth_dir)
    grid = load_grid(out)
    heights = _HeightScores.of_run(out, pairs, truth, grid, centre_radius_frac=centre_radius_frac,
                                   min_object_height_mm=min_object_height_mm)
    result: dict[str, Any] = {"truth": truth_record, "pairs": len(pairs), **heights.summary()}
    meshes = {o["id"]: o for o in truth.objects["objects"]}
    by_object = _clouds_against_cad(out, truth_dir, pairs, truth, grid, meshes,
                                    cloud_pairs=cloud_pairs,
                                    min_object_height_mm=min_object_height_mm)
    result["objects"] = {str(oid): _object_summary(meshes[oid], rows)
                         for oid, rows in by_object.items()}
    result["per_pair"] = heights.per_pair
    write_json_atomic(out / "evaluation.json", result, indent=1)
    return result


@dataclass
class _HeightScores:
    """The heights of a run against the true heights, pooled over its pairs.

    Attributes:
        object_errors, belt_errors, centre_errors: each pair's height errors (estimate minus
            truth, mm) on the object pixels, the belt pixels and the object pixels near the
            optical centre.
        coverage, visible, lost, lost_seen: ``[hits, of]`` counts: object pixels with a height;
            those seen in both frames with a height; object pixels over 5 mm that are lost
            (:func:`lost_pixels`); those seen in both frames that are lost.
        per_pair: one row per pair (its object median error).
    """

    object_errors: list[np.ndarray] = field(default_factory=list)
    belt_errors: list[np.ndarray] = field(default_factory=list)
    centre_errors: list[np.ndarray] = field(default_factory=list)
    coverage: list[int] = field(default_factory=lambda: [0, 0])
    visible: list[int] = field(default_factory=lambda: [0, 0])
    lost: list[int] = field(default_factory=lambda: [0, 0])
    lost_seen: list[int] = field(default_factory=lambda: [0, 0])
    per_pair: list[dict[str, Any]] = field(default_factory=list)

    @classmethod
    def of_run(cls, out: Path, pairs: list[dict[str, str]], truth: Any, grid: OutputGrid, *,
               centre_radius_frac: float, min_object_height_mm: float) -> _HeightScores:
        """Score every pair's ``height_mm`` (see :func:`evaluate_run` for the arguments)."""
        scores = cls()
        h, w = grid.map_x.shape
        vv, uu = np.mgrid[0:h, 0:w]
        cx, cy = grid.principal_point_px
        near_centre = np.hypot(uu - cx, vv - cy) <= centre_radius_frac * w
        f_px = 1.0 / float(grid.pixel_to_ray[0, 0])
        for row in pairs:
            left = int(row["left_frame"])
            est = np.load(out / "height_mm" / f"{int(row['pair']):06d}.npy")
            t_height = grid.resample(truth.height_mm(left))
            t_mask = grid.resample(truth.mask(left))
            objects = (t_mask > 0) & (t_mask < 255) & (t_height > min_object_height_mm)
            # visible in both frames: the true match x - d lies inside the right frame
            d_true = f_px * float(row["baseline_mm"]) / (
                grid.belt_distance_mm - np.nan_to_num(t_height))
            src = uu - d_true
            seen = objects & (src >= 0) & (src <= w - 1)
            scores.add_pair(row, est, t_height, objects=objects, belt=t_mask == 0,
                            near_centre=near_centre, seen=seen)
        return scores

    def add_pair(self, row: dict[str, str], est: np.ndarray, t_height: np.ndarray, *,
                 objects: np.ndarray, belt: np.ndarray, near_centre: np.ndarray,
                 seen: np.ndarray) -> None:
        """Add one pair: its estimated and true heights and its pixel classes (masks)."""
        e = est - t_height
        self.object_errors.append(e[objects])
        self.belt_errors.append(e[belt])
        self.centre_errors.append(e[objects & near_centre])
        _count(self.coverage, int(np.isfinite(est[objects]).sum()), int(objects.sum()))
        _count(self.visible, int(np.isfinite(est[seen]).sum()), int(seen.sum()))
        # lost: an object pixel (> 5 mm) without a height, more than 20 mm off, or read as belt
        tall = objects & (t_height > _LOST_MIN_TRUE_MM)
        lost = tall & lost_pixels(est, t_height)
        _count(self.lost, int(lost.sum()), int(tall.sum()))
        _count(self.lost_seen, int((lost & seen).sum()), int((tall & seen).sum()))
        self.per_pair.append({"pair": int(row["pair"]), "left_frame": int(row["left_frame"]),
                              "object_median_mm": float(np.nanmedian(e[objects]))
                              if objects.any() else None})

    def summary(self) -> dict[str, Any]:
        """``evaluation.json``'s height entries, from ``height_error_objects`` to
        ``precision_near_centre``."""
        def fraction(counts: list[int]) -> float:
            return counts[0] / counts[1] if counts[1] else 0.0

        result: dict[str, Any] = {
            "height_error_objects": ErrorStats.of(np.concatenate(self.object_errors)).to_dict()
            if self.object_errors else None,
            "height_error_belt": ErrorStats.of(np.concatenate(self.belt_errors)).to_dict()
            if self.belt_errors else None,
            "object_coverage": fraction(self.coverage),
            "object_coverage_visible": fraction(self.visible),
            "object_lost": fraction(self.lost),
            "object_lost_visible": fraction(self.lost_seen),
        }
        centre_all = np.concatenate(self.centre_errors) if self.centre_errors else np.array([])
        stats = ErrorStats.of(centre_all)
        result["precision_near_centre"] = {"z_iqr_mm": stats.iqr, "z_iqr_half_mm": stats.iqr / 2,
                                           "n": stats.n, "pairs": len(self.per_pair)}
        return result


def _count(counts: list[int], hits: int, of: int) -> None:
    """Add ``hits`` of ``of`` to ``counts`` (``[hits, of]``)."""
    counts[0] += hits
    counts[1] += of


def _clouds_against_cad(out: Path, truth_dir: str | Path, pairs: list[dict[str, str]],
                        truth: Any, grid: OutputGrid, meshes: dict[int, dict], *,
                        cloud_pairs: int, min_object_height_mm: float
                        ) -> dict[int, list[dict]]:
    """Each object's clouds scored against its CAD mesh, in the ``cloud_pairs`` pairs where
    the object is nearest the optical centre (columns; pairs where fewer than 200 of its
    pixels are seen, or whose cloud cannot be scored, are left out).

    Returns:
        ``object id -> rows`` of :func:`_cloud_to_cad`, most central first.
    """
    exposure = float(truth.rig["exposure_s"])
    centre = np.asarray(truth.rig["cameras"]["left"]["centre_world_mm"], float)
    h, w = grid.map_x.shape
    _, uu = np.mgrid[0:h, 0:w]
    cx, _ = grid.principal_point_px
    cloud_rows = []
    for row in pairs:
        name = f"{int(row['pair']):06d}"
        left = int(row["left_frame"])
        t_mask = grid.resample(truth.mask(left))
        for oid in meshes:
            sel = t_mask == oid
            if sel.sum() < 200:
                continue
            cu = float(np.mean(uu[sel]))
            cloud_rows.append((abs(cu - cx), name, left, oid))
    cloud_rows.sort()
    by_object: dict[int, list[dict]] = {}
    for _, name, left, oid in cloud_rows:
        if len(by_object.get(oid, [])) >= cloud_pairs:
            continue
        meta = meshes[oid]
        mesh_path = Path(truth_dir) / "truth" / "objects" / meta["mesh"]
        res = _cloud_to_cad(out, name, left, meta, mesh_path, truth, exposure, centre,
                            grid, min_object_height_mm)
        if res is not None:
            by_object.setdefault(oid, []).append(res)
    return by_object


def _object_summary(meta: dict, rows: list[dict]) -> dict[str, Any]:
    """One object's ``evaluation.json`` entry: the medians of its pairs' cloud-to-CAD
    scores and boxes against its true box, and the pairs' rows."""
    dims = np.array([[r["bbox_length_mm"], r["bbox_width_mm"], r["bbox_height_mm"]]
                     for r in rows])
    true_dims = _true_dims(meta)
    return {
        "kind": meta["kind"],
        "pairs": len(rows),
        "cloud_to_cad_median_mm": float(np.median([r["median_mm"] for r in rows])),
        "cloud_to_cad_iqr_mm": float(np.median([r["iqr_mm"] for r in rows])),
        "cloud_to_cad_max_mm": float(np.median([r["max_mm"] for r in rows])),
        "bbox_mm": np.median(dims, axis=0).tolist(),
        "bbox_truth_mm": true_dims,
        "bbox_error_mm": (np.median(dims, axis=0) - np.asarray(true_dims)).tolist(),
        "bbox_spread_mm": np.std(dims, axis=0).tolist(),
        **_box_against_truth(rows),
        **_own_outline_scores(rows),
        "per_pair": rows,
    }


def _own_outline_scores(rows: list[dict]) -> dict[str, Any]:
    """Medians over the pairs of the scores of the object's points as the run outlined it
    (its own label, not the true outline): cloud-to-CAD, the share of its points outside the
    true outline (fattening) and its box of the points > 5 mm against the truth's."""
    own = [r for r in rows if r.get("own_bbox_5mm") and r.get("bbox_5mm_truth")]
    if not own:
        return {}
    return {
        "own_cloud_to_cad_median_mm": float(np.median([r["own_median_mm"] for r in own])),
        "own_cloud_to_cad_p95_mm": float(np.median([r["own_p95_mm"] for r in own])),
        "own_outside_truth": float(np.median([r["own_outside_truth"] for r in own])),
        "own_bbox_5mm_mm": np.median([r["own_bbox_5mm"] for r in own], axis=0).tolist(),
        "own_bbox_5mm_error_mm": np.median(
            [np.subtract(r["own_bbox_5mm"], r["bbox_5mm_truth"]) for r in own], axis=0).tolist(),
    }


def _box_against_truth(rows: list[dict]) -> dict[str, Any]:
    """Median per-pair box of the points > 5 mm, and of the truth's points seen the same
    way, with their difference (issue 13's measure)."""
    both = [(r["bbox_5mm"], r["bbox_5mm_truth"]) for r in rows
            if r.get("bbox_5mm") and r.get("bbox_5mm_truth")]
    if not both:
        return {}
    est = np.median([b[0] for b in both], axis=0)
    true = np.median([b[1] for b in both], axis=0)
    diff = np.median([np.subtract(b[0], b[1]) for b in both], axis=0)
    return {"bbox_5mm_mm": est.tolist(), "bbox_5mm_truth_mm": true.tolist(),
            "bbox_5mm_error_mm": diff.tolist()}


def check_truth_belongs(out: Path, truth_dir: str | Path, *, force: bool = False
                        ) -> dict[str, Any]:
    """Check that ``truth_dir`` renders the clip the run in ``out`` was made from.

    The run's clip fingerprint (:func:`~motionstereo.video.fingerprint.clip_fingerprint`) is
    the one ``run`` recorded in ``run_settings.json`` (a binocular run: the left clip's, in
    ``summary.json``); the truth's are those the renderer recorded in ``truth/clips.json``
    (for renders made before it did: computed from the videos in ``truth_dir``).

    Returns:
        ``{"path", "fingerprint", "truth_fingerprints", "truth_fingerprints_from",
        "matches"}``; ``matches`` is None where the run recorded no fingerprint (one made
        before it was recorded).

    Raises:
        InputError: the run's clip is not among the truth's clips (unless ``force``).
    """
    truth_dir = Path(truth_dir)
    if not (truth_dir / "truth").is_dir():
        raise InputError("not a rendered clip folder (no truth/ inside)", truth_dir)
    recorded = _run_clip_fingerprint(out)
    prints, source = _truth_fingerprints(truth_dir)
    record: dict[str, Any] = {"path": str(truth_dir.resolve()), "matches": None,
                              "fingerprint": recorded, "truth_fingerprints": prints,
                              "truth_fingerprints_from": source}
    if recorded is None:
        return record
    record["matches"] = recorded in prints.values()
    if not record["matches"] and not force:
        names = ", ".join(prints) or "none"
        raise InputError(f"this truth is of another clip: the run was made from a clip "
                         f"whose fingerprint matches none of the truth's ({names}, "
                         f"{source}); give the truth it was rendered with, or --force to "
                         f"score anyway", out)
    return record


def _run_clip_fingerprint(out: Path) -> str | None:
    """The fingerprint of the clip the run in ``out`` was made from (None: not recorded)."""
    summary_path = out / "summary.json"
    try:
        summary = json.loads(summary_path.read_text())
    except (OSError, ValueError):
        summary = {}
    if isinstance(summary, dict) and summary.get("mode") == "binocular":
        prints = summary.get("clip_fingerprints")
        return prints.get("left") if isinstance(prints, dict) else None
    try:
        settings = json.loads((out / "run_settings.json").read_text())
    except (OSError, ValueError):
        return None
    value = settings.get("clip_fingerprint") if isinstance(settings, dict) else None
    return value if isinstance(value, str) else None


def _truth_fingerprints(truth_dir: Path) -> tuple[dict[str, str], str]:
    """``({video name: fingerprint}, where they come from)`` of a rendered clip folder."""
    path = truth_dir / "truth" / "clips.json"
    if path.is_file():
        try:
            prints = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"unreadable: {exc}", path) from exc
        if not isinstance(prints, dict) or not all(isinstance(k, str) and isinstance(v, str)
                                                   for k, v in prints.items()):
            raise InputError("must map each video's name to its fingerprint", path)
        return prints, "recorded by the renderer"
    clips = [p for p in sorted(truth_dir.iterdir())
             if p.is_file() and p.suffix.lower() in (".mp4", ".mkv", ".avi", ".mov")]
    return ({p.name: str(clip_fingerprint(p)) for p in clips},
            "computed from the folder's videos")


def _true_dims(meta: dict) -> list[float]:
    lo, hi = (np.asarray(v) for v in meta["bbox_object_frame_mm"])
    size = hi - lo
    return [float(max(size[0], size[1])), float(min(size[0], size[1])), float(size[2])]


def _cloud_to_cad(out: Path, name: str, left: int, meta: dict, mesh_path: Path,
                  truth: Any, exposure: float, centre: np.ndarray, grid: OutputGrid,
                  min_height: float) -> dict | None:
    est_h = np.load(out / "height_mm" / f"{name}.npy")
    fg = cv2.imread(str(out / "foreground" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
    t_mask = grid.resample(truth.mask(left))
    high = np.isfinite(est_h) & (est_h > min_height)
    sel = (t_mask == meta["id"]) & (fg > 0) & high
    if sel.sum() < 200:
        return None
    all_xyz = grid.xyz_belt_mm(est_h).astype(np.float64)
    all_xyz[..., 0] += centre[0]
    all_xyz[..., 1] += centre[1]
    # the run's own object: its label that covers most of the true object's pixels
    labels, counts = np.unique(fg[sel], return_counts=True)
    own = (fg == labels[np.argmax(counts)]) & high
    profile = BeltProfile(truth.rig["belt_speed"])
    t_mid = float(truth.frames["t_true_s"][left]) + exposure / 2
    s = float(profile.travel_mm(t_mid))
    score, pts = _score_against_cad(all_xyz[sel], meta, mesh_path, travel_mm=s,
                                    own_points_mm=all_xyz[own])
    score["own_outside_truth"] = float(np.mean(t_mask[own] != meta["id"]))
    (_, _), (a, b), _ = cv2.minAreaRect(pts[:, :2].astype(np.float32))
    # the same measure on the truth: the points the camera sees of the object, > 5 mm
    t_height = grid.resample(truth.height_mm(left))
    t_sel = (t_mask == meta["id"]) & (t_height > _BOX_MIN_HEIGHT_MM)
    t_xyz = grid.xyz_belt_mm(t_height)[t_sel].astype(np.float64)
    return {"pair": int(name), "left_frame": left, **score,
            "bbox_length_mm": float(max(a, b)), "bbox_width_mm": float(min(a, b)),
            "bbox_height_mm": float(pts[:, 2].max()),
            "bbox_5mm": _box(pts[pts[:, 2] > _BOX_MIN_HEIGHT_MM]),
            "bbox_5mm_truth": _box(t_xyz)}


def _box(points: np.ndarray) -> list[float] | None:
    """Length, width (minimum-area rectangle) and height of ``(N, 3)`` points."""
    if len(points) < 10:
        return None
    (_, _), (a, b), _ = cv2.minAreaRect(np.asarray(points)[:, :2].astype(np.float32))
    return [float(max(a, b)), float(min(a, b)), float(np.max(np.asarray(points)[:, 2]))]


def points_to_cad(points_mm: np.ndarray, meta: dict, mesh_path: Path, *,
                  icp_max_mm: float = 5.0, complete_within_mm: float = 2.0) -> dict[str, Any]:
    """Score points of one object, given in its belt-0 frame, against its CAD mesh.

    The belt-0 frame is the truth's world frame at belt travel 0 (where ``objects.json``
    places the object). As for the per-pair clouds (the published protocol), statistical
    outliers are removed and the points registered with ICP (``icp_max_mm``) first.

    Returns:
        ``median_mm``, ``iqr_mm``, ``max_mm`` (point to mesh, after outlier removal),
        ``outliers_removed``, ``completeness``: the fraction
        of the mesh surface above the belt (z > 1 mm: the face on the belt is never seen)
        within ``complete_within_mm`` of a point, ``points``.
    """
    score, _ = _score_against_cad(points_mm, meta, mesh_path, icp_max_mm=icp_max_mm,
                                  complete_within_mm=complete_within_mm)
    return score


def _score_against_cad(points_mm: np.ndarray, meta: dict, mesh_path: Path, *,
                       travel_mm: float = 0.0, icp_max_mm: float = 5.0,
                       complete_within_mm: float | None = None,
                       own_points_mm: np.ndarray | None = None
                       ) -> tuple[dict[str, Any], np.ndarray]:
    """Outlier removal, ICP to the mesh placed at belt travel ``travel_mm``, distances.

    ``points_mm`` are the object's points inside its true outline (what the registration
    needs); ``own_points_mm``, when given, are the points of the object as the run found it
    (its label, fattened outline and all), scored after the same outlier removal and with
    the same registration: ``own_points``, ``own_median_mm``, ``own_iqr_mm``,
    ``own_p95_mm`` and ``own_bbox_5mm`` (what a user of the run's own outline gets).

    Returns:
        The scores (completeness only when ``complete_within_mm`` is given) and the
        registered inlier points ``(N, 3)`` float32.
    """
    import open3d as o3d  # an optional extra, as is the renderer that imports it

    from motionstereo.synth.renderer import rotation_z

    mesh = o3d.io.read_triangle_mesh(str(mesh_path))
    T = np.eye(4)
    T[:3, :3] = rotation_z(meta["yaw_deg"])
    T[:3, 3] = [meta["position_mm_at_belt_0"][0] + travel_mm,
                meta["position_mm_at_belt_0"][1], 0.0]
    mesh.transform(T)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points_mm, float)))
    every_point = o3d.geometry.PointCloud(pcd)
    n_in = len(pcd.points)
    pcd, _ = pcd.remove_statistical_outlier(nb_neighbors=20, std_ratio=2.0)
    # the mesh sample is random: seeded, a score is the same every time it is computed
    o3d.utility.random.seed(_MESH_SAMPLE_SEED)
    target = mesh.sample_points_uniformly(number_of_points=60000)
    reg = o3d.pipelines.registration.registration_icp(
        pcd, target, icp_max_mm, np.eye(4),
        o3d.pipelines.registration.TransformationEstimationPointToPoint())
    pcd.transform(reg.transformation)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    pts = np.asarray(pcd.points, dtype=np.float32)
    dist = scene.compute_distance(o3d.core.Tensor(pts)).numpy()
    q1, q3 = np.percentile(dist, [25, 75])
    score: dict[str, Any] = {
        "points": len(pts), "outliers_removed": n_in - len(pts),
        "median_mm": float(np.median(dist)), "iqr_mm": float(q3 - q1),
        "max_mm": float(dist.max()), "icp_translation_mm": reg.transformation[:3, 3].tolist()}
    if complete_within_mm is not None:
        # completeness counts every point: outlier removal thins sparse but true surface
        every_point.transform(reg.transformation)
        surface = np.asarray(target.points)
        surface = surface[surface[:, 2] > 1.0]
        to_points = np.asarray(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(surface))
                               .compute_point_cloud_distance(every_point))
        score["completeness"] = float(np.mean(to_points <= complete_within_mm))
    if own_points_mm is not None and len(own_points_mm) >= 20:
        own = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(own_points_mm))
        own, _ = own.remove_statistical_outlier(nb_neighbors=20, std_ratio=2.0)
        own.transform(reg.transformation)
        own_pts = np.asarray(own.points, dtype=np.float32)
        own_dist = scene.compute_distance(o3d.core.Tensor(own_pts)).numpy()
        o1, o3 = np.percentile(own_dist, [25, 75])
        score.update(own_points=len(own_pts), own_median_mm=float(np.median(own_dist)),
                     own_iqr_mm=float(o3 - o1), own_p95_mm=float(np.percentile(own_dist, 95)),
                     own_bbox_5mm=_box(own_pts[own_pts[:, 2] > _BOX_MIN_HEIGHT_MM]))
    return score, pts


def model_offset_to_belt0_mm(out_dir: str | Path, truth_dir: str | Path) -> np.ndarray:
    """Add to a model's belt-fixed points to put them in the truth's belt-0 frame.

    A run's belt-fixed frame is the belt frame at the run's belt position 0 (its first
    frame); the truth's world frame is centred elsewhere (the camera centre's offset) and at
    belt travel 0.
    """
    truth = load_truth(truth_dir)
    centre = np.asarray(truth.rig["cameras"]["left"]["centre_world_mm"], float)
    frames_csv = Path(out_dir) / "frames.csv"
    if not frames_csv.is_file():
        raise InputError("no frames.csv (a monocular run's belt positions)", out_dir)
    try:
        with open(frames_csv, newline="") as fh:
            first = next(csv.DictReader(fh), None)
    except (UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"not a readable CSV ({exc})", frames_csv) from exc
    if first is None:
        raise InputError("no frames", frames_csv)
    try:
        frame, position_mm = int(first["frame"]), float(first["position_mm"])
    except (KeyError, TypeError, ValueError) as exc:  # no such column, a short row, a word
        raise InputError(f"line 2: bad frame or position_mm ({exc})", frames_csv) from exc
    if not 0 <= frame < len(truth.frames["t_true_s"]):
        raise InputError(f"line 2: frame {frame} is not a frame of the truth", frames_csv)
    t_mid = float(truth.frames["t_true_s"][frame]) + float(truth.rig["exposure_s"]) / 2
    s0 = float(BeltProfile(truth.rig["belt_speed"]).travel_mm(t_mid))
    return np.array([centre[0] - s0 + position_mm, centre[1], 0.0])


def evaluate_models(out_dir: str | Path, truth_dir: str | Path) -> dict[str, Any]:
    """Score the fused object models of a run (``tracks.json``) against the CAD meshes.

    Each model is assigned to the truth object nearest its footprint centre.

    Returns:
        ``{"<track_id>": {"object": id, "median_mm", "iqr_mm", "max_mm", "completeness",
        "bbox_mm", "bbox_truth_mm", ...}}``.
    """
    out = Path(out_dir)
    tracks_json = out / "tracks.json"
    if not tracks_json.is_file():
        raise InputError("no tracks.json (run `motionstereo models` first)", out)
    truth = load_truth(truth_dir)
    meshes = {o["id"]: o for o in truth.objects["objects"]}
    offset = model_offset_to_belt0_mm(out, truth_dir)
    result = {}
    for track in json.loads(tracks_json.read_text())["tracks"]:
        if not track.get("model"):
            continue
        points = read_ply(out / track["model"])["xyz_mm"].astype(np.float64)
        points += np.asarray(track["origin_belt_mm"]) + offset
        centre = points[:, :2].mean(axis=0)
        oid = min(meshes, key=lambda i: float(np.hypot(
            *(np.asarray(meshes[i]["position_mm_at_belt_0"][:2]) - centre))))
        meta = meshes[oid]
        score = points_to_cad(points, meta, Path(truth_dir) / "truth" / "objects" / meta["mesh"])
        result[str(track["track_id"])] = {
            "object": oid, "kind": meta["kind"], **score,
            "bbox_mm": [track["model_length_mm"], track["model_width_mm"],
                        track["model_height_mm"]],
            "bbox_truth_mm": _true_dims(meta)}
    return result


def coincident_fraction(
    cloud_a_mm: np.ndarray, cloud_b_mm: np.ndarray, *, voxel_mm: float = 2.5
) -> dict[str, float]:
    """Fraction of each cloud's points that have a point of the other within one voxel.

    Two clouds sampled on different pixel grids never share voxels exactly, so a point
    "coincides" when the other cloud has a point within ``voxel_mm`` (the published
    comparison's 2.5 mm quantisation).

    Args:
        cloud_a_mm, cloud_b_mm: ``(N, 3)`` points in the same frame, mm.
        voxel_mm: the tolerance.
    """
    import open3d as o3d

    if len(cloud_a_mm) == 0 or len(cloud_b_mm) == 0:
        return {"a_in_b": 0.0, "b_in_a": 0.0, "voxel_mm": voxel_mm}
    pa = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(cloud_a_mm, float)))
    pb = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(cloud_b_mm, float)))
    da = np.asarray(pa.compute_point_cloud_distance(pb))
    db = np.asarray(pb.compute_point_cloud_distance(pa))
    return {"a_in_b": float(np.mean(da <= voxel_mm)), "b_in_a": float(np.mean(db <= voxel_mm)),
            "voxel_mm": voxel_mm}


def compare_runs(
    mono_dir: str | Path, bino_dir: str | Path, *, voxel_mm: float = 2.5,
    min_height_mm: float = 2.0, measured_only: bool = True,
) -> dict[str, Any]:
    """Monocular vs binocular clouds of the same frames (pairs matched by left frame).

    Args:
        mono_dir, bino_dir: the two runs' output folders.
        voxel_mm: coincidence tolerance (see :func:`coincident_fraction`).
        min_height_mm: points lower than this (the belt) are left out.
        measured_only: leave out the pixels the matcher filled by interpolation (validity
            bit FILLED: occlusions and mismatches), so that measurements are compared and not
            the two runs' guesses.
    """
    mono, bino = Path(mono_dir), Path(bino_dir)
    gm, gb = load_grid(mono), load_grid(bino)
    bino_by_frame = {int(r["left_frame"]): r for r in _read_pairs(bino)}
    rows = []
    for r in _read_pairs(mono):
        frame = int(r["left_frame"])
        if frame not in bino_by_frame:
            continue
        pm = _object_points(mono, gm, int(r["pair"]), min_height_mm, measured_only)
        pb = _object_points(bino, gb, int(bino_by_frame[frame]["pair"]), min_height_mm,
                            measured_only)
        rows.append({"frame": frame, **coincident_fraction(pm, pb, voxel_mm=voxel_mm)})
    if not rows:
        raise InputError("no frame is reconstructed by both runs", mono)
    return {"pairs": len(rows),
            "mono_in_bino": float(np.median([r["a_in_b"] for r in rows])),
            "bino_in_mono": float(np.median([r["b_in_a"] for r in rows])),
            "voxel_mm": voxel_mm, "per_frame": rows}


def _object_points(out: Path, grid: OutputGrid, pair: int, min_height_mm: float,
                   measured_only: bool) -> np.ndarray:
    """``(N, 3)`` belt-frame points of one pair above ``min_height_mm``."""
    name = f"{pair:06d}"
    height = np.load(out / "height_mm" / f"{name}.npy")
    keep = np.nan_to_num(height, nan=0.0) > min_height_mm
    if measured_only:
        keep &= measured_pixels(out, pair, height.shape)
    return grid.xyz_belt_mm(height)[keep]


def measured_pixels(out: str | Path, pair: int, shape: tuple[int, ...]) -> np.ndarray:
    """``(H, W)`` bool: the pixels of a pair the matcher measured (not FILLED by interpolation).

    All True when the run wrote no validity maps.
    """
    validity = read_validity(out, pair, shape)
    if validity is None:
        return np.ones(shape, bool)
    return (validity & int(FILLED)) == 0


def format_report(result: dict[str, Any]) -> str:
    """A short human-readable report."""
    lines = [f"pairs evaluated: {result['pairs']}"]
    truth = result.get("truth") or {}
    if truth.get("matches") is False:
        lines.append(f"WARNING: scored against {truth['path']}, the truth of another clip "
                     "(--force)")
    elif truth and truth.get("matches") is None:
        lines.append(f"note: could not check that {truth['path']} is this run's truth (the "
                     "run recorded no clip fingerprint)")
    for key, label in (("height_error_objects", "height error on objects"),
                       ("height_error_belt", "height error on belt")):
        s = result.get(key)
        if s and s["n"]:
            lines.append(f"{label}: median {s['median_mm']:+.2f} mm, IQR {s['iqr_mm']:.2f} mm, "
                         f"|e| p95 {s['p95_abs_mm']:.2f} mm, RMS {s['rms_mm']:.2f} mm "
                         f"(n={s['n']})")
    lines.append(f"object coverage: {100 * result['object_coverage']:.1f} % of object pixels, "
                 f"{100 * result.get('object_coverage_visible', 0.0):.1f} % of those in view "
                 "in both frames of their pair")
    if "object_lost" in result:
        lines.append(f"object pixels lost (> 5 mm high, read missing, > 20 mm off or < 2 mm): "
                     f"{100 * result['object_lost_visible']:.2f} % of those in view in both "
                     f"frames ({100 * result['object_lost']:.2f} % of all)")
    p = result["precision_near_centre"]
    if p["n"]:
        lines.append(f"z precision near the optical centre: IQR {p['z_iqr_mm']:.2f} mm "
                     f"(+/-{p['z_iqr_half_mm']:.2f} mm) over {p['pairs']} pairs")
    else:
        lines.append("z precision near the optical centre: no object passed the centre")
    for oid, o in result["objects"].items():
        b, t = o["bbox_mm"], o["bbox_truth_mm"]
        lines.append(
            f"object {oid} ({o['kind']}, {o['pairs']} pairs): cloud-to-CAD median "
            f"{o['cloud_to_cad_median_mm']:.2f} mm, IQR {o['cloud_to_cad_iqr_mm']:.2f} mm, max "
            f"{o['cloud_to_cad_max_mm']:.2f} mm; bbox {b[0]:.1f} x {b[1]:.1f} x {b[2]:.1f} mm "
            f"(truth {t[0]:.1f} x {t[1]:.1f} x {t[2]:.1f})")
        if "bbox_5mm_mm" in o:
            b5, t5 = o["bbox_5mm_mm"], o["bbox_5mm_truth_mm"]
            lines.append(
                f"  points > 5 mm: {b5[0]:.1f} x {b5[1]:.1f} x {b5[2]:.1f} mm, the truth seen "
                f"the same way {t5[0]:.1f} x {t5[1]:.1f} x {t5[2]:.1f} (median difference "
                + " / ".join(f"{v:+.1f}" for v in o["bbox_5mm_error_mm"]) + " mm)")
        if "own_bbox_5mm_mm" in o:
            b6 = o["own_bbox_5mm_mm"]
            lines.append(
                f"  as the run outlined it: cloud-to-CAD median "
                f"{o['own_cloud_to_cad_median_mm']:.2f} mm "
                f"(p95 {o['own_cloud_to_cad_p95_mm']:.2f}),"
                f" {100 * o['own_outside_truth']:.1f} % of its points outside the true outline, "
                f"points > 5 mm {b6[0]:.1f} x {b6[1]:.1f} x {b6[2]:.1f} mm (median difference "
                + " / ".join(f"{v:+.1f}" for v in o["own_bbox_5mm_error_mm"]) + " mm)")
    return "\n".join(lines)
