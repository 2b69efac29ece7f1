"""A belt that runs backwards for a while (a crew reversing the conveyor to clear a jam).

The camera then sees belt it has already measured: no pair is made while the belt runs
backwards, nor until it is past the last pair's later frame again, the object keeps its
track, and the summary says where the belt ran backwards.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import pytest

from motionstereo.evaluate.reconstruction import evaluate_run
from motionstereo.synth import load_scene, render_clip
from tests.helpers.pipeline_runs import run_default

#: 600 mm/s, braking through 0 to -500 mm/s from 0.25 s, forward again from 0.5 s
SPEED_KEYFRAMES = [[0.0, 600.0], [0.25, 600.0], [0.32, -500.0], [0.5, -500.0],
                   [0.57, 600.0]]


@pytest.mark.slow  # a render and a run: about 15 s on the shared 2 CPUs
def test_a_belt_run_backwards_is_said_so_and_its_object_is_one_track(tmp_path: Path) -> None:
    scene = load_scene("lab-sd", {"frames": 30, "belt": {
        "speed": {"profile": "keyframes", "keyframes": SPEED_KEYFRAMES}}})
    clip = render_clip(scene, tmp_path / "clip")
    with open(clip / "truth" / "frames.csv", newline="") as fh:
        belt_mm = [float(r["belt_mm"]) for r in csv.DictReader(fh)]
    back = [k for k in range(1, len(belt_mm)) if belt_mm[k] < belt_mm[k - 1] - 0.5]
    assert back == list(range(10, 17))  # the render's own reversal
    out = tmp_path / "run"
    summary = run_default(clip / "clip.mp4", clip, out)
    assert summary["reversed_frames"] == 7
    said = [m for n in summary["notes"]
            for m in re.findall(r"backwards 1 time\(s\): frames 10-16 \(([-+.\d]+) mm\)", n)]
    assert len(said) == 1 and float(said[0]) == pytest.approx(belt_mm[16] - belt_mm[9], abs=0.5)
    with open(out / "pairs.csv", newline="") as fh:
        pairs = list(csv.DictReader(fh))
    later = [int(p["left_frame"]) for p in pairs]
    last_before = max(k for k in later if k < 10)
    # nothing paired from the reversal until the belt is past the last pair's frame again
    first_after = min(k for k in later if k > last_before)
    assert belt_mm[first_after] > belt_mm[last_before] > belt_mm[first_after - 1]
    with open(out / "objects.csv", newline="") as fh:
        tracks = {r["track_id"] for r in csv.DictReader(fh)}
    assert tracks == {"1"}  # the pyramid, before and after the reversal
    errors = evaluate_run(out, clip, force=True)["height_error_objects"]
    assert errors["p95_abs_mm"] < 5.5 and abs(errors["median_mm"]) < 1.0  # measured 4.64
