"""scene.json: what the viewer knows of the mission (names, E, geofence, obstacles, QoS window
T, the speed and acceleration limits), read without the mission schema.

The mission layer writes scene.json (format ``fleetsync.scene/1``, README "Files a run
writes") into every run folder. Run folders written before it existed hold only the resolved
``mission.yaml``; :func:`read_legacy_mission` takes the same facts from its plain keys, so
that those folders stay viewable whatever becomes of the mission schema.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from fleetsync.geometry.obstacles import Obstacle, SceneFormError, from_scene
from fleetsync.web.errors import RunDataError

__all__ = ["SCENE_FORMAT", "Limits", "Scene", "read_json", "read_legacy_mission", "read_scene"]

SCENE_FORMAT = "fleetsync.scene/1"
FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Limits:
    """Per-vehicle speed and acceleration limits of (1a)-(1b), in a fleet's order.

    Attributes
    ----------
    v_max_mps, a_max_mps2 : ndarray, shape (n,)
        Physical limits v_max (m/s) and a_max (m/s^2).
    v_d_min_mps, v_d_max_mps, a_d_max_mps2 : ndarray, shape (n,)
        Desired (planning) limits v_d,min, v_d,max (m/s) and a_d,max (m/s^2).
    """

    v_max_mps: FloatArray
    a_max_mps2: FloatArray
    v_d_min_mps: FloatArray
    v_d_max_mps: FloatArray
    a_d_max_mps2: FloatArray

    def reordered(self, order: Sequence[int]) -> Limits:
        """The limits of the vehicles at the given indices, in that order."""
        idx = np.asarray(order, dtype=np.intp)
        return Limits(
            self.v_max_mps[idx],
            self.a_max_mps2[idx],
            self.v_d_min_mps[idx],
            self.v_d_max_mps[idx],
            self.a_d_max_mps2[idx],
        )


@dataclass(frozen=True, eq=False)
class Scene:
    """The mission facts of a run folder.

    Attributes
    ----------
    mission : str
        Mission name.
    names : tuple of str
        Vehicle names, in mission order (the order of ``limits``).
    clearance_m : float or None
        Clearance E of (3), m.
    geofence : (lo (3,), hi (3,)) or None
        Geofence corners, m (lo <= hi; equal on an axis the mission pins).
    obstacles : tuple of geometry.obstacles.Obstacle
        Read through ``geometry.obstacles.from_scene``.
    qos_window_s : float or None
        QoS window T of (17), s.
    limits : Limits or None
    """

    mission: str
    names: tuple[str, ...]
    clearance_m: float | None
    geofence: tuple[FloatArray, FloatArray] | None
    obstacles: tuple[Obstacle, ...]
    qos_window_s: float | None
    limits: Limits | None


def read_json(path: Path) -> object:
    """A JSON file's content; any problem is a RunDataError naming the file."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise RunDataError(path, f"not a UTF-8 text file (byte {exc.start})") from None
    except OSError as exc:
        raise RunDataError(path, f"cannot read: {exc.strerror}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise RunDataError(
            path, f"not valid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}"
        ) from None


