"""The mission in a browser: a Viser scene with a timeline, toggles and plots.

The scene (z up) holds a ground grid, the geofence box, obstacles, each vehicle's planned
path in its own colour, the vehicles as small quadrotors with labels, their trails, the
communication links of the current instant and, in red, every pair closer than the
clearance E (a segment between them and a halo of radius E/2 around each, so halos overlap
exactly when a pair is too close). The GUI has play/pause, a time slider, the playback speed, toggles for the
layers and uPlot charts of gamma_i(t), gamma_dot_i(t), mu_hat(t) (Fig. 5) and the minimum
separation against E, each with the current time marked.

All state lives on the server (scene nodes and GUI values are shared by every client), so a
browser that reconnects is sent the current scene. Above :data:`BATCH_THRESHOLD` vehicles the
bodies are one batched mesh (instanced on the client) and the references one batched axes
node, so a frame is a handful of messages whatever the fleet size.
"""

from __future__ import annotations

import contextlib
import io
import threading
import time
import webbrowser
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from web import geometry, timeline
from web.rundata import RunData, load_run

if TYPE_CHECKING:
    import viser

__all__ = [
    "BATCH_THRESHOLD",
    "LAYERS",
    "MissionViewer",
    "build_scene",
    "close_server",
    "open_server",
    "serve",
]

#: Fleets larger than this are drawn with batched (instanced) nodes.
BATCH_THRESHOLD = 24
#: The layers a user can toggle.
LAYERS = ("paths", "links", "labels", "trails", "references")
#: Trail length behind each vehicle, s, and its number of points.
TRAIL_S = 3.0
TRAIL_POINTS = 24
#: Playback loop rate, Hz, and how often the plots' time marker follows it, s.
PLAYBACK_FPS = 30.0
PLOT_PERIOD_S = 0.25
#: Largest number of points per plotted series (a side panel is a few hundred pixels wide).
PLOT_POINTS = 400
#: Series drawn one per vehicle up to this fleet size; above it min / mean / max.
PLOT_SERIES_MAX = 12
#: Largest K * n^2 handed to mu_hat at once (memory of the window integrals, 8 bytes each).
MU_HAT_BUDGET = 4_000_000

_LINK_RGB = (90, 120, 200)
_CLOSE_RGB = (230, 20, 20)
_IDENTITY = (1.0, 0.0, 0.0, 0.0)
_HIDDEN_SCALE = 1e-6  # a batched instance that is not shown


def _hex(rgb: Any) -> str:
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


