"""Read a run folder into what the viewer shows: plans, the simulation log, mission geometry.

A run folder (DESIGN.md, "Files a run writes") holds ``plan.json`` (required here),
``sim.npz`` (optional: without it the viewer animates the plan at nominal pace),
``mission.yaml`` and ``metrics.json`` (optional). Every problem with a file becomes
:class:`mission.errors.BadInput` naming the file and what is wrong, so ``fleetsync view``
prints one clear line instead of a traceback.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from mission.errors import BadInput
from planner.obstacles import Box, Cylinder, Sphere
from planner.trajectory import Trajectory

if TYPE_CHECKING:
    from mission.spec import Mission

__all__ = [
    "PLAN_FORMAT",
    "RunData",
    "SimData",
    "load_run",
    "read_plan",
    "read_sim",
    "run_from_mission",
    "sim_from_arrays",
]

PLAN_FORMAT = "fleetsync.plan/1"
FloatArray = NDArray[np.float64]
Obstacle = Sphere | Box | Cylinder

#: Arrays sim.npz must hold for the viewer (DESIGN.md); x_des, R and names are optional.
_SIM_REQUIRED = ("t", "gamma", "gamma_dot", "x", "adjacency")


def _readonly(a: Any, dtype: Any = np.float64) -> NDArray[Any]:
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class SimData:
    """The simulation log the viewer animates (a subset of sim.npz).

    Attributes
    ----------
    t : ndarray, shape (K,)
        Log times, s, strictly increasing.
    gamma, gamma_dot : ndarray, shape (K, n)
        Virtual time gamma_i(t) (s) and its rate (-) of law (20).
    x, x_des : ndarray, shape (K, n, 3)
        Actual and desired positions, m (x_des = x_d,i(gamma_i(t))).
    adjacency : ndarray, shape (K, n, n), bool
        Communication links at each log time (A_ij: i hears j).
    wxyz : ndarray, shape (K, n, 4), or None
        Attitude quaternions (scalar first) from the logged rotation matrices R, if any.
    """

    t: FloatArray
    gamma: FloatArray
    gamma_dot: FloatArray
    x: FloatArray
    x_des: FloatArray
    adjacency: NDArray[np.bool_]
    wxyz: FloatArray | None = None

    @property
    def n_vehicles(self) -> int:
        return int(self.x.shape[1])


@dataclass(frozen=True, eq=False)
class RunData:
    """Everything the viewer needs from one run folder.

    Attributes
    ----------
    source : str
        Where it came from (the run folder), for titles and messages.
    mission_name : str
    names : tuple of str
        Vehicle names, in plan order (the order of every per-vehicle axis).
    trajectories : tuple of Trajectory
        Planned x_i(t), m, per vehicle.
    sim : SimData or None
        The simulation log; None animates the plan at nominal pace (gamma_i = t).
    clearance_m : float or None
        Clearance E of (3), m (None when the folder does not say).
    geofence : (lo (3,), hi (3,)) or None
        Geofence box corners, m.
    obstacles : tuple of Sphere | Box | Cylinder
    qos_window_s : float
        QoS window T of (17), s, for the mu_hat estimate.
    metrics : mapping
        metrics.json as read (empty if absent).
    """

    source: str
    mission_name: str
    names: tuple[str, ...]
    trajectories: tuple[Trajectory, ...]
    sim: SimData | None = None
    clearance_m: float | None = None
    geofence: tuple[FloatArray, FloatArray] | None = None
    obstacles: tuple[Obstacle, ...] = ()
    qos_window_s: float = 1.0
    metrics: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))

    def __post_init__(self) -> None:
        n = len(self.names)
        if n < 1:
            raise ValueError("names must name at least one vehicle")
        if len(self.trajectories) != n:
            raise ValueError(
                f"trajectories must have one entry per name ({n}), got {len(self.trajectories)}"
            )
        if self.sim is not None and self.sim.n_vehicles != n:
            raise ValueError(f"sim must log {n} vehicles, got {self.sim.n_vehicles}")
        if self.clearance_m is not None and not (
            np.isfinite(self.clearance_m) and self.clearance_m > 0
        ):
            raise ValueError(f"clearance_m must be finite and > 0 m, got {self.clearance_m}")
        if not (np.isfinite(self.qos_window_s) and self.qos_window_s > 0):
            raise ValueError(f"qos_window_s must be finite and > 0 s, got {self.qos_window_s}")
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "trajectories", tuple(self.trajectories))
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        object.__setattr__(self, "metrics", MappingProxyType(dict(self.metrics)))

    @property
    def n_vehicles(self) -> int:
        return len(self.names)

    @property
    def plan_duration_s(self) -> float:
        """The latest arrival t_i* of the plan, s."""
        return max(tr.duration for tr in self.trajectories)

    @property
    def duration_s(self) -> float:
        """Length of the timeline, s: the simulated time, else the latest arrival."""
        if self.sim is not None:
            return float(self.sim.t[-1])
        return self.plan_duration_s

    @property
    def goals(self) -> FloatArray:
        """x_i(t_i*) per vehicle, shape (n, 3), m."""
        return np.stack([tr.goal for tr in self.trajectories])

    @property
    def starts(self) -> FloatArray:
        """x_i(0) per vehicle, shape (n, 3), m."""
        return np.stack([tr.start for tr in self.trajectories])


# --------------------------------------------------------------------------- plan.json


def _read_json(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise BadInput(f"{path}: not a UTF-8 text file (byte {exc.start})") from None
    except OSError as exc:
        raise BadInput(f"{path}: cannot read: {exc.strerror}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise BadInput(
            f"{path}: not valid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}"
        ) from None


def read_plan(path: Path) -> tuple[str, tuple[str, ...], tuple[Trajectory, ...]]:
    """Read plan.json (format fleetsync.plan/1): mission name, vehicle names, trajectories.

    Raises
    ------
    BadInput
        The file is missing, not JSON, or not a plan (``planner.Plan.from_dict``'s message).
    """
    from planner.plan import Plan

    if not path.is_file():
        raise BadInput(f"{path}: no plan.json in the run folder (run `fleetsync plan` first)")
    try:
        plan = Plan.from_dict(_read_json(path))
    except ValueError as exc:
        raise BadInput(f"{path}: {exc}") from None
    return plan.mission or "mission", plan.names, plan.trajectories


# --------------------------------------------------------------------------- sim.npz


def sim_from_arrays(arrays: Mapping[str, Any], n: int, source: str = "sim") -> SimData:
    """Check simulation arrays against the sim.npz format and a fleet of n vehicles.

    Parameters
    ----------
    arrays : mapping
        At least t (K,), gamma, gamma_dot (K, n), x (K, n, 3), adjacency (K, n, n);
        optionally x_des (K, n, 3) (defaults to x) and the attitude R (K, n, 3, 3).
    n : int
        Number of vehicles of the plan.
    source : str
        Name used in error messages (the file).

    Raises
    ------
    BadInput
        An array is missing, has the wrong shape, or holds non-finite values.
    """
    missing = [key for key in _SIM_REQUIRED if key not in arrays]
    if missing:
        raise BadInput(f"{source}: missing array(s) {', '.join(missing)}")

    def get(key: str, dtype: Any = np.float64) -> NDArray[Any]:
        try:
            return np.asarray(arrays[key], dtype=dtype)
        except (TypeError, ValueError):
            raise BadInput(f"{source}: array {key!r} is not numeric") from None

    t = get("t")
    if t.ndim != 1 or t.shape[0] < 2:
        raise BadInput(f"{source}: t must have shape (K,) with K >= 2, got {t.shape}")
    k = t.shape[0]
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise BadInput(f"{source}: t must be finite and strictly increasing")
    expected = {
        "gamma": (k, n),
        "gamma_dot": (k, n),
        "x": (k, n, 3),
        "x_des": (k, n, 3),
        "adjacency": (k, n, n),
        "R": (k, n, 3, 3),
    }
    out: dict[str, NDArray[Any]] = {"t": t}
    for key, shape in expected.items():
        if key in ("x_des", "R") and key not in arrays:
            continue
        a = get(key, bool if key == "adjacency" else np.float64)
        if a.shape != shape:
            raise BadInput(
                f"{source}: {key} must have shape {shape} (K = {k} log times, n = {n} "
                f"vehicles of plan.json), got {a.shape}"
            )
        if a.dtype != bool and not np.all(np.isfinite(a)):
            raise BadInput(f"{source}: {key} holds non-finite values")
        out[key] = a
    out.setdefault("x_des", out["x"])
    wxyz = None
    if "R" in out:
        from scipy.spatial.transform import Rotation

        xyzw = Rotation.from_matrix(out["R"].reshape(-1, 3, 3)).as_quat()
        wxyz = _readonly(xyzw[:, [3, 0, 1, 2]].reshape(k, n, 4))
    return SimData(
        t=_readonly(out["t"]),
        gamma=_readonly(out["gamma"]),
        gamma_dot=_readonly(out["gamma_dot"]),
        x=_readonly(out["x"]),
        x_des=_readonly(out["x_des"]),
        adjacency=_readonly(out["adjacency"], bool),
        wxyz=wxyz,
    )


def read_sim(path: Path, names: tuple[str, ...]) -> SimData:
    """Read sim.npz; reorder its vehicles to the plan's order when it records names."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {key: npz[key] for key in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise BadInput(f"{path}: not a readable .npz archive ({exc})") from None
    if "names" in arrays:
        logged = [str(s) for s in np.asarray(arrays["names"]).ravel()]
        if sorted(logged) != sorted(names) or len(logged) != len(names):
            raise BadInput(
                f"{path}: names {logged} do not match the vehicles of plan.json {list(names)}"
            )
        if logged != list(names):
            order = np.array([logged.index(name) for name in names])
            for key in ("gamma", "gamma_dot", "x", "x_des", "R"):
                if key in arrays and np.ndim(arrays[key]) >= 2:
                    if np.shape(arrays[key])[1] == len(order):
                        arrays[key] = np.asarray(arrays[key])[:, order]
            if "adjacency" in arrays and np.ndim(arrays["adjacency"]) == 3:
                adj = np.asarray(arrays["adjacency"])
                if adj.shape[1:] == (len(order), len(order)):
                    arrays["adjacency"] = adj[:, order][:, :, order]
    return sim_from_arrays(arrays, len(names), str(path))


# --------------------------------------------------------------------------- mission bits


def _obstacles(spec_obstacles: Any) -> tuple[Obstacle, ...]:
    out: list[Obstacle] = []
    for ob in spec_obstacles:
        if ob.type == "sphere":
            out.append(Sphere(ob.center, ob.radius))
        elif ob.type == "box":
            out.append(Box(ob.center, 0.5 * np.asarray(ob.size)))
        else:
            out.append(Cylinder(ob.center, ob.radius, 0.5 * ob.height))
    return tuple(out)


def load_run(run_dir: str | Path) -> RunData:
    """Load a run folder for the viewer.

    Reads ``plan.json`` (required), ``sim.npz``, ``mission.yaml`` (clearance E, geofence,
    obstacles, QoS window T) and ``metrics.json`` when present.

    Parameters
    ----------
    run_dir : str or Path
        The run folder.

    Returns
    -------
    RunData

    Raises
    ------
    BadInput
        The folder is missing, or a file in it is missing or corrupt; the message names the
        file and what is wrong.
    """
    folder = Path(run_dir)
    if not folder.exists():
        raise BadInput(f"{folder}: no such run folder")
    if not folder.is_dir():
        raise BadInput(f"{folder}: is not a folder (expected a run folder with plan.json)")
    mission_name, names, trajectories = read_plan(folder / "plan.json")

    spec = None
    mission_file = folder / "mission.yaml"
    if mission_file.exists():
        from mission.loader import load_mission

        spec = load_mission(mission_file)
        unknown = [name for name in names if name not in spec.names]
        if unknown:
            raise BadInput(
                f"{folder / 'plan.json'}: vehicle(s) {', '.join(unknown)} are not in {mission_file}"
            )

    metrics: dict[str, Any] = {}
    metrics_file = folder / "metrics.json"
    if metrics_file.exists():
        data = _read_json(metrics_file)
        if not isinstance(data, dict):
            raise BadInput(f"{metrics_file}: metrics must be a JSON object")
        metrics = data

    sim = None
    sim_file = folder / "sim.npz"
    if sim_file.exists():
        sim = read_sim(sim_file, names)

    if spec is None:
        return RunData(str(folder), mission_name, names, trajectories, sim, metrics=metrics)
    return run_from_mission(spec, names, trajectories, sim=sim, source=str(folder), metrics=metrics)


def run_from_mission(
    mission: Mission,
    names: tuple[str, ...] | list[str],
    trajectories: tuple[Trajectory, ...] | list[Trajectory],
    *,
    sim: SimData | None = None,
    source: str = "",
    metrics: Mapping[str, Any] | None = None,
) -> RunData:
    """A RunData from a validated mission and its trajectories, without files.

    For ``fleetsync view M.yaml``, which plans first: the clearance E, geofence, obstacles,
    QoS window T and name come from the mission.

    Parameters
    ----------
    mission : mission.spec.Mission
    names, trajectories : sequences of equal length
        Vehicle names and planned x_i(t), in the same order.
    sim : SimData or None
        From :func:`sim_from_arrays`; None animates at nominal pace.
    source : str
        Shown in titles (defaults to the mission name).
    metrics : mapping or None
    """
    geofence = None
    if mission.geofence is not None:
        geofence = (_readonly(mission.geofence.min), _readonly(mission.geofence.max))
    return RunData(
        source=source or mission.name,
        mission_name=mission.name,
        names=tuple(names),
        trajectories=tuple(trajectories),
        sim=sim,
        clearance_m=float(mission.clearance),
        geofence=geofence,
        obstacles=_obstacles(mission.obstacles),
        qos_window_s=float(mission.network.qos_window_s),
        metrics=metrics or {},
    )
