"""Shapes and colours of the scene: a small quadrotor mesh, box edges, sampled paths.

All shapes are plain numpy arrays (vertices (V, 3), faces (F, 3), segments (S, 2, 3)) so that
one mesh is shared by every vehicle (batched instances on the client) and tests can check
them without a browser.
"""

from __future__ import annotations

import colorsys

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fleetsync.geometry.trajectory import Trajectory

__all__ = [
    "box_edges",
    "grid_segments",
    "polyline_segments",
    "quadrotor_mesh",
    "sample_path",
    "scene_bounds",
    "simplify_polyline",
    "sphere_mesh",
    "vehicle_colors",
]

FloatArray = NDArray[np.float64]


def vehicle_colors(n: int) -> NDArray[np.uint8]:
    """n RGB colours (uint8, shape (n, 3)), deterministic, all distinct for n <= 400.

    Hues step by the golden angle so that neighbours in the list stay far apart for any n,
    within [0.07, 0.92] of the colour wheel: red (hue near 0) is kept free for the
    pairs closer than E, the viewer's only use of red.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    golden = 0.381966011250105
    out = np.empty((n, 3), dtype=np.uint8)
    for i in range(n):
        hue = 0.07 + 0.85 * ((0.01 + i * golden) % 1.0)
        value = 0.85 if (i // 7) % 2 == 0 else 0.65
        rgb = colorsys.hsv_to_rgb(hue, 0.75, value)
        out[i] = np.round(np.array(rgb) * 255).astype(np.uint8)
    return out


def _box(center: ArrayLike, half: ArrayLike, yaw: float = 0.0) -> tuple[FloatArray, NDArray]:
    c, h = np.asarray(center, float), np.asarray(half, float)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    v = corners * h
    cy, sy = np.cos(yaw), np.sin(yaw)
    rot = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    v = v @ rot.T + c
    # corner index = 4 * ix + 2 * iy + iz
    f = np.array(
        [
            [0, 1, 3], [0, 3, 2],  # x-
            [4, 6, 7], [4, 7, 5],  # x+
            [0, 4, 5], [0, 5, 1],  # y-
            [2, 3, 7], [2, 7, 6],  # y+
            [0, 2, 6], [0, 6, 4],  # z-
            [1, 5, 7], [1, 7, 3],  # z+
        ]
    )  # fmt: skip
    return v, f


def _flat_disc(center: ArrayLike, radius: float, segments: int) -> tuple[FloatArray, NDArray]:
    """A flat horizontal polygon (a triangle fan, one face: draw it double-sided)."""
    ang = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    ring = np.stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros(segments)], axis=1)
    v = np.vstack([[[0.0, 0.0, 0.0]], ring]) + np.asarray(center, float)
    k = np.arange(segments)
    return v, np.stack([np.zeros(segments, int), 1 + k, 1 + (k + 1) % segments], axis=1)


#: Sides of a rotor disc of the quadrotor mesh.
ROTOR_SEGMENTS = 8


def quadrotor_mesh(arm_m: float = 0.3) -> tuple[NDArray[np.float32], NDArray[np.uint32]]:
    """A low-poly quadrotor in the X configuration, centred on the origin, z up.

    A centre box, two crossed arm boxes and four flat octagonal rotor discs: 68 triangles.
    Draw it double-sided (the discs have one face). A software renderer pays for every
    instanced triangle on every frame, and at a vehicle's few pixels on screen closed
    12-sided rotor cylinders (228 triangles in all) looked the same at three times the cost.

    Parameters
    ----------
    arm_m : float
        Distance from the centre to a rotor axis, m.

    Returns
    -------
    vertices : ndarray, shape (V, 3), float32, m
    faces : ndarray, shape (F, 3), uint32
    """
    if not (np.isfinite(arm_m) and arm_m > 0):
        raise ValueError(f"arm_m must be finite and > 0 m, got {arm_m}")
    a = float(arm_m)
    parts = [_box([0, 0, 0], [0.28 * a, 0.28 * a, 0.1 * a])]
    for yaw in (np.pi / 4, -np.pi / 4):
        parts.append(_box([0, 0, 0.02 * a], [a, 0.05 * a, 0.04 * a], yaw))
    for k in range(4):
        ang = np.pi / 4 + k * np.pi / 2
        tip = [a * np.cos(ang), a * np.sin(ang), 0.1 * a]
        parts.append(_flat_disc(tip, 0.45 * a, ROTOR_SEGMENTS))
    vertices, faces, offset = [], [], 0
    for v, f in parts:
        vertices.append(v)
        faces.append(f + offset)
        offset += v.shape[0]
    return np.vstack(vertices).astype(np.float32), np.vstack(faces).astype(np.uint32)


def sphere_mesh(
    radius: float, rings: int = 8, segments: int = 16
) -> tuple[NDArray[np.float32], NDArray[np.uint32]]:
    """A UV sphere of the given radius centred on the origin, as (vertices, faces), m."""
    if not radius > 0 or rings < 2 or segments < 3:
        raise ValueError(
            f"need radius > 0 m, rings >= 2, segments >= 3; got {radius}, {rings}, {segments}"
        )
    polar = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    azim = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    p, a = np.meshgrid(polar, azim, indexing="ij")
    body = np.stack([np.sin(p) * np.cos(a), np.sin(p) * np.sin(a), np.cos(p)], axis=-1)
    v = np.vstack([[[0.0, 0.0, 1.0]], body.reshape(-1, 3), [[0.0, 0.0, -1.0]]]) * radius
    top, bottom = 0, v.shape[0] - 1

    def ring(r: int, k: int) -> int:
        return 1 + r * segments + k % segments

    faces = []
    for k in range(segments):
        faces.append([top, ring(0, k), ring(0, k + 1)])
        faces.append([bottom, ring(rings - 2, k + 1), ring(rings - 2, k)])
        for r in range(rings - 2):
            a0, a1 = ring(r, k), ring(r, k + 1)
            b0, b1 = ring(r + 1, k), ring(r + 1, k + 1)
            faces += [[a0, b0, b1], [a0, b1, a1]]
    return v.astype(np.float32), np.array(faces, dtype=np.uint32)


def grid_segments(
    center: ArrayLike, size_m: float, cell_m: float, section_every: int = 5
) -> tuple[FloatArray, FloatArray]:
    """A square horizontal grid as line segments: (cell lines, section lines), each (S, 2, 3).

    The square has side size_m (rounded up to whole cells) and is centred on center (its
    height is center's z). Every section_every-th line, counted from the centre, and the
    border are section lines; the others are cell lines.
    """
    if not (size_m > 0 and cell_m > 0 and section_every >= 1):
        raise ValueError(
            f"need size_m > 0 m, cell_m > 0 m, section_every >= 1; got {size_m}, {cell_m}, "
            f"{section_every}"
        )
    c = np.asarray(center, dtype=np.float64).reshape(3)
    half = int(np.ceil(0.5 * size_m / cell_m))
    k = np.arange(-half, half + 1)
    offsets = k * cell_m
    extent = half * cell_m
    major = (k % section_every == 0) | (np.abs(k) == half)
    out = []
    for keep in (~major, major):
        o = offsets[keep]
        along_x = np.stack(
            [np.stack([-np.full_like(o, extent), o], 1), np.stack([np.full_like(o, extent), o], 1)],
            axis=1,
        )  # (m, 2, 2): lines of constant y
        along_y = along_x[:, :, ::-1]  # lines of constant x
        xy = np.concatenate([along_x, along_y])
        segs = np.concatenate([xy, np.zeros((len(xy), 2, 1))], axis=2) + c
        out.append(segs)
    return out[0], out[1]


def box_edges(lo: ArrayLike, hi: ArrayLike) -> FloatArray:
    """The edges of the axis-aligned box [lo, hi] as segments, shape (S, 2, 3), m.

    A full box has S = 12. An axis with lo == hi (a geofence that pins the height, say)
    flattens the box: its zero-length edges are dropped and coinciding edges drawn once,
    so a rectangle has 4 edges, a segment 1 and a point none.
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if lo.shape != (3,) or hi.shape != (3,) or not np.all(hi >= lo):
        raise ValueError(f"lo and hi must be (3,) with hi >= lo, got {lo} and {hi}")
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    edges: list[list[NDArray[np.float64]]] = []
    seen: set[tuple[float, ...]] = set()
    for i in range(8):
        for j in range(i + 1, 8):
            # corners differ in exactly one coordinate (index bits 4, 2, 1)
            if bin(i ^ j).count("1") != 1 or np.array_equal(corners[i], corners[j]):
                continue
            key = tuple(np.concatenate([corners[i], corners[j]]))
            if key not in seen:
                seen.add(key)
                edges.append([corners[i], corners[j]])
    return np.array(edges, dtype=np.float64).reshape(-1, 2, 3)


def sample_path(trajectory: Trajectory, samples_per_piece: int = 64) -> FloatArray:
    """Points along a planned path x(t), t in [0, t*], dense enough to draw it, shape (m, 3).

    Each Bezier piece gets samples_per_piece + 1 points (shared ends counted once), capped
    at 2000 points for long multi-piece paths.
    """
    if samples_per_piece < 1:
        raise ValueError(f"samples_per_piece must be >= 1, got {samples_per_piece}")
    count = min(trajectory.n_pieces * samples_per_piece + 1, 2000)
    return trajectory.evaluate(np.linspace(0.0, trajectory.duration, count))


def simplify_polyline(points: ArrayLike, tolerance_m: float) -> FloatArray:
    """The fewest points of a polyline (m, 3) that stay within tolerance_m of it (RDP).

    Ramer-Douglas-Peucker: keep both ends; recursively keep the point farthest from the
    chord of each span while that distance exceeds tolerance_m. Every dropped point is
    within tolerance_m of the simplified line, so a path drawn with a tolerance of about a
    pixel looks the same with far fewer segments (a straight piece becomes one segment).

    Parameters
    ----------
    points : array_like, shape (m, 3)
        The polyline, m.
    tolerance_m : float
        Largest distance of a dropped point from the simplified polyline, m (>= 0).

    Returns
    -------
    ndarray, shape (k, 3), k <= m
        A subsequence of points including the first and the last.
    """
    p = np.asarray(points, dtype=np.float64)
    if not (np.isfinite(tolerance_m) and tolerance_m >= 0):
        raise ValueError(f"tolerance_m must be finite and >= 0 m, got {tolerance_m}")
    if len(p) < 3:
        return p.copy()
    keep = np.zeros(len(p), dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, len(p) - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        a, b = p[i], p[j]
        ab = b - a
        length2 = float(ab @ ab)
        inner = p[i + 1 : j]
        if length2 == 0.0:
            dist = np.linalg.norm(inner - a, axis=1)
        else:
            s = np.clip((inner - a) @ ab / length2, 0.0, 1.0)
            dist = np.linalg.norm(inner - (a + s[:, None] * ab), axis=1)
        k = int(np.argmax(dist))
        if dist[k] > tolerance_m:
            m = i + 1 + k
            keep[m] = True
            stack += [(i, m), (m, j)]
    return p[keep]


def polyline_segments(points: ArrayLike) -> FloatArray:
    """Consecutive points (..., m, 3) as segments (..., m-1, 2, 3)."""
    p = np.asarray(points, dtype=np.float64)
    return np.stack([p[..., :-1, :], p[..., 1:, :]], axis=-2)


def scene_bounds(points: ArrayLike, geofence: tuple[ArrayLike, ArrayLike] | None) -> FloatArray:
    """Lower and upper corners (2, 3) of everything drawn: the points and the geofence."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    lo, hi = p.min(axis=0), p.max(axis=0)
    if geofence is not None:
        lo = np.minimum(lo, np.asarray(geofence[0], float))
        hi = np.maximum(hi, np.asarray(geofence[1], float))
    return np.stack([lo, hi])
