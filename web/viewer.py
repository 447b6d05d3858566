"""The mission in a browser: a Viser scene with a timeline, toggles and plots.

The scene (z up) holds a ground grid, the geofence (a rectangle when it pins one axis),
obstacles, each vehicle's planned path in its own colour, the vehicles as small quadrotors
with labels, their trails, their references x_d,i(gamma_i(t)) as pale beads, the
communication links of the current instant and, in red, every pair closer than the
clearance E of (3): a segment between them and a halo around each, a darker red the deeper
inside E (:func:`below_e_rgb`). Red is used for nothing else. Vehicles and halos keep a
minimum size on screen whatever the zoom, and labels that would overlap on screen are
thinned out; the labels of a framed pair, of the followed vehicle and its nearest neighbour
and of the closest pair below E never are.

"Go to closest approach" (and each of the closest pairs of the current instant, listed under
it) frames a pair: the camera is moved to show both vehicles seen across the segment between
them, the rest of the fleet is dimmed, and the segment is drawn with a label naming both
vehicles and its length against E, whether or not the pair is below E.

Clicking a vehicle (or choosing it under "Inspect") shows its state at the current time:
name, position, speed and acceleration (flown, and commanded where logged), tracking error
and nearest neighbour; velocity arrows are a layer.

The panel, docked at the right edge beside the 3D canvas, has play/pause, step, start/end and
loop controls (keys: space, arrows, Home/End),
a time slider with the flagged intervals (separation below E, failures of the flight
verdict) marked under it, a "closest approach" control, a readout naming the closest pair,
the flight verdict, camera views (fit, top, side, follow a vehicle), layer toggles and the
charts of :mod:`fleetsync.web.charts` (folded away while a fleet above CHARTS_PLAYING_MAX plays).

A viewer draws either one scene that every tab shares (a browser that reconnects is sent the
current scene) or, as ``serve`` does, a scene, panel and timeline per tab
(:class:`TabViewers`), so that one tab's seeking does not move another's. The fleet is
one batched mesh (instanced on the client), so a frame is a handful of messages whatever
the fleet size.
"""

from __future__ import annotations

import contextlib
import io
import threading
import time
import webbrowser
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Literal, TypedDict, TypeVar, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fleetsync.web import camera, geometry, pagescript, timeline
from fleetsync.web.charts import VIOLATION_HEX, Analysis, Charts, analyse
from fleetsync.web.rundata import RunData, load_run
from fleetsync.web.verdict import FlightVerdict

if TYPE_CHECKING:
    from typing import TypeAlias

    import viser

    #: The label anchors the viewer sets (some of Viser's).
    _Anchor: TypeAlias = Literal["bottom-center", "bottom-right", "bottom-left"]

    #: What the inspect readout reads at the log times: times, flown speeds and
    #: accelerations (K, n), and the commanded ones when logged.
    _Motion: TypeAlias = tuple[
        NDArray[np.float64],
        NDArray[np.float64],
        NDArray[np.float64],
        tuple[NDArray[np.float64], NDArray[np.float64]] | None,
    ]

_V = TypeVar("_V")


class _Fit(TypedDict):
    """A tab's first fit: the canvas size and camera position it was fitted to."""

    size: tuple[int, int] | None
    position: NDArray[np.float64] | None
    done: bool


__all__ = [
    "LAYERS",
    "LINKS_DEFAULT_MAX",
    "MissionViewer",
    "TabViewers",
    "build_scene",
    "close_server",
    "open_server",
    "serve",
]

#: The layers a user can toggle.
LAYERS = ("paths", "links", "labels", "trails", "references", "velocities")
#: Links are shown by default up to this fleet size (n(n-1)/2 lines above it fill the view).
LINKS_DEFAULT_MAX = 16
#: Trail length behind each vehicle, s, its number of points, and the most trail segments of
#: a whole fleet (a big fleet gets coarser trails: they are most of a frame's bytes).
TRAIL_S = 3.0
TRAIL_POINTS = 16
TRAIL_SEGMENTS_MAX = 200
#: A trail is TRAIL_CHUNKS pieces on a fixed time grid: the pieces already flown are sent
#: once (when time crosses a grid line) and only the newest one, up to the current
#: instant, on every frame; the page rebuilds each changed line node's geometry, so
#: re-sending the whole trail every frame cost about as much as drawing it.
TRAIL_CHUNKS = 3
#: Above this fleet size, only the labels of vehicles in a pair closer than E (and of the
#: followed vehicle) are shown while playing: each shown label is a message per frame.
#: Paused, the thinned-out set of every vehicle's label is shown again.
LABELS_PLAYING_MAX = 16
#: The most segments of all planned paths together (each piece is sampled with 8 to 64, then
#: simplified to PATH_TOLERANCE_PX): a software renderer draws the whole scene on every
#: frame, and each screen-space segment costs it about as much as a hundred triangles
#: (about 40 us: 1500 segments were a quarter of a 64-vehicle frame).
PATH_SEGMENTS_MAX = 1500
#: Largest distance of a drawn path from the planned one, px at the initial framing.
PATH_TOLERANCE_PX = 0.75
#: Playback loop rate, Hz, and how often the charts' time marker follows it, s.
PLAYBACK_FPS = 30.0
PLOT_PERIOD_S = 0.5
#: Smallest on-screen size of a vehicle's arm and of a halo's radius, px.
MIN_ARM_PX = 7.0
MIN_HALO_PX = 12.0
#: Labels closer than this on screen are thinned out, px.
LABEL_SPACING_PX = 46.0
#: Width of Viser's control panel ("large"), px. The panel is docked to the right edge, so
#: the 3D canvas is the window less this width: a software-rendered page draws and reads
#: back 30 % fewer pixels per frame at 1280 px, and composites no panel over the canvas.
PANEL_PX = 24 * 16
#: Above this fleet size the charts are folded away while playing and shown again, marked at
#: the paused time, when playback pauses. A software-rendered page pays about a fifth of
#: every drawn frame for six charts in the panel (64 vehicles: about 120-150 CPU ms per
#: drawn frame with them, 90-125 without); a small fleet's page draws fast enough to keep
#: them and their moving time marker.
CHARTS_PLAYING_MAX = 16
#: Pairs named in the readout at most.
READOUT_PAIRS = 4
#: The closest pairs of the current instant listed in the panel, each a button that frames it.
PAIRS_LISTED = 4
#: The closest approaches of the run listed in the panel, each a button that goes there.
APPROACHES_SHOWN = 4
#: A velocity arrow is as long as the way flown in this time at that velocity, s.
ARROW_S = 0.5
#: Arm of the bodies while a pair is framed, as a fraction of its gap when framed.
FOCUS_ARM = 0.2
#: Fraction of white mixed into the vehicles outside a framed pair (the rest of the fleet
#: dimmed, so that the pair stands out).
DIM_WHITE = 0.7

_LINK_RGB = (90, 120, 200)
_GRID_CELL_RGB = (205, 205, 205)
_GRID_SECTION_RGB = (150, 150, 150)
_CLOSE_RGB = (224, 20, 20)
#: A framed pair that keeps E: its segment, halos and label (not red: nothing is broken).
_FOCUS_RGB = (230, 140, 0)
#: Pairs below E run from light to dark red with how far below E they are: a pair 1 % inside
#: E is _SHALLOW_RGB, one 50 % (or more) inside is _DEEP_RGB, logarithmically in between.
_SHALLOW_RGB = np.array([240.0, 110.0, 110.0])
_DEEP_RGB = np.array([130.0, 0.0, 0.0])
_IDENTITY = (1.0, 0.0, 0.0, 0.0)
_HIDDEN_SCALE = 1e-6  # a batched instance that is not shown
_DEFAULT_FOV = np.deg2rad(75.0)  # Viser's initial vertical field of view (three.js default)
_ASSUMED_WINDOW = (1280.0, 800.0)  # window size assumed before a client reports its canvas
#: How long a new tab's first camera report is waited for to fit its first view, s.
FIT_WAIT_S = 30.0


def _hex(rgb: NDArray[np.uint8]) -> str:
    r, g, b = (int(c) for c in rgb)
    return f"#{r:02x}{g:02x}{b:02x}"


def _nice_step(span: float) -> float:
    """A round grid cell size (1, 2 or 5 times a power of ten) about span / 20."""
    raw = max(span / 20.0, 1e-3)
    power = 10.0 ** np.floor(np.log10(raw))
    for m in (1.0, 2.0, 5.0, 10.0):
        if raw <= m * power:
            return float(m * power)
    return float(10.0 * power)


def _assign(handle: viser.GuiInputHandle[_V], value: _V) -> None:
    """Set a GUI input's value (Viser's setter, which mypy misses: it is not declared next
    to its getter)."""
    setattr(handle, "value", value)  # noqa: B010 (the setter mypy misses)


def _vec3(a: ArrayLike) -> tuple[float, float, float]:
    v = np.asarray(a, dtype=np.float64).reshape(3)
    return (float(v[0]), float(v[1]), float(v[2]))


def _default_layers(run: RunData) -> dict[str, bool]:
    n = run.n_vehicles
    following_error = 0.0
    if run.sim is not None:
        following_error = float(np.max(np.linalg.norm(run.sim.x - run.sim.x_des, axis=-1)))
    return {
        "paths": True,
        "links": run.sim is not None and n <= LINKS_DEFAULT_MAX,
        "labels": True,
        "trails": True,
        "references": run.sim is not None and following_error > 0.05,
        "velocities": False,
    }


