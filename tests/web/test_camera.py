"""Camera framing and label thinning: pure geometry, checked by projecting."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fleetsync.web import camera
from fleetsync.web.viewer import thin_labels


def _project(pose, point, fov, width, height):
    """Normalised device coordinates of a point (pinhole, z up)."""
    c, target = np.asarray(pose.position), np.asarray(pose.look_at)
    f = (target - c) / np.linalg.norm(target - c)
    r = np.cross(f, [0, 0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    p = np.asarray(point) - c
    depth = p @ f
    tan_v = np.tan(fov / 2)
    return (p @ r) / (depth * tan_v * width / height), (p @ u) / (depth * tan_v)


@settings(max_examples=80, deadline=None)
@given(
    st.floats(0.5, 80.0),
    st.sampled_from(sorted(camera.VIEWS)),
    st.integers(900, 2000),
    st.integers(500, 1200),
    st.floats(0.0, 420.0),
)
def test_the_fleet_lands_whole_in_the_area_beside_the_panel(radius, view, width, height, panel):
    center = np.array([3.0, -2.0, 10.0])
    fov = np.deg2rad(50.0)
    pose = camera.frame_sphere(
        center, radius, camera.VIEWS[view], fov_rad=fov, width_px=width, height_px=height,
        panel_px=panel,
    )  # fmt: skip
    x, y = _project(pose, center, fov, width, height)
    assert x == pytest.approx(-panel / width, abs=1e-9)  # the middle of the free area
    assert y == pytest.approx(0.0, abs=1e-9)
    free_right = 1.0 - 2.0 * panel / width
    f = np.asarray(pose.look_at) - np.asarray(pose.position)
    f /= np.linalg.norm(f)
    r = np.cross(f, [0, 0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    for d in (r, -r, u, -u):  # the sphere's rim across the view
        px, py = _project(pose, center + radius * d, fov, width, height)
        assert -1.0 <= px <= free_right and -1.0 <= py <= 1.0


def test_meters_per_pixel_is_the_view_height_over_the_image_height():
    fov = np.deg2rad(60.0)
    assert camera.meters_per_pixel(10.0, fov, 1000) == pytest.approx(
        2 * 10 * np.tan(fov / 2) / 1000
    )


@settings(max_examples=60, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(1, 30), st.just(2)), elements=st.floats(0, 100)),
    st.floats(1.0, 40.0),
    st.randoms(use_true_random=False),
)
def test_shown_labels_never_overlap_and_every_hidden_one_has_a_shown_neighbour(xy, spacing, rnd):
    order = list(range(len(xy)))
    rnd.shuffle(order)
    shown = thin_labels(xy, spacing, np.array(order))
    assert shown[order[0]]  # the first in priority is always shown
    s = xy[shown]
    d = np.linalg.norm(s[:, None] - s[None], axis=-1) + np.eye(len(s)) * 1e9
    assert np.all(d >= spacing)
    for i in np.flatnonzero(~shown):
        assert np.min(np.linalg.norm(s - xy[i], axis=1)) < spacing
