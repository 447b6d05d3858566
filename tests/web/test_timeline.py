"""The mission as a function of time: interpolation, links, close pairs, plotted series."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fleetsync.web import geometry, timeline
from fleetsync.web.rundata import load_run
from tests.web import runs

coords = st.floats(-20, 20, allow_nan=False, allow_infinity=False)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return load_run(runs.write_run(tmp_path_factory.mktemp("run") / "run"))


@pytest.fixture(scope="module")
def plan_only(tmp_path_factory):
    return load_run(runs.write_run(tmp_path_factory.mktemp("plan") / "run", sim=False))


def test_positions_at_log_times_are_the_logged_positions(run):
    k = [0, 17, 350, len(run.sim.t) - 1]
    np.testing.assert_allclose(timeline.positions_at(run, run.sim.t[k]), run.sim.x[k])


def test_positions_between_log_samples_are_interpolated_linearly(run):
    t0, t1 = run.sim.t[100], run.sim.t[101]
    mid = timeline.positions_at(run, [0.25 * t0 + 0.75 * t1])[0]
    np.testing.assert_allclose(mid, 0.25 * run.sim.x[100] + 0.75 * run.sim.x[101])


def test_without_a_simulation_vehicles_fly_the_plan_at_nominal_pace(plan_only):
    t = np.array([0.0, 1.5, runs.DURATION_S, runs.DURATION_S + 3.0])
    x = timeline.positions_at(plan_only, t)
    for i, tr in enumerate(plan_only.trajectories):
        np.testing.assert_allclose(x[:, i], tr.evaluate(t))
    np.testing.assert_allclose(x[-1], plan_only.goals)  # held at the goal
    frame = timeline.frame_at(plan_only, 1.0)
    assert frame.links.shape == (0, 2)


def test_frame_links_are_the_logged_adjacency_of_that_instant(run):
    k = 250
    frame = timeline.frame_at(run, float(run.sim.t[k]) + 1e-4)
    a = run.sim.adjacency[k]
    expected = {(i, j) for i, j in itertools.combinations(range(4), 2) if a[i, j] or a[j, i]}
    assert {tuple(p) for p in frame.links} == expected


def test_the_crossing_pair_is_flagged_closer_than_e_only_near_the_crossing(run):
    # vehicles 0 and 1 cross the origin at gamma = 3 s
    k = int(np.argmin(np.linalg.norm(run.sim.x[:, 0] - run.sim.x[:, 1], axis=1)))
    assert timeline.frame_at(run, float(run.sim.t[k])).close.tolist() == [[0, 1]]
    assert timeline.frame_at(run, 0.5).close.shape == (0, 2)


@settings(max_examples=60, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(2, 12), st.just(3)), elements=coords),
    st.floats(0.1, 15.0),
)
def test_close_pairs_are_exactly_the_pairs_closer_than_e(x, clearance):
    got = {tuple(p) for p in timeline.close_pairs(x, clearance)}
    n = len(x)
    want = {
        (i, j)
        for i, j in itertools.combinations(range(n), 2)
        if np.linalg.norm(x[i] - x[j]) < clearance
    }
    assert got == want


@settings(max_examples=40, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(1, 5), st.integers(2, 8), st.just(3)), elements=coords)
)
def test_min_separation_is_the_smallest_pairwise_distance(x):
    brute = [
        min(np.linalg.norm(f[i] - f[j]) for i, j in itertools.combinations(range(len(f)), 2))
        for f in x
    ]
    np.testing.assert_allclose(timeline.min_separation(x), brute)


@settings(max_examples=40, deadline=None)
@given(arrays(bool, st.tuples(st.integers(2, 9), st.integers(2, 9)).map(lambda s: (s[0], s[0]))))
def test_link_pairs_are_the_undirected_off_diagonal_links(a):
    pairs = timeline.link_pairs(a)
    assert all(i < j for i, j in pairs)
    got = {tuple(p) for p in pairs}
    n = len(a)
    assert got == {(i, j) for i in range(n) for j in range(i + 1, n) if a[i, j] or a[j, i]}


@given(st.integers(1, 3000), st.integers(2, 500))
def test_plot_indices_keep_both_ends_and_stay_within_budget(count, budget):
    idx = timeline.plot_indices(count, budget)
    assert idx[0] == 0 and idx[-1] == count - 1
    assert len(idx) <= budget and np.all(np.diff(idx) > 0)


def test_box_edges_are_the_twelve_axis_parallel_edges():
    edges = geometry.box_edges([-1, -2, 0], [1, 2, 3])
    lengths = sorted(np.round(np.linalg.norm(edges[:, 1] - edges[:, 0], axis=1), 9))
    assert lengths == [2.0] * 4 + [3.0] * 4 + [4.0] * 4


def test_quadrotor_mesh_is_a_valid_triangle_mesh_of_the_requested_arm():
    v, f = geometry.quadrotor_mesh(0.5)
    assert f.min() == 0 and f.max() == len(v) - 1
    reach = np.linalg.norm(v[:, :2], axis=1).max()
    assert 0.5 < reach <= 0.5 + 0.45 * 0.5 + 1e-6  # rotor discs at the arm tips


@given(st.integers(0, 300))
def test_vehicle_colours_are_distinct_for_any_fleet(n):
    c = geometry.vehicle_colors(n)
    assert c.shape == (n, 3)
    assert len({tuple(row) for row in c}) == n


def test_sphere_mesh_vertices_lie_on_the_sphere_and_faces_are_valid():
    v, f = geometry.sphere_mesh(0.5)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 0.5, rtol=1e-6)
    assert f.min() == 0 and f.max() == len(v) - 1


def test_a_box_flat_on_one_axis_is_drawn_as_its_rectangle():
    # a geofence with min == max on z (examples/swap8.yaml) pins the height
    edges = geometry.box_edges([-25, -25, 10], [25, 25, 10])
    assert edges.shape == (4, 2, 3)
    assert np.all(edges[..., 2] == 10)
    np.testing.assert_allclose(np.linalg.norm(edges[:, 1] - edges[:, 0], axis=1), 50.0)
    assert geometry.box_edges([0, 0, 0], [0, 0, 2]).shape == (1, 2, 3)
    assert geometry.box_edges([1, 1, 1], [1, 1, 1]).shape == (0, 2, 3)
    with pytest.raises(ValueError, match="hi >= lo"):
        geometry.box_edges([0, 0, 1], [1, 1, 0])


@settings(max_examples=50, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(1, 6), st.integers(2, 7), st.just(3)), elements=coords)
)
def test_separation_names_the_closest_pair_at_every_time(x):
    from fleetsync.geometry.trajectory import bezier_trajectory
    from fleetsync.web.rundata import RunData, sim_from_arrays

    k, n = x.shape[:2]
    if k < 2:
        x = np.concatenate([x, x + 1.0])
        k = 2
    t = np.arange(k, dtype=float)
    sim = sim_from_arrays(
        {"t": t, "gamma": np.zeros((k, n)), "gamma_dot": np.ones((k, n)), "x": x,
         "adjacency": np.zeros((k, n, n), bool)}, n,
    )  # fmt: skip
    trs = tuple(bezier_trajectory(np.stack([x[0, i], x[-1, i]]), 1.0) for i in range(n))
    run = RunData("s", "m", tuple(f"v{i}" for i in range(n)), trs, sim)
    sep = timeline.separation(run)
    for m in range(k):
        a, b = sep.pair[m]
        assert a < b
        assert sep.d[m] == pytest.approx(np.linalg.norm(x[m, a] - x[m, b]))
        assert sep.d[m] == pytest.approx(timeline.min_separation(x[m : m + 1])[0])
    tc, _, _, d = sep.closest
    assert d == pytest.approx(sep.d.min()) and tc == t[int(np.argmin(sep.d))]


@given(st.lists(st.floats(0, 3, allow_nan=False), min_size=1, max_size=40), st.floats(0.5, 2.5))
def test_below_intervals_cover_exactly_the_samples_below_the_limit(values, limit):
    t = np.arange(len(values), dtype=float)
    v = np.asarray(values)
    intervals = timeline.below_intervals(t, v, limit)
    covered = np.zeros(len(v), dtype=bool)
    for a, b in intervals:
        assert a <= b
        covered |= (t >= a) & (t <= b)
    np.testing.assert_array_equal(covered, v < limit)
    assert all(b1 < a2 for (_, b1), (a2, _) in itertools.pairwise(intervals))


def test_plan_speeds_of_a_straight_line_flown_at_constant_speed(plan_only):
    times = np.linspace(0.5, runs.DURATION_S - 0.5, 20)
    speed, accel = timeline.speeds_and_accels(plan_only, times)
    np.testing.assert_allclose(speed[:, :2], 20.0 / runs.DURATION_S)
    np.testing.assert_allclose(accel, 0.0, atol=1e-9)


def test_logged_speeds_are_the_norm_of_the_position_derivative(run):
    times = run.sim.t[100:110]
    speed, _ = timeline.speeds_and_accels(run, times)
    v = np.gradient(run.sim.x, run.sim.t, axis=0)[100:110]
    np.testing.assert_allclose(speed, np.linalg.norm(v, axis=-1))


def _distance_to_polyline(p: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance of each point p (m, 3) to the polyline line (k, 3)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    length2 = np.maximum((ab * ab).sum(axis=1), 1e-300)
    s = np.clip(((p[:, None] - a[None]) * ab[None]).sum(axis=2) / length2[None], 0.0, 1.0)
    nearest = a[None] + s[..., None] * ab[None]
    return np.linalg.norm(p[:, None] - nearest, axis=2).min(axis=1)


@given(
    st.integers(3, 60),
    st.floats(0.0, 2.0),
    st.integers(0, 2**31 - 1),
)
def test_a_simplified_path_stays_within_its_tolerance_and_keeps_its_ends(m, tol, seed):
    points = np.cumsum(np.random.default_rng(seed).normal(size=(m, 3)), axis=0)
    simple = geometry.simplify_polyline(points, tol)
    np.testing.assert_array_equal(simple[0], points[0])
    np.testing.assert_array_equal(simple[-1], points[-1])
    assert len(simple) <= m
    assert np.all(_distance_to_polyline(points, simple) <= tol + 1e-9)


def test_a_straight_path_is_drawn_with_one_segment_and_a_curve_with_few():
    line = np.linspace([0.0, 0.0, 1.0], [10.0, 5.0, 3.0], 65)
    assert len(geometry.simplify_polyline(line, 0.01)) == 2
    ang = np.linspace(0.0, np.pi, 200)
    arc = np.stack([10 * np.cos(ang), 10 * np.sin(ang), np.zeros_like(ang)], axis=1)
    simple = geometry.simplify_polyline(arc, 0.05)
    assert 5 < len(simple) < 40  # a sagitta of 0.05 m on r = 10 m needs about 20 chords
    with pytest.raises(ValueError, match="tolerance_m"):
        geometry.simplify_polyline(arc, -1.0)


def test_the_ground_grid_covers_its_square_with_sections_on_the_border_and_centre():
    cells, sections = geometry.grid_segments((1.0, 2.0, -0.5), 20.0, 2.0, 5)
    both = np.concatenate([cells, sections])
    np.testing.assert_allclose(both[..., 2], -0.5)
    np.testing.assert_allclose(both[..., 0].min(), 1.0 - 10.0)
    np.testing.assert_allclose(both[..., 1].max(), 2.0 + 10.0)
    assert len(both) == 2 * 11  # 11 lines each way over 10 cells
    # sections: the border (+-10) and every 5th line from the centre (0, +-10 coincide)
    xs = sorted({round(float(s[0, 0]), 6) for s in sections if s[0, 0] == s[1, 0]})
    assert xs == [1.0 - 10.0, 1.0, 1.0 + 10.0]


def test_decimation_keeps_each_bins_extremes_where_every_kth_sample_misses_a_spike():
    from fleetsync.web.timeline import extremes, plot_indices

    t = np.linspace(0.0, 10.0, 1001)
    v = np.stack([np.sin(t), np.cos(3 * t)], axis=1)
    v[334, 0], v[777, 1] = 5.0, -4.0  # one-sample spike and dip
    x, y = extremes(t, v, 100)
    assert len(x) <= 100 and np.all(np.diff(x) > 0)
    assert y.shape == (len(x), 2)
    assert y[:, 0].max() == 5.0 and y[:, 1].min() == -4.0  # exact, not averaged away
    assert y[:, 0].min() == v[:, 0].min() and y[:, 1].max() == v[:, 1].max()
    assert 5.0 not in v[plot_indices(1001, 100), 0]  # what keeping every k-th sample drew
    # every point lies within the span of the bin it stands for: moved by less than a bin
    k = np.searchsorted(t, x)
    assert np.all(np.abs(t[k] - x) < 1e-12)
    _, short_y = extremes(t[:50], v[:50], 100)
    np.testing.assert_array_equal(short_y, v[:50])
