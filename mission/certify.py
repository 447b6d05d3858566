"""The certify stage: QoS of the mission's network and the coordination certificates.

Along the planned mission at its nominal pace (gamma = t) the network model gives an
adjacency history; held between samples it is the piecewise-constant schedule that every
certificate here covers (a range-limited network's links depend on where the vehicles
really are, so the certificate covers the nominal schedule only, and says so). On it:

- the QoS (17): the exact mu for the window T, and mu_hat(t) of Fig. 5;
- three sources of (lambda, kappa1, kappa2): the paper's chain (23)-(35), the SDP
  P(t)-certificate of (28) with the chain on its constants, and the full-state certificate;
- for each, bound (21) (ERRATA form) and the guaranteed separation of Remark 6;
- (21) in the user's terms: the initial gamma offset (s, and m along the path at v_d,max)
  it tolerates beside the mission's own; when it fails, the binding limit and what would
  restore it (gains, lower planning limits, smaller initial errors; :func:`verdict`);
- optionally, gains (a, b, delta) tuned for what the mission needs (``--tune``).

Exit codes of ``fleetsync certify`` (mission/commands.py), after certificate.json is written:

- 0: the mission is certified: a valid certificate meets (21) for its ||x_TC(0)|| and rho,
  so (6)-(7) hold for all t (Theorem 1), and guarantees a positive separation (Remark 6);
- 3: not certified, with what to change: no valid certificate, (21) fails (a valid
  certificate whose bound the mission's initial errors exceed is a proof of convergence
  with these gains, not of the limits (6)-(7)), no positive guaranteed separation, or no
  path-following bound rho to decide them (``--rho`` or ``following.tracking_bound_m``);
- 2: bad input (e.g. a negative ``--rho``); 1: internal error.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from fleetsync.coordination.qos import mu_exact, mu_hat
from fleetsync.geometry.trajectory import Trajectory
from fleetsync.mission.certfile import OFFSETS_REASON, guaranteeing_rows
from fleetsync.mission.figureproc import usable_cpus
from fleetsync.mission.spec import Mission
from fleetsync.mission.translate import (
    initial_gamma,
    initial_gamma_dot,
    network_model,
    offset_schedule_arrays,
    offsets_move,
)
from fleetsync.verify.certificate import Closure, LaplacianSchedule

__all__ = [
    "OFFSETS_REASON",
    "TABLE_COLUMNS",
    "CertifyOutcome",
    "certify_mission",
    "certify_plan_outcome",
    "display_row",
    "guaranteeing_rows",
    "held_to_window",
    "mission_schedule",
    "nominal_schedule",
    "tuned_fragment",
    "tuned_mission_text",
    "verdict",
]

SAMPLE_DT_S = 0.02

DIRECTED_REASON = (
    "the certificates cover the network with every link made two-way, and the flown one is "
    "directed (network.directed), which is outside the paper's guarantee (Assumption 2 needs "
    "undirected links, L(t) symmetric): set network.directed: false to certify"
)


@dataclass(frozen=True)
class CertifyOutcome:
    """certificate.json's content (flat keys, SI) and the comparison table."""

    document: dict[str, Any]
    table: list[dict[str, Any]]
    times: np.ndarray
    mu_hat: np.ndarray


def nominal_schedule(
    m: Mission, trajectories: Sequence[Trajectory], dt_s: float = SAMPLE_DT_S
) -> tuple[np.ndarray, np.ndarray]:
    """The network's adjacency along the plan at gamma = t: (times (K,), adjacency (K, n, n))."""
    horizon = max(tr.duration for tr in trajectories)
    times = np.arange(0.0, horizon + 0.5 * dt_s, dt_s)
    model = network_model(m, horizon)
    positions = np.stack([tr.evaluate(times) for tr in trajectories], axis=1)
    adjacency = np.stack([model.adjacency(t, positions[k]) for k, t in enumerate(times)])
    return times, adjacency


def mission_schedule(m: Mission, times: np.ndarray, adjacency: np.ndarray) -> LaplacianSchedule:
    """The Laplacian schedule the coordination certificates hold the mission to.

    A periodic ``schedule`` network is certified on its own intervals over one period, with
    the periodic closure (:class:`fleetsync.verify.sdp.SwitchedSystem`): exactly the network flown, for
    every t. Holding its final interval after t* instead (the terminal closure) certified a
    network that is not flown, and one whose final graph alone is disconnected (links that
    alternate, as in a TDMA schedule) has no terminal certificate at all. Every other network
    is its sampled history along the plan (``times``, ``adjacency`` of
    :func:`nominal_schedule`) with the final Laplacian held.
    """
    from fleetsync.coordination.graphs import laplacian
    from fleetsync.coordination.networks import Delayed, Scheduled

    net = m.network
    if net.type == "schedule" and net.periodic:
        model = network_model(m, net.schedule[-1].t_end)
        if isinstance(model, Delayed):  # delays are certified as undelayed (docs/math.md)
            model = model.base
        assert isinstance(model, Scheduled)
        return LaplacianSchedule(
            model.times, laplacian(model.segment_adjacency().astype(float)), "periodic"
        )
    return LaplacianSchedule.from_samples(times, adjacency, closure="terminal")