def _default_layers(run: RunData) -> dict[str, bool]:
    n = run.n_vehicles
    following_error = 0.0
    if run.sim is not None:
        following_error = float(np.max(np.linalg.norm(run.sim.x - run.sim.x_des, axis=-1)))
    return {
        "paths": True,
        # all-to-all links of a big fleet are n(n-1)/2 lines per frame: opt in
        "links": run.sim is not None and n <= 64,
        "labels": n <= BATCH_THRESHOLD,
        "trails": True,
        "references": run.sim is not None and following_error > 0.05,
    }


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
        batched: bool | None = None,
        layers: dict[str, bool] | None = None,
    ) -> None:
        self.server = server
        self.run = run
        self.batched = run.n_vehicles > BATCH_THRESHOLD if batched is None else bool(batched)
        self.layers = _default_layers(run)
        for key, value in (layers or {}).items():
            if key not in LAYERS:
                raise ValueError(f"layers: unknown layer {key!r}; layers are {', '.join(LAYERS)}")
            self.layers[key] = bool(value)
        self._lock = threading.RLock()
        self._time = 0.0
        self._playing = False
        self._speed = 1.0
        self._plot_time = float("nan")
        self._plot_wall = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.frames_rendered = 0  # scene updates sent so far (for benchmarks)
        self._frame = timeline.frame_at(run, 0.0)
        self._oriented = run.sim is not None and run.sim.wxyz is not None
        self._colors = geometry.vehicle_colors(run.n_vehicles)
        self._times = timeline.log_times(run)
        self._build_scene()
        self.gui = _Gui(self) if gui else None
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
            self.gui.speed.value = self._speed

    def vehicle_positions(self) -> NDArray[np.float64]:
        """Positions (n, 3) of the vehicles as last sent to the scene, m."""
        if self.batched:
            return np.array(self._bodies.batched_positions, dtype=np.float64)
        return np.stack([np.asarray(f.position, dtype=np.float64) for f in self._frames])

    def layer_visible(self, layer: str) -> bool:
        """Whether a layer ("paths", "links", ...) is shown."""
        if layer not in LAYERS:
            raise ValueError(f"layer must be one of {', '.join(LAYERS)}, got {layer!r}")
        return self.layers[layer]

    def current_frame(self) -> timeline.Frame:
        return self._frame

    # ------------------------------------------------------------------ control
    def seek(self, t: float) -> None:
        """Show mission time t (clamped to [0, duration]), s."""
        t = float(np.clip(t, 0.0, self.duration_s))
        if self.gui is not None and self.gui.time.value != t:
            self.gui.time.value = t  # its callback renders, and every client sees it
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

    def pause(self) -> None:
        with self._lock:
            self._playing = False
            if self.gui is not None:
                self.gui.show_playing(False)
            self._update_plots(force=True)

    def tick(self, wall_dt: float) -> None:
        """Advance playback by wall_dt seconds of wall-clock time (times the speed)."""
        with self._lock:
            if self._playing:
                t = min(self._time + wall_dt * self._speed, self.duration_s)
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
                toggle.value = bool(visible)
                return  # the checkbox callback comes back here
            self._render(self._time)
            if layer == "paths":
                self._paths.visible = bool(visible)
            elif layer == "labels":
                for label in self._labels:
                    label.visible = bool(visible)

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

    # ------------------------------------------------------------------ scene
    def _build_scene(self) -> None:
        run, scene = self.run, self.server.scene
        scene.set_up_direction("+z")
        paths = [geometry.sample_path(tr) for tr in run.trajectories]
        everything = np.concatenate([*paths, run.sim.x.reshape(-1, 3)] if run.sim else paths)
        lo, hi = geometry.scene_bounds(everything, run.geofence)
        span = float(max(np.max(hi[:2] - lo[:2]), 1.0))
        arm = float(np.clip(0.02 * span, 0.2, 1.5))
        if run.clearance_m is not None:
            arm = min(arm, 0.5 * run.clearance_m)
        self._arm = arm
        self._label_offset = np.array([0.0, 0.0, 1.6 * arm])
        center = 0.5 * (lo + hi)

        ground_z = min(0.0, float(lo[2]))
        cell = _nice_step(span)
        size = float(np.ceil(1.3 * span / cell) * cell)
        scene.add_grid(
            "/ground",
            width=size,
            height=size,
            plane="xy",
            cell_size=cell,
            section_size=5 * cell,
            position=(float(center[0]), float(center[1]), ground_z),
        )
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

        vertices, faces = geometry.quadrotor_mesh(arm)
        x0 = self._frame.x
        self._labels = []
        if self.batched:
            self._bodies = scene.add_batched_meshes_simple(
                "/fleet/bodies",
                vertices,
                faces,
                batched_wxyzs=np.tile(_IDENTITY, (run.n_vehicles, 1)),
                batched_positions=x0,
                batched_colors=self._colors,
                side="double",
                cast_shadow=False,
                receive_shadow=False,
            )
            for i, name in enumerate(run.names):
                self._labels.append(
                    scene.add_label(
                        f"/fleet/labels/{i}",
                        name,
                        position=x0[i] + self._label_offset,
                        anchor="bottom-center",
                        visible=self.layers["labels"],
                    )
                )
            self._frames = []
        else:
            self._frames = []
            for i, name in enumerate(run.names):
                frame = scene.add_frame(f"/vehicles/{i}", show_axes=False, position=x0[i])
                scene.add_mesh_simple(
                    f"/vehicles/{i}/body",
                    vertices,
                    faces,
                    color=tuple(int(c) for c in self._colors[i]),
                    side="double",
                    cast_shadow=False,
                    receive_shadow=False,
                )
                self._labels.append(
                    scene.add_label(
                        f"/vehicles/{i}/label",
                        name,
                        position=self._label_offset,
                        anchor="bottom-center",
                        visible=self.layers["labels"],
                    )
                )
                self._frames.append(frame)

        self._references = None
        if run.sim is not None:
            self._references = scene.add_batched_axes(
                "/references",
                batched_wxyzs=np.tile(_IDENTITY, (run.n_vehicles, 1)),
                batched_positions=self._frame.x_des,
                axes_length=1.2 * arm,
                axes_radius=0.06 * arm,
                visible=self.layers["references"],
            )
        empty = np.zeros((1, 2, 3))
        self._trails = scene.add_line_segments(
            "/trails", empty, (0, 0, 0), thickness=3.0, thickness_units="screen", visible=False
        )
        self._links = scene.add_line_segments(
            "/links", empty, _LINK_RGB, thickness=1.5, thickness_units="screen", visible=False
        )
        self._close = scene.add_line_segments(
            "/close_pairs", empty, _CLOSE_RGB, thickness=5.0, thickness_units="screen",
            visible=False,
        )  # fmt: skip
        self._halos = None
        if run.clearance_m is not None:
            # radius E/2: two halos overlap exactly when their vehicles are closer than E
            hv, hf = geometry.sphere_mesh(0.5 * run.clearance_m)
            self._halos = scene.add_batched_meshes_simple(
                "/close_halos",
                hv,
                hf,
                batched_wxyzs=np.tile(_IDENTITY, (run.n_vehicles, 1)),
                batched_positions=x0,
                batched_scales=np.full(run.n_vehicles, _HIDDEN_SCALE),
                batched_colors=_CLOSE_RGB,
                opacity=0.35,
                cast_shadow=False,
                receive_shadow=False,
                visible=False,
            )
        self._trail_colors = np.broadcast_to(
            self._colors[:, None, None, :], (run.n_vehicles, TRAIL_POINTS - 1, 2, 3)
        ).reshape(-1, 2, 3)

        extent = float(max(np.max(hi - lo), 1.0))
        self.server.initial_camera.look_at = tuple(float(c) for c in center)
        self.server.initial_camera.position = (
            float(center[0] - 0.7 * extent),
            float(center[1] - 0.9 * extent),
            float(center[2] + 0.7 * extent),
        )

    def _pale(self, i: int) -> NDArray[np.uint8]:
        """The vehicle's colour mixed with white, for its planned path."""
        return (0.55 * self._colors[i] + 0.45 * 255).astype(np.uint8)

    def _add_obstacles(self) -> None:
        from planner.obstacles import Box, Cylinder, Sphere

        scene = self.server.scene
        color = (200, 120, 60)
        for k, ob in enumerate(self.run.obstacles):
            name = f"/obstacles/{k}"
            pos = tuple(float(c) for c in ob.center)
            if isinstance(ob, Sphere):
                scene.add_icosphere(
                    name, radius=ob.radius, color=color, opacity=0.6, position=pos, subdivisions=3
                )
            elif isinstance(ob, Box):
                scene.add_box(
                    name,
                    color=color,
                    dimensions=tuple(float(2 * h) for h in ob.half_extents),
                    opacity=0.6,
                    position=pos,
                )
            elif isinstance(ob, Cylinder):
                v, f = geometry.cylinder_mesh(ob.radius, ob.half_height)
                scene.add_mesh_simple(name, v, f, color=color, opacity=0.6, position=pos)

    # ------------------------------------------------------------------ per frame
    def _set_segments(self, handle: Any, points: NDArray, colors: Any, show: bool) -> None:
        if show and len(points):
            handle.points = points
            if not isinstance(colors, tuple):
                handle.colors = colors
            handle.visible = True
        elif handle.visible:
            handle.visible = False

    def _render(self, t: float, *, force_plots: bool = False) -> None:
        """Send the scene at mission time t to every client."""
        with self._lock:
            run = self.run
            frame = timeline.frame_at(run, t)
            with self.server.atomic():
                if self.batched:
                    self._bodies.batched_positions = frame.x
                    if self._oriented:
                        self._bodies.batched_wxyzs = frame.wxyz
                    if self.layers["labels"]:
                        for i, label in enumerate(self._labels):
                            label.position = frame.x[i] + self._label_offset
                else:
                    for i, handle in enumerate(self._frames):
                        handle.position = frame.x[i]
                        if self._oriented:
                            handle.wxyz = frame.wxyz[i]
                if self._references is not None:
                    if self.layers["references"]:
                        self._references.batched_positions = frame.x_des
                    self._references.visible = self.layers["references"]
                self._paths.visible = self.layers["paths"]
                if self.layers["trails"]:
                    times = np.linspace(max(0.0, frame.t - TRAIL_S), frame.t, TRAIL_POINTS)
                    trail = timeline.positions_at(run, times)  # (m, n, 3)
                    segs = geometry.polyline_segments(np.swapaxes(trail, 0, 1)).reshape(-1, 2, 3)
                    self._set_segments(self._trails, segs, self._trail_colors, True)
                else:
                    self._set_segments(self._trails, np.empty((0, 2, 3)), None, False)
                x = frame.x
                self._set_segments(
                    self._links,
                    np.stack([x[frame.links[:, 0]], x[frame.links[:, 1]]], axis=1),
                    _LINK_RGB,
                    self.layers["links"],
                )
                self._set_segments(
                    self._close,
                    np.stack([x[frame.close[:, 0]], x[frame.close[:, 1]]], axis=1),
                    _CLOSE_RGB,
                    True,
                )
                if self._halos is not None:
                    if len(frame.close):
                        scales = np.full(run.n_vehicles, _HIDDEN_SCALE)
                        scales[np.unique(frame.close)] = 1.0
                        self._halos.batched_positions = x
                        self._halos.batched_scales = scales
                        self._halos.visible = True
                    elif self._halos.visible:
                        self._halos.visible = False
            self._frame = frame
            self._time = frame.t
            self.frames_rendered += 1
            self._update_plots(force=force_plots)

    def _update_plots(self, force: bool) -> None:
        if self.gui is None or self._plot_time == self._time:
            return
        now = time.monotonic()
        if not force and now - self._plot_wall < PLOT_PERIOD_S:
            return
        self._plot_wall = now
        self._plot_time = self._time
        self.gui.mark_time(self._time, self._frame)


