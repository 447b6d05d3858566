"""The stop after arrival is part of the plan (issue 31, item 1).

A vehicle that arrives at speed brakes past its goal along the quintic of
:mod:`fleetsync.geometry.braking`. The planner constrains that stop like a piece of the path
(geofence, obstacles, clearance (3) against the other vehicles and their stops), so a
fly-through mission near a fence or near other stops is planned, and the independent
certificate of the flown references (:func:`fleetsync.mission.pipeline.certify_trajectories`)
proves it. Where no stop can fit, the pre-check proves it before any solve.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import fleetsync.planner.solve as solve_module
from fleetsync.geometry import bernstein as bz
from fleetsync.geometry.braking import shortest_stop_m, stop_matrix, with_braking
from fleetsync.geometry.trajectory import Trajectory
from fleetsync.mission.errors import NotCertified
from fleetsync.mission.loader import mission_from_dict
from fleetsync.mission.pipeline import (
    certify_trajectories,
    flown_references,
    plan_mission,
    pre_check_mission,
)
from fleetsync.planner.initial_guess import initial_guess, initial_t_final
from fleetsync.planner.pairs import pair_table
from fleetsync.planner.scenarios import circle_antipodal_problem

E = 1.0

# Two vehicles swap ends head-on at one height (z pinned) and fly through their goals; the
# fence is 1 m beyond each goal. Arriving at cruise speed (4 m/s) each would brake ~2.3 m
# past its goal (with_braking at a_d,max = 5 m/s^2): out of the fence.
HEAD_ON = {
    "vehicles": [
        {"name": "a", "start": [-10, 0, 5], "goal": [10, 0, 5]},
        {"name": "b", "start": [10, 0, 5], "goal": [-10, 0, 5]},
    ],
    "clearance": E,
    "geofence": {"min": [-11, -4, 5], "max": [11, 4, 5]},
    "planner": {"degree": 7, "final_time": {"type": "fixed", "value": 5.0}},
}

# Two vehicles converge on goals 1.2 m apart and arrive at speed: each brakes past its goal
# along its arrival direction, across the other's stop.
CONVERGING = {
    "vehicles": [
        {"name": "a", "start": [-10, -4, 5], "goal": [0, -0.6, 5]},
        {"name": "b", "start": [-10, 4, 5], "goal": [0, 0.6, 5]},
    ],
    "clearance": E,
    "planner": {"degree": 6, "final_time": {"type": "fixed", "value": 4.0}},
}


def _sampled(flown: list[Trajectory], t: np.ndarray) -> np.ndarray:
    """Positions (n, times, 3) of the flown references, each held at its end after it."""
    return np.stack([tr.evaluate(np.minimum(t, tr.duration)) for tr in flown])


def _drop_stop_rows(monkeypatch: pytest.MonkeyPatch) -> None:
    """The mutant: the planner without the stop's rows (the vehicle held at its goal)."""
    monkeypatch.setattr(solve_module, "_stop_blocks", lambda *args: [])
    monkeypatch.setattr(solve_module, "_pair_stops", lambda *args: None)


def test_a_head_on_pair_braking_toward_a_near_fence_is_planned_with_its_stops_inside():
    m = mission_from_dict(HEAD_ON)
    outcome = plan_mission(m)
    paths = list(outcome.plan.trajectories)
    cert = certify_trajectories(m, paths)
    assert cert.feasible, cert.violations
    assert cert.min_separation.lower >= E
    flown = flown_references(m, paths)
    assert all(f.n_pieces == tr.n_pieces + 1 for f, tr in zip(flown, paths, strict=True))
    # independent of the Bernstein bounds: dense samples of the flown stops stay in the box
    t = np.linspace(0.0, max(f.duration for f in flown), 4001)
    x = _sampled(flown, t)
    assert np.all(np.abs(x[:, :, 0]) <= 11.0 + 1e-9) and np.all(np.abs(x[:, :, 1]) <= 4.0)
    # the stops bind the fence: each vehicle stops within 1 mm of it, past its goal
    assert flown[0].goal[0] == pytest.approx(11.0, abs=1e-3)
    assert flown[1].goal[0] == pytest.approx(-11.0, abs=1e-3)
    assert np.min(np.linalg.norm(x[0] - x[1], axis=1)) >= E