def tuned_fragment(doc: dict[str, Any]) -> str:
    """tuned.yaml: the tuned gains as a coordination section to paste into the mission."""
    import yaml

    from fleetsync.mission.summary import format_value

    own = doc.get("tuned_own_value")
    head = (
        f"# fleetsync certify --tune: gains that maximise the {doc['tuned_objective']} "
        f"({format_value(doc['tuned_value'])}; the mission's own gains: {format_value(own)}),\n"
        "# each scored with the certificate the mission is certified with (default engine).\n"
    )
    body = {"coordination": {"a": float(doc["tuned_a"]), "b": float(doc["tuned_b"]),
                             "delta": float(doc["tuned_delta_m_per_s"])}}  # fmt: skip
    return head + yaml.safe_dump(body, sort_keys=False)


def tuned_mission_text(text: str, name: str, doc: dict[str, Any]) -> str:
    """The mission YAML ``text`` with the tuned gains (--apply), validated like any mission.

    Raises BadInput (via :func:`fleetsync.mission.loader.mission_from_text`) if it does not validate.
    """
    import yaml

    from fleetsync.mission.loader import mission_from_text

    data = yaml.safe_load(text)
    coordination = dict(data.get("coordination") or {})
    coordination.update(a=float(doc["tuned_a"]), b=float(doc["tuned_b"]),
                        delta=float(doc["tuned_delta_m_per_s"]))  # fmt: skip
    data["coordination"] = coordination
    out = f"# {name} with the gains of tuned.yaml (fleetsync certify --tune --apply)\n"
    out += yaml.safe_dump(data, sort_keys=False)
    mission_from_text(out, source="mission_tuned.yaml")
    return out


def held_to_window(
    times: np.ndarray, adjacency: np.ndarray, window_s: float, dt_s: float = SAMPLE_DT_S
) -> tuple[np.ndarray, np.ndarray, float]:
    """The plan's network history, its final network held up to t = T if the plan is shorter.

    mu_hat (Fig. 5) needs a full window [t - T, t]; a mission shorter than the QoS window T
    (t* < T, e.g. a 2 m hop with T = 1 s) has none. The certificates hold the schedule's final
    Laplacian for every t >= t* (terminal closure of
    :meth:`fleetsync.verify.certificate.LaplacianSchedule.from_samples`: the adjacency sampled at
    t_{K-2}, since the sample at t* only closes the last interval), so holding that network
    from t* to T is the network the certificates cover, not an assumption of its own. Returns
    (times, adjacency, held_s), held_s the length added (0 when the plan spans a window).
    """
    span = float(times[-1] - times[0])
    if window_s <= span:
        return times, adjacency, 0.0
    count = math.ceil((window_s - span) / dt_s - 1e-9)
    extra = times[-1] + dt_s * np.arange(1, count + 1)
    final = adjacency[-2:-1] if adjacency.shape[0] >= 2 else adjacency[-1:]
    held = np.repeat(final, count + 1, axis=0)
    return (
        np.concatenate([times, extra]),
        np.concatenate([adjacency[:-1], held]),
        float(extra[-1] - times[-1]),
    )


TABLE_COLUMNS = (
    "source", "valid", "lambda [1/s]", "kappa1", "kappa2", "admissible (21)", "offset [s]",
    "meets (21)", "guaranteed sep. [m]",
)  # fmt: skip


def display_row(r: dict[str, Any]) -> list[str]:
    """One certificate row as the CLI table and report.md show it (:data:`TABLE_COLUMNS`).

    "offset [s]": the initial gamma offset (21) tolerates (every gamma_i(0) - o_i within that
    many seconds of a common value, gamma_dot(0) = 1). "meets (21)" is yes or no whenever the
    answer is known ("? rho" when it needs a path-following bound). A guaranteed separation
    <= 0 m is not a distance, and where (21) fails nothing guarantees one (Theorem 1 needs
    (21) for (6)): both read "none".
    """
    from fleetsync.mission.summary import format_value as f

    unknown = "? rho" if r["valid"] else "-"
    meets, sep = r["meets_21"], r["guaranteed_separation_m"]
    offset = r.get("admissible_gamma_offset_s")
    return [
        r["source"],
        f(bool(r["valid"])),
        f(r["lambda"]),
        f(r["kappa1"]),
        f(r["kappa2"]),
        f(r["admissible_error"]),
        "-" if offset is None else f"+-{offset:.3g}",
        unknown if meets is None else f(bool(meets)),
        unknown if sep is None else (f(sep) if sep > 0 and meets is not False else "none"),
    ]


