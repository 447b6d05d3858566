"""The run folder: where a command writes its results, atomically.

Every file is written to a hidden temporary file in the same folder and renamed into place
(``os.replace`` is atomic on POSIX), so an interrupted run leaves each file either complete
or absent. A folder that already holds results is not overwritten without ``force``.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fleetsync.mission.atomicfile import SavesFigure, atomic_write, writable_folder, write_figure
from fleetsync.mission.errors import BadInput

if TYPE_CHECKING:
    from fleetsync.mission.figureproc import FigureProcess
    from fleetsync.mission.spec import Mission

__all__ = ["SCENE_FORMAT", "RunFolder", "atomic_write", "scene_document"]

#: The format tag of scene.json, the viewer's contract with the mission layer.
SCENE_FORMAT = "fleetsync.scene/1"


def scene_document(m: Mission) -> dict[str, object]:
    """scene.json: what a viewer of the run folder needs to know of the mission, and no more.

    The viewer (``web``) reads this small file instead of the mission schema, so a change of
    the schema never makes a run folder unviewable. Keys (SI units; README, "Files a run
    writes"): ``format`` ("fleetsync.scene/1"), ``mission`` (name), ``names`` (vehicles in
    mission order), ``clearance_m`` (E of (3)), ``geofence`` ({"min", "max"} corners or
    null), ``obstacles`` (each the scene form of its shape,
    :meth:`fleetsync.geometry.obstacles.Obstacle.to_scene`: {"type": "sphere", "center",
    "radius"}, {"type": "box", "center", "size"}, {"type": "cylinder", "center", "radius",
    "height"}, {"type": "capsule", "a", "b", "radius"}, ...),
    ``qos_window_s`` (T of (17)), ``limits`` (per vehicle, physical: ``v_max_mps``,
    ``a_max_mps2`` of (1a)-(1b)) and ``planning_limits`` (per vehicle, desired:
    ``v_min_mps``, ``v_max_mps``, ``a_max_mps2``).

    Parameters
    ----------
    m : mission.spec.Mission

    Returns
    -------
    dict
        JSON-ready.
    """
    geofence = None
    if m.geofence is not None:
        geofence = {"min": list(m.geofence.min), "max": list(m.geofence.max)}
    return {
        "format": SCENE_FORMAT,
        "mission": m.name,
        "names": list(m.names),
        "clearance_m": float(m.clearance),
        "geofence": geofence,
        "obstacles": [ob.geometry().to_scene() for ob in m.obstacles],
        "qos_window_s": float(m.network.qos_window_s),
        "limits": {
            "v_max_mps": [v.limits.v_max for v in m.vehicles],
            "a_max_mps2": [v.limits.a_max for v in m.vehicles],
        },
        "planning_limits": {
            "v_min_mps": [v.planning_limits.v_min for v in m.vehicles],
            "v_max_mps": [v.planning_limits.v_max for v in m.vehicles],
            "a_max_mps2": [v.planning_limits.a_max for v in m.vehicles],
        },
    }


def _json_default(value: object) -> object:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


def _finite(value: object) -> object:
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if isinstance(value, np.ndarray):
        return _finite(value.tolist())
    if isinstance(value, float | np.floating):
        return float(value) if np.isfinite(value) else None
    return value


class RunFolder:
    """A folder of results.

    Parameters
    ----------
    path : Path
        The folder; created if missing, and refused (``OutputNotWritable``) if no file can be
        created in it.
    force : bool
        Allow replacing results that are already there.
    """

    def __init__(self, path: str | Path, *, force: bool = False) -> None:
        self.path = Path(path)
        self.force = force
        self._figures: FigureProcess | None = None  # figures_in_background()
        if self.path.exists() and not self.path.is_dir():
            raise BadInput(f"{self.path}: exists and is not a folder")
        writable_folder(self.path)  # refused now, not after the plan

    def write_text(self, name: str, text: str) -> Path:
        target = self.path / name
        with atomic_write(target) as handle:
            handle.write(text)
        return target

    def write_json(self, name: str, data: object) -> Path:
        """Write JSON; NaN and infinities (not JSON) become null."""
        text = json.dumps(_finite(data), indent=2, default=_json_default, allow_nan=False)
        return self.write_text(name, text + "\n")

    def write_npz(self, name: str, **arrays: np.ndarray) -> Path:
        """Write ``name`` (a .npz archive of ``arrays``), uncompressed.

        ``python bench/run.py --cases npz``: a 49-vehicle flight of 30 s (47 MB of arrays)
        took 1.8 s wall / 1.3 s CPU to write compressed, for a file 40 % smaller (28 MB), and
        0.07 s / 0.03 s uncompressed; the viewer also reads it 4 times faster (0.04 s against
        0.18 s). ``np.load`` reads either.
        """
        target = self.path / name
        with atomic_write(target, "wb") as handle:
            np.savez(handle, allow_pickle=True, **arrays)
        return target

    def write_figure(self, name: str, figure: SavesFigure, dpi: int = 90) -> Path:
        """Save a matplotlib Figure as ``figures/NAME.png``
        (:func:`fleetsync.mission.atomicfile.write_figure`)."""
        return write_figure(self.path, name, figure, dpi=dpi)

    def draw_figure(self, name: str, builder: str, *args: object, **kwargs: object) -> None:
        """Write ``figures/NAME.png``, the Figure ``builder(*args, **kwargs)`` returns.

        ``builder`` is ``"module:function"`` (``mission.figureproc.BUILDER_MODULES``).
        Inside :meth:`figures_in_background` the figure is drawn in the folder's figure
        process and is on disk when that block ends; otherwise it is drawn here, now.
        """
        from fleetsync.mission.figureproc import FigureJob, draw

        job = FigureJob(self.path, name, builder, args, kwargs)
        if self._figures is not None:
            self._figures.submit(job)
        else:
            draw(job)

    @contextlib.contextmanager
    def figures_in_background(self, start: bool = True) -> Iterator[None]:
        """Draw the figures of :meth:`draw_figure` in a second process (``mission.figureproc``)
        while the block runs; every one is written when the block ends.

        With ``start`` False (nothing to draw: every stage reused) no process is started.
        When the block raises, the figures asked for are still written, except on an
        interrupt (KeyboardInterrupt, SystemExit), which stops the process; a figure that
        fails raises ``mission.figureproc.FigureError`` (an internal error) at the end, in
        place of a FleetsyncError the block raised (whose files are then not all there).
        """
        from fleetsync.mission.errors import FleetsyncError
        from fleetsync.mission.figureproc import FigureError, FigureProcess

        process = FigureProcess.start() if start and self._figures is None else None
        if process is None:
            yield
            return

        def drain() -> None:  # every figure asked for; an interrupt while waiting stops them
            try:
                process.finish()
            except BaseException as exc:
                if not isinstance(exc, FigureError):
                    process.abort()
                raise

        self._figures = process
        try:
            yield
        except Exception as exc:
            self._figures = None
            try:
                drain()
            except FigureError as failed:
                if isinstance(exc, FleetsyncError):
                    raise failed from exc
            raise
        except BaseException:
            self._figures = None
            process.abort()
            raise
        self._figures = None
        drain()
