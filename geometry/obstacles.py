r"""Static obstacles: sphere, axis-aligned box, vertical cylinder (metres).

Each obstacle gives its python-fcl collision object (used by ``verify.plan_check`` for the
certified distance) and an exact signed distance in numpy (used by the planner and by
tests): positive outside, negative inside, 1-Lipschitz in the point, which is what makes
the Lipschitz bound between time samples sound.

- sphere: :math:`\phi(p) = \|p - c\| - r`;
- box with half extents h: with :math:`q = |p - c| - h`,
  :math:`\phi(p) = \|\max(q, 0)\| + \min(\max_i q_i, 0)`;
- cylinder (axis z) of radius r and half height hz: with
  :math:`q = (\|(p - c)_{xy}\| - r,\ |(p - c)_z| - h_z)`, the same formula in 2-D.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:  # python-fcl is imported lazily: it costs ~0.1 s
    import fcl

__all__ = ["Box", "Cylinder", "Obstacle", "Sphere"]

FloatArray = NDArray[np.float64]


def _vector3(value: ArrayLike, name: str) -> FloatArray:
    v = np.array(value, dtype=np.float64)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be a finite array of shape (3,), got {value!r}")
    v.setflags(write=False)
    return v


def _positive(value: float, name: str) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return v


def _points(points: ArrayLike) -> tuple[FloatArray, bool]:
    p = np.asarray(points, dtype=np.float64)
    single = p.ndim == 1
    p = np.atleast_2d(p)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (3,) or (m, 3), got {np.shape(points)}")
    return p, single


def _box_formula(q: FloatArray) -> FloatArray:
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    return outside + inside


def _result(d: FloatArray, single: bool) -> FloatArray | float:
    return float(d[0]) if single else d


def _boxes(lo: ArrayLike, hi: ArrayLike) -> tuple[FloatArray, FloatArray]:
    lo_a = np.atleast_2d(np.asarray(lo, dtype=np.float64))
    hi_a = np.atleast_2d(np.asarray(hi, dtype=np.float64))
    if lo_a.shape != hi_a.shape or lo_a.ndim != 2 or lo_a.shape[1] != 3:
        raise ValueError(
            f"lo and hi must both have shape (m, 3) or (3,), got {np.shape(lo)} and {np.shape(hi)}"
        )
    if np.any(lo_a > hi_a):
        raise ValueError("lo must be <= hi on every axis")
    return lo_a, hi_a


def _gap(lo: FloatArray, hi: FloatArray, olo: FloatArray, ohi: FloatArray) -> FloatArray:
    """Per-axis gap between intervals [lo, hi] and [olo, ohi] (0 where they overlap)."""
    return np.maximum(0.0, np.maximum(olo - hi, lo - ohi))


@dataclass(frozen=True, eq=False)
class Sphere:
    """Sphere of centre ``center`` (m) and radius ``radius`` (m)."""

    center: FloatArray
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector3(self.center, "center"))
        object.__setattr__(self, "radius", _positive(self.radius, "radius"))

    def signed_distance(self, points: ArrayLike) -> FloatArray | float:
        """Signed distance (m) of points (m, 3) or (3,): positive outside."""
        p, single = _points(points)
        return _result(np.linalg.norm(p - self.center, axis=1) - self.radius, single)

    def aabb(self) -> tuple[FloatArray, FloatArray]:
        """Axis-aligned bounding box (lo, hi), m."""
        return self.center - self.radius, self.center + self.radius

    def box_distance(self, lo: ArrayLike, hi: ArrayLike) -> FloatArray:
        """Exact distance (m) from the sphere to axis-aligned boxes [lo, hi] (m, 3); 0 if they meet.

        The nearest box point to the centre is the centre clamped to the box.
        """
        lo_a, hi_a = _boxes(lo, hi)
        gap = _gap(lo_a, hi_a, self.center, self.center)
        return np.maximum(np.linalg.norm(gap, axis=1) - self.radius, 0.0)

    def fcl_object(self) -> fcl.CollisionObject:
        """python-fcl collision object at the obstacle's pose."""
        import fcl

        return fcl.CollisionObject(fcl.Sphere(self.radius), fcl.Transform(self.center.copy()))