def _valid_if(
    table: list[dict[str, Any]],
    doc: dict[str, Any],
    paper: Any,
    reduced: Any,
    schedule: Any,
    a: float,
    b: float,
    window: float,
) -> None:
    """For the paper and SDP (28) rows that are invalid: the smallest change that validates them.

    Paper: the smallest b (a, mu, T kept; :func:`fleetsync.verify.paper_bounds.min_gain_b`), the
    smallest QoS mu (:func:`~fleetsync.verify.paper_bounds.min_qos_mu`) and the range of a
    (:func:`~fleetsync.verify.paper_bounds.valid_gains_a`). SDP (28): the smallest b, re-certifying
    (28) per candidate (:func:`fleetsync.verify.sdp_reduced.min_gain_b_reduced`, within 10 %).
    """
    from fleetsync.verify.paper_bounds import min_qos_mu, valid_gains_a
    from fleetsync.verify.sdp_reduced import min_gain_b_reduced

    rows = {r["source"]: r for r in table}
    if (
        not paper.valid
        and math.isfinite(paper.mu)
        and paper.mu > 1e-12
        and math.isfinite(paper.b_min)
    ):
        n = schedule.n
        text = [f"b >= {paper.b_min:.4g} (a, mu, T kept)"]
        mu_min = min_qos_mu(a, b, n, window)
        doc["paper_mu_min"] = _json_num(mu_min)
        if math.isfinite(mu_min):
            text.append(f"QoS mu >= {mu_min:.4g} for T = {window:g} s (now {paper.mu:.4g})")
        a_range = valid_gains_a(b, n, paper.mu, window)
        if a_range is not None:
            doc["paper_a_min"], doc["paper_a_max"] = a_range
            lo = "" if a_range[0] <= 1.01e-4 else f"{a_range[0]:.3g} <= "
            text.append(f"{lo}a <= {a_range[1]:.3g} (b, mu, T kept)")
        rows["paper"]["valid_if"] = text
        if not math.isfinite(mu_min):
            rows["paper"]["valid_if_note"] = (
                f"no QoS mu <= 1 makes it valid with a = {a:g}, b = {b:g}"
            )
    if not reduced.valid and reduced.p_valid:
        b_min = min_gain_b_reduced(schedule, a, b, rel_tol=0.1, known_invalid=True)
        doc["sdp28_b_min"] = _json_num(b_min)
        rows["SDP (28)"]["valid_if"] = [
            f"b >= {b_min:.4g} (a kept; the smallest such b is within 10 % below)"
            if math.isfinite(b_min)
            else f"no b <= {1e4 * b:.3g} with a = {a:g}"
        ]


def _json_num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


TUNE_HINT = "gains: `fleetsync certify --tune` searches a, b, delta for a larger bound"
"""The gains remedy of a (21) that fails, replaced by what the search found once it ran."""


def _tuned_hint(doc: dict[str, Any]) -> str:
    """TUNE_HINT after ``--tune``: the tuned gains, and whether they meet (21)."""
    gains = (
        f"a = {doc['tuned_a']:.4g}, b = {doc['tuned_b']:.4g}, delta = "
        f"{doc['tuned_delta_m_per_s']:.4g}"
    )
    bound = doc.get("tuned_admissible_error")
    shown = "-" if bound is None else f"{bound:.4g}"
    if doc.get("tuned_admissible_met"):
        return f"gains: the tuned gains ({gains}, tuned.yaml) meet (21), bound {shown}"
    return f"gains: --tune found none in its search that meets (21) (best: {gains}, bound {shown})"


def _restore_text(adm: Any, fix: Any, ctx: _RowContext) -> list[str]:
    """What would make (21) hold: gains, lower planning limits, smaller initial errors."""
    limits, n, v_dmax, spread_s = ctx.limits, ctx.n, ctx.v_dmax, ctx.spread_s
    needed = fix.needed
    out = [
        f"(21) fails: max(||x_TC(0)||, rho) = {needed:.4g} > bound {adm.bound:.4g}, set by "
        f"{adm.binding}"
    ]
    # kappa = kappa1 + g_alpha kappa2 >= 1 for every gain: these terms at kappa = 1 cap (21)
    low = float(
        np.min(
            np.where(
                limits.v_dmin > 0,
                1.0 - limits.v_min / np.where(limits.v_dmin > 0, limits.v_dmin, 1.0),
                math.inf,
            )
        )
    )
    accel = float(np.min(np.sqrt(limits.a_max / limits.a_dmax) - 1.0))
    caps = {"speed (6), 1 - v_min/v_d,min": low, "acceleration (7), sqrt(a_max/a_d,max) - 1": accel}
    name, cap = min(caps.items(), key=lambda kv: kv[1])
    if needed > cap:
        out.append(
            f"no gains can: {name} = {cap:.4g} < {needed:.4g} caps (21) at kappa = 1, the "
            "smallest any certificate has; change the planning limits or the initial errors"
        )
    else:
        out.append(TUNE_HINT)
    if fix.feasible:
        # only the limits that have to change (a_d,max is computed with v_d,max kept when
        # that already meets its bound): "v_max <= 1.865" beside a v_d,max of 1.5 misled
        lim = [
            f"planning_limits.{key} <= {bound:.4g} {unit} (now {now:.4g})"
            for key, bound, now, unit in (
                ("v_max", fix.v_dmax_max, float(np.max(limits.v_dmax)), "m/s"),
                ("a_max", fix.a_dmax_max, float(np.max(limits.a_dmax)), "m/s^2"),
            )
            if now > bound
        ]
        if fix.v_dmin_zero:
            lim.append("planning_limits.v_min = 0 (a plan that may stop; limits.v_min = 0)")
        elif fix.v_dmin_min > float(np.min(limits.v_dmin)):
            lim.append(f"planning_limits.v_min >= {fix.v_dmin_min:.4g} m/s")
        out.append("lower planning limits (with these gains): " + ", ".join(lim))
    else:
        room = float(np.min(1.0 - limits.v_min / np.where(limits.v_dmin > 0, limits.v_dmin, 1.0)))
        why = (
            f"speed (6) low side: (1 - v_min/v_d,min)/kappa <= {room / adm.kappa:.4g}"
            if not math.isfinite(fix.v_dmin_min)
            else "acceleration (7): a_d,max would have to be <= 0"
        )
        out.append(f"no planning limits raise the bound to {needed:.4g} with these gains ({why})")
    ok_s = adm.bound / math.sqrt(n)
    here = f"+-{spread_s:.3g} s ({v_dmax * spread_s:.3g} m)"
    if ctx.rate_error > 0.0:
        # ||x_TC(0)|| also holds gamma_dot(0) - 1: an offset-free fleet can still exceed (21)
        here += (
            f", |gamma_dot_i(0) - 1| up to {ctx.rate_error:.3g} "
            f"({ctx.rate_error_vehicle}, coordination.initial_gamma_dot)"
        )
    if ctx.rho is not None and ctx.rho > adm.bound:
        here += f", rho = {ctx.rho:.3g} m"
    out.append(
        f"smaller initial errors: every gamma_i(0) - o_i within +-{ok_s:.3g} s of a common "
        f"value ({v_dmax * ok_s:.3g} m along the path at v_d,max) with gamma_dot(0) = 1, and "
        f"rho <= {adm.bound:.3g} m; this mission: {here}"
    )
    return out


