"""Figures of a simulated mission, in the style of the paper's Figs. 4-9.

Every function takes arrays and returns a :class:`matplotlib.figure.Figure` built without
pyplot, so no global figure state is kept and nothing needs a display.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

__all__ = [
    "coordination_figure",
    "qos_figure",
    "separation_figure",
    "x_tc_figure",
]


def _figure(width_in: float, height_in: float, rows: int = 1, cols: int = 1, **kw) -> Figure:
    """A figure with fixed margins in inches (left 0.8, right 0.2, bottom 0.55, top 0.35).

    Fixed margins instead of a layout engine: constrained layout measured every text's
    bounding box at each save, about half of ``savefig``'s time. The margins hold the axis
    labels and titles of these figures (tick labels of up to 5 characters).
    """
    fig = Figure(figsize=(width_in, height_in))
    fig.subplots_adjust(
        left=0.8 / width_in,
        right=1 - 0.2 / width_in,
        bottom=0.55 / height_in,
        top=1 - 0.35 / height_in,
        hspace=0.45 / (height_in / rows) if rows > 1 else None,
        wspace=0.9 / (width_in / cols) if cols > 1 else None,
    )
    return fig


_LEGEND_MAX_VEHICLES = 16
"""Largest fleet whose figures name every vehicle in a legend (as :mod:`fleetsync.planner.figures`)."""


def _colors(n: int) -> list:
    from matplotlib import colormaps

    cmap = colormaps["tab10" if n <= 10 else "turbo"]
    return [cmap(i % 10) if n <= 10 else cmap(i / max(n - 1, 1)) for i in range(n)]


def coordination_figure(
    t: ArrayLike,
    gamma: ArrayLike,
    gamma_dot: ArrayLike,
    gamma_ddot: ArrayLike,
    names: Sequence[str],
    title: str = "",
) -> Figure:
    """gamma_i(t), gamma_dot_i(t) and the coordination input gamma_ddot_i(t) (Figs. 4, 6, 7)."""
    t = np.asarray(t)
    fig = _figure(7.5, 8.0, rows=3)
    axes = fig.subplots(3, 1, sharex=True)
    colors = _colors(len(names))
    for data, ax, label in zip(
        (gamma, gamma_dot, gamma_ddot),
        axes,
        (r"$\gamma_i$ [s]", r"$\dot\gamma_i$", r"$\ddot\gamma_i$ [1/s]"),
        strict=True,
    ):
        data = np.asarray(data)
        for i, name in enumerate(names):
            ax.plot(t, data[:, i], color=colors[i], lw=1.2, label=name)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        # short tick labels (the fixed margins hold 5 characters): 1e-4-sized deviations of
        # gamma_dot from 1 get a common exponent instead of "-0.00015"
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4))
    axes[0].plot(t, t, "k--", lw=0.8, label="t")
    axes[1].axhline(1.0, color="k", ls="--", lw=0.8)
    if len(names) <= _LEGEND_MAX_VEHICLES:
        axes[0].legend(ncol=min(len(names) + 1, 5), fontsize=7, loc="upper left")
    else:  # dozens of names would hide the curves: the colours run along the fleet's order
        axes[0].legend(handles=axes[0].lines[-1:], fontsize=7, loc="upper left")
        axes[0].text(
            0.99, 0.03, f"{len(names)} vehicles, coloured in file order",
            transform=axes[0].transAxes, ha="right", fontsize=7,
        )  # fmt: skip
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(title or "Time coordination")
    return fig


def qos_figure(t: ArrayLike, mu_hat: ArrayLike, window_s: float, title: str = "") -> Figure:
    """The QoS estimate mu_hat(t) of Fig. 5."""
    fig = _figure(7.0, 3.2)
    ax = fig.subplots()
    ax.plot(np.asarray(t), np.asarray(mu_hat), color="tab:blue", lw=1.5)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\hat\mu(t)$")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.set_title(title or rf"QoS estimate, T = {window_s:g} s")
    return fig


def x_tc_figure(curves: dict[str, tuple[ArrayLike, ArrayLike]], title: str = "") -> Figure:
    """||x_TC(t)|| for one or more runs (Fig. 8: blue V-A, red V-B, green V-C)."""
    fig = _figure(7.0, 3.4)
    ax = fig.subplots()
    palette = {"V-A": "tab:blue", "V-B": "tab:red", "V-C": "tab:green"}
    for label, (t, norm) in curves.items():
        ax.semilogy(
            np.asarray(t),
            np.maximum(np.asarray(norm), 1e-12),
            lw=1.5,
            label=label,
            color=palette.get(label),
        )
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\|x_{TC}(t)\|$")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper right")  # an explicit place: "best" scans every point
    ax.set_title(title or "Time-coordination error")
    return fig


def separation_figure(
    curves: dict[str, tuple[ArrayLike, ArrayLike]],
    clearance_m: float,
    title: str = "",
) -> Figure:
    """Minimum pairwise distance min_ij ||x_i(t) - x_j(t)|| over time against E (Fig. 9).

    ``curves`` maps a label to (t (K,), x (K, n, 3)).
    """
    fig = _figure(7.0, 3.4)
    ax = fig.subplots()
    palette = {"ideal": "tab:blue", "with alpha": "tab:green", "without alpha": "tab:red"}
    for label, (t, x) in curves.items():
        ax.plot(
            np.asarray(t), min_pairwise_distance(x), lw=1.5, label=label, color=palette.get(label)
        )
    ax.axhline(clearance_m, color="k", ls="--", lw=1.0, label=f"E = {clearance_m:g} m")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\min_{i\neq j}\|x_i - x_j\|$ [m]")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(title or "Separation between the vehicles")
    return fig


def min_pairwise_distance(x: ArrayLike) -> np.ndarray:
    """min over pairs of ||x_i - x_j|| per sample, x of shape (K, n, 3) -> (K,)."""
    x = np.asarray(x, dtype=float)
    n = x.shape[1]
    iu, ju = np.triu_indices(n, 1)
    d = np.linalg.norm(x[:, iu] - x[:, ju], axis=-1)
    return d.min(axis=1)


def sweep_figure(rows: Sequence[dict], clearance_m: float) -> Figure:
    """Distributions of the minimum separation and the coordination time over a campaign."""
    fig = _figure(9.0, 3.4, cols=2)
    ax_sep, ax_ct = fig.subplots(1, 2)
    sep = [r["min_separation_m"] for r in rows if r["min_separation_m"] is not None]
    ct = [r["coordination_time_s"] for r in rows if r["coordination_time_s"] is not None]
    kept = sum(bool(r["separation_ok"]) for r in rows) / max(len(rows), 1)
    ax_sep.hist(sep, bins=max(5, min(30, len(sep) // 2 or 1)), color="tab:blue", alpha=0.8)
    ax_sep.axvline(clearance_m, color="k", ls="--", label=f"E = {clearance_m:g} m")
    ax_sep.set_xlabel("minimum separation [m]")
    ax_sep.set_ylabel("runs")
    ax_sep.set_title(f"kept E in {100 * kept:.0f} % of {len(rows)} runs")
    ax_sep.legend(fontsize=8, loc="upper right")
    ax_ct.hist(ct, bins=max(5, min(30, len(ct) // 2 or 1)), color="tab:green", alpha=0.8)
    ax_ct.set_xlabel("coordination time [s]")
    never = len(rows) - len(ct)
    ax_ct.set_title(f"coordination time ({never} run(s) never coordinated)")
    return fig
