"""fleetsync.planner.plan: certified trajectories for Problem 1, its formulation and its diagnoses."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.geometry import bernstein as bz
from fleetsync.geometry.obstacles import Box, Cylinder, Sphere
from fleetsync.planner import Constraint, PlannerSettings, PlanningInfeasible, PlanningProblem, plan
from fleetsync.planner.constraints import (
    SquaredNormBlock,
    TimeTerm,
    assemble,
    nlp_functions,
    row_values,
)
from fleetsync.planner.formulation import Layout
from fleetsync.planner.scenarios import certify_arguments, ring_problem, swap8_problem
from fleetsync.verify.plan_check import certify_plan

DENSE = 8001


def _certify(problem: PlanningProblem, result):
    return certify_plan(list(result.trajectories), **certify_arguments(problem))


def _dense_separation(result, t_end: float) -> float:
    t = np.linspace(0.0, t_end, DENSE)
    x = result.evaluate(t)
    iu, ju = np.triu_indices(x.shape[0], 1)
    return float(np.linalg.norm(x[iu] - x[ju], axis=-1).min())


def _crossing(**changes) -> PlanningProblem:
    """Two vehicles crossing at right angles through the origin at 5 m height."""
    args = dict(
        names=("a", "b"),
        starts=np.array([[-10.0, 0.0, 5.0], [0.0, -10.0, 5.0]]),
        goals=np.array([[10.0, 0.0, 5.0], [0.0, 10.0, 5.0]]),
        v_min=0.5,
        v_max=10.0,
        a_max=5.0,
        clearance=1.0,
        t_final=5.0,
        objective="energy",
    )
    args.update(changes)
    return PlanningProblem(**args)


@pytest.fixture(scope="module")
def swap8():
    problem = swap8_problem()
    return problem, plan(problem)


def test_swap8_is_certified_tight_and_agrees_with_dense_sampling(swap8):
    problem, result = swap8
    cert = _certify(problem, result)
    assert cert.feasible, cert.violations
    assert 1.0 <= cert.tightness <= 1.05
    t_star = problem.t_final
    dense = _dense_separation(result, t_star)
    assert dense >= problem.clearance - 1e-6
    best = cert.min_separation
    assert best.lower - 1e-9 <= dense <= best.upper + 1e-4
    np.testing.assert_allclose(result.t_final, t_star)  # simultaneous arrival (2)
    ends = result.evaluate(np.array([0.0, t_star]))
    np.testing.assert_allclose(ends[:, 0], problem.starts, atol=1e-12)
    np.testing.assert_allclose(ends[:, 1], problem.goals, atol=1e-12)


def test_swap8_speed_and_acceleration_hold_on_dense_samples(swap8):
    problem, result = swap8
    t = np.linspace(0.0, problem.t_final, DENSE)
    speed = np.linalg.norm(result.evaluate(t, derivative=1), axis=-1)
    accel = np.linalg.norm(result.evaluate(t, derivative=2), axis=-1)
    assert speed.max() <= 10.0 and speed.min() >= 0.5
    assert accel.max() <= 5.0
    # planar at 10 m: the geofence pins z
    np.testing.assert_allclose(result.evaluate(t)[:, :, 2], 10.0, atol=1e-12)


def test_swap8_stats_describe_the_solve(swap8):
    _, result = swap8
    s = result.stats
    assert s.status == "Solve_Succeeded"
    assert s.iterations > 0 and s.n_constraints > 0 and s.n_pair_rounds >= 1
    assert 0 < s.n_pairs_constrained <= 28
    assert s.total_time_s >= s.build_time_s + s.solve_time_s


def test_swap8_in_3d_leaves_the_plane_and_stays_in_the_geofence():
    problem = swap8_problem(planar=False)
    result = plan(problem)
    cert = _certify(problem, result)
    assert cert.feasible, cert.violations
    assert cert.tightness <= 1.05
    x = result.evaluate(np.linspace(0.0, problem.t_final, DENSE))
    lo, hi = problem.geofence
    assert np.all(x >= lo - 1e-9) and np.all(x <= hi + 1e-9)
    assert np.ptp(x[:, :, 2]) > 0.1  # the height is used once it is free


def test_arrival_offsets_schedule_is_met():
    offsets = np.array([0.0, 1.0, 2.0, 3.0, 0.5, 1.5, 2.5, 3.5])
    problem = swap8_problem()
    problem = PlanningProblem(
        **{**_fields(problem), "arrival_offsets": offsets, "settings": problem.settings}
    )
    result = plan(problem)
    np.testing.assert_allclose(result.t_final, problem.t_final + offsets)
    for i, tr in enumerate(result.trajectories):
        late = tr.evaluate(np.array([tr.duration, tr.duration + 2.0]))
        np.testing.assert_allclose(late, np.tile(problem.goals[i], (2, 1)), atol=1e-12)
    cert = _certify(problem, result)  # pairs with one vehicle already held at its goal
    assert cert.feasible, cert.violations
    assert _dense_separation(result, float(result.t_final.max())) >= 1.0 - 1e-6


def _fields(problem: PlanningProblem) -> dict:
    keys = (
        "names starts goals v_min v_max a_max clearance degree t_final t_final_bounds "
        "objective time_weight geofence obstacles obstacle_clearance"
    ).split()
    return {k: getattr(problem, k) for k in keys}


def test_free_final_time_is_shorter_than_fixed_and_meets_the_speed_limit(swap8):
    problem, fixed = swap8
    base = _fields(problem)
    base.update(t_final=None, t_final_bounds=(1.0, 60.0))
    fastest = plan(PlanningProblem(**{**base, "objective": "time"}))
    slow = plan(PlanningProblem(**{**base, "objective": "weighted", "time_weight": 0.1}))
    quick = plan(PlanningProblem(**{**base, "objective": "weighted", "time_weight": 10.0}))
    lower = np.linalg.norm(problem.goals - problem.starts, axis=1).max() / 10.0
    t_fast, t_slow, t_quick = (float(r.t_final[0]) for r in (fastest, slow, quick))
    assert lower <= t_fast < float(fixed.t_final[0])
    assert t_fast <= t_quick + 1e-6 <= t_slow + 2e-6  # a heavier time weight flies faster
    for r in (fastest, slow, quick):
        assert np.ptp(r.t_final) == 0.0  # one shared t*
        cert = _certify(problem, r)
        assert cert.feasible, cert.violations
    speed = np.linalg.norm(fastest.evaluate(np.linspace(0, t_fast, DENSE), derivative=1), axis=-1)
    assert speed.max() <= 10.0 and speed.max() > 9.0  # minimum time runs near v_d,max


@pytest.mark.parametrize(
    "obstacle",
    [
        Sphere(np.array([0.0, 0.0, 5.0]), 2.0),
        Box(np.array([0.0, 0.0, 5.0]), np.array([1.5, 1.5, 3.0])),
        Cylinder(np.array([0.0, 0.0, 5.0]), 2.0, 3.0),
    ],
    ids=["sphere", "box", "cylinder"],
)
def test_obstacles_are_respected(obstacle):
    problem = _crossing(obstacles=(obstacle,), obstacle_clearance=0.5)
    result = plan(problem)
    cert = _certify(problem, result)
    assert cert.feasible, cert.violations
    x = result.evaluate(np.linspace(0.0, 5.0, DENSE))
    d = np.asarray(obstacle.signed_distance(x.reshape(-1, 3)))
    assert d.min() >= 0.5 - 1e-6
    # the straight lines would have gone through it
    assert obstacle.signed_distance(np.array([0.0, 0.0, 5.0])) < 0


def test_geofence_narrow_corridor_is_respected():
    fence = (np.array([-11.0, -1.5, 4.0]), np.array([11.0, 1.5, 6.0]))
    problem = PlanningProblem(
        names=("a", "b"),
        starts=np.array([[-10.0, 0.0, 5.0], [10.0, 0.0, 5.0]]),
        goals=np.array([[10.0, 0.0, 5.0], [-10.0, 0.0, 5.0]]),
        v_min=0.5,
        v_max=10.0,
        a_max=5.0,
        clearance=2.0,
        t_final=6.0,
        objective="energy",
        geofence=fence,
    )
    result = plan(problem)
    x = result.evaluate(np.linspace(0.0, 6.0, DENSE))
    assert np.all(x >= fence[0] - 1e-9) and np.all(x <= fence[1] + 1e-9)
    assert _dense_separation(result, 6.0) >= 2.0 - 1e-6
    assert _certify(problem, result).feasible


def test_boundary_velocities_and_accelerations_are_met():
    v0 = np.array([[2.0, 1.0, 0.0], [1.0, 2.0, 0.0]])
    vf = np.array([[3.0, 0.0, 0.0], [0.0, 3.0, 0.0]])
    a0 = np.array([[0.5, 0.0, 0.0], [0.0, 0.5, 0.0]])
    problem = _crossing(
        start_velocities=v0, goal_velocities=vf, start_accelerations=a0, t_final=6.0
    )
    result = plan(problem)
    np.testing.assert_allclose(result.evaluate(0.0, derivative=1)[:, 0], v0, atol=1e-9)
    np.testing.assert_allclose(result.evaluate(6.0 - 1e-12, derivative=1)[:, 0], vf, atol=1e-6)
    np.testing.assert_allclose(result.evaluate(0.0, derivative=2)[:, 0], a0, atol=1e-9)
    assert _certify(problem, result).feasible


def test_free_final_time_with_boundary_velocity_scales_it():
    v0 = np.array([[4.0, 0.0, 0.0], [0.0, 4.0, 0.0]])
    problem = _crossing(
        start_velocities=v0, t_final=None, objective="time", t_final_bounds=(1.0, 30.0)
    )
    result = plan(problem)
    np.testing.assert_allclose(result.evaluate(0.0, derivative=1)[:, 0], v0, atol=1e-7)
    assert _certify(problem, result).feasible


@pytest.mark.parametrize(
    ("changes", "constraint", "vehicles"),
    [
        (
            {"starts": np.array([[-0.3, 0.0, 5.0], [0.3, 0.0, 5.0]])},
            Constraint.CLEARANCE,
            {"a", "b"},
        ),
        ({"t_final": 1.0}, Constraint.SPEED_MAX, {"a", "b"}),
        (
            {"obstacles": (Sphere(np.array([-10.0, 0.5, 5.0]), 1.0),), "obstacle_clearance": 0.5},
            Constraint.OBSTACLE,
            {"a"},
        ),
        (
            {"start_velocities": np.array([[12.0, 0.0, 0.0], [np.nan] * 3])},
            Constraint.SPEED_MAX,
            {"a"},
        ),
        (
            {
                "start_velocities": np.zeros((2, 3)),
                "goal_velocities": np.zeros((2, 3)),
                "v_min": 0.0,
                "t_final": 2.5,
            },
            Constraint.ACCEL_MAX,
            {"a", "b"},
        ),
        (
            {"geofence": (np.array([-5.0, -20.0, 0.0]), np.array([20.0, 20.0, 10.0]))},
            Constraint.GEOFENCE,
            {"a"},
        ),
    ],
    ids=[
        "starts-too-close",
        "time-too-short",
        "obstacle-on-start",
        "start-too-fast",
        "rest-to-rest-accel",
        "start-outside-geofence",
    ],
)
def test_pre_checks_name_the_constraint_and_the_vehicles(changes, constraint, vehicles):
    with pytest.raises(PlanningInfeasible) as info:
        plan(_crossing(**changes))
    err = info.value
    assert err.constraint == constraint
    assert set(err.vehicles) == vehicles
    assert err.suggestion and constraint.label in str(err)


def test_clearance_larger_than_the_room_is_proved_before_the_solve():
    # a and b swap order along x: when they pass they are at most 4.47 m apart inside the
    # corridor (the pre-check's proof; IPOPT used to be asked, and its failure reported)
    problem = PlanningProblem(
        names=("a", "b"),
        starts=np.array([[-6.0, 0.0, 5.0], [6.0, 0.0, 5.0]]),
        goals=np.array([[6.0, 0.0, 5.0], [-6.0, 0.0, 5.0]]),
        v_min=0.3,
        v_max=5.0,
        a_max=4.0,
        clearance=9.0,
        t_final=5.0,
        objective="energy",
        geofence=(np.array([-7.0, -2.0, 4.0]), np.array([7.0, 2.0, 6.0])),
    )
    with pytest.raises(PlanningInfeasible) as info:
        plan(problem)
    err = info.value
    assert err.constraint == Constraint.CLEARANCE
    assert set(err.vehicles) == {"a", "b"}
    assert err.proved and "no plan can meet it" in str(err) and "IPOPT" not in err.detail
    assert "reduce E" in err.suggestion


def test_same_problem_gives_the_same_plan(swap8):
    problem, first = swap8
    again = plan(problem)
    for a, b in zip(first.trajectories, again.trajectories, strict=True):
        np.testing.assert_array_equal(a.control_points, b.control_points)


@settings(max_examples=6, deadline=None)
@given(
    seed=st.integers(0, 2**16),
    n=st.integers(2, 4),
    clearance=st.floats(0.5, 2.0),
)
def test_whatever_plan_returns_is_certified(seed, n, clearance):
    rng = np.random.default_rng(seed)
    starts = np.c_[rng.uniform(-10, 10, (n, 2)), np.full(n, 5.0)]
    goals = np.c_[rng.uniform(-10, 10, (n, 2)), np.full(n, 5.0)]
    problem = PlanningProblem(
        names=tuple(f"v{k}" for k in range(n)),
        starts=starts,
        goals=goals,
        v_min=0.0,
        v_max=8.0,
        a_max=6.0,
        clearance=clearance,
        t_final=6.0,
        objective="energy",
        settings=PlannerSettings(max_rounds=20),
    )
    try:
        result = plan(problem)
    except PlanningInfeasible as err:
        assert isinstance(err.constraint, Constraint)  # a diagnosis, never a silent failure
        return
    cert = _certify(problem, result)
    assert cert.feasible, cert.violations
    assert _dense_separation(result, 6.0) >= clearance - 1e-6


def test_ring16_prunes_far_pairs_and_certifies():
    problem = ring_problem(16)
    result = plan(problem)
    assert result.stats.n_pairs_constrained < 16 * 15 // 2  # far pairs have no rows
    cert = _certify(problem, result)
    assert cert.feasible and cert.tightness <= 1.05


# --------------------------------------------------------------------------- formulation


def test_structured_derivatives_equal_automatic_differentiation():
    """jac_g and hess_lag assembled from the sparse structure equal CasADi's AD of g."""
    import casadi as ca

    rng = np.random.default_rng(3)
    nz = 7
    blocks = []
    for k, (deg, dim) in enumerate([(3, 3), (2, 2), (4, 3)]):
        ymap = rng.normal(size=((deg + 1) * dim, nz))
        ymap[rng.random(ymap.shape) < 0.4] = 0.0
        time = TimeTerm(6, 0.7, 0.2, -1.3) if k == 1 else None
        blocks.append(
            SquaredNormBlock(
                ("b", k),
                ymap,
                rng.normal(size=(deg + 1) * dim),
                deg,
                dim,
                rng.uniform(0.5, 2.0),
                -np.inf,
                np.inf,
                time,
            )
        )
    struct = assemble(blocks, nz)
    z = ca.MX.sym("z", nz)
    fns = nlp_functions(struct, ca.sumsqr(z), z)
    z0 = rng.normal(size=nz)
    lam = rng.normal(size=struct.m)
    g_num = np.asarray(fns["jac_g"](z0, [])[0]).ravel()
    np.testing.assert_allclose(g_num, row_values(struct, z0), rtol=1e-12, atol=1e-12)
    # the same rows by the definition: coefficients of the squared norm (+ time term)
    expect = []
    for blk in blocks:
        y = (blk.ymap @ z0 + blk.y0).reshape(blk.degree + 1, blk.dim)
        c = blk.scale * bz.squared_norm(y)
        if blk.time is not None:
            c = c + blk.time.beta * (blk.time.alpha * z0[blk.time.var] + blk.time.gamma) ** 2
        expect.append(c)
    np.testing.assert_allclose(g_num, np.concatenate(expect), rtol=1e-12, atol=1e-12)
    zs = ca.SX.sym("z", nz)
    g_ref = ca.Function("g", [zs], [_rows_sx(blocks, zs)])
    jac_ref = ca.Function("J", [zs], [ca.jacobian(g_ref(zs), zs)])
    np.testing.assert_allclose(
        np.asarray(ca.densify(fns["jac_g"](z0, [])[1])),
        np.asarray(ca.densify(jac_ref(z0))),
        rtol=1e-11,
        atol=1e-11,
    )
    lag = 2.0 * ca.sumsqr(zs) + ca.dot(ca.DM(lam), g_ref(zs))
    hess_ref = np.asarray(ca.densify(ca.Function("H", [zs], [ca.hessian(lag, zs)[0]])(z0)))
    hess = np.asarray(ca.densify(fns["hess_lag"](z0, [], 2.0, lam)))
    np.testing.assert_allclose(hess, np.triu(hess_ref), rtol=1e-11, atol=1e-11)