def verdict(
    table: Sequence[dict[str, Any]],
    rho: float | None,
    clearance_m: float,
    delay_s: float = 0.0,
    directed: bool = False,
    margin_auto: bool = False,
    offsets_move: bool = False,
) -> tuple[bool, list[str]]:
    """Whether the mission is certified (Theorem 1 and Remark 6), and if not, why.

    Certified: some valid certificate that covers the network that is flown (``covers_flown``:
    every certificate for a network that does not depend on positions; for a range network
    only the "flown network" row; none when messages arrive ``delay_s`` > 0 late or the links
    are ``directed``, both outside the paper's guarantee) meets (21) for the mission's ||x_TC(0)|| and rho (so
    (6)-(7) hold for all t) and guarantees a separation of at least E (``clearance_m``) for
    the flown fleet. Without a path-following bound rho neither can be decided. Every reason
    that applies is listed; ``margin_auto`` (the plan came out of the safety chain with
    ``planner.clearance_margin: auto``) points a separation below E to the chain's reason
    instead of advising auto; ``offsets_move`` (a desired offset is not 0) gives
    :data:`OFFSETS_REASON`: the rows then bound no separation.
    """
    valid = [r for r in table if r["valid"]]
    covering = [r for r in valid if r.get("covers_flown", True)]
    if any(r["guaranteed_separation_m"] >= clearance_m for r in guaranteeing_rows(table)):
        return True, []
    if not valid:
        # the full-state row is the least conservative: its reason says what fails
        full = [r for r in table if r["source"] == "SDP full" and r.get("reason")]
        detail = f" (SDP full: {full[0]['reason']})" if full else ""
        return False, [f"no certificate is valid for this mission's gains and network{detail}"]
    why = []
    if rho is None:
        why.append("no path-following bound rho: give --rho (m) or following.tracking_bound_m")
    pool = covering or valid  # (21) and Remark 6 fail on the family if they fail on the plan
    if not any(r["meets_21"] for r in pool):
        best = max(pool, key=lambda r: r["admissible_error"] or 0.0)
        if best["meets_21"] is False:
            # what would restore (21) for the best row: gains, planning limits, initial errors
            fixes = list(best.get("restore") or [])[1:]
            why.append(f"(21) fails for every certificate (best: {best['source']}, bound "
                       f"{best['admissible_error']:.4g})"
                       + (f"; what would meet it: {'; '.join(fixes)}" if fixes else ""))  # fmt: skip
    elif rho is not None and offsets_move:
        why.append(OFFSETS_REASON)
    elif rho is not None:
        kept = max(r["guaranteed_separation_m"] or -math.inf for r in pool if r["meets_21"])
        if kept < clearance_m:
            shown = "none" if kept <= 0 else f"{kept:.4g} m"
            remedy = (
                "planner.clearance_margin: auto did not restore it: the safety chain's reason "
                "says why (a plan given with --plan is certified as it is)"
                if margin_auto
                else "plan with planner.clearance_margin: auto (or a margin in metres) to keep E "
                "in flight"
            )
            why.append(
                f"the guaranteed separation ({shown}) is below E = {clearance_m:g} m: {remedy}"
            )
    if directed:
        why.append(DIRECTED_REASON)
    if delay_s > 0:
        why.append(
            f"the certificates cover the network without its delay, and the flown one delivers "
            f"every message {delay_s:g} s late (network.delay_s), which is outside the paper's "
            "guarantee: set delay_s: 0 to certify, or fly it with `fleetsync simulate`"
        )
    if not (directed or delay_s > 0) and not covering and rho is not None:
        flown = [r for r in table if r["source"] == "flown network"]
        why.append(
            "the certificates cover the planned network only, not the range network that is "
            "flown: " + (flown[0]["reason"] if flown else "no certificate over the flown network")
        )
    return False, why


def _limits(m: Mission) -> Any:
    from fleetsync.verify.feasibility import MissionLimits

    def arr(section: str, key: str) -> np.ndarray:
        return np.array([getattr(getattr(v, section), key) for v in m.vehicles])

    return MissionLimits(
        v_min=arr("limits", "v_min"),
        v_max=arr("limits", "v_max"),
        a_max=arr("limits", "a_max"),
        v_dmin=arr("planning_limits", "v_min"),
        v_dmax=arr("planning_limits", "v_max"),
        a_dmax=arr("planning_limits", "a_max"),
    )


@dataclass(frozen=True)
class _RowContext:
    """What every certificate row's (21) and Remark 6 entries need (SI)."""

    limits: Any
    a: float
    b: float
    lap_norm: float
    g_alpha: float
    x0: float
    rho: float | None
    spread_s: float
    n: int
    v_dmax: float
    planned_separation_m: float
    rate_error: float = 0.0
    """max_i |gamma_dot_i(0) - 1|, the speed part of ||x_TC(0)||."""
    rate_error_vehicle: str = ""
    offsets_move: bool = False
    """Some desired offset o_i(t) is not 0: the plan's separation is not the flown geometry."""


