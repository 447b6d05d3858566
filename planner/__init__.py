"""Problem 1 of the paper: certified Bernstein trajectories for a fleet.

``plan(problem) -> Plan`` solves a :class:`PlanningProblem` with CasADi/IPOPT; the Bernstein
algebra every part of fleetsync uses is :mod:`fleetsync.geometry.bernstein`, paths are
:class:`fleetsync.geometry.trajectory.Trajectory`.
"""

from fleetsync.geometry.constraint_names import Constraint
from fleetsync.geometry.trajectory import Trajectory
from fleetsync.planner.plan import Plan, SolverStats
from fleetsync.planner.problem import PlannerSettings, PlanningInfeasible, PlanningProblem
from fleetsync.planner.solve import plan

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
