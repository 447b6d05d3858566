"""The initial guess where many vehicles meet at one point: interleaved rings, certified clear."""

from __future__ import annotations

import itertools

import numpy as np

from fleetsync.geometry import bernstein as bz
from fleetsync.planner.initial_guess import initial_guess
from fleetsync.planner.scenarios import circle_antipodal_problem


def _closest(points: np.ndarray) -> float:
    """Certified lower bound of the smallest pair distance on the whole curves, m."""
    iu, ju = np.triu_indices(points.shape[0], 1)
    coeffs = bz.squared_norm_batch(points[iu] - points[ju])
    lower, _, _ = bz.certified_minimum_batch(coeffs, 1e-6)
    return float(np.sqrt(max(float(lower.min()), 0.0)))


def _at_middle(points: np.ndarray) -> np.ndarray:
    """Every vehicle's guessed position halfway through its flight, (n, 3) m."""
    return np.array([bz.evaluate(p, np.array([0.5]))[0] for p in points])


def _one_roundabout_radius(n: int, factor: float, clearance: float) -> float:
    """Radius of one regular n-gon roundabout of side factor * E, m."""
    return factor * clearance / (2.0 * np.sin(np.pi / n))


def test_planar_guess_for_64_vehicles_is_clear_on_rings_much_tighter_than_one_roundabout():
    """IPOPT starts feasible, and near the plan: two rings at ~6 m, not one 11.2 m roundabout."""
    problem = circle_antipodal_problem(64)
    guess = initial_guess(problem, 20.0)
    factor = problem.settings.detour_factor
    assert _closest(guess) >= 0.99 * factor * problem.clearance
    radius = np.linalg.norm(_at_middle(guess)[:, :2], axis=1)
    assert radius.max() < 0.7 * _one_roundabout_radius(64, factor, problem.clearance)
    assert np.unique(np.round(radius, 6)).size >= 2  # more than one ring
    assert np.all(guess[:, :, 2] == 10.0)  # still in the plane
    assert np.array_equal(guess, initial_guess(problem, 20.0))  # deterministic


def test_sixteen_vehicles_keep_the_single_roundabout():
    """Below the ring threshold (18 at one point) every vehicle passes on one polygon."""
    problem = circle_antipodal_problem(16)
    guess = initial_guess(problem, 20.0)
    factor = problem.settings.detour_factor
    assert _closest(guess) >= 0.99 * factor * problem.clearance
    radius = np.linalg.norm(_at_middle(guess)[:, :2], axis=1)
    assert np.allclose(radius, radius[0])


def test_guess_in_3d_keeps_its_height_levels():
    """With z free the 3-D guess spreads the fleet over height levels (rings are planar)."""
    problem = circle_antipodal_problem(64, planar=False)
    guess = initial_guess(problem, 20.0)
    heights = _at_middle(guess)[:, 2]
    assert np.unique(np.round(heights, 6)).size >= 3
    radius = np.linalg.norm(_at_middle(guess)[:, :2], axis=1)
    assert np.allclose(radius, radius[0])


def test_3d_guess_takes_a_level_count_whose_roundabouts_close_up():
    """64 vehicles on floor(sqrt(32)) = 5 levels left the last and first by heading 4 ranks
    apart on one level (0.90 m at the meeting): the guess takes a clear count instead."""
    factor = circle_antipodal_problem(2).settings.detour_factor
    for n in (32, 64):
        problem = circle_antipodal_problem(n, planar=False)
        guess = initial_guess(problem, 20.0)
        assert _closest(guess) >= 0.99 * factor * problem.clearance
        heights = np.unique(np.round(_at_middle(guess)[:, 2], 6))
        assert heights.size >= 3 and n % heights.size == 0
        assert np.array_equal(guess, initial_guess(problem, 20.0))  # deterministic


def _wall_problem(fence_top: float):
    from fleetsync.geometry.obstacles import Box
    from fleetsync.planner import PlanningProblem

    starts = np.array([[-8.0, -3.0, 2.0], [-8.0, 3.0, 2.0], [8.0, -3.0, 2.0], [8.0, 3.0, 2.0]])
    return PlanningProblem(
        names=("w1", "w2", "w3", "w4"),
        starts=starts,
        goals=starts * np.array([-1.0, -1.0, 1.0]),
        v_min=0.0,
        v_max=3.0,
        a_max=3.0,
        clearance=1.0,
        t_final=14.0,
        objective="energy",
        start_velocities=np.zeros((4, 3)),
        goal_velocities=np.zeros((4, 3)),
        start_accelerations=np.zeros((4, 3)),
        goal_accelerations=np.zeros((4, 3)),
        obstacles=(Box(np.array([0.0, 0.0, 2.5]), np.array([0.5, 10.0, 2.5])),),
        obstacle_clearance=0.5,
        geofence=(np.array([-10.0, -10.0, 0.5]), np.array([10.0, 10.0, fence_top])),
    )


