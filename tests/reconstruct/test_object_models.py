"""Object models fused across pairs, their measurements and rendered views, on exact geometry."""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.reconstruct.models import Observation, fuse_observations, measure_model
from motionstereo.reconstruct.render import View, look_at, orbit_views, render_points

BOX = np.array([80.0, 50.0, 40.0])  # length (x), width (y), height (z), mm
CENTRE = np.array([-300.0, 12.0])  # footprint centre in the belt-fixed frame, mm


def _box_faces(step_mm: float, faces: tuple[str, ...]) -> np.ndarray:
    """Points on the named faces of BOX (standing on z = 0, centred on CENTRE)."""
    lx, ly = BOX[:2] / 2
    a = np.arange(-lx, lx + 1e-9, step_mm)
    b = np.arange(-ly, ly + 1e-9, step_mm)
    c = np.arange(0.0, BOX[2] + 1e-9, step_mm)
    parts = []
    if "top" in faces:
        u, v = np.meshgrid(a, b)
        parts.append(np.column_stack([u.ravel(), v.ravel(), np.full(u.size, BOX[2])]))
    for name, x in (("front", lx), ("back", -lx)):
        if name in faces:
            v, w = np.meshgrid(b, c)
            parts.append(np.column_stack([np.full(v.size, x), v.ravel(), w.ravel()]))
    pts = np.concatenate(parts)
    pts[:, :2] += CENTRE
    return pts


def _distance_to_box(points: np.ndarray) -> np.ndarray:
    """Distance of points (footprint-centred frame) to the surface of BOX."""
    lo = np.array([-BOX[0] / 2, -BOX[1] / 2, 0.0])
    hi = np.array([BOX[0] / 2, BOX[1] / 2, BOX[2]])
    outside = np.linalg.norm(np.maximum(np.maximum(lo - points, points - hi), 0.0), axis=1)
    inside = np.min(np.minimum(points - lo, hi - points), axis=1)
    return np.where(outside > 0, outside, np.maximum(inside, 0.0))


def _observations(rng: np.random.Generator, *, outliers: int = 0) -> list[Observation]:
    """The box seen in 6 pairs while the belt moves 25 mm per pair: the front face is seen
    while the box approaches the camera, the back face after it has passed."""
    obs = []
    for k in range(6):
        position = 25.0 * k
        faces = ("top", "front") if k < 3 else ("top", "back")
        pts = _box_faces(1.0, faces)
        pts = pts + rng.normal(0.0, 0.3, pts.shape)
        if k == 2 and outliers:
            bad = np.column_stack([rng.uniform(-60, 60, outliers) + CENTRE[0],
                                   rng.uniform(-40, 40, outliers) + CENTRE[1],
                                   rng.uniform(60, 90, outliers)])
            pts = np.concatenate([pts, bad])
        pts[:, 0] += position  # the belt carried the box this far since position 0
        colour = np.tile(np.array([[200, 40, 40]], np.uint8), (len(pts), 1))
        obs.append(Observation(k, pts, colour, np.full(len(pts), 0.9), position))
    return obs


def test_fusion_undoes_the_belt_travel_and_keeps_both_end_faces() -> None:
    rng = np.random.default_rng(0)
    model = fuse_observations(7, _observations(rng, outliers=300), voxel_mm=1.0, min_views=2,
                              support_mm=2.0)
    assert model.track_id == 7 and model.pairs == (0, 1, 2, 3, 4, 5)
    np.testing.assert_allclose(model.origin_belt_mm[:2], CENTRE, atol=1.0)
    belt_fixed = model.xyz_mm + model.origin_belt_mm
    d = _distance_to_box(belt_fixed - [*CENTRE, 0.0])
    assert np.median(d) < 0.2 and d.max() < 1.5  # noise 0.3 mm averaged; outliers gone
    # both end faces are in the model although no single pair saw both
    x = model.xyz_mm[:, 0]
    assert np.sum(x > BOX[0] / 2 - 1) > 500 and np.sum(x < -BOX[0] / 2 + 1) > 500
    # the model agrees with a fusion that ignored the belt motion only if the motion is undone
    smeared = fuse_observations(7, [Observation(o.pair, o.xyz_belt_mm, o.colour_rgb,
                                                o.confidence, 0.0) for o in _observations(rng)],
                                min_views=2, support_mm=2.0)
    smeared_fixed = smeared.xyz_mm + smeared.origin_belt_mm
    assert np.median(_distance_to_box(smeared_fixed - [*CENTRE, 0.0])) > 2.0


def test_unconfirmed_points_are_dropped_and_min_views_is_capped() -> None:
    rng = np.random.default_rng(1)
    obs = _observations(rng, outliers=300)
    strict = fuse_observations(1, obs, min_views=2, support_mm=2.0)
    loose = fuse_observations(1, obs, min_views=1, support_mm=2.0)
    assert np.sum(strict.xyz_mm[:, 2] > BOX[2] + 10) == 0
    assert np.sum(loose.xyz_mm[:, 2] > BOX[2] + 10) > 200
    # a single observation cannot be confirmed by another: min_views is capped at 1
    single = fuse_observations(1, obs[:1], min_views=3)
    assert len(single) > 1000
    empty = fuse_observations(1, [], min_views=3)
    assert len(empty) == 0 and measure_model(empty) is None
    with pytest.raises(InputError):
        fuse_observations(1, obs, voxel_mm=0.0)
    with pytest.raises(InputError, match="pair 3"):
        Observation(3, np.zeros((4, 2)), np.zeros((4, 3), np.uint8), np.zeros(4), 0.0)


