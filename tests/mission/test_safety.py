"""The safety chain: rho, and a clearance margin whose plan keeps E under Remark 6."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fleetsync.mission.certify import certify_mission
from fleetsync.mission.errors import NotCertified
from fleetsync.mission.loader import load_mission, mission_from_dict
from fleetsync.mission.pipeline import plan_mission
from fleetsync.mission.safety import (
    CHAIN_NO_BOUND,
    TrackingBound,
    close_chain,
    declared_tracking_bound,
    measured_tracking_bound,
    planning_mission,
)
from fleetsync.mission.simulate import simulate_mission
from fleetsync.mission.sweep import campaign_tracking_bound
from fleetsync.planner.plan import Plan
from tests.conftest import ROOT

SQUARE4 = ROOT / "tests" / "data" / "square4.yaml"


def mission(gamma_a: float = 0.02, margin: object = 0.0, **sections):
    """square4 with gamma_a(0) = ``gamma_a`` s: 0.02 s meets (21) (admissible 0.021), which
    the chain's guarantee needs, and still loses about half a metre to timing."""
    d = yaml.safe_load(SQUARE4.read_text())
    d["coordination"]["initial_gamma"] = {"a": gamma_a}
    d["planner"]["clearance_margin"] = margin
    d.update(sections)
    return mission_from_dict(d)


def certify(m, outcome, rho):
    return certify_mission(
        m,
        list(outcome.plan.trajectories),
        planned_separation_m=outcome.certificate.to_dict()["min_separation_lower_m"],
        rho=rho,
    )


def fly(m, outcome):
    return simulate_mission(m, list(outcome.plan.trajectories))


def measure(m, outcome):
    return campaign_tracking_bound(m, list(outcome.plan.trajectories))


def chain(m, rho=None):
    return close_chain(m, rho_option=rho, plan=plan_mission, certify=certify, measure=measure)


def test_auto_margin_guarantees_and_keeps_E_where_no_margin_does_not():
    m = mission(margin="auto")
    out = chain(m)
    assert out.closed and out.reason is None
    assert out.tracking == TrackingBound(0.0, "ideal following")
    assert out.guaranteed_m >= m.clearance
    assert out.margin_m > 0 and len(out.rounds) >= 2
    flown = fly(m, out.plan).metrics["min_separation_m"]
    assert flown >= m.clearance

    bare = chain(mission(margin=0.0))
    assert not bare.closed and bare.guaranteed_m < m.clearance
    assert "planner.clearance_margin: auto" in bare.reason
    # Remark 6 is a lower bound of what is flown, with the margin and without it
    assert flown >= out.guaranteed_m
    assert fly(m, bare.plan).metrics["min_separation_m"] >= bare.guaranteed_m


def test_a_given_margin_is_planned_and_certified():
    m = mission(margin=1.5)
    out = chain(m)
    assert out.rounds[0].margin_m == 1.5
    assert out.rounds[0].planned_separation_m >= m.clearance + 1.5
    assert out.closed


def test_a_loss_no_margin_can_pay_says_what_to_change():
    # two vehicles fly 18 m side by side in lanes 1.06 m apart, near v_d,max: the 0.09 m
    # timing loss (the reachable set's, at the speed the paths reach) needs E + margin =
    # 1.09 m, more than the lanes allow
    vehicles = [{"name": "a", "start": [-9, -0.53, 5], "goal": [9, -0.53, 5]},
                {"name": "b", "start": [-9, 0.53, 5], "goal": [9, 0.53, 5]}]  # fmt: skip
    m = mission(margin="auto", vehicles=vehicles)
    out = chain(m)
    assert not out.closed and "only 1.06 m apart" in out.reason
    assert "initial_gamma" in out.reason and "planning_limits.v_max" in out.reason
    assert out.guaranteed_m < m.clearance


def test_a_chain_outside_21_guarantees_nothing_and_the_certificate_says_what_to_change():
    # 1.5 s of initial gamma error is far outside (21): the chain used to replan on the
    # Remark 6 bound of a certificate that fails (21) and called the result guaranteed
    m = mission(gamma_a=1.5, margin="auto")
    out = chain(m)
    assert not out.closed and out.reason == CHAIN_NO_BOUND and out.rounds == ()
    assert out.guaranteed_m is None
    why = " ".join(out.certificate.document["not_certified_because"])
    assert "(21) fails" in why and "smaller initial errors" in why


