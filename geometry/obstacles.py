r"""Static obstacles: the obstacle protocol and its shapes (metres): sphere, axis-aligned box,
vertical cylinder, capsule.

Every consumer (the planner's keep-out rows, the plan certificate, the mission schema, the
messages, the scene file, the viewer and the figures) asks an obstacle through the
:class:`Obstacle` protocol, never by its type: a new shape is one class here that follows
the protocol (and registers its scene form with :func:`obstacle_kind`), plus its model in
the mission schema.

The protocol, for an obstacle :math:`O \subset \mathbb{R}^3` (closed, convex) of reference
point :math:`c` (``center``):

- ``signed_distance(p)``: :math:`\phi(p)`, the exact signed distance, positive outside,
  negative inside, 1-Lipschitz in the point, which is what makes the Lipschitz bound
  between time samples of ``verify.plan_check`` sound;
- ``aabb()``: an axis-aligned box containing O;
- ``box_distance(lo, hi)``: a sound lower bound of :math:`\min_{x \in B} \max(\phi(x), 0)`
  for axis-aligned boxes B = [lo, hi], tending to that distance as B shrinks (all shapes
  here give it exactly, up to rounding that is subtracted);
- ``support(n)``: :math:`h_O(n) = \max_{x \in O} n \cdot (x - c)`;
- ``nearest_offsets(r)``: the point of O nearest to :math:`c + r`, as an offset from c
  (:math:`c + r` itself when it is inside);
- ``fcl_object()``: the python-fcl collision object, at the obstacle's pose;
- ``keep_out(P, e)``: candidate sufficient conditions on the control points P (N+1, 3) of a
  Bezier piece for :math:`\phi(x(\tau)) \ge e` on the whole piece, each with its margin
  (how far P is from violating it, m): a :class:`BallKeepOut` or a :class:`HalfSpaceKeepOut`.
  The planner keeps the candidate with the largest margin (the first among equals);
- ``to_scene()`` / ``from_scene(doc)``: the one plain form of the obstacle, shared by the
  mission schema (YAML), scene.json and the messages' ``kind``;
- ``mesh()`` and ``outline(axes, grow)``: what the viewer and the figures draw;
- ``describe()``: a one-line description for messages.

Shapes, with their signed distances:

- sphere: :math:`\phi(p) = \|p - c\| - r`;
- box with half extents h: with :math:`q = |p - c| - h`,
  :math:`\phi(p) = \|\max(q, 0)\| + \min(\max_i q_i, 0)`;
- cylinder (axis z) of radius r and half height hz: with
  :math:`q = (\|(p - c)_{xy}\| - r,\ |(p - c)_z| - h_z)`, the same formula in 2-D;
- capsule (segment ab grown by r): :math:`\phi(p) = \|p - q(p)\| - r`, q(p) the point of the
  segment nearest to p.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import (
    TYPE_CHECKING,
    ClassVar,
    Protocol,
    TypeAlias,
    TypeVar,
    cast,
    runtime_checkable,
)

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:  # python-fcl is imported lazily: it costs ~0.1 s
    import fcl

__all__ = [
    "BallKeepOut",
    "Box",
    "Capsule",
    "Cylinder",
    "HalfSpaceKeepOut",
    "KeepOut",
    "Obstacle",
    "Outline",
    "SceneFormError",
    "Sphere",
    "check_obstacles",
    "from_scene",
    "obstacle_kind",
    "obstacle_kinds",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
#: Names a keep-out condition in the planner's row keys: ``("face", 2, 1.0)``,
#: ``("plane", -1, 0.0, nx, ny, nz)``.
ConditionKey: TypeAlias = tuple[str | int | float, ...]


# --------------------------------------------------------------------------- the contract


@dataclass(frozen=True, eq=False)
class BallKeepOut:
    r"""Keep-out condition :math:`\|F (x(\tau) - c)\| \ge \rho` on the whole piece.

    F (k, 3) has orthonormal rows: k = 3 is a ball around c, k = 2 the outside of an
    infinite cylinder of axis through c (normal to the rows of F). The planner imposes it on
    the Bernstein coefficients of :math:`\|F (x(\tau) - c)\|^2 / \rho^2 \ge 1` (a squared-norm
    block), sufficient by the convex hull property; it is sufficient for the obstacle when
    the obstacle grown by the clearance lies inside the ball or cylinder of radius
    :math:`\rho`.

    Attributes
    ----------
    key : tuple
        Names the condition in the planner's row keys (warm starts), e.g. ``("sphere", -1, 0.0)``.
    margin : float
        :math:`\min_a \|F (P_a - c)\| - \rho` over the control points, m.
    center : ndarray, shape (3,)
        c, m.
    frame : ndarray, shape (k, 3)
        F; rows that are coordinate axes select those coordinates.
    radius : float
        :math:`\rho` (obstacle extent plus clearance), m.
    """

    key: ConditionKey
    margin: float
    center: FloatArray
    frame: FloatArray
    radius: float

    @property
    def axes(self) -> tuple[int, ...] | None:
        """The coordinates F selects when its rows are unit coordinate vectors, else None."""
        f = self.frame
        picks = np.argmax(np.abs(f), axis=1)
        unit = np.zeros_like(f)
        unit[np.arange(f.shape[0]), picks] = 1.0
        return tuple(int(k) for k in picks) if np.array_equal(f, unit) else None


@dataclass(frozen=True, eq=False)
class HalfSpaceKeepOut:
    r"""Keep-out condition :math:`n \cdot P_a \ge b` for every control point :math:`P_a`.

    The piece lies in the hull of its control points, so it stays in the half-space; the
    condition is sufficient when the half-space misses the obstacle grown by the clearance
    e, i.e. :math:`b \ge n \cdot c + h_O(n) + e \|n\|`.

    Attributes
    ----------
    key : tuple
        Names the condition in the planner's row keys, e.g. ``("face", 2, 1.0)``.
    margin : float
        :math:`\min_a n \cdot P_a - b`, m (for a unit n).
    normal : ndarray, shape (3,)
        n (unit).
    bound : float
        b, m.
    axis : int or None
        When n is :math:`\pm e_{axis}`, that axis: the planner then takes that coordinate's
        rows alone (a face); None for a general plane.
    """

    key: ConditionKey
    margin: float
    normal: FloatArray
    bound: float
    axis: int | None = None


KeepOut = BallKeepOut | HalfSpaceKeepOut
"""A sufficient keep-out condition on a piece's control points."""


