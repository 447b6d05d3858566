"""The paper's Section V on swap8 with the planner's trajectories (V-A, V-B, a cut network)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fleetsync.coordination.qos import mu_hat
from fleetsync.mission.loader import mission_from_dict
from fleetsync.mission.simulate import simulate_mission


def test_plan_is_certified(swap8_plan, swap8):
    cert = swap8_plan.certificate
    assert cert.feasible
    assert cert.tightness >= 1.0
    # the certified interval contains the dense-sampled truth
    t_star = swap8.planner.final_time.value
    t = np.linspace(0, t_star, 4001)
    x = swap8_plan.plan.evaluate(t)
    iu, ju = np.triu_indices(8, 1)
    dense = np.linalg.norm(x[iu] - x[ju], axis=-1).min()
    best = cert.min_separation
    assert best.lower - 1e-9 <= dense <= best.upper + 1e-6
    assert dense >= swap8.clearance
    speed = np.linalg.norm(swap8_plan.plan.evaluate(t, derivative=1), axis=-1)
    assert speed.max() <= 10.0 and speed.min() >= 0.5
    assert np.allclose(swap8_plan.plan.t_final, t_star)
    assert np.allclose(x[..., 2], 10.0)  # constant equal height: the geofence pins z


@pytest.fixture(scope="module")
def v_a(swap8, swap8_plan):
    return simulate_mission(
        swap8, list(swap8_plan.plan.trajectories), network_type="all_to_all", follower="ideal"
    )


@pytest.fixture(scope="module")
def v_b(swap8, swap8_plan):
    return simulate_mission(
        swap8, list(swap8_plan.plan.trajectories), network_type="range", follower="ideal"
    )


def test_v_a_all_to_all_coordinates_in_about_2_s(v_a):
    m = v_a.metrics
    assert m["coordinated"]
    assert 1.5 <= m["coordination_time_s"] <= 3.0
    # simultaneous arrival: all vehicles reach their goals within a few milliseconds
    assert m["arrival_spread_s"] < 0.05


def test_v_b_range_coordinates_later_than_v_a_with_mid_mission_qos(v_a, v_b, swap8):
    m = v_b.metrics
    assert m["coordinated"]
    # the paper reads ~4 s off Fig. 6 (the issue accepts 3-5.5 s), and range-limited links
    # coordinate more slowly than all-to-all ones
    assert 3.0 <= m["coordination_time_s"] <= 5.5
    assert m["coordination_time_s"] > v_a.metrics["coordination_time_s"]
    log = v_b.log
    mu = mu_hat(log.t, log.adjacency, swap8.network.qos_window_s)
    valid = np.isfinite(mu)
    t = log.t[valid]
    mu = mu[valid]
    peak = t[np.argmax(mu)]
    assert 2.0 <= peak <= 6.5  # vehicles near the centre, all close to each other
    start = mu[t < 2.0].mean()
    end = mu[(t > 7.0) & (t < 8.8)].mean()
    assert mu.max() > 1.5 * max(start, end)


def test_cut_network_never_coordinates(swap8, swap8_plan):
    doc = swap8.model_dump(mode="json")
    doc["network"] = {"type": "schedule", "schedule": [{"t_start": 0.0, "t_end": 1.0, "edges": []}]}
    doc["following"]["type"] = "ideal"
    cut = mission_from_dict(doc)
    out = simulate_mission(cut, list(swap8_plan.plan.trajectories))
    assert out.metrics["coordinated"] is False
    assert out.metrics["coordination_time_s"] is None
    assert out.metrics["all_finite"]


@pytest.fixture(scope="module")
def fixed_trajectories():
    """A fixed reference plan of swap8 (tests/data/swap8_plan.json, certified minimum
    separation 1.247 m, closest pair uav2-uav3), so that the coordination behaviour is
    tested apart from how the planner evolves: which pair comes closest depends on the plan."""
    from fleetsync.planner import Plan
    from tests.conftest import ROOT

    doc = json.loads((ROOT / "tests" / "data" / "swap8_plan.json").read_text())
    return list(Plan.from_dict(doc).trajectories)


@pytest.fixture(scope="module")
def v_c(swap8, fixed_trajectories):
    return simulate_mission(swap8, fixed_trajectories, use_alpha=True)


def test_v_c_se3_error_converges_and_alpha_keeps_vehicles_apart(swap8, fixed_trajectories, v_c):
    """Figs. 8-9: SE(3) following, disturbances, vehicles displaced from their references."""
    with_alpha = v_c
    without = simulate_mission(swap8, fixed_trajectories, use_alpha=False)
    m = with_alpha.metrics
    assert m["follower"] == "se3" and m["all_finite"]
    # ||x_TC|| converges to a neighbourhood of zero and stays bounded (Fig. 8, green)
    x_tc = with_alpha.log.x_tc_norm
    assert m["final_x_tc_norm"] < 0.05 * m["max_x_tc_norm"]
    assert np.all(x_tc[with_alpha.log.t > 6.0] < 0.1)
    # the path-following error is really there: the displaced vehicle starts metres off
    assert with_alpha.log.e_x_norm[0].max() > 5.0
    # alpha makes the fleet wait for the vehicle that lags: more separation (Fig. 9)
    assert m["min_separation_m"] > without.metrics["min_separation_m"] + 0.05


def test_v_c_vehicles_brake_after_arrival_instead_of_flipping(swap8, v_c):
    """The goal velocity is ~5 m/s: the reference brakes within a_d,max (mission.braking), so
    the quadrotors stay upright and at height after arrival (a step to rest flipped four of
    them past 105 deg)."""
    log, m = v_c.log, v_c.metrics
    after = log.t > max(m["arrival_times_s"])
    assert after.sum() > 100
    tilt = np.degrees(np.arccos(np.clip(log.R[after, :, 2, 2], -1.0, 1.0)))
    assert tilt.max() < 45.0
    assert np.abs(log.x[after, :, 2] - 10.0).max() < 0.5
    accel = np.linalg.norm(
        np.gradient(np.gradient(log.x_des, log.t, axis=0), log.t, axis=0), axis=-1
    )
    a_d = swap8.vehicles[0].planning_limits.a_max
    assert accel[after][1:-2].max() <= 1.2 * a_d
    np.testing.assert_allclose(log.xdot_des[-1], 0.0, atol=1e-9)  # at rest when the run ends


def test_example_is_the_benchmarked_swap8(swap8):
    """bench/plan.py's swap8 (planner.scenarios) is the problem examples/swap8.yaml states."""
    from fleetsync.mission.translate import planning_problem
    from fleetsync.planner.scenarios import swap8_problem

    mine, ref = planning_problem(swap8), swap8_problem()
    assert mine.names == ref.names and mine.degree == ref.degree
    assert mine.objective == ref.objective and mine.t_final == ref.t_final
    assert mine.clearance == ref.clearance
    for field in ("starts", "goals", "v_min", "v_max", "a_max"):
        np.testing.assert_array_equal(
            np.broadcast_to(getattr(mine, field), getattr(ref, field).shape), getattr(ref, field)
        )
    for a, b in zip(mine.geofence, ref.geofence, strict=True):
        np.testing.assert_array_equal(a, b)


