"""The per-frame records a run keeps for its end of pass: exact, and a few bytes a frame."""

from __future__ import annotations

import math
import tracemalloc
from dataclasses import astuple

import numpy as np
import pytest

from motionstereo.motion.estimate import TravelEstimate
from motionstereo.pipeline.frame_records import BYTES_PER_FRAME, FrameRecords


def _stream(n: int, seed: int = 3) -> list[tuple[float, TravelEstimate | None, float]]:
    """A synthetic frame stream: measured, failed, missing and noted estimates."""
    rng = np.random.default_rng(seed)
    out: list[tuple[float, TravelEstimate | None, float]] = []
    for i in range(n):
        t_s = i / 30.0 + float(rng.normal(0.0, 1e-4))
        kind = i % 7
        if i == 0 or kind == 3:
            estimate = None
        elif kind == 5:
            estimate = TravelEstimate.failed("keypoints", "too few matches", n_inliers=i % 4)
        else:
            source = ("keypoints", "phase", "objects")[i % 3]
            estimate = TravelEstimate(float(rng.normal(20.0, 0.5)), float(rng.normal(0, 0.1)),
                                      float(rng.uniform(0.01, 0.2)), int(rng.integers(5, 900)),
                                      source, True, "phase: disagrees" if kind == 6 else "")
        out.append((t_s, estimate, float(rng.uniform(0.0, 12.0))))
    return out


def _same(a: TravelEstimate | None, b: TravelEstimate | None) -> bool:
    """Equal field by field, NaN equal to NaN."""
    if a is None or b is None:
        return a is b
    return all(x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
               for x, y in zip(astuple(a), astuple(b), strict=True))


def test_every_frame_reads_back_exactly_as_it_was_kept() -> None:
    stream = _stream(1000)  # past a few doublings of the capacity
    records = FrameRecords()
    for t_s, estimate, texture in stream:
        records.append(t_s, estimate, texture)
    assert len(records) == len(records.estimates) == 1000
    np.testing.assert_array_equal(records.times_s(), [t for t, _, _ in stream])
    assert records.textures_dn() == [x for _, _, x in stream]
    for i, (_, estimate, texture) in enumerate(stream):
        assert records.texture_dn(i) == texture
        assert _same(records.estimates[i], estimate), i
    assert sum(e is not None and not e.ok for e in records.estimates) > 100
    got = records.estimates[10:20]
    assert len(got) == 10
    assert all(_same(a, b) for a, b in zip(got, [e for _, e, _ in stream[10:20]], strict=True))
    assert _same(records.estimates[-1], stream[-1][1])
    assert records.distinct_texts == 6  # keypoints, phase, objects, "", 2 reasons
    with pytest.raises(IndexError):
        records.estimate(1000)


def test_a_long_stream_costs_its_columns_not_python_objects_per_frame() -> None:
    stream = _stream(300)
    n = 60_000  # a 33-minute clip at 30 fps
    tracemalloc.start()
    try:
        records = FrameRecords()
        before, _ = tracemalloc.get_traced_memory()
        for k in range(n):
            t_s, estimate, texture = stream[k % len(stream)]
            records.append(t_s + k, estimate, texture)
        after, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert BYTES_PER_FRAME <= 64
    # the columns at most double the frames; nothing else grows with them
    assert records.nbytes <= 2 * BYTES_PER_FRAME * n
    assert after - before <= records.nbytes + 16_384
    # (a list of TravelEstimate objects and floats was ~500 bytes a frame)
    assert (after - before) / n < 2 * BYTES_PER_FRAME + 1