def _rows_sx(blocks, zs):
    import casadi as ca

    rows = []
    for blk in blocks:
        y = ca.mtimes(ca.DM(blk.ymap), zs) + blk.y0
        y = ca.reshape(y, blk.dim, blk.degree + 1).T
        pm = bz.product_matrix(blk.degree, blk.degree)
        c = blk.scale * ca.mtimes(ca.DM(pm), ca.reshape(ca.mtimes(y, y.T), -1, 1))
        if blk.time is not None:
            t = blk.time
            c = c + t.beta * (t.alpha * zs[t.var] + t.gamma) ** 2
        rows.append(c)
    return ca.vertcat(*rows)


def test_layout_maps_boundary_velocity_with_a_free_final_time():
    v0 = np.array([[2.0, -1.0, 0.5], [np.nan] * 3])
    problem = _crossing(start_velocities=v0, t_final=None, objective="time")
    layout = Layout(problem, 4.0)
    points = layout.points(layout.pack(np.zeros((2, 9, 3)), 6.0))
    # P_1 = P_0 + v0 t* / N at the packed t* = 6 s
    np.testing.assert_allclose(points[0, 1], problem.starts[0] + v0[0] * 6.0 / 8, atol=1e-12)
    assert layout.t_final(layout.pack(points, 6.0)) == pytest.approx(6.0)


