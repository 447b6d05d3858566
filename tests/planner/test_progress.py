"""The planner's progress lines: what a user watching a long plan reads."""

from __future__ import annotations

import dataclasses

from fleetsync.planner import plan
from fleetsync.planner.scenarios import circle_antipodal_problem


def test_capped_early_rounds_read_as_progress_not_as_failures():
    problem = circle_antipodal_problem(8, planar=False)
    problem = dataclasses.replace(
        problem, settings=dataclasses.replace(problem.settings, round_iter_cap=3)
    )
    lines: list[str] = []
    plan(problem, progress=lines.append)
    rounds = [line for line in lines if "IPOPT iteration" not in line]  # one line per round
    assert any("capped early round, continuing" in line for line in rounds)
    assert not any("Maximum_Iterations_Exceeded" in line for line in lines)
    assert rounds[-1].startswith(f"round {len(rounds)}: Solve_Succeeded")


def test_a_round_reports_its_iterations_as_it_goes_and_the_plan_does_not_change(monkeypatch):
    """A round of a hard mission can run IPOPT for minutes: its iterations are reported
    (here every one: no throttle), numbered as IPOPT does, ending at the count the round's
    own line gives; listening changes nothing in the plan."""
    import re

    import numpy as np

    import fleetsync.planner.solve

    problem = circle_antipodal_problem(8, planar=False)
    quiet = plan(problem)
    monkeypatch.setattr(fleetsync.planner.solve, "ITERATION_REPORT_S", 0.0)
    lines: list[str] = []
    loud = plan(problem, progress=lines.append)
    for a, b in zip(quiet.trajectories, loud.trajectories, strict=True):
        np.testing.assert_array_equal(a.control_points, b.control_points)
    seen: dict[int, list[int]] = {}
    for line in lines:
        report = re.match(
            r"round (\d+): IPOPT iteration (\d+) \(\d+ s\), constraint violation", line
        )
        if report:
            seen.setdefault(int(report[1]), []).append(int(report[2]))
            continue
        if re.match(r"round \d+: IPOPT still in iteration \d+ \(\d+ s\)", line):
            continue  # the heartbeat inside a long iteration (here: no throttle)
        summary = re.match(r"round (\d+): .*?(\d+) iterations", line)
        assert summary, line
        r, count = int(summary[1]), int(summary[2])
        # numbered from 0 and consecutive; the watcher counts IPOPT's callbacks, and one round
        # of this mission (round 11, since its stops are planned) called back once more than
        # IPOPT's iter_count of 77
        assert seen[r] in (list(range(count + 1)), list(range(count + 2)))


def test_a_long_round_reports_at_least_every_report_interval_even_inside_one_iteration():
    """One IPOPT iteration of a round can take seconds (3-5 s once the trust radius grew to
    16 m): the heartbeat reports inside it, so no stretch of a round is silent for more
    than the report interval. A patched clock: no wall-clock assertion."""
    import casadi as ca
    import numpy as np

    from fleetsync.planner.ipopt_progress import IterationWatch
    from fleetsync.planner.solve import ITERATION_REPORT_S

    now = [100.0]
    told: list[tuple[str, float, int]] = []
    lb, ub = np.zeros(2), np.ones(2)
    watch = IterationWatch(
        3, 2, lb, ub,
        lambda k, s, v: told.append(("iteration", now[0], k)),
        ITERATION_REPORT_S,
        stalled=lambda k, s, v: told.append(("still", now[0], k)),
        clock=lambda: now[0],
    )  # fmt: skip
    outputs = {name: 1 for name in ca.nlpsol_out()}
    outputs.update(x=3, lam_x=3, g=2, lam_g=2, f=1, lam_p=0)
    arg = [ca.DM.zeros(outputs.get(name, 0), 1) for name in ca.nlpsol_out()]
    # 40 s of a round in steps of 0.05 s: an iteration every 0.3 s for 3 s, then one of
    # 30 s, then three more; the heartbeat thread calls beat every tick
    iterate_at = set(range(0, 60, 6)) | {660, 670, 720, 798}
    beat_every = round(watch.tick / 0.05)
    for step in range(801):
        now[0] = 100.0 + 0.05 * step
        if step in iterate_at:
            watch.eval(arg)
        if step % beat_every == 0:
            watch.beat()
    times = [100.0] + [when for _, when, _ in told]
    assert max(np.diff(times)) <= ITERATION_REPORT_S + 1e-9
    still = [k for kind, _, k in told if kind == "still"]
    assert still.count(10) >= 14  # the 30 s inside iteration 10, every 2 s


def test_the_diagnosis_replans_report_their_rounds_too():
    """The diagnosis plans every vehicle alone after a failure: those solves report,
    tagged, instead of running silent (a forest of pillars: 4 minutes without a line)."""
    import numpy as np
    import pytest

    from fleetsync.planner import PlanningInfeasible, PlanningProblem

    rest = np.zeros((2, 3))
    fleet = PlanningProblem(
        names=("v1", "v2"),
        starts=np.array([[0.63, 2.41, 1.25], [2.52, 0.71, 1.25]]),
        goals=np.array([[2.7, -2.5, 1.25], [2.61, -0.06, 1.25]]),
        v_min=0.0, v_max=1.0, a_max=2.0, clearance=0.35, degree=6, t_final=9.4,
        objective="energy", start_velocities=rest, goal_velocities=rest,
        start_accelerations=rest, goal_accelerations=rest,
        geofence=(np.array([-4.0, -4.0, 1.25]), np.array([4.0, 4.0, 1.25])),
    )  # fmt: skip
    lines: list[str] = []
    with pytest.raises(PlanningInfeasible):
        plan(fleet, progress=lines.append)
    for name in ("v1", "v2"):
        assert any(line.startswith(f"diagnosis, {name} planned alone: round 1: ") for line in lines)