@dataclass(frozen=True, eq=False)
class Outline:
    """An obstacle (grown by a distance) projected on the plane of two coordinate axes, m.

    Attributes
    ----------
    shape : str
        ``"circle"`` (``points[0]`` the centre, ``radius``), ``"rectangle"`` (``points`` the
        corners lo, hi) or ``"polygon"`` (``points`` the vertices, counter-clockwise).
    points : ndarray, shape (M, 2)
    radius : float
        The circle's radius, m (0 for the other shapes).
    """

    shape: str
    points: FloatArray
    radius: float = 0.0


class SceneFormError(ValueError):
    """An obstacle's plain form is wrong; ``key`` names the entry (e.g. ``"radius"``, or
    ``""`` for the whole obstacle)."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"{key}: {message}" if key else message)
        self.key = key
        self.message = message


@runtime_checkable
class Obstacle(Protocol):
    """The obstacle protocol (module docstring): what every consumer asks of an obstacle.

    Attributes
    ----------
    kind : str
        The one type name of the shape: the ``type`` of the mission schema and of
        scene.json, and the word of the messages.
    center : ndarray, shape (3,)
        Reference point c, m (the centre; the offsets of ``support`` and
        ``nearest_offsets`` are from it).
    """

    kind: ClassVar[str]

    @property
    def center(self) -> FloatArray:
        """Reference point c, m."""
        ...

    def signed_distance(self, points: ArrayLike) -> FloatArray | float:
        r"""Signed distance :math:`\phi` (m): positive outside, negative inside, 1-Lipschitz.

        Parameters
        ----------
        points : array_like, shape (m, 3) or (3,)
            Points, m.

        Returns
        -------
        ndarray, shape (m,), or float for one point
        """
        ...

    def aabb(self) -> tuple[FloatArray, FloatArray]:
        """Axis-aligned bounding box (lo, hi), m."""
        ...

    def box_distance(self, lo: ArrayLike, hi: ArrayLike) -> FloatArray:
        r"""Sound lower bound of :math:`\min_{x \in [lo, hi]} \max(\phi(x), 0)`, m.

        The plan certificate settles a sub-piece with it, so it must never exceed the
        distance; it must tend to the distance as the box shrinks to a point.

        Parameters
        ----------
        lo, hi : array_like, shape (m, 3) or (3,)
            Box corners, m (lo <= hi).
        """
        ...

    def support(self, normal: FloatArray) -> float:
        r"""Support :math:`h(n) = \max_{x \in O} n \cdot (x - c)`, m.

        Parameters
        ----------
        normal : ndarray, shape (3,)
            Direction n (any length).
        """
        ...

    def nearest_offsets(self, rel: FloatArray) -> FloatArray:
        """The obstacle's points nearest to ``center + rel``, as offsets from the centre.

        Parameters
        ----------
        rel : ndarray, shape (m, 3)
            Offsets of the points from the centre, m (a point inside is its own nearest).
        """
        ...

    def fcl_object(self) -> fcl.CollisionObject:
        """python-fcl collision object at the obstacle's pose."""
        ...

    def keep_out(self, points: FloatArray, clearance: float) -> tuple[KeepOut, ...]:
        r"""Candidate sufficient conditions for :math:`\phi(x(\tau)) \ge e` on a piece.

        Parameters
        ----------
        points : ndarray, shape (N+1, 3)
            The piece's Bezier control points, m.
        clearance : float
            e, m.

        Returns
        -------
        tuple of BallKeepOut | HalfSpaceKeepOut
            At least one; each sound, with its margin at these points.
        """
        ...

    def to_scene(self) -> dict[str, object]:
        """The plain form ``{"type": kind, ...}`` (the mission schema's keys, scene.json)."""
        ...

    def mesh(self, segments: int = 24) -> tuple[FloatArray, IntArray]:
        """A closed triangle mesh of the obstacle.

        Parameters
        ----------
        segments : int
            Resolution of curved parts (vertices around a ring).

        Returns
        -------
        vertices : ndarray, shape (V, 3)
            World coordinates, m.
        faces : ndarray, shape (F, 3)
            Vertex indices, counter-clockwise seen from outside.
        """
        ...

    def outline(self, axes: tuple[int, int], grow: float = 0.0) -> Outline:
        """The obstacle grown by ``grow`` projected on the plane of two coordinate axes.

        Parameters
        ----------
        axes : (int, int)
            The axes of the plane (0 x, 1 y, 2 z).
        grow : float
            Distance the obstacle is grown by first, m.
        """
        ...

    def describe(self) -> str:
        """One line for messages, e.g. ``sphere r = 1 m at (0,0,5)``."""
        ...