def test_paper_command_writes_section_v_beside_the_paper(tmp_path, cli, monkeypatch):
    # from a folder of the user's: the paper's mission comes with the package
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "paper"
    r = cli("paper", "-o", out)
    assert r.exit_code == 0, r.stderr
    figures = {p.name for p in (out / "figures").iterdir()}
    assert {f"fig{k}" for k in range(3, 10)} == {name.split("_")[0] for name in figures}
    runs = json.loads((out / "paper_metrics.json").read_text())
    assert set(runs) == {"V-A", "V-B", "V-C", "V-C no alpha"}
    # the paper's fleet arrives at ~8.8 s (Section V); V-B coordinates later than V-A
    assert max(runs["V-A"]["arrival_times_s"]) == pytest.approx(8.8, abs=0.1)
    assert runs["V-B"]["coordination_time_s"] > runs["V-A"]["coordination_time_s"]
    table = (out / "paper.md").read_text()
    assert "| coordination time, V-B [s] | ~4 |" in table
    assert f"{runs['V-B']['coordination_time_s']:.2f}" in table


def test_paper_notes_say_why_the_separations_differ_from_the_paper(tmp_path, cli):
    # "ideal >= E" and Fig. 9's "with alpha > without" do not hold on our plan: the note of
    # that row gives the reason with the run's own numbers, not a fixed text
    out = tmp_path / "paper"
    r = cli("paper", "-o", out)
    assert r.exit_code == 0, r.stderr
    runs = json.loads((out / "paper_metrics.json").read_text())
    row = next(
        line for line in (out / "paper.md").read_text().splitlines() if "min separation" in line
    )
    note = row.strip("|").split(" | ")[-1]
    ideal, alpha, no_alpha = (runs[c] for c in ("V-B", "V-C", "V-C no alpha"))
    # the ideal flight below E: the plan certified at E itself, timing errors at the closest pass
    assert ideal["min_separation_m"] < ideal["clearance_m"]
    assert f"ideal {ideal['min_separation_m']:.3f} m < E = {ideal['clearance_m']:g} m" in note
    assert "certified at E itself" in note
    assert f"t = {ideal['min_separation_time_s']:.2f} s" in note
    # alpha: what it changes (coordination time, the references' separation), both cases named
    assert alpha["min_separation_m"] < no_alpha["min_separation_m"]
    assert "alpha does not help here" in note
    ct = f"coordinates at {alpha['coordination_time_s']:.2f} s against "
    assert ct + f"{no_alpha['coordination_time_s']:.2f} s" in note
    refs = (
        f"{alpha['min_separation_desired_m']:.3f} m against "
        f"{no_alpha['min_separation_desired_m']:.3f} m"
    )
    assert refs in note
    # the vehicles alpha acts on: those that start behind their references (Section V-C)
    assert "uav3 7.07 m" in note and "uav8 3.61 m" in note
