"""certify_plan: certified intervals contain the dense-sampled truth, and violations are named."""

from __future__ import annotations

import json
from fractions import Fraction

import fcl
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.geometry.bernstein import elevate
from fleetsync.geometry.obstacles import Box, Cylinder, Sphere
from fleetsync.geometry.trajectory import Trajectory, bezier_trajectory, circle_trajectory
from fleetsync.verify.plan_check import certify_plan

SETTINGS = settings(max_examples=25, deadline=None, derandomize=True)
LOOSE = {"v_min": 0.0, "v_max": 1e6, "a_max": 1e6}


def random_trajectory(rng: np.random.Generator, spread: float = 3.0) -> Trajectory:
    """A random continuous curve, sometimes several pieces, with a random duration."""
    degree = int(rng.integers(1, 11))
    pieces = int(rng.integers(1, 3))
    breaks = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 3.0, pieces))])
    points = rng.normal(scale=spread, size=(pieces, degree + 1, 3))
    points[1:, 0] = points[:-1, -1]  # continuous across breaks, as every flown path is
    return Trajectory(breaks, points)


def dense_times(trajs: list[Trajectory], count: int = 20_001) -> np.ndarray:
    end = max(tr.duration for tr in trajs)
    own = np.concatenate([tr.breaks for tr in trajs])
    return np.unique(np.concatenate([np.linspace(0.0, end, count), own]))


@SETTINGS
@given(st.integers(0, 2**32 - 1))
def test_separation_intervals_contain_the_same_time_distance(seed):
    rng = np.random.default_rng(seed)
    trajs = [random_trajectory(rng) for _ in range(int(rng.integers(2, 5)))]
    tol = 1e-4
    cert = certify_plan(trajs, clearance=0.5, tol=tol, prune_factor=1e9, **LOOSE)
    t = dense_times(trajs)
    x = np.stack([tr.evaluate(t) for tr in trajs])
    for p in cert.pairs:
        sep = np.linalg.norm(x[p.i] - x[p.j], axis=1)
        assert p.lower <= sep.min() + 1e-12
        assert p.lower <= p.upper <= p.lower + tol
        # the witness is a real distance at the reported time
        at = np.linalg.norm(trajs[p.i].evaluate(p.t_at) - trajs[p.j].evaluate(p.t_at))
        assert at == pytest.approx(p.upper, abs=1e-9)
    assert cert.tightness == pytest.approx(min(p.lower for p in cert.pairs) / 0.5)


@SETTINGS
@given(st.integers(0, 2**32 - 1))
def test_the_closest_neighbour_table_is_the_closest_pair_of_each_vehicle(seed):
    # the one-pass table against the definition: of the pairs that involve vehicle i, the
    # least certified upper bound (then lower bound)
    rng = np.random.default_rng(seed)
    trajs = [random_trajectory(rng, spread=6.0) for _ in range(int(rng.integers(2, 9)))]
    cert = certify_plan(trajs, clearance=0.5, **LOOSE)
    for i in range(len(trajs)):
        mine = [p for p in cert.pairs if i in (p.i, p.j)]
        expected = min(mine, key=lambda p: (p.upper, p.lower))
        assert cert.closest_neighbour(i) == expected
        assert (cert.closest_neighbours[i].upper, cert.closest_neighbours[i].lower) == (
            expected.upper,
            expected.lower,
        )


@SETTINGS
@given(st.integers(0, 2**32 - 1))
def test_pruned_pairs_keep_a_valid_interval(seed):
    rng = np.random.default_rng(seed)
    trajs = [random_trajectory(rng) for _ in range(3)]
    cert = certify_plan(trajs, clearance=0.05, **LOOSE)
    t = dense_times(trajs, 5001)
    x = np.stack([tr.evaluate(t) for tr in trajs])
    for p in cert.pairs:
        sep = np.linalg.norm(x[p.i] - x[p.j], axis=1)
        assert p.lower <= sep.min() + 1e-12 and p.upper >= p.lower
        if not p.refined:
            assert p.lower >= 2 * 0.05  # pruned only when the coefficient bound is far above E


