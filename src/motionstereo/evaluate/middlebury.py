"""Middlebury stereo data (2014 MiddEval3 and the 2001-2006 sets) and the official metrics.

Metrics follow the Middlebury v3 SDK (``evaldisp.cpp``), see ``docs/METRICS.md``: pixels with
unknown ground truth are skipped; a hole (NaN / inf) in the result is *invalid*; other values are
clipped to ``[0, max_disparity]``; ``bad_t`` counts valid pixels with ``|d - gt| > t``;
the dense score is ``(bad + invalid) / n``; avgerr, rms and the error quantiles are over the
valid pixels.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from motionstereo.errors import InputError
from motionstereo.io.pfm import read_pfm

THRESHOLDS: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0)

#: MiddEval3 training weights for averages (all others 1.0)
TRAINING_WEIGHTS: dict[str, float] = {
    "PianoL": 0.5,
    "Playroom": 0.5,
    "Playtable": 0.5,
    "Shelves": 0.5,
    "Vintage": 0.5,
}

# 2001-2006 sets: (left, right, ground truth, scale, ndisp, non-occluded mask or None)
_OLD_SETS: dict[str, tuple[str, str, str, float, int, str | None]] = {
    "Tsukuba": ("imL.png", "imR.png", "truedisp.pgm", 16.0, 16, "nonocc.png"),
    "Venus": ("im2.ppm", "im6.ppm", "disp2.pgm", 8.0, 20, None),
    "sawtooth": ("im2.ppm", "im6.ppm", "disp2.pgm", 8.0, 20, None),
    "Cones": ("imL.png", "imR.png", "disp2.png", 4.0, 60, None),
    "Teddy": ("imL.png", "imR.png", "disp2.png", 4.0, 60, None),
}
for _name in ("Aloe", "Art", "Books", "Dolls", "Moebius", "Reindeer"):
    _OLD_SETS[_name] = ("view1.png", "view5.png", "disp1.png", 3.0, 80, None)


@dataclass(frozen=True)
class StereoScene:
    """One rectified pair with ground truth.

    Attributes:
        name: scene name, e.g. ``"MiddEval3/Teddy"``.
        left, right: ``(H, W, 3)`` uint8 BGR images.
        gt_disparity: ``(H, W)`` float32 disparity of the left image, pixels; ``inf`` unknown.
        nonocc_mask: ``(H, W)`` bool non-occluded pixels, or None when the set has no mask.
        ndisp: the set's disparity range ``[0, ndisp]`` (used for clipping).
        calib: parsed ``calib.txt`` (2014 sets), else empty.
        weight: weight of the scene in averages.
    """

    name: str
    left: np.ndarray
    right: np.ndarray
    gt_disparity: np.ndarray
    nonocc_mask: np.ndarray | None
    ndisp: int
    calib: dict[str, object] = field(default_factory=dict)
    weight: float = 1.0


def read_calib(path: str | Path) -> dict[str, object]:
    """Parse a Middlebury 2014 ``calib.txt`` (tolerates stray spaces around keys and values).

    Returns:
        ``{"cam0": (3, 3) float64, "cam1": ..., "doffs": float, "baseline": float (mm),
        "width": int, "height": int, "ndisp": int, ...}``.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path) from None
    out: dict[str, object] = {}
    for raw in text.splitlines():
        if "=" not in raw:
            continue
        key, _, value = raw.partition("=")
        key, value = key.strip(), value.strip()
        if not key:
            continue
        if value.startswith("["):
            nums = [float(v) for v in re.split(r"[\s;\[\]]+", value) if v]
            if len(nums) != 9:
                raise InputError(f"{key} must hold 9 numbers, got {len(nums)}", path)
            out[key] = np.array(nums, dtype=np.float64).reshape(3, 3)
        else:
            try:
                num = float(value)
            except ValueError:
                out[key] = value
                continue
            out[key] = (
                int(num)
                if key in ("width", "height", "ndisp", "isint", "vmin", "vmax") and num.is_integer()
                else num
            )
    for key in ("cam0", "ndisp"):
        if key not in out:
            raise InputError(f"calib.txt lacks {key!r}", path)
    return out


