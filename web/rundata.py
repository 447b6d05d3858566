"""Read a run folder into what the viewer shows: plans, the simulation log, mission geometry.

A run folder (README, "Files a run writes") holds ``plan.json`` (required here, read into
:class:`fleetsync.geometry.trajectory.Trajectory` by :func:`read_plan`, without the planner), ``sim.npz`` (optional: without it the viewer animates the plan
at nominal pace), ``scene.json`` (the mission facts: names, E, geofence, obstacles, QoS
window, limits; :mod:`fleetsync.web.scenefile`) and ``metrics.json`` (optional; its flight verdict,
:mod:`fleetsync.web.verdict`). Folders written before scene.json existed are read from the plain keys
of their ``mission.yaml``. Every problem with a file becomes :class:`fleetsync.web.errors.RunDataError`
naming the file and what is wrong. Nothing here imports the mission layer: the run folder
is the contract between the two.
"""

from __future__ import annotations

import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import overload

import numpy as np
from numpy.typing import ArrayLike, DTypeLike, NDArray

from fleetsync.geometry.obstacles import Obstacle
from fleetsync.geometry.records import PLAN_FORMAT, fleet_from_plan
from fleetsync.geometry.trajectory import Trajectory
from fleetsync.web.errors import RunDataError
from fleetsync.web.scenefile import Limits, Scene, read_json, read_legacy_mission, read_scene
from fleetsync.web.verdict import FlightVerdict, verdict_from_metrics

__all__ = [
    "PLAN_FORMAT",
    "Limits",
    "RunData",
    "RunDataError",
    "SimData",
    "load_run",
    "read_plan",
    "read_sim",
    "sim_from_arrays",
]
FloatArray = NDArray[np.float64]

#: Arrays sim.npz must hold for the viewer (README); x_des, v, R, names and the commanded
#: xdot_des, xddot_des and the error e_x_norm are optional.
_SIM_REQUIRED = ("t", "gamma", "gamma_dot", "x", "adjacency")
_SIM_OPTIONAL = ("x_des", "v", "R", "xdot_des", "xddot_des", "e_x_norm")


@overload
def _readonly(a: ArrayLike) -> FloatArray: ...
@overload
def _readonly(a: ArrayLike, dtype: type[bool]) -> NDArray[np.bool_]: ...