@dataclass(frozen=True, eq=False)
class Box:
    """Axis-aligned box of centre ``center`` (m) and half extents ``half_extents`` (m)."""

    center: FloatArray
    half_extents: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector3(self.center, "center"))
        h = _vector3(self.half_extents, "half_extents")
        if np.any(h <= 0.0):
            raise ValueError(f"half_extents must all be > 0, got {h.tolist()}")
        object.__setattr__(self, "half_extents", h)

    def signed_distance(self, points: ArrayLike) -> FloatArray | float:
        """Signed distance (m) of points (m, 3) or (3,): positive outside."""
        p, single = _points(points)
        return _result(_box_formula(np.abs(p - self.center) - self.half_extents), single)

    def aabb(self) -> tuple[FloatArray, FloatArray]:
        """Axis-aligned bounding box (lo, hi), m."""
        return self.center - self.half_extents, self.center + self.half_extents

    def support(self, normal: FloatArray) -> float:
        """max over the box of normal . (x - center), m: sum_d |n_d| h_d."""
        return float(np.abs(normal) @ self.half_extents)

    def nearest_offsets(self, rel: FloatArray) -> FloatArray:
        """The box's points nearest to points at offsets ``rel`` (m, 3) from its centre, as offsets."""
        return np.clip(rel, -self.half_extents, self.half_extents)

    def box_distance(self, lo: ArrayLike, hi: ArrayLike) -> FloatArray:
        """Exact distance (m) from the box to axis-aligned boxes [lo, hi] (m, 3); 0 if they meet.

        Both are products of intervals, so the squared distance is the sum of the squared
        per-axis interval gaps.
        """
        lo_a, hi_a = _boxes(lo, hi)
        olo, ohi = self.aabb()
        return np.linalg.norm(_gap(lo_a, hi_a, olo, ohi), axis=1)

    def fcl_object(self) -> fcl.CollisionObject:
        """python-fcl collision object at the obstacle's pose."""
        import fcl

        size = 2.0 * self.half_extents
        return fcl.CollisionObject(fcl.Box(*size), fcl.Transform(self.center.copy()))


@dataclass(frozen=True, eq=False)
class Cylinder:
    """Cylinder with axis +z, centre ``center`` (m), ``radius`` (m), ``half_height`` (m)."""

    center: FloatArray
    radius: float
    half_height: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector3(self.center, "center"))
        object.__setattr__(self, "radius", _positive(self.radius, "radius"))
        object.__setattr__(self, "half_height", _positive(self.half_height, "half_height"))

    def signed_distance(self, points: ArrayLike) -> FloatArray | float:
        """Signed distance (m) of points (m, 3) or (3,): positive outside."""
        p, single = _points(points)
        rel = p - self.center
        q = np.stack(
            [np.hypot(rel[:, 0], rel[:, 1]) - self.radius, np.abs(rel[:, 2]) - self.half_height],
            axis=1,
        )
        return _result(_box_formula(q), single)

    def aabb(self) -> tuple[FloatArray, FloatArray]:
        """Axis-aligned bounding box (lo, hi), m."""
        h = np.array([self.radius, self.radius, self.half_height])
        return self.center - h, self.center + h

    def support(self, normal: FloatArray) -> float:
        """max over the cylinder of normal . (x - center), m: r |n_xy| + h |n_z|."""
        return float(
            self.radius * np.hypot(normal[0], normal[1]) + self.half_height * abs(normal[2])
        )

    def nearest_offsets(self, rel: FloatArray) -> FloatArray:
        """The cylinder's points nearest to points at offsets ``rel`` (m, 3) from its centre."""
        rho = np.hypot(rel[:, 0], rel[:, 1])
        shrink = np.minimum(1.0, self.radius / np.maximum(rho, 1e-300))
        return np.c_[
            rel[:, :2] * shrink[:, None], np.clip(rel[:, 2], -self.half_height, self.half_height)
        ]

    def box_distance(self, lo: ArrayLike, hi: ArrayLike) -> FloatArray:
        """Exact distance (m) from the cylinder to axis-aligned boxes [lo, hi] (m, 3); 0 if they meet.

        Cylinder and box are both (planar set) x (interval in z), so the squared distance is
        the squared rectangle-to-disk distance in xy plus the squared gap in z.
        """
        lo_a, hi_a = _boxes(lo, hi)
        c = self.center
        xy_gap = _gap(lo_a[:, :2], hi_a[:, :2], c[:2], c[:2])
        d_xy = np.maximum(np.linalg.norm(xy_gap, axis=1) - self.radius, 0.0)
        d_z = _gap(lo_a[:, 2], hi_a[:, 2], c[2] - self.half_height, c[2] + self.half_height)
        return np.hypot(d_xy, d_z)

    def fcl_object(self) -> fcl.CollisionObject:
        """python-fcl collision object at the obstacle's pose (fcl's cylinder axis is z)."""
        import fcl

        return fcl.CollisionObject(
            fcl.Cylinder(self.radius, 2.0 * self.half_height), fcl.Transform(self.center.copy())
        )


Obstacle = Sphere | Box | Cylinder
"""Any static obstacle."""