def _imread(path: Path, flags: int = cv2.IMREAD_COLOR) -> np.ndarray:
    img = cv2.imread(str(path), flags)
    if img is None:
        raise InputError("cannot read image", path)
    return img


def load_scene(path: str | Path, *, gt_root: str | Path | None = None) -> StereoScene:
    """Load a Middlebury scene folder of either generation.

    Args:
        path: ``.../MiddEval3/trainingQ/<scene>`` (with ``im0.png``, ``im1.png``, ``calib.txt``)
            or ``.../MiddEval2/<scene>``.
        gt_root: folder holding ``<scene>/disp0GT.pfm`` for 2014 sets; default: the
            ``MiddEval3GT`` tree beside ``MiddEval3`` or the scene folder itself.

    Returns:
        :class:`StereoScene`.
    """
    path = Path(path)
    if (path / "im0.png").exists():
        calib = read_calib(path / "calib.txt")
        candidates = [path]
        if gt_root is not None:
            candidates.insert(0, Path(gt_root) / path.name)
        parts = list(path.parts)
        if "MiddEval3" in parts:
            i = len(parts) - 1 - parts[::-1].index("MiddEval3")
            candidates.append(Path(*parts[:i], "MiddEval3GT", *parts[i + 1 :]))
        gt_dir = next((c for c in candidates if (c / "disp0GT.pfm").exists()), None)
        if gt_dir is None:
            raise InputError("no disp0GT.pfm found for the scene", path)
        gt = read_pfm(gt_dir / "disp0GT.pfm")
        if gt.ndim != 2:
            raise InputError("disp0GT.pfm must have one channel", gt_dir / "disp0GT.pfm")
        gt = np.where(np.isfinite(gt), gt, np.inf).astype(np.float32)
        mask = None
        if (gt_dir / "mask0nocc.png").exists():
            mask = _imread(gt_dir / "mask0nocc.png", cv2.IMREAD_GRAYSCALE) == 255
        left, right = _imread(path / "im0.png"), _imread(path / "im1.png")
        return StereoScene(
            f"MiddEval3/{path.name}",
            left,
            right,
            gt,
            mask,
            int(calib["ndisp"]),
            calib,
            TRAINING_WEIGHTS.get(path.name, 1.0),
        )
    if path.name in _OLD_SETS:
        lname, rname, gname, scale, ndisp, mname = _OLD_SETS[path.name]
        left, right = _imread(path / lname), _imread(path / rname)
        raw = _imread(path / gname, cv2.IMREAD_GRAYSCALE).astype(np.float32)
        gt = np.where(raw > 0, raw / np.float32(scale), np.inf).astype(np.float32)
        mask = None
        if mname is not None and (path / mname).exists():
            mask = _imread(path / mname, cv2.IMREAD_GRAYSCALE) == 255
        return StereoScene(f"MiddEval2/{path.name}", left, right, gt, mask, ndisp)
    raise InputError("not a known Middlebury scene folder", path)


def list_scenes(root: str | Path) -> list[Path]:
    """Scene folders under a Middlebury data root.

    Finds ``MiddEval3/<split>/<scene>`` (with ``im0.png``) and ``MiddEval2/<scene>``.
    """
    root = Path(root)
    if not root.is_dir():
        raise InputError("Middlebury data folder not found", root)
    found = sorted(p.parent for p in root.glob("MiddEval3/*/*/im0.png"))
    found += sorted(p for p in (root / "MiddEval2").glob("*") if p.name in _OLD_SETS)
    return found


@dataclass(frozen=True)
class DisparityMetrics:
    """Middlebury scores of one disparity map over one mask (fractions, not percent).

    Attributes:
        n: pixels evaluated (mask and known ground truth).
        density: valid (non-hole) share of them.
        bad_dense: ``{t: (bad_t + invalid) / n}``, holes counted as bad.
        bad_valid: ``{t: bad_t / valid}``, over the produced pixels only.
        avgerr, rms: mean and RMS of ``|d - gt|`` over valid pixels, pixels.
        a50, a90, a95, a99: quantiles of ``|d - gt|`` over valid pixels, pixels.
    """

    n: int
    density: float
    bad_dense: dict[float, float]
    bad_valid: dict[float, float]
    avgerr: float
    rms: float
    a50: float
    a90: float
    a95: float
    a99: float


