"""``motionstereo export OUT --format viame-csv|coco|ply-objects [--output PATH]``."""

from __future__ import annotations

import argparse
from pathlib import Path

from motionstereo.export import FORMATS, IMAGES, export_run


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``export``."""
    parser.add_argument("out", type=Path, help="output folder of a finished run")
    parser.add_argument("--format", required=True, choices=list(FORMATS),
                        help="viame-csv: VIAME/DIVE detection CSV with lengths; coco: COCO "
                        "detection JSON with masks and measurements; ply-objects: one PLY per "
                        "object (its fused model, else cut from each pair's cloud)")
    parser.add_argument("--output", type=Path,
                        help="file to write (a folder for ply-objects); default "
                        + ", ".join(f"OUT/{v} ({k})" for k, v in FORMATS.items()))
    parser.add_argument("--image", choices=list(IMAGES), default="camera",
                        help="viame-csv: boxes in the camera's own frames (default) or in the "
                        "run's aligned frames colour/<pair>.png")


def run(args: argparse.Namespace) -> int:
    """Run the sub-command."""
    written = export_run(args.out, args.format, args.output, image=args.image)
    print(f"{args.format} -> {written}")
    return 0