# the engines' advice in Python terms (verify.sdp_full options), and what a mission can do
_ENGINE_ADVICE = {
    "(try a larger kappa1_max, more sdp_knots, or engine='sdp')": (
        "(a limit of the certificate search, not a proof that the network fails: other gains "
        "may be certified, `fleetsync certify --tune` searches them)"
    ),
}


def _mission_terms(reason: str) -> str:
    for engine, mission in _ENGINE_ADVICE.items():
        reason = reason.replace(engine, mission)
    return reason


def _certificate_row(
    ctx: _RowContext,
    doc: dict[str, Any],
    name: str,
    prefix: str,
    valid: bool,
    rate: float,
    k1: float,
    k2: float,
    reason: str,
    covers: str,
    *,
    covers_flown: bool,
) -> dict[str, Any]:
    """One table row: the certificate's constants, (21) and the guaranteed separation.

    ``covers_flown``: the row covers the network that is flown (not only the planned one);
    only such rows can certify the mission (:func:`verdict`). Adds ``prefix``-ed keys to doc.
    """
    from fleetsync.verify.feasibility import (
        admissible_error,
        guaranteed_separation,
        restoring_limits,
    )

    row: dict[str, Any] = {
        "source": name,
        "valid": valid,
        "lambda": rate if valid else None,
        "kappa1": k1 if valid else None,
        "kappa2": k2 if valid else None,
        "reason": _mission_terms(reason),
        "covers": covers,
        "covers_flown": covers_flown,
        "admissible_error": None,
        "meets_21": None,
        "binding": None,
        "guaranteed_separation_m": None,
    }
    if not valid:
        return row
    rho = ctx.rho
    adm = admissible_error(
        k1, k2, ctx.limits, a=ctx.a, b=ctx.b, laplacian_norm=ctx.lap_norm, g_alpha=ctx.g_alpha,
        x_tc0_norm=ctx.x0, rho=rho,
    )  # fmt: skip
    doc.update(adm.to_dict(prefix))
    row.update(admissible_error=adm.bound, meets_21=adm.meets, binding=adm.binding)
    offset_s = adm.bound / math.sqrt(ctx.n) if math.isfinite(adm.bound) else None
    row["admissible_gamma_offset_s"] = offset_s
    row["admissible_position_offset_m"] = None if offset_s is None else ctx.v_dmax * offset_s
    if adm.meets is False:
        needed = max(ctx.x0, 0.0 if rho is None else rho)
        fix = restoring_limits(adm, ctx.limits, needed, g_alpha=ctx.g_alpha)
        row["restore"] = _restore_text(adm, fix, ctx)
        doc[f"{prefix}restoring_v_dmax"] = _json_num(fix.v_dmax_max)
        doc[f"{prefix}restoring_v_dmin"] = _json_num(fix.v_dmin_min)
        doc[f"{prefix}restoring_a_dmax"] = _json_num(fix.a_dmax_max)
    if rho is not None and not ctx.offsets_move:
        sep = guaranteed_separation(
            ctx.planned_separation_m, kappa1=k1, kappa2=k2, x_tc0_norm=ctx.x0, rho=rho,
            v_dmax=ctx.v_dmax, g_alpha=ctx.g_alpha,
        )  # fmt: skip
        doc.update(sep.to_dict(prefix))
        row["guaranteed_separation_m"] = sep.guaranteed_m
        row["required_clearance_m"] = sep.required_clearance_m
        row["timing_loss_m"] = sep.timing_loss_m
        row["following_loss_m"] = sep.following_loss_m
    return row


def _flown_family(
    m: Mission,
    trajectories: Sequence[Trajectory],
    schedule: LaplacianSchedule,
    full: Any,
    *,
    rho: float,
    x0: float,
    v_dmax: float,
    g_alpha: float,
) -> Any:
    """The full-state certificate over every flown range network (:mod:`fleetsync.verify.family`)."""
    from fleetsync.verify.family import certify_range_family

    horizon = max(tr.duration for tr in trajectories)
    times = np.arange(0.0, horizon + 1.5 * SAMPLE_DT_S, SAMPLE_DT_S)  # a sample at or after t*
    positions = np.stack([tr.evaluate(times) for tr in trajectories], axis=1)
    _, offsets = offset_schedule_arrays(m)
    gamma0, gamma_dot0 = initial_gamma(m), initial_gamma_dot(m)
    b = m.coordination.b
    # |tau(t) - t| <= |tau(0)| + |m(0)|/b + (alpha drift), and each offset step moves tau
    drift = abs(float(np.mean(gamma0 - offsets[0]))) + abs(float(np.mean(gamma_dot0)) - 1.0) / b
    drift += float(np.abs(np.diff(offsets, axis=0).mean(axis=1)).sum())
    return certify_range_family(
        schedule, full, m.coordination.a, b, positions, times,
        [tr.duration for tr in trajectories], range_m=float(m.network.range_m), v_dmax=v_dmax,
        rho_m=rho, g_alpha=g_alpha, x_tc0_norm=x0, offsets_s=np.abs(offsets).max(axis=0),
        drift_s=drift,
    )  # fmt: skip


LOSSY_DRAWS = 20
"""Independent loss realisations a lossy network's certificate is tried on."""


