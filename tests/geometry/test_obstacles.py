"""The obstacle protocol: distances (against brute force and fcl), support functions and
nearest points (the laws the plane rows rest on), keep-out conditions, scene forms, meshes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.geometry import bernstein as bz
from fleetsync.geometry.obstacles import (
    BallKeepOut,
    Box,
    Capsule,
    Cylinder,
    HalfSpaceKeepOut,
    Obstacle,
    SceneFormError,
    Sphere,
    check_obstacles,
    from_scene,
    obstacle_kinds,
)

_sizes = st.floats(0.05, 3.0)
_CASES = {
    "kind": st.sampled_from(["box", "cylinder"]),
    "size": st.tuples(_sizes, _sizes, _sizes),
    "seed": st.integers(0, 2**31 - 1),
}


def _obstacle(kind: str, a: float, b: float, c: float) -> Box | Cylinder:
    centre = np.array([1.0, -2.0, 3.0])
    return Box(centre, np.array([a, b, c])) if kind == "box" else Cylinder(centre, a, c)


@settings(max_examples=60, deadline=None)
@given(**_CASES)
def test_support_bounds_every_point_and_is_attained(kind, size, seed):
    ob = _obstacle(kind, *size)
    rng = np.random.default_rng(seed)
    normal = rng.normal(size=3)
    normal /= np.linalg.norm(normal)
    # points of the obstacle: nearest points of random offsets are inside it
    inside = ob.nearest_offsets(rng.normal(scale=4.0, size=(200, 3)))
    assert np.all(ob.signed_distance(ob.center + inside) <= 1e-9)
    h = ob.support(normal)
    assert np.max(inside @ normal) <= h + 1e-9
    # attained: the nearest point to a far point along the normal reaches the support
    far = ob.nearest_offsets((1e6 * normal)[None, :])[0]
    assert far @ normal >= h - 1e-6 * max(1.0, h)


@settings(max_examples=60, deadline=None)
@given(**_CASES)
def test_nearest_offsets_give_the_distance_of_outside_points(kind, size, seed):
    ob = _obstacle(kind, *size)
    rel = np.random.default_rng(seed).normal(scale=4.0, size=(100, 3))
    outside = ob.signed_distance(ob.center + rel) > 1e-6
    gap = np.linalg.norm(rel - ob.nearest_offsets(rel), axis=1)
    np.testing.assert_allclose(
        gap[outside], ob.signed_distance(ob.center + rel)[outside], atol=1e-9
    )


# --------------------------------------------------------------------------- the protocol

_coord = st.floats(-3.0, 3.0)
_vec = st.tuples(_coord, _coord, _coord)


def _shape(kind: str, u: tuple[float, float, float], v: tuple[float, float, float], r: float):
    """One obstacle of each kind from two points u, v and a size r (m)."""
    c = np.asarray(u)
    if kind == "sphere":
        return Sphere(c, r)
    if kind == "box":
        return Box(c, 0.1 + np.abs(np.asarray(v)) / 2.0)
    if kind == "cylinder":
        return Cylinder(c, r, 0.1 + abs(v[2]))
    b = (
        np.asarray(v)
        if np.linalg.norm(np.subtract(v, u)) > 1e-3
        else c + np.array([0.5, 0.2, -0.3])
    )
    return Capsule(c, b, r)


_SHAPES = {
    "kind": st.sampled_from(["sphere", "box", "cylinder", "capsule"]),
    "u": _vec,
    "v": _vec,
    "r": st.floats(0.05, 1.5),
    "seed": st.integers(0, 2**31 - 1),
}


def _segment_distance_brute(a, b, r, points, samples=20001):
    """Distance to the capsule from dense points of the segment (an independent formula)."""
    t = np.linspace(0.0, 1.0, samples)
    seg = a + t[:, None] * (b - a)
    d = np.sqrt(((points[:, None, :] - seg[None, :, :]) ** 2).sum(axis=-1)).min(axis=1)
    return d - r


@settings(max_examples=80, deadline=None)
@given(a=_vec, b=_vec, r=st.floats(0.05, 1.5), seed=st.integers(0, 2**31 - 1))
def test_capsule_signed_distance_matches_a_dense_segment(a, b, r, seed):
    a, b = np.asarray(a), np.asarray(b)
    if np.linalg.norm(b - a) < 1e-3:
        b = a + np.array([0.5, 0.2, -0.3])
    ob = Capsule(a, b, r)
    points = np.random.default_rng(seed).uniform(-5.0, 5.0, (60, 3))
    brute = _segment_distance_brute(a, b, r, points)
    step = np.linalg.norm(b - a) / 20000
    got = ob.signed_distance(points)
    assert np.all(got <= brute + 1e-12) and np.all(brute - got <= step + 1e-12)
    assert ob.signed_distance(ob.a) == pytest.approx(-r) == ob.signed_distance(ob.center)


@settings(max_examples=60, deadline=None)
@given(**_SHAPES)
def test_box_distance_is_a_sound_and_tight_lower_bound(kind, u, v, r, seed):
    ob = _shape(kind, u, v, r)
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-5.0, 4.0, (40, 3))
    hi = lo + rng.uniform(0.0, 1.5, (40, 3)) * (rng.uniform(size=(40, 3)) > 0.2)
    bd = ob.box_distance(lo, hi)
    # sound: below the distance of every point of the box (corners, faces, inside)
    w = rng.uniform(0.0, 1.0, (40, 600, 3))
    w[:, :8] = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    pts = lo[:, None] + w * (hi - lo)[:, None]
    sampled = np.maximum(ob.signed_distance(pts.reshape(-1, 3)), 0.0).reshape(40, -1)
    assert np.all(bd <= sampled.min(axis=1) + 1e-12)
    # tight: a point box gives the point's distance
    assert np.allclose(ob.box_distance(lo, lo), np.maximum(ob.signed_distance(lo), 0.0), atol=1e-9)
    # and the exact distance to a box (capsule: the segment's points against the box)
    if kind == "capsule":
        t = np.linspace(0.0, 1.0, 20001)
        seg = ob.a + t[:, None] * (ob.b - ob.a)
        gap = np.maximum(0.0, np.maximum(lo[:, None] - seg[None], seg[None] - hi[:, None]))
        brute = np.maximum(np.linalg.norm(gap, axis=-1).min(axis=1) - ob.radius, 0.0)
        assert np.all(bd <= brute + 1e-12)
        assert np.all(brute - bd <= ob.length / 20000 + 1e-9)


@settings(max_examples=40, deadline=None)
@given(a=_vec, b=_vec, r=st.floats(0.05, 1.5), seed=st.integers(0, 2**31 - 1))
def test_capsule_fcl_distance_agrees_with_the_signed_distance(a, b, r, seed):
    import fcl

    a, b = np.asarray(a), np.asarray(b)
    if np.linalg.norm(b - a) < 1e-3:
        b = a - np.array([0.1, 0.7, 0.4])
    ob = Capsule(a, b, r)
    obj = ob.fcl_object()
    probe = fcl.CollisionObject(fcl.Sphere(1e-9), fcl.Transform(np.zeros(3)))
    request = fcl.DistanceRequest()
    points = np.random.default_rng(seed).uniform(-5.0, 5.0, (80, 3))
    for x, s in zip(points, ob.signed_distance(points), strict=True):
        probe.setTranslation(x)
        d = fcl.distance(obj, probe, request, fcl.DistanceResult())
        if s > 1e-9:
            assert d + 1e-9 == pytest.approx(s, abs=1e-8)
        elif s < -1e-9:
            assert d < 0  # contact


@settings(max_examples=60, deadline=None)
@given(**_SHAPES)
def test_support_and_nearest_offsets_of_every_shape(kind, u, v, r, seed):
    ob = _shape(kind, u, v, r)
    rng = np.random.default_rng(seed)
    normal = rng.normal(size=3)
    normal /= np.linalg.norm(normal)
    inside = ob.nearest_offsets(rng.normal(scale=4.0, size=(200, 3)))
    assert np.all(ob.signed_distance(ob.center + inside) <= 1e-9)
    h = ob.support(normal)
    assert np.max(inside @ normal) <= h + 1e-9
    far = ob.nearest_offsets((1e6 * normal)[None, :])[0]
    assert far @ normal >= h - 1e-6 * max(1.0, h)
    rel = rng.normal(scale=4.0, size=(100, 3))
    out = ob.signed_distance(ob.center + rel) > 1e-6
    gap = np.linalg.norm(rel - ob.nearest_offsets(rel), axis=1)
    np.testing.assert_allclose(gap[out], ob.signed_distance(ob.center + rel)[out], atol=1e-9)
    lo, hi = ob.aabb()
    assert np.all(ob.center + inside >= lo - 1e-9) and np.all(ob.center + inside <= hi + 1e-9)


def _bezier_distance(ob, points: np.ndarray) -> float:
    return float(np.min(ob.signed_distance(bz.evaluate(points, np.linspace(0.0, 1.0, 2001)))))


@settings(max_examples=80, deadline=None)
@given(**_SHAPES)
def test_every_keep_out_condition_that_holds_keeps_the_clearance(kind, u, v, r, seed):
    ob = _shape(kind, u, v, r)
    rng = np.random.default_rng(seed)
    clearance = 0.3
    start = ob.center + rng.normal(size=3) * 4.0
    points = start + np.cumsum(rng.normal(scale=0.8, size=(7, 3)), axis=0)
    conditions = ob.keep_out(points, clearance)
    assert conditions
    for c in conditions:
        if isinstance(c, HalfSpaceKeepOut):
            holds = bool(np.all(points @ c.normal >= c.bound))
            assert holds == (c.margin >= 0.0) or abs(c.margin) < 1e-9
            assert c.bound >= c.normal @ ob.center + ob.support(c.normal) + clearance - 1e-9
        else:
            assert isinstance(c, BallKeepOut)
            y = (points - c.center) @ c.frame.T
            holds = bool(np.all(bz.squared_norm(y) >= c.radius**2))
        if holds:
            assert _bezier_distance(ob, points) >= clearance - 1e-9, c.key


def test_the_keep_out_candidates_of_the_planner_shapes_in_their_order():
    pts = np.array([[3.0, 0.2, 0.1], [3.0, 1.0, 0.1], [3.2, 2.0, 0.3]])
    box = Box(np.zeros(3), np.ones(3))
    keys = [c.key[0] for c in box.keep_out(pts, 0.5)]
    assert keys == ["plane"] + ["face"] * 6
    assert [c.key[0] for c in Cylinder(np.zeros(3), 1.0, 1.0).keep_out(pts, 0.5)] == [
        "radial",
        "plane",
        "face",
        "face",
    ]
    assert [c.key for c in Sphere(np.zeros(3), 1.0).keep_out(pts, 0.5)] == [("sphere", -1, 0.0)]
    beam = Capsule([-2.0, 0.0, 0.0], [2.0, 0.0, 0.0], 0.4)  # along x: the radial rows are y, z
    radial = beam.keep_out(pts, 0.5)[0]
    assert isinstance(radial, BallKeepOut) and radial.axes == (1, 2)
    tilted = Capsule([-2.0, 0.0, -1.0], [2.0, 0.0, 1.0], 0.4)
    assert tilted.keep_out(pts, 0.5)[0].axes is None


@pytest.mark.parametrize(
    "ob",
    [
        Sphere([1.0, 2.0, 3.0], 1.5),
        Box([0.0, 1.0, 0.0], [1.0, 0.5, 2.0]),
        Cylinder([0.0, 0.0, 1.0], 1.0, 2.0),
        Capsule([-4.0, 0.0, 1.0], [4.0, 1.0, 5.0], 0.3),
        Capsule([0.0, 0.0, 0.0], [0.0, 0.0, -2.0], 0.5),  # pointing down
    ],
    ids=lambda ob: ob.kind,
)
def test_scene_form_mesh_outline_and_description(ob):
    assert isinstance(ob, Obstacle) and ob.kind in obstacle_kinds()
    doc = ob.to_scene()
    assert doc["type"] == ob.kind
    again = from_scene(doc)
    assert type(again) is type(ob) and again.to_scene() == doc
    assert ob.describe().startswith(ob.kind)
    v, f = ob.mesh()
    tri = v[f]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(np.einsum("ij,ij->i", normals, tri.mean(axis=1) - ob.center) > 0)  # outward
    edges = np.sort(np.r_[f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1)
    assert np.all(np.unique(edges, axis=0, return_counts=True)[1] == 2)  # closed
    assert np.max(np.abs(ob.signed_distance(v))) < 1e-9  # on the surface
    for axes in ((0, 1), (0, 2)):
        grown = ob.outline(axes, 0.5)
        assert grown.shape in ("circle", "rectangle", "polygon")
        if grown.shape == "polygon":  # a capsule: every vertex at r + 0.5 from the segment
            lifted = np.zeros((len(grown.points), 3))
            lifted[:, list(axes)] = grown.points
            flat = Capsule(ob.a * np.isin(range(3), axes), ob.b * np.isin(range(3), axes), 1.0)
            np.testing.assert_allclose(flat.signed_distance(lifted) + 1.0, ob.radius + 0.5)


def test_scene_form_errors_name_the_key():
    with pytest.raises(SceneFormError, match="type: must be sphere, box, cylinder or capsule"):
        from_scene({"type": "cone"})
    with pytest.raises(SceneFormError) as info:
        from_scene({"type": "capsule", "a": [0, 0, 0], "b": [0, 0, 0], "radius": 1})
    assert info.value.key == "b"
    with pytest.raises(SceneFormError) as info:
        from_scene({"type": "box", "center": [0, 0, 0], "size": [1, -1, 1]})
    assert info.value.key == "size"
    with pytest.raises(SceneFormError) as info:
        from_scene({"type": "sphere", "center": [0, 0], "radius": 1})
    assert info.value.key == "center"
    with pytest.raises(ValueError, match=r"obstacles\[1\] must follow the obstacle protocol"):
        check_obstacles([Sphere([0, 0, 0], 1.0), "a rock"])
    with pytest.raises(ValueError, match="b must differ from a"):
        Capsule([1, 2, 3], [1, 2, 3], 0.5)
