"""Section V of the paper in one run: V-A, V-B, V-C and the alpha ablation of Fig. 9.

:func:`reproduce_section_v` plans swap8 once and simulates it four times:

- V-A: all-to-all network, ideal following;
- V-B: range-limited network (R = 20 m), ideal following;
- V-C: range-limited network, SE(3) controller with bounded input disturbances and
  initial offsets, law (20) with alpha;
- V-C without alpha: the same, with (20) lacking its third term (Fig. 9, red).

The paper's reported figures are set beside ours in :func:`comparison_rows`.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import TypedDict, cast

import numpy as np

from fleetsync.mission.pipeline import PlanOutcome, plan_mission
from fleetsync.mission.simulate import SimulationOutcome, simulate_mission
from fleetsync.mission.spec import Mission

__all__ = [
    "PAPER",
    "SWAP8_MISSION",
    "SectionV",
    "comparison_rows",
    "reproduce_section_v",
    "separation_note",
]

SWAP8_MISSION = Path(__file__).with_name("data") / "swap8.yaml"
"""Section V's mission, installed with the package (a copy of ``examples/swap8.yaml``, kept
equal by the tests), so that ``fleetsync paper`` runs from any folder."""

#: What the paper reports (Section V), with the text it comes from.
PAPER = {
    "arrival_time_s": (8.8, "'final destination, at time t ~ 8.8 s' (V-A)"),
    "coordination_time_V-A_s": (2.0, "'until, at time t ~ 2 s, coordination is achieved' (V-A)"),
    "coordination_time_V-B_s": (4.0, "'converge to the desired values at time t ~ 4 s' (V-B)"),
    "mu_hat_peak_s": (4.5, "'highest around t ~ 4-5 s ... smaller at the begin and end' (Fig. 5)"),
}


class _Case(TypedDict):
    """The settings of one run of Section V (keywords of ``simulate_mission``)."""

    network_type: str
    follower: str
    use_alpha: bool


def _number(run: SimulationOutcome, key: str) -> float:
    """A metric that is a number in the runs of Section V (eight vehicles: every separation
    and x_TC norm of ``mission.metrics.simulation_metrics`` is a float)."""
    return cast(float, run.metrics[key])


def _time_or_none(run: SimulationOutcome, key: str) -> float | None:
    """A time of the metrics that is None when it never happens (a coordination time)."""
    return cast("float | None", run.metrics[key])


@dataclass(frozen=True)
class SectionV:
    """The plan and the four runs of Section V."""

    plan: PlanOutcome
    runs: dict[str, SimulationOutcome]  # "V-A", "V-B", "V-C", "V-C no alpha"
    mu_hat_v_b: np.ndarray


def reproduce_section_v(
    m: Mission,
    *,
    stage: Callable[[str], AbstractContextManager[object]] | None = None,
    progress: Callable[[str], Callable[[float, float], None]] | None = None,
) -> SectionV:
    """Plan ``m`` (swap8) and run the four simulations of Section V.

    Parameters
    ----------
    m : Mission
        The swap8 mission; V-A to V-C change only its network, follower and alpha.
    stage : callable(name) -> context manager, optional
        Wraps each stage (for a progress display).
    progress : callable(name) -> update(done, total), optional
        Reports the progress of each simulation, in simulated seconds.
    """
    from contextlib import nullcontext

    from fleetsync.coordination.qos import mu_hat

    def ctx(name: str) -> AbstractContextManager[object]:
        return stage(name) if stage is not None else nullcontext()

    with ctx("plan"):
        plan = plan_mission(m)
    trajectories = list(plan.plan.trajectories)
    cases: dict[str, _Case] = {
        "V-A": {"network_type": "all_to_all", "follower": "ideal", "use_alpha": True},
        "V-B": {"network_type": "range", "follower": "ideal", "use_alpha": True},
        "V-C": {"network_type": "range", "follower": "se3", "use_alpha": True},
        "V-C no alpha": {"network_type": "range", "follower": "se3", "use_alpha": False},
    }
    runs = {}
    for name, overrides in cases.items():
        update = progress(name) if progress is not None else None
        runs[name] = simulate_mission(m, trajectories, progress=update, **overrides)
    log_b = runs["V-B"].log
    mu = mu_hat(log_b.t, log_b.adjacency, m.network.qos_window_s)
    return SectionV(plan, runs, mu)


def comparison_rows(result: SectionV) -> list[tuple[str, str, str, str]]:
    """(quantity, paper, fleetsync, note) rows of the comparison table."""
    runs = result.runs
    rows = []
    # (None: a vehicle that never arrived)
    arrival = cast("list[float | None]", runs["V-A"].metrics["arrival_times_s"])
    t_final = max(tr.duration for tr in result.plan.plan.trajectories)
    rows.append(
        (
            "arrival time, V-A [s]",
            f"~{PAPER['arrival_time_s'][0]:g}",
            "never" if None in arrival else f"{max(a for a in arrival if a is not None):.2f}",
            f"planned t* = {t_final:.2f} s",
        )
    )
    for case in ("V-A", "V-B"):
        ct = _time_or_none(runs[case], "coordination_time_s")
        rows.append(
            (
                f"coordination time, {case} [s]",
                f"~{PAPER[f'coordination_time_{case}_s'][0]:g}",
                "never" if ct is None else f"{ct:.2f}",
                "first t after which the gamma spread stays below 1 % of its peak (its start here)",
            )
        )
    t = runs["V-B"].log.t
    mu = result.mu_hat_v_b
    finite = np.isfinite(mu)
    if finite.any():
        # mu_hat saturates at 1 while the graph is complete: report where it is highest
        # (within 1 % of its peak) rather than an argmax somewhere on that plateau
        top = np.flatnonzero(finite & (mu >= 0.99 * np.nanmax(mu)))
        t_top = t[top]
        rows.append(
            (
                "mu_hat highest, V-B [s]",
                "~4-5",
                f"{t_top[0]:.2f} .. {t_top[-1]:.2f}, centre {(t_top[0] + t_top[-1]) / 2:.2f}",
                f"peak {np.nanmax(mu):.3f}; start {mu[finite][0]:.3f}, end {mu[finite][-1]:.3f}",
            )
        )
    sep = {case: _number(runs[case], "min_separation_m") for case in runs}
    rows.append(
        (
            "min separation, ideal / alpha / no alpha [m]",
            "ideal >= E; with alpha > without (Fig. 9)",
            f"{sep['V-B']:.2f} / {sep['V-C']:.2f} / {sep['V-C no alpha']:.2f}",
            separation_note(result),
        )
    )
    x_tc = _number(runs["V-C"], "final_x_tc_norm")
    rows.append(
        (
            "||x_TC||, V-C",
            "converges to a neighbourhood, bounded (Fig. 8)",
            f"max {_number(runs['V-C'], 'max_x_tc_norm'):.3f}, final {x_tc:.3f}",
            "",
        )
    )
    return rows


@dataclass(frozen=True)
class _ClosestApproach:
    """A run at its minimum separation: the time, and where the fleet's gammas are then."""

    t_s: float
    ahead_s: float  # mean of gamma_i - o_i - t: how far ahead of the planned timing the fleet is
    spread_s: float  # max - min of gamma_i - o_i: how far apart its vehicles are in that timing
    pair: tuple[str, str]  # the closest pair
    pair_gap_s: float  # |gamma_i - gamma_j| (offsets removed) of the closest pair