def test_model_measurements_of_a_box() -> None:
    rng = np.random.default_rng(2)
    obs = []
    for k in range(4):  # the whole box surface seen from above and both ends, as fused
        pts = _box_faces(0.5, ("top", "front", "back")) + rng.normal(0, 0.2, (1, 3))
        obs.append(Observation(k, pts + [10.0 * k, 0, 0], np.zeros((len(pts), 3), np.uint8),
                               np.ones(len(pts)), 10.0 * k))
    size = measure_model(fuse_observations(1, obs, voxel_mm=1.0))
    assert size is not None
    assert size.length_mm == pytest.approx(BOX[0], abs=2.5)
    assert size.width_mm == pytest.approx(BOX[1], abs=2.5)
    assert size.height_mm == pytest.approx(BOX[2], abs=0.5)
    assert size.volume_mm3 == pytest.approx(np.prod(BOX), rel=0.08)
    assert size.footprint_area_mm2 == pytest.approx(BOX[0] * BOX[1], rel=0.1)


def _plate(size_mm: tuple[float, float], z_mm: float, rgb: tuple[int, int, int]):
    u, v = np.meshgrid(np.arange(-size_mm[0] / 2, size_mm[0] / 2 + 1e-9, 0.5),
                       np.arange(-size_mm[1] / 2, size_mm[1] / 2 + 1e-9, 0.5))
    xyz = np.column_stack([u.ravel(), v.ravel(), np.full(u.size, z_mm)])
    return xyz, np.tile(np.array([rgb], np.uint8), (len(xyz), 1))


def test_render_projects_with_the_pinhole_model() -> None:
    xyz, rgb = _plate((100.0, 60.0), 0.0, (255, 0, 0))
    K = np.array([[400.0, 0, 159.5], [0, 400.0, 119.5], [0, 0, 1]])
    R, t = look_at((0.0, 0.0, 500.0), (0.0, 0.0, 0.0))
    view = render_points(xyz, rgb, View(K, R, t, (320, 240)), point_radius_mm=0.4)
    alpha = view.rgba[..., 3] > 0
    cols, rows = np.nonzero(alpha.any(axis=0))[0], np.nonzero(alpha.any(axis=1))[0]
    # 100 mm at 500 mm with f = 400 px: 80 px wide, 48 px high, centred
    assert cols.max() - cols.min() + 1 == pytest.approx(80, abs=2)
    assert rows.max() - rows.min() + 1 == pytest.approx(48, abs=2)
    assert (cols.max() + cols.min()) / 2 == pytest.approx(159.5, abs=1)
    assert alpha[rows.min() + 2 : rows.max() - 2, cols.min() + 2 : cols.max() - 2].all()
    np.testing.assert_allclose(view.depth_mm[alpha], 500.0, atol=1e-3)
    assert np.isnan(view.depth_mm[~alpha]).all() and (view.rgba[alpha, 0] == 255).all()


def test_render_keeps_the_nearest_surface() -> None:
    top, top_rgb = _plate((40.0, 40.0), 10.0, (255, 0, 0))
    low, low_rgb = _plate((80.0, 80.0), 0.0, (0, 0, 255))
    xyz, rgb = np.concatenate([low, top]), np.concatenate([low_rgb, top_rgb])
    K = np.array([[300.0, 0, 63.5], [0, 300.0, 63.5], [0, 0, 1]])
    from_above = render_points(xyz, rgb, View(K, *look_at((0, 0, 400.0), (0, 0, 0)), (128, 128)),
                               point_radius_mm=0.4)
    from_below = render_points(xyz, rgb, View(K, *look_at((0, 0, -400.0), (0, 0, 0)), (128, 128)),
                               point_radius_mm=0.4)
    assert tuple(from_above.rgba[64, 64, :3]) == (255, 0, 0)
    assert from_above.depth_mm[64, 64] == pytest.approx(390.0, abs=1e-3)
    assert tuple(from_below.rgba[64, 64, :3]) == (0, 0, 255)
    assert tuple(from_above.rgba[64, 40, :3]) == (0, 0, 255)  # outside the top plate


def test_orbit_views_look_at_the_target() -> None:
    target = np.array([5.0, -3.0, 20.0])
    views = orbit_views(distance_mm=350.0, azimuths_deg=(0, 90, 200), elevations_deg=(30, 90),
                        target_mm=target, focal_px=250.0, size=(200, 160))
    assert [v.name for v in views][:2] == ["az000_el30", "az090_el30"] and len(views) == 6
    for v in views:
        cam = v.R @ target + v.t
        uv = (v.K @ cam)[:2] / cam[2]
        np.testing.assert_allclose(uv, [99.5, 79.5], atol=1e-9)
        assert cam[2] == pytest.approx(350.0)
        np.testing.assert_allclose(v.R @ v.R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(v.R) == pytest.approx(1.0)
    side = views[0]  # from +x, 30 degrees up: the image's up is the world's up
    up_point = side.R @ (target + [0, 0, 10.0]) + side.t
    assert (side.K @ up_point)[1] / up_point[2] < 79.5
    with pytest.raises(InputError):
        orbit_views(distance_mm=-1.0)
