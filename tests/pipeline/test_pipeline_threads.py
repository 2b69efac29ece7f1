"""Threads and cropping of the monocular pipeline: same results, faster.

The pipeline matches pairs in worker threads, reads and segments frames ahead, and matches
only the objects' box of a painted pair; none of that may change what it measures.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.pipeline import monocular
from motionstereo.pipeline._workers import (
    BackgroundCalls,
    map_in_order,
    resolve_workers,
    run_ahead,
)
from motionstereo.pipeline.monocular import MotionStereoPipeline, PipelineConfig
from motionstereo.pipeline.run import make_segmenter_for
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry
from motionstereo.video.source import open_source


@pytest.fixture(scope="module")
def short_clip(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("threads") / "lab-sd"
    render_clip(load_scene("lab-sd", {"frames": 10}), folder)
    return folder


def _run(clip: Path, workers: int) -> tuple[list, MotionStereoPipeline]:
    geometry = true_belt_geometry(clip)
    pipe = MotionStereoPipeline(geometry, PipelineConfig(),
                                segmenter=make_segmenter_for("threshold", geometry),
                                workers=workers)
    return list(pipe.process(open_source(clip / "clip.mp4"))), pipe


@pytest.mark.slow
def test_threads_give_the_same_pairs_in_order(short_clip: Path) -> None:
    serial, pipe1 = _run(short_clip, 1)
    threaded, pipe2 = _run(short_clip, 2)
    assert pipe2.workers == 2 and len(serial) == len(threaded) == 7
    assert [r.index for r in threaded] == list(range(7))
    for a, b in zip(serial, threaded, strict=True):
        assert a.pair.left.index == b.pair.left.index and a.baseline_mm == b.baseline_mm
        np.testing.assert_array_equal(a.disparity_px, b.disparity_px)
        np.testing.assert_array_equal(a.validity, b.validity)
        np.testing.assert_array_equal(a.reconstruction.height_mm, b.reconstruction.height_mm)
    # the front end ran in its threads and accounted its stages
    assert {"decode", "align", "segment", "detect", "motion", "match"} <= set(
        pipe2.stage_seconds)
    assert [f.travel_px for f in pipe1.motion_summary().frames] == [
        f.travel_px for f in pipe2.motion_summary().frames]


def test_matching_the_objects_box_keeps_the_object_heights(short_clip: Path,
                                                           monkeypatch) -> None:
    cropped, _ = _run(short_clip, 1)
    monkeypatch.setattr(monocular, "_MATCH_MARGIN_PX", 10**6)  # the whole frame
    whole, _ = _run(short_clip, 1)
    differ = total = 0
    for a, b in zip(cropped, whole, strict=True):
        objects = a.foreground
        ha, hb = a.reconstruction.height_mm[objects], b.reconstruction.height_mm[objects]
        assert np.array_equal(np.isfinite(ha), np.isfinite(hb)) or (
            np.mean(np.isfinite(ha) != np.isfinite(hb)) < 1e-3)
        both = np.isfinite(ha) & np.isfinite(hb)
        differ += int(np.sum(np.abs(ha[both] - hb[both]) > 0.5))
        total += int(both.sum())
        # belt pixels carry the travel either way
        belt = ~objects & np.isfinite(b.reconstruction.height_mm)
        np.testing.assert_allclose(a.reconstruction.height_mm[belt],
                                   b.reconstruction.height_mm[belt], atol=1e-4)
    assert total > 50_000 and differ / total < 1e-3


def test_a_pair_without_objects_is_not_matched(short_clip: Path, monkeypatch) -> None:
    """The colour foreground's saving: with the belt painted, only the objects are matched
    (the geometric foreground matches every pair unpainted: tests/pipeline/
    test_geometric_foreground.py)."""
    calls = []
    original = monocular.MotionStereoPipeline._matcher

    def counting(self: MotionStereoPipeline, **kwargs: bool) -> object:
        matcher = original(self, **kwargs)
        calls.append(matcher)
        return matcher

    geometry = true_belt_geometry(short_clip)
    monkeypatch.setattr(monocular.MotionStereoPipeline, "_matcher", counting)
    pipe = MotionStereoPipeline(geometry, PipelineConfig(foreground="colour"),
                                segmenter=make_segmenter_for("threshold", geometry), workers=1)
    calls.clear()
    results = list(pipe.process(open_source(short_clip / "clip.mp4")))
    assert results and len(calls) == len(results)  # the pyramid is matched in every pair
    # without a segmenter the pyramid does not move like the belt: it is never painted, it is
    # matched and found by its heights (it used to be painted flat, as belt)
    pipe = MotionStereoPipeline(geometry, PipelineConfig(foreground="colour"), segmenter=None,
                                workers=1)
    calls.clear()
    results = list(pipe.process(open_source(short_clip / "clip.mp4")))
    assert results and len(calls) == len(results)
    assert sum(r.check.unpainted_px > 0 for r in results) >= len(results) - 2  # entering
    found = [r for r in results if r.foreground.any()]
    assert len(found) >= len(results) - 2 and all(r.check.missed_objects for r in found)
    assert max(np.nanmax(r.reconstruction.height_mm) for r in found) > 120  # the apex
    for r in found:
        tall = r.reconstruction.height_mm > 20
        assert r.foreground[tall].all()
    inside = ~pipe.outside
    for r in results:
        belt = inside & ~r.foreground & np.isfinite(r.disparity_px)
        np.testing.assert_allclose(r.disparity_px[belt], r.pair.travel_px, rtol=1e-6)
        assert r.check.describe() == "" or "not move like the belt" in r.check.describe()


def test_run_ahead_keeps_order_passes_errors_and_stops_early() -> None:
    assert list(run_ahead(iter(range(50)), depth=3)) == list(range(50))

    def failing() -> object:
        yield 1
        yield 2
        raise InputError("frame 3 is corrupt")

    got = []
    with pytest.raises(InputError, match="frame 3 is corrupt"):
        for item in run_ahead(failing(), depth=2):
            got.append(item)
    assert got == [1, 2]

    produced = []

    def endless() -> object:
        i = 0
        while True:
            produced.append(i)
            yield i
            i += 1

    before = threading.active_count()
    stream = run_ahead(endless(), depth=2)
    assert [next(stream) for _ in range(3)] == [0, 1, 2]
    stream.close()
    time.sleep(0.2)
    n = len(produced)
    time.sleep(0.2)
    assert len(produced) == n <= 3 + 2 + 1  # bounded look-ahead, then stopped
    assert threading.active_count() == before
    with pytest.raises(InputError, match="depth"):
        list(run_ahead(iter([]), depth=0))


def test_workers_setting_is_checked() -> None:
    assert resolve_workers(1) == 1
    assert 1 <= resolve_workers(None) <= 2
    with pytest.raises(InputError, match="workers"):
        resolve_workers(0)


def test_map_in_order_and_background_calls() -> None:
    def slow_square(k: int) -> tuple[int, str]:
        time.sleep(0.002 * (5 - k % 5))  # later items finish first
        return k * k, threading.current_thread().name

    for workers in (1, 2):
        out = list(map_in_order(slow_square, [(k,) for k in range(10)], workers=workers))
        assert [v for v, _ in out] == [k * k for k in range(10)]
        names = {n for _, n in out}
        assert (names == {threading.current_thread().name}) == (workers == 1)

    def fails(k: int) -> int:
        if k == 3:
            raise ValueError("item 3")
        return k

    got = []
    with pytest.raises(ValueError, match="item 3"):
        for v in map_in_order(fails, [(k,) for k in range(8)], workers=2):
            got.append(v)
    assert got == [0, 1, 2]

    done: list[int] = []
    with BackgroundCalls(enabled=True, max_pending=2) as io:
        for k in range(6):
            io.submit(done.append, k)
    assert done == list(range(6))
    with pytest.raises(ValueError, match="item 3"), BackgroundCalls(enabled=True) as io:
        for k in range(8):
            io.submit(fails, k)


@pytest.mark.parametrize(("preset", "textured", "plain"), [
    ("motion-unlocked", "cost", "sgm"), ("motion", "sgm", "sgm")])
def test_a_plain_belts_pairs_keep_the_sgm_fit(short_clip: Path, preset: str, textured: str,
                                              plain: str) -> None:
    """``motion-unlocked`` fits the sub-pixel part to the census cost on a textured belt and
    to the SGM costs on a plain, painted belt's pairs (their weakly textured objects read
    better with it: monocular.PLAIN_BELT_PRESETS)."""
    pipe = MotionStereoPipeline(true_belt_geometry(short_clip), PipelineConfig(preset=preset),
                                segmenter=None, workers=1)
    assert pipe._matcher().config.subpixel_source == textured
    assert pipe._matcher(plain_belt=True).config.subpixel_source == plain
    assert pipe._matcher(plain_belt=True) is pipe._matcher(plain_belt=True)


_LAYER_CHECK = """
import sys
import numba
from motionstereo.pipeline import _workers
if sys.argv[1] == "fallback":  # a numba without the launcher: the kernel picks the layer
    _workers._numba_launcher = lambda numba: None
else:  # numba's launcher alone: no kernel compiled
    _workers._run_a_parallel_kernel = None
try:
    numba.threading_layer()
    raise SystemExit("the layer was picked before the check")
except ValueError:
    pass
safe = _workers._threadsafe_numba()
print(numba.threading_layer(), safe)
"""


@pytest.mark.parametrize("how", ["launcher", "fallback"])
def test_the_thread_check_starts_numbas_layer_in_a_fresh_process(how: str) -> None:
    """The check picks the layer the matching threads then use (each way it can), and says
    the workqueue layer alone is unsafe."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", _LAYER_CHECK, how], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    layer, safe = done.stdout.split()
    assert layer in ("omp", "tbb", "workqueue")
    assert safe == str(layer != "workqueue")