def _guess_positions(p, points: np.ndarray, t_final: float) -> np.ndarray:
    """The guess's positions (n, times, 3) on 257 times, each vehicle held at its goal."""
    durations = p.durations(t_final)
    times = np.linspace(0.0, float(np.max(durations)), 257)
    eye = np.eye(p.degree + 1)
    return np.stack(
        [
            bz.evaluate(eye, np.minimum(times / d, 1.0)) @ q
            for d, q in zip(durations, points, strict=True)
        ]
    )


def test_the_guess_slows_each_fly_through_arrival_until_its_stop_fits_the_fence():
    """circle-antipodal32-3d: 32 vehicles swap through the centre of a 60 m circle and arrive
    at 6 m/s, 5 m from the fence. The bent straight lines brake up to 1.46 m outside it (12
    of 32 stops), and every round inside the trust region was then infeasible: the plan was
    refused. The guess must bring every stop inside without taking any pair below
    min(its distance before, 1.05 E)."""
    p = solve_module._slowest_when_energy_from_rest(circle_antipodal_problem(32, planar=False))
    t_final = initial_t_final(p)
    before = initial_guess(p, t_final)
    after = solve_module._stops_in_fence(p, t_final, before)
    durations = p.durations(t_final)
    lo, hi = p.geofence
    k_before = solve_module._stop_ratios(p, before, durations)
    outside = [
        i
        for i in range(p.n)
        if np.any(stop_matrix(p.degree, float(k_before[i])) @ before[i] < lo - 1e-9)
        or np.any(stop_matrix(p.degree, float(k_before[i])) @ before[i] > hi + 1e-9)
    ]
    assert len(outside) >= 4  # the case still tests what it says
    k_after = solve_module._stop_ratios(p, after, durations)
    for i in range(p.n):
        stop = stop_matrix(p.degree, float(k_after[i])) @ after[i]
        assert np.all(stop >= lo) and np.all(stop <= hi), p.names[i]
    np.testing.assert_array_equal(after[:, :3], before[:, :3])  # the start is kept
    np.testing.assert_array_equal(after[:, -1], before[:, -1])  # so is the goal
    x0, x1 = _guess_positions(p, before, t_final), _guess_positions(p, after, t_final)
    iu, ju = np.triu_indices(p.n, 1)
    d0 = np.linalg.norm(x0[iu] - x0[ju], axis=2).min(axis=1)
    d1 = np.linalg.norm(x1[iu] - x1[ju], axis=2).min(axis=1)
    assert np.all(d1 >= np.minimum(d0, 1.05 * E) - 2e-3)


def test_without_the_stop_rows_the_head_on_pair_is_refused_after_the_solve(monkeypatch):
    _drop_stop_rows(monkeypatch)
    with pytest.raises(NotCertified, match=r"a leaves the geofence by up to [0-9.e-]+ m after"):
        plan_mission(mission_from_dict(HEAD_ON))


def test_stops_that_would_cross_are_planned_apart_and_certified():
    m = mission_from_dict(CONVERGING)
    paths = list(plan_mission(m).plan.trajectories)
    cert = certify_trajectories(m, paths)
    assert cert.feasible and cert.min_separation.lower >= E
    # the closest approach is after the arrival at 4 s, in the stops: they bind
    assert cert.min_separation.lower <= 1.01 * E
    flown = flown_references(m, paths)
    t = np.linspace(0.0, max(f.duration for f in flown), 4001)
    x = _sampled(flown, t)
    d = np.linalg.norm(x[0] - x[1], axis=1)
    assert d.min() >= E and t[np.argmin(d)] > 4.0


def test_without_the_stop_rows_the_converging_stops_meet(monkeypatch):
    _drop_stop_rows(monkeypatch)
    with pytest.raises(NotCertified, match="a and b come within"):
        plan_mission(mission_from_dict(CONVERGING))