def test_energy_is_the_exact_integral_of_the_squared_acceleration():
    rng = np.random.default_rng(5)
    problem = _crossing()
    layout = Layout(problem, 5.0)
    points = rng.normal(size=(2, 9, 3))
    durations = np.array([5.0, 5.0])
    t = np.linspace(0.0, 5.0, 20001)
    acc = np.stack([bz.evaluate(bz.derivative(bz.derivative(pt)), t / 5.0) / 25.0 for pt in points])
    sq = np.sum(acc**2, axis=-1)
    quad = np.sum((sq[:, 1:] + sq[:, :-1]) * 0.5 * np.diff(t), axis=1).sum()
    assert layout.energy_value(points, durations) == pytest.approx(quad, rel=1e-6)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("changes", "word"),
    [
        ({"names": ("a",)}, "starts"),
        ({"clearance": -1.0}, "clearance"),
        ({"v_min": 11.0}, "v_min"),
        ({"t_final": None, "arrival_offsets": np.array([0.0, 1.0])}, "arrival_offsets"),
        ({"geofence": (np.zeros(3), -np.ones(3))}, "geofence"),
        ({"degree": 2}, "degree"),
        ({"objective": "fastest"}, "objective"),
        ({"start_velocities": np.array([[1.0, np.nan, 0.0], [0.0, 0.0, 0.0]])}, "start_velocities"),
        ({"start_accelerations": np.zeros((2, 3)), "degree": 4}, "degree"),
        ({"obstacles": ("sphere",)}, "obstacles"),
    ],
)
def test_bad_problem_raises_value_error_naming_the_argument(changes, word):
    with pytest.raises(ValueError, match=word):
        _crossing(**changes)


