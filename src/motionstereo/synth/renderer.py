"""Ray-cast renderer of a conveyor belt seen by a fixed camera, with exact ground truth.

Geometry is exact: every pixel's ray is the true lens model's inverse (Newton-inverted
distortion, see :class:`~motionstereo.camera.model.CameraModel`), intersected with the belt
plane analytically and with the object meshes by Open3D's ``RaycastingScene``.

Time model: capture ``k`` starts at ``t_k = k / fps``; sensor row ``r`` is exposed during
``[t_k + o_r, t_k + o_r + exposure_s]`` with ``o_r = r * line_time_s``, plus half a frame
interval for the rows of an interlaced camera's second field (``camera.interlace``:
``top-first`` exposes the even rows first, ``bottom-first`` the odd rows). The image integrates
``motion_blur_samples`` instants spread over each row's exposure; the ground truth (depth,
height, mask) is taken at each row's mid-exposure instant, which is also the time of the
row's belt position reported by :meth:`Renderer.row_times_s`.

Objects are fixed to the belt (they move with it) unless they have explicit per-frame poses
(boards for camera calibration). Rather than moving the objects, each ray is cast from the
camera's position in the belt frame at its own instant, which makes rolling shutter and
motion blur exact with one static acceleration structure.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
import open3d as o3d

from motionstereo.camera.model import CameraModel
from motionstereo.errors import InputError
from motionstereo.synth import shapes, textures
from motionstereo.synth.scene import BeltProfile

SURROUNDINGS_ID = 255
BELT_ID = 0


def rotation_x(deg: float) -> np.ndarray:
    """Rotation about x by ``deg`` degrees."""
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rotation_y(deg: float) -> np.ndarray:
    """Rotation about y by ``deg`` degrees."""
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rotation_z(deg: float) -> np.ndarray:
    """Rotation about z by ``deg`` degrees."""
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@dataclass(frozen=True)
class CameraPose:
    """Pose of a camera in the world (belt-plane) frame.

    Attributes:
        rotation_world_from_cam: 3x3, columns are the camera axes in world coordinates.
        centre_world_mm: camera centre, world frame (z = height above the belt plane).
    """

    rotation_world_from_cam: np.ndarray
    centre_world_mm: np.ndarray

    @property
    def rotation_cam_from_world(self) -> np.ndarray:
        """3x3 world-to-camera rotation."""
        return self.rotation_world_from_cam.T

    @property
    def translation_cam_from_world_mm(self) -> np.ndarray:
        """t with ``X_cam = R X_world + t``."""
        return -self.rotation_world_from_cam.T @ self.centre_world_mm


@dataclass
class FrameTruth:
    """Ground truth of one rendered frame (per pixel of the delivered, distorted image).

    Attributes:
        depth_mm: ``(H, W)`` float32 camera-frame Z; NaN where the ray hits nothing.
        height_mm: ``(H, W)`` float32 height above the belt plane; NaN where no surface.
        mask: ``(H, W)`` uint8: 0 belt, 1..254 object id, 255 static surroundings.
        belt_mm_rows: ``(H,)`` belt travel at each row's mid-exposure instant.
    """

    depth_mm: np.ndarray
    height_mm: np.ndarray
    mask: np.ndarray
    belt_mm_rows: np.ndarray


@dataclass
class _Object:
    index: int  # 1-based instance id
    kind: str
    vertices: np.ndarray
    triangles: np.ndarray
    position_mm: np.ndarray  # belt frame (x, y) at belt travel 0
    yaw_deg: float
    texture: textures.Texture
    specular: float
    shininess: float
    spec: dict = field(default_factory=dict)
    #: its own velocity over the belt (x along the travel, y across), mm/s: 0 for an
    #: object at rest on the belt; a fish sliding as the vessel rolls moves from
    #: ``position_mm`` at t = 0 by ``slide_mm_s * t``
    slide_mm_s: np.ndarray = field(default_factory=lambda: np.zeros(2))
    #: the height of the belt's surface under its centre (a crowned belt), mm
    base_mm: float = 0.0

    @property
    def rotation(self) -> np.ndarray:
        return rotation_z(self.yaw_deg)

    @property
    def slides(self) -> bool:
        return bool(np.any(self.slide_mm_s != 0))


#: what a ray hit (``_Hits.kind``)
_HIT_PLANE, _HIT_MESH, _HIT_BOARD = 0, 1, 2


@dataclass
class _RayScene:
    """Objects cast together: at rest on the belt, or one object sliding over it."""

    scene: Any  # open3d.t.geometry.RaycastingScene
    slide_mm_s: np.ndarray  # (2,) the objects' own velocity over the belt
    objects: dict[int, _Object]  # open3d geometry id -> object


@dataclass
class _Hits:
    """The nearest surface along each of ``N`` rays (filled in by :meth:`Renderer._trace`)."""

    t: np.ndarray  # (N,) distance along the ray (inf: nothing)
    kind: np.ndarray  # (N,) int16: _HIT_PLANE, _HIT_MESH or _HIT_BOARD
    normal: np.ndarray  # (N, 3) surface normal, world
    ids: np.ndarray  # (N,) int32 label: belt 0, surroundings, object or board index
    mesh_gid: np.ndarray  # (N,) int64 the index of the object a mesh hit is on (-1: none)


@dataclass
class _Rays:
    """What a set of rays from one camera centre makes that no instant changes.

    The rays of a view are the same at every capture and motion-blur instant, so these are
    computed once per view (:meth:`Renderer._view_rays`) by the same expressions that each
    trace evaluated before: the same bits, without the per-trace cost (the directions'
    ``(N, 3) @ (3, 3)`` product alone was a sixth of a trace).
    """

    c: np.ndarray  # (3,) the centre, world mm
    d: np.ndarray  # (N, 3) directions, world (t along d = camera Z)
    finite: np.ndarray  # (N,) bool: every component of d finite
    d_unit: np.ndarray  # (N, 3) unit directions
    t_plane: np.ndarray  # (N,) distance to the plane z = 0 (inf: the ray does not go down)
    #: the objects' culling terms (:meth:`Renderer._may_hit_objects`), made on first use
    culling: tuple[np.ndarray, ...] | None = None
    #: (N,) distance to a crowned belt's surface (:meth:`Renderer._belt_t`), made on first use
    t_belt: np.ndarray | None = None


def _rays_from(pose: CameraPose, rays_cam: np.ndarray) -> _Rays:
    """The :class:`_Rays` of ``(N, 3)`` camera rays (Z = 1) seen from ``pose``."""
    d = rays_cam @ pose.rotation_world_from_cam.T  # t along d = camera Z
    c = pose.centre_world_mm
    with np.errstate(divide="ignore", invalid="ignore"):
        t_plane = np.where(d[:, 2] < 0, -c[2] / d[:, 2], np.inf)
    return _Rays(c, d, np.all(np.isfinite(d), axis=1),
                 d / np.linalg.norm(d, axis=1, keepdims=True), t_plane)


@dataclass
class _Surface:
    """Material of each hit point (see :meth:`Renderer._surface_at`)."""

    lum: np.ndarray  # (N,) float32 texture luminance
    tint: np.ndarray  # (N, 3) float32 colour
    spec_k: np.ndarray  # (N,) float32 specular weight
    shin: np.ndarray  # (N,) float32 shininess
    on_plane: np.ndarray  # (N,) bool: the belt / surroundings plane
    on_belt: np.ndarray  # (N,) bool: the belt on it


@dataclass
class _Board:
    index: int
    corners_mm: np.ndarray  # (N, 2) inner corners in board frame
    size_mm: tuple[float, float]
    texture: textures.Texture
    poses: list[tuple[np.ndarray, np.ndarray]]  # per frame (R_world_from_board, t_world)
    spec: dict = field(default_factory=dict)


def camera_model_from_scene(scene: dict) -> CameraModel:
    """The true intrinsics of the scene's camera."""
    cam = scene["camera"]
    w, h = (int(v) for v in cam["image_size"])
    fx, fy = (float(v) for v in cam["focal_px"])
    pp = cam["principal_point_px"]
    cx, cy = ((w - 1) / 2, (h - 1) / 2) if pp is None else (float(pp[0]), float(pp[1]))
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], float)
    return CameraModel(K, np.asarray(cam["distortion"], float), (w, h), cam["model"])


