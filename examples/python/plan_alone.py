"""The planner alone: four vehicles swap corners, planned and certified without a mission file.

Problem 1 of the paper on numpy arrays: :class:`fleetsync.planner.PlanningProblem` states the
fleet (starts, goals, speed and acceleration limits, the clearance E of (3)),
:func:`fleetsync.planner.plan` solves it with CasADi/IPOPT, and
:func:`fleetsync.verify.plan_check.certify_plan` proves the limits on the polynomials
(branch and bound on Bernstein coefficients, not samples). Nothing is written.

    python examples/python/plan_alone.py
"""

from __future__ import annotations

import numpy as np

from fleetsync.planner import PlanningProblem, plan
from fleetsync.verify.plan_check import certify_plan


def main() -> None:
    n = 4
    # four vehicles at the corners of a 12 m square at 5 m height; each flies to the
    # opposite corner, so all four paths meet in the middle
    starts = np.array([[-6, -6, 5], [6, -6, 5], [6, 6, 5], [-6, 6, 5]], float)
    goals = -starts * [1, 1, -1]  # the opposite corner, at the same height
    problem = PlanningProblem(
        names=("a", "b", "c", "d"),
        starts=starts,
        goals=goals,
        v_min=np.full(n, 0.3),  # v_d,min of (1a), m/s
        v_max=np.full(n, 5.0),  # v_d,max of (1a), m/s
        a_max=np.full(n, 4.0),  # a_d,max of (1b), m/s^2
        clearance=1.0,  # E of (3), m: every pair at least 1 m apart at every time
        degree=6,  # Bezier degree N
        t_final=5.0,  # simultaneous arrival at t* = 5 s
        objective="energy",  # minimise int ||x''||^2
    )
    result = plan(problem)  # a fleetsync.planner.Plan, or PlanningInfeasible is raised

    # the curves are ordinary functions of time: positions (n, K, 3) at K times
    t = np.linspace(0.0, 5.0, 101)
    x = result.evaluate(t, derivative=0)
    gaps = np.linalg.norm(x[:, None] - x[None, :], axis=-1)[~np.eye(n, dtype=bool)]
    print(f"sampled minimum separation: {gaps.min():.3f} m (samples prove nothing)")

    # the certificate: bounds that hold at every t, not only at the samples
    cert = certify_plan(
        result.trajectories,
        v_min=problem.v_min,
        v_max=problem.v_max,
        a_max=problem.a_max,
        clearance=problem.clearance,
    )
    print(f"certified feasible: {cert.feasible}")
    print(f"tightness (certified minimum separation / E): {cert.tightness:.3f}")


if __name__ == "__main__":
    main()