@SETTINGS
@given(st.integers(0, 2**32 - 1))
def test_speed_and_acceleration_intervals_contain_the_dense_extrema(seed):
    rng = np.random.default_rng(seed)
    trajs = [random_trajectory(rng) for _ in range(2)]
    tol = 1e-4
    cert = certify_plan(trajs, clearance=1e-3, tol=tol, **LOOSE)
    for tr, vb in zip(trajs, cert.vehicles, strict=True):
        # sample each piece on its own closed interval (derivatives may jump at breaks)
        speeds, accels = [], []
        for k in range(tr.n_pieces):
            piece = Trajectory(
                np.array([0.0, tr.breaks[k + 1] - tr.breaks[k]]), tr.control_points[k : k + 1]
            )
            t = np.linspace(0.0, piece.duration, 5001)
            speeds.append(np.linalg.norm(piece.evaluate(t, 1), axis=1))
            accels.append(np.linalg.norm(piece.evaluate(t, 2), axis=1))
        speed, accel = np.concatenate(speeds), np.concatenate(accels)
        scale = 1e-12 * (1 + speed.max() + accel.max())
        assert vb.speed_min.lower <= speed.min() + scale
        assert vb.speed_max.upper >= speed.max() - scale
        assert vb.accel_max.upper >= accel.max() - scale
        for interval in (vb.speed_min, vb.speed_max, vb.accel_max):
            assert 0.0 <= interval.width <= tol


def test_a_swap_through_a_common_point_is_flagged_naming_the_pair():
    a = bezier_trajectory(np.linspace([-5.0, 0.0, 2.0], [5.0, 0.0, 2.0], 6), 10.0)
    b = bezier_trajectory(np.linspace([0.0, -5.0, 2.0], [0.0, 5.0, 2.0], 6), 10.0)
    far = bezier_trajectory(np.linspace([-5.0, 20.0, 2.0], [5.0, 20.0, 2.0], 6), 10.0)
    cert = certify_plan([a, b, far], clearance=1.0, names=["alpha", "bravo", "far"], **LOOSE)
    assert not cert.feasible
    worst = cert.min_separation
    assert (worst.i, worst.j) == (0, 1)
    assert worst.lower <= 0.0 + 1e-9 and worst.t_at == pytest.approx(5.0, abs=1e-3)
    assert len(cert.violations) == 1
    assert "clearance" in cert.violations[0]
    assert "alpha" in cert.violations[0] and "bravo" in cert.violations[0]
    assert cert.tightness == pytest.approx(0.0, abs=1e-6)


def test_same_paths_at_different_times_are_not_a_conflict():
    # the two paths cross in space, but vehicle b reaches the crossing 5 s later
    a = bezier_trajectory(np.linspace([-5.0, 0.0, 2.0], [5.0, 0.0, 2.0], 6), 10.0)
    b_points = np.linspace([0.0, -5.0, 2.0], [0.0, 5.0, 2.0], 6)
    b = Trajectory(np.array([0.0, 5.0, 15.0]), np.stack([np.tile(b_points[0], (6, 1)), b_points]))
    cert = certify_plan([a, b], clearance=1.0, **LOOSE)
    assert cert.feasible, cert.violations
    assert cert.pairs[0].lower > 1.0


def test_a_vehicle_that_has_arrived_waits_at_its_goal():
    # a arrives at the origin at t = 2 s and stays; b flies through the origin at t = 5 s
    a = bezier_trajectory(np.linspace([-4.0, 0.0, 0.0], [0.0, 0.0, 0.0], 4), 2.0)
    b = bezier_trajectory(np.linspace([0.0, -5.0, 0.0], [0.0, 5.0, 0.0], 4), 10.0)
    cert = certify_plan([a, b], clearance=1.0, **LOOSE)
    assert not cert.feasible
    assert cert.pairs[0].t_at == pytest.approx(5.0, abs=1e-3)
    assert cert.pairs[0].upper == pytest.approx(0.0, abs=1e-6)


