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
        summary = re.match(r"round (\d+): .*?(\d+) iterations", line)
        assert summary, line
        r, count = int(summary[1]), int(summary[2])
        assert seen[r] == list(range(count + 1))
