"""MC-CNN device check: feature/volume timing, accuracy and CPU-vs-device agreement.

The Python half of ``benchmarks/gpu_check.sh`` (the tests run it with ``--device cpu --quick``).
For each pair it times the network per megapixel and the cost volume, runs the ``mccnn-fast``
(and, unless ``--quick`` on a CPU, ``mccnn-accurate``) presets next to OpenCV SGBM HH, and
checks that the PyTorch cost volume computed on the device agrees with the one computed on the
CPU (on a crop, to keep the CPU side short). Pairs: the Middlebury 2014 quarter-size scenes
when ``--data`` holds them, else a synthetic textured pair with a known disparity.

Usage::

    python benchmarks/mccnn_check.py [--device auto|cpu|cuda] [--quick] [--data DIR]
        [--scenes ArtL,Teddy]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = ROOT.parent / "shared" / "data" / "middlebury"
QUICK_SCENES = ("ArtL",)


@dataclass(frozen=True)
class Pair:
    """A rectified pair with ground truth (``inf`` = unknown) and its disparity range."""

    name: str
    left: np.ndarray
    right: np.ndarray
    gt: np.ndarray
    ndisp: int


def synthetic_pair(height: int = 240, width: int = 320, disparity: int = 12) -> Pair:
    """Blurred random texture with a fronto-parallel square in front of a plane.

    Background disparity ``disparity``, square ``disparity + 8``; occluded pixels unknown.
    """
    rng = np.random.default_rng(7)
    tex = cv2.GaussianBlur(rng.integers(0, 256, (height, width + 64), np.uint8), (0, 0), 1.2)
    fg = cv2.GaussianBlur(rng.integers(0, 256, (height, width + 64), np.uint8), (0, 0), 1.2)
    d_bg, d_fg = disparity, disparity + 8
    y0, y1, x0, x1 = height // 4, 3 * height // 4, width // 3, 2 * width // 3
    left = tex[:, 32 : 32 + width].copy()
    right = tex[:, 32 + d_bg : 32 + d_bg + width].copy()
    left[y0:y1, x0:x1] = fg[y0:y1, x0:x1]
    right[y0:y1, x0 - d_fg : x1 - d_fg] = fg[y0:y1, x0:x1]
    gt = np.full((height, width), float(d_bg), np.float32)
    gt[y0:y1, x0:x1] = d_fg
    gt[y0:y1, x1 : x1 + (d_fg - d_bg)] = np.inf  # occluded in the right image
    gt[:, :d_fg] = np.inf
    return Pair("synthetic", left, right, gt, d_fg + 8)


def load_pairs(data: Path | None, scenes: list[str]) -> list[Pair]:
    """Middlebury 2014 quarter-size pairs under ``data`` (all, or those named in ``scenes``);
    a synthetic pair when there are none."""
    pairs: list[Pair] = []
    if data is not None and data.is_dir():
        from motionstereo.evaluate.middlebury import list_scenes, load_scene

        for path in list_scenes(data):
            if path.parent.name != "trainingQ" or (scenes and path.name not in scenes):
                continue
            sc = load_scene(path)
            pairs.append(Pair(sc.name, sc.left, sc.right, sc.gt_disparity, int(sc.ndisp)))
    return pairs or [synthetic_pair()]


def bad_dense(disp: np.ndarray, gt: np.ndarray, ndisp: int, threshold: float = 2.0) -> float:
    """Dense bad-``threshold`` over pixels with ground truth (holes count as bad)."""
    from motionstereo.evaluate.middlebury import evaluate_disparity

    met = evaluate_disparity(disp, gt, max_disparity=float(ndisp))
    return float(met.bad_dense[threshold])


def sgbm_hh(left: np.ndarray, right: np.ndarray, num_d: int) -> np.ndarray:
    """OpenCV SGBM HH with the project's reference settings; NaN where invalid."""
    m = cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=num_d, blockSize=5, P1=8 * 3 * 25, P2=32 * 3 * 25,
        disp12MaxDiff=-1, uniquenessRatio=10, speckleWindowSize=100, speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_HH,
    )
    raw = m.compute(left, right)
    disp = raw.astype(np.float32) / 16.0
    disp[raw < 0] = np.nan
    return disp


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        import torch

        torch.cuda.synchronize()


