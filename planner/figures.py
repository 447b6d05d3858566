"""Figures of a plan: paths from above (Fig. 3), speed and acceleration, separation.

Each function returns a :class:`matplotlib.figure.Figure` built without pyplot.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from planner.plan import Plan

__all__ = ["paths_figure", "separation_figure", "speed_accel_figure"]


def _colors(n: int) -> list:
    from matplotlib import colormaps

    if n <= 10:
        return [colormaps["tab10"](i) for i in range(n)]
    return [colormaps["turbo"](i / max(n - 1, 1)) for i in range(n)]


def _times(plan: Plan, samples: int = 600) -> np.ndarray:
    return np.linspace(0.0, float(plan.t_final.max()), samples)


def paths_figure(plan: Plan, flown: ArrayLike | None = None, title: str = "") -> Figure:
    """The planned paths seen from above with IC_i / FC_i marks (Fig. 3 style).

    ``flown`` (K, n, 3), if given, is drawn dashed (the paths flown in simulation).
    """
    fig = Figure(figsize=(6.4, 6.0), layout="constrained")
    ax = fig.subplots()
    t = _times(plan)
    x = plan.evaluate(t)
    colors = _colors(len(plan.names))
    for i, name in enumerate(plan.names):
        ax.plot(x[i, :, 0], x[i, :, 1], color=colors[i], lw=1.6, label=name)
        ax.plot(*x[i, 0, :2], "o", color=colors[i])
        ax.plot(*x[i, -1, :2], "s", color=colors[i])
        ax.annotate(
            f"IC{i + 1}", x[i, 0, :2], textcoords="offset points", xytext=(4, 4), fontsize=7
        )
        ax.annotate(f"FC{i + 1}", x[i, -1, :2], textcoords="offset points", xytext=(4, -10),
                    fontsize=7)  # fmt: skip
    if flown is not None:
        f = np.asarray(flown)
        for i in range(f.shape[1]):
            ax.plot(f[:, i, 0], f[:, i, 1], "--", color=colors[i], lw=1.0)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc="best")
    ax.set_title(title or "Planned paths (o start, square goal)")
    return fig


def speed_accel_figure(
    plan: Plan,
    *,
    v_min: Sequence[float],
    v_max: Sequence[float],
    a_max: Sequence[float],
) -> Figure:
    """||x_i'(t)|| and ||x_i''(t)|| against the desired limits of (1a)-(1b)."""
    fig = Figure(figsize=(7.5, 5.5), layout="constrained")
    ax_v, ax_a = fig.subplots(2, 1, sharex=True)
    t = _times(plan)
    speed = np.linalg.norm(plan.evaluate(t, derivative=1), axis=-1)
    accel = np.linalg.norm(plan.evaluate(t, derivative=2), axis=-1)
    colors = _colors(len(plan.names))
    for i, name in enumerate(plan.names):
        ax_v.plot(t, speed[i], color=colors[i], lw=1.2, label=name)
        ax_a.plot(t, accel[i], color=colors[i], lw=1.2)
    ax_v.axhline(max(v_max), color="k", ls="--", lw=1.0, label="v_d,max")
    ax_v.axhline(min(v_min), color="k", ls=":", lw=1.0, label="v_d,min")
    ax_a.axhline(max(a_max), color="k", ls="--", lw=1.0, label="a_d,max")
    ax_v.set_ylabel("speed [m/s]")
    ax_a.set_ylabel("acceleration [m/s^2]")
    ax_a.set_xlabel("t [s]")
    for ax in (ax_v, ax_a):
        ax.grid(alpha=0.3)
        ax.set_ylim(bottom=0)
    ax_v.legend(fontsize=7, ncol=4)
    ax_a.legend(fontsize=7)
    ax_v.set_title("Speed and acceleration against the planning limits")
    return fig


def separation_figure(plan: Plan, clearance: float) -> Figure:
    """||x_i(t) - x_j(t)|| for every pair (faint) and their minimum (bold) against E."""
    fig = Figure(figsize=(7.0, 3.6), layout="constrained")
    ax = fig.subplots()
    t = _times(plan)
    x = plan.evaluate(t)
    n = x.shape[0]
    iu, ju = np.triu_indices(n, 1)
    d = np.linalg.norm(x[iu] - x[ju], axis=-1)
    for row in d:
        ax.plot(t, row, color="0.6", lw=0.6, alpha=0.6)
    if d.size:
        ax.plot(t, d.min(axis=0), color="tab:blue", lw=2.0, label="minimum over pairs")
    ax.axhline(clearance, color="tab:red", ls="--", lw=1.2, label=f"E = {clearance:g} m")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("separation [m]")
    ax.set_ylim(0, max(3 * clearance, float(np.percentile(d, 50)) if d.size else 1.0))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Pairwise separation at the same time t")
    return fig
