r"""One name per condition of Problem 1 (paper, Section II-A): key, equation, label, unit.

The planner, its diagnosis, the certificate (``verify.plan_check``) and the mission layer's
messages name a condition through :class:`Constraint`; control flow compares members, never
display strings. Adding a condition (a jerk limit, say) is one member here plus its rows and
checks. Equation numbers are the paper's (docs/math.md): (1a) speed
:math:`v_{d,\min} \le \|\dot x_i(t)\| \le v_{d,\max}`, (1b) acceleration
:math:`\|\ddot x_i(t)\| \le a_{d,\max}`, (3) clearance :math:`\|x_i(t) - x_j(t)\| \ge E`.
Obstacles and the geofence are fleetsync's additions and have no number.
"""

from __future__ import annotations

from enum import Enum

__all__ = ["Constraint"]


class Constraint(Enum):
    """A condition of Problem 1 (module docstring), or the solver itself.

    Attributes
    ----------
    key : str
        Stable identifier (``"speed_max"``), for JSON and lookups.
    equation : str
        The paper's equation number (``"1a"``), or ``""`` for fleetsync's own conditions.
    title : str
        Short display name (``"max speed"``).
    unit : str
        SI unit of the constrained quantity (``"m/s"``).

    Examples
    --------
    >>> Constraint.SPEED_MAX.label
    'max speed (1a)'
    >>> str(Constraint.CLEARANCE)
    'clearance (3)'
    """

    CLEARANCE = ("clearance", "3", "clearance", "m")
    SPEED_MAX = ("speed_max", "1a", "max speed", "m/s")
    SPEED_MIN = ("speed_min", "1a", "min speed", "m/s")
    ACCEL_MAX = ("accel_max", "1b", "max acceleration", "m/s^2")
    OBSTACLE = ("obstacle", "", "obstacle clearance", "m")
    GEOFENCE = ("geofence", "", "geofence", "m")
    #: not a condition: IPOPT stopped at a point that violates none (an iteration or time limit)
    SOLVER = ("solver", "", "solver (IPOPT)", "")

    def __init__(self, key: str, equation: str, title: str, unit: str) -> None:
        self.key = key
        self.equation = equation
        self.title = title
        self.unit = unit

    @property
    def label(self) -> str:
        """Display label: the title and, where the paper numbers it, the equation."""
        return f"{self.title} ({self.equation})" if self.equation else self.title

    @property
    def is_dynamic(self) -> bool:
        """True for the speed and acceleration limits (1a)-(1b)."""
        return self in (Constraint.SPEED_MAX, Constraint.SPEED_MIN, Constraint.ACCEL_MAX)

    def __str__(self) -> str:
        return self.label
