"""Figures of a plan: paths from above and the side (Fig. 3), speed and acceleration, separation.

Each function returns a :class:`matplotlib.figure.Figure` built without pyplot (no global
state; ``fig.savefig`` renders with the Agg canvas), from samples of the plan's curves.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

from fleetsync.geometry.obstacles import Obstacle, Outline
from fleetsync.planner.plan import Plan

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.patches import Patch

__all__ = ["paths_figure", "separation_figure", "speed_accel_figure"]

_LABELLED = 16  # fleets up to this size get IC_i / FC_i labels and a legend


def _colors(n: int) -> list:
    from matplotlib import colormaps

    if n <= 10:
        return [colormaps["tab10"](i) for i in range(n)]
    return [colormaps["turbo"](i / max(n - 1, 1)) for i in range(n)]


def _times(plan: Plan, samples: int) -> NDArray[np.float64]:
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 2:
        raise ValueError(f"samples must be an integer >= 2, got {samples!r}")
    return np.linspace(0.0, float(plan.t_final.max()), int(samples))


def _limits(value: float | Sequence[float], n: int, name: str) -> NDArray[np.float64]:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite float or have shape ({n},), got {value!r}")
    return a


def _patch(outline: Outline) -> Patch:
    """The matplotlib patch of an obstacle's outline (geometry.obstacles.Outline)."""
    from matplotlib.patches import Circle, Polygon, Rectangle

    pts = outline.points
    if outline.shape == "circle":
        return Circle((pts[0, 0], pts[0, 1]), outline.radius)
    if outline.shape == "rectangle":
        size = pts[1] - pts[0]
        return Rectangle((pts[0, 0], pts[0, 1]), size[0], size[1])
    return Polygon(pts, closed=True)


def _draw_obstacles(
    ax: Axes,
    obstacles: Sequence[Obstacle],
    axes: tuple[int, int],
    clearance: float,
) -> None:
    """Obstacles projected on the plane of two coordinate axes (0 x, 1 y, 2 z), grey; the
    clearance they must be kept from, dashed (each obstacle's ``outline``)."""
    for ob in obstacles:
        body = _patch(ob.outline(axes))
        body.set(facecolor="0.6", edgecolor="0.35", alpha=0.55, zorder=1)
        ax.add_patch(body)
        if clearance > 0.0:
            ring = _patch(ob.outline(axes, clearance))
            ring.set(fill=False, edgecolor="0.35", ls=":", lw=0.8, zorder=1)
            ax.add_patch(ring)


def _draw_geofence(ax: Axes, geofence: tuple[ArrayLike, ArrayLike], axes: tuple[int, int]) -> None:
    """The geofence box on the plane of two axes, dashed; a pinned axis is a line."""
    from matplotlib.patches import Rectangle

    lo, hi = (np.asarray(v, dtype=np.float64) for v in geofence)
    a, b = axes
    ax.add_patch(
        Rectangle(
            (lo[a], lo[b]),
            hi[a] - lo[a],
            hi[b] - lo[b],
            fill=False,
            edgecolor="tab:red",
            ls="--",
            lw=1.0,
            zorder=1,
            label="geofence",
        )
    )


def paths_figure(
    plan: Plan,
    flown: ArrayLike | None = None,
    title: str = "",
    samples: int = 600,
    *,
    obstacles: Sequence[Obstacle] = (),
    obstacle_clearance: float = 0.0,
    geofence: tuple[ArrayLike, ArrayLike] | None = None,
) -> Figure:
    """The planned paths from above (Fig. 3 style) and from the side, with the scene.

    The top view (x, y, equal scales) carries IC_i / FC_i marks; the side view (x, z) below
    it shows the height of every path. Both draw the obstacles (grey, with the
    clearance they must be kept from dotted) and the geofence (dashed red).

    Parameters
    ----------
    plan : Plan
    flown : array_like, shape (K, n, 3), optional
        Positions flown in simulation (m), drawn dashed.
    title : str
    samples : int
        Time samples per path.
    obstacles : sequence of geometry.obstacles.Obstacle
    obstacle_clearance : float
        Distance the paths keep from the obstacles, m (drawn around each one).
    geofence : (lo (3,), hi (3,)) or None
        The box the paths stay in, m.
    """
    if not isinstance(plan, Plan):
        raise ValueError(f"plan must be a Plan, got {type(plan).__name__}")
    n = len(plan.names)
    # fixed margins instead of a layout engine: constrained layout was half of savefig's time
    fig = Figure(figsize=(7.4, 7.6))
    fig.subplots_adjust(left=0.09, right=0.84, bottom=0.07, top=0.95, hspace=0.25)
    ax, side = fig.subplots(2, 1, height_ratios=(3, 1.2))
    x = plan.evaluate(_times(plan, samples))
    f = None
    if flown is not None:
        f = np.asarray(flown, dtype=np.float64)
        if f.ndim != 3 or f.shape[1] != n or f.shape[2] != 3:
            raise ValueError(f"flown must have shape (K, {n}, 3), got {f.shape}")
    colors = _colors(n)
    for view, axes in ((ax, (0, 1)), (side, (0, 2))):
        _draw_obstacles(view, obstacles, axes, float(obstacle_clearance))
        if geofence is not None:
            _draw_geofence(view, geofence, axes)
        a, b = axes
        for i, name in enumerate(plan.names):
            view.plot(x[i, :, a], x[i, :, b], color=colors[i], lw=1.4, label=name)
            view.plot(x[i, 0, a], x[i, 0, b], "o", color=colors[i], ms=5)
            view.plot(x[i, -1, a], x[i, -1, b], "s", color=colors[i], ms=5)
            if f is not None:
                view.plot(f[:, i, a], f[:, i, b], "--", color=colors[i], lw=1.0)
        view.grid(alpha=0.3)
    if n <= _LABELLED:
        for i in range(n):
            for k, text, offset in ((0, "IC", (4, 4)), (-1, "FC", (4, -10))):
                ax.annotate(
                    f"{text}{i + 1}",
                    (x[i, k, 0], x[i, k, 1]),
                    textcoords="offset points",
                    xytext=offset,
                    fontsize=7,
                )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    lo, hi = side.get_ylim()
    if hi - lo < 2.0:  # a planar mission: show its height, not a rounding-error scale
        mid = 0.5 * (lo + hi)
        side.set_ylim(mid - 1.0, mid + 1.0)
    side.ticklabel_format(axis="y", useOffset=False)
    side.set_xlabel("x [m]")
    side.set_ylabel("z [m]")
    side.set_title("side view: height", fontsize=9)
    if n <= _LABELLED:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))  # off the marks
    ax.set_title(title or "Planned paths from above (o start IC, square goal FC)")
    return fig