def test_a_too_fast_curve_is_flagged_on_speed():
    fast = bezier_trajectory(np.linspace([0.0, 0.0, 0.0], [10.0, 0.0, 0.0], 8), 1.0)
    slow = bezier_trajectory(np.linspace([0.0, 5.0, 0.0], [1.0, 5.0, 0.0], 8), 1.0)
    cert = certify_plan(
        [fast, slow], v_min=0.0, v_max=5.0, a_max=1.0, clearance=1.0, names=["fast", "slow"]
    )
    assert not cert.feasible
    assert cert.vehicles[0].speed_max.lower == pytest.approx(10.0, abs=1e-4)
    assert len(cert.violations) == 1
    assert "max speed" in cert.violations[0] and "fast" in cert.violations[0]
    assert "slow" not in cert.violations[0]


def test_limits_are_checked_per_vehicle_and_on_both_sides():
    # constant-speed line, 2 m/s, accelerating nowhere
    line = bezier_trajectory(np.linspace([0.0, 0.0, 0.0], [4.0, 0.0, 0.0], 6), 2.0)
    other = bezier_trajectory(np.linspace([0.0, 9.0, 0.0], [4.0, 9.0, 0.0], 6), 2.0)
    ok = certify_plan([line, other], v_min=1.9, v_max=2.1, a_max=0.1, clearance=1.0)
    assert ok.feasible, ok.violations
    too_slow = certify_plan([line, other], v_min=[2.5, 0.0], v_max=10.0, a_max=1.0, clearance=1.0)
    assert not too_slow.feasible
    assert len(too_slow.violations) == 1 and "min speed" in too_slow.violations[0]


def test_acceleration_is_certified_with_the_time_scaling():
    # x(t) = t^2 / 2 * 3 m/s^2 along x on [0, 2] s: a quadratic Bezier, accel 3 m/s^2
    duration = 2.0
    p = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [6.0, 0.0, 0.0]])
    traj = bezier_trajectory(p, duration)
    other = bezier_trajectory(p + np.array([0.0, 5.0, 0.0]), duration)
    cert = certify_plan([traj, other], v_min=0.0, v_max=7.0, a_max=2.9, clearance=1.0)
    assert cert.vehicles[0].accel_max.lower == pytest.approx(3.0, abs=1e-4)
    assert cert.vehicles[0].speed_max.upper == pytest.approx(6.0, abs=1e-4)
    assert any("max acceleration" in v for v in cert.violations)


OBSTACLES = [
    Sphere([0.0, 0.0, 0.0], 1.0),
    Box([0.5, -0.5, 0.0], [1.0, 0.6, 1.5]),
    Cylinder([0.0, 0.5, 0.0], 0.8, 1.2),
]


@settings(max_examples=12, deadline=None, derandomize=True)
@given(st.integers(0, 2**32 - 1))
def test_obstacle_distance_intervals_contain_the_truth(seed):
    rng = np.random.default_rng(seed)
    trajs = [random_trajectory(rng, spread=2.5) for _ in range(2)]
    tol = 1e-3
    cert = certify_plan(
        trajs, clearance=0.5, obstacles=OBSTACLES, obstacle_clearance=0.3, tol=tol, **LOOSE
    )
    assert len(cert.obstacles) == 2 * len(OBSTACLES)
    for od in cert.obstacles:
        tr, ob = trajs[od.vehicle], OBSTACLES[od.obstacle]
        t = np.linspace(0.0, tr.duration, 20_001)
        truth = np.maximum(ob.signed_distance(tr.evaluate(t)), 0.0).min()
        assert od.lower <= truth + 1e-9
        # the upper bound is a real distance at the reported time (maybe below the samples)
        at = max(float(ob.signed_distance(tr.evaluate(od.t_at))), 0.0)
        assert od.upper == pytest.approx(at, abs=1e-9) or od.upper <= 0.0
        if truth < 2 * 0.5:  # near the obstacle the interval is refined to tol
            assert od.upper - od.lower <= tol + 1e-12 or od.upper <= 0.0
        if od.upper <= 0.0:
            assert not cert.feasible
            assert any(f"obstacle {od.obstacle}" in v for v in cert.violations)


