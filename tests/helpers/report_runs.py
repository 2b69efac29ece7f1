"""Helpers of the report tests: the run fixture's names, and cheap copies of a run folder."""

from __future__ import annotations

import csv
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

#: in the run folder's name: executed, it would set the page's title
HOSTILE_NAME = "run <img src=x onerror=\"document.title='pwned'\">"


@dataclass(frozen=True)
class ReportRun:
    """The rendered clip and the run made of it."""

    clip: Path
    out: Path

    def cli_inputs(self) -> list[str]:
        """``CLIP --camera ... --belt ...`` of ``motionstereo run``."""
        return [str(self.clip / "clip.mp4"), "--camera", str(self.clip / "camera.yaml"),
                "--belt", str(self.clip / "belt.yaml")]


def linked_copy(src: Path, dst: Path) -> Path:
    """A copy of a run folder made of hard links (cheap); replace a file with
    :func:`rewrite`, never write into it (that would change the original)."""
    shutil.copytree(src, dst, copy_function=os.link)
    (dst / "report.html").unlink(missing_ok=True)
    return dst


def rewrite(path: Path, text: str) -> None:
    """Replace a file of a :func:`linked_copy` (unlinked first: the original stays)."""
    path.unlink(missing_ok=True)
    path.write_text(text, encoding="utf-8")


def read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """Header and rows of a CSV file, as text."""
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
        return list(reader.fieldnames or []), rows
