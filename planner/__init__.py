"""Problem 1 of the paper: certified Bernstein trajectories for a fleet.

``plan(problem) -> Plan`` solves a :class:`PlanningProblem` with CasADi/IPOPT; the Bernstein
algebra every part of fleetsync uses is :mod:`fleetsync.geometry.bernstein`, paths are
:class:`fleetsync.geometry.trajectory.Trajectory`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from fleetsync.geometry.constraint_names import Constraint
from fleetsync.geometry.trajectory import Trajectory
from fleetsync.planner.plan import Plan, SolverStats
from fleetsync.planner.problem import PlannerSettings, PlanningInfeasible, PlanningProblem

# ``plan`` (the solver, fleetsync.planner.solve) is imported on first use, so that the
# problem's definition (which ``validate`` reads) does not load the solver's sparse matrices.
# The import above bound the name to the submodule fleetsync.planner.plan: unbind it, so that
# ``fleetsync.planner.plan`` is the function, as it was when this module imported it.
globals().pop("plan", None)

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

if TYPE_CHECKING:
    from fleetsync.planner.solve import plan


def __getattr__(name: str) -> object:
    if name == "plan":
        from fleetsync.planner.solve import plan

        return plan
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