def test_rho_sources_in_order_of_precedence():
    m = mission(following={"type": "se3"})
    assert declared_tracking_bound(m, None) is None  # to be measured
    assert declared_tracking_bound(m, 0.2) == TrackingBound(0.2, "--rho")
    assert declared_tracking_bound(mission(), None) == TrackingBound(0.0, "ideal following")
    assert TrackingBound(0.0, "ideal following").proved
    assert not TrackingBound(0.1, "measured").proved
    assert "not a guarantee" in TrackingBound(0.1, "measured").describe()


def test_no_certificate_no_margin():
    m = mission(margin="auto")

    def invalid(m, outcome, rho):
        cert = certify(m, outcome, rho)
        rows = tuple(replace(row, valid=False) for row in cert.certificate.rows)
        return replace(cert, certificate=replace(cert.certificate, rows=rows))

    out = close_chain(m, rho_option=None, plan=plan_mission, certify=invalid)
    assert not out.closed and "no coordination certificate is valid" in out.reason


def test_an_infeasible_first_plan_is_the_planners_message():
    planner = {"final_time": {"type": "fixed", "value": 0.5}, "clearance_margin": "auto"}
    m = mission(margin="auto", planner=planner)  # 17 m in 0.5 s at v_d,max = 5 m/s
    with pytest.raises(NotCertified, match="infeasible"):
        chain(m)


@given(arrays(float, st.tuples(st.integers(1, 20), st.integers(1, 6)), elements=st.floats(0, 50)))
def test_measured_rho_bounds_every_vehicle_and_every_pair(e):
    rho = measured_tracking_bound(e)
    assert rho >= e.max() - 1e-12
    if e.shape[1] >= 2:
        # the following loss of Remark 6: ||e_i|| + ||e_j|| <= sqrt(2) rho for every pair
        pair = e[:, 0] + e[:, 1]
        assert np.all(pair <= np.sqrt(2) * rho * (1 + 1e-12) + 1e-12)


def test_measured_rho_refuses_what_is_not_a_log():
    for bad in ([], [[np.nan]], [[-1.0]], [1.0, 2.0]):
        with pytest.raises(ValueError):
            measured_tracking_bound(bad)


def _disturbed(tmp_path, epsilon=0.3, **following):
    """square4 with SE(3) following under random disturbances: rho must be flown for."""
    d = yaml.safe_load(SQUARE4.read_text())
    d["following"] = {
        "type": "se3",
        "disturbances": {"thrust": {"kind": "random", "bound": 0.3}, "seed": 3},
        "tracking_scenario": {"epsilon": epsilon, "confidence": 0.9},
        **following,
    }
    d["simulation"] = {"step_s": 0.002, "duration_s": 6.0}
    d["planner"]["clearance_margin"] = 0.2
    path = tmp_path / "disturbed.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


def test_rho_of_a_random_model_is_a_scenario_bound_that_holds_the_flight(cli, tmp_path):
    """No declared bound and random disturbances: rho is the largest error of N independent
    flights (N from epsilon and the confidence), stated so, and the flight is held to it."""
    from fleetsync.mission.sweep import fly_campaign
    from fleetsync.verify.scenario import scenario_size

    path = _disturbed(tmp_path)
    result = cli("run", path, "-o", tmp_path / "run")
    assert result.exit_code in (0, 3), result.stderr
    cert = json.loads((tmp_path / "run" / "certificate.json").read_text())
    flights = scenario_size(0.3, 0.9)
    assert cert["rho_source"] == "scenario"
    assert f"({flights} independent flights)" in cert["rho_statement"]
    assert "at confidence 90 %" in cert["rho_statement"] and "rho" in result.stdout
    # the bound is the largest error of exactly those flights, recomputed independently
    m = load_mission(path)
    planned = Plan.from_dict(json.loads((tmp_path / "run" / "plan.json").read_text()))
    rows = fly_campaign(m, list(planned.trajectories), flights)
    assert cert["rho"] == max(r["rho_m"] for r in rows)
    # and the flight the verdict judges is held to that rho
    checks = {c["key"]: c for c in json.loads((tmp_path / "run" / "metrics.json").read_text())
              ["flight_verdict"]["checks"]}  # fmt: skip
    assert checks["position_error"]["limit"] == cert["rho"]


