"""The compiled fleet loop of mission.closed_loop against plain Python loops, and its behaviour."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from fleetsync.coordination.graphs import laplacian, q_matrix
from fleetsync.coordination.networks import AllToAll, Delayed, RangeLimited
from fleetsync.coordination.offsets import OffsetSchedule, VirtualLeader
from fleetsync.following import (
    FleetParams,
    GeometricGains,
    QuadrotorState,
    chain_rule,
    constant_disturbance,
    quadrotor_1p5kg,
    random_disturbance,
    simulate_tracking,
)
from fleetsync.geometry.trajectory import bezier_trajectory, circle_trajectory
from fleetsync.mission.braking import (
    BRAKING_JERK_STEP_MPS3,
    MIN_BRAKING_S,
    braking_duration,
    with_braking,
)
from fleetsync.mission.closed_loop import ClosedLoopOptions as Options
from fleetsync.mission.closed_loop import SE3Follower, simulate_closed_loop


def line(start, velocity, duration):
    """Constant-velocity straight path (evenly spaced control points), degree 3."""
    start, velocity = np.asarray(start, float), np.asarray(velocity, float)
    return bezier_trajectory(start + np.linspace(0, 1, 4)[:, None] * velocity * duration, duration)


def mixed_fleet():
    """Three paths: a rest-to-rest quintic that ends early (clamping), a line, a circle (K > 1)."""
    quintic = np.array([[0, 0, 1], [0, 0, 1], [0, 0, 1], [6, 2, 1], [6, 2, 1], [6, 2, 1.0]])
    return [
        bezier_trajectory(quintic, 1.2),
        line([3.0, -4.0, 1.0], [-2.0, 3.0, 0.0], 5.0),
        circle_trajectory([2.0, 1.0, 1.5], 3.0, 3.0, 0.3, 4.0),
    ]


def reference_ideal_loop(trajs, model, steps, dt, a, b, delta, gamma0, offsets, leader, delay):
    """Plain Python/numpy loop of the ideal follower, written from (20) in matrix form."""
    n = len(trajs)
    q = q_matrix(n)
    gamma, gamma_dot = np.array(gamma0, float), np.ones(n)
    mask = leader.gain_mask() if leader is not None else np.zeros(n)
    history = []  # gamma - o per step, for the delay
    rec = {k: [] for k in ("gamma", "gamma_dot", "gamma_ddot", "x_des", "xdot_des", "xddot_des",
                           "adjacency", "x_tc_norm")}  # fmt: skip
    for k in range(steps + 1):
        t = k * dt
        x_d = np.array([tr.evaluate(g) for tr, g in zip(trajs, gamma, strict=True)])
        d1 = np.array([tr.evaluate(g, 1) for tr, g in zip(trajs, gamma, strict=True)])
        d2 = np.array([tr.evaluate(g, 2) for tr, g in zip(trajs, gamma, strict=True)])
        adj = model.adjacency(t, x_d)
        o = offsets.at(t)
        history.append(gamma - o)
        heard = history[max(k - delay, 0)]
        lap = laplacian(adj)
        xdot_d = d1 * gamma_dot[:, None]
        e_x = np.zeros((n, 3))  # ideal following
        alpha = (xdot_d * e_x).sum(1) / (np.linalg.norm(xdot_d, axis=1) + delta)
        # -a L (gamma - o) with the neighbours' delayed states: -a (deg e_i - sum_j A_ij h_j)
        consensus = lap.diagonal() * (gamma - o) - (adj * ~np.eye(n, dtype=bool)) @ heard
        gamma0_t = leader.gamma0(t) if leader is not None else 0.0
        gdd = (-b * (gamma_dot - 1) - a * consensus - alpha
               - a * mask * (gamma - o - gamma0_t))  # fmt: skip
        for key, value in (("gamma", gamma), ("gamma_dot", gamma_dot), ("gamma_ddot", gdd),
                           ("x_des", x_d), ("xdot_des", xdot_d),
                           ("xddot_des", d2 * gamma_dot[:, None] ** 2 + d1 * gdd[:, None]),
                           ("adjacency", adj)):  # fmt: skip
            rec[key].append(np.array(value))
        rec["x_tc_norm"].append(np.linalg.norm(np.concatenate([q @ (gamma - o), gamma_dot - 1])))
        gamma = gamma + dt * gamma_dot + 0.5 * dt**2 * gdd
        gamma_dot = gamma_dot + dt * gdd
    return {k: np.array(v) for k, v in rec.items()}


@pytest.mark.parametrize("delay_s", [0.0, 0.05])
def test_ideal_loop_matches_a_plain_python_loop(delay_s):
    trajs = mixed_fleet()
    model = RangeLimited(6.0)
    if delay_s:
        model = Delayed(model, delay_s)
    offsets = OffsetSchedule([0.0, 0.5, np.inf], [[0.0, 0.2, -0.1], [0.3, 0.0, 0.0]])
    leader = VirtualLeader([2], 3, weight=0.5, gamma0_at_zero=0.1)
    dt, steps = 0.01, 200
    kw = dict(a=1.5, b=3.6, delta=3.0, gamma0=[0.4, 0.0, 1.0], offsets=offsets, leader=leader)
    log = simulate_closed_loop(trajs, model, Options(steps * dt, dt_s=dt, log_dt_s=dt, **kw))
    ref = reference_ideal_loop(trajs, model, steps, dt, **kw, delay=round(delay_s / dt))
    assert log.t.shape == (steps + 1,)
    for key in ("gamma", "gamma_dot", "gamma_ddot", "x_des", "xdot_des", "xddot_des",
                "x_tc_norm"):  # fmt: skip
        np.testing.assert_allclose(getattr(log, key), ref[key], rtol=1e-11, atol=1e-11,
                                   err_msg=key)  # fmt: skip
    np.testing.assert_array_equal(log.adjacency, ref["adjacency"])
    np.testing.assert_array_equal(log.x, log.x_des)
    np.testing.assert_array_equal(log.x_pf_norm, 0.0)
    # The case exercises what it claims: links switch, vehicle 0 reaches its goal and holds it.
    assert len({a.tobytes() for a in log.adjacency}) > 1
    held = log.gamma[:, 0] > 1.2
    assert held.any()
    np.testing.assert_allclose(log.x_des[held, 0], [[6, 2, 1.0]] * held.sum(), atol=1e-12)
    np.testing.assert_array_equal(log.xdot_des[held, 0], 0.0)
    assert log.within_paper_guarantee == (delay_s == 0)
    assert log.delay_steps == round(delay_s / dt)


def test_two_vehicles_coordinate_at_the_rate_of_the_error_dynamics():
    """All-to-all, n = 2: e = gamma_1 - gamma_2 obeys e'' = -b e' - 2 a e exactly."""
    trajs = [line([0, 0, 1], [3, 0, 0], 20.0), line([0, 5, 1], [3, 0, 0], 20.0)]
    a, b = 1.5, 3.6
    log = simulate_closed_loop(trajs, AllToAll(), Options(8.0, a=a, b=b, gamma0=[0.0, 1.0],
                               dt_s=1e-3, log_dt_s=0.01))  # fmt: skip
    e = log.gamma[:, 0] - log.gamma[:, 1]
    system = np.array([[0.0, 1.0], [-2 * a, -b]])
    exact = np.array([(expm(system * t) @ [-1.0, 0.0])[0] for t in log.t])
    np.testing.assert_allclose(e, exact, atol=2e-3)
    assert abs(e[-1]) < 1e-2 * abs(e[0])
    np.testing.assert_allclose(log.gamma_dot[-1], 1.0, atol=1e-2)
    # Coordination moves both: the one ahead slows down, the one behind speeds up.
    assert log.gamma_dot[:, 1].min() < 0.9 and log.gamma_dot[:, 0].max() > 1.1


