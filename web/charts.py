"""uPlot charts of the run in the panel, with the current time and the flagged intervals.

Charts: gamma_i(t), gamma_dot_i(t) of law (20), mu_hat(t) of (17) (Fig. 5), the minimum
separation against E of (3), and speed and acceleration against the limits of (1a)-(1b).
Each chart is sent once. The current time is a grid line of an extra x axis whose only split
is t, so moving it sends a few bytes of axis options instead of the series again. Intervals
when the flight breaks a limit (separation below E, the flight verdict's failures) are a red
bar along the top of every chart; red is used for nothing else.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fleetsync.web import timeline
from fleetsync.web.rundata import RunData

if TYPE_CHECKING:
    import viser

__all__ = [
    "PLOT_POINTS",
    "PLOT_SERIES_MAX",
    "VIOLATION_HEX",
    "Analysis",
    "Charts",
    "analyse",
    "mu_hat_series",
]

#: Largest number of points per plotted series (a side panel is a few hundred pixels wide).
PLOT_POINTS = 400
#: Series drawn one per vehicle up to this fleet size; above it min / mean / max.
PLOT_SERIES_MAX = 12
#: Largest K * n^2 handed to mu_hat at once (memory of the window integrals, 8 bytes each).
MU_HAT_BUDGET = 4_000_000
#: The one red of the viewer: violations only.
VIOLATION_HEX = "#e01414"
_LIMIT_HEX = "#505050"

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Analysis:
    """What the panel computes from a run once, whoever looks at it (each tab reuses it).

    Attributes
    ----------
    separation : timeline.Separation or None
        The closest pair at each log time (None for a single vehicle).
    mu_hat : ndarray, shape (K,), or None
        The QoS estimate mu_hat(t) of (17) at the log times (None without a log, or when it
        cannot be computed; then ``mu_note`` says why).
    mu_note : str
        A note for the chart's title, or why mu_hat is not shown.
    """

    separation: timeline.Separation | None
    mu_hat: FloatArray | None
    mu_note: str


def mu_hat_series(run: RunData) -> tuple[FloatArray | None, str]:
    """mu_hat(t) of (17) over the log (window T = the run's QoS window) and a note.

    The adjacency log is subsampled so that K n^2 stays within MU_HAT_BUDGET; the note
    says by how much, or why there is no estimate.
    """
    from fleetsync.coordination.qos import mu_hat

    sim = run.sim
    if sim is None or run.n_vehicles < 2:
        return None, "no simulation"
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


def analyse(run: RunData) -> Analysis:
    """The closest pairs and mu_hat of a run (the slow part of building a panel)."""
    mu, note = mu_hat_series(run)
    separation = timeline.separation(run) if run.n_vehicles >= 2 else None
    return Analysis(separation=separation, mu_hat=mu, mu_note=note)


def _axes(t: float) -> tuple[dict[str, Any], ...]:
    """x and y axes, and the time marker: a top axis with one split at t, drawn as grid
    (none for t = nan)."""
    marked = bool(np.isfinite(t))
    return (
        {"scale": "x"},
        {"scale": "y"},
        {
            "scale": "x",
            "side": 0,
            "size": 0,
            "splits": (float(t),) if marked else (),
            "values": ("",) if marked else (),
            "ticks": {"show": False},
            "grid": {"show": True, "stroke": "#000000", "width": 1.5},
        },
    )


class Charts:
    """The charts of a run, each sent once; :meth:`mark` moves their time marker.

    Parameters
    ----------
    gui : viser.GuiApi
        Where to add them (inside the caller's folder).
    run : RunData
    times : ndarray, shape (K,)
        The timeline's sample times, s.
    colors : sequence of str
        Hex colour per vehicle.
    intervals : sequence of (t_start s, t_end s)
        Flagged intervals, drawn on every chart.
    analysis : Analysis
        The run's closest pairs and mu_hat (:func:`analyse`).
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        run: RunData,
        times: FloatArray,
        colors: Sequence[str],
        intervals: Sequence[tuple[float, float]],
        analysis: Analysis,
    ) -> None:
        self.idx = timeline.plot_indices(len(times), PLOT_POINTS)
        self.x = times[self.idx]
        self.handles: list[Any] = []
        self.mu_note: str | None = None
        self._flag = np.zeros(len(self.x), dtype=bool)
        for t0, t1 in intervals:
            # a bin is flagged if any of its samples is: bins start at x[k]
            hit = (self.x <= t1) & (np.append(self.x[1:], np.inf) > t0)
            self._flag |= hit
        self._time = 0.0
        self.folded = False
        names = list(run.names)

        if run.sim is not None:
            gamma, gamma_dot = run.sim.gamma[self.idx], run.sim.gamma_dot[self.idx]
        else:
            gamma = np.repeat(np.clip(self.x, 0.0, None)[:, None], run.n_vehicles, axis=1)
            gamma_dot = np.ones_like(gamma)
        self._fleet_chart(gui, "gamma_i(t) (s)", gamma, names, colors)
        self._fleet_chart(gui, "gamma_dot_i(t)", gamma_dot, names, colors)

        if run.sim is not None and run.n_vehicles >= 2:
            mu, note = analysis.mu_hat, analysis.mu_note
            if mu is not None:
                self._chart(
                    gui,
                    f"mu_hat(t), T = {run.qos_window_s:g} s{note}",
                    [(mu[self.idx], {"label": "mu_hat", "stroke": "#3060c0", "width": 1.5})],
                )
            else:
                self.mu_note = note
                gui.add_markdown(f"mu_hat(t): {note}")

        separation = analysis.separation
        if separation is not None:
            # the smallest value in each plotted bin, so that no close approach is hidden
            d = separation.d
            bins = np.minimum.reduceat(d, self.idx) if len(self.idx) < len(d) else d
            series = [(bins, {"label": "min ||x_i - x_j|| (m)", "stroke": "#202020", "width": 1.5})]
            if run.clearance_m is not None:
                e = run.clearance_m
                series.append(
                    (np.full_like(bins, e), {"label": f"E = {e:g} m", "stroke": _LIMIT_HEX,
                                             "width": 1.0, "dash": [6, 4]})
                )  # fmt: skip
                below = np.where(bins < e, bins, np.nan)
                series.append((below, {"label": "below E", "stroke": VIOLATION_HEX, "width": 3.0}))
            self._chart(gui, "minimum separation (m)", series)

        speed, accel = timeline.speeds_and_accels(run, times)
        limits = run.limits
        self._limit_chart(
            gui, "speed ||v_i|| (m/s)", speed[self.idx], names, colors,
            None if limits is None else (limits.v_max_mps, limits.v_d_max_mps), "v_max", "v_d,max",
        )  # fmt: skip
        self._limit_chart(
            gui, "acceleration ||a_i|| (m/s^2)", accel[self.idx], names, colors,
            None if limits is None else (limits.a_max_mps2, limits.a_d_max_mps2), "a_max",
            "a_d,max",
        )  # fmt: skip
        self._folded_note = gui.add_markdown(
            f"*Charts are folded away while {run.n_vehicles} vehicles play (each drawn frame "
            "of a software-rendered page pays for them); pause to see them.*",
            visible=False,
        )

    # ------------------------------------------------------------------ building
    def _per_vehicle(
        self, values: FloatArray, names: Sequence[str], colors: Sequence[str]
    ) -> tuple[list[tuple[FloatArray, dict[str, Any]]], str]:
        n = values.shape[1]
        if n <= PLOT_SERIES_MAX:
            return [
                (values[:, i], {"label": name, "stroke": colors[i], "width": 1.2})
                for i, name in enumerate(names)
            ], ""
        return [
            (values.min(axis=1), {"label": "min", "stroke": "#5080c0", "width": 1.0}),
            (values.mean(axis=1), {"label": "mean", "stroke": "#202020", "width": 1.5}),
            (values.max(axis=1), {"label": "max", "stroke": "#8050a0", "width": 1.0}),
        ], f", min / mean / max over {n} vehicles"

    def _fleet_chart(
        self, gui: Any, title: str, values: FloatArray, names: Sequence[str], colors: Sequence[str]
    ) -> None:
        series, note = self._per_vehicle(values, names, colors)
        self._chart(gui, title + note, series)

    def _limit_chart(
        self,
        gui: Any,
        title: str,
        values: FloatArray,
        names: Sequence[str],
        colors: Sequence[str],
        limits: tuple[FloatArray, FloatArray] | None,
        hard: str,
        desired: str,
    ) -> None:
        series, note = self._per_vehicle(values, names, colors)
        if limits is not None:
            top, want = float(np.min(limits[0])), float(np.min(limits[1]))
            series.append(
                (np.full(len(self.x), top), {"label": f"{hard} {top:g}", "stroke": _LIMIT_HEX,
                                             "width": 1.0, "dash": [6, 4]})
            )  # fmt: skip
            series.append(
                (np.full(len(self.x), want), {"label": f"{desired} {want:g}",
                                              "stroke": "#a0a0a0", "width": 1.0, "dash": [2, 3]})
            )  # fmt: skip
            over = values > limits[0][None, :]
            worst = np.where(
                over.any(axis=1), np.max(np.where(over, values, -np.inf), axis=1), np.nan
            )
            series.append((worst, {"label": f"over {hard}", "stroke": VIOLATION_HEX, "width": 3.0}))
        self._chart(gui, title + note, series)

    def _chart(self, gui: Any, title: str, series: list[tuple[FloatArray, dict[str, Any]]]) -> None:
        cols = [c for c, _ in series]
        finite = np.concatenate([c[np.isfinite(c)] for c in cols] + [np.zeros(0)])
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        pad = 0.06 * max(hi - lo, 1e-6)
        lo, hi = lo - pad, hi + pad
        data = [self.x, *cols]
        specs: list[dict[str, Any]] = [{"label": "t (s)"}, *(s for _, s in series)]
        if self._flag.any():
            data.append(np.where(self._flag, hi - 0.3 * pad, np.nan))
            specs.append({"label": "flagged", "stroke": VIOLATION_HEX, "width": 5.0})
        for spec in specs[1:]:
            spec.setdefault("points", {"show": False})
        handle = gui.add_uplot(
            tuple(np.asarray(d, dtype=np.float64) for d in data),
            tuple(specs),
            title=title,
            scales={"x": {"time": False}, "y": {"range": [lo, hi]}},
            axes=_axes(self._time),
            legend={"show": True},
            aspect=1.5,
        )
        self.handles.append(handle)

    # ------------------------------------------------------------------ per frame
    def fold(self, folded: bool) -> None:
        """Hide the charts (a note stands in for them) or show them again.

        A chart shown again is rebuilt by the page from the series it already holds, with
        the axes (time marker) last sent: nothing is re-sent but the visibility.
        """
        folded = bool(folded)
        if folded == self.folded:
            return
        self.folded = folded
        for handle in self.handles:
            handle.visible = not folded
        self._folded_note.visible = folded

    def mark(self, t: float) -> None:
        """Move every chart's time marker to t, s (axis options only, no series data); nan
        removes it."""
        self._time = float(t)
        axes = _axes(t)
        for handle in self.handles:
            handle.axes = axes