def test_a_deterministic_model_is_flown_once(tmp_path):
    from fleetsync.mission.sweep import campaign_tracking_bound

    d = yaml.safe_load(SQUARE4.read_text())
    d["following"] = {"type": "se3"}
    d["simulation"] = {"step_s": 0.002, "duration_s": 6.0}
    m = mission_from_dict(d)
    outcome = plan_mission(m)
    bound = campaign_tracking_bound(m, list(outcome.plan.trajectories))
    flown = simulate_mission(m, list(outcome.plan.trajectories))
    assert bound.source == "deterministic" and bound.scenario is None
    assert bound.rho_m == measured_tracking_bound(flown.log.e_x_norm)
    assert "nothing random" in bound.describe()


def test_a_rho_measured_on_one_flight_certifies_nothing():
    m = mission(gamma_a=0.0)
    outcome = plan_mission(m)
    trajectories = list(outcome.plan.trajectories)
    planned = outcome.planned_separation_m
    declared = certify_mission(m, trajectories, planned_separation_m=planned, rho=1e-4,
                               rho_source="declared")  # fmt: skip
    assert declared.certificate.certified
    measured = certify_mission(m, trajectories, planned_separation_m=planned, rho=1e-4,
                               rho_source="measured")  # fmt: skip
    assert not measured.certificate.certified
    assert "not a guarantee" in measured.certificate.not_certified_because[0]


def test_plan_under_auto_that_cannot_close_the_chain_exits_3(cli, tmp_path):
    """`plan` with clearance_margin: auto wrote its plan at "E + 0 m" and exited 0 although
    the chain guaranteed nothing: the plan is written, and the command says why it is not
    the plan auto promises."""
    path = tmp_path / "far-off.yaml"
    path.write_text(yaml.safe_dump(mission(gamma_a=0.5, margin="auto").model_dump(mode="json")))
    result = cli("plan", path, "-o", tmp_path / "run")
    assert result.exit_code == 3, result.stderr
    assert "safety chain does not close" in result.stderr and "(21)" in result.stderr
    assert (tmp_path / "run" / "plan.json").exists()


def test_a_vehicle_behind_a_moving_start_is_not_certified():
    """gamma_i(0) < 0 on a path that starts at speed: the reference holds the start at rest
    until gamma reaches 0, then steps to the path's speed, outside (6)-(7); the same offsets
    shifted to gamma_i(0) >= 0 (the same coordination errors) are certified."""
    shifted = mission(gamma_a=0.001)
    outcome = plan_mission(shifted)
    planned = outcome.planned_separation_m
    paths = list(outcome.plan.trajectories)
    ok = certify_mission(shifted, paths, planned_separation_m=planned, rho=0.0)
    assert ok.certificate.certified, ok.certificate.not_certified_because
    behind = mission(gamma_a=-0.001)
    refused = certify_mission(behind, paths, planned_separation_m=planned, rho=0.0)
    assert not refused.certificate.certified
    (why,) = refused.certificate.not_certified_because
    assert why.startswith("a (gamma(0) = -0.001 s,") and "coordination.initial_gamma" in why


@pytest.mark.parametrize("loss_fraction", [0.005, 0.01, 0.019])
def test_the_chain_closes_at_E_exactly_not_near_it(loss_fraction):
    """A round whose guarantee falls short of E by 0.5-1.9 % of E is not closed: auto plans
    another round with a margin, and a fixed margin reports the shortfall (a chain that
    closed at 0.98 E would print a guarantee below E as kept)."""
    from types import SimpleNamespace

    from fleetsync.mission.certfile import CertificateRow, RowSeparation

    m = mission(margin="auto")
    clearance = m.clearance
    loss = loss_fraction * clearance
    planned_at: list[float] = []

    starts: list[object] = []

    def plan(pm, start=None):  # the planner meets E + margin exactly, where clearance binds
        planned_at.append(pm.clearance)
        starts.append(start)
        return SimpleNamespace(planned_separation_m=pm.clearance)

    def certify_round(_m, outcome, _rho):
        kept = outcome.planned_separation_m - loss
        row = CertificateRow("SDP full", True, 1.0, 1.0, 0.1, "", "", True, admissible_error=0.1,
                             meets_21=True, separation=RowSeparation(kept, None, loss, 0.0))  # fmt: skip
        return SimpleNamespace(certificate=SimpleNamespace(rows=[row], lossy=None))

    out = close_chain(m, rho_option=0.0, plan=plan, certify=certify_round)
    first = out.rounds[0]
    assert first.guaranteed_m == pytest.approx(clearance - loss) and first.margin_m == 0.0
    assert len(out.rounds) >= 2 and out.closed
    assert out.rounds[-1].guaranteed_m >= clearance
    assert planned_at[-1] >= clearance + loss  # the margin pays the whole loss
    # every round after the first starts from the plan of the round before it
    assert starts[0] is None and all(s is not None for s in starts[1:])
    assert [s.planned_separation_m for s in starts[1:]] == planned_at[:-1]

    fixed = close_chain(mission(margin=0.0), rho_option=0.0, plan=plan, certify=certify_round)
    assert not fixed.closed and len(fixed.rounds) == 1
    assert f"is below E = {clearance:g} m" in fixed.reason