def _readonly(a: ArrayLike, dtype: DTypeLike = np.float64) -> NDArray[np.generic]:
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
    v : ndarray, shape (K, n, 3), or None
        Logged velocities, m/s, if any.
    xdot_des, xddot_des : ndarray, shape (K, n, 3), or None
        Commanded velocity and acceleration (13), m/s and m/s^2, if logged: what the
        flight verdict holds to v_max and a_max.
    e_x_norm : ndarray, shape (K, n), or None
        Position error ||x_d - x|| (8), m, if logged.
    """

    t: FloatArray
    gamma: FloatArray
    gamma_dot: FloatArray
    x: FloatArray
    x_des: FloatArray
    adjacency: NDArray[np.bool_]
    wxyz: FloatArray | None = None
    v: FloatArray | None = None
    xdot_des: FloatArray | None = None
    xddot_des: FloatArray | None = None
    e_x_norm: FloatArray | None = None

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
    obstacles : tuple of geometry.obstacles.Obstacle
    qos_window_s : float
        QoS window T of (17), s, for the mu_hat estimate.
    metrics : mapping
        metrics.json as read (empty if absent).
    limits : Limits or None
        Per-vehicle speed and acceleration limits, in the order of ``names``.
    verdict : FlightVerdict or None
        The flight verdict of metrics.json, if the run has one.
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
    metrics: Mapping[str, object] = field(default_factory=lambda: MappingProxyType({}))
    limits: Limits | None = None
    verdict: FlightVerdict | None = None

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
        if self.limits is not None and self.limits.v_max_mps.shape != (n,):
            raise ValueError(f"limits must have one entry per vehicle ({n})")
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


def read_plan(path: Path) -> tuple[str, tuple[str, ...], tuple[Trajectory, ...]]:
    """Read plan.json (format fleetsync.plan/1): mission name, vehicle names, trajectories.

    Each vehicle is ``{"name", "t_final", "control_points"}``: one Bezier curve of (N+1)
    points on [0, t_final], or with ``"breaks"`` (K+1 times, s) K pieces of points. The
    viewer reads the file itself (the run folder is the contract), with the planner's
    messages.

    Parameters
    ----------
    path : Path
        The plan.json file.

    Raises
    ------
    RunDataError
        The file is missing, not JSON, or not a plan; the message names the key.
    """
    if not path.is_file():
        raise RunDataError(path, "no plan.json in the run folder (run `fleetsync plan` first)")
    doc = read_json(path)
    try:
        names, trajectories = fleet_from_plan(doc)
    except ValueError as exc:
        raise RunDataError(path, str(exc)) from None
    mission = doc.get("mission") if isinstance(doc, Mapping) else None  # a Mapping by now
    return str(mission) if mission else "mission", names, trajectories


# --------------------------------------------------------------------------- sim.npz


def sim_from_arrays(arrays: Mapping[str, object], n: int, source: str = "sim") -> SimData:
    """Check simulation arrays against the sim.npz format and a fleet of n vehicles.

    Parameters
    ----------
    arrays : mapping
        At least t (K,), gamma, gamma_dot (K, n), x (K, n, 3), adjacency (K, n, n);
        optionally x_des (K, n, 3) (defaults to x), the velocity v (K, n, 3), the attitude
        R (K, n, 3, 3), the commanded xdot_des, xddot_des (K, n, 3) and e_x_norm (K, n).
    n : int
        Number of vehicles of the plan.
    source : str
        Name used in error messages (the file).

    Raises
    ------
    RunDataError
        An array is missing, has the wrong shape, or holds non-finite values.
    """
    missing = [key for key in _SIM_REQUIRED if key not in arrays]
    if missing:
        raise RunDataError(source, f"missing array(s) {', '.join(missing)}")

    def get(
        key: str, dtype: type[np.float64] | type[bool] = np.float64
    ) -> NDArray[np.float64] | NDArray[np.bool_]:
        try:
            return np.asarray(arrays[key], dtype=dtype)
        except (TypeError, ValueError):
            raise RunDataError(source, f"array {key!r} is not numeric") from None

    t = get("t")
    if t.ndim != 1 or t.shape[0] < 2:
        raise RunDataError(source, f"t must have shape (K,) with K >= 2, got {t.shape}")
    k = t.shape[0]
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise RunDataError(source, "t must be finite and strictly increasing")
    expected = {
        "gamma": (k, n),
        "gamma_dot": (k, n),
        "x": (k, n, 3),
        "x_des": (k, n, 3),
        "v": (k, n, 3),
        "adjacency": (k, n, n),
        "R": (k, n, 3, 3),
        "xdot_des": (k, n, 3),
        "xddot_des": (k, n, 3),
        "e_x_norm": (k, n),
    }
    out: dict[str, NDArray[np.float64] | NDArray[np.bool_]] = {"t": t}
    for key, shape in expected.items():
        if key in _SIM_OPTIONAL and key not in arrays:
            continue
        a = get(key, bool if key == "adjacency" else np.float64)
        if a.shape != shape:
            raise RunDataError(
                source,
                f"{key} must have shape {shape} (K = {k} log times, n = {n} "
                f"vehicles of plan.json), got {a.shape}",
            )
        if a.dtype != bool and not np.all(np.isfinite(a)):
            raise RunDataError(source, f"{key} holds non-finite values")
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
        v=_readonly(out["v"]) if "v" in out else None,
        xdot_des=_readonly(out["xdot_des"]) if "xdot_des" in out else None,
        xddot_des=_readonly(out["xddot_des"]) if "xddot_des" in out else None,
        e_x_norm=_readonly(out["e_x_norm"]) if "e_x_norm" in out else None,
        adjacency=_readonly(out["adjacency"], bool),
        wxyz=wxyz,
    )


def read_sim(path: Path, names: tuple[str, ...]) -> SimData:
    """Read sim.npz; reorder its vehicles to the plan's order when it records names."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {key: npz[key] for key in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise RunDataError(path, f"not a readable .npz archive ({exc})") from None
    if "names" in arrays:
        logged = [str(s) for s in np.asarray(arrays["names"]).ravel()]
        if sorted(logged) != sorted(names) or len(logged) != len(names):
            raise RunDataError(
                path, f"names {logged} do not match the vehicles of plan.json {list(names)}"
            )
        if logged != list(names):
            order = np.array([logged.index(name) for name in names])
            for key in ("gamma", "gamma_dot", "x", *_SIM_OPTIONAL):
                if key in arrays and np.ndim(arrays[key]) >= 2:
                    if np.shape(arrays[key])[1] == len(order):
                        arrays[key] = np.asarray(arrays[key])[:, order]
            if "adjacency" in arrays and np.ndim(arrays["adjacency"]) == 3:
                adj = np.asarray(arrays["adjacency"])
                if adj.shape[1:] == (len(order), len(order)):
                    arrays["adjacency"] = adj[:, order][:, :, order]
    return sim_from_arrays(arrays, len(names), str(path))