def test_a_wall_across_the_room_is_crossed_over_the_top():
    """A wall as wide as the geofence leaves no way round: the guess climbs over it (the
    lateral push alone left every path through it and IPOPT declared the mission
    infeasible), and the plan is found and certified."""
    from fleetsync.planner import plan
    from fleetsync.planner.scenarios import certify_arguments
    from fleetsync.verify.plan_check import certify_plan

    problem = _wall_problem(8.0)
    guess = initial_guess(problem, 14.0)
    wall = problem.obstacles[0]
    taus = np.linspace(0.0, 1.0, 201)
    for points in guess:
        assert np.min(wall.signed_distance(bz.evaluate(points, taus))) >= 0.5
    top = max(float(bz.evaluate(p, taus)[:, 2].max()) for p in guess)
    assert 5.5 <= top <= 8.0 + 1e-9
    result = plan(problem)
    assert certify_plan(list(result.trajectories), **certify_arguments(problem)).feasible


def _at_rest(n: int) -> dict:
    """Zero boundary velocities and accelerations for n vehicles: hover to hover."""
    rest = np.zeros((n, 3))
    return {
        f"{end}_{kind}": rest
        for end in ("start", "goal")
        for kind in ("velocities", "accelerations")
    }


def _box_and_sphere_problem():
    """Twelve vehicles in the plane, hover to hover; one path crosses a box and a sphere
    0.4 m apart (a fuzzed mission, f323), with room to go round both."""
    from fleetsync.geometry.obstacles import Box, Sphere
    from fleetsync.planner import PlanningProblem

    starts = [
        [23.079, -29.745],
        [0.674, 31.42],
        [9.885, 27.203],
        [-26.569, 19.177],
        [-2.943, -21.618],
        [-3.774, -0.897],
        [37.276, -31.847],
        [1.334, 22.585],
        [16.105, -33.238],
        [-35.226, -36.037],
        [6.69, 5.78],
        [2.786, -20.306],
    ]
    goals = [[-27.024, -16.854], [-3.057, -10.895], [-20.192, 4.196], [11.118, 35.159],
             [17.26, 2.532], [18.078, 11.098], [-7.134, -11.527], [-0.748, 4.073],
             [30.225, 36.243], [-13.425, 9.935], [-14.913, 9.156], [-38.756, 31.164]]  # fmt: skip
    n = len(starts)
    return PlanningProblem(
        names=tuple(f"v{i}" for i in range(n)),
        starts=np.c_[starts, np.full(n, 10.0)],
        goals=np.c_[goals, np.full(n, 10.0)],
        v_min=0.0,
        v_max=8.0,
        a_max=4.0,
        clearance=0.5,
        degree=10,
        t_final=27.5,
        objective="energy",
        **_at_rest(n),
        obstacles=(
            Box(np.array([-14.318, -2.497, 10.0]), np.array([1.67, 1.67, 1.67])),
            Sphere(np.array([-10.46, 0.595, 10.0]), 2.23),
        ),
        obstacle_clearance=0.5,
        geofence=(np.array([-43.5, -43.5, 10.0]), np.array([43.5, 43.5, 10.0])),
    )


def test_a_detour_round_one_obstacle_does_not_run_into_the_last():
    """The box was passed on the side of the sphere and the sphere back into the box: the
    guess ended inside the box, and IPOPT stopped infeasible (a feasible mission reported as
    'obstacle clearance cannot be met'). Now every path of the guess keeps both clear, and
    the plan is found and certified."""
    from fleetsync.planner import plan
    from fleetsync.planner.scenarios import certify_arguments
    from fleetsync.verify.plan_check import certify_plan

    problem = _box_and_sphere_problem()
    taus = np.linspace(0.0, 1.0, 401)
    for points in initial_guess(problem, 27.5):
        path = bz.evaluate(points, taus)
        assert all(np.min(ob.signed_distance(path)) > 0.5 for ob in problem.obstacles)
    result = plan(problem)
    assert certify_plan(list(result.trajectories), **certify_arguments(problem)).feasible


