"""plan.json's vehicle record: the one place a trajectory is written to it and read from it.

A record is ``{"name", "t_final", "control_points"}``: the curve
x(t) = sum_k P_k b_{k,N}(t / t_final) on [0, t_final]; a piecewise path adds ``"breaks"`` and
lists one set of control points per piece. The planner's :class:`fleetsync.planner.plan.Plan`
and the viewer's reader (:mod:`fleetsync.web.rundata`) both stand on this module, so a file
one writes the other reads, with the same messages for a broken one.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from fleetsync.geometry.trajectory import Trajectory

__all__ = ["PLAN_FORMAT", "fleet_from_plan", "trajectory_from_record", "trajectory_record"]

#: the format tag of plan.json
PLAN_FORMAT = "fleetsync.plan/1"

FloatArray = NDArray[np.float64]


def trajectory_record(name: str, trajectory: Trajectory) -> dict[str, object]:
    """The plan.json record of one vehicle's trajectory (module docstring).

    Parameters
    ----------
    name : str
        The vehicle's name.
    trajectory : Trajectory
        Its path.

    Returns
    -------
    dict
        ``name``, ``t_final`` (s) and ``control_points`` (m), with ``breaks`` (s) when the
        path has more than one piece.
    """
    entry: dict[str, object] = {"name": name, "t_final": float(trajectory.duration)}
    if trajectory.n_pieces == 1:
        entry["control_points"] = trajectory.control_points[0].tolist()
    else:
        entry["breaks"] = trajectory.breaks.tolist()
        entry["control_points"] = trajectory.control_points.tolist()
    return entry


def _points(value: object, where: str) -> FloatArray:
    """(N+1, 3) finite control points, m."""
    try:
        pts = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{where} must be a list of [x, y, z] points in m") from None
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 1:
        raise ValueError(f"{where} must be a list of [x, y, z] points in m, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError(f"{where} holds a non-finite coordinate")
    return pts


def trajectory_from_record(entry: object, where: str) -> tuple[str, Trajectory]:
    """One vehicle of plan.json as (name, Trajectory): one Bezier curve, or K pieces with "breaks".

    Parameters
    ----------
    entry : mapping
        ``{"name", "t_final", "control_points"}`` (and ``"breaks"`` for a piecewise path).
    where : str
        Where the entry stands in its file, for messages (``vehicles[3]``).

    Returns
    -------
    tuple of (str, Trajectory)

    Raises
    ------
    ValueError
        Naming ``where`` and the key that is missing or wrong.
    """
    if not isinstance(entry, Mapping):
        raise ValueError(f"{where} must be an object with name, t_final, control_points")
    for key in ("name", "t_final", "control_points"):
        if key not in entry:
            raise ValueError(f"{where}.{key} is missing")
    name = entry["name"]
    if not isinstance(name, str) or not name:
        raise ValueError(f"{where}.name must be a non-empty string")
    t_final = entry["t_final"]
    if isinstance(t_final, bool) or not isinstance(t_final, int | float):
        raise ValueError(f"{where}.t_final must be a number of seconds")
    if not (np.isfinite(t_final) and t_final > 0):
        raise ValueError(f"{where}.t_final must be finite and > 0 s, got {t_final}")
    try:
        if "breaks" in entry:
            pieces = entry["control_points"]
            if not isinstance(pieces, list) or not pieces:
                raise ValueError(f"{where}.control_points must list K pieces of points")
            points = np.stack(
                [_points(p, f"{where}.control_points[{j}]") for j, p in enumerate(pieces)]
            )
            trajectory = Trajectory(np.array(entry["breaks"], dtype=np.float64), points)
        else:
            points = _points(entry["control_points"], f"{where}.control_points")
            trajectory = Trajectory(np.array([0.0, float(t_final)]), points[None])
    except (TypeError, ValueError) as exc:
        message = str(exc)
        raise ValueError(message if message.startswith(where) else f"{where}: {message}") from None
    if abs(trajectory.duration - float(t_final)) > 1e-9 * max(1.0, float(t_final)):
        raise ValueError(
            f"{where}.breaks end at {trajectory.duration} s but t_final is {t_final} s"
        )
    return name, trajectory


def fleet_from_plan(doc: object) -> tuple[tuple[str, ...], tuple[Trajectory, ...]]:
    """The vehicles' names and trajectories of a plan.json document, checked.

    Parameters
    ----------
    doc : object
        The parsed JSON of plan.json.

    Returns
    -------
    names : tuple of str
        In the plan's order, each once.
    trajectories : tuple of Trajectory

    Raises
    ------
    ValueError
        Not a plan of this format, or a vehicle record is wrong; the message names the key.
    """
    if not isinstance(doc, Mapping):
        raise ValueError(f"a plan must be a JSON object with 'format': {PLAN_FORMAT!r}")
    if doc.get("format") != PLAN_FORMAT:
        raise ValueError(f"format is {doc.get('format')!r}, expected {PLAN_FORMAT!r}")
    vehicles = doc.get("vehicles")
    if not isinstance(vehicles, list) or not vehicles:
        raise ValueError("'vehicles' must be a non-empty list")
    parsed = [trajectory_from_record(v, f"vehicles[{k}]") for k, v in enumerate(vehicles)]
    names = tuple(name for name, _ in parsed)
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise ValueError(f"vehicle name {dup!r} appears more than once")
    return names, tuple(tr for _, tr in parsed)