def speed_accel_figure(
    plan: Plan,
    *,
    v_min: float | Sequence[float],
    v_max: float | Sequence[float],
    a_max: float | Sequence[float],
    samples: int = 600,
) -> Figure:
    """||x_i'(t)|| (m/s) and ||x_i''(t)|| (m/s^2) against the desired limits of (1a)-(1b).

    Parameters
    ----------
    plan : Plan
    v_min, v_max, a_max : float or sequence (n,)
        v_d,min, v_d,max (m/s) and a_d,max (m/s^2); per-vehicle limits are drawn as the
        tightest of them (dashed) with the others faint.
    samples : int
    """
    if not isinstance(plan, Plan):
        raise ValueError(f"plan must be a Plan, got {type(plan).__name__}")
    n = len(plan.names)
    lo = _limits(v_min, n, "v_min")
    hi = _limits(v_max, n, "v_max")
    acc = _limits(a_max, n, "a_max")
    fig = Figure(figsize=(7.5, 5.5), layout="constrained")
    ax_v, ax_a = fig.subplots(2, 1, sharex=True)
    t = _times(plan, samples)
    # each vehicle only up to its own arrival: afterwards it is held (speed 0 is no violation)
    arrived = t[None, :] > plan.t_final[:, None]
    speed = np.ma.masked_array(np.linalg.norm(plan.evaluate(t, derivative=1), axis=-1), arrived)
    accel = np.ma.masked_array(np.linalg.norm(plan.evaluate(t, derivative=2), axis=-1), arrived)
    colors = _colors(n)
    labelled = n <= _LABELLED
    for i, name in enumerate(plan.names):
        ax_v.plot(t, speed[i], color=colors[i], lw=1.1, label=name if labelled else None)
        ax_a.plot(t, accel[i], color=colors[i], lw=1.1)
    for values, ax, label, style in (
        (hi, ax_v, "v_d,max", "--"),
        (lo, ax_v, "v_d,min", ":"),
        (acc, ax_a, "a_d,max", "--"),
    ):
        tight = values.min() if label != "v_d,min" else values.max()
        for v in np.unique(values):
            ax.axhline(v, color="k", ls=style, lw=0.6, alpha=0.35)
        ax.axhline(tight, color="k", ls=style, lw=1.0, label=label)
    ax_v.set_ylabel("speed [m/s]")
    ax_a.set_ylabel("acceleration [m/s^2]")
    ax_a.set_xlabel("t [s]")
    for ax in (ax_v, ax_a):
        ax.grid(alpha=0.3)
        ax.set_ylim(bottom=0)
    # explicit places: "best" scans every point of every curve (slow for large fleets)
    ax_v.legend(fontsize=7, ncol=4, loc="upper right")  # large fleets: the limits only
    ax_a.legend(fontsize=7, loc="upper right")
    fleet = "" if labelled else f" ({n} vehicles)"
    ax_v.set_title(f"Speed and acceleration against the planning limits (1a)-(1b){fleet}")
    return fig


def separation_figure(plan: Plan, clearance: float, samples: int = 600) -> Figure:
    """||x_i(t) - x_j(t)|| (m) for every pair (faint) and their minimum (bold) against E.

    Parameters
    ----------
    plan : Plan
    clearance : float
        E of (3), m.
    samples : int
    """
    if not isinstance(plan, Plan):
        raise ValueError(f"plan must be a Plan, got {type(plan).__name__}")
    e = float(clearance)
    if not np.isfinite(e) or e <= 0.0:
        raise ValueError(f"clearance must be finite and > 0 m, got {clearance!r}")
    fig = Figure(figsize=(7.0, 3.6), layout="constrained")
    ax = fig.subplots()
    t = _times(plan, samples)
    x = plan.evaluate(t)
    n = x.shape[0]
    iu, ju = np.triu_indices(n, 1)
    d = np.linalg.norm(x[iu] - x[ju], axis=-1)
    if d.size:
        alpha = max(0.05, min(0.6, 20.0 / d.shape[0]))
        ax.plot(t, d.T, color="0.55", lw=0.6, alpha=alpha)
        ax.plot(t, d.min(axis=0), color="tab:blue", lw=2.0, label="minimum over pairs")
    ax.axhline(e, color="tab:red", ls="--", lw=1.2, label=f"E = {e:g} m")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("separation [m]")
    top = max(3.0 * e, float(np.percentile(d, 50)) if d.size else 1.0)
    ax.set_ylim(0, top)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title("Pairwise separation at the same time t (3)")
    return fig
