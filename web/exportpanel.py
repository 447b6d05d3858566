"""The panel of the exported file: the live view's verdict, flagged intervals, closest
approaches and charts, offline.

The exported file is Viser's standalone player, which records the scene only. This module
writes what the live panel shows as plain HTML and SVG: the flight verdict
(``viewer._verdict_html``), the flagged intervals on a strip as wide as the timeline and as a
list, the closest pairs of the run, and every chart of :class:`fleetsync.web.charts.Charts`
(recorded through a stand-in for Viser's GUI, so that the exported charts are the live ones,
each bin's extremes included) drawn as SVG polylines with a time marker. Every interval,
pair and chart is a seek target: ``data-seek`` holds the time the page's script
(:mod:`fleetsync.web.pagescript`) moves the player to.
"""

from __future__ import annotations

import html
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import NDArray

from fleetsync.web.charts import VIOLATION_HEX, Charts

if TYPE_CHECKING:
    import viser.uplot

    from fleetsync.web.viewer import MissionViewer

__all__ = ["PAIRS_LISTED", "RecordedChart", "chart_svg", "panel_html", "record_charts"]

#: Closest pairs of the run listed in the exported panel.
PAIRS_LISTED = 8
_W, _H = 330.0, 170.0  # chart size, px
_LEFT, _RIGHT, _TOP, _BOTTOM = 40.0, 8.0, 8.0, 20.0  # plot margins, px

FloatArray = NDArray[np.float64]


@dataclass
class RecordedChart:
    """One chart as Charts built it: title, series (data and uPlot specs), y range, and the
    caption written under it."""

    title: str
    data: tuple[FloatArray, ...]
    series: tuple[viser.uplot.Series, ...]
    y_range: tuple[float, float]
    caption: str = ""


@dataclass
class _Handle:
    """What Charts keeps of a GUI element: its visibility and content."""

    content: str = ""
    visible: bool = True
    axes: tuple[viser.uplot.Axis, ...] | None = None


@dataclass
class _RecordingGui:
    """A stand-in for Viser's GUI that records the charts and captions added to it."""

    charts: list[RecordedChart] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def add_uplot(
        self,
        data: tuple[FloatArray, ...],
        series: tuple[viser.uplot.Series, ...],
        *,
        title: str,
        scales: dict[str, viser.uplot.Scale],
        **_: object,
    ) -> _Handle:
        lo, hi = cast("tuple[float, float]", scales["y"]["range"])  # Charts sets both ends
        self.charts.append(RecordedChart(title, tuple(data), tuple(series), (float(lo), float(hi))))
        return _Handle()

    def add_html(self, content: str, **_: object) -> _Handle:
        if self.charts:
            self.charts[-1].caption = content  # a caption follows its chart
        return _Handle(content)

    def add_markdown(self, content: str, **kwargs: object) -> _Handle:
        if kwargs.get("visible", True):
            self.notes.append(content)
        return _Handle(content)


def record_charts(viewer: MissionViewer) -> tuple[list[RecordedChart], list[str]]:
    """The live panel's charts of a viewer (a MissionViewer), and its notes."""
    gui = _RecordingGui()
    Charts(
        gui,  # type: ignore[arg-type]
        viewer.run,
        viewer._times,
        [f"#{int(c[0]):02x}{int(c[1]):02x}{int(c[2]):02x}" for c in viewer._colors],
        [(t0, t1) for t0, t1, _ in viewer.intervals],
        viewer.analysis,
    )
    return gui.charts, gui.notes