def test_bad_settings_raise_value_error():
    with pytest.raises(ValueError, match="trust_radius_m"):
        PlannerSettings(trust_radius_m=-1.0)
    with pytest.raises(ValueError, match="margin"):
        PlannerSettings(margin=0.7)
    with pytest.raises(ValueError, match="problem"):
        plan("swap8")  # type: ignore[arg-type]


def _braking(v_min: float) -> PlanningProblem:
    """10 m in 5 s from and to 4 m/s: the energy optimum slows to 1 m/s in the middle."""
    v = np.array([[4.0, 0.0, 0.0]])
    return PlanningProblem(
        names=("a",),
        starts=np.array([[0.0, 0.0, 5.0]]),
        goals=np.array([[10.0, 0.0, 5.0]]),
        v_min=v_min,
        v_max=6.0,
        a_max=4.0,
        clearance=1.0,
        t_final=5.0,
        objective="energy",
        start_velocities=v,
        goal_velocities=v,
    )


def test_binding_minimum_speed_is_met_and_certified():
    t = np.linspace(0.0, 5.0, DENSE)
    free = plan(_braking(0.0))
    slowest_free = float(np.linalg.norm(free.evaluate(t, derivative=1), axis=-1).min())
    problem = _braking(1.5)
    result = plan(problem)
    speed = np.linalg.norm(result.evaluate(t, derivative=1), axis=-1)
    assert speed.min() >= 1.5
    cert = _certify(problem, result)
    assert cert.feasible, cert.violations
    assert cert.vehicles[0].speed_min.lower >= 1.5
    # without v_d,min the plan slows well below it: the limit is what keeps the speed up
    assert slowest_free < 1.5 - 0.3