class _Gui:
    """The control panel: playback, layer toggles, readout and plots."""

    def __init__(self, viewer: MissionViewer) -> None:
        self.viewer = viewer
        run = viewer.run
        gui = viewer.server.gui
        gui.configure_theme(control_width="large")
        source = "simulation (sim.npz)" if run.sim is not None else "plan only, nominal pace"
        gui.add_markdown(
            f"**{run.mission_name}**: {run.n_vehicles} vehicles, {run.duration_s:.2f} s, "
            f"from {source}"
        )
        with gui.add_folder("Playback"):
            self.play = gui.add_button("Play", icon="player-play")
            dt = float(np.min(np.diff(viewer._times))) if len(viewer._times) > 1 else 0.01
            step = float(max(1e-3, round(dt, 3)))
            self.time = gui.add_slider("time (s)", 0.0, run.duration_s, step, 0.0)
            self.speed = gui.add_slider("speed (x)", 0.1, 10.0, 0.1, 1.0)
            self.readout = gui.add_markdown("")
        with gui.add_folder("Layers"):
            self.toggles = {}
            for layer in LAYERS:
                if layer == "references" and run.sim is None:
                    continue
                self.toggles[layer] = gui.add_checkbox(layer, viewer.layers[layer])
        with gui.add_folder("Plots"):
            self.plots = _Plots(viewer)

        self.play.on_click(lambda _: self._toggle_play())
        self.time.on_update(lambda _: viewer._render(float(self.time.value)))
        self.speed.on_update(lambda _: setattr(viewer, "speed", float(self.speed.value)))
        for layer, box in self.toggles.items():
            box.on_update(lambda _, layer=layer, box=box: viewer.set_layer(layer, box.value))

    def _toggle_play(self) -> None:
        if self.viewer.playing:
            self.viewer.pause()
        else:
            self.viewer.play()

    def show_playing(self, playing: bool) -> None:
        self.play.label = "Pause" if playing else "Play"
        self.play.icon = "player-pause" if playing else "player-play"

    def mark_time(self, t: float, frame: timeline.Frame) -> None:
        run = self.viewer.run
        parts = [f"t = {t:.2f} s"]
        if run.n_vehicles > 1:
            d = timeline.min_separation(frame.x[None])[0]
            e = f" (E = {run.clearance_m:g} m)" if run.clearance_m is not None else ""
            parts.append(f"min separation {d:.2f} m{e}")
        if run.sim is not None:
            k = int(np.clip(np.searchsorted(run.sim.t, t, side="right") - 1, 0, len(run.sim.t) - 1))
            spread = float(np.ptp(run.sim.gamma[k]))
            parts.append(f"{len(frame.links)} links")
            parts.append(f"gamma spread {spread:.3f} s")
        if len(frame.close):
            parts.append(f"**{len(frame.close)} pair(s) closer than E**")
        self.readout.content = " · ".join(parts)
        self.plots.mark(t)