def check_obstacles(obstacles: Iterable[object], name: str = "obstacles") -> tuple[Obstacle, ...]:
    """The obstacles as a tuple, each checked to follow the protocol.

    Parameters
    ----------
    obstacles : iterable
        The candidates.
    name : str
        What to call them in the message.

    Raises
    ------
    ValueError
        One does not follow the obstacle protocol; the message names its index.
    """
    out = tuple(obstacles)
    for k, ob in enumerate(out):
        if not isinstance(ob, Obstacle):
            raise ValueError(
                f"{name}[{k}] must follow the obstacle protocol (geometry.obstacles.Obstacle:"
                f" {', '.join(obstacle_kinds())}), got {type(ob).__name__}"
            )
    return cast("tuple[Obstacle, ...]", out)  # each one checked just above


# --------------------------------------------------------------------------- scene forms

_T = TypeVar("_T")
_KINDS: dict[str, Callable[[Mapping[str, object]], Obstacle]] = {}


def obstacle_kind(shape: type[_T]) -> type[_T]:
    """Class decorator: register a shape's ``from_scene`` under its ``kind``.

    Parameters
    ----------
    shape : type
        A class with a ``kind`` and a classmethod ``from_scene(doc)``.
    """
    kind = getattr(shape, "kind")  # noqa: B009
    if kind in _KINDS:
        raise ValueError(f"obstacle kind {kind!r} is registered twice")
    _KINDS[kind] = getattr(shape, "from_scene")  # noqa: B009
    return shape


def obstacle_kinds() -> tuple[str, ...]:
    """The registered kinds, in registration order."""
    return tuple(_KINDS)


def from_scene(doc: Mapping[str, object]) -> Obstacle:
    """An obstacle from its plain form (scene.json, the mission schema's dump).

    Parameters
    ----------
    doc : mapping
        ``{"type": kind, ...}`` with the keys of that kind.

    Raises
    ------
    SceneFormError
        Not a mapping, an unknown type, or a key missing or wrong; ``key`` names it.
    """
    if not isinstance(doc, Mapping):
        raise SceneFormError("", f"must be a mapping, got {type(doc).__name__}")
    kind = doc.get("type")
    reader = _KINDS.get(kind) if isinstance(kind, str) else None
    if reader is None:
        kinds = obstacle_kinds()
        listed = ", ".join(kinds[:-1]) + f" or {kinds[-1]}" if len(kinds) > 1 else kinds[0]
        raise SceneFormError("type", f"must be {listed}, got {kind!r}")
    try:
        return reader(doc)
    except SceneFormError:
        raise
    except ValueError as exc:  # the shape's own check of its dimensions
        raise SceneFormError("", str(exc)) from None


def _form_number(doc: Mapping[str, object], key: str, *, positive: bool = False) -> float:
    value = doc.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SceneFormError(key, f"must be a number, got {value!r}")
    if not np.isfinite(value) or (positive and value <= 0):
        raise SceneFormError(key, f"must be a finite number{' > 0' if positive else ''}")
    return float(value)


def _form_vector(doc: Mapping[str, object], key: str) -> FloatArray:
    value = doc.get(key)
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise SceneFormError(key, f"must be a list of 3 numbers, got {value!r}")
    items = {str(i): v for i, v in enumerate(value)}
    return np.array([_form_number(items, str(i)) for i in range(3)], dtype=np.float64)


def _text(p: ArrayLike) -> str:
    return "(" + ",".join(f"{x:g}" for x in np.asarray(p, dtype=np.float64)) + ")"


# --------------------------------------------------------------------------- helpers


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


def plane_keep_out(ob: Obstacle, points: FloatArray, clearance: float) -> HalfSpaceKeepOut | None:
    r"""The supporting plane of the grown obstacle facing the control point nearest to it.

    With r = P - c and the outward direction n from the obstacle's nearest point to the
    nearest control point, every control point must satisfy
    :math:`n \cdot (P_a - c) \ge h_O(n) + e`: the whole hull then stays beyond the plane.

    Parameters
    ----------
    ob : Obstacle
    points : ndarray, shape (N+1, 3)
        Control points, m.
    clearance : float
        e, m.

    Returns
    -------
    HalfSpaceKeepOut or None
        None when the nearest control point is inside the obstacle (no direction).
    """
    rel = points - ob.center
    outward = rel - ob.nearest_offsets(rel)
    distance = np.linalg.norm(outward, axis=1)
    nearest = int(np.argmin(distance))
    if not distance[nearest] > 0.0:
        return None
    normal = outward[nearest] / distance[nearest]
    margin = np.min(rel @ normal) - ob.support(normal) - clearance
    key: ConditionKey = ("plane", -1, 0.0, *map(float, normal))
    n = np.asarray(key[3:6], dtype=np.float64)
    bound = n @ ob.center + ob.support(n) + clearance
    return HalfSpaceKeepOut(key, float(margin), n, float(bound))