def test_free_final_time_that_the_initial_guess_cannot_hold_is_still_planned():
    # t* is held at the guess's pace (~0.6 v_d,max) until the geometry is feasible; with
    # v_d,min = 0.8 v_d,max no curve meets the limits at that t*, so t* must be freed
    problem = _crossing(v_min=8.0, t_final=None, t_final_bounds=(1.0, 30.0))
    result = plan(problem)
    cert = _certify(problem, result)
    assert cert.feasible, cert.violations
    t = np.linspace(0.0, float(result.t_final[0]), DENSE)
    speed = np.linalg.norm(result.evaluate(t, derivative=1), axis=-1)
    assert speed.min() >= 8.0 and speed.max() <= 10.0


def test_a_plan_that_breaks_E_by_rounding_is_refused_not_returned():
    """Without a planning margin IPOPT's rows bind at E within its tolerance (1e-9), so the
    solved curves come a hair closer than E. The planner's final check must refuse them
    with a diagnosis that says what to change; a plan it returns always certifies."""
    problem = swap8_problem(settings=PlannerSettings(margin=0.0))
    try:
        result = plan(problem)
    except PlanningInfeasible as err:
        assert err.constraint is Constraint.CLEARANCE
        assert "settings.margin" in err.suggestion
    else:
        assert _certify(problem, result).feasible