def camera_pose_from_scene(scene: dict, view: str = "left") -> CameraPose:
    """Pose of the scene's camera (``view="right"``: the second binocular camera)."""
    cam = scene["camera"]
    base = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # looking straight down
    tilt_x, tilt_y = (float(v) for v in cam["tilt_deg"])
    R = base @ rotation_z(-float(cam["belt_direction_deg"])) @ rotation_x(tilt_x)
    R = R @ rotation_y(tilt_y)
    x, y = (float(v) for v in cam["position_mm"])
    centre = np.array([x, y, float(cam["height_mm"])])
    if view == "right":
        if not scene.get("binocular"):
            raise InputError("scene has no binocular section; there is no right camera")
        centre = centre + R @ np.array([float(scene["binocular"]["baseline_mm"]), 0.0, 0.0])
    return CameraPose(R, centre)


class Renderer:
    """Renders frames of a resolved scene (see :mod:`motionstereo.synth.scene`).

    Args:
        scene: a scene from :func:`~motionstereo.synth.scene.load_scene`.
    """

    def __init__(self, scene: dict) -> None:
        self.scene = scene
        cam = scene["camera"]
        self.camera = camera_model_from_scene(scene)
        self.profile = BeltProfile(scene["belt"]["speed"])
        self.fps = float(cam["fps"])
        self.exposure_s = float(cam["exposure_s"])
        self.line_time_s = float(cam["line_time_s"])
        self.interlace = cam.get("interlace")
        self.blur_samples = int(cam["motion_blur_samples"])
        self.supersample = int(cam["supersample"])
        self._rng = np.random.default_rng(int(scene["seed"]))
        gsd_mm = float(cam["height_mm"]) / float(cam["focal_px"][0])
        self._gsd_mm = gsd_mm
        self._belt_texture = self._make_belt_texture()
        self._surround_texture = self._make_noise_texture(
            scene["surroundings"], 2048, feature_mm=6.0, tint=scene["surroundings"]["tint"]
        )
        self._crown_mm = float(scene["belt"].get("crown_mm", 0.0))
        self._objects: list[_Object] = []
        self._boards: list[_Board] = []
        self._build_objects()
        # the objects at rest share one ray-casting scene; each sliding object has its own,
        # cast from a ray origin moved by its own travel over the belt
        self._ray_scenes: list[_RayScene] = []
        resting = [obj for obj in self._objects if not obj.slides]
        for group in ([resting] if resting else []) + [[o] for o in self._objects if o.slides]:
            ray_scene = _RayScene(o3d.t.geometry.RaycastingScene(), group[0].slide_mm_s, {})
            for obj in group:
                world_v = obj.vertices @ obj.rotation.T
                world_v[:, :2] += obj.position_mm
                world_v[:, 2] += obj.base_mm
                mesh = o3d.t.geometry.TriangleMesh()
                mesh.vertex.positions = o3d.core.Tensor(world_v.astype(np.float32))
                mesh.triangle.indices = o3d.core.Tensor(obj.triangles.astype(np.int32))
                ray_scene.objects[int(ray_scene.scene.add_triangles(mesh))] = obj
            self._ray_scenes.append(ray_scene)
        self._rays_cache: dict[int, np.ndarray] = {}
        self._view_rays_cache: dict[tuple, _Rays] = {}
        _check_lens_invertible(self.camera, self._rays_cam(1))
        light = np.asarray(scene["lighting"]["direction"], float)
        self._light = light / np.linalg.norm(light)
        belt = scene["belt"]
        self._belt_specular = float(belt.get("specular", 0.0))
        self._belt_shininess = float(belt.get("shininess", 40.0))
        line = belt.get("specular_line_mm")
        self._belt_light_line_mm = None if line is None else np.asarray(line, float)
        self._noise_rng = np.random.default_rng(int(scene["seed"]) + 7919)

    # ------------------------------------------------------------------ scene building
    def _make_noise_texture(
        self, spec: dict, size: int, *, feature_mm: float, tint: list[float]
    ) -> textures.Texture:
        texel = 1.0
        img = textures.noise_image(
            size,
            size,
            rng=self._rng,
            feature_texels=feature_mm / texel,
            contrast=float(spec["contrast"]),
            mean=float(spec["mean"]),
        )
        img = textures.prefilter(img, 0.5 * self._gsd_mm / texel, periodic=True)
        return textures.Texture(img, texel, tint=tuple(float(t) for t in tint))

    def _belt_noise(self, tex: dict, rows: int, cols: int, texel: float) -> np.ndarray:
        """The belt's band-limited noise (``feature_mm``, ``contrast``, ``mean`` of ``tex``),
        ``(rows, cols)`` texels of ``texel`` mm."""
        return textures.noise_image(rows, cols, rng=self._rng,
                                    feature_texels=float(tex["feature_mm"]) / texel,
                                    contrast=float(tex["contrast"]), mean=float(tex["mean"]))

    def _make_belt_texture(self) -> textures.Texture:
        belt = self.scene["belt"]
        texel = float(belt["texel_mm"])
        cols = round(float(belt["loop_mm"]) / texel)
        rows = round(float(belt["width_mm"]) / texel)
        if cols > 32000 or rows > 32000:
            raise InputError("belt texture too large: raise belt.texel_mm or lower loop_mm")
        tex = belt["texture"]
        if tex["kind"] == "noise":
            img = self._belt_noise(tex, rows, cols, texel)
        elif tex["kind"] == "plain":
            img = np.full((rows, cols), float(tex["mean"]), np.float32)
            if float(tex.get("contrast", 0)) > 0:
                img += float(tex["contrast"]) * textures.noise_image(
                    rows,
                    cols,
                    rng=self._rng,
                    feature_texels=float(tex["feature_mm"]) / texel,
                    contrast=1.0,
                    mean=0.0,
                    octaves=2,
                )
        elif tex["kind"] == "modular":
            missing = [k for k in ("pitch_mm", "opening_mm", "opening_depth", "feature_mm",
                                   "contrast", "mean") if k not in tex]
            if missing:
                raise InputError(f"belt.texture (modular) needs {', '.join(missing)}", "scene")
            wear = self._belt_noise(tex, rows, cols, texel)
            img = textures.modular_belt_image(
                rows, cols, texel_mm=texel, pitch_mm=tuple(tex["pitch_mm"]),
                opening_mm=tuple(tex["opening_mm"]), opening_depth=float(tex["opening_depth"]),
                wear=wear)
        else:
            raise InputError("belt.texture.kind must be noise, plain or modular, got "
                             f"{tex['kind']!r}")
        origin = (0.0, -float(belt["width_mm"]) / 2 + texel / 2)
        if belt["markers"]:
            self._draw_markers(img, belt["markers"], texel, origin)
        if belt["chessboard"]:
            self._draw_belt_chessboard(img, belt["chessboard"], texel, origin)
        img = np.clip(img, 0, 1)
        img = textures.prefilter(img, 0.5 * self._gsd_mm / texel, periodic=True)
        return textures.Texture(img, texel, origin, periodic=True, tint=tuple(belt["tint"]))

    def _draw_markers(self, img: np.ndarray, spec: dict, texel: float, origin) -> None:
        size = float(spec["size_mm"])
        spacing = float(spec["spacing_mm"])
        inset = float(spec["inset_mm"])
        width = float(self.scene["belt"]["width_mm"])
        side = round(size / texel)
        loop = float(self.scene["belt"]["loop_mm"])
        count = int(loop // spacing)
        self.marker_layout: list[dict] = []
        marker_id = 0
        for edge, y_centre in (("left", width / 2 - inset), ("right", -width / 2 + inset)):
            for k in range(count):
                x_centre = (k + 0.5) * spacing
                marker = textures.aruco_marker_image(spec["dictionary"], marker_id, side)
                c0 = round((x_centre - size / 2 - origin[0]) / texel)
                r0 = round((y_centre - size / 2 - origin[1]) / texel)
                # the texture's rows run along +y, markers are printed to read correctly
                # from the camera, which looks down with image v along -y
                img[r0 : r0 + side, c0 : c0 + side] = marker[::-1, :]
                x0 = origin[0] + c0 * texel - texel / 2
                y0 = origin[1] + r0 * texel - texel / 2
                self.marker_layout.append(
                    {
                        "id": marker_id,
                        "edge": edge,
                        "x0_mm": x0,
                        "y0_mm": y0,
                        "size_mm": side * texel,
                    }
                )
                marker_id += 1

    def _draw_belt_chessboard(self, img: np.ndarray, spec: dict, texel: float, origin) -> None:
        board_img, board_origin, corners = textures.chessboard_image(
            tuple(spec["inner_corners"]), float(spec["square_mm"]), texel
        )
        board_tex = textures.Texture(board_img, texel, board_origin, periodic=False)
        cx_belt, cy = (float(v) for v in spec["position_mm"])
        loop = float(self.scene["belt"]["loop_mm"])
        cx = cx_belt % loop  # the texture is periodic over one belt loop
        yaw = float(spec.get("yaw_deg", 0.0))
        rows, cols = img.shape
        xs = origin[0] + np.arange(cols) * texel
        ys = origin[1] + np.arange(rows) * texel
        half = 0.5 * np.hypot(*board_img.shape) * texel
        sel_c = np.flatnonzero(np.abs(xs - cx) <= half)
        sel_r = np.flatnonzero(np.abs(ys - cy) <= half)
        gx, gy = np.meshgrid(xs[sel_c] - cx, ys[sel_r] - cy)
        R = rotation_z(-yaw)[:2, :2]
        # board y runs against belt y so that OpenCV's corner order reads naturally in the image
        bx = R[0, 0] * gx + R[0, 1] * gy
        by = -(R[1, 0] * gx + R[1, 1] * gy)
        patch = board_tex.sample(bx, by)
        inside = (np.abs(bx) <= board_img.shape[1] * texel / 2) & (
            np.abs(by) <= board_img.shape[0] * texel / 2
        )
        block = img[np.ix_(sel_r, sel_c)]
        img[np.ix_(sel_r, sel_c)] = np.where(inside, patch, block)
        Rf = rotation_z(yaw)[:2, :2]
        pts = corners * np.array([1.0, -1.0])
        self.belt_board_corners_mm = pts @ Rf.T + np.array([cx_belt, cy])

    def _build_objects(self) -> None:
        frames = int(self.scene["frames"])
        for i, spec in enumerate(self.scene["objects"]):
            index = i + 1
            if spec["kind"] == "board":
                self._boards.append(self._make_board(index, spec, frames))
                continue
            v, t = shapes.build(spec["kind"], spec["size_mm"])
            tex_spec = spec["texture"]
            tex = self._make_noise_texture(
                tex_spec, 1024, feature_mm=float(tex_spec["feature_mm"]), tint=spec["tint"]
            )
            pos = np.asarray(spec["position_mm"], float)
            self._objects.append(
                _Object(
                    index,
                    spec["kind"],
                    v,
                    t,
                    pos,
                    float(spec["yaw_deg"]),
                    tex,
                    float(spec["specular"]),
                    float(spec["shininess"]),
                    spec,
                    np.asarray(spec.get("slide_mm_s", (0.0, 0.0)), float),
                    float(self.belt_surface_mm(pos[1:2])[0]),
                )
            )

    def belt_surface_mm(self, y_mm: np.ndarray) -> np.ndarray:
        """Height of the belt's surface above the plane ``z = 0`` at world ``y_mm`` (``(N,)``,
        across the travel): ``crown_mm (1 - (2 y / width)^2)`` on the belt, 0 beside it."""
        y = np.asarray(y_mm, float)
        if self._crown_mm == 0.0:
            return np.zeros_like(y)
        u = 2.0 * y / float(self.scene["belt"]["width_mm"])
        return np.where(np.abs(u) <= 1.0, self._crown_mm * (1.0 - u * u), 0.0)

    def _belt_t(self, rays: _Rays) -> np.ndarray:
        """Distance along each ray to the belt's surface (the plane ``z = 0`` beside the
        belt and for a flat one): Newton's steps from the plane's, a crown being shallow."""
        if self._crown_mm == 0.0:
            return rays.t_plane
        if rays.t_belt is None:
            c, d = rays.c, rays.d
            t = rays.t_plane.copy()
            go = np.isfinite(t)
            k = 4.0 * self._crown_mm / float(self.scene["belt"]["width_mm"]) ** 2
            for _ in range(6):
                y = c[1] + t[go] * d[go, 1]
                s = self.belt_surface_mm(y)
                slope = np.where(s != 0.0, -2.0 * k * y, 0.0)  # ds/dy on the belt
                f = c[2] + t[go] * d[go, 2] - s
                t[go] -= f / (d[go, 2] - slope * d[go, 1])
            rays.t_belt = t
        return rays.t_belt

    def _make_board(self, index: int, spec: dict, frames: int) -> _Board:
        texel = 0.25
        img, origin, corners = textures.chessboard_image(
            tuple(spec["inner_corners"]), float(spec["square_mm"]), texel
        )
        img = textures.prefilter(img, 0.3 * self._gsd_mm / texel, periodic=False)
        tex = textures.Texture(img, texel, origin, periodic=False, border=0.94)
        size = (img.shape[1] * texel, img.shape[0] * texel)
        if spec["poses"] == "auto":
            poses = self._auto_board_poses(size, frames)
        else:
            poses = []
            for p in spec["poses"]:
                R = cv2.Rodrigues(np.asarray(p["rvec"], float))[0]
                poses.append((R, np.asarray(p["t_world_mm"], float)))
        return _Board(index, corners, size, tex, poses, spec)

    def _auto_board_poses(self, size_mm: tuple[float, float], frames: int) -> list:
        """Board poses spread over the image (corners included) and over tilts."""
        pose = camera_pose_from_scene(self.scene)
        rng = np.random.default_rng(int(self.scene["seed"]) + 101)
        poses = []
        grid = [(gx, gy) for gy in (0.2, 0.5, 0.8) for gx in (0.15, 0.5, 0.85)]
        half = np.array([size_mm[0], size_mm[1]]) / 2
        local = np.array([[sx * half[0], sy * half[1], 0] for sx in (-1, 1) for sy in (-1, 1)])
        while len(poses) < frames:
            gx, gy = grid[len(poses) % len(grid)]
            distance_scale = 1.0
            for attempt in range(400):
                if attempt and attempt % 100 == 0:
                    distance_scale *= 1.15  # the board does not fit: step back
                cand = self._board_pose_candidate(rng, gx, gy, distance_scale, size_mm, local)
                if cand is not None:
                    break
            else:
                raise InputError("could not place the board in view; enlarge the image")
            R_cam_board, centre_cam = cand
            R_world_board = pose.rotation_world_from_cam @ R_cam_board
            t_world = pose.rotation_world_from_cam @ centre_cam + pose.centre_world_mm
            poses.append((R_world_board, t_world))
        return poses

    def _board_pose_candidate(
        self,
        rng: np.random.Generator,
        gx: float,
        gy: float,
        distance_scale: float,
        size_mm: tuple[float, float],
        local: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray] | None:
        K = self.camera.camera_matrix
        w, h = self.camera.image_size
        gx += rng.uniform(-0.08, 0.08)
        gy += rng.uniform(-0.08, 0.08)
        z = rng.uniform(2.2, 3.0) * distance_scale * max(size_mm) * K[0, 0] / w
        ray = self.camera.unproject(np.array([[gx * (w - 1), gy * (h - 1)]]))[0]
        if not np.all(np.isfinite(ray)):
            return None
        centre_cam = ray * z
        tilt = rng.uniform(-35, 35, size=2)
        R_cam_board = rotation_x(tilt[0]) @ rotation_y(tilt[1]) @ rotation_z(rng.uniform(-20, 20))
        pts_cam = local @ R_cam_board.T + centre_cam
        uv = self.camera.project(pts_cam)
        margin = 4
        if not np.all(np.isfinite(uv)) or np.any(pts_cam[:, 2] <= 0):
            return None
        if (
            uv[:, 0].min() < margin
            or uv[:, 1].min() < margin
            or uv[:, 0].max() > w - 1 - margin
            or uv[:, 1].max() > h - 1 - margin
        ):
            return None
        return R_cam_board, centre_cam

    # ------------------------------------------------------------------ timing
    def row_offsets_s(self) -> np.ndarray:
        """Start of every sensor row's exposure after the capture's start, s: the rolling
        shutter's line time, and half a frame interval for an interlaced second field."""
        rows = np.arange(self.camera.height)
        offsets = rows * self.line_time_s
        if self.interlace is not None:
            second = rows % 2 == (1 if self.interlace == "top-first" else 0)
            offsets = offsets + np.where(second, 0.5 / self.fps, 0.0)
        return offsets

    def row_times_s(self, t_start_s: float) -> np.ndarray:
        """Mid-exposure instant of every sensor row for a capture starting at ``t_start_s``."""
        return t_start_s + self.row_offsets_s() + self.exposure_s / 2

    def _rays_cam(self, ss: int) -> np.ndarray:
        if ss not in self._rays_cache:
            w, h = self.camera.image_size
            offsets = (np.arange(ss) + 0.5) / ss - 0.5
            v, u = np.mgrid[0:h, 0:w].astype(np.float64)
            uu = (u[:, None, :, None] + offsets[None, None, None, :]).repeat(ss, axis=1)
            vv = (v[:, None, :, None] + offsets[None, :, None, None]).repeat(ss, axis=3)
            uv = np.stack([uu.ravel(), vv.ravel()], axis=1)
            rays = self.camera.unproject(uv).reshape(h, ss, w, ss, 3)
            self._rays_cache[ss] = rays
        return self._rays_cache[ss]

    def _view_rays(self, pose: CameraPose, ss: int) -> _Rays:
        """The :class:`_Rays` of the ``ss`` x ``ss`` supersampled pixel rays from ``pose``
        (kept per pose: a view's pose is fixed, so every capture reuses them)."""
        key = (ss, pose.rotation_world_from_cam.tobytes(), pose.centre_world_mm.tobytes())
        if key not in self._view_rays_cache:
            self._view_rays_cache[key] = _rays_from(pose, self._rays_cam(ss).reshape(-1, 3))
        return self._view_rays_cache[key]

    def flicker_gain(self, t_start_s: float) -> np.ndarray:
        """``(H,)`` brightness of every sensor row for a capture starting at ``t_start_s``
        under the scene's flickering light (``camera.flicker_amplitude`` at
        ``flicker_hz``): ``1 + a sin(2 pi f t) sinc(f e)``, the sine averaged over the
        row's exposure ``e`` about its mid-instant ``t``; ones for a steady light."""
        cam = self.scene["camera"]
        amplitude, f_hz = float(cam["flicker_amplitude"]), float(cam["flicker_hz"])
        t_rows = self.row_times_s(t_start_s)
        if amplitude == 0 or f_hz == 0:
            return np.ones_like(t_rows)
        return 1.0 + amplitude * np.sinc(f_hz * self.exposure_s) * np.sin(
            2 * np.pi * f_hz * t_rows)

    # ------------------------------------------------------------------ rendering
    def render(
        self, t_start_s: float, *, view: str = "left", frame_index: int = 0
    ) -> tuple[np.ndarray, FrameTruth]:
        """Render one capture.

        Args:
            t_start_s: true start time of row 0's exposure.
            view: ``"left"`` (the only camera of a monocular scene) or ``"right"``.
            frame_index: index into per-frame board poses (calibration scenes).

        Returns:
            ``(image, truth)``: ``(H, W, 3)`` uint8 RGB and its :class:`FrameTruth`.
        """
        pose = camera_pose_from_scene(self.scene, view)
        h, w = self.camera.height, self.camera.width
        ss = self.supersample
        rays = self._view_rays(pose, ss)
        n_blur = self.blur_samples
        rows = np.arange(h)
        row_offsets_s = self.row_offsets_s()
        accum = np.zeros((h, ss, w, ss, 3), np.float32)
        truth = None
        shape = (h, ss, w, ss)
        row_of_ray = np.broadcast_to(rows[:, None, None, None], shape).ravel()
        for j in range(n_blur):
            t_rows = t_start_s + row_offsets_s + (j + 0.5) / n_blur * self.exposure_s
            # the belt's travel is a function of the instant alone: once a row, not a ray
            belt_rows = self.profile.travel_mm(t_rows)
            out = self._trace(rays, t_rows[row_of_ray], frame_index,
                              belt_mm=belt_rows[row_of_ray])
            accum += out[0].reshape(*shape, 3)
            if ss == 1 and n_blur % 2 == 1 and j == n_blur // 2:
                truth = tuple(a.reshape(h, w) for a in out[1:])
        if truth is None:
            t_rows = self.row_times_s(t_start_s)
            out = self._trace(self._view_rays(pose, 1), np.repeat(t_rows, w), frame_index,
                              belt_mm=np.repeat(self.profile.travel_mm(t_rows), w))
            truth = tuple(a.reshape(h, w) for a in out[1:])
        image = accum.mean(axis=(1, 3)) / n_blur
        image *= self.flicker_gain(t_start_s)[:, None, None].astype(np.float32)
        defocus_px = float(self.scene["camera"]["defocus_px"])
        if defocus_px > 0:  # a lens out of focus (or a misted housing): a Gaussian spread
            image = cv2.GaussianBlur(image, (0, 0), defocus_px, borderType=cv2.BORDER_REFLECT)
        image = self._sensor(image)
        belt_rows = self.profile.travel_mm(self.row_times_s(t_start_s))
        return image, FrameTruth(
            truth[0].astype(np.float32),
            truth[1].astype(np.float32),
            truth[2].astype(np.uint8),
            belt_rows,
        )

    def cast(
        self, uv: np.ndarray, t_s: np.ndarray | float, *, view: str = "left", frame_index: int = 0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact truth along the rays of arbitrary (sub-pixel) image points.

        Args:
            uv: ``(N, 2)`` distorted pixel coordinates.
            t_s: instant(s) of the rays, scalar or ``(N,)``.
            view: camera.
            frame_index: index into per-frame board poses.

        Returns:
            ``(depth_mm, height_mm, ids)``, each ``(N,)``.
        """
        rays = self.camera.unproject(np.asarray(uv, float))
        t = np.broadcast_to(np.asarray(t_s, float), (len(rays),))
        pose = camera_pose_from_scene(self.scene, view)
        _, depth, height, ids = self._trace(_rays_from(pose, rays), t, frame_index)
        return depth, height, ids

    def _trace(
        self, rays: _Rays, t_ray: np.ndarray, frame_index: int,
        belt_mm: np.ndarray | None = None,
    ) -> tuple[np.ndarray, ...]:
        """Trace ``rays`` at instants ``t_ray`` (the belt's travel then: ``belt_mm``, or
        computed); flat outputs."""
        if belt_mm is None:
            belt_mm = self.profile.travel_mm(t_ray)
        c, d = rays.c, rays.d
        hits = self._nearest_hits(rays, belt_mm, t_ray, frame_index)
        point = c + np.where(np.isfinite(hits.t), hits.t, 0.0)[:, None] * d
        valid = np.isfinite(hits.t) & rays.finite
        surface = self._surface_at(point, valid, hits, belt_mm, t_ray, frame_index)
        radiance = self._shade(rays.d_unit, point, hits.normal, surface)
        radiance[~valid] = 0.0
        depth = np.where(valid, hits.t, np.nan)
        # above the belt's surface beneath the point (a crowned belt's, or the plane)
        height = np.where(valid, point[:, 2] - self.belt_surface_mm(point[:, 1]), np.nan)
        height[surface.on_plane] = 0.0
        return radiance.astype(np.float32), depth, height, hits.ids

    def _nearest_hits(self, rays: _Rays, belt_mm: np.ndarray, t_ray: np.ndarray,
                      frame_index: int) -> _Hits:
        """The nearest surface along each ray (world): the belt / surroundings plane
        ``z = 0``, the objects (moved by ``belt_mm``), the boards."""
        n = rays.d.shape[0]
        normal = np.zeros((n, 3))
        normal[:, 2] = 1.0
        hits = _Hits(t=self._belt_t(rays).copy(), kind=np.zeros(n, np.int16), normal=normal,
                     ids=np.zeros(n, np.int32), mesh_gid=np.full(n, -1, np.int64))
        if self._objects:
            self._hit_objects(rays, belt_mm, t_ray, hits)
        self._hit_boards(rays.c, rays.d, frame_index, hits)
        return hits

    def _hit_objects(self, rays: _Rays, belt_mm: np.ndarray, t_ray: np.ndarray,
                     hits: _Hits) -> None:
        """Record in ``hits`` where a ray meets an object's mesh before what it met so far."""
        cand = np.flatnonzero(self._may_hit_objects(rays, belt_mm, t_ray))
        if not cand.size:
            return
        c, d = rays.c, rays.d
        for ray_scene in self._ray_scenes:
            rays = np.empty((cand.size, 6), np.float32)
            rays[:, :3] = c
            rays[:, 0] -= belt_mm[cand]
            if np.any(ray_scene.slide_mm_s != 0):
                rays[:, :2] -= t_ray[cand, None] * ray_scene.slide_mm_s
            rays[:, 3:] = d[cand]
            hit = ray_scene.scene.cast_rays(o3d.core.Tensor(rays))
            t_hit = hit["t_hit"].numpy().astype(np.float64)
            ok = np.isfinite(t_hit) & (t_hit < hits.t[cand])
            idx = cand[ok]
            hits.t[idx] = t_hit[ok]
            hits.kind[idx] = _HIT_MESH
            hits.normal[idx] = hit["primitive_normals"].numpy()[ok]
            to_index = np.zeros(max(ray_scene.objects) + 1, np.int64)
            for gid, obj in ray_scene.objects.items():
                to_index[gid] = obj.index
            hits.mesh_gid[idx] = to_index[hit["geometry_ids"].numpy()[ok].astype(np.int64)]

    def _hit_boards(self, c: np.ndarray, d: np.ndarray, frame_index: int, hits: _Hits) -> None:
        """Record in ``hits`` where a ray meets a board (at its pose of ``frame_index``)
        before what it met so far."""
        for board in self._boards:
            R_wb, t_wb = board.poses[frame_index % len(board.poses)]
            nb = R_wb[:, 2]
            # in the board's axes: the ray starts at ``start`` and runs along ``along``, so
            # its point on the board plane needs no (N, 3) temporaries
            along = d @ R_wb
            start = (c - t_wb) @ R_wb
            with np.errstate(divide="ignore", invalid="ignore"):
                t_b = -start[2] / along[:, 2]
            inside = (
                (np.abs(start[0] + t_b * along[:, 0]) <= board.size_mm[0] / 2)
                & (np.abs(start[1] + t_b * along[:, 1]) <= board.size_mm[1] / 2)
                & (t_b > 0)
                & (t_b < hits.t)
            )
            hits.t[inside] = t_b[inside]
            hits.kind[inside] = _HIT_BOARD
            hits.normal[inside] = nb
            hits.ids[inside] = board.index

    def _surface_at(self, point: np.ndarray, valid: np.ndarray, hits: _Hits,
                    belt_mm: np.ndarray, t_ray: np.ndarray, frame_index: int) -> _Surface:
        """Texture luminance, tint and specularity at the hit points (world ``point``); the
        surroundings' and objects' ids set in ``hits.ids``."""
        n = len(point)
        kind, ids = hits.kind, hits.ids
        width = float(self.scene["belt"]["width_mm"])
        on_plane = valid & (kind == _HIT_PLANE)
        on_belt = on_plane & (np.abs(point[:, 1]) <= width / 2)
        surround = on_plane & ~on_belt
        surface = _Surface(lum=np.zeros(n, np.float32), tint=np.zeros((n, 3), np.float32),
                           spec_k=np.zeros(n, np.float32), shin=np.ones(n, np.float32),
                           on_plane=on_plane, on_belt=on_belt)
        lum, tint, spec_k, shin = surface.lum, surface.tint, surface.spec_k, surface.shin
        if np.any(on_belt):
            bx = point[on_belt, 0] - belt_mm[on_belt]
            lum[on_belt] = self._belt_texture.sample(bx, point[on_belt, 1])
            tint[on_belt] = self._belt_texture.tint
            if self._belt_specular > 0:
                spec_k[on_belt] = self._belt_specular
                shin[on_belt] = self._belt_shininess
        if np.any(surround):
            lum[surround] = self._surround_texture.sample(point[surround, 0], point[surround, 1])
            tint[surround] = self._surround_texture.tint
            ids[surround] = SURROUNDINGS_ID
        for obj in self._objects:
            sel = (kind == _HIT_MESH) & (hits.mesh_gid == obj.index)
            if not np.any(sel):
                continue
            ids[sel] = obj.index
            p_belt = point[sel].copy()
            p_belt[:, 0] -= belt_mm[sel]
            if obj.slides:
                p_belt[:, :2] -= t_ray[sel, None] * obj.slide_mm_s
            p_obj = (p_belt - np.array([*obj.position_mm, obj.base_mm])) @ obj.rotation
            n_obj = hits.normal[sel] @ obj.rotation
            lum[sel] = _triplanar(obj.texture, p_obj, n_obj)
            tint[sel] = obj.texture.tint
            spec_k[sel] = obj.specular
            shin[sel] = obj.shininess
        for board in self._boards:
            R_wb, t_wb = board.poses[frame_index % len(board.poses)]
            sel = kind == _HIT_BOARD
            sel &= ids == board.index
            if np.any(sel):
                p_local = (point[sel] - t_wb) @ R_wb
                lum[sel] = board.texture.sample(p_local[:, 0], p_local[:, 1])
                tint[sel] = (1.0, 1.0, 1.0)
        return surface

    def _shade(self, d_unit: np.ndarray, point: np.ndarray, normal: np.ndarray,
               surface: _Surface) -> np.ndarray:
        """Radiance ``(N, 3)`` of the hit points seen along the unit rays ``d_unit``:
        Lambert + Blinn-Phong, with the normals turned to face the camera (in place)."""
        facing = np.einsum("ij,ij->i", normal, d_unit) > 0
        normal[facing] *= -1
        light = self._light
        ndotl = np.clip(normal @ light, 0.0, 1.0).astype(np.float32)
        lighting = self.scene["lighting"]
        shade = float(lighting["ambient"]) + float(lighting["diffuse"]) * ndotl
        radiance = surface.tint * (surface.lum * shade)[:, None]
        spec_k, on_belt = surface.spec_k, surface.on_belt
        if np.any(spec_k > 0):
            half = light[None, :] - d_unit
            if self._belt_specular > 0 and self._belt_light_line_mm is not None:
                half[on_belt] = _tube_light_direction(
                    self._belt_light_line_mm, point[on_belt], d_unit[on_belt]
                ) - d_unit[on_belt]
            half /= np.linalg.norm(half, axis=1, keepdims=True)
            ndoth = np.clip(np.einsum("ij,ij->i", normal, half), 0.0, 1.0)
            radiance += (spec_k * ndoth**surface.shin)[:, None].astype(np.float32)
        return radiance

    def _may_hit_objects(self, rays: _Rays, belt_mm: np.ndarray,
                         t_ray: np.ndarray) -> np.ndarray:
        """Rays whose path through the objects' height range crosses an object's box.

        Exact culling (a conservative test): a ray can only hit an object if its segment
        between the belt plane and the top of the tallest object, in the belt frame at the
        ray's instant, overlaps the object's axis-aligned footprint.
        """
        if not hasattr(self, "_boxes"):
            boxes = []
            for obj in self._objects:
                v = obj.vertices @ obj.rotation.T
                v[:, :2] += obj.position_mm
                v[:, 2] += obj.base_mm
                boxes.append((v.min(axis=0) - 1.0, v.max(axis=0) + 1.0))
            self._boxes = boxes
            self._z_top = max(hi[2] for _, hi in boxes)
            self._z_bottom = min(0.0, *(lo[2] for lo, _ in boxes)) if self._crown_mm < 0 else 0.0

        if rays.culling is None:
            rays.culling = _culling_terms(rays, self._z_top, self._z_bottom)
        x_lo, x_hi, ylo, yhi, always = rays.culling
        # x - belt is monotonic in x, so the least (greatest) of the two ends less the travel
        # is the least (greatest) end less it: the same bits as subtracting from both
        xlo, xhi = x_lo - belt_mm, x_hi - belt_mm
        hit = always.copy()
        for obj, (lo, hi) in zip(self._objects, self._boxes, strict=True):
            if obj.slides:
                sx, sy = t_ray * obj.slide_mm_s[0], t_ray * obj.slide_mm_s[1]
                hit |= ((xlo - sx <= hi[0]) & (xhi - sx >= lo[0])
                        & (ylo - sy <= hi[1]) & (yhi - sy >= lo[1]))
            else:
                hit |= (xlo <= hi[0]) & (xhi >= lo[0]) & (ylo <= hi[1]) & (yhi >= lo[1])
        return hit

    def _sensor(self, radiance: np.ndarray) -> np.ndarray:
        cam = self.scene["camera"]
        vign = float(cam["vignetting"])
        if vign > 0:
            rays = self._rays_cam(1)[:, 0, :, 0]
            cos_t = np.nan_to_num(1.0 / np.sqrt(rays[..., 0] ** 2 + rays[..., 1] ** 2 + 1.0))
            radiance = radiance * ((1 - vign) + vign * cos_t**4)[..., None].astype(np.float32)
        signal = radiance * float(cam["gain"]) * 255.0
        read = float(cam["read_noise_dn"])
        shot = float(cam["shot_noise_gain_dn"])
        if read > 0 or shot > 0:
            sigma = np.sqrt(read**2 + shot * np.clip(signal, 0, None))
            signal = signal + sigma * self._noise_rng.standard_normal(signal.shape).astype(
                np.float32
            )
        return np.clip(np.rint(signal), 0, 255).astype(np.uint8)

    # ------------------------------------------------------------------ accessors
    @property
    def objects(self) -> list[_Object]:
        """Belt-fixed objects (meshes in their object frame, placement in the belt frame)."""
        return self._objects

    @property
    def boards(self) -> list[_Board]:
        """Free-standing boards with per-frame poses."""
        return self._boards


def _culling_terms(rays: _Rays, z_top_mm: float, z_bottom_mm: float = 0.0
                   ) -> tuple[np.ndarray, ...]:
    """Where each ray crosses the objects' lowest (the belt plane, or below it in a
    trough) and top heights, before the belt's travel: ``(x_lo, x_hi, y_lo, y_hi,
    always)``, the two ends' least and greatest world x and y, and the rays always cast
    (those that do not go down to the belt; rays outside the lens model's domain (NaN)
    never are)."""
    c, d = rays.c, rays.d
    dz = d[:, 2]
    down = dz < -1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = np.where(down, (z_bottom_mm - c[2]) / dz, 0.0)
        t1 = np.where(down, (z_top_mm - c[2]) / dz, 0.0)
    x0 = c[0] + t0 * d[:, 0]
    x1 = c[0] + t1 * d[:, 0]
    y0 = c[1] + t0 * d[:, 1]
    y1 = c[1] + t1 * d[:, 1]
    return (np.minimum(x0, x1), np.maximum(x0, x1), np.minimum(y0, y1), np.maximum(y0, y1),
            ~down & rays.finite)


def _check_lens_invertible(camera: CameraModel, rays: np.ndarray) -> None:
    """Refuse a lens whose distortion folds back inside the image (no unique ray per pixel)."""
    r = np.hypot(rays[..., 0], rays[..., 1])
    if not np.all(np.isfinite(r)):
        raise InputError("the lens distortion has no inverse at some pixels (the image corners "
                         "lie outside the lens' image circle): weaken the distortion or raise "
                         "the focal length", "scene camera")
    radius = np.linspace(0.0, float(r.max()) * 1.02, 512)
    if camera.model == "fisheye":
        radius = radius[radius < 1e3]
    pts = np.column_stack([radius, np.zeros_like(radius)])
    distorted = np.hypot(*camera.distort_normalized(pts).T)
    if np.any(np.diff(distorted) <= 0):
        raise InputError("the lens distortion folds back inside the image (the distorted "
                         "radius stops growing): use coefficients that stay monotonic over "
                         "the field of view", "scene camera")


def _tube_light_direction(
    line_yz_mm: np.ndarray, points_mm: np.ndarray, d_unit: np.ndarray
) -> np.ndarray:
    """Unit directions from belt-plane points to a straight tube light along world x.

    The tube runs parallel to the travel at world ``(y, z) = line_yz_mm``. Of all its points,
    each belt point takes the one its mirror ray (the view ray ``d_unit`` reflected in the
    belt plane) reaches at the tube's height, so the Blinn-Phong half vector is exactly the
    belt normal wherever the mirror ray meets the tube: the highlight is a straight streak
    along the travel at a fixed world ``y`` (it does not move with the belt).

    Args:
        line_yz_mm: ``(2,)`` world ``(y, z)`` of the tube, mm (``z`` above the belt plane).
        points_mm: ``(N, 3)`` world points on the belt plane (``z = 0``).
        d_unit: ``(N, 3)`` unit view rays (camera to point, pointing down).

    Returns:
        ``(N, 3)`` unit light directions.
    """
    y_l, z_l = float(line_yz_mm[0]), float(line_yz_mm[1])
    rise_mm = z_l - points_mm[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        along_mm = np.nan_to_num(d_unit[:, 0] * rise_mm / -d_unit[:, 2])
    to_light = np.column_stack([along_mm, y_l - points_mm[:, 1], rise_mm])
    return to_light / np.linalg.norm(to_light, axis=1, keepdims=True)


def _triplanar(tex: textures.Texture, p: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Sample ``tex`` by projecting along the dominant axis of each surface normal."""
    axis = np.argmax(np.abs(n), axis=1)
    out = np.empty(len(p), np.float32)
    for a, (i, j) in enumerate(((1, 2), (0, 2), (0, 1))):
        sel = axis == a
        if np.any(sel):
            out[sel] = tex.sample(p[sel, i] + 137.0 * a, p[sel, j])
    return out
