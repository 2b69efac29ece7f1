"""The oblique (side-mounted camera) and sea-fish-round presets, the shiny belt and round-fish.

Every check is against ground truth the renderer does not use to draw: the truth mask and
height maps, the camera pose, mirror-reflection geometry worked out here by hand, and the
closed-form volume and contact angle of the round-fish body.
"""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.belt.align import FrameAligner
from motionstereo.errors import InputError
from motionstereo.synth import Renderer, camera_pose_from_scene, load_scene, render_clip, shapes
from motionstereo.synth.truth import load_truth, true_belt_geometry

OBLIQUE = ("oblique", "oblique-sd", "oblique-binocular", "oblique-binocular-sd")
QUIET = {"read_noise_dn": 0.0, "shot_noise_gain_dn": 0.0, "vignetting": 0.0}


def _belt_plane_y_mm(renderer: Renderer, uv: np.ndarray) -> np.ndarray:
    """World y where the rays of raw pixels ``uv`` (N, 2) meet the belt plane."""
    pose = camera_pose_from_scene(renderer.scene)
    d = renderer.camera.unproject(np.asarray(uv, float)) @ pose.rotation_world_from_cam.T
    c = pose.centre_world_mm
    return c[1] - c[2] / d[:, 2] * d[:, 1]


@pytest.mark.parametrize("name", [*OBLIQUE, "sea-fish-round"])
def test_new_presets_load_and_their_objects_build(name: str) -> None:
    scene = load_scene(name)
    assert scene["name"] == name
    assert scene["recorder"]["codec"] == "libx264"
    for obj in scene["objects"]:
        v, t = shapes.build(obj["kind"], obj["size_mm"])
        assert shapes.mesh_volume_mm3(v, t) > 0
    if name.startswith("oblique"):
        assert scene["belt"]["chessboard"] is None and scene["belt"]["markers"] is None
        assert [o["kind"] for o in scene["objects"]] == ["box", "cylinder"]
        assert scene["objects"][0]["size_mm"] == [200.0, 150.0, 150.0]
        assert scene["belt"]["texture"]["kind"] == "plain"
        assert scene["belt"]["texture"]["contrast"] <= 0.02
        assert scene["belt"]["specular"] > 0
        assert bool(scene["binocular"]) == ("binocular" in name)
        assert scene["camera"]["fps"] == 30.0
        assert scene["camera"]["image_size"] == ([640, 360] if name.endswith("-sd")
                                                 else [1280, 720])
    else:
        sea = load_scene("sea")
        assert scene["camera"] == sea["camera"] and scene["belt"] == sea["belt"]
        assert 4 <= len(scene["objects"]) <= 6
        assert {o["kind"] for o in scene["objects"]} == {"round-fish"}
        lengths = [o["size_mm"][0] for o in scene["objects"]]
        assert 180.0 <= min(lengths) and max(lengths) <= 420.0


@pytest.mark.parametrize("name", OBLIQUE)
def test_oblique_camera_stands_beside_the_belt_45_degrees_off_vertical(name: str) -> None:
    scene = load_scene(name)
    views = ["left", "right"] if scene["binocular"] else ["left"]
    half_width_mm = scene["belt"]["width_mm"] / 2
    for view in views:
        pose = camera_pose_from_scene(scene, view)
        axis = pose.rotation_world_from_cam[:, 2]
        off_vertical_deg = np.degrees(np.arccos(-axis[2]))
        assert off_vertical_deg == pytest.approx(45.0, abs=1e-9)
        c = pose.centre_world_mm
        assert abs(c[1]) > half_width_mm + 300.0, "the nadir must lie well off the belt"
        # it looks across the belt: the optical axis meets the belt plane on the belt
        hit_y = c[1] - c[2] / axis[2] * axis[1]
        assert abs(hit_y) < half_width_mm / 2
    full, sd = load_scene("oblique"), load_scene("oblique-sd")
    # the SD variant keeps the field of view
    assert full["camera"]["focal_px"][0] / 1280 == sd["camera"]["focal_px"][0] / 640


