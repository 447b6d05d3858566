"""The geometry layer every engine stands on: Bernstein algebra, trajectories, obstacles.

::

    bernstein          evaluation, derivative, elevation, subdivision, products, integral,
                       certified extrema of Bernstein polynomials (and their matrices)
    trajectory         Trajectory: a Bezier curve (or a piecewise one) on [0, t*]
    obstacles          the obstacle protocol and its shapes: sphere, box, cylinder, capsule
    constraint_names   the names of the constraints of Problem 1, shared by the planner,
                       its certificate and the messages

Nothing here imports another fleetsync package: :mod:`fleetsync.planner`,
:mod:`fleetsync.verify` and :mod:`fleetsync.web` stand on it side by side, so the plan
certificate of :mod:`fleetsync.verify` does not rest on the planner's code.
"""

from fleetsync.geometry.constraint_names import Constraint
from fleetsync.geometry.obstacles import Box, Capsule, Cylinder, Obstacle, Sphere
from fleetsync.geometry.trajectory import Trajectory

__all__ = ["Box", "Capsule", "Constraint", "Cylinder", "Obstacle", "Sphere", "Trajectory"]