def agreement(
    pair: Pair, device: str, architecture: str, *, crop: tuple[int, int] = (96, 160),
    num_d: int = 48,
) -> dict[str, float]:
    """Max |cost_device - cost_cpu| and the share of equal WTA winners on a crop.

    On a CPU-only run both sides are CPU volumes computed with different chunk sizes, which
    still checks that chunking does not change the result.
    """
    from motionstereo.stereo.cost.mccnn import MCCNNCost

    h, w = min(crop[0], pair.left.shape[0]), min(crop[1], pair.left.shape[1])
    left, right = pair.left[:h, :w], pair.right[:h, :w]
    num_d = min(num_d, w)
    ref = MCCNNCost(architecture=architecture, device="cpu", backend="torch")
    other = MCCNNCost(architecture=architecture, device=device, backend="torch",
                      max_chunk_elements=1 << 16 if device == "cpu" else 1 << 24)
    v_cpu = ref.volume(ref.features(left), ref.features(right), 0, num_d)
    v_dev = other.volume(other.features(left), other.features(right), 0, num_d)
    return {
        "max_abs_cost_diff": float(np.max(np.abs(v_cpu - v_dev))),
        "wta_equal_share": float(np.mean(v_cpu.argmin(2) == v_dev.argmin(2))),
        "finite": bool(np.isfinite(v_dev).all()),
    }


def run_check(
    *, device: str = "auto", quick: bool = False, data: Path | None = DEFAULT_DATA,
    scenes: list[str] | None = None, accurate: bool | None = None,
) -> dict[str, Any]:
    """Run the check and return its figures (also what :func:`main` prints).

    Args:
        device: ``"auto"``, ``"cpu"`` or ``"cuda"`` for the networks.
        quick: one small scene (ArtL) and no accurate network on a CPU.
        data: Middlebury data root (``MiddEval3/trainingQ/...``); None = synthetic pair only.
        scenes: scene names to run (default: all, or ArtL when ``quick``).
        accurate: run ``mccnn-accurate`` too (default: on CUDA, or on a CPU without ``quick``).

    Returns:
        ``{"device", "torch", "scenes": [...per scene...], "average": {...},
        "agreement": {"fast": ..., "accurate": ...}}``.
    """
    import torch

    from motionstereo.stereo import DenseMatcher
    from motionstereo.stereo.cost.mccnn import preset_accurate, preset_fast, resolve_device

    dev = resolve_device(device)
    if accurate is None:
        accurate = dev.startswith("cuda") or not quick
    names = list(scenes or (QUICK_SCENES if quick else ()))
    pairs = load_pairs(data, names)
    info: dict[str, Any] = {
        "device": dev,
        "device_name": torch.cuda.get_device_name(0) if dev.startswith("cuda") else "cpu",
        "torch": torch.__version__,
        "scenes": [],
    }
    presets = {"mccnn-fast": preset_fast(device=dev, backend="torch")}
    if dev == "cpu":
        presets["mccnn-fast-onnx"] = preset_fast(device="cpu", backend="onnx")
    if accurate:
        presets["mccnn-accurate"] = preset_accurate(device=dev)
    matchers = {k: DenseMatcher(v) for k, v in presets.items()}
    for m in matchers.values():  # warm-up: numba compilation, cuDNN autotune
        m.match(pairs[0].left[:48, :96], pairs[0].right[:48, :96], min_disparity=0,
                num_disparities=16)
    for pair in pairs:
        num_d = int(math.ceil(pair.ndisp / 16.0) * 16)
        mpx = pair.left.shape[0] * pair.left.shape[1] / 1e6
        row: dict[str, Any] = {"scene": pair.name, "mpx": mpx, "num_disparities": num_d}
        t0 = time.perf_counter()
        d = sgbm_hh(pair.left, pair.right, num_d)
        row["sgbm-hh"] = {"bad2": bad_dense(d, pair.gt, pair.ndisp),
                          "time_s": time.perf_counter() - t0}
        for name, m in matchers.items():
            cost = m.cost
            f0, v0 = cost.feature_seconds, cost.volume_seconds
            _sync(dev)
            t0 = time.perf_counter()
            res = m.match(pair.left, pair.right, min_disparity=0, num_disparities=num_d)
            _sync(dev)
            row[name] = {
                "bad2": bad_dense(res.disparity_px, pair.gt, pair.ndisp),
                "time_s": time.perf_counter() - t0,
                "feature_s_per_mpx": (cost.feature_seconds - f0) / (2 * mpx),
                "volume_s": cost.volume_seconds - v0,
                "stages_s": {k: round(v, 4) for k, v in res.timings_s.items()},
            }
        info["scenes"].append(row)
    methods = [k for k in info["scenes"][0] if isinstance(info["scenes"][0][k], dict)]
    info["average"] = {
        k: {f: float(np.mean([r[k][f] for r in info["scenes"]]))
            for f in info["scenes"][0][k] if f != "stages_s"}
        for k in methods
    }
    info["agreement"] = {"fast": agreement(pairs[0], dev, "fast")}
    if accurate:
        info["agreement"]["accurate"] = agreement(pairs[0], dev, "accurate",
                                                  crop=(48, 96), num_d=24)
    return info