def test_minimum_time_at_the_default_free_time_tolerance_is_within_a_percent_of_the_tight_one():
    # settings.free_time_tol trades the last fraction of t* for IPOPT iterations; a user who
    # sets it to ipopt_tol gets the tight optimum, and the default stays close to it
    base = dict(t_final=None, objective="time", t_final_bounds=(1.0, 30.0))
    default = plan(_crossing(**base))
    tight = plan(_crossing(**base, settings=PlannerSettings(free_time_tol=1e-7)))
    t_default, t_tight = float(default.t_final[0]), float(tight.t_final[0])
    assert t_tight <= t_default * (1.0 + 1e-6)
    assert t_default <= 1.01 * t_tight
    with pytest.raises(ValueError, match="free_time_tol"):
        PlannerSettings(free_time_tol=0.0)


def test_minimum_time_is_not_stopped_where_a_capped_round_left_t_star():
    """A capped early round with a free t* ends mid-iteration (t* anywhere inside its
    bounds); its multipliers must not start the next round, whose tolerance they scale: six
    vehicles crossing at E = 1.3 m were 'optimal' at t* = 24.5 s, 11 times the minimum."""
    starts = [[6.16, 2.22, 2.0], [9.78, -0.77, 2.0], [9.44, 3.09, 2.0], [2.27, 8.67, 1.65],
              [3.99, -7.63, 1.14], [0.26, 7.25, 5.74]]  # fmt: skip
    goals = [[9.54, -9.03, 2.0], [-9.48, 10.0, 5.54], [-1.97, -5.03, 3.81], [7.54, -4.96, 2.0],
             [-6.42, 2.86, 3.36], [-8.63, 8.75, 5.72]]  # fmt: skip
    problem = PlanningProblem(
        names=tuple(f"v{k}" for k in range(6)), starts=starts, goals=goals, v_min=0.5,
        v_max=10.0, a_max=5.0, clearance=1.3, t_final_bounds=(1.0, 40.0), objective="time",
        geofence=(np.array([-15.0, -15.0, 0.0]), np.array([15.0, 15.0, 10.0])),
        obstacles=(Sphere(np.array([-1.9, -1.9, 2.0]), 0.8),), obstacle_clearance=0.5,
    )  # fmt: skip
    result = plan(problem)
    t_star = result.trajectories[0].duration
    assert t_star < 3.0, t_star  # the straight lines alone need 2.2 s at v_d,max
    assert _certify(problem, result).feasible


def _radii(lines: list[str]) -> list[float]:
    """The trust radius of every round in the progress lines ("largest step x m of r m"), m."""
    return [float(line.split(" m of ")[1].split(" m")[0]) for line in lines]


def test_refinement_rounds_search_a_smaller_trust_region_and_stay_certified():
    """swap8 in 3-D: the tightness splits move the plan by tenths of a metre, so those rounds
    get twice the last step as their trust radius (fewer pairs survive the prune); the plan
    still meets every clearance and is tight."""
    problem = swap8_problem(planar=False)
    lines: list[str] = []
    result = plan(problem, progress=lines.append)
    radii = _radii(lines)
    assert radii[0] == pytest.approx(1.0)
    assert min(radii) < 0.5
    cert = _certify(problem, result)
    assert cert.feasible
    assert 1.0 <= cert.tightness <= 1.0 + problem.settings.tightness_tol


def test_quasi_newton_early_rounds_give_the_same_certified_kind_of_plan(monkeypatch):
    """The L-BFGS capped rounds of large 3-D fleets, forced on 16 vehicles in 3-D: the exact
    Hessian rounds after them still end at a certified, tight plan."""
    import fleetsync.planner.solve as solve
    from fleetsync.planner.scenarios import circle_antipodal_problem

    problem = circle_antipodal_problem(16, planar=False)
    monkeypatch.setattr(solve, "_QUASI_NEWTON_MIN_POSITIONS", 0)
    lines: list[str] = []
    result = plan(problem, progress=lines.append)
    assert any("capped early round" in line for line in lines)
    cert = _certify(problem, result)
    assert cert.feasible
    assert 1.0 <= cert.tightness <= 1.0 + problem.settings.tightness_tol