def test_se3_loop_matches_a_python_composition_of_the_engines():
    """The compiled loop against one built step by step from the Python-level engine calls."""
    trajs = mixed_fleet()
    n, dt, steps = 3, 1e-3, 60
    model = RangeLimited(6.0)
    params = quadrotor_1p5kg()
    gains = GeometricGains.for_vehicle(params)
    offset = np.array([[0.3, -0.2, 0.1], [0.0, 0.0, 0.0], [-0.5, 0.4, 0.0]])
    dist = constant_disturbance(n, [0.2, -0.1, 0.0], [0.01, 0.0, -0.005]) + random_disturbance(
        n, 0.5, 0.01, duration_s=1.0, period_s=0.02, seed=7
    )
    follower = SE3Follower(vehicle=params, gains=gains, disturbance=dist,
                           position_offset_m=offset, yaw_rad=[0.0, 0.5, -1.0])  # fmt: skip
    gamma0 = np.array([0.2, 0.0, 0.5])
    a, b, delta = 1.5, 3.6, 3.0
    log = simulate_closed_loop(trajs, model, Options(steps * dt, gamma0=gamma0,
                               follower=follower, dt_s=dt, log_dt_s=dt))  # fmt: skip

    fleet = FleetParams.from_params(params, n)
    gamma, gamma_dot = gamma0.copy(), np.ones(n)
    state = QuadrotorState(x=log.x[0], v=log.v[0], R=log.R[0], Omega=np.zeros((n, 3)))
    yaw = np.zeros((n, 3))
    yaw[:, 0] = [0.0, 0.5, -1.0]
    for k in range(steps):
        t = k * dt
        path = np.array(
            [[tr.evaluate(g, d) for d in range(5)] for tr, g in zip(trajs, gamma, strict=True)]
        )
        adj = model.adjacency(t, state.x)
        np.testing.assert_array_equal(log.adjacency[k], adj)
        xdot_d = path[:, 1] * gamma_dot[:, None]
        e_x = path[:, 0] - state.x
        alpha = (xdot_d * e_x).sum(1) / (np.linalg.norm(xdot_d, axis=1) + delta)
        gdd = -b * (gamma_dot - 1) - a * laplacian(adj) @ gamma - alpha
        reference = chain_rule(path, gamma_dot, gdd)
        np.testing.assert_allclose(log.gamma_ddot[k], gdd, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(log.alpha[k], alpha, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(log.x[k], state.x, atol=1e-9)
        np.testing.assert_allclose(log.xddot_des[k], reference[:, 2], rtol=1e-9, atol=1e-9)
        one = simulate_tracking(state, fleet, gains, np.stack([reference, reference]),
                                np.stack([yaw, yaw]), dt, disturbance=dist, t0_s=t)  # fmt: skip
        np.testing.assert_allclose(log.x_pf_norm[k], np.linalg.norm(one.x_pf[0], axis=1),
                                   rtol=1e-9, atol=1e-12)  # fmt: skip
        state = QuadrotorState(x=one.x[1], v=one.v[1], R=one.R[1], Omega=one.Omega[1])
        gamma = gamma + dt * gamma_dot + 0.5 * dt**2 * gdd
        gamma_dot = gamma_dot + dt * gdd
    np.testing.assert_allclose(log.x[-1], state.x, atol=1e-9)
    np.testing.assert_allclose(log.e_x_norm[0], np.linalg.norm(offset, axis=1), atol=1e-12)


def lagging_pair(use_alpha):
    trajs = [line([0, 0, 2], [5, 0, 0], 10.0), line([0, 6, 2], [5, 0, 0], 10.0)]
    behind = np.array([[-2.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # vehicle 0 is 2 m behind x_d
    return simulate_closed_loop(trajs, AllToAll(), Options(4.0, use_alpha=use_alpha,
                                follower=SE3Follower(position_offset_m=behind)))  # fmt: skip


def test_alpha_slows_the_virtual_time_of_a_vehicle_behind_its_reference():
    """Remark 4: with e_x along xdot_d, alpha > 0 and gamma_ddot < 0; the reference waits."""
    with_alpha, without = lagging_pair(True), lagging_pair(False)
    speed, delta = 5.0, 3.0
    assert with_alpha.alpha[0, 0] == pytest.approx(speed * 2.0 / (speed + delta), rel=1e-9)
    assert with_alpha.gamma_ddot[0, 0] == pytest.approx(-with_alpha.alpha[0, 0], rel=1e-9)
    assert with_alpha.gamma_dot[:, 0].min() < 0.8
    # The vehicle on its reference slows too, to stay coordinated with the one behind.
    assert with_alpha.gamma_dot[:, 1].min() < 0.95
    # Without alpha the virtual times ignore the error and keep gamma_dot = 1.
    np.testing.assert_allclose(without.gamma_dot, 1.0, atol=1e-12)
    np.testing.assert_array_equal(without.alpha, 0.0)
    # The reference waits, so early on the vehicle is closer to it (with alpha the vehicle
    # approaches its desired point faster, Section V-C).
    early = (with_alpha.t > 0.05) & (with_alpha.t <= 0.5)
    assert np.all(with_alpha.e_x_norm[early, 0] < without.e_x_norm[early, 0] - 0.01)


def test_runs_are_deterministic_and_independent_of_the_chunking():
    trajs = mixed_fleet()
    dist = random_disturbance(3, 0.5, 0.01, duration_s=2.0, seed=3)
    follower = SE3Follower(disturbance=dist, position_offset_m=[[0.5, 0, 0]] * 3)
    calls = []
    one = simulate_closed_loop(trajs, RangeLimited(6.0), Options(1.5, follower=follower,
                               chunk_s=0.25), progress=lambda d, t: calls.append((d, t)))  # fmt: skip
    two = simulate_closed_loop(trajs, RangeLimited(6.0), Options(1.5, follower=follower,
                               chunk_s=10.0))  # fmt: skip
    for key in ("gamma", "gamma_dot", "gamma_ddot", "x", "v", "R", "x_pf_norm", "adjacency"):
        np.testing.assert_array_equal(getattr(one, key), getattr(two, key), err_msg=key)
    done = [d for d, _ in calls]
    assert done == sorted(done) and done[-1] == pytest.approx(1.5) and len(calls) == 6
    assert all(t == pytest.approx(1.5) for _, t in calls)
    other = SE3Follower(disturbance=random_disturbance(3, 0.5, 0.01, duration_s=2.0, seed=4),
                        position_offset_m=[[0.5, 0, 0]] * 3)  # fmt: skip
    three = simulate_closed_loop(trajs, RangeLimited(6.0), Options(1.5, follower=other))
    assert not np.array_equal(one.x, three.x)
    R = one.R.reshape(-1, 3, 3)
    assert np.abs(np.einsum("kji,kjl->kil", R, R) - np.eye(3)).max() < 1e-12


def test_log_grid_and_bad_input():
    trajs = mixed_fleet()
    log = simulate_closed_loop(trajs, AllToAll(), Options(1.234, log_dt_s=0.05))
    assert log.t[-1] == pytest.approx(1.25) and np.allclose(np.diff(log.t), 0.05)
    assert log.dt_s == 0.01 and log.follower == "ideal"
    cases = [
        (dict(log_dt_s=0.015), "log_dt_s"),
        (dict(gamma0=[0.0, 1.0]), "gamma0"),
        (dict(follower="pid"), "follower"),
        (dict(a=-1.0), "a must be"),
        (dict(delta=0.0), "delta must be"),
        (dict(duration_s=-1.0), "duration_s"),
        (dict(network=AllToAll().compile(4, 1.0)), "compiled for 4 vehicles"),
        (dict(offsets=OffsetSchedule.constant([0.0, 1.0])), "offsets"),
    ]
    for kwargs, word in cases:
        network = kwargs.pop("network", AllToAll())
        with pytest.raises(ValueError, match=word):  # the options check theirs when made
            simulate_closed_loop(trajs, network, Options(**(dict(duration_s=1.0) | kwargs)))
    with pytest.raises(ValueError, match="trajectories"):
        simulate_closed_loop([], AllToAll(), Options(1.0))


vector = st.lists(st.floats(-8.0, 8.0), min_size=3, max_size=3).map(np.array)


@settings(max_examples=40, deadline=None)
@given(v0=vector, a0=vector, limit=st.floats(0.5, 12.0))
def test_braking_piece_continues_the_path_and_stops_within_its_bound(v0, a0, limit):
    """After t* the reference stops: continuous x, x', x'' at t*, at rest at the end, and
    ||x''|| at most max(A, ||a_0|| + A/2) in between (mission.braking)."""
    # at rest: test_a_path_that_ends_at_rest_...; far from it, so the cubic's end is not
    assume(np.linalg.norm(v0) + np.linalg.norm(a0) > 1e-6)  # rounded to rest
    t_star, end = 2.0, np.array([1.0, -2.0, 3.0])
    # A cubic whose end has velocity v0 and acceleration a0 (Bezier end derivatives).
    b2 = end - t_star * v0 / 3
    b1 = 2 * b2 - end + t_star**2 * a0 / 6
    path = bezier_trajectory(np.array([b1 - 1.0, b1, b2, end]), t_star)
    braked = with_braking(path, limit)
    for d in range(3):
        np.testing.assert_allclose(braked.evaluate(t_star - 1e-9, d),
                                   braked.evaluate(t_star + 1e-9, d), atol=1e-6)  # fmt: skip
    t_stop = braked.duration
    assert t_stop - t_star == pytest.approx(braking_duration(v0, a0, limit), rel=1e-12)
    assert braking_duration(v0, a0, limit) >= MIN_BRAKING_S
    for d in (1, 2, 3):
        np.testing.assert_allclose(braked.evaluate(t_stop, d), 0.0, atol=1e-9)
    accel = np.linalg.norm(braked.evaluate(np.linspace(t_star, t_stop, 2001), 2), axis=-1)
    bound = max(limit, np.linalg.norm(a0) + limit / 2)
    assert accel.max() <= bound * (1 + 1e-9)
    # the jerk at the start of the stop stays small: the controller turns its step into a
    # moment impulse (a slow vehicle stopping in 0.5 s drove a rotor's thrust below 0)
    jerk = np.linalg.norm(braked.evaluate(t_star + 1e-9, 3))
    assert jerk <= BRAKING_JERK_STEP_MPS3 * (1 + 1e-6)


def test_a_path_that_ends_at_rest_gets_no_braking_piece():
    rest = np.array([[0, 0, 1], [0, 0, 1], [0, 0, 1], [6, 2, 1], [6, 2, 1], [6, 2, 1.0]])
    path = bezier_trajectory(rest, 1.2)
    assert with_braking(path, 5.0) is path


def test_reference_brakes_after_arrival_instead_of_stepping_to_rest():
    """A line that ends at 3 m/s: x_des goes on past the goal and stops with the acceleration
    the braking limit allows; its finite-difference acceleration never jumps."""
    limit = 2.0
    trajs = [line([0, 0, 1], [3, 0, 0], 2.0), line([0, 4, 1], [3, 0, 0], 2.0)]
    log = simulate_closed_loop(trajs, AllToAll(), Options(6.0, braking_accel_mps2=limit))
    t = log.t
    speed = np.linalg.norm(np.gradient(log.x_des, t, axis=0), axis=-1)
    accel = np.linalg.norm(np.gradient(np.gradient(log.x_des, t, axis=0), t, axis=0), axis=-1)
    inner = slice(2, -2)  # np.gradient's one-sided edges
    assert accel[inner].max() <= limit * 1.02
    np.testing.assert_allclose(log.xdot_des[-1], 0.0, atol=1e-12)
    assert speed[t > 1.9].max() <= 3.0 + 1e-6
    # It stops 0.4 T v0 past the goal, T = (16/9) v0 / A (longer than the jerk bound's).
    overshoot = 0.4 * (16 / 9 * 3.0 / limit) * 3.0
    np.testing.assert_allclose(log.x_des[-1, :, 0], 6.0 + overshoot, atol=1e-9)


def test_a_cold_numba_cache_is_filled_by_the_background_compilation(tmp_path):
    """`run` and `simulate` compile the loop in a second process while they plan: after it,
    a fresh process finds the mission's loop in numba's cache (here an empty NUMBA_CACHE_DIR,
    as after a fresh install)."""
    import os
    import subprocess
    import sys

    from tests.conftest import ROOT

    env = os.environ | {"NUMBA_CACHE_DIR": str(tmp_path / "numba"), "PYTHONPATH": str(ROOT)}
    mission = ROOT / "tests" / "data" / "square4.yaml"
    code = (
        "import sys; from pathlib import Path; from mission import coldstart as s; "
        "print(s._loop_is_cached()); p = s.compile_in_background(Path(sys.argv[1])); "
        "s.wait_for_compilation(p); print(p is not None and p.returncode == 0)"
    )
    run = dict(env=env, capture_output=True, text=True, cwd=ROOT, check=True)
    first = subprocess.run([sys.executable, "-c", code, str(mission)], **run)
    assert first.stdout.split() == ["False", "True"], first.stderr
    again = subprocess.run([sys.executable, "-c", code, str(mission)], **run)
    assert again.stdout.split() == ["True", "False"], again.stderr  # warm: nothing started


# Flies swap8 (SE(3) follower, range network, disturbances) for 0.1 s and prints the fleetsync
# kernels that this process compiled (numba cache misses) and those it loaded (hits).
_FLY_AND_REPORT = """
import dataclasses, gc, json, sys
from pathlib import Path
import numpy as np
from numba.core.dispatcher import Dispatcher
from fleetsync.mission.closed_loop import simulate_closed_loop
from fleetsync.mission.loader import load_mission
from fleetsync.mission.simulate import closed_loop_inputs
from fleetsync.geometry.trajectory import bezier_trajectory
m = load_mission(Path(sys.argv[1]))
lines = [bezier_trajectory(np.linspace(v.start, v.goal, 9), 8.0) for v in m.vehicles]
network, options = closed_loop_inputs(m, lines)
simulate_closed_loop(lines, network, dataclasses.replace(options, duration_s=0.1))
ours = ("following", "mission", "coordination", "planner", "verify", "geometry")
kernels = [d for d in gc.get_objects() if isinstance(d, Dispatcher)
           and d.py_func.__module__.split(".")[1:2] in [[o] for o in ours]]
print(json.dumps({
    "compiled": sorted(d.py_func.__name__ for d in kernels if d.stats.cache_misses),
    "loaded": sorted(d.py_func.__name__ for d in kernels if d.stats.cache_hits),
}))
"""


def test_the_split_compilation_leaves_only_the_loop_to_compile(tmp_path):
    """The two background parts ("step" and "callees") compile every kernel the loop calls,
    for the types a real run gives them: the run that follows compiles the loop alone (a type
    that differs would compile a callee again, on the cold start's serial path), and the next
    run compiles nothing."""
    import json
    import os
    import subprocess
    import sys

    from tests.conftest import ROOT

    env = os.environ | {"NUMBA_CACHE_DIR": str(tmp_path / "numba"), "PYTHONPATH": str(ROOT)}
    mission = str(ROOT / "examples" / "swap8.yaml")
    run = dict(env=env, capture_output=True, text=True, cwd=ROOT, check=True)
    for part in ("step", "callees"):
        code = f"import sys; from fleetsync.mission.simulate import warm_up; warm_up(sys.argv[1], {part!r})"
        subprocess.run([sys.executable, "-c", code, mission], **run)
    first = subprocess.run([sys.executable, "-c", _FLY_AND_REPORT, mission], **run)
    report = json.loads(first.stdout.splitlines()[-1])
    assert report["compiled"] == ["_run_steps"], first.stderr
    assert {"fleet_step_core", "_path_at", "links_core"} <= set(report["loaded"])
    again = subprocess.run([sys.executable, "-c", _FLY_AND_REPORT, mission], **run)
    report = json.loads(again.stdout.splitlines()[-1])
    assert report["compiled"] == [] and "_run_steps" in report["loaded"], again.stderr