def test_obstacle_on_the_path_is_flagged_and_a_clear_path_passes():
    through = bezier_trajectory(np.linspace([-5.0, 0.0, 0.0], [5.0, 0.0, 0.0], 6), 5.0)
    beside = bezier_trajectory(np.linspace([-5.0, 3.0, 0.0], [5.0, 3.0, 0.0], 6), 5.0)
    pillar = Cylinder([0.0, 0.0, 0.0], 1.0, 5.0)
    cert = certify_plan(
        [through, beside],
        clearance=1.0,
        obstacles=[pillar],
        obstacle_clearance=0.5,
        names=["a", "b"],
        **LOOSE,
    )
    assert not cert.feasible
    hits = [v for v in cert.violations if "obstacle" in v]
    assert len(hits) == 1 and "a to obstacle 0" in hits[0]
    near = cert.obstacles[1]
    assert near.lower == pytest.approx(2.0, abs=1e-3) and near.upper == pytest.approx(2.0, abs=1e-9)
    assert cert.obstacles[0].upper < 0.0  # penetration depth reported


def test_geofence_margin_contains_the_true_extent():
    # a parabola-like arc bulging to y = 2.5 at its middle
    p = np.array([[0.0, 0.0, 1.0], [2.0, 5.0, 1.0], [4.0, 0.0, 1.0]])
    arc = bezier_trajectory(p, 4.0)
    other = bezier_trajectory(p + np.array([0.0, -3.0, 0.0]), 4.0)
    box_ok = (np.array([-1.0, -4.0, 0.0]), np.array([5.0, 3.0, 2.0]))
    ok = certify_plan([arc, other], clearance=1.0, geofence=box_ok, **LOOSE)
    assert ok.feasible
    assert ok.geofence[0].position_max[1] == pytest.approx(2.5, abs=1e-4)
    assert ok.geofence[0].margin == pytest.approx(0.5, abs=1e-4)
    box_tight = (np.array([-1.0, -4.0, 0.0]), np.array([5.0, 2.4, 2.0]))
    bad = certify_plan([arc, other], clearance=1.0, geofence=box_tight, names=["arc", "o"], **LOOSE)
    assert not bad.feasible and not bad.geofence[0].inside and bad.geofence[1].inside
    assert bad.violations == tuple(v for v in bad.violations if "geofence: arc" in v)


def test_geofence_axis_with_lo_equal_hi_pins_the_paths_to_a_plane():
    p = np.array([[0.0, 0.0, 1.0], [2.0, 5.0, 1.0], [4.0, 0.0, 1.0]])
    flat = [bezier_trajectory(p, 4.0), bezier_trajectory(p + np.array([0.0, -3.0, 0.0]), 4.0)]
    plane = (np.array([-1.0, -4.0, 1.0]), np.array([5.0, 3.0, 1.0]))
    assert certify_plan(flat, clearance=1.0, geofence=plane, **LOOSE).feasible
    lifted = p.copy()
    lifted[1, 2] += 1e-3  # the middle of the curve rises 0.5 mm off the plane
    off = [bezier_trajectory(lifted, 4.0), flat[1]]
    cert = certify_plan(off, clearance=1.0, geofence=plane, names=["up", "flat"], **LOOSE)
    assert not cert.feasible and not cert.geofence[0].inside and cert.geofence[1].inside


