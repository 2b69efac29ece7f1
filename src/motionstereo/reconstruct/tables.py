"""Plain-text tables of a run's objects for the commands that print them (``run``,
``models``, ``evaluate``): the tracks' measurements and the models' accuracy against CAD.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def format_tracks(tracks: list[dict[str, Any]], *, skipped: bool, out: Path) -> str:
    """A table of the tracks' measurements."""
    lines = [f"{len(tracks)} object(s){' (already done)' if skipped else ''} -> "
             f"{out / 'tracks.csv'}",
             f"{'track':>6} {'pairs':>5} {'length':>7} {'width':>7} {'height':>7}  "
             f"{'model L x W x H':>19} {'volume_cm3':>10} {'points':>7}"]

    def mm(v: float | None) -> str:
        return "-" if v is None else f"{v:.1f}"

    for t in tracks:
        vol = t["model_volume_mm3"]
        model = (f"{mm(t['model_length_mm'])} x {mm(t['model_width_mm'])} x "
                 f"{mm(t['model_height_mm'])}")
        lines.append(f"{t['track_id']:>6} {t['pairs']:>5} {mm(t['length_mm']):>7} "
                     f"{mm(t['width_mm']):>7} {mm(t['max_height_mm']):>7}  {model:>19} "
                     f"{'-' if vol is None else f'{vol / 1000:.1f}':>10} "
                     f"{t['model_points']:>7}")
    lines.append("(mm; length, width, height: median over the pairs that see the whole "
                 "object; model: the object fused over all its pairs)")
    merged = [t for t in tracks if (t.get("merged_pairs") or 0) > 0]
    if merged:
        lines.append("not one object? " + "; ".join(
            f"track {t['track_id']}: two or more separate tops in {t['merged_pairs']} of "
            f"{t['pairs']} pair(s)" for t in merged)
            + " (objects touching read as one, or broken heights: merged_pairs of tracks.csv)")
    return "\n".join(lines)


def format_model_scores(scores: dict[str, dict[str, Any]]) -> str:
    """The models' accuracy against the CAD meshes."""
    lines = ["models against CAD:"]
    for tid, s in scores.items():
        lines.append(f"  track {tid} ({s['kind']} {s['object']}): {s['points']} points, "
                     f"median {s['median_mm']:.2f} mm, IQR {s['iqr_mm']:.2f}, max "
                     f"{s['max_mm']:.2f}; {100 * s['completeness']:.1f} % of the surface "
                     f"within 2 mm")
    return "\n".join(lines)