def below_e_rgb(distance_m: ArrayLike, clearance_m: float) -> NDArray[np.uint8]:
    """The red of a pair closer than E, darker the deeper inside E it is, shape (..., 3).

    1 % inside E (or less) is the lightest red, 50 % inside (or more) the darkest, on a
    logarithmic scale between (a 7 cm breach of E = 1 m is half-way).
    """
    depth = (clearance_m - np.asarray(distance_m, dtype=np.float64)) / clearance_m
    w = np.clip(np.log10(np.maximum(depth, 1e-6) / 0.01) / np.log10(50.0), 0.0, 1.0)
    rgb = (1.0 - w)[..., None] * _SHALLOW_RGB + w[..., None] * _DEEP_RGB
    return np.asarray(np.round(rgb), dtype=np.uint8)


def line_rgb(rgb: ArrayLike) -> NDArray[np.uint8]:
    """Per-vertex colours of a line node as the page needs them to show rgb (sRGB): it
    takes vertex colours as linear, so an sRGB colour sent as is looks washed out."""
    c = np.asarray(rgb, dtype=np.float64) / 255.0
    return np.asarray(np.round(255.0 * c**2.2), dtype=np.uint8)


def thin_labels(
    screen_xy: NDArray[np.float64],
    spacing: float,
    priority: NDArray[np.intp],
    always: int = 0,
) -> NDArray[np.bool_]:
    """Which labels to show so that no two shown are closer than spacing.

    Greedy in priority order: a label is shown if it is at least spacing from every label
    already shown; the first ``always`` of the priority order are shown whatever their
    spacing (the framed pair, the followed vehicle and its neighbour). Positions and spacing
    in the same unit (pixels, or metres at one scale).

    Parameters
    ----------
    screen_xy : ndarray, shape (n, 2) or (n, 3)
        Label anchor positions.
    spacing : float
    priority : ndarray, shape (n,), int
        Indices in the order labels are considered (a permutation of range(n)).
    always : int
        How many of the first labels in ``priority`` are shown whatever their spacing.

    Returns
    -------
    ndarray, shape (n,), bool
        Which labels are shown.
    """
    shown = np.zeros(len(screen_xy), dtype=bool)
    kept: list[NDArray[np.float64]] = []
    for rank, i in enumerate(priority):
        p = screen_xy[i]
        if rank < always or all(float(np.linalg.norm(p - q)) >= spacing for q in kept):
            shown[i] = True
            kept.append(p)
    return shown


