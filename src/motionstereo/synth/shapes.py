"""Closed triangle meshes of the objects the renderer places on the belt.

Every builder returns ``(vertices_mm (V, 3) float64, triangles (T, 3) int32)`` in the object
frame: origin at the centre of the footprint on the belt plane, x along the object's length,
z up, so the object rests on ``z = 0``. Triangles are wound counter-clockwise seen from outside.
"""

from __future__ import annotations

import numpy as np

from motionstereo.errors import InputError

Mesh = tuple[np.ndarray, np.ndarray]


def pyramid(base_x_mm: float, base_y_mm: float, height_mm: float) -> Mesh:
    """Square (or rectangular) pyramid with its apex over the base centre."""
    _positive(base_x_mm=base_x_mm, base_y_mm=base_y_mm, height_mm=height_mm)
    hx, hy = base_x_mm / 2, base_y_mm / 2
    v = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0], [0, 0, height_mm]], float)
    t = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4], [0, 2, 1], [0, 3, 2]], np.int32)
    return v, t


def box(length_mm: float, width_mm: float, height_mm: float) -> Mesh:
    """Axis-aligned box resting on the belt."""
    _positive(length_mm=length_mm, width_mm=width_mm, height_mm=height_mm)
    hx, hy = length_mm / 2, width_mm / 2
    v = np.array([[x, y, z] for z in (0, height_mm) for y in (-hy, hy) for x in (-hx, hx)], float)
    # vertex index = 4*z + 2*y + x
    t = np.array(
        [
            [0, 2, 1],
            [1, 2, 3],  # bottom (normal -z)
            [4, 5, 6],
            [5, 7, 6],  # top
            [0, 1, 4],
            [1, 5, 4],  # y = -hy
            [2, 6, 3],
            [3, 6, 7],  # y = +hy
            [0, 4, 2],
            [2, 4, 6],  # x = -hx
            [1, 3, 5],
            [3, 7, 5],  # x = +hx
        ],
        np.int32,
    )
    return v, t


def cylinder(diameter_mm: float, height_mm: float, *, segments: int = 96) -> Mesh:
    """Upright cylinder standing on the belt (faceted with ``segments`` sides)."""
    _positive(diameter_mm=diameter_mm, height_mm=height_mm)
    a = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    r = diameter_mm / 2
    ring = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    bottom = np.column_stack([ring, np.zeros(segments)])
    top = np.column_stack([ring, np.full(segments, height_mm)])
    v = np.vstack([bottom, top, [[0, 0, 0], [0, 0, height_mm]]])
    cb, ct = 2 * segments, 2 * segments + 1
    tris = []
    for i in range(segments):
        j = (i + 1) % segments
        tris += [[i, j, segments + i], [j, segments + j, segments + i]]
        tris += [[cb, j, i], [ct, segments + i, segments + j]]
    return v, np.array(tris, np.int32)


