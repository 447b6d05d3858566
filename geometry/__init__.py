"""The geometry layer every engine stands on: Bernstein algebra, trajectories, obstacles.

::

    bernstein          evaluation, derivative, elevation, subdivision, products, integral,
                       certified extrema of Bernstein polynomials (and their matrices);
                       used as a module: ``from fleetsync.geometry import bernstein``
    trajectory         Trajectory: a Bezier curve (or a piecewise one) on [0, t*], and the
                       given paths of a mission (circle, Bezier)
    obstacles          the obstacle protocol and its shapes: sphere, box, cylinder, capsule;
                       the keep-out conditions the planner imposes, the scene form
    constraint_names   the names of the constraints of Problem 1, shared by the planner,
                       its certificate and the messages
    braking            the stop a vehicle flies after arriving at speed (a quintic within
                       the braking limit), its control points as a linear map of the path's
                       (the planner's stop rows) and the shortest distance any stop needs

Nothing here imports another fleetsync package: :mod:`fleetsync.planner`,
:mod:`fleetsync.verify` and :mod:`fleetsync.web` stand on it side by side, so the plan
certificate of :mod:`fleetsync.verify` does not rest on the planner's code. A new obstacle
shape is one class of :mod:`fleetsync.geometry.obstacles` that follows the protocol
(CONTRIBUTING.md, "Adding an obstacle").

Examples
--------
>>> from fleetsync.geometry import Sphere, from_scene
>>> ball = from_scene({"type": "sphere", "center": [0, 0, 1], "radius": 0.5})
>>> isinstance(ball, Sphere), float(ball.signed_distance([0, 0, 2]))
(True, 0.5)
"""

from fleetsync.geometry import bernstein
from fleetsync.geometry.braking import braking_duration, stop_matrix, with_braking
from fleetsync.geometry.constraint_names import Constraint
from fleetsync.geometry.obstacles import (
    BallKeepOut,
    Box,
    Capsule,
    Cylinder,
    HalfSpaceKeepOut,
    KeepOut,
    Obstacle,
    Outline,
    SceneFormError,
    Sphere,
    check_obstacles,
    from_scene,
    obstacle_kind,
    obstacle_kinds,
)
from fleetsync.geometry.trajectory import Trajectory, bezier_trajectory, circle_trajectory

__all__ = [
    "BallKeepOut",
    "Box",
    "Capsule",
    "Constraint",
    "Cylinder",
    "HalfSpaceKeepOut",
    "KeepOut",
    "Obstacle",
    "Outline",
    "SceneFormError",
    "Sphere",
    "Trajectory",
    "bernstein",
    "bezier_trajectory",
    "braking_duration",
    "check_obstacles",
    "circle_trajectory",
    "from_scene",
    "obstacle_kind",
    "obstacle_kinds",
    "stop_matrix",
    "with_braking",
]
