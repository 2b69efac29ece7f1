"""Cloud-to-CAD scoring: a known mesh, points on it with a known offset and noise."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from motionstereo.evaluate.reconstruction import points_to_cad

o3d = pytest.importorskip("open3d")


def _box_mesh(tmp_path: Path) -> Path:
    mesh = o3d.geometry.TriangleMesh.create_box(120.0, 60.0, 40.0)
    mesh.translate((-60.0, -30.0, 0.0))
    path = tmp_path / "box.ply"
    o3d.io.write_triangle_mesh(str(path), mesh)
    return path


def _points_on_box(rng: np.random.Generator, n: int) -> np.ndarray:
    """Points on the top (z = 40 mm) and the four walls of the box, 0.3 mm noise."""
    top = np.column_stack([rng.uniform(-60, 60, n), rng.uniform(-30, 30, n), np.full(n, 40.0)])
    end = np.column_stack([np.full(n // 4, 60.0), rng.uniform(-30, 30, n // 4),
                           rng.uniform(1, 40, n // 4)])
    side = np.column_stack([rng.uniform(-60, 60, n // 4), np.full(n // 4, 30.0),
                            rng.uniform(1, 40, n // 4)])
    pts = np.vstack([top, end, end * [-1, 1, 1], side, side * [1, -1, 1]])
    return pts + rng.normal(0.0, 0.3, pts.shape)


def test_points_on_the_mesh_score_near_zero_and_the_same_every_time(tmp_path: Path) -> None:
    mesh_path = _box_mesh(tmp_path)
    meta = {"yaw_deg": 0.0, "position_mm_at_belt_0": [250.0, -40.0]}
    pts = _points_on_box(np.random.default_rng(3), 4000) + [250.0 + 1.5, -40.0 - 1.0, 0.0]
    first = points_to_cad(pts, meta, mesh_path)
    # the 1.5 / -1.0 mm offset is within ICP's reach and is taken out
    assert first["icp_translation_mm"][0] == pytest.approx(-1.5, abs=0.2)
    assert first["icp_translation_mm"][1] == pytest.approx(1.0, abs=0.2)
    assert first["median_mm"] < 0.4
    assert first["completeness"] > 0.6  # top and every wall seen
    # the mesh is sampled at random: seeded, a second score is identical
    assert points_to_cad(pts, meta, mesh_path) == first


def test_the_runs_own_outline_is_scored_with_its_fattening(tmp_path: Path) -> None:
    """Points inside the true outline register the mesh; the object as the run outlined it
    (here with a 10 mm wide rim at 5-30 mm beyond one end) is scored with that registration,
    rim and all: its box is longer by the rim and its far points show in the p95."""
    from motionstereo.evaluate.reconstruction import _score_against_cad

    mesh_path = _box_mesh(tmp_path)
    meta = {"yaw_deg": 0.0, "position_mm_at_belt_0": [0.0, 0.0]}
    rng = np.random.default_rng(4)
    inside = _points_on_box(rng, 4000)
    rim = np.column_stack([rng.uniform(60.5, 70, 800), rng.uniform(-30, 30, 800),
                           rng.uniform(5, 30, 800)])
    score, _ = _score_against_cad(inside, meta, mesh_path, own_points_mm=np.vstack([inside, rim]))
    assert score["median_mm"] < 0.4
    length, width, _ = score["own_bbox_5mm"]
    assert length == pytest.approx(130.0, abs=2.5) and width == pytest.approx(60.0, abs=2.5)
    assert score["own_p95_mm"] > 4.0 and score["own_points"] > 4000
