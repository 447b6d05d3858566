"""A run as one self-contained HTML file that plays the mission from file:// (no server).

The scene of :mod:`fleetsync.web.viewer` is built on a private Viser server, recorded with Viser's
scene serializer while the timeline is stepped at a fixed frame rate (``insert_sleep``
between frames), and written as Viser's standalone player with the recording embedded.
GUI panels and plots are not part of a recording: the file adds its own page title (the
mission name) and a panel with what the live one shows: a heading with the fleet, duration
and flight verdict, a readout (the closest pair and its distance) that follows the player's
time, the verdict's checks, the flagged intervals, the closest approaches of the run and the
charts, each interval and approach a link that seeks the player there
(:mod:`fleetsync.web.exportpanel`). It opens paused at t = 0; every key seeks (space,
arrows one frame, PageUp/PageDown one second, Home/End the mission's start and end:
:mod:`fleetsync.web.pagescript`).
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import tempfile
from pathlib import Path

import numpy as np

from fleetsync.web import exportpanel, pagescript, timeline
from fleetsync.web.rundata import RunData, load_run
from fleetsync.web.viewer import (
    MissionViewer,
    _strip_html,
    _verdict_html,
    build_scene,
    close_server,
    open_server,
)

__all__ = [
    "DEFAULT_FPS",
    "MAX_FRAMES",
    "FrameRateError",
    "default_fps",
    "export_html",
    "frame_times",
    "max_fps",
    "summary_line",
]

#: Upper bound on recorded frames (the file grows with every frame).
MAX_FRAMES = 3000
#: Frame rate of an export when none is asked for, Hz (lowered for long missions).
DEFAULT_FPS = 20.0


class FrameRateError(ValueError):
    """The frame rate asked of an export is unusable (a setting the user chose)."""


def max_fps(duration_s: float) -> float:
    """The highest frame rate that records ``duration_s`` in at most MAX_FRAMES frames, Hz."""
    return (MAX_FRAMES - 1) / duration_s if duration_s > 0 else np.inf


def default_fps(duration_s: float) -> float:
    """DEFAULT_FPS, or lower where a mission that long would need more than MAX_FRAMES, Hz.

    A 10-minute mission (a slow minimum-energy plan, say) is recorded at 5 Hz rather than
    refused: the frame cap bounds the file's size, and the user did not choose the rate.
    """
    return float(min(DEFAULT_FPS, max_fps(duration_s)))


def _three_digits_down(x: float) -> float:
    """x > 0 rounded down to three significant digits (a rate that still fits)."""
    unit = 10.0 ** (math.floor(math.log10(x)) - 2)
    return math.floor(x / unit) * unit


def frame_times(duration_s: float, fps: float) -> np.ndarray:
    """Frame times 0, 1/fps, ... up to and including the end of the timeline, s.

    Raises
    ------
    FrameRateError
        fps is not a positive number, or gives more than MAX_FRAMES frames.
    """
    if not (np.isfinite(fps) and fps > 0):
        raise FrameRateError(f"fps must be finite and > 0 Hz, got {fps}")
    if not (np.isfinite(duration_s) and duration_s >= 0):
        raise ValueError(f"duration_s must be finite and >= 0 s, got {duration_s}")
    steps = np.floor(duration_s * fps + 1e-9)
    # counted before any array is made: an --fps of 1e12 must not allocate its frames
    end = 1 if steps / fps < duration_s - 1e-9 else 0  # a last frame that shows the end
    count = steps + 1 + end
    if count > MAX_FRAMES:
        raise FrameRateError(
            f"fps = {fps:g} Hz over {duration_s:.3g} s is {count:.0f} frames, more than "
            f"{MAX_FRAMES}; lower fps to at most {_three_digits_down(max_fps(duration_s)):g} Hz"
        )
    times = np.arange(int(steps) + 1) / fps
    return np.append(times, duration_s) if end else times


def export_html(
    run: str | Path | RunData,
    out_path: str | Path,
    fps: float | None = None,
    *,
    layers: dict[str, bool] | None = None,
    environment_map: bool = False,
    dark_mode: bool = False,
) -> Path:
    """Write the mission as one HTML file that plays in a browser from file://.

    Parameters
    ----------
    run : str, Path or RunData
        A run folder or a loaded run.
    out_path : str or Path
        The HTML file to write; replaced atomically (temporary file, then rename).
    fps : float or None
        Frames per second of mission time recorded, Hz (the file grows linearly in it);
        None: :func:`default_fps` of the run's duration.
    layers : dict or None
        Which layers to record ("paths", "links", "labels", "trails", "references",
        "velocities");
        defaults as in the live viewer.
    environment_map : bool
        Use Viser's HDRI lighting (default off: plain lights; the HDRI stalls software
        WebGL for seconds before the first frame).
    dark_mode : bool
        Dark colour scheme of the player.

    Returns
    -------
    Path
        out_path.

    Raises
    ------
    RunDataError
        The run folder is missing or corrupt.
    FrameRateError
        fps is not positive, or asks for more than MAX_FRAMES frames.
    """
    data = run if isinstance(run, RunData) else load_run(run)
    times = frame_times(data.duration_s, default_fps(data.duration_s) if fps is None else fps)
    target = Path(out_path)
    server = open_server("127.0.0.1", 0)
    try:
        viewer = build_scene(
            server, data, gui=False, layers=layers, environment_map=environment_map
        )
        serializer = server.get_scene_serializer()
        readouts: list[tuple[float, str]] = []
        previous = 0.0
        for t in times:
            serializer.insert_sleep(float(t - previous))
            viewer.seek(float(t))
            previous = float(t)
            readouts.append((float(t), _plain(viewer.readout())))
        serializer.insert_sleep(1.0)  # hold the final state before the player loops
        html = serializer.as_html(dark_mode=dark_mode)
    finally:
        close_server(server)
    html = _decorate(html, data, readouts, viewer)
    _write_atomically(target, html)
    return target


def _plain(markup: str) -> str:
    """The readout without its HTML (the exported overlay shows text)."""
    return re.sub(r"<[^>]+>", " ", markup.replace("<br>", " · ")).replace("  ", " ").strip()


def summary_line(run: RunData, separation: timeline.Separation | None = None) -> str:
    """Fleet, duration, source, closest approach and flight verdict, in one line.

    separation is the run's (``timeline.separation``), computed here when not given.
    """
    source = "simulation" if run.sim is not None else "plan at nominal pace"
    parts = [f"{run.n_vehicles} vehicles, {run.duration_s:.2f} s, from {source}"]
    if run.n_vehicles >= 2:
        sep = separation if separation is not None else timeline.separation(run)
        t, i, j, d = sep.closest
        e = "" if run.clearance_m is None else f" (E = {run.clearance_m:g} m)"
        parts.append(f"closest approach {run.names[i]}-{run.names[j]} {d:.2f} m at {t:.2f} s{e}")
    if run.verdict is not None:
        failed = [c.label for c in run.verdict.checks if not c.ok]
        parts.append(
            "flight verdict: all limits kept"
            if not failed
            else "flight verdict: failed " + ", ".join(failed)
        )
    return " · ".join(parts)


def _decorate(
    html: str, run: RunData, readouts: list[tuple[float, str]], viewer: MissionViewer
) -> str:
    """Viser's player with the mission's title and panel, starting paused at 0."""
    panel = exportpanel.panel_html(
        viewer,
        _verdict_html(run.verdict) if run.verdict is not None else "",
        _strip_html(viewer.intervals, run.duration_s) if viewer.intervals else "",
    )
    title, body = pagescript.export_head(
        run.mission_name,
        summary_line(run, viewer.separation),
        readouts,
        panel=panel,
        duration_s=run.duration_s,
    )
    html = re.sub(r"<title>.*?</title>", lambda _: title, html, count=1, flags=re.S)
    if title not in html:
        html = html.replace("</head>", title + "</head>", 1)
    at = html.rfind("</body>")
    return html[:at] + body + html[at:] if at >= 0 else html + body


def _write_atomically(path: Path, text: str) -> None:
    """Write a temporary file next to path, then rename it onto path (atomic on POSIX), so
    an interrupted export leaves no half-written file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 is not what an exported page needs
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