def test_certificate_of_a_ring_of_circles_and_to_dict():
    # eight vehicles on one circle, 45 degrees apart: separation 2 r sin(pi/8) at all times
    r = 4.0
    trajs = [circle_trajectory(np.zeros(3), r, 1.0, k * np.pi / 4, 20.0) for k in range(8)]
    cert = certify_plan(trajs, clearance=2.0, **LOOSE)
    expected = 2 * r * np.sin(np.pi / 8)
    best = cert.min_separation
    assert best.lower <= expected <= best.upper + 1e-6
    assert best.upper - best.lower <= cert.tol
    assert cert.feasible and cert.tightness == pytest.approx(expected / 2.0, abs=1e-5)
    for vb in cert.vehicles:
        assert vb.speed_min.lower <= 1.0 + 1e-6 and vb.speed_max.upper >= 1.0 - 1e-6
    d = json.loads(json.dumps(cert.to_dict()))
    assert d["feasible"] is True and d["n_pairs"] == 28 and d["n_vehicles"] == 8
    assert d["min_separation_lower_m"] == pytest.approx(best.lower)
    assert d["vehicles"][0]["closest_neighbour"] in {"v1", "v7"}
    assert d["geofence_inside"] is None and d["violations"] == []


def test_obstacle_signed_and_box_distances_agree_with_fcl():
    rng = np.random.default_rng(7)
    request = fcl.DistanceRequest()
    probe = fcl.CollisionObject(fcl.Sphere(1e-9), fcl.Transform(np.zeros(3)))
    for ob in OBSTACLES:
        obj = ob.fcl_object()
        points = rng.uniform(-4.0, 4.0, (300, 3))
        signed = ob.signed_distance(points)
        for x, s in zip(points, signed, strict=True):
            probe.setTranslation(x)
            d = fcl.distance(obj, probe, request, fcl.DistanceResult())
            if s > 0:
                assert d + 1e-9 == pytest.approx(s, abs=1e-9)
            else:
                assert d < 0  # fcl reports contact
        # boxes: the exact box distance is a lower bound of every sampled point distance
        lo = rng.uniform(-4.0, 3.0, (50, 3))
        hi = lo + rng.uniform(0.01, 1.0, (50, 3))
        bd = ob.box_distance(lo, hi)
        u = rng.uniform(0.0, 1.0, (50, 400, 3))
        sampled = np.maximum(
            ob.signed_distance((lo[:, None] + u * (hi - lo)[:, None]).reshape(-1, 3)), 0
        )
        sampled = sampled.reshape(50, 400).min(axis=1)
        assert np.all(bd <= sampled + 1e-12)
        assert np.all(sampled - bd <= 0.2 * np.linalg.norm(hi - lo, axis=1) + 1e-9)