def _face_keep_outs(
    rel: FloatArray, center: FloatArray, half: FloatArray, axes: tuple[int, ...], clearance: float
) -> list[HalfSpaceKeepOut]:
    """Faces sign * (P_a[axis] - c[axis]) >= half[axis] + e of a box-like extent, m."""
    out = []
    for axis in axes:
        for sign in (1.0, -1.0):
            margin = np.min(sign * rel[:, axis]) - half[axis] - clearance
            normal = np.zeros(3)
            normal[axis] = sign
            bound = sign * center[axis] + half[axis] + clearance
            out.append(
                HalfSpaceKeepOut(("face", axis, sign), float(margin), normal, float(bound), axis)
            )
    return out


# --------------------------------------------------------------------------- meshes


def _mesh_of(vertices: FloatArray, faces: ArrayLike) -> tuple[FloatArray, IntArray]:
    return np.ascontiguousarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)


def _lathe(
    profile: FloatArray, poles: tuple[float, float], segments: int
) -> tuple[FloatArray, IntArray]:
    """A closed surface of revolution about z: poles at z = poles[0] (top) and poles[1],
    rings of ``segments`` vertices at the rows (z, rho) of ``profile``, top down; faces wound
    counter-clockwise seen from outside."""
    s = int(segments)
    if s < 3:
        raise ValueError(f"segments must be >= 3, got {segments}")
    ang = np.linspace(0.0, 2.0 * np.pi, s, endpoint=False)
    rings = [np.c_[rho * np.cos(ang), rho * np.sin(ang), np.full(s, z)] for z, rho in profile]
    v = np.vstack([[[0.0, 0.0, poles[0]]], *rings, [[0.0, 0.0, poles[1]]]])
    m = len(rings)
    last = 1 + m * s
    k = np.arange(s)
    k1 = (k + 1) % s
    faces = [np.c_[np.zeros(s, int), 1 + k, 1 + k1]]
    for j in range(m - 1):
        up, low = 1 + j * s, 1 + (j + 1) * s
        faces += [np.c_[up + k, low + k, low + k1], np.c_[up + k, low + k1, up + k1]]
    faces.append(np.c_[np.full(s, last), 1 + (m - 1) * s + k1, 1 + (m - 1) * s + k])
    return v, np.vstack(faces)