def _ticks(lo: float, hi: float, count: int = 4) -> list[float]:
    span = max(hi - lo, 1e-12)
    raw = span / count
    power = 10.0 ** np.floor(np.log10(raw))
    step = next(m * power for m in (1.0, 2.0, 2.5, 5.0, 10.0) if raw <= m * power)
    first = np.ceil(lo / step) * step
    values = np.arange(first, hi + 1e-9 * span, step)
    return [0.0 if abs(v) < 1e-9 * step else float(v) for v in values]  # no "-0"


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def chart_svg(chart: RecordedChart, duration_s: float) -> str:
    """One chart as an inline SVG: its series as polylines (NaN breaks a line), y ticks,
    and a time marker line (class fleetsync-marker) the page's script moves."""
    x = np.asarray(chart.data[0], dtype=np.float64)
    lo, hi = chart.y_range
    w, h = _W - _LEFT - _RIGHT, _H - _TOP - _BOTTOM
    t_end = max(duration_s, 1e-9)

    def px(t: FloatArray) -> FloatArray:
        return _LEFT + w * t / t_end

    def py(v: FloatArray) -> FloatArray:
        return _TOP + h * (hi - np.clip(v, lo, hi)) / max(hi - lo, 1e-12)

    parts = [
        f'<svg class="fleetsync-chart" width="{_W:g}" height="{_H:g}" '
        f'data-left="{_LEFT:g}" data-width="{w:g}" data-duration="{t_end:.6g}" '
        'style="display:block;font:10px system-ui,sans-serif">',
        f'<rect x="{_LEFT:g}" y="{_TOP:g}" width="{w:g}" height="{h:g}" fill="#fff" '
        'stroke="#ccc"/>',
    ]
    for v in _ticks(lo, hi):
        y = float(py(np.array([v]))[0])
        parts.append(
            f'<line x1="{_LEFT:g}" x2="{_LEFT + w:g}" y1="{y:.1f}" y2="{y:.1f}" stroke="#eee"/>'
            f'<text x="{_LEFT - 3:g}" y="{y + 3:.1f}" text-anchor="end">{_fmt(v)}</text>'
        )
    for v in _ticks(0.0, t_end, 5):
        xx = float(px(np.array([v]))[0])
        parts.append(f'<text x="{xx:.1f}" y="{_H - 6:g}" text-anchor="middle">{_fmt(v)}</text>')
    legend = []
    for values, spec in zip(chart.data[1:], chart.series[1:], strict=True):
        series = np.asarray(values, dtype=np.float64)
        stroke = html.escape(str(spec.get("stroke", "#000")))
        dash = spec.get("dash")
        dash_attr = f' stroke-dasharray="{" ".join(str(d) for d in dash)}"' if dash else ""
        ok = np.isfinite(series)
        breaks = np.flatnonzero(np.diff(ok.astype(int))) + 1
        for piece in np.split(np.arange(len(series)), breaks):
            if not len(piece) or not ok[piece[0]]:
                continue
            pts = " ".join(
                f"{a:.1f},{b:.1f}" for a, b in zip(px(x[piece]), py(series[piece]), strict=True)
            )
            parts.append(
                f'<polyline points="{pts}" fill="none" stroke="{stroke}" '
                f'stroke-width="{float(spec.get("width", 1.0)):g}"{dash_attr}/>'
            )
        label = html.escape(str(spec.get("label", "")))
        legend.append(f'<span style="color:{stroke}">&#9632;</span> {label}')
    parts.append(
        f'<line class="fleetsync-marker" x1="{_LEFT:g}" x2="{_LEFT:g}" y1="{_TOP:g}" '
        f'y2="{_TOP + h:g}" stroke="#000" stroke-width="1.5"/></svg>'
    )
    return (
        '<div class="fleetsync-chart-box" style="margin:6px 0 10px 0">'
        f'<div style="font-weight:600;font-size:12px;text-align:center">'
        f"{html.escape(chart.title)}</div>{''.join(parts)}"
        f'<div style="font-size:10px;line-height:1.3">{" &nbsp;".join(legend)}</div>'
        f"{chart.caption}</div>"
    )


def _seek_link(t: float, text: str, color: str = "#1c5fb8") -> str:
    return f'<a href="#" data-seek="{t:.6g}" style="color:{color};text-decoration:none">{text}</a>'


def panel_html(viewer: MissionViewer, verdict_html: str, strip_html: str) -> str:
    """The exported panel's body: verdict, flagged intervals, closest pairs, charts."""
    run = viewer.run
    e = run.clearance_m
    sections = []
    if verdict_html:
        sections.append(verdict_html)
    if viewer.intervals:
        listed = "".join(
            "<li>"
            + _seek_link(t0, f"{t0:.2f}-{t1:.2f} s", VIOLATION_HEX)
            + f" {html.escape(what)}</li>"
            for t0, t1, what in viewer.intervals[:40]
        )
        more = len(viewer.intervals) - 40
        tail = f"<li>... {more} more</li>" if more > 0 else ""
        sections.append(
            f'<div style="margin-top:8px"><b>Flagged intervals</b>{strip_html}'
            f'<ul style="margin:2px 0;padding-left:1.2em">{listed}{tail}</ul></div>'
        )
    pairs = list(viewer.analysis.approaches[:PAIRS_LISTED])
    if pairs:
        rows: list[str] = []
        for i, j, d, t in pairs:
            below = e is not None and d < e
            against = "" if e is None else (f" &lt; E = {e:g} m" if below else f" &ge; E = {e:g} m")
            text = f"{html.escape(run.names[i])}-{html.escape(run.names[j])} {d:.2f} m{against}"
            rows.append(
                f"<li>{_seek_link(t, f'{t:.2f} s', VIOLATION_HEX if below else '#1c5fb8')}"
                f" {text}</li>"
            )
        sections.append(
            '<div style="margin-top:8px"><b>Closest approaches</b> (click a time to go '
            f'there)<ol style="margin:2px 0;padding-left:1.4em">{"".join(rows)}</ol></div>'
        )
    charts, notes = record_charts(viewer)
    body = "".join(chart_svg(c, run.duration_s) for c in charts)
    notes_html = "".join(f"<div>{html.escape(n)}</div>" for n in notes)
    sections.append(f'<div style="margin-top:8px"><b>Charts</b>{notes_html}{body}</div>')
    return "".join(sections)