class _Plots:
    """uPlot charts with a vertical marker at the current time."""

    def __init__(self, viewer: MissionViewer) -> None:
        from viser import uplot

        self._uplot = uplot
        run = viewer.run
        gui = viewer.server.gui
        times = viewer._times
        idx = timeline.plot_indices(len(times), PLOT_POINTS)
        self.x = times[idx]
        self.charts: list[tuple[Any, tuple[NDArray, ...], list[Any], float, float]] = []
        colors = [_hex(c) for c in viewer._colors]

        if run.sim is not None:
            gamma, gamma_dot = run.sim.gamma[idx], run.sim.gamma_dot[idx]
        else:
            gamma = np.repeat(np.clip(self.x, 0.0, None)[:, None], run.n_vehicles, axis=1)
            gamma_dot = np.ones_like(gamma)
        self._add_fleet_chart(gui, "gamma_i(t) (s)", gamma, run.names, colors)
        self._add_fleet_chart(gui, "gamma_dot_i(t)", gamma_dot, run.names, colors)

        self.mu_note = None
        if run.sim is not None and run.n_vehicles >= 2:
            mu, note = self._mu_hat(run)
            if mu is not None:
                self._add_chart(
                    gui,
                    f"mu_hat(t), T = {run.qos_window_s:g} s{note}",
                    (mu[idx],),
                    [{"label": "mu_hat", "stroke": "#3060c0", "width": 1.5}],
                )
            else:
                self.mu_note = note
                gui.add_markdown(f"mu_hat(t): {note}")

        if run.n_vehicles >= 2:
            positions = run.sim.x if run.sim is not None else timeline.positions_at(run, times)
            dmin = timeline.min_separation(positions)
            # the smallest value in each plotted bin, so that no close approach is hidden
            bins = np.minimum.reduceat(dmin, idx) if len(idx) < len(dmin) else dmin
            cols: tuple[NDArray, ...] = (bins,)
            series = [{"label": "min ||x_i - x_j|| (m)", "stroke": "#202020", "width": 1.5}]
            if run.clearance_m is not None:
                cols = (bins, np.full_like(bins, run.clearance_m))
                series.append({"label": "E", "stroke": "#e01414", "width": 1.0, "dash": [6, 4]})
            self._add_chart(gui, "minimum separation (m)", cols, series)

    def _mu_hat(self, run: RunData) -> tuple[NDArray | None, str]:
        from coordination.qos import mu_hat

        sim = run.sim
        assert sim is not None
        k, n = sim.adjacency.shape[:2]
        stride = int(np.ceil(k * n * n / MU_HAT_BUDGET))
        sub = np.arange(0, k, stride)
        if sub[-1] != k - 1:
            sub = np.append(sub, k - 1)
        note = f" (log subsampled by {stride})" if stride > 1 else ""
        try:
            mu_sub = mu_hat(sim.t[sub], sim.adjacency[sub], run.qos_window_s)
        except ValueError as exc:
            return None, f"not shown: {exc}"
        return np.interp(sim.t, sim.t[sub], mu_sub, left=np.nan), note

    def _add_fleet_chart(self, gui: Any, title: str, values: NDArray, names, colors) -> None:
        if values.shape[1] <= PLOT_SERIES_MAX:
            cols = tuple(values[:, i] for i in range(values.shape[1]))
            series = [
                {"label": name, "stroke": colors[i], "width": 1.2} for i, name in enumerate(names)
            ]
        else:
            cols = (values.min(axis=1), values.mean(axis=1), values.max(axis=1))
            series = [
                {"label": "min", "stroke": "#5080c0", "width": 1.0},
                {"label": "mean", "stroke": "#202020", "width": 1.5},
                {"label": "max", "stroke": "#c05050", "width": 1.0},
            ]
            title = f"{title}, min / mean / max over {values.shape[1]} vehicles"
        self._add_chart(gui, title, cols, series)

    def _add_chart(self, gui: Any, title: str, cols: tuple[NDArray, ...], series: list) -> None:
        finite = np.concatenate([c[np.isfinite(c)] for c in cols] + [np.zeros(0)])
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        pad = 0.05 * max(hi - lo, 1e-6)
        lo, hi = lo - pad, hi + pad
        all_series = [
            {"label": "t (s)"},
            *series,
            {"label": "now", "stroke": "#000000", "width": 1.0, "points": {"show": False}},
        ]
        data = (self.x, *cols, self._marker(float(self.x[0]), lo, hi))
        handle = gui.add_uplot(
            data,
            tuple(all_series),
            title=title,
            scales={"x": {"time": False}, "y": {"range": [lo, hi]}},
            legend={"show": len(series) <= 4},
            aspect=1.6,
        )
        self.charts.append((handle, (self.x, *cols), all_series, lo, hi))

    def _marker(self, t: float, lo: float, hi: float) -> NDArray:
        """A near-vertical segment at t: the two samples around t go from lo to hi."""
        col = np.full(self.x.shape, np.nan)
        k = int(np.clip(np.searchsorted(self.x, t), 1, len(self.x) - 1))
        col[k - 1], col[k] = lo, hi
        return col

    def mark(self, t: float) -> None:
        for handle, data, _, lo, hi in self.charts:
            handle.data = (*data, self._marker(t, lo, hi))