def _no_solve(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Make any IPOPT solve fail the test; return the progress lines seen."""

    def boom(*args, **kwargs):
        raise AssertionError("a solver was built: the refusal came after a solve")

    monkeypatch.setattr(solve_module, "build_solver", boom)
    return []


def test_a_given_goal_velocity_into_a_near_fence_is_refused_before_any_solve(monkeypatch):
    d = {
        "vehicles": [
            {"name": "a", "start": [0, 0, 5], "goal": [19.5, 0, 5], "goal_velocity": [4, 0, 0]},
            {"name": "b", "start": [0, 5, 5], "goal": [10, 5, 5]},
        ],
        "geofence": {"min": [-5, -5, 1], "max": [20, 10, 10]},
        "planner": {"degree": 6, "final_time": {"type": "fixed", "value": 6.0}},
    }
    m = mission_from_dict(d)
    lines = _no_solve(monkeypatch)
    need = 4.0**2 / (3.0 * m.vehicles[0].planning_limits.a_max)  # 1.067 m > 0.5 m
    for refuse in (pre_check_mission, lambda mm: plan_mission(mm, progress=lines.append)):
        with pytest.raises(NotCertified) as info:
            refuse(m)
        msg = str(info.value)
        assert "is infeasible" in msg and "proved before any solve" in msg
        assert f"{need:.4g} m along its arrival direction" in msg
        assert "reaches only 0.5 m" in msg and f"at least {need - 0.5:.4g} m toward max x" in msg
    assert lines == []


def test_a_free_goal_velocity_in_a_fence_too_small_for_any_stop_is_refused(monkeypatch):
    """v_d,min = 4 m/s and a_d,max = 2 m/s^2: a's stop reaches at least 16 / 6 = 2.667 m
    from its goal, in whatever direction it arrives, and no point of the fence is farther
    than sqrt(1.2^2 + 2.2^2) = 2.506 m from it."""
    d = {
        "vehicles": [
            {
                "name": "a",
                "start": [0, 0, 5],
                "goal": [1, 0, 5],
                "limits": {"v_min": 1.0, "v_max": 10.0, "a_max": 8.0},
                "planning_limits": {"v_min": 4.0, "v_max": 6.0, "a_max": 2.0},
            },
            {"name": "b", "start": [0, 2, 5], "goal": [1, 2, 5]},
        ],
        "geofence": {"min": [-0.2, -0.2, 5], "max": [1.2, 2.2, 5]},
    }
    m = mission_from_dict(d)
    _no_solve(monkeypatch)
    with pytest.raises(NotCertified) as info:
        pre_check_mission(m)
    msg = str(info.value)
    assert "for a, no plan can meet it" in msg and "it arrives at v_d,min = 4 m/s" in msg
    assert "2.667 m along its arrival direction" in msg and "reaches only 2.506 m" in msg
    assert "v_d,min to at most 3.877 m/s" in msg  # sqrt(3 * 2 * 2.506) = 3.8776
    # 1 mm more room than the bound needs toward the farthest corner: no proof, no refusal
    wider = dict(d, geofence={"min": [-0.2, -0.2, 5], "max": [1.2, 2.3823, 5]})
    pre_check_mission(mission_from_dict(wider))


@settings(max_examples=60, deadline=None)
@given(
    pts=st.lists(st.floats(-5.0, 5.0), min_size=27, max_size=27),
    t_star=st.floats(0.5, 10.0),
    limit=st.floats(0.5, 10.0),
)
def test_the_stop_matrix_gives_the_flown_stop(pts, t_star, limit):
    """S_k P is with_braking's stop, for k = T / t* from the path's own end."""
    p = np.array(pts).reshape(9, 3)
    flown = with_braking(Trajectory(np.array([0.0, t_star]), p[None]), limit)
    if flown.n_pieces == 1:
        return
    k = (flown.duration - t_star) / t_star
    stop = bz.elevate(stop_matrix(8, k) @ p, flown.degree - 5)
    np.testing.assert_allclose(stop, flown.control_points[-1], atol=1e-9 * (1 + np.abs(p).max()))


@settings(max_examples=80, deadline=None)
@given(
    v=st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3),
    a=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
    limit=st.floats(0.5, 10.0),
)
def test_every_stop_reaches_at_least_the_proved_distance(v, a, limit):
    """The pre-check's bound v^2 / (3 A) holds for the quintic itself (||a_0|| <= A): its
    farthest point along the arrival direction, sampled (a lower estimate), is at least that."""
    v0 = np.array(v)
    speed = float(np.linalg.norm(v0))
    if speed < 1e-3:
        return
    a0 = np.array(a) * limit / max(1.0, float(np.linalg.norm(a)))
    # a quadratic path on [0, 1] that arrives at the origin with v0 and a0
    p2 = np.zeros(3)
    p1 = p2 - v0 / 2.0
    p0 = 2.0 * p1 - p2 + a0 / 2.0
    flown = with_braking(Trajectory(np.array([0.0, 1.0]), np.array([[p0, p1, p2]])), limit)
    t = np.linspace(1.0, flown.duration, 2001)
    reach = float(np.max(flown.evaluate(t) @ (v0 / speed)))
    assert reach >= float(shortest_stop_m(np.array(speed), np.array(limit))) * (1 - 1e-9)


def test_the_pair_table_with_stops_is_the_distance_of_the_flown_references():
    """Every pair piece's squared-distance polynomial, with the stops (and different
    arrivals), equals the distance of the flown references at the same time."""
    rng = np.random.default_rng(7)
    big_n, limit = 6, 4.0
    durations = np.array([3.0, 4.0, 3.5])
    points = rng.uniform(-5.0, 5.0, size=(3, big_n + 1, 3))
    flown, k = [], np.zeros(3)
    for v in range(3):
        tr = Trajectory(np.array([0.0, durations[v]]), points[v][None])
        f = with_braking(tr, limit)
        flown.append(f)
        k[v] = (f.duration - durations[v]) / durations[v]
    table = pair_table(
        3, np.linspace(0.0, 1.0, 3), {(0, 2): np.linspace(0, 1, 5)}, points, durations, k
    )
    assert table.u1.max() == pytest.approx(max(f.duration for f in flown) / 4.0)
    tau = np.linspace(0.0, 1.0, 7)
    for e in range(table.i.size):
        t = table.time_at(e, tau)
        i, j = int(table.i[e]), int(table.j[e])
        xi = flown[i].evaluate(np.minimum(t, flown[i].duration))
        xj = flown[j].evaluate(np.minimum(t, flown[j].duration))
        np.testing.assert_allclose(
            bz.evaluate(table.coeffs[e], tau), np.sum((xi - xj) ** 2, axis=1), rtol=1e-9, atol=1e-8
        )


@settings(max_examples=200, deadline=None)
@given(
    k=st.floats(0.05, 5.0),
    target=st.floats(0.05, 5.0),
    k_prev=st.floats(0.05, 5.0),
    g_prev=st.floats(-3.0, 3.0),
)
def test_a_stop_ratio_update_steps_toward_the_flown_ratio_never_past_it(k, target, k_prev, g_prev):
    """The secant update of the stop ratio (``_update_stops``) lands between the ratio the
    rows held (k) and the flown one (k'), whatever the last update was: a secant flatter than
    -1 stepped past k' (a freed t* that halved in a round sent a ratio from 2.2 to 8.2 and
    the stop rows 12.8 m outside the fence)."""
    state = solve_module._State(
        grid=np.linspace(0.0, 1.0, 3),
        pair_grids={},
        vehicle_grid=[],
        obstacle_grid=[],
        dynamics_on=np.ones(1, dtype=bool),
        delta=1.0,
        delta0=1.0,
        stops=np.array([k]),
        stop_last=(np.log(np.array([k_prev])), np.array([g_prev])),
        stop_updates=1,
    )
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(solve_module, "_stop_ratios", lambda *args: np.array([target]))
        patch.setattr(solve_module, "_stops_hold", lambda *args: False)
        changed = solve_module._update_stops(None, None, state, None, None)
    assert changed == (abs(np.log(target / k)) > solve_module._STOP_TOL)
    if changed:
        low, high = min(k, target), max(k, target)
        assert low * (1 - 1e-12) <= state.stops[0] <= high * (1 + 1e-12)