def _rounded_mesh(
    center: FloatArray, rotation: FloatArray, radius: float, half_length: float, segments: int
) -> tuple[FloatArray, IntArray]:
    """A UV sphere of the radius, its upper half moved half_length up its z axis and its
    lower half as far down (a capsule; a sphere for 0), rotated and moved to the centre."""
    rings = max(2, int(segments) // 4) * 2  # even: the equator is a ring
    theta = np.linspace(0.0, np.pi, rings + 1)
    upper, lower = theta[1 : rings // 2 + 1], theta[rings // 2 : -1]
    if half_length == 0.0:
        lower = lower[1:]  # one equator
    profile = np.vstack(
        [
            np.c_[radius * np.cos(upper) + half_length, radius * np.sin(upper)],
            np.c_[radius * np.cos(lower) - half_length, radius * np.sin(lower)],
        ]
    )
    v, f = _lathe(profile, (radius + half_length, -radius - half_length), segments)
    return _mesh_of(v @ rotation.T + center, f)


def _prism_mesh(
    center: FloatArray, radius: float, half_height: float, segments: int
) -> tuple[FloatArray, IntArray]:
    """A closed vertical cylinder (axis z): two rings and the centres of its caps."""
    profile = np.array([[half_height, radius], [-half_height, radius]])
    v, f = _lathe(profile, (half_height, -half_height), segments)
    return _mesh_of(v + center, f)


def _box_mesh(center: FloatArray, half: FloatArray) -> tuple[FloatArray, IntArray]:
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    # corner index = 4 * ix + 2 * iy + iz; faces wound counter-clockwise seen from outside
    faces = [
        [0, 1, 3], [0, 3, 2],  # x-
        [4, 6, 7], [4, 7, 5],  # x+
        [0, 4, 5], [0, 5, 1],  # y-
        [2, 3, 7], [2, 7, 6],  # y+
        [0, 2, 6], [0, 6, 4],  # z-
        [1, 5, 7], [1, 7, 3],  # z+
    ]  # fmt: skip
    return _mesh_of(corners * half + center, faces)


def _rectangle(center: FloatArray, half: FloatArray, axes: tuple[int, int], grow: float) -> Outline:
    a, b = axes
    lo = np.array([center[a] - half[a] - grow, center[b] - half[b] - grow])
    hi = np.array([center[a] + half[a] + grow, center[b] + half[b] + grow])
    return Outline("rectangle", np.stack([lo, hi]))


def _circle(center: FloatArray, radius: float, axes: tuple[int, int]) -> Outline:
    return Outline("circle", np.array([[center[axes[0]], center[axes[1]]]]), radius)


# --------------------------------------------------------------------------- shapes


@obstacle_kind
@dataclass(frozen=True, eq=False)
class Sphere:
    """Sphere of centre ``center`` (m) and radius ``radius`` (m)."""

    kind: ClassVar[str] = "sphere"
    center: FloatArray
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector3(self.center, "center"))
        object.__setattr__(self, "radius", _positive(self.radius, "radius"))

    @classmethod
    def from_scene(cls, doc: Mapping[str, object]) -> Sphere:
        """From ``{"type": "sphere", "center": [x, y, z], "radius": r}`` (m).

        Parameters
        ----------
        doc : mapping
        """
        return cls(_form_vector(doc, "center"), _form_number(doc, "radius", positive=True))

    def to_scene(self) -> dict[str, object]:
        """``{"type": "sphere", "center", "radius"}``, m."""
        return {"type": self.kind, "center": self.center.tolist(), "radius": self.radius}

    def describe(self) -> str:
        """``sphere r = 1 m at (0,0,5)``."""
        return f"sphere r = {self.radius:g} m at {_text(self.center)}"

    def signed_distance(self, points: ArrayLike) -> FloatArray | float:
        """Signed distance (m) of points (m, 3) or (3,): positive outside."""
        p, single = _points(points)
        return _result(np.linalg.norm(p - self.center, axis=1) - self.radius, single)

    def aabb(self) -> tuple[FloatArray, FloatArray]:
        """Axis-aligned bounding box (lo, hi), m."""
        return self.center - self.radius, self.center + self.radius

    def support(self, normal: FloatArray) -> float:
        """max over the sphere of normal . (x - center), m: r |n|."""
        return float(self.radius * np.linalg.norm(normal))

    def nearest_offsets(self, rel: FloatArray) -> FloatArray:
        """The sphere's points nearest to points at offsets ``rel`` (m, 3) from its centre."""
        rho = np.linalg.norm(rel, axis=1)
        return rel * np.minimum(1.0, self.radius / np.maximum(rho, 1e-300))[:, None]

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

    def keep_out(self, points: FloatArray, clearance: float) -> tuple[KeepOut, ...]:
        r"""The ball :math:`\|x - c\| \ge r + e` (exact for a sphere: the only candidate).

        Parameters
        ----------
        points : ndarray, shape (N+1, 3)
            Control points of the piece, m.
        clearance : float
            e, m.
        """
        r = self.radius + clearance
        margin = float(np.min(np.linalg.norm(points - self.center, axis=1)) - r)
        return (BallKeepOut(("sphere", -1, 0.0), margin, self.center, np.eye(3), r),)

    def mesh(self, segments: int = 24) -> tuple[FloatArray, IntArray]:
        """A UV sphere, vertices (V, 3) in m and outward faces (F, 3).

        Parameters
        ----------
        segments : int
            Vertices around a ring.
        """
        return _rounded_mesh(self.center, np.eye(3), self.radius, 0.0, segments)

    def outline(self, axes: tuple[int, int], grow: float = 0.0) -> Outline:
        """A circle of radius r + grow.

        Parameters
        ----------
        axes : (int, int)
            The coordinate axes of the plane (0 x, 1 y, 2 z).
        grow : float
            Distance the outline is grown by, m.
        """
        return _circle(self.center, self.radius + grow, axes)


@obstacle_kind
@dataclass(frozen=True, eq=False)
class Box:
    """Axis-aligned box of centre ``center`` (m) and half extents ``half_extents`` (m)."""

    kind: ClassVar[str] = "box"
    center: FloatArray
    half_extents: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector3(self.center, "center"))
        h = _vector3(self.half_extents, "half_extents")
        if np.any(h <= 0.0):
            raise ValueError(f"half_extents must all be > 0, got {h.tolist()}")
        object.__setattr__(self, "half_extents", h)

    @classmethod
    def from_scene(cls, doc: Mapping[str, object]) -> Box:
        """From ``{"type": "box", "center": [x, y, z], "size": [sx, sy, sz]}`` (edge lengths, m).

        Parameters
        ----------
        doc : mapping
        """
        center = _form_vector(doc, "center")
        size = _form_vector(doc, "size")
        if np.any(size <= 0):
            raise SceneFormError("size", "edge lengths must be > 0 m")
        return cls(center, 0.5 * size)

    def to_scene(self) -> dict[str, object]:
        """``{"type": "box", "center", "size"}`` (edge lengths), m."""
        return {
            "type": self.kind,
            "center": self.center.tolist(),
            "size": (2.0 * self.half_extents).tolist(),
        }

    def describe(self) -> str:
        """``box 2x1x2 m at (0,0,1)``."""
        size = "x".join(f"{s:g}" for s in 2.0 * self.half_extents)
        return f"box {size} m at {_text(self.center)}"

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

    def keep_out(self, points: FloatArray, clearance: float) -> tuple[KeepOut, ...]:
        """The plane facing the nearest control point (:func:`plane_keep_out`), then the six
        faces (x+, x-, y+, y-, z+, z-) grown by the clearance.

        A face alone is conservative near edges and corners: a start 0.628 m from a box but
        0.417 m beyond each face plane meets no face row for 0.5 m.

        Parameters
        ----------
        points : ndarray, shape (N+1, 3)
            Control points of the piece, m.
        clearance : float
            e, m.
        """
        rel = points - self.center
        out: list[KeepOut] = []
        plane = plane_keep_out(self, points, clearance)
        if plane is not None:
            out.append(plane)
        out += _face_keep_outs(rel, self.center, self.half_extents, (0, 1, 2), clearance)
        return tuple(out)

    def mesh(self, segments: int = 24) -> tuple[FloatArray, IntArray]:
        """The box's 12 triangles, vertices (8, 3) in m and outward faces (12, 3).

        Parameters
        ----------
        segments : int
            Unused (a box has no curved side).
        """
        return _box_mesh(self.center, self.half_extents)

    def outline(self, axes: tuple[int, int], grow: float = 0.0) -> Outline:
        """The rectangle of the two axes' half extents, grown by ``grow``.

        Parameters
        ----------
        axes : (int, int)
            The coordinate axes of the plane (0 x, 1 y, 2 z).
        grow : float
            Distance the outline is grown by, m (each side moves out by it).
        """
        return _rectangle(self.center, self.half_extents, axes, grow)


