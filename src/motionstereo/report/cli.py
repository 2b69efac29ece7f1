"""``motionstereo report OUT``: (re)write a finished run's ``OUT/report.html``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from motionstereo.report import write_report
from motionstereo.report.html import report_size_note


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``report``."""
    parser.add_argument("out", type=Path, help="output folder of a finished `motionstereo run` "
                        "or `run-binocular`, or a `motionstereo batch` root (ROOT/report.html: "
                        "the batch's report)")
    parser.add_argument("--output", type=Path, metavar="FILE",
                        help="write the page here instead of OUT/report.html")


def run(args: argparse.Namespace) -> int:
    """Write the report; a missing matplotlib is an error naming the extra to install."""
    path = write_report(args.out, path=args.output)
    print(f"report -> {path} ({report_size_note(path)})", file=sys.stderr)
    return 0
