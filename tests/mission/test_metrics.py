"""Run metrics on synthetic arrays whose answers are known by construction."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.coordination.graphs import q_matrix
from fleetsync.mission.metrics import (
    FleetLimits,
    RunSamples,
    coordination_time,
    simulation_metrics,
    x_tc_norm,
)


def _run(t, gamma, gamma_dot=None, x=None, names=None, offsets=None, **kw):
    k, n = gamma.shape
    gamma_dot = np.ones((k, n)) if gamma_dot is None else gamma_dot
    if x is None:  # vehicles parked far apart on a line
        x = np.zeros((k, n, 3))
        x[:, :, 0] = 10.0 * np.arange(n)
    args = dict(
        t=t,
        gamma=gamma,
        gamma_dot=gamma_dot,
        gamma_ddot=np.zeros((k, n)),
        x=x,
        x_des=x,
        xdot_d=np.zeros((k, n, 3)),
        xddot_d=np.zeros((k, n, 3)),
        names=names or [f"uav{i + 1}" for i in range(n)],
        clearance_m=1.0,
        v_max=np.full(n, 5.0),
        a_max=np.full(n, 5.0),
        t_final_nominal=np.full(n, 1e6),
        offsets=offsets,
    )
    args.update(kw)
    limits = {
        key: args.pop(key) for key in ("names", "clearance_m", "v_max", "a_max", "t_final_nominal")
    }
    return simulation_metrics(RunSamples(**args), FleetLimits(**limits))


@settings(max_examples=30, deadline=None)
@given(rate=st.floats(0.3, 5.0), dt=st.sampled_from([0.001, 0.01, 0.05]), n=st.integers(2, 6))
def test_exponential_spread_coordinates_at_log100_over_rate(rate: float, dt: float, n: int) -> None:
    t = np.arange(0.0, 12.0 / rate, dt)
    c = np.linspace(-1.0, 2.0, n)
    gamma = t[:, None] + c[None] * np.exp(-rate * t)[:, None]
    m = _run(t, gamma)
    expected = np.log(100.0) / rate
    assert m["coordinated"] is True
    assert expected <= m["coordination_time_s"] <= expected + dt + 1e-12
    assert m["initial_gamma_spread_s"] == pytest.approx(3.0)
    assert m["max_gamma_spread_final"] == pytest.approx(3.0 * np.exp(-rate * t[-1]))


def test_never_coordinating_fleet() -> None:
    # the network cut for good: every gamma runs at rate 1, the initial spread never shrinks
    t = np.linspace(0.0, 10.0, 1001)
    gamma = t[:, None] + np.array([2.0, 0.0, 3.0, 1.5])[None]
    m = _run(t, gamma)
    assert m["coordinated"] is False
    assert m["coordination_time_s"] is None
    assert m["max_gamma_spread_final"] == pytest.approx(3.0)
    json.dumps(m, allow_nan=False)  # the report can be written as strict JSON


def test_coordination_must_last_to_the_end() -> None:
    # below 1 % at t ~ 1.5 s, kicked out by an offset switch at t = 3 s, back below later
    t = np.arange(0.0, 10.0, 0.01)
    spread = np.where(t < 3.0, np.exp(-3.0 * t), np.exp(-3.0 * (t - 3.0)))
    time, threshold = coordination_time(t, spread)
    assert threshold == pytest.approx(0.01)
    assert time == pytest.approx(3.0 + np.log(100.0) / 3.0, abs=0.01 + 1e-12)
    # offsets: gamma_i - o_i coordinated from the start
    offsets = np.tile([0.0, 0.5, 1.0], (t.size, 1))
    gamma = t[:, None] + offsets
    m = _run(t, gamma, offsets=offsets)
    assert m["coordinated"] and m["coordination_time_s"] == 0.0


def test_arrival_times_and_spread() -> None:
    t = np.arange(0.0, 12.0, 0.1)
    rates = np.array([1.0, 1.1, 0.9])
    g0 = np.array([0.5, 0.0, 0.0])
    gamma = g0 + t[:, None] * rates
    durations = np.array([8.8, 8.8, 20.0])
    m = _run(t, gamma, t_final_nominal=durations)
    arr = m["arrival_times_s"]
    assert arr[0] == pytest.approx((8.8 - 0.5) / 1.0, abs=1e-9)
    assert arr[1] == pytest.approx(8.8 / 1.1, abs=1e-9)
    assert arr[2] is None  # never reaches the end of its 20 s path
    assert m["arrival_spread_s"] is None
    m2 = _run(t, gamma[:, :2], t_final_nominal=durations[:2])
    assert m2["arrival_spread_s"] == pytest.approx(8.3 - 8.0, abs=1e-9)
    assert m2["arrival_schedule_error_s"] == pytest.approx(0.3, abs=1e-9)


def test_min_separation_of_two_crossing_vehicles() -> None:
    v = 2.0
    t = np.linspace(0.0, 5.0, 501)  # contains t = 2.5 s, the closest approach
    x = np.zeros((t.size, 3, 3))
    x[:, 0] = np.stack([v * t - 5.0, np.ones_like(t), np.zeros_like(t)], axis=1)
    x[:, 1] = np.stack([5.0 - v * t, -np.ones_like(t), np.zeros_like(t)], axis=1)
    x[:, 2] = [100.0, 100.0, 0.0]
    gamma = np.tile(t[:, None], (1, 3))
    m = _run(t, gamma, x=x, names=["a", "b", "c"], clearance_m=2.5)
    assert m["min_separation_m"] == pytest.approx(2.0, abs=1e-12)
    assert m["min_separation_time_s"] == pytest.approx(2.5, abs=1e-12)
    assert m["min_separation_pair"] == ["a", "b"]
    assert m["separation_ok"] is False
    assert _run(t, gamma, x=x, clearance_m=1.5)["separation_ok"] is True
    bad = x.copy()
    bad[-1, 0] = np.nan  # a diverged run must not be reported as separated
    m_nan = _run(t, gamma, x=bad, clearance_m=1.5)
    assert m_nan["separation_ok"] is False and m_nan["all_finite"] is False


def test_peak_commanded_motion_against_limits() -> None:
    # vehicle 0 on a circle of radius 2 m at 3 rad/s: speed 6 m/s, acceleration 18 m/s^2
    t = np.linspace(0.0, 2.0, 2001)
    x = np.zeros((t.size, 2, 3))
    x[:, 0, 0], x[:, 0, 1] = 2 * np.cos(3 * t), 2 * np.sin(3 * t)
    x[:, 1, 0] = 50.0 + 0.5 * t**2  # vehicle 1: constant acceleration 1 m/s^2 from rest
    gamma = np.tile(t[:, None], (1, 2))
    vmax, amax = np.array([5.0, 5.0]), np.array([20.0, 0.5])
    m = _run(t, gamma, x=x, xdot_d=None, xddot_d=None, v_max=vmax, a_max=amax)
    assert m["commanded_from_finite_differences"] is True
    assert m["peak_commanded_speed_mps"][0] == pytest.approx(6.0, rel=1e-4)
    assert m["peak_commanded_speed_mps"][1] == pytest.approx(2.0, rel=1e-4)
    assert m["peak_commanded_accel_mps2"][0] == pytest.approx(18.0, rel=1e-3)
    assert m["peak_commanded_accel_mps2"][1] == pytest.approx(1.0, rel=1e-3)
    assert m["speed_ratio"][0] == pytest.approx(6.0 / 5.0, rel=1e-4)
    assert m["speed_limit_violations"] == ["uav1"]
    assert m["accel_limit_violations"] == ["uav2"]
    assert not m["speed_limit_ok"] and not m["accel_limit_ok"]
    # given analytic commands are used as they are
    xdot = np.zeros_like(x)
    xdot[:, 0, 0], xdot[:, 0, 1] = -6 * np.sin(3 * t), 6 * np.cos(3 * t)
    exact = _run(t, gamma, x=x, xdot_d=xdot, v_max=np.array([7.0, 7.0]))
    assert exact["peak_commanded_speed_mps"] == pytest.approx([6.0, 0.0], abs=1e-12)
    assert exact["speed_limit_ok"] and not exact["commanded_from_finite_differences"]


@settings(max_examples=30, deadline=None)
@given(n=st.integers(2, 7), seed=st.integers(0, 2**32 - 1))
def test_x_tc_norm_matches_its_definition(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    gamma, gamma_dot, offsets = rng.normal(size=(3, 20, n))
    got = x_tc_norm(gamma, gamma_dot, offsets)
    q = q_matrix(n)
    want = [
        np.linalg.norm(np.concatenate([q @ (g - o), gd - 1.0]))
        for g, gd, o in zip(gamma, gamma_dot, offsets, strict=True)
    ]
    np.testing.assert_allclose(got, want, rtol=1e-12)
    # xi vanishes exactly on consensus (gamma_i - o_i all equal), whatever the common value
    shifted = offsets + rng.normal(size=(20, 1))
    np.testing.assert_allclose(x_tc_norm(shifted, np.ones((20, n)), offsets), 0.0, atol=1e-12)


def test_x_tc_norm_in_metrics() -> None:
    t = np.linspace(0.0, 1.0, 11)
    gamma = np.stack([t + 1.0, t], axis=1)
    m = _run(t, gamma)
    # n = 2: xi = (gamma_1 - gamma_2) / sqrt(2), z = 0
    assert m["max_x_tc_norm"] == pytest.approx(1 / np.sqrt(2))
    assert m["final_x_tc_norm"] == pytest.approx(1 / np.sqrt(2))
    m_off = _run(t, gamma, offsets=np.tile([1.0, 0.0], (t.size, 1)))
    assert m_off["final_x_tc_norm"] == pytest.approx(0.0, abs=1e-12)


def test_bad_input_raises() -> None:
    t = np.linspace(0.0, 1.0, 5)
    gamma = np.zeros((5, 2))
    with pytest.raises(ValueError, match="gamma_dot"):
        _run(t, gamma, gamma_dot=np.ones((4, 2)))
    with pytest.raises(ValueError, match="names"):
        _run(t, gamma, names=["only-one"])
    with pytest.raises(ValueError, match="v_max"):
        _run(t, gamma, v_max=np.array([1.0, -1.0]))
    with pytest.raises(ValueError, match="t_final_nominal"):
        _run(t, gamma, t_final_nominal=np.ones(3))
    with pytest.raises(ValueError, match="clearance_m"):
        _run(t, gamma, clearance_m=-1.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        _run(t[::-1], gamma)
    with pytest.raises(ValueError, match="x must have shape"):
        _run(t, gamma, x=np.zeros((5, 2, 2)))


def test_a_fleet_inside_the_band_is_already_coordinated() -> None:
    """Spread of at most 1.3 ms over 11 s: below 0.01 E / v_max = 3.5 ms throughout, so the
    fleet is already coordinated (0 s), not coordinated at 10.8 s by 1 % of its own jitter."""
    t = np.arange(0.0, 11.0, 0.01)
    jitter = 1.3e-3 * np.sin(np.outer(t, [1.0, 2.3, 3.7]) * 7.0) / 2
    gamma = t[:, None] + jitter
    m = _run(t, gamma, clearance_m=0.35, v_max=np.full(3, 1.0))
    assert m["already_coordinated"] is True and m["coordinated"] is True
    assert m["coordination_time_s"] == 0.0
    assert m["coordination_threshold_s"] == pytest.approx(0.01 * 0.35 / 1.0)
    # the band is set by E and v_max: for a fleet 100 times faster the jitter matters
    fast = _run(t, gamma, clearance_m=0.35, v_max=np.full(3, 100.0))
    assert fast["already_coordinated"] is False
    assert fast["coordination_time_s"] is None or fast["coordination_time_s"] > 5.0


def test_report_tables_render_every_cell(tmp_path) -> None:
    """report.md parsed by a Markdown parser (markdown-it-py): every row has as many cells as
    its header, and ||x_TC|| stays one cell with its value beside it."""
    from markdown_it import MarkdownIt

    from fleetsync.mission.loader import load_mission
    from fleetsync.mission.pipeline import plan_mission
    from fleetsync.mission.report import mission_report
    from fleetsync.mission.simulate import simulate_mission
    from tests.conftest import ROOT

    m = load_mission(ROOT / "tests" / "data" / "square4.yaml")
    outcome = plan_mission(m)
    sim = simulate_mission(m, list(outcome.plan.trajectories))
    text = mission_report(m, plan_doc=None, metrics=sim.metrics)
    tokens = MarkdownIt("commonmark").enable("table").parse(text)
    tables: list[list[list[str]]] = []
    for i, tok in enumerate(tokens):
        if tok.type == "table_open":
            tables.append([])
        elif tok.type == "tr_open":
            tables[-1].append([])
        elif tok.type == "inline" and tokens[i - 1].type in ("th_open", "td_open"):
            # the cell's text as rendered: escapes resolved
            tables[-1][-1].append("".join(c.content for c in tok.children or ()))
    assert len(tables) >= 2  # metrics and flight verdict
    for table in tables:
        width = len(table[0])
        assert all(len(row) == width for row in table), table
    cells = {row[0]: row[1:] for table in tables for row in table}
    assert "max \\|\\|x_TC\\|\\|" in text
    assert float(cells["max ||x_TC||"][0]) == pytest.approx(sim.metrics["max_x_tc_norm"], rel=1e-3)
    assert cells["minimum separation [m]"][0] != ""
