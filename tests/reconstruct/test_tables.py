"""The text tables that ``run``, ``models`` and ``evaluate`` print."""

from __future__ import annotations

from pathlib import Path

from motionstereo.reconstruct.tables import format_model_scores, format_tracks


def test_tracks_table_has_a_row_per_track_and_dashes_for_unknowns() -> None:
    tracks = [
        {"track_id": 1, "pairs": 5, "length_mm": 190.04, "width_mm": 189.96,
         "max_height_mm": 140.0, "model_length_mm": 191.0, "model_width_mm": 190.0,
         "model_height_mm": 139.5, "model_volume_mm3": 1_684_000.0, "model_points": 5000},
        {"track_id": 2, "pairs": 1, "length_mm": None, "width_mm": None,
         "max_height_mm": 30.0, "model_length_mm": None, "model_width_mm": None,
         "model_height_mm": None, "model_volume_mm3": None, "model_points": 0},
    ]
    lines = format_tracks(tracks, skipped=True, out=Path("out")).splitlines()
    assert lines[0] == f"2 object(s) (already done) -> {Path('out') / 'tracks.csv'}"
    assert lines[2].split() == ["1", "5", "190.0", "190.0", "140.0", "191.0", "x", "190.0",
                                "x", "139.5", "1684.0", "5000"]
    assert lines[3].split() == ["2", "1", "-", "-", "30.0", "-", "x", "-", "x", "-", "-", "0"]
    assert len(lines) == 5


def test_tracks_table_says_which_tracks_may_be_objects_read_as_one() -> None:
    row = {"track_id": 7, "pairs": 21, "length_mm": 528.2, "width_mm": 265.5,
           "max_height_mm": 277.1, "model_length_mm": None, "model_width_mm": None,
           "model_height_mm": None, "model_volume_mm3": None, "model_points": 0}
    lines = format_tracks([{**row, "merged_pairs": 14}, {**row, "track_id": 8,
                                                         "merged_pairs": 0}],
                          skipped=False, out=Path("out")).splitlines()
    assert lines[-1].startswith("not one object? track 7: two or more separate tops in 14 of "
                                "21 pair(s) (")
    assert "track 8" not in lines[-1]


def test_model_scores_one_line_per_track() -> None:
    scores = {"1": {"kind": "pyramid", "object": 0, "points": 812, "median_mm": 0.734,
                    "iqr_mm": 0.5, "max_mm": 3.21, "completeness": 0.9234}}
    assert format_model_scores(scores).splitlines() == [
        "models against CAD:",
        "  track 1 (pyramid 0): 812 points, median 0.73 mm, IQR 0.50, max 3.21; 92.3 % of "
        "the surface within 2 mm"]