def test_a_detour_is_measured_on_the_curve_its_hover_ends_leave():
    """From a hover on degree 6 the ends fix all but the middle control point: a detour
    measured before they were set left the guess 0.12 m from a sphere where 0.35 m was asked
    (obstacle clearance 0.2 m + E/2), and IPOPT stopped infeasible (a fuzzed mission, f427).
    The guess now keeps the clearance, and the plan is found and certified."""
    from fleetsync.geometry.obstacles import Box, Cylinder, Sphere
    from fleetsync.planner import PlanningProblem, plan
    from fleetsync.planner.scenarios import certify_arguments
    from fleetsync.verify.plan_check import certify_plan

    problem = PlanningProblem(
        names=("v0", "v1"),
        starts=np.array([[2.5, 0.0, 0.861], [-2.5, 0.0, 1.247]]),
        goals=np.array([[-2.5, 0.0, 1.043], [2.5, 0.0, 0.903]]),
        v_min=0.0,
        v_max=1.0,
        a_max=2.0,
        clearance=0.3,
        degree=6,
        t_final=12.0,
        objective="energy",
        **_at_rest(2),
        obstacles=(
            Sphere(np.array([0.4757, 0.3827, 1.2]), 0.28),
            Box(np.array([0.7892, 0.3890, 1.2]), np.array([0.195, 0.195, 0.195])),
            Sphere(np.array([0.7082, 0.7555, 1.2]), 0.19),
            Cylinder(np.array([0.4171, -0.0483, 0.0]), 0.12, 15.0),
        ),
        obstacle_clearance=0.2,
        geofence=(np.array([-5.4, -5.4, 0.2]), np.array([5.4, 5.4, 2.7])),
    )
    taus = np.linspace(0.0, 1.0, 401)
    for points in initial_guess(problem, 12.0):
        path = bz.evaluate(points, taus)
        assert min(np.min(ob.signed_distance(path)) for ob in problem.obstacles) >= 0.35 - 1e-9
    result = plan(problem)
    assert certify_plan(list(result.trajectories), **certify_arguments(problem)).feasible


def test_a_dense_cluster_is_routed_through_the_free_space_and_the_boundary_conditions_hold():
    """dense-cluster10: the bent lines of four vehicles run 2 m deep into the obstacles
    (no single push clears the neighbours too); routed through the lattice of the free
    space and fitted by arc length, they keep most of the clearance from every obstacle."""
    from fleetsync.planner.dense_scenarios import dense_cluster_problem
    from fleetsync.planner.initial_guess import (
        _bumped_guess,
        initial_guess,
        initial_t_final,
        routed_vehicles,
    )

    p = dense_cluster_problem(10)
    t = initial_t_final(p)
    tau = np.linspace(0.0, 1.0, 401)

    def gap(points):
        x = bz.evaluate(points, tau)
        return min(float(np.min(ob.signed_distance(x))) for ob in p.obstacles)

    bent = _bumped_guess(p, t)
    guess = initial_guess(p, t)
    routed = routed_vehicles(p)
    assert len(routed) >= 3
    for i in range(p.n):
        if i in routed:
            assert gap(bent[i]) < -0.5  # the bent line ran into an obstacle
            assert gap(guess[i]) > 0.6 * p.obstacle_clearance
        else:
            np.testing.assert_array_equal(guess[i], bent[i])
        np.testing.assert_allclose(guess[i, 0], p.starts[i])
        np.testing.assert_allclose(guess[i, -1], p.goals[i])
        lo, hi = p.geofence
        assert np.all(guess[i] >= lo - 1e-9) and np.all(guess[i] <= hi + 1e-9)


def test_a_lattice_route_keeps_its_distance_and_the_fit_keeps_the_held_points():
    from fleetsync.geometry.obstacles import Box, Cylinder
    from fleetsync.planner.route import fit_route, lattice, route

    wall = (Box(np.array([0.0, -3.0, 2.0]), np.array([0.5, 4.0, 2.0])),
            Cylinder(np.array([0.0, 4.0, 2.0]), 0.5, 2.0))  # fmt: skip
    lat = lattice(wall, (np.array([-6.0, -8.0, 2.0]), np.array([6.0, 8.0, 2.0])), 0.5, 1.0)
    start, goal = np.array([-5.0, 0.0, 2.0]), np.array([5.0, 0.0, 2.0])
    way = route(lat, wall, start, goal)
    assert way is not None and np.allclose(way[0], start) and np.allclose(way[-1], goal)
    s = np.linspace(0.0, 1.0, 50)[:, None]
    for a, b in itertools.pairwise(way[1:-1]):
        points = a + s * (b - a)
        assert min(float(np.min(ob.signed_distance(points))) for ob in wall) >= 1.0 - 1e-9
    assert np.all(way[:, 2] == 2.0)  # the pinned axis stays pinned
    # through the gap between the box (y < 1) and the cylinder (y > 3.5)
    assert np.any(np.abs(way[:, 1] - 2.25) < 1.0)
    fitted = fit_route(way, 8, {0: start, 1: start, 8: goal})
    np.testing.assert_array_equal(fitted[[0, 1, 8]], [start, start, goal])