def _closest_approach(run: SimulationOutcome, names: list[str]) -> _ClosestApproach:
    log = run.log
    k = int(np.argmin(np.abs(log.t - _number(run, "min_separation_time_s"))))
    progress = log.gamma[k] - log.offsets[k]
    x = log.x[k]
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1)
    np.fill_diagonal(d, np.inf)
    i, j = (int(v) for v in np.unravel_index(np.argmin(d), d.shape))
    i, j = min(i, j), max(i, j)
    return _ClosestApproach(
        float(log.t[k]),
        float(np.mean(progress) - log.t[k]),
        float(np.ptp(progress)),
        (names[i], names[j]),
        float(abs(progress[i] - progress[j])),
    )


def separation_note(result: SectionV) -> str:
    """Why the minimum separations of V-B (ideal), V-C and V-C without alpha are what they are.

    Built from the run's own numbers: the plan's certified separation against E; at each
    run's closest approach how far ahead of the planned timing the fleet is (gamma - t) and
    how far apart its vehicles are in it (the gamma spread, and the closest pair's gap); for
    alpha, the vehicles that start behind their references (the errors alpha acts on), the
    coordination times, the separation of the references x_d(gamma) and what following loses
    on them, with alpha and without.
    """
    runs = result.runs
    names = list(result.plan.plan.names)
    cert = result.plan.certificate
    clearance = cert.clearance
    closest = cert.min_separation  # the plan's closest pair, certified
    ideal = _number(runs["V-B"], "min_separation_m")
    at = _closest_approach(runs["V-B"], names)
    if closest is None or ideal >= clearance:
        first = f"ideal >= E = {clearance:g} m ({ideal:.3f} m)"
    else:
        first = (
            f"ideal {ideal:.3f} m < E = {clearance:g} m: the plan is certified at E itself "
            f"({closest.lower:.3f} m, closest at planned t = {closest.t_at:.2f} s), which leaves no room for timing errors (the "
            "paper's ideal flight stayed above E: its paths had that room), and the initial "
            "gammas are still being coordinated when the paths come closest: at "
            f"t = {at.t_s:.2f} s (the fleet {at.ahead_s:+.2f} s ahead of the planned timing) "
            f"law (20) over the range-limited network spreads them by {at.spread_s:.4f} s, "
            f"{at.pair[0]} and {at.pair[1]} by {at.pair_gap_s:.4f} s"
        )
    with_a, without = runs["V-C"], runs["V-C no alpha"]
    a, n = _closest_approach(with_a, names), _closest_approach(without, names)
    sep_a, sep_n = _number(with_a, "min_separation_m"), _number(without, "min_separation_m")
    ref_a = _number(with_a, "min_separation_desired_m")
    ref_n = _number(without, "min_separation_desired_m")
    behind = ", ".join(
        f"{name} {float(e):.2f} m"
        for name, e in zip(names, with_a.log.e_x_norm[0], strict=True)
        if e > 0
    )
    ct_a = _time_or_none(with_a, "coordination_time_s")
    ct_n = _time_or_none(without, "coordination_time_s")
    second = (
        ("alpha helps" if sep_a > sep_n else "alpha does not help here")
        + ": it slows the gammas of the vehicles behind their references"
        + (f" ({behind} at t = 0)" if behind else "")
        + f" and through (20) the fleet's ({a.ahead_s:+.2f} s ahead at its closest approach, "
        f"t = {a.t_s:.2f} s, against {n.ahead_s:+.2f} s at {n.t_s:.2f} s without), so the "
        f"fleet coordinates at {'never' if ct_a is None else f'{ct_a:.2f} s'} against "
        f"{'never' if ct_n is None else f'{ct_n:.2f} s'} and its gammas still spread by "
        f"{a.spread_s:.4f} s against {n.spread_s:.4f} s when the paths come closest: the "
        f"references x_d(gamma) come to {ref_a:.3f} m against {ref_n:.3f} m, and following "
        f"loses {ref_a - sep_a:.3f} m against {ref_n - sep_n:.3f} m"
    )
    return f"{first}; {second}"