@pytest.mark.slow
def test_oblique_sd_shows_the_whole_belt_and_each_object_wholly_with_its_top() -> None:
    scene = load_scene("oblique-sd", {"camera": {"motion_blur_samples": 1, **QUIET}})
    renderer = Renderer(scene)
    fps = scene["camera"]["fps"]
    sizes = {1: 150.0, 2: 220.0}  # box height, cylinder height
    whole = {1: [], 2: []}
    belt_fraction = []
    for k in (0, 24, 40, 63):
        _, truth = renderer.render(k / fps)
        mask, height = truth.mask, truth.height_mm
        belt_fraction.append(np.mean(mask < 255))
        if k == 0:
            assert np.all((mask == 0) | (mask == 255)), "no object in view at first"
            # the whole belt width is in view: surroundings above and below it in every column
            assert np.all(mask[0] == 255) and np.all(mask[-1] == 255)
            assert np.all(np.any(mask == 0, axis=0))
        for index, top_mm in sizes.items():
            sel = mask == index
            if not sel.any():
                continue
            border = sel[0].any() or sel[-1].any() or sel[:, 0].any() or sel[:, -1].any()
            if border:
                continue
            whole[index].append(k)
            assert np.nanmax(height[sel]) == pytest.approx(top_mm, abs=0.5)
            assert np.nanmin(height[sel]) >= 0.0
            # seen top-down (the top's pixels taken down their rays to the belt plane) the
            # top lies beyond the belt's far edge
            v, u = np.nonzero(sel & (height > top_mm - 0.5))
            top_y = _belt_plane_y_mm(renderer, np.column_stack([u, v]))
            assert top_y.max() > scene["belt"]["width_mm"] / 2 + 20.0
    assert whole[1] and whole[2], f"frames with each object wholly in view: {whole}"
    assert min(belt_fraction) > 0.5, "the belt (with its objects) fills much of the image"


def _small(name: str, **belt: object) -> dict:
    return load_scene(name, {
        "frames": 1,
        "camera": {"image_size": [160, 90], "focal_px": [120.0, 120.0],
                   "principal_point_px": None, "motion_blur_samples": 1},
        "belt": belt,
    })


@pytest.mark.slow
def test_belt_specular_zero_or_absent_renders_identically() -> None:
    explicit = _small("oblique-sd", specular=0.0, shininess=300.0)
    absent = _small("oblique-sd")
    for key in ("specular", "shininess", "specular_line_mm"):
        del absent["belt"][key]
    shiny = _small("oblique-sd")
    images = [Renderer(s).render(0.5)[0] for s in (explicit, absent, shiny)]
    np.testing.assert_array_equal(images[0], images[1])
    assert np.abs(images[2].astype(int) - images[0]).max() > 40, "the streak must show"


@pytest.mark.slow
def test_belt_specular_streak_lies_where_the_tube_light_is_mirrored() -> None:
    # an untextured belt: the brightest belt pixel of a column is the streak's centre
    plain = {"kind": "plain", "mean": 0.62, "contrast": 0.0, "feature_mm": 4.0}
    scene = load_scene("oblique-sd", {"camera": {"motion_blur_samples": 1, **QUIET},
                                      "belt": {"texture": plain}})
    renderer = Renderer(scene)
    y_light, z_light = scene["belt"]["specular_line_mm"]
    c = camera_pose_from_scene(scene).centre_world_mm
    # mirror ray from the camera centre through belt point y reaches the tube's height at
    # y + (y - y_cam) z_light / z_cam: it meets the tube where that is y_light
    y_streak = (y_light * c[2] + c[1] * z_light) / (c[2] + z_light)
    assert abs(y_streak) < scene["belt"]["width_mm"] / 2
    found = []
    for t_s in (0.0, 0.5):  # the belt moves 300 mm; the streak stays
        image, truth = renderer.render(t_s)
        lum = image.astype(float).sum(axis=2)
        lum[truth.mask != 0] = -1.0
        cols = np.flatnonzero((truth.mask == 0).sum(axis=0) > 50)
        peak = lum[:, cols].max(axis=0)
        # the 8-bit image is flat over a few rows at the top of the highlight: its middle
        top = lum[:, cols] >= peak - 1.5
        rows = (np.arange(len(lum))[:, None] * top).sum(axis=0) / top.sum(axis=0)
        found.append(_belt_plane_y_mm(renderer, np.column_stack([cols, rows])))
        assert peak.min() > np.median(lum[truth.mask == 0]) + 60
    for y in found:
        # one SD pixel spans about 3 mm of belt across the travel there
        assert np.median(np.abs(y - y_streak)) < 1.5
        assert np.abs(y - y_streak).max() < 3.0