def test_an_ipopt_option_it_refuses_is_an_internal_error_not_an_infeasible_mission(monkeypatch):
    """Invalid_Option comes from the planner's own options: it must not read as a mission
    that cannot be planned (whose advice would be to relax limits), nor print the garbage
    iteration count IPOPT reports then. (HSL's MA27 is an IPOPT option that CasADi's IPOPT
    accepts but cannot load without the HSL library, which this project does not ship.)"""
    import fleetsync.planner.solve as solve

    options = solve.ipopt_options
    monkeypatch.setattr(
        solve, "ipopt_options", lambda p: {**options(p), "ipopt.linear_solver": "ma27"}
    )
    with pytest.raises(RuntimeError, match="Invalid_Option"):
        plan(swap8_problem())


# --------------------------------------------------------------------------- trust region


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    radius=st.floats(0.05, 5.0),
    free_time=st.booleans(),
)
def test_trust_ball_rows_are_the_squared_moves_of_the_control_points(seed, radius, free_time):
    """One row per control point that z moves: ||P(z) - P(z_c)||^2 / r^2, t* included."""
    v0 = np.array([[2.0, -1.0, 0.5], [np.nan] * 3])
    problem = _crossing(start_velocities=v0, t_final=None if free_time else 5.0)
    layout = Layout(problem, 4.0)
    rng = np.random.default_rng(seed)
    z_c, z = rng.normal(size=(2, layout.nz))
    ball = layout.trust_ball_batch(z_c, radius)
    assert ball is not None
    struct = assemble([ball], layout.nz)
    moves = np.sum((layout.points(z) - layout.points(z_c)) ** 2, axis=-1) / radius**2
    rows = row_values(struct, z)
    for k, (_, i, a) in enumerate(ball.keys):
        assert rows[k] == pytest.approx(moves[i, a], rel=1e-10, abs=1e-12)
    # every control point that moves has its row; fixed ones (ends, and P_1 at a fixed t*) none
    dz = layout.points(z + 1.0) - layout.points(z)
    moving = {(i, a) for i, a in zip(*np.nonzero(np.any(dz != 0.0, axis=-1)), strict=True)}
    assert {(i, a) for _, i, a in ball.keys} == moving
    assert ball.ub == 1.0


def test_a_round_prunes_the_pairs_that_cannot_close_within_twice_the_radius():
    """Pairs certified farther than E + 2 r apart get no rows; the box alone would need 2 sqrt(3) r."""
    from fleetsync.planner.initial_guess import initial_guess
    from fleetsync.planner.solve import _blocks, _Limits, _State, _steps

    # two parallel vehicles 3.6 m apart at E = 1 m: within E + 2 sqrt(3) = 4.46 m, beyond 3 m
    problem = _crossing(
        starts=np.array([[-10.0, 0.0, 5.0], [-10.0, 3.6, 5.0]]),
        goals=np.array([[10.0, 0.0, 5.0], [10.0, 3.6, 5.0]]),
    )
    layout = Layout(problem, 5.0)
    z = layout.pack(initial_guess(problem, 5.0), 5.0)
    points, durations = layout.points(z), layout.durations(z)
    lim = _Limits.of(problem)

    def pair_rows(radius: float) -> int:
        state = _State(
            grid=np.linspace(0.0, 1.0, 5),
            pair_grids={},
            vehicle_grid=[np.linspace(0.0, 1.0, 3)] * 2,
            obstacle_grid=[np.linspace(0.0, 1.0, 3)] * 2,
            dynamics_on=np.zeros(2, dtype=bool),
            delta=radius,
        )
        move = layout.movement(_steps(layout, state, z))
        blocks, n_pairs = _blocks(problem, layout, state, lim, points, durations, move, z)
        assert any(getattr(b, "keys", ((None,),))[0][0] == "trust" for b in blocks)
        return n_pairs

    gap = 3.6 - lim.clearance
    assert pair_rows(0.98 * gap / 2.0) == 0
    assert pair_rows(1.02 * gap / 2.0) == 1


def test_a_round_the_ball_makes_infeasible_is_retried_in_the_box_before_widening():
    """Two of clutter12's vehicles: the 1 m ball, then the 1 m box, then a 4 m box; certified."""
    import dataclasses

    from fleetsync.planner.scenarios import cluttered_problem

    base = cluttered_problem()
    idx = [1, 5]
    per_vehicle = (
        "starts goals v_min v_max a_max arrival_offsets start_velocities goal_velocities "
        "start_accelerations goal_accelerations"
    ).split()
    problem = dataclasses.replace(
        base,
        names=tuple(base.names[i] for i in idx),
        **{name: np.asarray(getattr(base, name))[idx] for name in per_vehicle},
    )
    messages: list[str] = []
    result = plan(problem, progress=messages.append)
    retries = [m for m in messages if "no plan inside this round's trust region" in m]
    assert len(retries) == 2
    assert "up to 1.00 m per axis instead of in norm" in retries[0]
    assert "trust radius 4.00 m" in retries[1]
    assert _certify(problem, result).feasible