def fish(
    length_mm: float,
    *,
    body_width_ratio: float = 0.24,
    thickness_ratio: float = 0.11,
    stations: int = 64,
    ring: int = 24,
) -> Mesh:
    """A fish lying on its side: a smooth lofted body, a narrow peduncle and a thin tail fan.

    Args:
        length_mm: nose-to-tail length (along x, nose at +x).
        body_width_ratio: largest footprint width (the fish's dorso-ventral depth) / length.
        thickness_ratio: largest height above the belt / length.
        stations: cross-sections along the length.
        ring: vertices per half cross-section (from one belt contact to the other).

    Returns:
        A closed mesh whose flat underside lies on the belt.
    """
    _positive(length_mm=length_mm)
    s = np.linspace(0.0, 1.0, stations)  # 0 = nose, 1 = tail tip
    width = np.empty_like(s)
    height = np.empty_like(s)
    half_w_max = body_width_ratio * length_mm / 2
    h_max = thickness_ratio * length_mm
    body = s <= 0.8
    sb = s[body] / 0.8
    # smooth body: rounded head, widest at ~35 %, tapering to the peduncle
    profile = np.sin(np.pi * np.clip(sb, 0, 1) ** 0.75) ** 0.8
    peduncle = 0.12
    width[body] = half_w_max * np.maximum(profile, peduncle * sb**4)
    height[body] = h_max * np.maximum(profile, 0.08 * sb**4) ** 1.1
    st = (s[~body] - 0.8) / 0.2
    width[~body] = half_w_max * (peduncle + (1.1 - peduncle) * st**1.3)
    height[~body] = h_max * 0.08 * (1 - 0.7 * st) + 0.8
    x = length_mm / 2 - s * length_mm
    phi = np.linspace(0, np.pi, ring)
    verts = [[length_mm / 2, 0.0, 0.0]]  # nose tip
    for i in range(1, stations):
        y = width[i] * np.cos(phi)
        z = height[i] * np.sin(phi) ** 0.9
        verts += np.column_stack([np.full(ring, x[i]), y, z]).tolist()
    v = np.array(verts, float)
    tris: list[list[int]] = []

    def idx(station: int, k: int) -> int:
        return 1 + (station - 1) * ring + k

    # nose fan, then quads between stations; the ring is open at the bottom (phi=0 and pi
    # both lie on z=0), so a flat bottom strip closes each section pair
    for k in range(ring - 1):
        tris.append([0, idx(1, k + 1), idx(1, k)])
    tris.append([0, idx(1, 0), idx(1, ring - 1)])
    for i in range(1, stations - 1):
        for k in range(ring - 1):
            a, b = idx(i, k), idx(i, k + 1)
            c, d = idx(i + 1, k), idx(i + 1, k + 1)
            tris += [[a, b, d], [a, d, c]]
        a, b = idx(i, ring - 1), idx(i, 0)
        c, d = idx(i + 1, ring - 1), idx(i + 1, 0)
        tris += [[a, b, d], [a, d, c]]
    last = stations - 1
    centre = len(v)
    v = np.vstack([v, [[x[last], 0.0, 0.0]]])
    for k in range(ring - 1):
        tris.append([centre, idx(last, k), idx(last, k + 1)])
    tris.append([centre, idx(last, ring - 1), idx(last, 0)])
    # the loft above is wound inward; flip to the outward convention of every builder
    return v, np.array(tris, np.int32)[:, ::-1].copy()


def board(width_mm: float, height_mm: float) -> Mesh:
    """A flat rectangle in the object's (x, y) plane at z = 0, facing +z (two-sided)."""
    _positive(width_mm=width_mm, height_mm=height_mm)
    hx, hy = width_mm / 2, height_mm / 2
    v = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0]], float)
    t = np.array([[0, 1, 2], [0, 2, 3], [0, 2, 1], [0, 3, 2]], np.int32)
    return v, t


def mesh_volume_mm3(vertices: np.ndarray, triangles: np.ndarray) -> float:
    """Enclosed volume of a closed, outward-wound mesh (divergence theorem)."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def build(kind: str, size_mm: list[float]) -> Mesh:
    """Build a mesh by kind name (``pyramid``, ``box``, ``cylinder``, ``fish``, ``board``).

    Args:
        kind: shape name.
        size_mm: pyramid ``[base_x, base_y, height]``, box ``[length, width, height]``,
            cylinder ``[diameter, height]``, fish ``[length]`` or ``[length, width, height]``,
            board ``[width, height]``.
    """
    expected = {"pyramid": 3, "box": 3, "cylinder": 2, "fish": 1, "board": 2}
    if kind not in expected:
        raise InputError(f"unknown object kind {kind!r}; use one of {sorted(expected)}")
    if kind == "fish" and len(size_mm) == 3:
        length, width, height = (float(x) for x in size_mm)
        _positive(length_mm=length, width_mm=width, height_mm=height)
        return fish(length, body_width_ratio=width / length, thickness_ratio=height / length)
    if len(size_mm) != expected[kind]:
        raise InputError(f"{kind} needs size_mm with {expected[kind]} values, got {size_mm}")
    builder = {"pyramid": pyramid, "box": box, "cylinder": cylinder, "fish": fish, "board": board}
    return builder[kind](*[float(x) for x in size_mm])


def _positive(**values: float) -> None:
    for name, value in values.items():
        if not value > 0:
            raise InputError(f"{name} must be > 0, got {value}")
