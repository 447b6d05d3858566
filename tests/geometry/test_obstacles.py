"""Support functions and nearest points of the planner's obstacles, the laws the plane rows rest on."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.geometry.obstacles import Box, Cylinder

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
