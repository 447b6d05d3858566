"""uPlot charts of the run in the panel, with the current time and the flagged intervals.

Charts: gamma_i(t), gamma_dot_i(t) of law (20), mu_hat(t) of (17) (Fig. 5), the minimum
separation against E of (3), the position error ||e_x,i|| (8) against rho when one is given,
and the speed and acceleration the flight verdict checks (the commanded ||xdot_d,i||,
||xddot_d,i|| of (13), with the flown fleet maximum beside them) against the limits of
(1a)-(1b). Every series keeps each bin's smallest and largest value, so that a chart's peak
is the run's (the verdict's); a caption under each chart states its peak, vehicle and time
against the limit, and the separation chart zooms onto E when the flight breaks it.
Each chart is sent once. The current time is a grid line of an extra x axis whose only split
is t, so moving it sends a few bytes of axis options instead of the series again. Intervals
when the flight breaks a limit (separation below E, the flight verdict's failures) are a red
bar along the top of every chart; red is used for nothing else.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from fleetsync.web import timeline
from fleetsync.web.rundata import RunData

if TYPE_CHECKING:
    from typing import TypeAlias

    import viser
    import viser.uplot

    #: One chart series: its values at the chart's points and its uPlot spec.
    Column: TypeAlias = tuple[NDArray[np.float64], viser.uplot.Series]

__all__ = [
    "PLOT_POINTS",
    "PLOT_SERIES_MAX",
    "VIOLATION_HEX",
    "Analysis",
    "Charts",
    "analyse",
    "mu_hat_series",
    "y_range",
]

#: Largest number of points per plotted series (a side panel is a few hundred pixels wide).
PLOT_POINTS = 400
#: Series drawn one per vehicle up to this fleet size; above it min / mean / max.
PLOT_SERIES_MAX = 12
#: The closest approaches of the run the panel lists (each pair at its own closest).
APPROACHES_LISTED = 8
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
    approaches : tuple of (i, j, distance m, t s)
        The pairs that come closest over the run, closest first, each at its own closest
        approach (:func:`fleetsync.web.timeline.closest_pairs_of_run`).
    """

    separation: timeline.Separation | None
    mu_hat: FloatArray | None
    mu_note: str
    approaches: tuple[tuple[int, int, float, float], ...] = ()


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
    approaches = tuple(timeline.closest_pairs_of_run(run, APPROACHES_LISTED))
    return Analysis(separation=separation, mu_hat=mu, mu_note=note, approaches=approaches)


def _axes(t: float) -> tuple[viser.uplot.Axis, ...]:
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


def y_range(values: Sequence[FloatArray]) -> tuple[float, float]:
    """The y range of a chart: its finite values with a margin of 6 % of their span, and
    at least 5 % of their magnitude (a constant series gets ticks "0.96, 0.98, 1, 1.02",
    not "1, 1, 1")."""
    finite = np.concatenate([np.ravel(c)[np.isfinite(np.ravel(c))] for c in values] + [[]])
    if not finite.size:
        return 0.0, 1.0
    lo, hi = float(finite.min()), float(finite.max())
    pad = max(0.06 * (hi - lo), 0.05 * max(abs(lo), abs(hi)), 1e-3)
    return lo - pad, hi + pad


def _peak(values: FloatArray, times: FloatArray, names: Sequence[str]) -> tuple[float, str, float]:
    """(largest value, vehicle, time s) of a (K, n) series."""
    filled = np.where(np.isfinite(values), values, -np.inf)
    k, i = np.unravel_index(int(np.argmax(filled)), values.shape)
    return float(values[k, i]), names[int(i)], float(times[k])


def _caption(text: str, bad: bool = False) -> str:
    color = VIOLATION_HEX if bad else "#444"
    return f'<div style="font-size:0.78em;color:{color};padding:0 0.5em">{text}</div>'