class _Reader:
    """Typed access to the keys of one parsed file, naming the file and key on error."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, key: str, message: str) -> RunDataError:
        return RunDataError(self.path, f"{key}: {message}")

    def obj(self, value: object, key: str) -> Mapping[str, object]:
        if not isinstance(value, Mapping):
            raise self.fail(key, f"must be a mapping, got {type(value).__name__}")
        return value

    def number(self, value: object, key: str, *, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, f"must be a number, got {value!r}")
        if not np.isfinite(value) or (positive and value <= 0):
            raise self.fail(key, f"must be a finite number{' > 0' if positive else ''}")
        return float(value)

    def vector(self, value: object, key: str, length: int | None = 3) -> FloatArray:
        if not isinstance(value, list | tuple) or (length is not None and len(value) != length):
            size = f"{length} " if length is not None else ""
            raise self.fail(key, f"must be a list of {size}numbers, got {value!r}")
        out = np.array([self.number(v, f"{key}[{i}]") for i, v in enumerate(value)])
        out.setflags(write=False)
        return out

    def text(self, value: object, key: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(key, f"must be a non-empty string, got {value!r}")
        return value

    def geofence(self, value: object, key: str) -> tuple[FloatArray, FloatArray] | None:
        if value is None:
            return None
        fence = self.obj(value, key)
        lo = self.vector(fence.get("min"), f"{key}.min")
        hi = self.vector(fence.get("max"), f"{key}.max")
        if np.any(hi < lo):
            raise self.fail(key, f"max {hi.tolist()} is below min {lo.tolist()}")
        return lo, hi

    def obstacles(self, value: object, key: str) -> tuple[Obstacle, ...]:
        if value is None:
            return ()
        if not isinstance(value, list):
            raise self.fail(key, "must be a list")
        out: list[Obstacle] = []
        for k, entry in enumerate(value):
            where = f"{key}[{k}]"
            try:
                out.append(from_scene(self.obj(entry, where)))
            except SceneFormError as exc:
                raise self.fail(f"{where}.{exc.key}" if exc.key else where, exc.message) from None
        return tuple(out)

    def per_vehicle(self, value: object, key: str, n: int) -> FloatArray:
        out = self.vector(value, key, n)
        if np.any(out < 0):
            raise self.fail(key, "limits must be >= 0")
        return out


def _names(reader: _Reader, value: object, key: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not value:
        raise reader.fail(key, "must be a non-empty list of vehicle names")
    names = tuple(reader.text(v, f"{key}[{i}]") for i, v in enumerate(value))
    if len(set(names)) != len(names):
        raise reader.fail(key, "a vehicle name appears more than once")
    return names


def read_scene(path: Path) -> Scene:
    """Read scene.json (format fleetsync.scene/1).

    Raises
    ------
    RunDataError
        The file is unreadable, not JSON, of another format, or a key has the wrong type;
        the message names the file and the key.
    """
    r = _Reader(path)
    doc = r.obj(read_json(path), "document")
    if doc.get("format") != SCENE_FORMAT:
        raise r.fail("format", f"must be {SCENE_FORMAT!r}, got {doc.get('format')!r}")
    names = _names(r, doc.get("names"), "names")
    n = len(names)
    clearance = doc.get("clearance_m")
    qos = doc.get("qos_window_s")
    limits = None
    if doc.get("limits") is not None and doc.get("planning_limits") is not None:
        phys = r.obj(doc["limits"], "limits")
        plan = r.obj(doc["planning_limits"], "planning_limits")
        limits = Limits(
            r.per_vehicle(phys.get("v_max_mps"), "limits.v_max_mps", n),
            r.per_vehicle(phys.get("a_max_mps2"), "limits.a_max_mps2", n),
            r.per_vehicle(plan.get("v_min_mps"), "planning_limits.v_min_mps", n),
            r.per_vehicle(plan.get("v_max_mps"), "planning_limits.v_max_mps", n),
            r.per_vehicle(plan.get("a_max_mps2"), "planning_limits.a_max_mps2", n),
        )
    return Scene(
        mission=r.text(doc.get("mission", "mission"), "mission"),
        names=names,
        clearance_m=None
        if clearance is None
        else r.number(clearance, "clearance_m", positive=True),
        geofence=r.geofence(doc.get("geofence"), "geofence"),
        obstacles=r.obstacles(doc.get("obstacles"), "obstacles"),
        qos_window_s=None if qos is None else r.number(qos, "qos_window_s", positive=True),
        limits=limits,
    )


def read_legacy_mission(path: Path) -> Scene:
    """The scene facts of a run folder written before scene.json: its resolved mission.yaml.

    Only plain keys are read (``name``, ``vehicles[].name``, ``clearance``, ``geofence``,
    ``obstacles``, ``network.qos_window_s``, ``vehicles[].limits`` and
    ``vehicles[].planning_limits``), with plain YAML and no mission schema; a key that is
    absent is unknown (None), except limits, which are all given or not shown.

    Raises
    ------
    RunDataError
        The file is not YAML, or a key has the wrong type.
    """
    import yaml

    r = _Reader(path)
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise RunDataError(path, f"cannot read: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise RunDataError(path, f"not valid YAML{where}") from None
    doc = r.obj(doc, "document")
    vehicles = doc.get("vehicles")
    if not isinstance(vehicles, list) or not vehicles:
        raise r.fail("vehicles", "must be a non-empty list")
    entries = [r.obj(v, f"vehicles[{i}]") for i, v in enumerate(vehicles)]
    names = _names(r, [v.get("name") for v in entries], "vehicles[].name")
    limits = None
    try:
        phys = [r.obj(v["limits"], f"vehicles[{i}].limits") for i, v in enumerate(entries)]
        plan = [r.obj(v["planning_limits"], f"vehicles[{i}].planning_limits")
                for i, v in enumerate(entries)]  # fmt: skip

        def column(rows: list[Mapping[str, object]], key: str, where: str) -> FloatArray:
            return r.per_vehicle([row[key] for row in rows], where, len(rows))

        limits = Limits(
            column(phys, "v_max", "vehicles[].limits.v_max"),
            column(phys, "a_max", "vehicles[].limits.a_max"),
            column(plan, "v_min", "vehicles[].planning_limits.v_min"),
            column(plan, "v_max", "vehicles[].planning_limits.v_max"),
            column(plan, "a_max", "vehicles[].planning_limits.a_max"),
        )
    except KeyError:
        limits = None  # a hand-written file without limits: the charts show no limit lines
    network = doc.get("network")
    qos = r.obj(network, "network").get("qos_window_s") if network is not None else None
    clearance = doc.get("clearance")
    return Scene(
        mission=r.text(doc.get("name", "mission"), "name"),
        names=names,
        clearance_m=None if clearance is None else r.number(clearance, "clearance", positive=True),
        geofence=r.geofence(doc.get("geofence"), "geofence"),
        obstacles=r.obstacles(doc.get("obstacles"), "obstacles"),
        qos_window_s=None if qos is None else r.number(qos, "network.qos_window_s", positive=True),
        limits=limits,
    )