def _belt_slopes_deg(v: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Slope of every face with an edge on the belt, other than the flat bottom."""
    a, b, c = (v[t[:, k]] for k in range(3))
    normal = np.cross(b - a, c - a)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    on_belt = (v[t][:, :, 2] == 0.0).sum(axis=1) == 2
    side = on_belt & (normal[:, 2] > -0.5)
    return np.degrees(np.arccos(np.abs(normal[side, 2])))


@pytest.mark.parametrize(
    ("size_mm", "contact_deg"),
    [((420.0, 105.0, 58.0), 80.0), ((180.0, 46.0, 25.0), 70.0), ((300.0, 78.0, 40.0), 90.0)],
)
def test_round_fish_volume_shape_and_steep_sides(
    size_mm: tuple[float, float, float], contact_deg: float
) -> None:
    length, width, height = size_mm
    v, t = shapes.round_fish(length, width, height, contact_angle_deg=contact_deg)
    exact = shapes.round_fish_volume_mm3(length, width, height, contact_angle_deg=contact_deg)
    assert shapes.mesh_volume_mm3(v, t) == pytest.approx(exact, rel=0.01)
    fine = shapes.round_fish(length, width, height, contact_angle_deg=contact_deg,
                             stations=401, ring=201)
    assert shapes.mesh_volume_mm3(*fine) == pytest.approx(exact, rel=1e-4)
    # closed and consistently wound: every directed edge is met once the other way
    edges = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    directed = {tuple(e) for e in edges.tolist()}
    assert len(directed) == len(edges)
    assert all((b, a) in directed for a, b in directed)
    lo, hi = v.min(axis=0), v.max(axis=0)
    np.testing.assert_allclose(hi - lo, [length, width, height], rtol=2e-3)
    assert lo[2] == 0.0
    # the sides meet the belt steeply: faces with an edge on the belt, other than the bottom
    slope_deg = _belt_slopes_deg(v, t)
    assert slope_deg.min() > 60.0
    # the facets are chords, a little less steep than the tangent; finely meshed they
    # reach the closed-form contact angle
    assert np.median(slope_deg) == pytest.approx(contact_deg, abs=2.0)
    assert _belt_slopes_deg(*fine).min() == pytest.approx(contact_deg, abs=0.6)
    # no overhang: every cross-section is widest where it meets the belt
    rings = v[1:-1].reshape(-1, 49, 3)
    assert np.all(np.abs(rings[:, :, 1]).max(axis=1) <= np.abs(rings[:, 0, 1]) + 1e-9)


def test_round_fish_is_built_by_kind_and_refuses_an_overhang_or_flat_sides() -> None:
    built = shapes.build("round-fish", [300.0, 78.0, 40.0])
    direct = shapes.round_fish(300.0, 78.0, 40.0)
    assert all(np.array_equal(x, y) for x, y in zip(built, direct, strict=True))
    with pytest.raises(InputError):
        shapes.build("round-fish", [300.0])
    with pytest.raises(InputError):
        shapes.round_fish(300.0, 78.0, 40.0, contact_angle_deg=95.0)
    with pytest.raises(InputError):  # least is atan(4 * 40 / 78) = 64 degrees
        shapes.round_fish(300.0, 78.0, 40.0, contact_angle_deg=60.0)


@pytest.mark.slow
def test_sea_fish_round_renders_each_fish_at_its_height() -> None:
    scene = load_scene("sea-fish-round", {
        "frames": 1,
        "camera": {"image_size": [640, 360], "focal_px": [280.0, 280.0],
                   "principal_point_px": [323.0, 176.0], "motion_blur_samples": 1},
    })
    renderer = Renderer(scene)
    _, truth = renderer.render(1.2)
    seen = 0
    for obj in scene["objects"]:
        index = scene["objects"].index(obj) + 1
        sel = truth.mask == index
        if sel.sum() < 100:
            continue
        seen += 1
        top = np.nanmax(truth.height_mm[sel])
        assert obj["size_mm"][2] * 0.97 < top <= obj["size_mm"][2] + 1e-3
    assert seen >= 4


@pytest.mark.slow
def test_true_belt_geometry_of_a_camera_beside_the_belt(tmp_path) -> None:
    scene = load_scene("oblique-binocular-sd", {
        "frames": 1,
        "camera": {"image_size": [320, 180], "focal_px": [240.0, 240.0],
                   "principal_point_px": None, "motion_blur_samples": 1},
    })
    out = render_clip(scene, tmp_path / "clip")
    truth = load_truth(out)
    width_mm = scene["belt"]["width_mm"]
    margin_mm = 15.0
    for view in ("left", "right"):
        geom = true_belt_geometry(out, view=view, margin_mm=margin_mm)
        assert geom.belt_distance_mm == pytest.approx(scene["camera"]["height_mm"])
        x, y, w, h = geom.roi
        # the ROI spans the belt across, less the margins
        assert h / geom.px_per_mm == pytest.approx(width_mm - 2 * margin_mm, abs=2.0)
        # and every ROI pixel sees the belt (no object is in view in frame 0)
        aligner = FrameAligner(geom)
        vv, uu = np.mgrid[y : y + h : 3, x : x + w : 3]
        raw = aligner.aligned_to_raw(np.column_stack([uu.ravel(), vv.ravel()]).astype(float))
        raw = np.rint(raw).astype(int)
        assert np.all(truth.mask(0, view)[raw[:, 1], raw[:, 0]] == 0)
