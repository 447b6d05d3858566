"""Problem 1 of the paper: certified Bernstein trajectories for a fleet.

``plan(problem) -> Plan`` solves a :class:`PlanningProblem` with CasADi/IPOPT; the Bernstein
algebra every part of fleetsync uses is :mod:`planner.bernstein`, paths are
:class:`planner.trajectory.Trajectory`.
"""

from planner.constraint_names import Constraint
from planner.plan import Plan, SolverStats
from planner.problem import PlannerSettings, PlanningInfeasible, PlanningProblem
from planner.solve import plan
from planner.trajectory import Trajectory

__all__ = [
    "Constraint",
    "Plan",
    "PlannerSettings",
    "PlanningInfeasible",
    "PlanningProblem",
    "SolverStats",
    "Trajectory",
    "plan",
]