def test_rows_too_coarse_for_a_curve_that_meets_every_limit_get_shorter_pieces():
    """A pass beside a box needs two faces on one obstacle piece: IPOPT calls the round
    infeasible while its last point keeps every limit, so that piece is halved (this
    mission, from a user's random file, ended 'solver stopped without a plan')."""
    problem = PlanningProblem(
        names=("a", "b"),
        starts=np.array([[12.932, 23.832, 10.0], [-22.0, 15.8, 11.5]]),
        goals=np.array([[11.137, -9.893, 11.5], [-15.0, -13.4, 11.5]]),
        v_min=0.5,
        v_max=10.0,
        a_max=5.0,
        clearance=2.0,
        t_final=16.01,
        objective="energy",
        geofence=(np.array([-41.0, -41.0, 7.0]), np.array([41.0, 41.0, 20.0])),
        obstacles=(Box(np.array([10.994, -4.731, 10.0]), np.array([1.2726, 1.2726, 1.2726])),),
        obstacle_clearance=0.5,
    )
    messages: list[str] = []
    result = plan(problem, progress=messages.append)
    assert any("obstacle pieces of 1 vehicle halved" in m for m in messages)
    assert _certify(problem, result).feasible


@pytest.mark.parametrize(
    ("obstacle", "start"),
    [
        (Box(np.array([0.4013, -1.5521, 1.0]), np.full(3, 0.08275)), [0.0, -1.125, 1.5]),
        # beside and above a pillar's top rim: 0.42 m beyond the side and beyond the cap
        (Cylinder(np.array([1.0, -1.5, 0.5]), 0.3, 0.5), [1.72, -1.5, 1.42]),
    ],
    ids=["box-corner", "cylinder-rim"],
)
def test_a_start_beside_an_edge_is_planned_with_an_oblique_plane(obstacle, start):
    """Farther than 0.6 m from the obstacle (0.5 m required) but less than 0.5 m beyond each
    face, side or cap: no such row holds at the start, the plane through the edge region
    does (a user's 10-Crazyflie mission with a box failed 'cannot be met even without the
    speed and acceleration limits')."""
    start = np.asarray(start, dtype=float)
    problem = PlanningProblem(
        names=("a", "b"),
        starts=np.array([start, [3.0, 3.0, 1.0]]),
        goals=np.array([[-3.641, -2.645, 2.0], [4.5, 0.0, 2.0]]),
        v_min=0.2,
        v_max=1.5,
        a_max=5.0,
        clearance=0.3,
        t_final=14.07,
        objective="energy",
        obstacles=(obstacle,),
        obstacle_clearance=0.5,
    )
    assert float(obstacle.signed_distance(start)) > 0.59
    beyond = (
        np.abs(start - obstacle.center)
        - obstacle.nearest_offsets(np.abs(start - obstacle.center)[None, :])[0]
    )
    assert np.all(beyond < 0.5)
    result = plan(problem)
    assert _certify(problem, result).feasible


def test_a_plan_started_from_a_plan_of_its_vehicles_is_certified_for_its_own_clearance():
    # the safety chain's next round: the crossing planned at E, replanned at E + 0.3 m from it
    # (the start violates the wider clearance by 0.3 m; what it saves is timed by bench/)
    from dataclasses import replace

    at_e = plan(_crossing())
    wider = _crossing(clearance=1.3)
    points = np.stack([tr.control_points[0] for tr in at_e.trajectories])
    warm = plan(replace(wider, guess=(points, 5.0)))
    assert _certify(wider, warm).feasible and _dense_separation(warm, 5.0) >= 1.3 - 1e-6
    assert _dense_separation(at_e, 5.0) < 1.3  # the start did not already keep it
    # the guess only places the start: the end points are the problem's
    far = points + 3.0
    moved = plan(replace(wider, guess=(far, 5.0)))
    np.testing.assert_allclose(moved.evaluate(np.array([0.0]))[:, 0], wider.starts, atol=1e-9)
    np.testing.assert_allclose(moved.evaluate(np.array([5.0]))[:, 0], wider.goals, atol=1e-9)


@pytest.mark.parametrize(
    ("guess", "match"),
    [
        ((np.zeros((2, 8, 3)), 5.0), r"guess must hold finite control points of shape \(2, 9, 3\)"),
        ((np.full((2, 9, 3), np.nan), 5.0), "guess must hold finite"),
        ((np.zeros((2, 9, 3)), 0.0), "guess t\\* must be finite and > 0"),
    ],
)
def test_a_guess_that_does_not_fit_the_problem_is_refused(guess, match):
    with pytest.raises(ValueError, match=match):
        _crossing(degree=8, guess=guess)