def evaluate_disparity(
    disparity: np.ndarray,
    gt_disparity: np.ndarray,
    *,
    mask: np.ndarray | None = None,
    max_disparity: float | None = None,
    thresholds: tuple[float, ...] = THRESHOLDS,
) -> DisparityMetrics:
    """Score a disparity map against ground truth as the Middlebury SDK does.

    Args:
        disparity: ``(h, w)`` float disparity, pixels, NaN/inf = hole; a lower resolution than
            the ground truth is upsampled by nearest neighbour and its values scaled.
        gt_disparity: ``(H, W)`` float ground truth, pixels; ``inf``/NaN = unknown.
        mask: ``(H, W)`` bool pixels to score (e.g. non-occluded); None = all known pixels.
        max_disparity: clip valid disparities to ``[0, max_disparity]`` (at GT resolution);
            None = no clipping.
        thresholds: error thresholds, pixels.

    Returns:
        :class:`DisparityMetrics`.
    """
    if not isinstance(disparity, np.ndarray) or disparity.ndim != 2:
        raise InputError("disparity must be a 2-D array")
    if not isinstance(gt_disparity, np.ndarray) or gt_disparity.ndim != 2:
        raise InputError("ground truth must be a 2-D array")
    d = disparity.astype(np.float32)
    if d.shape != gt_disparity.shape:
        sy = gt_disparity.shape[0] / d.shape[0]
        sx = gt_disparity.shape[1] / d.shape[1]
        if not math.isclose(sx, sy, rel_tol=0.02):
            raise InputError(
                f"disparity {d.shape} and ground truth {gt_disparity.shape} differ in aspect"
            )
        d = cv2.resize(d, gt_disparity.shape[::-1], interpolation=cv2.INTER_NEAREST) * sx
    known = np.isfinite(gt_disparity)
    if mask is not None:
        if mask.shape != gt_disparity.shape:
            raise InputError(f"mask {mask.shape} and ground truth {gt_disparity.shape} differ")
        known &= mask.astype(bool)
    n = int(np.count_nonzero(known))
    if n == 0:
        raise InputError("no pixel with ground truth to evaluate")
    dv = d[known]
    gv = gt_disparity[known].astype(np.float32)
    valid = np.isfinite(dv)
    nvalid = int(np.count_nonzero(valid))
    dv = dv[valid]
    if max_disparity is not None:
        dv = np.clip(dv, 0.0, float(max_disparity))
    err = np.abs(dv - gv[valid]).astype(np.float64)
    invalid = n - nvalid
    bad_dense, bad_valid = {}, {}
    for t in thresholds:
        bad = int(np.count_nonzero(err > t))
        bad_dense[float(t)] = (bad + invalid) / n
        bad_valid[float(t)] = bad / nvalid if nvalid else float("nan")
    if nvalid:
        q = np.quantile(err, [0.5, 0.9, 0.95, 0.99])
        avg, rms = float(err.mean()), float(np.sqrt(np.mean(err**2)))
    else:
        q = [float("nan")] * 4
        avg = rms = float("nan")
    return DisparityMetrics(
        n,
        nvalid / n,
        bad_dense,
        bad_valid,
        avg,
        rms,
        float(q[0]),
        float(q[1]),
        float(q[2]),
        float(q[3]),
    )


def evaluate_scene(disparity: np.ndarray, scene: StereoScene) -> dict[str, DisparityMetrics]:
    """Scores over all known pixels (``"all"``) and, when the set has a mask, ``"nonocc"``."""
    out = {
        "all": evaluate_disparity(disparity, scene.gt_disparity, max_disparity=float(scene.ndisp))
    }
    if scene.nonocc_mask is not None:
        out["nonocc"] = evaluate_disparity(
            disparity, scene.gt_disparity, mask=scene.nonocc_mask, max_disparity=float(scene.ndisp)
        )
    return out