def format_report(info: dict[str, Any]) -> str:
    """Human-readable table of :func:`run_check`'s figures."""
    lines = [f"# MC-CNN check on {info['device']} ({info['device_name']}), torch {info['torch']}"]
    lines.append(f"{'scene':22s} {'method':16s} {'bad2.0':>7s} {'time_s':>8s} "
                 f"{'feat_s/MP':>9s} {'volume_s':>8s}")
    for row in info["scenes"]:
        for k, v in row.items():
            if isinstance(v, dict):
                lines.append(f"{row['scene']:22s} {k:16s} {v['bad2']:7.4f} {v['time_s']:8.3f} "
                             f"{v.get('feature_s_per_mpx', float('nan')):9.3f} "
                             f"{v.get('volume_s', float('nan')):8.3f}")
    lines.append(f"average over {len(info['scenes'])} scene(s):")
    hh = info["average"]["sgbm-hh"]["bad2"]
    for k, v in info["average"].items():
        lines.append(f"  {k:16s} bad2.0 {v['bad2']:.4f} ({v['bad2'] / hh:.3f} x SGBM HH) "
                     f"time {v['time_s']:.3f} s"
                     + (f", features {v['feature_s_per_mpx']:.3f} s/MP"
                        if "feature_s_per_mpx" in v else ""))
    for arch, a in info["agreement"].items():
        lines.append(f"agreement {arch:8s} cpu vs {info['device']}: max |dcost| "
                     f"{a['max_abs_cost_diff']:.2e}, equal WTA {a['wta_equal_share']:.4f}, "
                     f"finite {a['finite']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"))
    p.add_argument("--quick", action="store_true", help="one small scene, fast network only")
    p.add_argument("--data", default=str(DEFAULT_DATA), help="Middlebury data root")
    p.add_argument("--scenes", default="", help="comma-separated 2014 quarter-size scenes")
    p.add_argument("--json", default="", help="also write the figures to this JSON file")
    args = p.parse_args(argv)
    data = Path(args.data)
    if not data.is_dir():
        print(f"# {data} not found: using a synthetic pair", file=sys.stderr)
    info = run_check(device=args.device, quick=args.quick, data=data,
                     scenes=[s for s in args.scenes.split(",") if s])
    print(format_report(info), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(info, indent=1))
    ok = all(a["finite"] and a["max_abs_cost_diff"] < 1e-2 for a in info["agreement"].values())
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