@obstacle_kind
@dataclass(frozen=True, eq=False)
class Cylinder:
    """Cylinder with axis +z, centre ``center`` (m), ``radius`` (m), ``half_height`` (m)."""

    kind: ClassVar[str] = "cylinder"
    center: FloatArray
    radius: float
    half_height: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector3(self.center, "center"))
        object.__setattr__(self, "radius", _positive(self.radius, "radius"))
        object.__setattr__(self, "half_height", _positive(self.half_height, "half_height"))

    @classmethod
    def from_scene(cls, doc: Mapping[str, object]) -> Cylinder:
        """From ``{"type": "cylinder", "center", "radius", "height"}`` (full height, m).

        Parameters
        ----------
        doc : mapping
        """
        center = _form_vector(doc, "center")
        radius = _form_number(doc, "radius", positive=True)
        height = _form_number(doc, "height", positive=True)
        return cls(center, radius, 0.5 * height)

    def to_scene(self) -> dict[str, object]:
        """``{"type": "cylinder", "center", "radius", "height"}`` (full height), m."""
        return {
            "type": self.kind,
            "center": self.center.tolist(),
            "radius": self.radius,
            "height": 2.0 * self.half_height,
        }

    def describe(self) -> str:
        """``cylinder r = 2 m, h = 30 m at (0,0,0)``."""
        h = 2.0 * self.half_height
        return f"cylinder r = {self.radius:g} m, h = {h:g} m at {_text(self.center)}"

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

    def keep_out(self, points: FloatArray, clearance: float) -> tuple[KeepOut, ...]:
        r"""The side (outside the vertical cylinder of radius r + e:
        :math:`\|(x - c)_{xy}\| \ge r + e`), the plane facing the nearest control point
        (:func:`plane_keep_out`), then the two caps (z+, z-) grown by the clearance.

        Parameters
        ----------
        points : ndarray, shape (N+1, 3)
            Control points of the piece, m.
        clearance : float
            e, m.
        """
        rel = points - self.center
        r = self.radius + clearance
        radial = np.min(np.hypot(rel[:, 0], rel[:, 1])) - self.radius - clearance
        out: list[KeepOut] = [
            BallKeepOut(("radial", -1, 0.0), float(radial), self.center, np.eye(3)[:2], r)
        ]
        plane = plane_keep_out(self, points, clearance)
        if plane is not None:
            out.append(plane)
        half = np.array([np.inf, np.inf, self.half_height])
        out += _face_keep_outs(rel, self.center, half, (2,), clearance)
        return tuple(out)

    def mesh(self, segments: int = 24) -> tuple[FloatArray, IntArray]:
        """A closed prism of ``segments`` sides, vertices (V, 3) in m and outward faces.

        Parameters
        ----------
        segments : int
            Sides of the prism.
        """
        return _prism_mesh(self.center, self.radius, self.half_height, segments)

    def outline(self, axes: tuple[int, int], grow: float = 0.0) -> Outline:
        """From above (axes x, y) a circle of radius r + grow; from a side a rectangle.

        Parameters
        ----------
        axes : (int, int)
            The coordinate axes of the plane (0 x, 1 y, 2 z).
        grow : float
            Distance the outline is grown by, m.
        """
        if tuple(axes) == (0, 1):
            return _circle(self.center, self.radius + grow, axes)
        half = np.array([self.radius, self.radius, self.half_height])
        return _rectangle(self.center, half, axes, grow)