def test_deterministic():
    rng = np.random.default_rng(11)
    trajs = [random_trajectory(rng) for _ in range(4)]
    kwargs = dict(clearance=0.5, obstacles=OBSTACLES[:1], obstacle_clearance=0.1, **LOOSE)
    assert certify_plan(trajs, **kwargs).to_dict() == certify_plan(trajs, **kwargs).to_dict()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"clearance": 0.0}, "clearance"),
        ({"v_max": [1.0, 2.0, 3.0]}, "v_max"),
        ({"a_max": -1.0}, "a_max"),
        ({"tol": 0.0}, "tol"),
        ({"names": ["a"]}, "names"),
        ({"names": ["a", "a"]}, "unique"),
        ({"geofence": (np.ones(3), np.zeros(3))}, "geofence"),
        ({"obstacle_clearance": -1.0}, "obstacle_clearance"),
        ({"obstacles": ["rock"]}, r"obstacles\[0\]"),
        ({"dynamics_pieces": [1]}, "dynamics_pieces must give one count"),
        ({"dynamics_pieces": [1, 2]}, r"dynamics_pieces\[1\] must be an integer in \[1, 1\]"),
    ],
)
def test_bad_input_names_the_argument(kwargs, match):
    line = bezier_trajectory(np.linspace([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 3), 1.0)
    other = bezier_trajectory(np.linspace([0.0, 3.0, 0.0], [1.0, 3.0, 0.0], 3), 1.0)
    args = {"v_min": 0.0, "v_max": 5.0, "a_max": 5.0, "clearance": 1.0, **kwargs}
    with pytest.raises(ValueError, match=match):
        certify_plan([line, other], **args)


def test_dynamics_pieces_hold_the_limits_on_the_path_and_the_rest_to_separation_only():
    """A path at 2 m/s, then a stop that slows to rest: v_d,min = 1 m/s binds the path only,
    while the stop still counts for the separation."""
    path = bezier_trajectory(np.linspace([0.0, 0.0, 0.0], [4.0, 0.0, 0.0], 3), 2.0)
    stop = np.array([[4.0, 0, 0], [4.4, 0, 0], [4.8, 0, 0], [4.8, 0, 0], [4.8, 0, 0], [4.8, 0, 0]])
    flown = Trajectory(
        np.array([0.0, 2.0, 3.0]), np.stack([elevate(path.control_points[0], 3), stop])
    )
    parked = bezier_trajectory(np.array([[5.3, 0.0, 0.0], [5.3, 0.0, 0.0]]), 3.0)
    limits = {"v_min": [1.0, 0.0], "v_max": 5.0, "a_max": 5.0, "clearance": 1.0}
    whole = certify_plan([flown, parked], **limits)
    assert any("speed" in v and "v_d,min" in v for v in whole.violations)
    cert = certify_plan([flown, parked], dynamics_pieces=[1, 1], **limits)
    assert not any("v_d,min" in v for v in cert.violations)
    assert cert.vehicles[0].speed_min.lower == pytest.approx(2.0, abs=1e-3)
    (pair,) = cert.pairs  # the stop ends 0.5 m from the parked vehicle: closer than E
    assert pair.lower <= 0.5 + 1e-6 and pair.t_at > 2.0 and not cert.feasible


def test_trajectories_must_be_trajectories():
    with pytest.raises(ValueError, match=r"trajectories\[1\]"):
        certify_plan(
            [bezier_trajectory(np.zeros((2, 3)), 1.0), np.zeros((2, 3))],
            clearance=1.0,
            **LOOSE,
        )


@SETTINGS
@given(st.integers(0, 2**32 - 1))
def test_separation_lower_bound_is_sound_for_the_computed_curves_in_exact_arithmetic(seed):
    """The certificate's lower bound never exceeds a distance the curves actually attain.

    Two vehicles fly apart from a random start gap, so the closest approach is at t = 0,
    where the coefficient of the squared distance is the value itself: without the
    floating-point rounding allowance the bound is the rounded value, above the exact one
    about half the time. The exact value comes from the control points as rationals.
    """
    rng = np.random.default_rng(seed)
    start_a = rng.uniform(-50.0, 50.0, 3)
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    start_b = start_a + rng.uniform(1.0, 3.0) * u
    duration = rng.uniform(1.0, 10.0)
    s = np.linspace(0.0, 1.0, 6)[:, None]
    a = bezier_trajectory(start_a - s * rng.uniform(0.5, 3.0) * duration * u, duration)
    b = bezier_trajectory(start_b + s * rng.uniform(0.5, 3.0) * duration * u, duration)
    cert = certify_plan([a, b], clearance=0.5, **LOOSE)
    pa, pb = a.control_points[0][0], b.control_points[0][0]
    exact_sq = sum((Fraction(x) - Fraction(y)) ** 2 for x, y in zip(pa, pb, strict=True))
    assert Fraction(cert.pairs[0].lower) ** 2 <= exact_sq
    assert cert.pairs[0].lower > 0.99 * float(np.linalg.norm(pa - pb))  # and still tight
