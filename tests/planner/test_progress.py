"""The planner's progress lines: what a user watching a long plan reads."""

from __future__ import annotations

import dataclasses

from planner import plan
from planner.scenarios import circle_antipodal_problem


def test_capped_early_rounds_read_as_progress_not_as_failures():
    problem = circle_antipodal_problem(8, planar=False)
    problem = dataclasses.replace(
        problem, settings=dataclasses.replace(problem.settings, round_iter_cap=3)
    )
    lines: list[str] = []
    plan(problem, progress=lines.append)
    assert any("capped early round, continuing" in line for line in lines)
    assert not any("Maximum_Iterations_Exceeded" in line for line in lines)
    assert lines[-1].startswith(f"round {len(lines)}: Solve_Succeeded")