class MissionViewer:
    """The live scene and GUI of one run on one Viser server.

    Create it with :func:`build_scene`. Time is moved by :meth:`seek` (or the GUI slider);
    :meth:`start` runs the playback loop in a background thread.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        run: RunData,
        *,
        gui: bool = True,
        layers: dict[str, bool] | None = None,
        client: viser.ClientHandle | None = None,
        analysis: Analysis | None = None,
    ) -> None:
        self.server = server
        self.client = client
        # a tab of its own (client scene and GUI), or one scene every tab shares
        self._api: viser.ClientHandle | viser.ViserServer = client if client is not None else server
        self.run = run
        self.layers = _default_layers(run)
        for key, value in (layers or {}).items():
            if key not in LAYERS:
                raise ValueError(f"layers: unknown layer {key!r}; layers are {', '.join(LAYERS)}")
            self.layers[key] = bool(value)
        self._lock = threading.RLock()
        self._time = 0.0
        self._playing = False
        self._loop_playback = False
        self._speed = 1.0
        self._plot_time = float("nan")  # the time the readout shows
        self._chart_time = 0.0  # the time the charts' marker shows (nan: none), as built
        self._plot_wall = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.frames_rendered = 0  # scene updates sent so far (for benchmarks)
        self._size = 1.0  # the user's vehicle size factor
        self._meters_per_px = 0.0  # of the most zoomed-out client at the fleet
        self._scale = 1.0  # the body scale last sent
        self._follow: int | None = None
        self._focus: tuple[int, int] | None = None  # the framed pair (i < j)
        self._focus_gap = 1.0  # its distance when it was framed, m
        self._dimmed = False  # whether the bodies' colours are the dimmed ones
        self._pairs_now: list[tuple[int, int, float]] = []  # the pairs the panel lists
        self._inspected: int | None = None  # the vehicle whose state the panel shows
        # times, speeds, accelerations and the commanded ones at the log times, lazily
        self._motion: _Motion | None = None
        self._log_velocity: NDArray[np.float64] | None = None  # v at the log times, lazily
        self._frame = timeline.frame_at(run, 0.0)
        self._oriented = run.sim is not None and run.sim.wxyz is not None
        self._colors = geometry.vehicle_colors(run.n_vehicles)
        self._times = timeline.log_times(run)
        self.analysis = analysis if analysis is not None else analyse(run)
        self.separation = self.analysis.separation
        self.intervals = self._flagged_intervals()
        self._panel_shown = gui
        self._build_scene()
        self.gui = _Panel(self) if gui else None
        if client is not None:
            self._on_connect(client)
        elif gui:
            server.on_client_connect(self._on_connect)
        self._render(0.0, force_plots=True)

    # ------------------------------------------------------------------ state
    @property
    def time(self) -> float:
        """Current mission time shown, s."""
        return self._time

    @property
    def playing(self) -> bool:
        return self._playing

    @property
    def duration_s(self) -> float:
        return self.run.duration_s

    @property
    def speed(self) -> float:
        """Playback speed, mission seconds per wall-clock second."""
        return self._speed

    @speed.setter
    def speed(self, value: float) -> None:
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"speed must be finite and > 0, got {value}")
        self._speed = float(value)
        if self.gui is not None and self.gui.speed.value != self._speed:
            _assign(self.gui.speed, self._speed)

    @property
    def loop(self) -> bool:
        """Whether playback starts over at the end instead of stopping."""
        return self._loop_playback

    @loop.setter
    def loop(self, value: bool) -> None:
        self._loop_playback = bool(value)
        if self.gui is not None and self.gui.loop.value != self._loop_playback:
            _assign(self.gui.loop, self._loop_playback)

    @property
    def vehicle_scale(self) -> float:
        """Scale of the vehicle meshes as sent: the size factor, or more to keep MIN_ARM_PX."""
        return self._scale

    def vehicle_positions(self) -> NDArray[np.float64]:
        """Positions (n, 3) of the vehicles as last sent to the scene, m."""
        return np.array(self._bodies.batched_positions, dtype=np.float64)

    def layer_visible(self, layer: str) -> bool:
        """Whether a layer ("paths", "links", ...) is shown."""
        if layer not in LAYERS:
            raise ValueError(f"layer must be one of {', '.join(LAYERS)}, got {layer!r}")
        return self.layers[layer]

    def current_frame(self) -> timeline.Frame:
        return self._frame

    def charts_shown(self) -> bool:
        """Whether the panel shows its charts now (CHARTS_PLAYING_MAX folds them away while a
        big fleet plays)."""
        return self.gui is not None and not self.gui.plots.folded

    def labels_shown(self) -> list[str]:
        """Names whose labels are visible now."""
        return [self.run.names[i] for i, lab in enumerate(self._labels) if lab.visible]

    # ------------------------------------------------------------------ control
    def seek(self, t: float) -> None:
        """Show mission time t (clamped to [0, duration]), s."""
        t = float(np.clip(t, 0.0, self.duration_s))
        if self.gui is not None and self.gui.time.value != t:
            _assign(self.gui.time, t)  # its callback renders, and every client sees it
        else:
            self._render(t)

    def play(self) -> None:
        """Start playback (from the beginning if at the end)."""
        with self._lock:
            if self._time >= self.duration_s - 1e-9:
                self.seek(0.0)
            self._playing = True
            if self.gui is not None:
                self.gui.show_playing(True)
            self._update_plots(force=True)  # the charts' marker is the page's while playing
            if self.gui is not None and self.run.n_vehicles > CHARTS_PLAYING_MAX:
                self.gui.plots.fold(True)

    def pause(self) -> None:
        with self._lock:
            was_playing, self._playing = self._playing, False
            if self.gui is not None:
                self.gui.show_playing(False)
            if was_playing and self.run.n_vehicles > LABELS_PLAYING_MAX:
                self._render(self._time)  # every label again (LABELS_PLAYING_MAX)
            self._update_plots(force=True)  # marked at the paused time before they unfold
            if self.gui is not None:
                self.gui.plots.fold(False)

    def step(self, count: int = 1) -> None:
        """Pause and move count samples of the timeline forward (negative: back)."""
        with self._lock:
            self.pause()
            times, t = self._times, self._time
            if count > 0:  # the count-th sample after t
                k = int(np.searchsorted(times, t + 1e-9, side="right")) + count - 1
            else:  # the |count|-th sample before t
                k = int(np.searchsorted(times, t - 1e-9, side="left")) + count
            self.seek(float(times[int(np.clip(k, 0, len(times) - 1))]))

    def closest_approach(self) -> tuple[float, str, str, float] | None:
        """The closest approach of the run: (t s, name, name, distance m); None for one vehicle."""
        if self.separation is None:
            return None
        t, i, j, d = self.separation.closest
        return t, self.run.names[i], self.run.names[j], d

    def go_to_closest_approach(self, client: viser.ClientHandle | None = None) -> float:
        """Pause at the closest approach of the run and frame its pair (:meth:`frame_pair`)
        in one tab's camera (every tab's if client is None); t = 0 for one vehicle.

        Returns the time, s.
        """
        best = self.separation.closest if self.separation is not None else None
        if best is None:
            self.pause()
            self.seek(0.0)
            return 0.0
        return self.go_to_approach(best[0], best[1], best[2], client)

    def go_to_approach(
        self, t: float, a: int | str, b: int | str, client: viser.ClientHandle | None = None
    ) -> float:
        """Pause at time t and frame the pair a-b there (:meth:`frame_pair`); returns t, s."""
        self.pause()
        self.seek(t)
        self.frame_pair(a, b, client)
        self._update_plots(force=True)
        return self._time

    @property
    def inspected(self) -> str | None:
        """The name of the vehicle whose state the panel shows, or None."""
        return None if self._inspected is None else self.run.names[self._inspected]

    def inspect(self, name: str | None) -> None:
        """Show one vehicle's state in the panel (None: none), as a click on it does."""
        if name is not None and name not in self.run.names:
            raise ValueError(f"no vehicle {name!r}; vehicles are {', '.join(self.run.names)}")
        with self._lock:
            self._inspected = None if name is None else self.run.names.index(name)
            if self.gui is not None:
                if self.gui.inspect.value != (name or "none"):
                    _assign(self.gui.inspect, name or "none")  # its callback comes back here
                    return
                self.gui.show_inspect(self._frame)

    def _on_body_click(self, event: viser.SceneNodePointerEvent[viser.BatchedMeshHandle]) -> None:
        """A click on the fleet: the vehicle hit (Viser's instance, else the one nearest
        the click's ray) is inspected."""
        index = getattr(event, "instance_index", None)
        if index is None or not 0 <= int(index) < self.run.n_vehicles:
            origin = np.asarray(event.ray_origin, dtype=np.float64)
            ray = np.asarray(event.ray_direction, dtype=np.float64)
            ray = ray / max(float(np.linalg.norm(ray)), 1e-12)
            rel = self._frame.x - origin
            along = np.clip(rel @ ray, 0.0, None)
            index = int(np.argmin(np.linalg.norm(rel - along[:, None] * ray, axis=1)))
        self.inspect(self.run.names[int(index)])

    def inspect_text(self, frame: timeline.Frame | None = None) -> str:
        """The inspected vehicle at an instant (the current one by default), as HTML: name,
        time, position, speed, acceleration (flown, and commanded where logged), tracking
        error and nearest neighbour. Empty when no vehicle is inspected."""
        if self._inspected is None:
            return ""
        frame = self._frame if frame is None else frame
        run, i = self.run, self._inspected
        if self._motion is None:
            times = self._times
            self._motion = (
                times, *timeline.speeds_and_accels(run, times),
                timeline.commanded_speeds_and_accels(run),
            )  # fmt: skip
        times, speed, accel, commanded = self._motion
        k = int(
            np.clip(np.searchsorted(times, frame.t + 1e-9, side="right") - 1, 0, len(times) - 1)
        )
        x = frame.x[i]
        rows = [
            f"<b>{run.names[i]}</b> at t = {frame.t:.2f} s",
            f"position ({x[0]:.2f}, {x[1]:.2f}, {x[2]:.2f}) m",
            f"speed {speed[k, i]:.2f} m/s flown"
            + ("" if commanded is None else f", {commanded[0][k, i]:.2f} m/s commanded"),
            f"acceleration {accel[k, i]:.2f} m/s^2 flown"
            + ("" if commanded is None else f", {commanded[1][k, i]:.2f} m/s^2 commanded"),
        ]
        if run.sim is not None:
            error = float(np.linalg.norm(frame.x_des[i] - x))
            rows.append(f"tracking error ||x_d - x|| {error:.3f} m")
        if run.n_vehicles > 1:
            d = np.linalg.norm(frame.x - x, axis=1)
            d[i] = np.inf
            j = int(np.argmin(d))
            e = run.clearance_m
            against = "" if e is None else (f" &lt; E = {e:g} m" if d[j] < e else f", E = {e:g} m")
            rows.append(f"nearest {run.names[j]} {d[j]:.2f} m{against}")
        return '<div style="font-size:0.85em">' + "<br>".join(rows) + "</div>"

    @property
    def focus(self) -> tuple[str, str] | None:
        """The names of the framed pair, or None."""
        if self._focus is None:
            return None
        return self.run.names[self._focus[0]], self.run.names[self._focus[1]]

    def pairs_now(self, count: int = PAIRS_LISTED) -> list[tuple[str, str, float]]:
        """The count closest pairs at the current time: (name, name, distance m), closest
        first."""
        names = self.run.names
        return [(names[i], names[j], d) for i, j, d in timeline.nearest_pairs(self._frame.x, count)]

    def frame_pair(
        self, a: int | str, b: int | str, client: viser.ClientHandle | None = None
    ) -> None:
        """Frame two vehicles: the camera of one tab (every tab's if None) is moved to show
        both, seen across the segment between them, the rest of the fleet is dimmed, and the
        segment is drawn with its length, both names and how it stands against E, whether
        or not the pair is below E (until another view is chosen). Following stops.
        """
        i, j = (self.run.names.index(v) if isinstance(v, str) else int(v) for v in (a, b))
        if i == j or not (0 <= i < self.run.n_vehicles and 0 <= j < self.run.n_vehicles):
            raise ValueError(f"a pair needs two different vehicles, got {a!r} and {b!r}")
        with self._lock:
            self._focus = (min(i, j), max(i, j))
            self._focus_gap = float(np.linalg.norm(self._frame.x[i] - self._frame.x[j]))
            if self._follow is not None:
                self.follow(None)
            self._render(self._time)
            x = self._frame.x
            for c in [client] if client is not None else self._clients():
                self._point_at_pair(c, x[i], x[j])

    def _point_at_pair(
        self, c: viser.ClientHandle, p: NDArray[np.float64], q: NDArray[np.float64]
    ) -> None:
        """One tab's camera on the segment p-q, seen across it from its current side."""
        try:
            width, height = float(c.camera.image_width), float(c.camera.image_height)
            here = np.asarray(c.camera.look_at) - np.asarray(c.camera.position)
            fov = float(c.camera.fov)
        except AssertionError:  # a tab that has not reported its camera yet (Viser)
            width, height = self._assumed_canvas()
            here, fov = np.asarray(camera.VIEWS["fit"]), float(_DEFAULT_FOV)
        if width < 2 or height < 2:
            width, height = self._assumed_canvas()
        gap = float(np.linalg.norm(q - p))
        pose = camera.frame_pair(
            p, q, here, fov_rad=fov, width_px=width, height_px=height,
            radius_m=max(0.75 * gap, 2.0 * self._arm),
        )  # fmt: skip
        with c.atomic():
            c.camera.up_direction = (0.0, 0.0, 1.0)
            c.camera.position = pose.position
            c.camera.look_at = pose.look_at

    def tick(self, wall_dt: float) -> None:
        """Advance playback by wall_dt seconds of wall-clock time (times the speed)."""
        with self._lock:
            if self._playing:
                t = self._time + wall_dt * self._speed
                if t >= self.duration_s and self._loop_playback:
                    t = 0.0
                t = min(t, self.duration_s)
                self.seek(t)
                if t >= self.duration_s:
                    self.pause()
            self._update_plots(force=False)

    def start(self, fps: float = PLAYBACK_FPS) -> None:
        """Run the playback loop at fps in a daemon thread until :meth:`stop`."""
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be finite and > 0 Hz, got {fps}")
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(
            target=self._loop, args=(1.0 / fps,), name="fleetsync-playback", daemon=True
        )
        self._thread.start()

    def stop(self) -> None:
        """Stop the playback loop (the scene stays)."""
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None and thread.is_alive():
            thread.join(timeout=5.0)

    def set_layer(self, layer: str, visible: bool) -> None:
        """Show or hide a layer."""
        if layer not in LAYERS:
            raise ValueError(f"layer must be one of {', '.join(LAYERS)}, got {layer!r}")
        with self._lock:
            self.layers[layer] = bool(visible)
            toggle = self.gui.toggles.get(layer) if self.gui is not None else None
            if toggle is not None and toggle.value != bool(visible):
                _assign(toggle, bool(visible))
                return  # the checkbox callback comes back here
            self._render(self._time)

    def set_vehicle_size(self, factor: float) -> None:
        """Scale the vehicles (and their references) by factor; MIN_ARM_PX still holds."""
        if not (np.isfinite(factor) and factor > 0):
            raise ValueError(f"vehicle size must be finite and > 0, got {factor}")
        with self._lock:
            self._size = float(factor)
            self._render(self._time)

    def follow(self, name: str | None) -> None:
        """Keep every tab's camera on a vehicle (None: free camera)."""
        if name is not None and name not in self.run.names:
            raise ValueError(f"no vehicle {name!r}; vehicles are {', '.join(self.run.names)}")
        with self._lock:
            self._follow = None if name is None else self.run.names.index(name)
            if self.gui is not None and self.gui.follow.value != (name or "none"):
                _assign(self.gui.follow, name or "none")  # its callback comes back here
                return
            self._render(self._time)

    def set_view(self, view: str, client: viser.ClientHandle | None = None) -> None:
        """Point one tab's camera (every tab's if client is None) at the fleet.

        view is "fit" (the whole scene beside the panel), "top" or "side"; a framed pair
        (:meth:`frame_pair`) is released and the fleet shown undimmed again.
        """
        if view not in camera.VIEWS:
            raise ValueError(f"view must be one of {', '.join(camera.VIEWS)}, got {view!r}")
        if self._focus is not None:  # the whole fleet again
            with self._lock:
                self._focus = None
                self._render(self._time)
        clients = [client] if client is not None else self._clients()
        for c in clients:
            width, height = c.camera.image_width or 0, c.camera.image_height or 0
            if width < 2 or height < 2:
                width, height = (int(v) for v in self._assumed_canvas())
            # the canvas a tab reports is beside the docked panel: all of it is free
            pose = camera.frame_sphere(
                self._center, self._radius, camera.VIEWS[view],
                fov_rad=float(c.camera.fov or _DEFAULT_FOV), width_px=width, height_px=height,
            )  # fmt: skip
            with c.atomic():
                c.camera.up_direction = (0.0, 0.0, 1.0)
                # Viser moves look_at with the position: position first, then look_at
                c.camera.position = pose.position
                c.camera.look_at = pose.look_at

    def _loop(self, period: float) -> None:
        last = time.monotonic()
        next_at = last
        while not self._stop.is_set():
            next_at += period
            self._stop.wait(max(0.0, next_at - time.monotonic()))
            now = time.monotonic()
            if now - next_at > 1.0:  # fell far behind (suspended): do not catch up
                next_at = now
            self.tick(now - last)
            last = now

    # ------------------------------------------------------------------ clients
    def _clients(self) -> list[viser.ClientHandle]:
        """The tabs this viewer draws for: its own, or every connected one."""
        if self.client is not None:
            return [self.client]
        return list(self.server.get_clients().values())

    def _on_connect(self, client: viser.ClientHandle) -> None:
        """Fit the tab's first view to the canvas it reports (the window less the panel,
        whatever its size), and again while that canvas changes (the page reports the
        whole window first and the canvas beside the docked panel a moment later) until the
        user moves the camera. The page reports its camera when it connects, possibly
        before this callback is registered, and then only when the camera or canvas
        changes, so the report is also polled for FIT_WAIT_S."""
        lock = threading.Lock()
        fitted: _Fit = {"size": None, "position": None, "done": False}

        def fit_once() -> None:
            with lock:
                if fitted["done"]:
                    return
                try:
                    size = (int(client.camera.image_width), int(client.camera.image_height))
                    position = np.asarray(client.camera.position, dtype=np.float64)
                except AssertionError:  # not reported yet (Viser)
                    return
                if size[0] < 2 or size == fitted["size"]:
                    return
                if fitted["position"] is not None and not np.allclose(
                    position, fitted["position"], atol=1e-6
                ):  # the user moved the camera: leave it where it is
                    fitted["done"] = True
                    return
                self.set_view("fit", client)  # the tab's own size is known now
                fitted["size"] = size
                fitted["position"] = np.asarray(client.camera.position, dtype=np.float64)

        def on_camera(_: viser.CameraHandle) -> None:
            fit_once()
            self._camera_moved()

        def poll() -> None:
            deadline = time.monotonic() + FIT_WAIT_S
            while not fitted["done"] and time.monotonic() < deadline:
                fit_once()
                if self._stop.wait(0.1):
                    return

        client.camera.on_update(on_camera)
        threading.Thread(target=poll, name="fleetsync-first-fit", daemon=True).start()

    def _camera_moved(self) -> None:
        """Recompute metres per pixel (most zoomed-out tab) and resize what must stay visible."""
        worst = 0.0
        for c in self._clients():
            cam = c.camera
            try:  # at the point the tab looks at (the fleet, a followed or framed vehicle)
                distance = float(np.linalg.norm(np.asarray(cam.position) - cam.look_at))
                height = float(cam.image_height)
            except AssertionError:  # a tab that has not reported its camera yet (Viser)
                continue
            if height > 1:
                worst = max(worst, camera.meters_per_pixel(distance, float(cam.fov), height))
        if worst > 0 and abs(worst - self._meters_per_px) > 0.05 * max(self._meters_per_px, 1e-9):
            with self._lock:
                self._meters_per_px = worst
                self._render(self._time)

    # ------------------------------------------------------------------ scene
    def _flagged_intervals(self) -> list[tuple[float, float, str]]:
        """(t_start, t_end, what) of separation below E and of the verdict's failures, s."""
        out: list[tuple[float, float, str]] = []
        if self.separation is not None and self.run.clearance_m is not None:
            for t0, t1 in timeline.below_intervals(
                self.separation.t, self.separation.d, self.run.clearance_m
            ):
                out.append((t0, t1, "separation below E"))
        verdict = self.run.verdict
        if verdict is not None:
            for iv in verdict.intervals:
                out.append((iv.t_start_s, iv.t_end_s, verdict.label_of(iv.key)))
        return sorted(out)

    def _build_scene(self) -> None:
        run, scene = self.run, self._api.scene
        scene.set_up_direction("+z")
        pieces = sum(tr.n_pieces for tr in run.trajectories)
        per_piece = int(np.clip(PATH_SEGMENTS_MAX // max(pieces, 1), 8, 64))
        paths = [geometry.sample_path(tr, per_piece) for tr in run.trajectories]
        everything = np.concatenate([*paths, run.sim.x.reshape(-1, 3)] if run.sim else paths)
        lo, hi = geometry.scene_bounds(everything, run.geofence)
        span = float(max(np.max(hi[:2] - lo[:2]), 1.0))
        radius = float(max(0.5 * np.linalg.norm(hi - lo), 1.0))
        tolerance = PATH_TOLERANCE_PX * self._initial_meters_per_px(0.5 * (lo + hi), radius)
        paths = [geometry.simplify_polyline(p, tolerance) for p in paths]
        arm = float(np.clip(0.02 * span, 0.2, 1.5))
        if run.clearance_m is not None:
            arm = min(arm, 0.5 * run.clearance_m)
        self._arm = arm
        center = 0.5 * (lo + hi)
        self._center = center
        self._radius = radius

        ground_z = min(0.0, float(lo[2]))
        cell = _nice_step(span)
        size = float(np.ceil(1.3 * span / cell) * cell)
        # the ground grid as line segments (a few dozen): Viser's shader grid shades every
        # pixel it covers, about a fifth of a software-rendered frame at the default framing
        cells, sections = geometry.grid_segments(
            (float(center[0]), float(center[1]), ground_z), size, cell, 5
        )
        if len(cells):
            scene.add_line_segments(
                "/ground/cells", cells, _GRID_CELL_RGB, thickness=1.0, thickness_units="screen"
            )
        scene.add_line_segments(
            "/ground/sections", sections, _GRID_SECTION_RGB, thickness=1.0,
            thickness_units="screen",
        )  # fmt: skip
        fence = geometry.box_edges(*run.geofence) if run.geofence is not None else None
        if fence is not None and len(fence):
            scene.add_line_segments(
                "/geofence", fence, (120, 120, 120), thickness=1.5, thickness_units="screen"
            )
        self._add_obstacles()

        segments = [geometry.polyline_segments(p) for p in paths]
        colors = np.concatenate(
            [np.broadcast_to(self._pale(i), (len(s), 2, 3)) for i, s in enumerate(segments)]
        )
        self._paths = scene.add_line_segments(
            "/paths",
            np.concatenate(segments),
            colors,
            thickness=2.0,
            thickness_units="screen",
            visible=self.layers["paths"],
        )

        n = run.n_vehicles
        vertices, faces = geometry.quadrotor_mesh(arm)
        x0 = self._frame.x
        self._bodies = scene.add_batched_meshes_simple(
            "/fleet/bodies",
            vertices,
            faces,
            batched_wxyzs=np.tile(_IDENTITY, (n, 1)),
            batched_positions=x0,
            batched_scales=np.ones(n),
            batched_colors=self._colors,
            side="double",
            cast_shadow=False,
            receive_shadow=False,
        )
        self._label_offset = np.array([0.0, 0.0, 1.6 * arm])
        self._labels = [
            scene.add_label(
                f"/fleet/labels/{i}",
                name,
                position=_vec3(x0[i] + self._label_offset),
                anchor="bottom-center",
                visible=False,
            )
            for i, name in enumerate(run.names)
        ]

        # a shaft at least 1.5 px thick at the first framing (its radius is in metres)
        shaft = max(0.12 * arm, 1.5 * self._initial_meters_per_px(center, radius))
        self._arrows = scene.add_arrows(
            "/velocities", np.zeros((1, 2, 3)), np.broadcast_to(self._colors[0], (1, 3)).copy(),
            shaft_radius=shaft, head_radius=3.0 * shaft, head_length=6.0 * shaft,
            visible=False,
        )  # fmt: skip
        self._bodies.on_click(self._on_body_click)
        self._references = None
        if run.sim is not None:
            rv, rf = geometry.sphere_mesh(0.25 * arm, rings=4, segments=8)
            self._references = scene.add_batched_meshes_simple(
                "/references",
                rv,
                rf,
                batched_wxyzs=np.tile(_IDENTITY, (n, 1)),
                batched_positions=self._frame.x_des,
                batched_scales=np.ones(n),
                batched_colors=np.stack([self._pale(i) for i in range(n)]),
                cast_shadow=False,
                receive_shadow=False,
                visible=self.layers["references"],
            )
        empty = np.zeros((1, 2, 3))
        # the newest piece of every trail (up to now), then the older pieces
        self._trail_nodes = [
            scene.add_line_segments(
                f"/trails/{k}", empty, (0, 0, 0), thickness=3.0, thickness_units="screen",
                visible=False,
            )
            for k in range(TRAIL_CHUNKS)
        ]  # fmt: skip
        self._trails = self._trail_nodes[0]
        self._trail_chunk_of = [-1] * TRAIL_CHUNKS  # the piece each node shows (-1: none)
        self._trail_colored = [False] * TRAIL_CHUNKS
        self._links = scene.add_line_segments(
            "/links", empty, _LINK_RGB, thickness=1.5, thickness_units="screen", visible=False
        )

        # per-vertex colours from the start: the page keeps a line node's uniform colour
        # and draws it white once per-vertex colours replace it
        def vertex(rgb: ArrayLike) -> NDArray[np.uint8]:
            return np.broadcast_to(line_rgb(rgb), (1, 2, 3)).copy()

        self._close = scene.add_line_segments(
            "/close_pairs", empty, vertex(_CLOSE_RGB), thickness=5.0, thickness_units="screen",
            visible=False,
        )  # fmt: skip
        # the framed pair: its segment (over the close pairs' own) and its length and names
        self._pair_segment = scene.add_line_segments(
            "/pair/segment", empty, vertex(_FOCUS_RGB), thickness=6.0, thickness_units="screen",
            visible=False,
        )  # fmt: skip
        self._pair_label = scene.add_label(
            "/pair/label", "", position=(0.0, 0.0, 0.0), anchor="top-center", visible=False,
            font_screen_scale=1.15,
        )  # fmt: skip
        self._halos = None
        self._halo_radius = 0.0
        if run.clearance_m is not None:
            # radius E/2: two halos overlap exactly when their vehicles are closer than E
            self._halo_radius = 0.5 * run.clearance_m
            hv, hf = geometry.sphere_mesh(self._halo_radius)
            self._halos = scene.add_batched_meshes_simple(
                "/close_halos",
                hv,
                hf,
                batched_wxyzs=np.tile(_IDENTITY, (n, 1)),
                batched_positions=x0,
                batched_scales=np.full(n, _HIDDEN_SCALE),
                batched_colors=np.tile(np.array(_CLOSE_RGB, dtype=np.uint8), (n, 1)),
                opacity=0.35,
                cast_shadow=False,
                receive_shadow=False,
                visible=False,
            )
        segments_per_trail = int(np.clip(TRAIL_SEGMENTS_MAX // n, 3, TRAIL_POINTS - 1))
        self._trail_steps = max(1, segments_per_trail // TRAIL_CHUNKS)  # segments per piece
        self._trail_colors = np.broadcast_to(
            self._colors[:, None, None, :], (n, self._trail_steps, 2, 3)
        ).reshape(-1, 2, 3)
        self._label_visible = np.zeros(n, dtype=bool)

        pose = self._initial_pose(center, self._radius)
        if self.client is None:  # a tab of its own is framed when it reports its size
            self.server.initial_camera.look_at = pose.look_at
            self.server.initial_camera.position = pose.position
        self._meters_per_px = self._initial_meters_per_px(center, self._radius)

    def _initial_pose(self, center: NDArray[np.float64], radius: float) -> camera.CameraPose:
        return camera.frame_sphere(
            center, radius, camera.VIEWS["fit"], fov_rad=float(_DEFAULT_FOV),
            width_px=self._assumed_canvas()[0], height_px=self._assumed_canvas()[1],
        )  # fmt: skip

    def _assumed_canvas(self) -> tuple[float, float]:
        """The 3D canvas assumed before a tab reports its own: the window less the docked
        panel, px."""
        width, height = _ASSUMED_WINDOW
        return (width - PANEL_PX if self._panel_shown else width, height)

    def _initial_meters_per_px(self, center: NDArray[np.float64], radius: float) -> float:
        """Metres per pixel at the fleet for the initial framing (before a tab reports)."""
        pose = self._initial_pose(center, radius)
        return camera.meters_per_pixel(
            float(np.linalg.norm(np.asarray(pose.position) - center)),
            float(_DEFAULT_FOV),
            self._assumed_canvas()[1],
        )

    def _pale(self, i: int) -> NDArray[np.uint8]:
        """The vehicle's colour mixed with white, for its planned path and reference."""
        return (0.55 * self._colors[i] + 0.45 * 255).astype(np.uint8)

    def _add_obstacles(self) -> None:
        """Every obstacle as its own mesh (``Obstacle.mesh``, world coordinates)."""
        scene = self._api.scene
        color = (150, 130, 110)
        for k, ob in enumerate(self.run.obstacles):
            v, f = ob.mesh()
            scene.add_mesh_simple(
                f"/obstacles/{k}",
                v.astype(np.float32),
                f.astype(np.uint32),
                color=color,
                opacity=0.6,
            )

    # ------------------------------------------------------------------ per frame
    def _set_segments(
        self, handle: viser.LineSegmentsHandle, points: NDArray[np.float64], show: bool
    ) -> None:
        if show and len(points):
            # Viser stores them at its precision (float32 by default), cast on assignment
            handle.points = cast("NDArray[np.float32]", points)
            handle.visible = True
        elif handle.visible:
            handle.visible = False

    def _screen_scale(self) -> float:
        """Body scale: the user's factor, at least MIN_ARM_PX on the most zoomed-out tab.

        A framed pair shrinks the bodies to an arm of FOCUS_ARM of the pair's gap when it
        was framed, so that the gap between two close vehicles is seen, not their rotors.
        """
        size = self._size
        if self._focus is not None:
            size = min(size, FOCUS_ARM * self._focus_gap / self._arm)
        floor = MIN_ARM_PX * self._meters_per_px / self._arm
        return float(max(size, floor))

    def _update_labels(self, frame: timeline.Frame) -> None:
        n = self.run.n_vehicles
        show = np.zeros(n, dtype=bool)
        if self.layers["labels"]:
            close: list[int] = []
            if len(frame.close):  # the closest pair first
                gap = np.linalg.norm(
                    frame.x[frame.close[:, 0]] - frame.x[frame.close[:, 1]], axis=1
                )
                close = frame.close[np.argsort(gap)].ravel().tolist()
            # never thinned away: the framed pair, the followed vehicle and its nearest
            # neighbour, and the closest pair below E
            kept = list(self._focus or ())
            if self._inspected is not None:
                kept.append(self._inspected)
            if self._follow is not None:
                kept.append(self._follow)
                if n > 1:
                    d = np.linalg.norm(frame.x - frame.x[self._follow], axis=1)
                    d[self._follow] = np.inf
                    kept.append(int(np.argmin(d)))
            kept = list(dict.fromkeys([*kept, *close[:2]]))
            rest = [] if self._playing and n > LABELS_PLAYING_MAX else list(range(n))
            order = np.array(list(dict.fromkeys([*kept, *close, *rest])), dtype=np.intp)
            spacing = LABEL_SPACING_PX * max(self._meters_per_px, 1e-9)
            show = thin_labels(frame.x, spacing, order, always=len(kept))
            self._spread_labels(frame.x, kept)
        for i, label in enumerate(self._labels):
            if show[i]:
                label.position = _vec3(frame.x[i] + self._label_offset * self._scale)
            if show[i] != self._label_visible[i]:
                label.visible = bool(show[i])
        self._label_visible = show

    def _spread_labels(self, x: NDArray[np.float64], kept: list[int]) -> None:
        """Anchor the labels of the kept pairs away from each other on screen (the left one
        to its left, the right one to its right), so that two vehicles side by side show
        two readable names; every other label is centred."""
        right = camera.right_vector(np.asarray(camera.VIEWS["fit"], dtype=np.float64))
        for c in self._clients()[:1]:
            with contextlib.suppress(AssertionError):  # a tab that has not reported
                right = camera.right_vector(np.asarray(c.camera.look_at) - c.camera.position)
        anchors: list[_Anchor] = ["bottom-center"] * len(x)
        for a, b in zip(kept[0::2], kept[1::2], strict=False):
            left, other = (a, b) if float(x[a] @ right) <= float(x[b] @ right) else (b, a)
            anchors[left], anchors[other] = "bottom-right", "bottom-left"
        for label, anchor in zip(self._labels, anchors, strict=True):
            if label.anchor != anchor:
                label.anchor = anchor

    def _render(self, t: float, *, force_plots: bool = False) -> None:
        """Send the scene at mission time t to every client."""
        with self._lock:
            run = self.run
            frame = timeline.frame_at(run, t)
            n = run.n_vehicles
            scale = self._screen_scale()
            with self._api.atomic():
                self._bodies.batched_positions = frame.x.astype(np.float32)
                if self._oriented:
                    self._bodies.batched_wxyzs = frame.wxyz.astype(np.float32)
                if scale != self._scale:
                    self._scale = scale
                    self._bodies.batched_scales = np.full(n, scale)
                    if self._references is not None:
                        self._references.batched_scales = np.full(n, scale)
                self._update_labels(frame)
                if self._references is not None:
                    if self.layers["references"]:
                        self._references.batched_positions = frame.x_des.astype(np.float32)
                    if self._references.visible != self.layers["references"]:
                        self._references.visible = self.layers["references"]
                if self._paths.visible != self.layers["paths"]:
                    self._paths.visible = self.layers["paths"]
                self._update_trails(frame.t)
                x = frame.x
                links = self._links_drawn(frame)
                self._set_segments(
                    self._links,
                    np.stack([x[links[:, 0]], x[links[:, 1]]], axis=1),
                    self.layers["links"],
                )
                self._update_close(frame)
                self._update_focus(frame)
                self._update_arrows(frame)
                if self._follow is not None:
                    self._follow_camera(x[self._follow])
            self._frame = frame
            self._time = frame.t
            self.frames_rendered += 1
            self._update_plots(force=force_plots)

    def _update_arrows(self, frame: timeline.Frame) -> None:
        """The velocity arrows: from each vehicle to where it would be ARROW_S later."""
        if not self.layers["velocities"]:
            if self._arrows.visible:
                self._arrows.visible = False
            return
        sim = self.run.sim
        if sim is not None and self._log_velocity is None:
            self._log_velocity = sim.v if sim.v is not None else np.gradient(sim.x, sim.t, axis=0)
        v = timeline.velocities_at(self.run, frame.t, self._log_velocity)
        points = np.stack([frame.x, frame.x + ARROW_S * v], axis=1).astype(np.float32)
        if self._arrows.points.shape != points.shape:
            self._arrows.colors = self._colors
        self._arrows.points = points
        if not self._arrows.visible:
            self._arrows.visible = True

    def _links_drawn(self, frame: timeline.Frame) -> NDArray[np.intp]:
        """The links of the frame less those of pairs drawn in red or framed (the same
        segment twice would flicker on the page, one line through the other)."""
        links = frame.links
        if not len(links) or not (len(frame.close) or self._focus is not None):
            return links
        n = self.run.n_vehicles
        drawn = frame.close[:, 0] * n + frame.close[:, 1]
        if self._focus is not None:
            drawn = np.append(drawn, self._focus[0] * n + self._focus[1])
        return links[~np.isin(links[:, 0] * n + links[:, 1], drawn)]

    def _update_close(self, frame: timeline.Frame) -> None:
        """Pairs closer than E: a segment and a halo each, red the darker the deeper inside
        E (below_e_rgb); the framed pair gets halos too, in its own colour if it keeps E."""
        x, close, e = frame.x, frame.close, self.run.clearance_m
        gap = np.linalg.norm(x[close[:, 0]] - x[close[:, 1]], axis=1) if len(close) else None
        if gap is not None and e is not None:
            self._close.points = np.stack([x[close[:, 0]], x[close[:, 1]]], axis=1)
            self._close.colors = np.repeat(line_rgb(below_e_rgb(gap, e))[:, None, :], 2, axis=1)
            self._close.visible = True
        elif self._close.visible:
            self._close.visible = False
        if self._halos is None or e is None:
            return
        n = self.run.n_vehicles
        depth = np.full(n, np.inf)  # each vehicle's closest partner below E
        if gap is not None:
            np.minimum.at(depth, close[:, 0], gap)
            np.minimum.at(depth, close[:, 1], gap)
        halo = np.isfinite(depth)
        colors = np.tile(np.array(_FOCUS_RGB, dtype=np.uint8), (n, 1))
        colors[halo] = below_e_rgb(depth[halo], e)
        if self._focus is not None:  # the framed pair's halos only: the rest is dimmed
            halo[:] = False
            halo[list(self._focus)] = True
        if not halo.any():
            if self._halos.visible:
                self._halos.visible = False
            return
        # a halo stays at least MIN_HALO_PX in radius however far the camera
        grow = max(1.0, MIN_HALO_PX * self._meters_per_px / self._halo_radius)
        self._halos.batched_positions = x.astype(np.float32)
        self._halos.batched_scales = np.where(halo, grow, _HIDDEN_SCALE)
        self._halos.batched_colors = colors
        self._halos.visible = True

    def _update_focus(self, frame: timeline.Frame) -> None:
        """The framed pair's segment and label ("uav3-uav4 0.93 m < E = 1 m"), and the rest
        of the fleet dimmed."""
        focus = self._focus
        dim = focus is not None
        if dim != self._dimmed:
            colors = self._colors.copy()
            if focus is not None:
                others = np.ones(len(colors), dtype=bool)
                others[list(focus)] = False
                colors[others] = (1 - DIM_WHITE) * colors[others] + DIM_WHITE * 255
            self._bodies.batched_colors = colors.astype(np.uint8)
            self._dimmed = dim
        if focus is None:
            if self._pair_segment.visible:
                self._pair_segment.visible = False
                self._pair_label.visible = False
            return
        i, j = focus
        p, q = frame.x[i], frame.x[j]
        d = float(np.linalg.norm(q - p))
        e = self.run.clearance_m
        below = e is not None and d < e
        rgb = below_e_rgb(d, e) if below and e is not None else np.array(_FOCUS_RGB, np.uint8)
        self._pair_segment.points = np.array([[p, q]], dtype=np.float32)
        self._pair_segment.colors = np.broadcast_to(line_rgb(rgb), (1, 2, 3)).copy()
        self._pair_segment.visible = True
        self._pair_label.text = _pair_text(self.run.names[i], self.run.names[j], d, e)
        self._pair_label.position = _vec3(0.5 * (p + q) - 0.5 * self._label_offset)
        self._pair_label.visible = True

    def _trail_piece(self, t0: float, t1: float) -> NDArray[np.float32]:
        """Every vehicle's trail from t0 to t1, as segments (n * steps, 2, 3), m."""
        times = np.linspace(t0, t1, self._trail_steps + 1)
        trail = timeline.positions_at(self.run, times)  # (steps + 1, n, 3)
        segs = geometry.polyline_segments(np.swapaxes(trail, 0, 1)).reshape(-1, 2, 3)
        return segs.astype(np.float32)

    def _update_trails(self, t: float) -> None:
        """Trails of the last TRAIL_S: pieces of TRAIL_S / TRAIL_CHUNKS on a fixed time grid.

        Piece c covers [c C, (c + 1) C] with C = TRAIL_S / TRAIL_CHUNKS. At time t the newest
        node shows [c C, t] with c = floor(t / C) and is sent every frame; node k >= 1 shows
        piece c - k, sent only when it changes (time crossed a grid line, or a seek).
        The trail is between TRAIL_S - C and TRAIL_S long.
        """
        show = self.layers["trails"]
        chunk = TRAIL_S / TRAIL_CHUNKS
        c = int(np.floor(t / chunk + 1e-9))
        for k, node in enumerate(self._trail_nodes):
            piece = c - k
            if not show or piece < 0:
                self._trail_chunk_of[k] = -1
                if node.visible:
                    node.visible = False
                continue
            if k == 0:
                points = self._trail_piece(piece * chunk, max(t, piece * chunk))
            elif self._trail_chunk_of[k] != piece:
                points = self._trail_piece(piece * chunk, (piece + 1) * chunk)
            else:
                continue  # already shows this piece
            node.points = points
            if not self._trail_colored[k]:  # first use: its colours
                node.colors = self._trail_colors
                self._trail_colored[k] = True
            self._trail_chunk_of[k] = piece
            if not node.visible:
                node.visible = True

    def _follow_camera(self, target: NDArray[np.float64]) -> None:
        for c in self._clients():
            try:
                offset = np.asarray(c.camera.position) - np.asarray(c.camera.look_at)
            except AssertionError:  # a tab that has not reported its camera yet (Viser)
                continue
            with c.atomic():
                c.camera.position = _vec3(target + offset)  # carries look_at along
                c.camera.look_at = _vec3(target)

    def _update_plots(self, force: bool) -> None:
        """Readout and charts' time marker, at most every PLOT_PERIOD_S unless forced.

        While playing, the charts' own marker is cleared and the page moves one of its own
        (:mod:`fleetsync.web.pagescript`): each axes update makes the page rebuild every chart.
        """
        if self.gui is None:
            return
        now = time.monotonic()
        if not force and now - self._plot_wall < PLOT_PERIOD_S:
            return
        chart_t = float("nan") if self._playing else self._time
        readout_stale = self._plot_time != self._time
        charts_stale = not (
            chart_t == self._chart_time or (np.isnan(chart_t) and np.isnan(self._chart_time))
        )
        if not (readout_stale or charts_stale):
            return
        self._plot_wall = now
        if readout_stale:
            self._plot_time = self._time
            self.gui.show_readout(self._frame)
        if charts_stale:
            self._chart_time = chart_t
            self.gui.plots.mark(chart_t)

    def readout(self, frame: timeline.Frame | None = None) -> str:
        """The readout of an instant (the current one by default), as markdown."""
        frame = self._frame if frame is None else frame
        run = self.run
        parts = [f"t = {frame.t:.2f} s"]
        if run.n_vehicles > 1:
            d = _pair_distances(frame.x)
            i, j = np.unravel_index(int(np.argmin(d)), d.shape)
            e = run.clearance_m
            rel = "" if e is None else (f" < E = {e:g} m" if d[i, j] < e else f", E = {e:g} m")
            parts.append(f"closest {run.names[i]}-{run.names[j]} {d[i, j]:.2f} m{rel}")
        if run.sim is not None:
            k = int(
                np.clip(
                    np.searchsorted(run.sim.t, frame.t, side="right") - 1, 0, len(run.sim.t) - 1
                )
            )
            parts.append(f"{len(frame.links)} links")
            parts.append(f"gamma spread {float(np.ptp(run.sim.gamma[k])):.3f} s")
        text = " · ".join(parts)
        if len(frame.close):
            d = np.linalg.norm(frame.x[frame.close[:, 0]] - frame.x[frame.close[:, 1]], axis=1)
            order = np.argsort(d)[:READOUT_PAIRS]
            names = ", ".join(
                f"{run.names[frame.close[k, 0]]}-{run.names[frame.close[k, 1]]} {d[k]:.2f} m"
                for k in order
            )
            more = f" (+{len(d) - READOUT_PAIRS} more)" if len(d) > READOUT_PAIRS else ""
            text += (
                f'<br><span style="color:{VIOLATION_HEX}"><b>{len(d)} pair(s) closer than E:'
                f"</b> {names}{more}</span>"
            )
        return text


def _pair_text(a: str, b: str, d: float, e: float | None) -> str:
    """A pair's distance against E: "uav3-uav4 0.93 m < E = 1 m" (or ">= E", or no E)."""
    if e is None:
        return f"{a}-{b} {d:.2f} m"
    return f"{a}-{b} {d:.2f} m {'<' if d < e else '>='} E = {e:g} m"


def _pair_distances(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """||x_i - x_j|| for every pair, with the diagonal at +inf, shape (n, n), m."""
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1)
    np.fill_diagonal(d, np.inf)
    return d


class _Panel:
    """The control panel: playback, readout, verdict, view, layer toggles and charts."""

    def __init__(self, viewer: MissionViewer) -> None:
        from viser import Icon

        self.viewer = viewer
        run = viewer.run
        gui = viewer._api.gui
        gui.configure_theme(control_width="large")
        # docked, not floating over the canvas: the canvas has fewer pixels to draw and
        # nothing to composite over it on every frame (PANEL_PX)
        gui.main_panel.dock_right()
        gui.set_panel_label(run.mission_name)
        gui.add_html(
            pagescript.live_page_html(f"{run.mission_name} - fleetsync view", run.duration_s)
        )
        source = "simulation (sim.npz)" if run.sim is not None else "the plan at nominal pace"
        gui.add_markdown(
            f"**{run.mission_name}**: {run.n_vehicles} vehicles, {run.duration_s:.2f} s, "
            f"from {source}"
        )
        self.verdict = gui.add_html(_verdict_html(run.verdict)) if run.verdict else None
        with gui.add_folder("Playback"):
            self.play = gui.add_button("Play", icon=Icon.PLAYER_PLAY)
            self.steps = gui.add_button_group("step", ("Start", "Back", "Step", "End"))
            times = viewer._times
            dt = float(np.min(np.diff(times))) if len(times) > 1 else 0.01
            step = float(max(1e-3, round(dt, 3)))
            marks = tuple((round(t0, 3), "") for t0, _, _ in viewer.intervals[:12])
            self.time = gui.add_slider(
                "time (s)", 0.0, run.duration_s, step, 0.0, marks=marks or None
            )
            if viewer.intervals:
                gui.add_html(_strip_html(viewer.intervals, run.duration_s))
            self.readout = gui.add_html("")
            self.closest = gui.add_button(
                "Go to closest approach", icon=Icon.TARGET, disabled=viewer.separation is None
            )
            # the closest approaches of the run, each a button that goes there and frames it
            self.approach_buttons = []
            if viewer.analysis.approaches:
                gui.add_html(
                    '<div style="font-size:0.8em;color:#555">closest approaches of the run '
                    "(click one to go there):</div>"
                )
            for k, (i, j, d, t) in enumerate(viewer.analysis.approaches[:APPROACHES_SHOWN]):
                label = f"t = {t:.2f} s: " + _pair_text(
                    run.names[i], run.names[j], d, run.clearance_m
                )
                button = gui.add_button(label, icon=Icon.TARGET_ARROW)
                button.on_click(self._approach_handler(k))
                self.approach_buttons.append(button)
            # the closest pairs of the current instant, each a button that frames its pair
            self.pairs_note = gui.add_html("")
            self.pair_buttons = [
                gui.add_button(f"pair {k + 1}", icon=Icon.FOCUS_2, visible=False)
                for k in range(PAIRS_LISTED if run.n_vehicles > 1 else 0)
            ]
            self.speed = gui.add_slider("speed (x)", 0.1, 10.0, 0.1, 1.0)
            self.loop = gui.add_checkbox("loop", False)
        with gui.add_folder("View"):
            self.views = gui.add_button_group("camera", ("Fit", "Top", "Side"))
            self.follow = gui.add_dropdown("follow", ("none", *run.names), initial_value="none")
            self.size = gui.add_slider("vehicle size (x)", 0.25, 8.0, 0.25, 1.0)
        with gui.add_folder("Inspect"):
            self.inspect = gui.add_dropdown(
                "vehicle", ("none", *run.names), initial_value="none",
                hint="Or click a vehicle in the scene",
            )  # fmt: skip
            self.inspected = gui.add_html(
                '<div style="font-size:0.8em;color:#555">Click a vehicle to see its state.</div>'
            )
        with gui.add_folder("Layers"):
            self.toggles: dict[str, viser.GuiCheckboxHandle] = {}
            for layer in LAYERS:
                if layer == "references" and run.sim is None:
                    continue
                self.toggles[layer] = gui.add_checkbox(layer, viewer.layers[layer])
        with gui.add_folder("Plots"):
            self.plots = Charts(
                gui,
                run,
                viewer._times,
                [_hex(c) for c in viewer._colors],
                [(t0, t1) for t0, t1, _ in viewer.intervals],
                viewer.analysis,
            )

        self.play.on_click(lambda _: self._toggle_play())
        self.steps.on_click(lambda event: self._step(str(event.target.value)))
        self.time.on_update(lambda _: viewer._render(float(self.time.value)))

        def go_to_closest(event: viser.GuiEvent[viser.GuiButtonHandle]) -> None:
            viewer.go_to_closest_approach(event.client)

        self.closest.on_click(go_to_closest)
        for k, button in enumerate(self.pair_buttons):
            button.on_click(self._pair_handler(k))
        self.speed.on_update(lambda _: setattr(viewer, "speed", float(self.speed.value)))
        self.loop.on_update(lambda _: setattr(viewer, "loop", bool(self.loop.value)))
        self.views.on_click(
            lambda event: viewer.set_view(str(event.target.value).lower(), event.client)
        )
        self.follow.on_update(
            lambda _: viewer.follow(None if self.follow.value == "none" else str(self.follow.value))
        )
        self.size.on_update(lambda _: viewer.set_vehicle_size(float(self.size.value)))
        self.inspect.on_update(
            lambda _: viewer.inspect(
                None if self.inspect.value == "none" else str(self.inspect.value)
            )
        )
        for layer, box in self.toggles.items():
            box.on_update(self._toggle_handler(layer, box))

    def _toggle_handler(
        self, layer: str, box: viser.GuiCheckboxHandle
    ) -> Callable[[viser.GuiEvent[viser.GuiCheckboxHandle]], None]:
        return lambda _: self.viewer.set_layer(layer, bool(box.value))

    def _approach_handler(self, k: int) -> Callable[[viser.GuiEvent[viser.GuiButtonHandle]], None]:
        def go(event: viser.GuiEvent[viser.GuiButtonHandle]) -> None:
            i, j, _, t = self.viewer.analysis.approaches[k]
            self.viewer.go_to_approach(t, i, j, event.client)

        return go

    def _pair_handler(self, k: int) -> Callable[[viser.GuiEvent[viser.GuiButtonHandle]], None]:
        def frame(event: viser.GuiEvent[viser.GuiButtonHandle]) -> None:
            pairs = self.viewer._pairs_now
            if k < len(pairs):
                self.viewer.frame_pair(pairs[k][0], pairs[k][1], event.client)

        return frame

    def _toggle_play(self) -> None:
        if self.viewer.playing:
            self.viewer.pause()
        else:
            self.viewer.play()

    def _step(self, which: str) -> None:
        v = self.viewer
        if which == "Start":
            v.pause()
            v.seek(0.0)
        elif which == "End":
            v.pause()
            v.seek(v.duration_s)
        else:
            v.step(1 if which == "Step" else -1)

    def show_playing(self, playing: bool) -> None:
        from viser import Icon

        self.play.label = "Pause" if playing else "Play"
        self.play.icon = Icon.PLAYER_PAUSE if playing else Icon.PLAYER_PLAY

    def show_inspect(self, frame: timeline.Frame) -> None:
        text = self.viewer.inspect_text(frame)
        if text and self.inspected.content != text:
            self.inspected.content = text

    def show_readout(self, frame: timeline.Frame) -> None:
        self.readout.content = f'<div style="font-size:0.85em">{self.viewer.readout(frame)}</div>'
        self.show_inspect(frame)
        if not self.pair_buttons:
            return
        viewer, run = self.viewer, self.viewer.run
        pairs = timeline.nearest_pairs(frame.x, len(self.pair_buttons))
        viewer._pairs_now = pairs
        e = run.clearance_m
        self.pairs_note.content = (
            f'<div style="font-size:0.8em;color:#555">closest pairs at t = {frame.t:.2f} s '
            "(click one to frame it):</div>"
        )
        for button, (i, j, d) in zip(self.pair_buttons, pairs, strict=False):
            label = _pair_text(run.names[i], run.names[j], d, e)
            if button.label != label:
                button.label = label
            if not button.visible:
                button.visible = True


def _verdict_html(verdict: FlightVerdict) -> str:
    """The flight verdict as a short list: each check, its worst value against the limit."""
    import html

    failed = [c for c in verdict.checks if not c.ok]
    head = (
        "<b>Flight verdict: all limits kept</b>"
        if verdict.ok
        else f'<b style="color:{VIOLATION_HEX}">Flight verdict: {len(failed)} of '
        f"{len(verdict.checks)} checks failed</b>"
    )
    rows = []
    for c in verdict.checks:
        mark = "&#10003;" if c.ok else f'<span style="color:{VIOLATION_HEX}">&#10007;</span>'
        value = ""
        if c.worst is not None:
            limit = "" if c.limit is None else f" (limit {c.limit:.4g} {html.escape(c.unit)})"
            if c.limit is None and c.ok:  # reported only: nothing was held to a bound
                mark, limit = "&#8211;", " (no bound given: not checked)"
            value = f": {c.worst:.4g} {html.escape(c.unit)}{limit}"
        where = ""
        if not c.ok and (c.vehicles or c.t_s is not None):
            who = ", ".join(c.vehicles[:4]) + (" ..." if len(c.vehicles) > 4 else "")
            at = "" if c.t_s is None else f" at t = {c.t_s:.2f} s"
            where = f" - {html.escape(who)}{at}"
        rows.append(f"<li>{mark} {html.escape(c.label)}{value}{where}</li>")
    return (
        f'<div style="font-size:0.85em">{head}'
        f'<ul style="margin:2px 0 0 0;padding-left:1.2em">{"".join(rows)}</ul></div>'
    )


def _strip_html(intervals: list[tuple[float, float, str]], duration_s: float) -> str:
    """A bar as wide as the time slider with the flagged intervals in red."""
    import html

    spans = []
    for t0, t1, what in intervals:
        left = 100.0 * t0 / max(duration_s, 1e-9)
        width = 100.0 * max(t1 - t0, 0.0) / max(duration_s, 1e-9)
        spans.append(
            f'<div title="{html.escape(what)}: {t0:.2f}-{t1:.2f} s" style="position:absolute;'
            f"left:{left:.3f}%;width:max({width:.3f}%,3px);top:0;bottom:0;"
            f'background:{VIOLATION_HEX}"></div>'
        )
    legend = html.escape(", ".join(sorted({w for _, _, w in intervals})))
    return (
        '<div style="padding:0 0.75em">'
        '<div style="position:relative;height:8px;background:#e6e6e6;border-radius:2px">'
        f'{"".join(spans)}</div><div style="font-size:0.75em;color:#555">flagged: '
        f"{legend} ({len(intervals)} interval(s))</div></div>"
    )


def _port_taken(host: str, port: int) -> bool:
    """Whether a listening socket cannot be bound to host:port now."""
    import socket

    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        try:
            probe.bind((host, port))
        except OSError:
            return True
    return False


def open_server(host: str = "127.0.0.1", port: int = 8080) -> viser.ViserServer:
    """Start a Viser server without its console banner (fleetsync prints its own URL).

    Port 0 lets the OS choose any free port; the port bound is ``server.get_port()``.

    Raises
    ------
    PortInUseError
        The port asked for (not 0) is taken: Viser would silently move to the next free
        one, and the user would look for the viewer where it is not.
    """
    import viser

    from fleetsync.web.errors import PortInUseError

    if port != 0 and _port_taken(host, port):
        raise PortInUseError(host, port)
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host=host, port=port, verbose=False)
    if port != 0 and server.get_port() != port:  # taken between the probe and the bind
        close_server(server)
        raise PortInUseError(host, port)
    return server


def close_server(server: viser.ViserServer) -> None:
    """Stop a server started by :func:`open_server`, quietly."""
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


def build_scene(
    server: viser.ViserServer,
    run: RunData,
    *,
    gui: bool = True,
    layers: dict[str, bool] | None = None,
    environment_map: bool = False,
    client: viser.ClientHandle | None = None,
    analysis: Analysis | None = None,
) -> MissionViewer:
    """Draw a run on a Viser server and add its controls.

    Parameters
    ----------
    server : viser.ViserServer
    run : RunData
        From :func:`fleetsync.web.rundata.load_run`.
    gui : bool
        Add the control panel and plots (the HTML export has no use for them).
    layers : dict or None
        Initial visibility of "paths", "links", "labels", "trails", "references",
        "velocities".
    environment_map : bool
        Use Viser's HDRI lighting (default off: plain lights; under software WebGL the HDRI
        stalls the page for 8-13 s before the first frame).
    client : viser.ClientHandle or None
        Draw for this tab only, with a timeline of its own (None: one scene and timeline
        shared by every tab).
    analysis : web.charts.Analysis or None
        The run's closest pairs and mu_hat, if already computed (``web.charts.analyse``).

    Returns
    -------
    MissionViewer
        Showing t = 0, playback stopped; call ``.start()`` for the playback loop.
    """
    scene = (client if client is not None else server).scene
    if not environment_map:
        scene.configure_environment_map(None)
        scene.configure_default_lights(cast_shadow=False)
    return MissionViewer(server, run, gui=gui, layers=layers, client=client, analysis=analysis)


class TabViewers:
    """One :class:`MissionViewer` per connected tab, so that one tab's playback and seeking
    do not move another's; each is built when its tab connects and stopped when it leaves.

    Parameters
    ----------
    server : viser.ViserServer
    run : RunData
    """

    def __init__(self, server: viser.ViserServer, run: RunData) -> None:
        self.server = server
        self.run = run
        self.analysis = analyse(run)  # once, not per tab: mu_hat of a big fleet takes seconds
        self._viewers: dict[int, MissionViewer] = {}
        self._lock = threading.Lock()
        server.on_client_connect(self._connect)
        server.on_client_disconnect(self._disconnect)

    def viewers(self) -> dict[int, MissionViewer]:
        """The viewer of each connected tab, by Viser client id."""
        with self._lock:
            return dict(self._viewers)

    def _connect(self, client: viser.ClientHandle) -> None:
        viewer = build_scene(self.server, self.run, client=client, analysis=self.analysis)
        viewer.start()
        with self._lock:
            self._viewers[client.client_id] = viewer

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            viewer = self._viewers.pop(client.client_id, None)
        if viewer is not None:
            viewer.stop()

    def stop(self) -> None:
        """Stop every tab's playback loop."""
        with self._lock:
            viewers, self._viewers = list(self._viewers.values()), {}
        for viewer in viewers:
            viewer.stop()


def serve(
    run_dir: str | Path | RunData,
    host: str = "127.0.0.1",
    port: int = 8080,
    open_browser: bool = False,
    on_ready: Callable[[str], None] | None = None,
    *,
    stop_event: threading.Event | None = None,
) -> str | None:
    """Serve a run in the browser until Ctrl-C (or until stop_event is set).

    Every tab gets a scene and timeline of its own (:class:`TabViewers`): playing or seeking
    in one does not move another.

    Parameters
    ----------
    run_dir : str, Path or RunData
        The run folder (or an already loaded run).
    host, port : str, int
        Where to listen (port 0: any free port).
    open_browser : bool
        Open the URL in the default browser.
    on_ready : callable or None
        Called with the URL once the server is up; None prints the URL to stdout.
    stop_event : threading.Event or None
        Stop serving when set (for embedding and tests).

    Returns
    -------
    str
        The URL that was served.

    Raises
    ------
    RunDataError
        The run folder is missing or corrupt.
    PortInUseError
        The port (not 0) is taken.
    KeyboardInterrupt
        Ctrl-C, after the server has stopped (the command line exits 130, "interrupted",
        as every other command does).
    """
    run = run_dir if isinstance(run_dir, RunData) else load_run(run_dir)
    server = open_server(host, port)
    tabs = None
    try:
        tabs = TabViewers(server, run)
        url = f"http://{host}:{server.get_port()}"
        if on_ready is not None:
            on_ready(url)
        else:
            print(f"fleetsync view: {run.source} at {url} (Ctrl-C to stop)", flush=True)
        if open_browser:
            webbrowser.open(url)
        while not (stop_event is not None and stop_event.is_set()):
            time.sleep(0.1)
    finally:
        if tabs is not None:
            tabs.stop()
        close_server(server)
    return url