# --------------------------------------------------------------------------- run folder


def _scene(folder: Path) -> Scene | None:
    """scene.json, else (an older run folder) the plain keys of mission.yaml, else None."""
    if (folder / "scene.json").exists():
        return read_scene(folder / "scene.json")
    if (folder / "mission.yaml").exists():
        return read_legacy_mission(folder / "mission.yaml")
    return None


def load_run(run_dir: str | Path) -> RunData:
    """Load a run folder for the viewer.

    Reads ``plan.json`` (required), ``sim.npz``, ``scene.json`` (or, in a folder written
    before it, ``mission.yaml``) and ``metrics.json`` when present.

    Parameters
    ----------
    run_dir : str or Path
        The run folder.

    Returns
    -------
    RunData

    Raises
    ------
    RunDataError
        The folder is missing, or a file in it is missing or corrupt; the message names the
        file and what is wrong.
    """
    folder = Path(run_dir)
    if not folder.exists():
        raise RunDataError(folder, "no such run folder")
    if not folder.is_dir():
        raise RunDataError(folder, "is not a folder (expected a run folder with plan.json)")
    mission_name, names, trajectories = read_plan(folder / "plan.json")

    scene = _scene(folder)
    limits = None
    if scene is not None:
        unknown = [name for name in names if name not in scene.names]
        if unknown:
            raise RunDataError(
                folder / "plan.json",
                f"vehicle(s) {', '.join(unknown)} are not in the mission's names "
                f"{list(scene.names)}",
            )
        if scene.limits is not None:
            limits = scene.limits.reordered([scene.names.index(name) for name in names])

    metrics: dict[str, object] = {}
    metrics_file = folder / "metrics.json"
    if metrics_file.exists():
        data = read_json(metrics_file)
        if not isinstance(data, dict):
            raise RunDataError(metrics_file, "metrics must be a JSON object")
        metrics = data

    sim = None
    sim_file = folder / "sim.npz"
    if sim_file.exists():
        sim = read_sim(sim_file, names)

    return RunData(
        source=str(folder),
        mission_name=scene.mission if scene is not None else mission_name,
        names=names,
        trajectories=trajectories,
        sim=sim,
        clearance_m=scene.clearance_m if scene is not None else None,
        geofence=scene.geofence if scene is not None else None,
        obstacles=scene.obstacles if scene is not None else (),
        qos_window_s=(scene.qos_window_s or 1.0) if scene is not None else 1.0,
        metrics=metrics,
        limits=limits,
        verdict=verdict_from_metrics(metrics, metrics_file),
    )
