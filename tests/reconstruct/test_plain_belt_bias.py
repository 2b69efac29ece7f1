"""Plain-belt heights on rendered `sea-fish-round` (issue 19.4): today's bias, pinned.

Targets (issue 19, plain belts): height bias |median| <= 1 mm over fish pixels, |error| p95
<= 4 mm, fish volume within 8 %, length within 1 %. Not met: on a 40-frame full-size render
(2026-12-20) the fish read -3.8 mm (median), p95 16.8 mm, volumes -7 to -19 %, lengths -0.3
to -1.8 %. The travel is not the cause: measured on the fish it is 1.7-2.2 % long, and the
belt-contact correction brings every pair's baseline within 0.3 % of the truth (about 3 mm
of height at the belt, less on the fish); the fish's interiors read 4-6 mm low and the
height noise is wide at every distance from the outline (p95 14-19 mm): the matcher's. With
the true travel the fish would still read -2.2 mm (median); the contact's floor adds -1.5 mm
here (its 3rd percentile suits fins and tails; on `sea` it errs the other way, -0.25 %).
This test holds today's numbers (so a change that moves them is seen, either way) with the
targets above as where they must go.

2026-12-21: with the true travel the fish read -3.00 mm on these 24 frames (the matcher's
part, pinned below). Most of it is the clip's H.264 (crf 28): rendered at crf 8 the fish's
disparities read -0.06 px at the true travel instead of -0.25 to -0.31 px, their IQR 0.35 px
instead of 0.94 (docs/results.md, 2026-12-21: plain-belt heights, the matcher's part;
``benchmarks/plain_belt_heights.py``). Shifting the earlier frame by the exact travel gave
-2.41 mm here but moved the contact floor so that the pipeline's heights did not improve.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import make_segmenter_for, run_clip
from motionstereo.reconstruct.reproject import AlignedCamera
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import load_truth, true_belt_geometry


def _true_travel_px(clip: Path, left: int, right: int, px_per_mm: float) -> float:
    """True belt travel between two delivered frames at the sensor's middle row, px."""
    truth = load_truth(clip)
    mid_row = truth.height_mm(left).shape[0] / 2
    return (truth.belt_mm_at_row(left, mid_row) - truth.belt_mm_at_row(right, mid_row)) * px_per_mm


@pytest.mark.slow
def test_sea_fish_round_plain_belt_bias(tmp_path: Path) -> None:
    clip, out = tmp_path / "clip", tmp_path / "out"
    render_clip(load_scene("sea-fish-round", {"frames": 24}), clip)
    geometry = true_belt_geometry(clip)
    rig = json.loads((clip / "truth" / "rig.json").read_text())
    config = PipelineConfig(target_disparity_px=130.0, max_height_mm=120.0,
                            line_time_s=float(rig["line_time_s"]), pair_stride=2,
                            write_clouds=False)
    summary = run_clip(clip / "clip.mp4", geometry, out, config=config,
                       segmenter=make_segmenter_for("threshold", geometry))
    assert summary["complete"] and summary["pairs"] >= 3
    truth = load_truth(clip)
    from motionstereo.io.products import load_grid

    grid = load_grid(out)
    rows = list(csv.DictReader(open(out / "pairs.csv", newline="")))
    z_b = AlignedCamera.from_geometry(geometry).belt_distance_mm
    errors, at_true = [], []
    for r in rows:
        left, right = int(r["left_frame"]), int(r["right_frame"])
        true_px = _true_travel_px(clip, left, right, geometry.px_per_mm)
        # the objects outrun the belt: their travel is long by their height's share
        assert 0.01 < float(r["travel_px"]) / true_px - 1 < 0.03, (r, true_px)
        baseline_px = float(r["baseline_mm"]) * geometry.px_per_mm
        # the belt contact puts the baseline within 0.4 % (target for 1 mm: 0.08 %) and
        # says how far it may be off
        assert abs(baseline_px / true_px - 1) < 0.004, (r, true_px)
        assert abs(baseline_px - true_px) <= 2 * float(r["baseline_sigma_px"]), (r, true_px)
        assert float(r["baseline_sigma_px"]) < 0.5 * (float(r["travel_px"]) - true_px)
        est = np.load(out / "height_mm" / f"{int(r['pair']):06d}.npy")
        t_height = grid.resample(truth.height_mm(left))
        t_mask = grid.resample(truth.mask(left))
        fish = (t_mask > 0) & (t_mask < 255) & (t_height > 2.0) & np.isfinite(est)
        errors.append((est - t_height)[fish])
        # the matcher's part: the same disparities with the true travel as the baseline
        disparity = baseline_px * z_b / (z_b - est[fish])
        at_true.append(z_b - true_px * z_b / disparity - t_height[fish])
    e = np.concatenate(errors)
    median, p95 = float(np.median(e)), float(np.percentile(np.abs(e), 95))
    median_true = float(np.median(np.concatenate(at_true)))
    print(f"sea-fish-round: median {median:+.2f} mm, p95 |e| {p95:.2f} mm, with the true "
          f"travel {median_true:+.2f} mm")
    # today's bias (target |median| <= 1 mm, p95 <= 4 mm; 2026-12-21: -3.87 mm, 17.5 mm, at
    # the true travel -3.00 mm): if this fails because the heights got better, tighten it
    # towards the targets
    assert -4.4 < median < -3.3
    assert p95 < 19.0
    assert -3.4 < median_true < -2.6
    lengths, volumes = _whole_fish(truth, grid, out)
    assert len(lengths) >= 2
    # target 1 %: the large fish meet it; the 180 mm fish lying across the belt near the
    # entering edge (x -1.0 to -1.2 m) read 157-179 mm per pair, median 10 % short (its
    # tapered ends are low, and at 10 mm of height per pixel of disparity their noisy
    # heights decide where its outline ends)
    assert float(np.median(np.abs(list(lengths.values())))) < 0.025, lengths
    for oid, rel in lengths.items():
        assert abs(rel) < 0.12, (oid, rel)
    for oid, rel in volumes.items():
        # target 8 %: they read low, with the heights (2026-12-21: -18.9, -12.6, -2.5 %)
        assert -0.25 < rel < 0.02, (oid, rel)


def _whole_fish(truth, grid, out: Path) -> tuple[dict[int, float], dict[int, float]]:
    """Relative length and volume errors (median over the pairs) of the fish seen whole,
    apart from others, by truth id."""
    objs = {o["id"]: o for o in truth.objects["objects"]}
    left = {r["pair"]: int(r["left_frame"]) for r in csv.DictReader(open(out / "pairs.csv"))}
    found: dict[int, list[tuple[float, float]]] = {}
    for row in csv.DictReader(open(out / "objects.csv", newline="")):
        if row["whole_in_view"] != "True":
            continue
        ids = grid.resample(truth.mask(left[row["pair"]])).astype(int)
        labels = cv2.imread(str(out / "foreground" / f"{int(row['pair']):06d}.png"),
                            cv2.IMREAD_UNCHANGED)
        inside = [int(i) for i in np.unique(ids[labels == int(row["track_id"])]) if 0 < i < 255]
        if len(inside) == 1:
            found.setdefault(inside[0], []).append((float(row["length_mm"]),
                                                    float(row["volume_mm3"])))
    lengths, volumes = {}, {}
    for oid, values in found.items():
        a = np.asarray(values)
        lengths[oid] = float(np.median(a[:, 0])) / float(objs[oid]["size_mm"][0]) - 1
        volumes[oid] = float(np.median(a[:, 1])) / float(objs[oid]["volume_mm3"]) - 1
    return lengths, volumes