class Charts:
    """The charts of a run, each sent once; :meth:`mark` moves their time marker.

    Each chart's series keep every bin's smallest and largest value
    (:func:`fleetsync.web.timeline.extremes`), so that a chart's peak is the run's. The
    speed and acceleration charts plot what the flight verdict checks, the commanded
    ||xdot_d,i|| and ||xddot_d,i|| of (13), with the flown fleet maximum beside it, against
    the limits; a caption under each title states its peak (vehicle and time) against the
    limit. The separation chart zooms its axis onto E when the flight breaks E.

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
        self._times = np.asarray(times, dtype=np.float64)
        self.x, _ = timeline.extremes(self._times, np.zeros(len(self._times)), PLOT_POINTS)
        self.handles: list[viser.GuiUplotHandle] = []
        self.captions: list[viser.GuiHtmlHandle] = []
        self.mu_note: str | None = None
        self._flag = np.zeros(len(self.x), dtype=bool)
        for t0, t1 in intervals:
            # a point is flagged if the stretch up to the next one meets the interval
            hit = (self.x <= t1) & (np.append(self.x[1:], np.inf) > t0)
            self._flag |= hit
        self._time = 0.0
        self.folded = False
        self._names = list(run.names)
        self._colors = list(colors)

        if run.sim is not None:
            gamma, gamma_dot = run.sim.gamma, run.sim.gamma_dot
        else:
            gamma = np.repeat(np.clip(self._times, 0.0, None)[:, None], run.n_vehicles, axis=1)
            gamma_dot = np.ones_like(gamma)
        self._fleet_chart(gui, "gamma_i(t) (s)", gamma)
        self._fleet_chart(gui, "gamma_dot_i(t)", gamma_dot)
        self._mu_chart(gui, run, analysis)
        self._separation_chart(gui, run, analysis)
        self._error_chart(gui, run)
        self._motion_charts(gui, run)
        self._folded_note = gui.add_markdown(
            f"*Charts are folded away while {run.n_vehicles} vehicles play (each drawn frame "
            "of a software-rendered page pays for them); pause to see them.*",
            visible=False,
        )

    # ------------------------------------------------------------------ building
    def _bin(self, values: FloatArray) -> FloatArray:
        """A series at the chart's points: each bin's extremes."""
        return timeline.extremes(self._times, values, PLOT_POINTS)[1]

    def _mu_chart(self, gui: viser.GuiApi, run: RunData, analysis: Analysis) -> None:
        if run.sim is None or run.n_vehicles < 2:
            return
        mu, note = analysis.mu_hat, analysis.mu_note
        if mu is None:
            self.mu_note = note
            gui.add_markdown(f"mu_hat(t): {note}")
            return
        self._chart(
            gui,
            f"mu_hat(t), T = {run.qos_window_s:g} s",
            [(self._bin(mu), {"label": "mu_hat", "stroke": "#3060c0", "width": 1.5})],
            caption=note.strip(" ()") if note else None,
        )

    def _separation_chart(self, gui: viser.GuiApi, run: RunData, analysis: Analysis) -> None:
        separation = analysis.separation
        if separation is None:
            return
        d = self._bin(separation.d)  # each bin's closest approach kept
        t_min, i, j, d_min = separation.closest
        pair = f"{run.names[i]}-{run.names[j]}"
        series: list[Column] = [
            (d, {"label": "min ||x_i - x_j||", "stroke": "#202020", "width": 1.5})
        ]
        e = run.clearance_m
        y_lim = None
        caption = f"closest {d_min:.4g} m ({pair} at t = {t_min:.2f} s)"
        bad = False
        if e is not None:
            series.append(
                (np.full_like(d, e), {"label": f"E = {e:g} m", "stroke": _LIMIT_HEX,
                                      "width": 1.0, "dash": (6, 4)})
            )  # fmt: skip
            series.append(
                (np.where(d < e, d, np.nan), {"label": "below E", "stroke": VIOLATION_HEX,
                                              "width": 3.0})
            )  # fmt: skip
            bad = d_min < e
            if bad:  # zoomed onto E: a breach of a few cm is as tall as the chart
                depth = e - d_min
                y_lim = (max(0.0, d_min - 0.5 * depth), e + 1.5 * depth)
                caption += f" &lt; E = {e:g} m, {depth:.3g} m inside E (axis zoomed to E)"
            else:
                caption += f" &ge; E = {e:g} m"
        self._chart(gui, "minimum separation (m)", series, caption=caption, bad=bad, y_lim=y_lim)

    def _error_chart(self, gui: viser.GuiApi, run: RunData) -> None:
        sim = run.sim
        if sim is None:
            return
        error = sim.e_x_norm
        if error is None:
            error = np.linalg.norm(sim.x_des - sim.x, axis=-1)
        check = next(
            (c for c in (run.verdict.checks if run.verdict else ()) if c.key == "position_error"),
            None,
        )
        bound = None if check is None else check.limit
        peak, who, at = _peak(error, sim.t, run.names)
        series, _ = self._per_vehicle(error, peak_of=who)
        caption = f"largest {peak:.4g} m ({who} at t = {at:.2f} s)"
        bad = False
        if bound is not None:
            # the verdict bounds the stacked fleet error by rho (mission.verdict)
            fleet = np.sqrt(np.sum(error * error, axis=1))
            series.append(
                (self._bin(fleet), {"label": "fleet ||e_x||", "stroke": "#202020", "width": 1.5})
            )
            series.append(self._limit_series(bound, f"rho {bound:g}"))
            bad = bool(np.max(fleet) > bound)
            caption += f"; fleet {float(np.max(fleet)):.4g} m {'&gt;' if bad else '&le;'} rho"
        else:
            caption += "; no bound rho given: reported, not checked"
        self._chart(gui, "position error ||e_x,i|| (m)", series, caption=caption, bad=bad)

    def _motion_charts(self, gui: viser.GuiApi, run: RunData) -> None:
        """Speed and acceleration: the commanded ones the verdict checks (and the flown fleet
        maximum) against the limits, or the flown (or planned) ones when none were logged."""
        flown_v, flown_a = timeline.speeds_and_accels(run, self._times)
        commanded = timeline.commanded_speeds_and_accels(run)
        limits = run.limits
        for k, (title, flown, limit, hard, desired) in enumerate(
            (
                ("speed", flown_v, None if limits is None else (limits.v_max_mps,
                 limits.v_d_max_mps), "v_max", "v_d,max"),
                ("acceleration", flown_a, None if limits is None else (limits.a_max_mps2,
                 limits.a_d_max_mps2), "a_max", "a_d,max"),
            )
        ):  # fmt: skip
            unit = "m/s" if k == 0 else "m/s^2"
            if commanded is not None:
                values = commanded[k]
                name = f"commanded {title} ||{'xdot_d' if k == 0 else 'xddot_d'},i|| ({unit})"
                what = "commanded (checked by the flight verdict)"
            elif run.sim is not None:
                values, name, what = flown, f"flown {title} ({unit})", "flown"
            else:
                values, name, what = flown, f"planned {title} ({unit})", "planned"
            extra: list[Column] = []
            if commanded is not None:
                extra.append(
                    (self._bin(np.max(flown, axis=1)),
                     {"label": "flown (max)", "stroke": "#707070", "width": 1.0, "dash": (3, 3)})
                )  # fmt: skip
            self._limit_chart(gui, name, what, values, limit, (hard, desired, unit), extra)

    def _limit_series(
        self, value: float, label: str, dash: tuple[int, int] = (6, 4), stroke: str = _LIMIT_HEX
    ) -> Column:
        return np.full(len(self.x), value), {
            "label": label, "stroke": stroke, "width": 1.0, "dash": dash,
        }  # fmt: skip

    def _per_vehicle(
        self, values: FloatArray, peak_of: str | None = None
    ) -> tuple[list[Column], str]:
        """One series per vehicle, named; above PLOT_SERIES_MAX vehicles min / mean / max
        and the series of the vehicle peak_of (the one with the chart's peak), named."""
        n = values.shape[1]
        names, colors = self._names, self._colors
        binned = self._bin(values)
        if n <= PLOT_SERIES_MAX:
            return [
                (binned[:, i], {"label": name, "stroke": colors[i], "width": 1.2})
                for i, name in enumerate(names)
            ], ""
        series: list[Column] = [
            (self._bin(values.min(axis=1)), {"label": "min", "stroke": "#5080c0", "width": 1.0}),
            (self._bin(values.mean(axis=1)), {"label": "mean", "stroke": "#202020", "width": 1.5}),
            (self._bin(values.max(axis=1)), {"label": "max", "stroke": "#8050a0", "width": 1.0}),
        ]
        if peak_of is not None:
            i = names.index(peak_of)
            series.append((binned[:, i], {"label": peak_of, "stroke": colors[i], "width": 1.5}))
        return series, f", min / mean / max over {n} vehicles"

    def _fleet_chart(self, gui: viser.GuiApi, title: str, values: FloatArray) -> None:
        series, note = self._per_vehicle(values)
        self._chart(gui, title, series, caption=note.lstrip(", ") or None)

    def _limit_chart(
        self,
        gui: viser.GuiApi,
        title: str,
        what: str,
        values: FloatArray,
        limits: tuple[FloatArray, FloatArray] | None,
        labels: tuple[str, str, str],
        extra: list[Column],
    ) -> None:
        """A (K, n) quantity against its hard limit (and the planning one): the over-limit
        part in red, the peak against the limit in the caption."""
        hard, desired, unit = labels
        peak, who, at = _peak(values, self._times, self._names)
        series, note = self._per_vehicle(values, peak_of=who)
        series.extend(extra)
        caption = f"{what}: peak {peak:.4g} {unit} ({who} at t = {at:.2f} s)"
        bad = False
        if limits is not None:
            top, want = float(np.min(limits[0])), float(np.min(limits[1]))
            series.append(self._limit_series(top, f"{hard} {top:g}"))
            series.append(self._limit_series(want, f"{desired} {want:g}", (2, 3), "#a0a0a0"))
            over = values > limits[0][None, :] * (1 + 1e-9)
            worst = np.where(over.any(axis=1), np.max(np.where(over, values, -np.inf), axis=1),
                             np.nan)  # fmt: skip
            series.append((self._bin(worst), {"label": f"over {hard}", "stroke": VIOLATION_HEX,
                                               "width": 3.0}))  # fmt: skip
            bad = bool(over.any())
            i = self._names.index(who)
            caption += f" {'&gt;' if bad else '&le;'} {hard} {float(limits[0][i]):g} {unit}"
        self._chart(gui, title, series, caption=caption + note, bad=bad)

    def _chart(
        self,
        gui: viser.GuiApi,
        title: str,
        series: list[Column],
        *,
        caption: str | None = None,
        bad: bool = False,
        y_lim: tuple[float, float] | None = None,
    ) -> None:
        cols = [c for c, _ in series]
        lo, hi = y_range(cols) if y_lim is None else y_lim
        data = [self.x, *cols]
        specs: list[viser.uplot.Series] = [{"label": "t (s)"}, *(s for _, s in series)]
        if self._flag.any():
            data.append(np.where(self._flag, hi - 0.02 * (hi - lo), np.nan))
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
        if caption:  # under the chart: its peak (or lowest) against the limit
            self.captions.append(gui.add_html(_caption(caption, bad)))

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
        shown: list[viser.GuiUplotHandle | viser.GuiHtmlHandle] = [*self.handles, *self.captions]
        for handle in shown:
            handle.visible = not folded
        self._folded_note.visible = folded

    def mark(self, t: float) -> None:
        """Move every chart's time marker to t, s (axis options only, no series data); nan
        removes it."""
        self._time = float(t)
        axes = _axes(t)
        for handle in self.handles:
            handle.axes = axes