def _rotation_to(u: FloatArray) -> FloatArray:
    """The rotation taking +z to the unit vector u (about z x u; a half turn about x for -z)."""
    c = float(u[2])
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0.0, 0.0, u[0]], [0.0, 0.0, u[1]], [-u[0], -u[1], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def _normal_frame(u: FloatArray) -> FloatArray:
    """Two orthonormal rows normal to the unit vector u (coordinate axes when u is one)."""
    e = np.zeros(3)
    e[int(np.argmin(np.abs(u)))] = 1.0
    v1 = e - (e @ u) * u
    v1 /= np.linalg.norm(v1)
    return np.stack([v1, np.cross(u, v1)])


def _segment_box_distance(
    a: FloatArray, d: FloatArray, lo: FloatArray, hi: FloatArray
) -> FloatArray:
    r"""Exact (up to rounding) :math:`\min_{t \in [0, 1]} \mathrm{dist}(a + t d, [lo, hi])`
    for boxes (m, 3).

    The squared distance to a box is a sum of squared per-axis gaps, each piecewise linear
    in t with knots where :math:`a_k + t d_k` crosses :math:`lo_k` or :math:`hi_k`: a convex
    piecewise quadratic in t. Its minimum is at a knot, at an end, or at the stationary point
    of the quadratic of an interval between knots, so the least distance evaluated at those
    candidates is the minimum (up to the rounding of the candidates).
    """
    m = lo.shape[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = np.concatenate([(lo - a) / d, (hi - a) / d], axis=1)
        cross = np.where(np.isfinite(cross), np.clip(cross, 0.0, 1.0), 0.0)
        knots = np.sort(np.concatenate([np.zeros((m, 1)), np.ones((m, 1)), cross], axis=1))
        t0, t1 = knots[:, :-1], knots[:, 1:]
        mid = a + (0.5 * (t0 + t1))[..., None] * d
        below, above = mid < lo[:, None, :], mid > hi[:, None, :]
        # on an interval, gap_k(t) = alpha_k + beta_k t
        alpha = np.where(below, lo[:, None, :] - a, np.where(above, a - hi[:, None, :], 0.0))
        beta = np.where(below, -d, np.where(above, d, 0.0))
        bb = np.sum(beta * beta, axis=-1)
        t_star = np.where(bb > 0.0, -np.sum(alpha * beta, axis=-1) / bb, t0)
    t_star = np.clip(t_star, t0, t1)
    cand = np.concatenate([knots, t_star], axis=1)
    p = a + cand[..., None] * d
    gap = np.maximum(0.0, np.maximum(lo[:, None, :] - p, p - hi[:, None, :]))
    return np.linalg.norm(gap, axis=-1).min(axis=1)


@obstacle_kind
@dataclass(frozen=True, eq=False)
class Capsule:
    r"""Capsule: the segment from ``a`` to ``b`` (m) grown by ``radius`` (m).

    A lying pole or a tilted beam. With :math:`d = b - a`,
    :math:`t(p) = \mathrm{clip}((p - a) \cdot d / \|d\|^2, 0, 1)` and
    :math:`q(p) = a + t(p) d` the segment's point nearest to p,
    :math:`\phi(p) = \|p - q(p)\| - r` (exact inside too); the centre is
    :math:`c = (a + b) / 2` and :math:`h(n) = |n \cdot d| / 2 + r \|n\|`.
    """

    kind: ClassVar[str] = "capsule"
    a: FloatArray
    b: FloatArray
    radius: float

    def __post_init__(self) -> None:
        a, b = _vector3(self.a, "a"), _vector3(self.b, "b")
        if not np.linalg.norm(b - a) > 0.0:
            raise ValueError(f"b must differ from a (a ball is a sphere), got {a.tolist()} twice")
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "radius", _positive(self.radius, "radius"))

    @property
    def center(self) -> FloatArray:
        """(a + b) / 2, m."""
        return 0.5 * (self.a + self.b)

    @property
    def length(self) -> float:
        """||b - a||, m."""
        return float(np.linalg.norm(self.b - self.a))

    @property
    def axis(self) -> FloatArray:
        """(b - a) / ||b - a||."""
        return (self.b - self.a) / self.length

    @classmethod
    def from_scene(cls, doc: Mapping[str, object]) -> Capsule:
        """From ``{"type": "capsule", "a": [x, y, z], "b": [x, y, z], "radius": r}`` (m).

        Parameters
        ----------
        doc : mapping
        """
        a, b = _form_vector(doc, "a"), _form_vector(doc, "b")
        radius = _form_number(doc, "radius", positive=True)
        if np.array_equal(a, b):
            raise SceneFormError("b", "must differ from a (a ball is a sphere)")
        return cls(a, b, radius)

    def to_scene(self) -> dict[str, object]:
        """``{"type": "capsule", "a", "b", "radius"}``, m."""
        return {
            "type": self.kind,
            "a": self.a.tolist(),
            "b": self.b.tolist(),
            "radius": self.radius,
        }

    def describe(self) -> str:
        """``capsule r = 0.3 m from (-4,0,1) to (4,0,5)``."""
        return f"capsule r = {self.radius:g} m from {_text(self.a)} to {_text(self.b)}"

    def _nearest_on_segment(self, p: FloatArray) -> FloatArray:
        d = self.b - self.a
        t = np.clip((p - self.a) @ d / (d @ d), 0.0, 1.0)
        return self.a + t[:, None] * d

    def signed_distance(self, points: ArrayLike) -> FloatArray | float:
        """Signed distance (m) of points (m, 3) or (3,): positive outside."""
        p, single = _points(points)
        q = self._nearest_on_segment(p)
        return _result(np.linalg.norm(p - q, axis=1) - self.radius, single)

    def aabb(self) -> tuple[FloatArray, FloatArray]:
        """Axis-aligned bounding box (lo, hi), m."""
        return np.minimum(self.a, self.b) - self.radius, np.maximum(self.a, self.b) + self.radius

    def support(self, normal: FloatArray) -> float:
        """max over the capsule of normal . (x - center), m: |n . (b - a)| / 2 + r |n|."""
        n = np.asarray(normal, dtype=np.float64)
        return float(0.5 * abs(n @ (self.b - self.a)) + self.radius * np.linalg.norm(n))

    def nearest_offsets(self, rel: FloatArray) -> FloatArray:
        """The capsule's points nearest to points at offsets ``rel`` (m, 3) from its centre."""
        c = self.center
        p = c + rel
        q = self._nearest_on_segment(p)
        w = p - q
        shrink = np.minimum(1.0, self.radius / np.maximum(np.linalg.norm(w, axis=1), 1e-300))
        return q + w * shrink[:, None] - c

    def box_distance(self, lo: ArrayLike, hi: ArrayLike) -> FloatArray:
        """Distance (m) from the capsule to axis-aligned boxes [lo, hi] (m, 3); 0 if they meet.

        The segment-to-box distance (:func:`_segment_box_distance`, exact up to rounding)
        less the radius, and less 1e-12 (1 + the largest coordinate) for that rounding: a
        sound lower bound that is the distance itself to 1e-12.
        """
        lo_a, hi_a = _boxes(lo, hi)
        d = _segment_box_distance(self.a, self.b - self.a, lo_a, hi_a)
        scale = np.maximum(
            np.maximum(np.abs(lo_a).max(axis=1), np.abs(hi_a).max(axis=1)),
            max(np.abs(self.a).max(), np.abs(self.b).max(), self.radius),
        )
        return np.maximum(d - self.radius - 1e-12 * (1.0 + scale), 0.0)

    def fcl_object(self) -> fcl.CollisionObject:
        """python-fcl collision object: fcl's capsule (axis z, centred) turned onto b - a."""
        import fcl

        return fcl.CollisionObject(
            fcl.Capsule(self.radius, self.length),
            fcl.Transform(_rotation_to(self.axis), self.center.copy()),
        )

    def keep_out(self, points: FloatArray, clearance: float) -> tuple[KeepOut, ...]:
        r"""Sound candidates: the outside of the infinite cylinder of radius r + e about the
        line through a and b (:math:`\|F (x - c)\| \ge r + e`, F normal to b - a, which
        contains the grown capsule), the plane facing the nearest control point
        (:func:`plane_keep_out`), and the two planes beyond the ends, normal to b - a.

        Parameters
        ----------
        points : ndarray, shape (N+1, 3)
            Control points of the piece, m.
        clearance : float
            e, m.
        """
        c, u = self.center, self.axis
        rel = points - c
        frame = _normal_frame(u)
        rho = self.radius + clearance
        radial = float(np.min(np.linalg.norm(rel @ frame.T, axis=1)) - rho)
        out: list[KeepOut] = [BallKeepOut(("radial", -1, 0.0), radial, c, frame, rho)]
        plane = plane_keep_out(self, points, clearance)
        if plane is not None:
            out.append(plane)
        for sign in (1.0, -1.0):
            n = sign * u
            h = self.support(n)
            margin = float(np.min(rel @ n) - h - clearance)
            out.append(HalfSpaceKeepOut(("cap", -1, sign), margin, n, float(n @ c + h + clearance)))
        return tuple(out)

    def mesh(self, segments: int = 24) -> tuple[FloatArray, IntArray]:
        """Two hemispheres joined by a tube, vertices (V, 3) in m and outward faces (F, 3).

        Parameters
        ----------
        segments : int
            Vertices around a ring.
        """
        rotation = _rotation_to(self.axis)
        return _rounded_mesh(self.center, rotation, self.radius, 0.5 * self.length, segments)

    def outline(self, axes: tuple[int, int], grow: float = 0.0) -> Outline:
        """The projected segment grown by r + grow: a stadium (a circle seen end on).

        Parameters
        ----------
        axes : (int, int)
            The coordinate axes of the plane (0 x, 1 y, 2 z).
        grow : float
            Distance the outline is grown by, m.
        """
        idx = list(axes)
        a2, b2 = self.a[idx], self.b[idx]
        r = self.radius + grow
        span = float(np.linalg.norm(b2 - a2))
        if span <= 1e-12 * (1.0 + float(np.abs(self.center).max())):
            return _circle(self.center, r, axes)
        heading = float(np.arctan2(*(b2 - a2)[::-1]))
        arc = np.linspace(-0.5 * np.pi, 0.5 * np.pi, 17)
        ends = [(b2, heading + arc), (a2, heading + np.pi + arc)]
        pts = np.vstack([p + r * np.c_[np.cos(ang), np.sin(ang)] for p, ang in ends])
        return Outline("polygon", pts)