def open_server(host: str = "127.0.0.1", port: int = 8080) -> viser.ViserServer:
    """Start a Viser server without its console banner (fleetsync prints its own URL).

    Port 0 lets the OS choose; a taken port makes Viser try the next ones. The port bound
    is ``server.get_port()``.
    """
    import viser

    with contextlib.redirect_stdout(io.StringIO()):
        return viser.ViserServer(host=host, port=port, verbose=False)


def close_server(server: viser.ViserServer) -> None:
    """Stop a server started by :func:`open_server`, quietly."""
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


def build_scene(
    server: viser.ViserServer,
    run: RunData,
    *,
    gui: bool = True,
    batched: bool | None = None,
    layers: dict[str, bool] | None = None,
    environment_map: bool = False,
) -> MissionViewer:
    """Draw a run on a Viser server and add its controls.

    Parameters
    ----------
    server : viser.ViserServer
    run : RunData
        From :func:`web.rundata.load_run`.
    gui : bool
        Add the control panel and plots (the HTML export has no use for them).
    batched : bool or None
        Draw the fleet as one batched mesh; None decides by size (> BATCH_THRESHOLD).
    layers : dict or None
        Initial visibility of "paths", "links", "labels", "trails", "references".
    environment_map : bool
        Use Viser's HDRI lighting (default off: plain lights; under software WebGL the HDRI
        stalls the page for 8-13 s before the first frame).

    Returns
    -------
    MissionViewer
        Showing t = 0, playback stopped; call ``.start()`` for the playback loop.
    """
    if not environment_map:
        server.scene.configure_environment_map(None)
        server.scene.configure_default_lights(cast_shadow=False)
    return MissionViewer(server, run, gui=gui, batched=batched, layers=layers)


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

    Parameters
    ----------
    run_dir : str, Path or RunData
        The run folder (or an already loaded run).
    host, port : str, int
        Where to listen; if the port is taken, Viser tries the next ones.
    open_browser : bool
        Open the URL in the default browser.
    on_ready : callable or None
        Called with the URL once the server is up; None prints the URL to stdout.
    stop_event : threading.Event or None
        Stop serving when set (for embedding and tests).

    Returns
    -------
    str or None
        The URL that was served (None if interrupted before the server was up).

    Raises
    ------
    RunDataError
        The run folder is missing or corrupt.
    """
    run = run_dir if isinstance(run_dir, RunData) else load_run(run_dir)
    url: str | None = None
    try:
        server = open_server(host, port)
        viewer = None
        try:
            viewer = build_scene(server, run)
            viewer.start()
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
            if viewer is not None:
                viewer.stop()
            close_server(server)
    except KeyboardInterrupt:
        pass  # Ctrl-C is how a user ends the session: not an error
    return url
