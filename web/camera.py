"""Where to put the camera: the fleet framed in the part of the page the control panel leaves
free, from a chosen direction, and how large a metre is on screen.

Pinhole model of the browser's perspective camera (vertical field of view ``fov_rad``, image
``width_px`` x ``height_px``, z up). A point p seen from the camera at c looking along the
unit vector f, with right vector r = f x z / ||f x z||, lands at normalised device coordinate
x_ndc = ((p - c) . r) / (((p - c) . f) tan(h / 2)), where tan(h / 2) = tan(fov / 2) W / H.
The panel covers the right-most ``panel_px`` pixels, so the free area is x_ndc in
[-1, 1 - 2 P / W], centred on x_ndc = -P / W.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["VIEWS", "CameraPose", "frame_pair", "frame_sphere", "meters_per_pixel", "right_vector"]

FloatArray = NDArray[np.float64]

#: Viewing directions (camera to target, before normalising) of the preset views.
VIEWS: dict[str, tuple[float, float, float]] = {
    "fit": (0.55, 0.75, -0.6),
    "top": (0.0, 1e-3, -1.0),  # straight down; the tiny y keeps "up" (+z) well defined
    "side": (0.0, 1.0, -0.05),
}


@dataclass(frozen=True)
class CameraPose:
    """A camera position and the point it looks at, m."""

    position: tuple[float, float, float]
    look_at: tuple[float, float, float]


def right_vector(forward: ArrayLike) -> FloatArray:
    """The screen's right direction for a camera looking along forward, z up (unit)."""
    f = np.asarray(forward, dtype=np.float64)
    return _right(f / max(float(np.linalg.norm(f)), 1e-12))


def _right(forward: FloatArray) -> FloatArray:
    r = np.cross(forward, [0.0, 0.0, 1.0])
    norm = float(np.linalg.norm(r))
    return r / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])


def frame_sphere(
    center: ArrayLike,
    radius_m: float,
    direction: ArrayLike,
    *,
    fov_rad: float,
    width_px: float,
    height_px: float,
    panel_px: float = 0.0,
    margin: float = 0.75,
) -> CameraPose:
    """The pose that shows a sphere whole in the free part of the image.

    The distance D makes the sphere's angular radius a fraction ``margin`` of the smaller
    half-extent of the free area: D = R / (margin min(tan(fov/2), tan(h/2) (W - P) / W)).
    The target is moved right by s = (P / W) D tan(h/2) so that the centre lands at the
    middle of the free area, x_ndc = -P / W.

    Parameters
    ----------
    center : array_like, shape (3,)
        Sphere centre, m.
    radius_m : float
        Sphere radius, m (> 0).
    direction : array_like, shape (3,)
        Viewing direction, camera to target (normalised here).
    fov_rad : float
        Vertical field of view, rad.
    width_px, height_px : float
        Image size, px.
    panel_px : float
        Width of the panel over the right edge, px (0 <= panel_px < width_px / 2 used).
    margin : float
        Fraction of the free half-extent the sphere's radius may take.
    """
    c = np.asarray(center, dtype=np.float64)
    f = np.asarray(direction, dtype=np.float64)
    f = f / np.linalg.norm(f)
    if not (radius_m > 0 and fov_rad > 0 and width_px > 0 and height_px > 0):
        raise ValueError("radius, field of view and image size must be > 0")
    panel = float(np.clip(panel_px, 0.0, 0.5 * width_px))
    tan_v = np.tan(0.5 * fov_rad)
    tan_h = tan_v * width_px / height_px
    half = min(tan_v, tan_h * (width_px - panel) / width_px)
    distance = radius_m / (margin * half)
    shift = (panel / width_px) * distance * tan_h
    target = c + _right(f) * shift
    position = target - f * distance
    return CameraPose(
        position=(float(position[0]), float(position[1]), float(position[2])),
        look_at=(float(target[0]), float(target[1]), float(target[2])),
    )


def frame_pair(
    p: ArrayLike,
    q: ArrayLike,
    direction: ArrayLike,
    *,
    fov_rad: float,
    width_px: float,
    height_px: float,
    radius_m: float,
) -> CameraPose:
    """A pose that shows the segment p-q across the screen, as long as it can be.

    The viewing direction is ``direction`` with its component along p-q removed (the
    segment is then seen side on, at its full length), tilted down to at least 30 degrees
    below the horizon so that the ground stays behind the pair; the sphere of radius_m
    about the midpoint is framed (:func:`frame_sphere`).

    Parameters
    ----------
    p, q : array_like, shape (3,)
        The two points, m.
    direction : array_like, shape (3,)
        The current viewing direction (camera to target), kept as far as it can be.
    fov_rad, width_px, height_px : float
        As :func:`frame_sphere`.
    radius_m : float
        Radius framed about the midpoint, m (at least half the segment's length).
    """
    a, b = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
    gap = b - a
    length = float(np.linalg.norm(gap))
    u = gap / length if length > 1e-9 else np.array([1.0, 0.0, 0.0])
    f = np.asarray(direction, dtype=np.float64)
    f = f / max(float(np.linalg.norm(f)), 1e-12)
    f = f - float(f @ u) * u
    if float(np.linalg.norm(f)) < 0.2:  # looking along the pair: look across it instead
        f = np.cross(u, [0.0, 0.0, 1.0])
        if float(np.linalg.norm(f)) < 0.2:  # a vertical pair: look level
            f = np.array([0.0, 1.0, 0.0])
    f = f / float(np.linalg.norm(f))
    if f[2] > -np.sin(np.deg2rad(30.0)) and abs(u[2]) < 0.9:
        # 40 degrees down, in the plane across the pair, on the side the camera was
        level = np.cross([0.0, 0.0, 1.0], u)
        level = level / float(np.linalg.norm(level))
        level = level if float(level @ f) >= 0 else -level
        up = np.cross(u, level)
        up = up if up[2] >= 0 else -up
        f = np.cos(np.deg2rad(40.0)) * level - np.sin(np.deg2rad(40.0)) * up
    radius = max(float(radius_m), 0.5 * length, 1e-3)
    return frame_sphere(
        0.5 * (a + b), radius, f, fov_rad=fov_rad, width_px=width_px, height_px=height_px
    )


def meters_per_pixel(distance_m: float, fov_rad: float, height_px: float) -> float:
    """Size of one screen pixel at a distance along the view axis, m: 2 D tan(fov/2) / H."""
    return 2.0 * float(distance_m) * float(np.tan(0.5 * fov_rad)) / float(height_px)
