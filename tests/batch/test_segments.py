"""Long clips in segments: the segments own every frame once, a segmented clip pools to the
pairs, heights, objects and track ids of the whole clip, and a seam that cannot be trusted
fails the clip instead of losing or doubling a pair."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from motionstereo.batch import run_batch
from motionstereo.batch.segments import plan_segments
from motionstereo.errors import InputError
from motionstereo.pipeline.monocular import PipelineConfig
from tests.helpers.batch_manifests import write_manifest

#: no segmenter: its running belt model (learn rate 0.5) needs a lead-in of tens of frames
#: to forget where it started; these clips are 14 frames long (see batch/segments.py)
SETTINGS = {"clouds": "none", "segmentation": "none"}


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize(("frames", "size", "overlap"), [(14, 5, 4), (100, 30, 64), (29, 10, 3),
                                                         (7, 10, 4), (1000, 7, 64)])
def test_segments_own_every_frame_once(frames: int, size: int, overlap: int) -> None:
    segments = plan_segments(frames, size, overlap)
    owned = []
    for seg in segments:
        stop = frames if seg.stop_frame is None else seg.stop_frame
        owned += list(range(seg.start_frame, stop))
        assert seg.lead_in_frames == min(overlap, seg.start_frame)
        assert stop - seg.start_frame >= size // 2  # a short remainder joins the one before
    assert owned == list(range(frames))
    assert segments[-1].stop_frame is None  # the last reads to the clip's end


def test_a_bad_span_is_refused() -> None:
    for kwargs, message in (({"start_frame": -1}, "start_frame must be an integer >= 0"),
                            ({"start_frame": 5, "stop_frame": 5}, "must exceed start_frame"),
                            ({"start_frame": 3, "lead_in_frames": 4}, "reaches before"),
                            ({"lead_in_frames": 1.5}, "lead_in_frames must be an integer")):
        with pytest.raises(InputError, match=message):
            PipelineConfig(**kwargs)
    with pytest.raises(InputError, match="--segment-frames must be an integer >= 2"):
        plan_segments(10, 1, 4)


@pytest.fixture(scope="module")
def whole_and_segmented(clips: dict[str, Path], tmp_path_factory: pytest.TempPathFactory
                        ) -> tuple[Path, Path]:
    """Clip ``a`` (14 frames, three objects, one entering mid-clip) run whole, and in three
    segments of 5 frames (seams at frames 5 and 10) with a 4-frame lead-in."""
    tmp = tmp_path_factory.mktemp("segments")
    manifest = write_manifest(tmp / "m.csv", {"a": clips["a"]})
    whole = run_batch(manifest, tmp / "whole", workers=2, settings=SETTINGS)
    assert whole.counts == {"done": 1}, whole.statuses[0].reason
    split = run_batch(manifest, tmp / "split", workers=2, settings=SETTINGS, segment_frames=5,
                      segment_overlap_frames=4)
    assert split.counts == {"done": 1}, split.statuses[0].reason
    return tmp / "whole", tmp / "split"


@pytest.mark.slow
def test_a_segmented_clip_pools_to_the_whole_clips_pairs_objects_and_tracks(
        whole_and_segmented: tuple[Path, Path]) -> None:
    whole, split = whole_and_segmented
    segments = sorted((split / "a" / "segments").iterdir())
    assert [s.name for s in segments] == ["00000000", "00000005", "00000010"]
    made = [int(r["left_frame"]) for s in segments for r in _rows(s / "pairs.csv")]
    want = [int(r["left_frame"]) for r in _rows(whole / "a" / "pairs.csv")]
    assert made == want  # no pair lost or doubled at a seam
    assert (split / "objects.csv").read_text() == (whole / "objects.csv").read_text()
    got, expected = _rows(split / "tracks.csv"), _rows(whole / "tracks.csv")
    assert len(got) == len(expected) == 3
    per_pair = [c for c in expected[0] if not c.startswith("model_")]
    assert [{c: r[c] for c in per_pair} for r in got] == \
        [{c: r[c] for c in per_pair} for r in expected]
    # one fused model per track, across the seams: those of the whole clip (the belt
    # positions are joined at the seams, equal to 1e-4 mm: a point may fall into another
    # voxel; measured: one point of 28 919 and 0.004 % of a volume)
    spans = [(int(r["first_frame"]), int(r["last_frame"])) for r in got]
    assert any(first < 5 <= last for first, last in spans)  # a track crosses a seam
    assert any(first < 10 <= last for first, last in spans)
    # the box entering on the far side is seen in two pairs, cut by the view's edge: since
    # the outlines lost the rims the earlier frame proves belt (h-outline) its fused points
    # fall under min_points (231 before, at 320x180), so it has no model, whole or segmented
    modelled = [int(r["model_points"]) > 200 for r in expected]
    assert sum(modelled) >= 2
    for mine, theirs, has_model in zip(got, expected, modelled, strict=True):
        if not has_model:
            assert int(mine["model_points"]) == int(theirs["model_points"]) == 0
            continue
        assert abs(int(mine["model_points"]) - int(theirs["model_points"])) <= \
            0.001 * int(theirs["model_points"])
        for col in ("model_length_mm", "model_width_mm", "model_height_mm"):
            assert float(mine[col]) == pytest.approx(float(theirs[col]), abs=0.05), col
        assert float(mine["model_volume_mm3"]) == pytest.approx(
            float(theirs["model_volume_mm3"]), rel=1e-3)
    merged = split / "a" / "whole"
    assert len(list((merged / "models").glob("*.ply"))) == len(list(
        (whole / "a" / "models").glob("*.ply"))) == sum(modelled)
    status = _rows(split / "batch.csv")[0]
    assert status["segments"] == "3" and status["pairs"] == str(len(want))
    assert status["tracks"] == "3" and "models fused over the whole clip" in status["note"]


def test_every_pair_of_a_segment_has_the_whole_clips_heights(
        whole_and_segmented: tuple[Path, Path]) -> None:
    whole, split = whole_and_segmented
    by_left = {r["left_frame"]: r for r in _rows(whole / "a" / "pairs.csv")}
    compared = 0
    for segment in sorted((split / "a" / "segments").iterdir()):
        for row in _rows(segment / "pairs.csv"):
            other = by_left[row["left_frame"]]
            assert row["right_frame"] == other["right_frame"]
            assert row["baseline_mm"] == other["baseline_mm"]
            mine = np.load(segment / "height_mm" / f"{int(row['pair']):06d}.npy")
            theirs = np.load(whole / "a" / "height_mm" / f"{int(other['pair']):06d}.npy")
            assert np.array_equal(mine, theirs, equal_nan=True)
            compared += 1
    assert compared == len(by_left) == 11


def test_a_rerun_of_a_segmented_clip_runs_nothing(clips: dict[str, Path],
                                                  whole_and_segmented: tuple[Path, Path]
                                                  ) -> None:
    _, split = whole_and_segmented
    manifest = write_manifest(split.parent / "m.csv", {"a": clips["a"]})
    before = (split / "objects.csv").read_text()
    tracks = (split / "tracks.csv").read_text()
    merged = sorted((split / "a" / "whole").rglob("*"))
    stamps = {p: p.stat().st_mtime_ns for p in merged if p.is_file()}
    again = run_batch(manifest, split, workers=2, settings=SETTINGS, segment_frames=5,
                      segment_overlap_frames=4)
    assert again.counts == {"done": 1} and again.executor == ""
    assert (split / "objects.csv").read_text() == before
    assert (split / "tracks.csv").read_text() == tracks
    # the join and the models stage were not redone: whole/ is as it was
    assert sorted((split / "a" / "whole").rglob("*")) == merged
    assert {p: p.stat().st_mtime_ns for p in merged if p.is_file()} == stamps


@pytest.mark.slow
def test_a_seam_without_a_pair_in_its_lead_in_fails_the_clip(clips: dict[str, Path],
                                                             tmp_path: Path) -> None:
    manifest = write_manifest(tmp_path / "m.csv", {"b": clips["b"]})
    result = run_batch(manifest, tmp_path / "root", workers=2, settings=SETTINGS,
                       segment_frames=4, segment_overlap_frames=1)
    assert result.counts == {"failed": 1}
    reason = _rows(tmp_path / "root" / "batch.csv")[0]["reason"]
    assert reason.startswith("segment 1 (frames 4-end): its 1-frame lead-in completed no pair")
    assert "raise --segment-overlap-frames" in reason
    assert _rows(tmp_path / "root" / "objects.csv") == []