def _lossy_draws(
    m: Mission,
    trajectories: Sequence[Trajectory],
    ctx: _RowContext,
    note: Callable[[str], None] = lambda text: None,
) -> dict[str, Any]:
    """How likely a flight's own loss realisation is certified (a lossy network's coverage).

    The table certifies the realisation of ``network.seed``, the one the simulation flies;
    a real flight draws its own. Each of :data:`LOSSY_DRAWS` realisations (seeds from
    ``SeedSequence([network.seed, 1])``) is certified with the Lyapunov engine (fast, sound,
    at most as tight as the default; its rate searched to 1 %, which costs a third fewer
    bisection steps than the table's 0.1 %) and held to (21) and the separation E; with k of N
    certified, ``lossy_probability_lower`` is the one-sided 95 % Clopper-Pearson lower
    bound on the probability that a realisation is. None is drawn when (21) fails at
    kappa = 1 with no links, a bound no realisation's certificate can beat (the probability
    is then 0, not estimated).
    """
    from scipy.stats import beta

    from fleetsync.verify.feasibility import admissible_error, guaranteed_separation
    from fleetsync.verify.sdp_full import certify_full_state

    net = m.network
    horizon = max(tr.duration for tr in trajectories)
    losses = (
        f"each link lost with p = {net.loss_probability:g}, redrawn every "
        f"{net.update_period_s:g} s over the {horizon:.3g} s mission, then the final network held"
    )
    # Every certificate has kappa = kappa1 + g_alpha kappa2 >= 1 and (21) shrinks as kappa and
    # ||L|| grow: if it fails at kappa = 1 with no links, it fails for every realisation.
    best_case = admissible_error(
        1.0, 0.0, ctx.limits, a=ctx.a, b=ctx.b, laplacian_norm=0.0, g_alpha=ctx.g_alpha,
        x_tc0_norm=ctx.x0, rho=ctx.rho,
    )  # fmt: skip
    if ctx.rho is not None and best_case.meets is False:
        return {
            "lossy_draws": 0,
            "lossy_valid": None,
            "lossy_certified": 0,
            "lossy_probability_lower": 0.0,
            "lossy_min_rate_per_s": None,
            "lossy_covers": (
                f"no loss realisation ({losses}) can be certified, so none was drawn: (21) "
                f"fails even at kappa = 1 with no links (bound {best_case.bound:.4g} < "
                f"max(||x_TC(0)||, rho) = {max(ctx.x0, ctx.rho):.4g})"
            ),
        }
    seeds = np.random.SeedSequence([net.seed, 1]).generate_state(LOSSY_DRAWS)

    def one(k: int, seed: int) -> tuple[float | None, bool]:
        """(certified rate or None, certified under (21) and E) of realisation k."""
        draw = m.model_copy(update={"network": net.model_copy(update={"seed": int(seed)})})
        schedule = mission_schedule(draw, *nominal_schedule(draw, trajectories))
        head = f"loss realisation {k + 1} of {LOSSY_DRAWS}"
        cert = certify_full_state(
            schedule, ctx.a, ctx.b, engine="lyapunov", envelope=(), rate_tol=1e-2,
            progress=lambda text: note(f"{head}: {text}"),
        )  # fmt: skip
        if not cert.valid:
            return None, False
        lap_norm = float(max(np.linalg.norm(lap, 2) for lap in schedule.laplacians))
        adm = admissible_error(
            cert.kappa1, cert.kappa2, ctx.limits, a=ctx.a, b=ctx.b, laplacian_norm=lap_norm,
            g_alpha=ctx.g_alpha, x_tc0_norm=ctx.x0, rho=ctx.rho,
        )  # fmt: skip
        if ctx.rho is None or not adm.meets:
            return cert.rate, False
        sep = guaranteed_separation(
            ctx.planned_separation_m, kappa1=cert.kappa1, kappa2=cert.kappa2, x_tc0_norm=ctx.x0,
            rho=ctx.rho, v_dmax=ctx.v_dmax, g_alpha=ctx.g_alpha,
        )  # fmt: skip
        return cert.rate, bool(sep.guaranteed_m >= m.clearance)

    # The draws are independent and their LAPACK work releases the GIL: on two cores two
    # threads take 0.63 of the time at 36 vehicles and 100 intervals, 0.83 at 293 (the
    # batched SVDs then contend for memory), with the same numbers.
    pool = ThreadPoolExecutor(max_workers=min(2, usable_cpus()))
    try:
        futures = [pool.submit(one, k, int(seed)) for k, seed in enumerate(seeds)]
        results = []
        for k, future in enumerate(futures):
            results.append(future.result())
            done = sum(ok for _, ok in results)
            note(f"loss realisation {k + 1} of {LOSSY_DRAWS} done ({done} certified so far)")
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    rates = [rate for rate, _ in results if rate is not None]
    valid = len(rates)
    certified = sum(ok for _, ok in results)
    lower = float(beta.ppf(0.05, certified, LOSSY_DRAWS - certified + 1)) if certified else 0.0
    return {
        "lossy_draws": LOSSY_DRAWS,
        "lossy_valid": valid,
        "lossy_certified": certified,
        "lossy_probability_lower": lower,
        "lossy_min_rate_per_s": min(rates) if rates else None,
        "lossy_covers": (
            f"a loss realisation ({losses}) is certified with probability >= {lower:.3g} "
            "(95 % confidence: "
            f"{certified} of {LOSSY_DRAWS} independent draws certified, {valid} with a valid "
            "certificate)"
        ),
    }


