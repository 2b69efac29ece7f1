"""Issue 13's accuracy table: objects textured like their belt, default command, no flags.

Renders each scene once (cached in ``--work``), runs the default pipeline (``--segmentation
auto``, ``--foreground auto``) and, for comparison in the same process, the colour mode that
was the default before (``--foreground colour``), and prints the figures issue 13 sets
targets for: object pixels lost (true height > 5 mm and missing, > 20 mm off or read below
2 mm; over the pixels in view in both frames of their pair), |height error| p95 and RMS,
cloud-to-CAD median and the per-pair bounding box of each object, inside its true outline
and, as ``own``, as the run outlined it (the object's own label: what a user measures).

Run: ``.venv/bin/python benchmarks/foreground_accuracy.py [--scenes lab-grey,mixed-grey]``
(about 3 minutes per 1280x720 scene on 2 cores; ``lab-grey-sd`` for a quick look).
Targets (issue 13, 1280x720): lost <= 0.5 %, p95 <= 3 mm, RMS <= 2.5 mm, cloud-to-CAD
median <= 0.5 mm.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from motionstereo.evaluate.reconstruction import evaluate_run
from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import make_segmenter_for, run_clip
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry


def _clip(work: Path, scene: str) -> Path:
    folder = work / scene
    if not (folder / "DONE").is_file():
        print(f"rendering {scene} into {folder}", flush=True)
        render_clip(load_scene(scene), folder)
    return folder


def _object_figures(o: dict) -> str:
    """An object's box and cloud-to-CAD inside its true outline, then as the run outlined
    it (its own label: the box of its points > 5 mm, and the share outside the truth)."""
    text = (f"{o['kind']} {o['bbox_mm'][0]:.1f}x{o['bbox_mm'][1]:.1f}x{o['bbox_mm'][2]:.1f} "
            f"(c2c {o['cloud_to_cad_median_mm']:.2f})")
    if "own_bbox_5mm_mm" in o:
        b = o["own_bbox_5mm_mm"]
        text += (f" own {b[0]:.1f}x{b[1]:.1f}x{b[2]:.1f} (c2c "
                 f"{o['own_cloud_to_cad_median_mm']:.2f}, {100 * o['own_outside_truth']:.0f} %"
                 " outside)")
    return text


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--work", type=Path, default=Path("out/bench-foreground"))
    parser.add_argument("--scenes", default="lab-grey,mixed-grey")
    parser.add_argument("--modes", default="auto,colour")
    args = parser.parse_args()
    rows = []
    for scene in args.scenes.split(","):
        clip = _clip(args.work, scene)
        geometry = true_belt_geometry(clip)
        for mode in args.modes.split(","):
            out = args.work / f"{scene}-{mode}"
            t0 = time.perf_counter()
            summary = run_clip(clip / "clip.mp4", geometry, out, resume=False,
                               config=PipelineConfig(foreground=mode),
                               segmenter=make_segmenter_for("threshold", geometry))
            seconds = time.perf_counter() - t0
            result = evaluate_run(out, clip)
            e = result["height_error_objects"]
            boxes = "; ".join(_object_figures(o) for o in result["objects"].values())
            rows.append((scene, mode, summary["pairs"], 100 * result["object_lost_visible"],
                         e["median_mm"], e["p95_abs_mm"], e["rms_mm"], boxes,
                         summary["pairs"] / seconds))
    print(f"{'scene':12s} {'mode':7s} {'pairs':>5s} {'lost %':>7s} {'median':>7s} "
          f"{'p95':>6s} {'RMS':>6s} {'pairs/s':>7s}  objects: bbox mm (cloud-to-CAD median mm)")
    for scene, mode, pairs, lost, med, p95, rms, boxes, rate in rows:
        print(f"{scene:12s} {mode:7s} {pairs:5d} {lost:7.2f} {med:+7.2f} {p95:6.2f} {rms:6.2f} "
              f"{rate:7.2f}  {boxes}")


if __name__ == "__main__":
    main()
