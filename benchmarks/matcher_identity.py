"""Byte-identity of ``DenseMatcher`` outputs across a refactor (issue 14).

``save`` runs every preset and cost on a few pairs (two real Middlebury pairs, a rendered belt
pair, an exact synthetic pair) through the fused SGM path, the non-fused SGM path, the Zbontar
rule and the no-SGM path, and writes disparity, confidence and validity flags to one ``.npz``;
``check`` reruns the same cases and compares them with ``np.array_equal`` (NaN-aware), printing
the largest absolute disparity/confidence difference of any case that differs.

Usage::

    python benchmarks/matcher_identity.py save  /tmp/matcher_ref.npz [--mccnn]
    python benchmarks/matcher_identity.py check /tmp/matcher_ref.npz [--mccnn]
    python benchmarks/matcher_identity.py save /tmp/mccnn_ref.npz --mccnn --only mccnn
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from motionstereo.stereo.matcher import DenseMatcher, MatcherConfig, get_preset

DATA = Path(__file__).resolve().parents[1] / "../shared/data/middlebury/MiddEval3/trainingQ"
PAIR_CACHE = Path("/tmp/matcher_identity_pairs.npz")


def _middlebury(scene: str, rows: int = 200) -> tuple[np.ndarray, np.ndarray, int, int]:
    """The top ``rows`` rows of a quarter-size Middlebury scene and its disparity range."""
    folder = DATA / scene
    left = cv2.imread(str(folder / "im0.png"), cv2.IMREAD_COLOR)
    right = cv2.imread(str(folder / "im1.png"), cv2.IMREAD_COLOR)
    if left is None or right is None:
        raise SystemExit(f"{folder}: im0.png/im1.png not readable")
    calib = (folder / "calib.txt").read_text()
    found = re.search(r"ndisp\s*=\s*(\d+)", calib)
    if found is None:
        raise SystemExit(f"{folder / 'calib.txt'}: no ndisp")
    ndisp = int(found.group(1))
    return left[:rows], right[:rows], 0, ndisp


def _rendered() -> tuple[np.ndarray, np.ndarray, int, int]:
    """Two consecutive frames of a rendered lab belt (belt along x), cached across runs."""
    if PAIR_CACHE.exists():
        z = np.load(PAIR_CACHE)
        return z["left"], z["right"], int(z["min_d"]), int(z["num_d"])
    from motionstereo.synth import Renderer, load_scene

    cam = {"image_size": [320, 180], "focal_px": [250.0, 250.0],
           "principal_point_px": [159.5, 89.5], "tilt_deg": [0.0, 0.0],
           "distortion": [0.0] * 5, "belt_direction_deg": 0.0, "line_time_s": 0.0,
           "motion_blur_samples": 1, "exposure_s": 0.0005}
    r = Renderer(load_scene("lab-sd", {"frames": 2, "camera": cam}))
    f0, _ = r.render(0.2)
    f1, _ = r.render(0.2 + 1 / 10)
    # belt moves +x in the image: the earlier frame is the right image of the pair
    left, right = f1[..., ::-1].copy(), f0[..., ::-1].copy()
    np.savez_compressed(PAIR_CACHE, left=left, right=right, min_d=-4, num_d=32)
    return left, right, -4, 32


def _synthetic() -> tuple[np.ndarray, np.ndarray, int, int]:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests/stereo"))
    from stereo_pairs import synthetic_pair

    left, right, _ = synthetic_pair(96, 192, 7.3, 0.02, seed=3)
    return left, right, 0, 24


def _configs(mccnn: bool) -> Iterator[tuple[str, MatcherConfig]]:
    for preset in ("default", "accurate", "motion", "motion-precise"):
        base = get_preset(preset)
        yield f"{preset}", base
        yield f"{preset}+unfused", base.replace(agg_after_iterations=1)
        yield f"{preset}+zbontar", base.replace(sgm_rule="zbontar")
        ad = base.replace(cost="adcensus", cost_params={}, P1=1.0, P2=3.0)
        yield f"{preset}/adcensus", ad
        yield f"{preset}/adcensus+agg", ad.replace(aggregation=True)
        yield f"{preset}/adcensus+unfused", ad.replace(agg_after_iterations=1)
    yield "nosgm", MatcherConfig(sgm_paths=0, lr_check=False, fill=False)
    yield "nosgm+lr", MatcherConfig(sgm_paths=0, uniqueness=0.05)
    yield "8paths+unique+gamma", MatcherConfig(sgm_paths=8, uniqueness=0.1, p2_gamma=8.0)
    yield "parabola+nofill", MatcherConfig(subpixel="parabola", fill=False, median=0)
    yield "none+blur", MatcherConfig(subpixel="none", blur_sigma=1.5, border_cost=None)
    yield "nolr+bilateral", MatcherConfig(lr_check=False, bilateral=True, median=3)
    if mccnn:
        yield "mccnn-fast", get_preset("mccnn-fast")


def _pairs() -> dict[str, tuple[np.ndarray, np.ndarray, int, int]]:
    return {
        "Teddy": _middlebury("Teddy"),
        "Adirondack": _middlebury("Adirondack"),
        "rendered": _rendered(),
        "synthetic": _synthetic(),
    }


def _run(mccnn: bool, only: str | None = None) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    pairs = _pairs()
    for cname, cfg in _configs(mccnn):
        if only is not None and not cname.startswith(only):
            continue
        t0 = time.perf_counter()
        m = DenseMatcher(cfg)
        for pname, (left, right, min_d, num_d) in pairs.items():
            for grey in (False, True):
                if grey and left.ndim == 2:
                    continue
                lt, rt = left, right
                if grey:
                    lt = cv2.cvtColor(left, cv2.COLOR_BGR2GRAY)
                    rt = cv2.cvtColor(right, cv2.COLOR_BGR2GRAY)
                res = m.match(lt, rt, min_disparity=min_d, num_disparities=num_d)
                key = f"{cname}|{pname}|{'grey' if grey else 'colour'}"
                out[f"{key}|disparity"] = res.disparity_px
                out[f"{key}|confidence"] = res.confidence
                out[f"{key}|validity"] = res.validity
        print(f"{cname:28s} {time.perf_counter() - t0:6.1f} s", flush=True)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=("save", "check"))
    ap.add_argument("path", type=Path)
    ap.add_argument("--mccnn", action="store_true", help="include the mccnn-fast preset")
    ap.add_argument("--only", help="only the cases whose name starts with this")
    a = ap.parse_args()
    got = _run(a.mccnn, a.only)
    if a.mode == "save":
        np.savez_compressed(a.path, **got)
        print(f"saved {len(got)} arrays to {a.path}")
        return 0
    ref = {k: v for k, v in np.load(a.path).items() if a.only is None or k.startswith(a.only)}
    bad = 0
    for key in sorted(set(ref) | set(got)):
        if key not in ref or key not in got:
            print(f"MISSING {key}")
            bad += 1
            continue
        x, y = ref[key], got[key]
        if x.dtype != y.dtype or x.shape != y.shape or not np.array_equal(x, y, equal_nan=True):
            fx, fy = np.isfinite(x.astype(np.float64)), np.isfinite(y.astype(np.float64))
            both = fx & fy
            diff = np.abs(x[both].astype(np.float64) - y[both]) if both.any() else np.zeros(1)
            n = int((~np.isclose(x, y, 0, 0, equal_nan=True)).sum()) if x.shape == y.shape else -1
            print(f"DIFF {key}: {n} px differ, finite/non-finite mismatch "
                  f"{int((fx != fy).sum())}, max |difference| {diff.max():.3g}")
            bad += 1
    print(f"{len(ref)} arrays compared, {bad} differ")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