def certify_mission(
    m: Mission,
    trajectories: Sequence[Trajectory],
    *,
    planned_separation_m: float,
    rho: float | None = None,
    rho_source: str | None = None,
    tune: bool = False,
    progress: Callable[[str], None] | None = None,
) -> CertifyOutcome:
    """Certify the coordination of a planned mission (module docstring).

    Parameters
    ----------
    m : Mission
        The mission: its gains, network, initial errors and limits.
    trajectories : sequence of Trajectory
        Its paths, in the order of ``m.vehicles``; the network is evaluated along them.
    planned_separation_m : float
        The certified minimum separation of the plan (lower bound), m.
    rho : float, optional
        Bound on the path-following error ||x_PF|| (14), m; by default
        :func:`fleetsync.mission.safety.declared_tracking_bound` (``following.tracking_bound_m``, or 0
        for ideal following).
    rho_source : str, optional
        Where a given ``rho`` came from (a key of :data:`fleetsync.mission.safety.RHO_SOURCES`, e.g.
        "measured"); "--rho" when ``rho`` is given without it.
    tune : bool
        Also search a, b, delta (:func:`fleetsync.verify.tuning.tune_gains`, default engine) for what
        the mission needs: the largest guaranteed separation when rho is known, else the
        largest admissible error (21); the mission's own gains are the starting point.
    progress : callable, optional
        progress(text): which certificate is being computed (and how far the tuning is).
    """
    from threadpoolctl import threadpool_limits

    # The certificates make thousands of small dense LAPACK/BLAS calls (expm, eigh, solves on
    # matrices of side <= 2n - 1); BLAS threads only add synchronisation to those (77 expm
    # calls: 0.2-1.25 s with the default threads, 0.004-0.010 s with one), and the Clarabel
    # solves are single-threaded anyway. One BLAS thread inside this stage, restored on exit.
    with threadpool_limits(limits=1, user_api="blas"):
        return _certify_mission(
            m,
            trajectories,
            planned_separation_m=planned_separation_m,
            rho=rho,
            rho_source=rho_source,
            tune=tune,
            progress=progress,
        )


def certify_plan_outcome(
    m: Mission,
    outcome: Any,
    rho: float | None,
    rho_source: str | None,
    *,
    tune: bool = False,
    progress: Callable[[str], None] | None = None,
) -> CertifyOutcome:
    """:func:`certify_mission` along a :class:`fleetsync.mission.pipeline.PlanOutcome`: its paths, and
    its certified minimum separation as the planned one; ``rho_source`` counts only with a
    ``rho``."""
    planned = outcome.certificate.to_dict()["min_separation_lower_m"]
    return certify_mission(m, list(outcome.plan.trajectories), planned_separation_m=planned,
                           rho=rho, rho_source=rho_source if rho is not None else None,
                           tune=tune, progress=progress)  # fmt: skip