@pytest.mark.parametrize(("probe_rho", "campaigns"), [(0.3, 1), (0.05, 2)])
def test_a_probe_places_the_first_margin_and_the_guarantee_still_rests_on_the_campaign(
    probe_rho, campaigns
):
    """A probe that estimates rho well saves the campaign on the plan at E (one campaign,
    closed); one that underestimates only costs a round: every round's guarantee is the
    campaign's, and the chain closes on it."""
    from types import SimpleNamespace

    from fleetsync.mission.certfile import CertificateRow, RowSeparation

    m = mission(margin="auto", following={"type": "se3"})  # rho is flown for
    rho = 0.2  # what the campaign finds; the loss is 2 rho (timing and following)
    flown: list[float] = []

    planned: list[float] = []

    def plan(pm, start=None):
        planned.append(pm.clearance)
        return SimpleNamespace(planned_separation_m=pm.clearance)

    def certify_round(_m, outcome, r):
        kept = outcome.planned_separation_m - 2 * r
        row = CertificateRow("SDP full", True, 1.0, 1.0, 0.1, "", "", True, admissible_error=1.0,
                             meets_21=True, separation=RowSeparation(kept, None, r, r))  # fmt: skip
        return SimpleNamespace(certificate=SimpleNamespace(rows=[row], lossy=None))

    def measure(_m, outcome):
        flown.append(outcome.planned_separation_m)
        return TrackingBound(rho, "scenario")

    out = close_chain(m, rho_option=None, plan=plan, certify=certify_round, measure=measure,
                      probe=lambda _m, _o: TrackingBound(probe_rho, "measured"))  # fmt: skip
    assert out.closed and out.tracking.source == "scenario"
    assert len(flown) == campaigns and len(out.rounds) == campaigns
    assert out.rounds[-1].guaranteed_m >= m.clearance
    assert out.rounds[-1].loss_m == pytest.approx(2 * rho)  # the campaign's rho, not the probe's
    # the plan at E that the probe was certified on is planned once: a first round at
    # margin 0 takes it as it is
    assert planned.count(m.clearance) == 1
    if campaigns == 1:
        assert flown[0] > m.clearance  # the one campaign flew the plan with the margin


def test_a_plan_starts_from_the_last_one_only_where_it_fits():
    """plan_mission's start: the last plan's points and t* where it plans these vehicles in
    one piece of the mission's degree; never given paths or another fleet's plan."""
    from types import SimpleNamespace

    from fleetsync.mission.pipeline import start_guess
    from fleetsync.mission.translate import planning_problem

    m = mission()
    outcome = plan_mission(m)
    problem = planning_problem(planning_mission(m, 0.2))
    points, t_star = start_guess(problem, outcome)
    assert points.shape == (len(m.vehicles), problem.degree + 1, 3)
    assert t_star == pytest.approx(outcome.plan.trajectories[0].duration)
    widened = plan_mission(planning_mission(m, 0.2), start=outcome)
    assert widened.planned_separation_m >= m.clearance + 0.2 - 1e-9
    assert start_guess(problem, replace(outcome, given=True)) is None
    others = SimpleNamespace(plan=SimpleNamespace(names=("x",) * len(m.vehicles),
                             trajectories=outcome.plan.trajectories), given=False)  # fmt: skip
    assert start_guess(problem, others) is None
    assert start_guess(replace(problem, degree=problem.degree + 1), outcome) is None