def _certify_mission(
    m: Mission,
    trajectories: Sequence[Trajectory],
    *,
    planned_separation_m: float,
    rho: float | None,
    rho_source: str | None,
    tune: bool,
    progress: Callable[[str], None] | None,
) -> CertifyOutcome:
    from fleetsync.mission.safety import declared_tracking_bound
    from fleetsync.verify.feasibility import alpha_gain, x_tc_norm

    # Directed links are outside Assumption 2: the rows certify the network with every link
    # made two-way (what the user would fly with directed: false) and cover nothing flown.
    directed = m.network.directed
    if directed:
        m = m.model_copy(update={"network": m.network.model_copy(update={"directed": False})})
    from fleetsync.verify.paper_bounds import paper_bounds_for_schedule
    from fleetsync.verify.sdp_full import certify_full_state
    from fleetsync.verify.sdp_reduced import certify_reduced

    c = m.coordination
    window = m.network.qos_window_s
    times, adjacency = nominal_schedule(m, trajectories)
    schedule = mission_schedule(m, times, adjacency)
    closure: Closure = schedule.closure
    qos = mu_exact(
        schedule.switch_times, schedule.laplacians, window,
        extension="periodic" if closure == "periodic" else "hold",
    )  # fmt: skip
    times, adjacency_held, held_s = held_to_window(times, adjacency, window)
    estimate = mu_hat(times, adjacency_held, window)
    if rho is not None and rho_source is not None:
        source: str | None = rho_source
    else:
        bound = declared_tracking_bound(m, rho)
        rho, source = (None, None) if bound is None else (bound.rho_m, bound.source)
    _, offsets = offset_schedule_arrays(m)
    gamma0 = initial_gamma(m)
    gamma_dot0 = np.asarray(initial_gamma_dot(m), dtype=float)
    x0 = x_tc_norm(gamma0, gamma_dot0, offsets[0])
    worst_rate = int(np.argmax(np.abs(gamma_dot0 - 1.0)))
    n = len(m.vehicles)
    lag = np.asarray(gamma0, dtype=float) - np.asarray(offsets[0], dtype=float)
    spread_s = 0.5 * float(lag.max() - lag.min())
    limits = _limits(m)
    v_dmax = float(max(v.planning_limits.v_max for v in m.vehicles))
    g_alpha = alpha_gain(float(max(v.limits.v_max for v in m.vehicles)), c.delta)
    lap_norm = float(max(np.linalg.norm(lap, 2) for lap in schedule.laplacians))

    def note(text: str) -> None:
        if progress is not None:
            progress(text)

    note(f"the paper's bound over {schedule.num_intervals} network interval(s)")
    paper = paper_bounds_for_schedule(schedule, c.a, c.b, window)
    note("SDP (28), the reduced certificate")
    reduced = certify_reduced(schedule, c.a, c.b)
    full = certify_full_state(
        schedule, c.a, c.b,
        progress=lambda text: note(f"the full-state certificate ({2 * n - 1} states): {text}"),
    )  # fmt: skip

    doc: dict[str, Any] = {
        "format": "fleetsync.certificate/1",
        "mission": m.name,
        "a": c.a,
        "b": c.b,
        "delta": c.delta,
        "n_vehicles": len(m.vehicles),
        "network": m.network.type,
        "qos_window_s": window,
        "qos_mu": qos.mu,
        "qos_mu_t_s": qos.t_at,
        "qos_mu_hat_max": float(np.nanmax(estimate)) if np.isfinite(estimate).any() else None,
        "qos_final_network_held_s": held_s,
        "schedule_intervals": len(schedule.laplacians),
        "schedule_horizon_s": schedule.period,
        "schedule_sample_dt_s": SAMPLE_DT_S,
        "schedule_closure": closure,
        "covers": schedule.covers(),
        "x_tc0_norm": x0,
        "gamma_offset_s": spread_s,
        "gamma_offset_position_m": v_dmax * spread_s,
        "rho": rho,
        "rho_source": source,
        "g_alpha": g_alpha,
        "laplacian_norm_max": lap_norm,
        "planned_separation_m": planned_separation_m,
    }
    doc.update(paper.to_dict())
    doc.update(reduced.to_dict())
    doc.update(full.to_dict())

    table = []
    sources = (
        ("paper", paper.valid, paper.chain.lambda_tc, paper.chain.kappa1, paper.chain.kappa2,
         paper.reason, paper.covers),
        ("SDP (28)", reduced.valid, reduced.chain.lambda_tc, reduced.chain.kappa1,
         reduced.chain.kappa2, reduced.reason, reduced.covers),
        ("SDP full", full.valid, full.rate, full.kappa1, full.kappa2, full.reason,
         getattr(full, "covers", schedule.covers())),
    )  # fmt: skip
    ctx = _RowContext(limits, c.a, c.b, lap_norm, g_alpha, x0, rho, spread_s, n, v_dmax,
                      planned_separation_m, float(abs(gamma_dot0[worst_rate] - 1.0)),
                      m.vehicles[worst_rate].name, offsets_move(m))  # fmt: skip
    # A range network links the flown positions: only the family row covers what is flown;
    # no row covers a delayed network's late messages or directed links (outside Theorem 1).
    delayed = m.network.delay_s > 0
    position_free = m.network.type != "range" and not delayed
    outside_theorem = delayed or directed
    for name, valid, rate, k1, k2, reason, covers in sources:
        prefix = {"paper": "paper_", "SDP (28)": "sdp28_", "SDP full": "full_"}[name]
        table.append(_certificate_row(ctx, doc, name, prefix, bool(valid), rate, k1, k2,
                                      reason, covers, covers_flown=position_free and not outside_theorem))  # fmt: skip
    _valid_if(table, doc, paper, reduced, schedule, c.a, c.b, window)
    if not position_free and rho is not None and full.valid:
        note("the flown range network (every link the flown fleet can make)")
        family = _flown_family(m, trajectories, schedule, full, rho=rho, x0=x0,
                               v_dmax=v_dmax, g_alpha=g_alpha)  # fmt: skip
        doc.update(family.to_dict())
        table.append(_certificate_row(ctx, doc, "flown network", "flown_", family.valid,
                                      family.rate, family.kappa1, family.kappa2, family.reason,
                                      family.covers, covers_flown=not outside_theorem))  # fmt: skip
    if m.network.type == "lossy":
        doc.update(_lossy_draws(m, trajectories, ctx, note))
    doc["table"] = table
    doc["certified"], doc["not_certified_because"] = verdict(
        table, rho, m.clearance, delay_s=m.network.delay_s, directed=directed,
        margin_auto=m.planner.clearance_margin == "auto" and not m.paths,
        offsets_move=ctx.offsets_move,
    )  # fmt: skip

    if tune:
        from fleetsync.verify.tuning import tune_gains

        objective: Literal["admissible_error", "separation"] = (
            "admissible_error" if rho is None else "separation"
        )

        def step(done: int, total: int) -> None:
            if progress is not None:
                progress(f"tuning a, b, delta for the {objective.replace('_', ' ')}: "
                         f"candidate {done} of ~{total} (default engine)")  # fmt: skip

        tuned = tune_gains(
            schedule, limits, objective=objective, start=(c.a, c.b),
            deltas=(c.delta, 2.0 * c.delta, 4.0 * c.delta), x_tc0_norm=x0, rho=rho,
            planned_separation_m=planned_separation_m, v_dmax=v_dmax, progress=step,
        )  # fmt: skip
        doc.update(tuned.to_dict())
        doc["tuned_own_value"] = _json_num(float(tuned.history[0, 3]))
        hint = _tuned_hint(doc)
        doc["not_certified_because"] = [
            why.replace(TUNE_HINT, hint) for why in doc["not_certified_because"]
        ]
        for row in table:
            if row.get("restore"):
                row["restore"] = [line.replace(TUNE_HINT, hint) for line in row["restore"]]
    return CertifyOutcome(doc, table, times, estimate)
