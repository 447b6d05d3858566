"""The certify stage: QoS of the mission's network and the coordination certificates.

Along the planned mission at its nominal pace (gamma = t) the network model gives an
adjacency history; held between samples it is the piecewise-constant schedule that every
certificate here covers (a range-limited network's links depend on where the vehicles
really are, so the certificate covers the nominal schedule only, and says so). On it:

- the QoS (17): the exact mu for the window T, and mu_hat(t) of Fig. 5;
- three sources of (lambda, kappa1, kappa2): the paper's chain (23)-(35), the SDP
  P(t)-certificate of (28) with the chain on its constants, and the full-state certificate;
- for each, bound (21) (ERRATA form) and the guaranteed separation of Remark 6;
- a fourth source, the reachable set of the coordination dynamics on the same schedule
  (:mod:`fleetsync.verify.timing`): (6)-(7) checked with its gamma_dot range and
  |gamma_ddot| in place of (21), the separation from its pair timing gaps (the "reachable
  set" row; it needs rho, as its inputs are bounded by g_alpha rho);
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
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Literal

import numpy as np

from fleetsync.coordination.qos import mu_hat
from fleetsync.geometry.trajectory import Trajectory
from fleetsync.mission.certfile import (
    OFFSETS_REASON,
    TABLE_COLUMNS,
    CertificateRow,
    CertifyOutcome,
    LossyCoverage,
    MissionCertificate,
    RowSeparation,
    TunedGains,
    display_row,
    guaranteeing_rows,
)
from fleetsync.mission.figureproc import usable_cpus
from fleetsync.mission.spec import LossyNetwork, Mission
from fleetsync.mission.translate import (
    initial_gamma,
    initial_gamma_dot,
    network_model,
    offset_schedule_arrays,
    offsets_move,
)
from fleetsync.verify.certificate import AdmissibleError, LaplacianSchedule
from fleetsync.verify.feasibility import MissionLimits, RestoringLimits
from fleetsync.verify.mission_certificate import (
    REACHABLE_ROWS,
    REACHABLE_SET_FLOWN,
    ScheduleCertificates,
    SourceRow,
    Theorem1Inputs,
    ValidatingChanges,
    certify_schedule,
    family_source,
    flown_family,
    flown_reachable,
    held_to_window,
    hold_reachable,
    hold_to_theorem_1,
    json_num,
    laplacian_norm_max,
    lossy_draws,
    sampled_adjacency,
    schedule_sources,
    validating_changes,
)

if TYPE_CHECKING:
    from fleetsync.mission.pipeline import PlanOutcome
    from fleetsync.verify.timing import TimingBound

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

TUNE_HINT = "gains: `fleetsync certify --tune` searches a, b, delta for a larger bound"
"""The gains remedy of a (21) that fails, replaced by what the search found once it ran."""


def nominal_schedule(
    m: Mission, trajectories: Sequence[Trajectory], dt_s: float = SAMPLE_DT_S
) -> tuple[np.ndarray, np.ndarray]:
    """The network's adjacency along the flown references at gamma = t: (times (K,),
    adjacency (K, n, n)) (:func:`fleetsync.verify.mission_certificate.sampled_adjacency` of the
    mission's network).

    The references are the planned paths with the braking stop a path that ends at speed
    appends after its arrival (:func:`fleetsync.mission.pipeline.flown_references`), not the
    paths held at their goals: two vehicles crossing 3 m apart at free end velocity with a
    13 m range were certified while in flight they braked past their goals and lost the link
    for good."""
    refs = _references(m, trajectories)
    horizon = max(tr.duration for tr in refs)
    return sampled_adjacency(network_model(m, horizon), refs, dt_s)


def _references(m: Mission, trajectories: Sequence[Trajectory]) -> list[Trajectory]:
    from fleetsync.mission.pipeline import flown_references

    return flown_references(m, trajectories)


def _braking_speed_bound(trajectories: Sequence[Trajectory], refs: Sequence[Trajectory]) -> float:
    """max ||x'|| on the braking stops (the Bernstein hull of their hodographs), m/s."""
    out = 0.0
    for tr, ref in zip(trajectories, refs, strict=True):
        if ref.n_pieces > tr.n_pieces:
            hull = ref.derivative_points(1)[tr.n_pieces :]
            out = max(out, float(np.linalg.norm(hull, axis=-1).max()))
    return out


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

    period = m.network.period_s
    if period is not None:
        model = network_model(m, period)
        if isinstance(model, Delayed):  # delays are certified as undelayed (docs/math.md)
            model = model.base
        assert isinstance(model, Scheduled)
        return LaplacianSchedule(
            model.times, laplacian(model.segment_adjacency().astype(float)), "periodic"
        )
    return LaplacianSchedule.from_samples(times, adjacency, closure="terminal")


def tuned_fragment(cert: MissionCertificate) -> str:
    """tuned.yaml: the tuned gains as a coordination section to paste into the mission."""
    import yaml

    from fleetsync.mission.summary import format_value

    t = _tuned(cert)
    head = (
        f"# fleetsync certify --tune: gains that maximise the {t.objective} "
        f"({format_value(t.value)}; the mission's own gains: {format_value(t.own_value)}),\n"
        "# each scored with the certificate the mission is certified with (default engine).\n"
    )
    body = {"coordination": {"a": t.a, "b": t.b, "delta": t.delta_m_per_s}}
    return head + yaml.safe_dump(body, sort_keys=False)


def tuned_mission_text(text: str, name: str, cert: MissionCertificate) -> str:
    """The mission YAML ``text`` with the tuned gains (--apply), validated like any mission.

    Raises BadInput (via :func:`fleetsync.mission.loader.mission_from_text`) if it does not validate.
    """
    import yaml

    from fleetsync.mission.loader import mission_from_text

    t = _tuned(cert)
    data = yaml.safe_load(text)
    coordination = dict(data.get("coordination") or {})
    coordination.update(a=t.a, b=t.b, delta=t.delta_m_per_s)
    data["coordination"] = coordination
    out = f"# {name} with the gains of tuned.yaml (fleetsync certify --tune --apply)\n"
    out += yaml.safe_dump(data, sort_keys=False)
    mission_from_text(out, source="mission_tuned.yaml")
    return out


def _tuned(cert: MissionCertificate) -> TunedGains:
    tuned = cert.tuned
    if tuned is None:
        raise ValueError("the certificate has no tuned gains (certify with tune=True)")
    return tuned


@dataclass(frozen=True)
class _Fleet:
    """The mission as Theorem 1 and Remark 6 see it, and what the advice names (SI)."""

    inputs: Theorem1Inputs
    rho_source: str | None
    offsets: np.ndarray
    """(S, n): the desired offsets of each offset segment, s."""
    gamma0: np.ndarray
    gamma_dot0: np.ndarray
    spread_s: float
    """Half the spread of gamma_i(0) - o_i(0), s."""
    rate_error: float = 0.0
    """max_i |gamma_dot_i(0) - 1|, the speed part of ||x_TC(0)||."""
    rate_error_vehicle: str = ""

    @property
    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(gamma(0) - o(0), gamma_dot(0)), shape (n,) each: the coordination's initial state."""
        return self.gamma0 - np.asarray(self.offsets, dtype=float)[0], self.gamma_dot0


def _fleet(
    m: Mission,
    schedule: LaplacianSchedule,
    planned_separation_m: float,
    rho: float | None,
    rho_source: str | None,
) -> _Fleet:
    """The mission's ||x_TC(0)||, rho (given, else declared), limits and gains for (21)."""
    from fleetsync.mission.safety import declared_tracking_bound
    from fleetsync.verify.feasibility import alpha_gain, x_tc_norm

    if rho is None or rho_source is None:
        bound = declared_tracking_bound(m, rho)
        rho, rho_source = (None, None) if bound is None else (bound.rho_m, bound.source)
    _, offsets = offset_schedule_arrays(m)
    gamma0 = np.asarray(initial_gamma(m), dtype=float)
    gamma_dot0 = np.asarray(initial_gamma_dot(m), dtype=float)
    worst_rate = int(np.argmax(np.abs(gamma_dot0 - 1.0)))
    lag = gamma0 - np.asarray(offsets[0], dtype=float)
    inputs = Theorem1Inputs(
        limits=_limits(m),
        a=m.coordination.a,
        b=m.coordination.b,
        laplacian_norm=laplacian_norm_max(schedule),
        g_alpha=alpha_gain(float(max(v.limits.v_max for v in m.vehicles)), m.coordination.delta),
        x_tc0_norm=x_tc_norm(gamma0, gamma_dot0, offsets[0]),
        rho=rho,
        n=len(m.vehicles),
        v_dmax=float(max(v.planning_limits.v_max for v in m.vehicles)),
        planned_separation_m=planned_separation_m,
        offsets_move=offsets_move(m),
    )
    return _Fleet(
        inputs, rho_source, offsets, gamma0, gamma_dot0, 0.5 * float(lag.max() - lag.min()),
        float(abs(gamma_dot0[worst_rate] - 1.0)), m.vehicles[worst_rate].name,
    )  # fmt: skip


def _limits(m: Mission) -> MissionLimits:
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


def _mission_row(held: SourceRow, ctx: _Fleet) -> CertificateRow:
    """One table row in the mission's terms: the certificate's constants, (21) and what would
    restore it, the guaranteed separation (``covers_flown``: only such rows can certify the
    mission, :func:`verdict`)."""
    src, adm, sep = held.source, held.admissible, held.separation
    row = CertificateRow(
        source=src.name,
        valid=src.valid,
        rate=json_num(src.rate) if src.valid else None,
        kappa1=json_num(src.kappa1) if src.valid else None,
        kappa2=json_num(src.kappa2) if src.valid else None,
        reason=_mission_terms(src.reason),
        covers=src.covers,
        covers_flown=held.covers_flown,
    )
    feasible = held.feasibility
    if feasible is not None:  # the reachable set: (6)-(7) directly, in the (21) columns
        row = replace(row, meets_21=feasible.meets, binding=feasible.binding)
    if adm is None:
        return row if sep is None else replace(row, separation=RowSeparation(
            sep.guaranteed_m, sep.required_clearance_m, sep.timing_loss_m, sep.following_loss_m
        ))  # fmt: skip
    offset = held.gamma_offset_s
    return replace(
        row,
        admissible_error=adm.bound,
        meets_21=adm.meets,
        binding=adm.binding,
        admissible_gamma_offset_s=offset,
        admissible_position_offset_m=None if offset is None else ctx.inputs.v_dmax * offset,
        restore=() if held.restoring is None else tuple(_restore_text(adm, held.restoring, ctx)),
        separation=None
        if sep is None
        else RowSeparation(
            sep.guaranteed_m, sep.required_clearance_m, sep.timing_loss_m, sep.following_loss_m
        ),
    )


def _with_valid_if(
    rows: list[CertificateRow], changes: ValidatingChanges, certs: ScheduleCertificates,
    window_s: float,
) -> list[CertificateRow]:  # fmt: skip
    """The paper and SDP (28) rows with the changes that would validate them, in words
    (:func:`fleetsync.verify.mission_certificate.validating_changes`)."""
    paper = certs.paper
    a, b = paper.a, paper.b
    out = list(rows)
    if changes.paper:
        text = [f"b >= {paper.b_min:.4g} (a, mu, T kept)"]
        mu_min = changes.paper_mu_min
        if math.isfinite(mu_min):
            text.append(f"QoS mu >= {mu_min:.4g} for T = {window_s:g} s (now {paper.mu:.4g})")
        a_range = changes.paper_a_range
        if a_range is not None:
            lo = "" if a_range[0] <= 1.01e-4 else f"{a_range[0]:.3g} <= "
            text.append(f"{lo}a <= {a_range[1]:.3g} (b, mu, T kept)")
        note = None
        if not math.isfinite(mu_min):
            note = f"no QoS mu <= 1 makes it valid with a = {a:g}, b = {b:g}"
        out[0] = replace(out[0], valid_if=tuple(text), valid_if_note=note)
    if changes.sdp28:
        b_min = changes.sdp28_b_min
        out[1] = replace(out[1], valid_if=(
            f"b >= {b_min:.4g} (a kept; the smallest such b is within 10 % below)"
            if math.isfinite(b_min)
            else f"no b <= {1e4 * b:.3g} with a = {a:g}",
        ))  # fmt: skip
    return out


def _tuned_hint(tuned: TunedGains) -> str:
    """TUNE_HINT after ``--tune``: the tuned gains, and whether they meet (21)."""
    gains = f"a = {tuned.a:.4g}, b = {tuned.b:.4g}, delta = {tuned.delta_m_per_s:.4g}"
    bound = tuned.admissible_error
    shown = "-" if bound is None else f"{bound:.4g}"
    if tuned.admissible_met:
        return f"gains: the tuned gains ({gains}, tuned.yaml) meet (21), bound {shown}"
    return f"gains: --tune found none in its search that meets (21) (best: {gains}, bound {shown})"


def _restore_text(adm: AdmissibleError, fix: RestoringLimits, ctx: _Fleet) -> list[str]:
    """What would make (21) hold: gains, lower planning limits, smaller initial errors."""
    inputs = ctx.inputs
    limits, n, v_dmax, spread_s = inputs.limits, inputs.n, inputs.v_dmax, ctx.spread_s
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
    if inputs.rho is not None and inputs.rho > adm.bound:
        here += f", rho = {inputs.rho:.3g} m"
    out.append(
        f"smaller initial errors: every gamma_i(0) - o_i within +-{ok_s:.3g} s of a common "
        f"value ({v_dmax * ok_s:.3g} m along the path at v_d,max) with gamma_dot(0) = 1, and "
        f"rho <= {adm.bound:.3g} m; this mission: {here}"
    )
    return out


MEASURED_REASON = (
    "rho was measured on one flight of a random disturbance model, which is a measurement, "
    "not a guarantee: declare following.tracking_bound_m, or let the tool bound rho from "
    "independent flights (following.tracking_scenario)"
)
"""Why a mission whose rho comes from one flight is not certified (safety module docstring)."""


def behind_a_moving_start(
    names: Sequence[str], gamma0: np.ndarray, trajectories: Sequence[Trajectory]
) -> str | None:
    """Why (6)-(7) and (21) do not hold for a vehicle that starts behind a moving start.

    Before gamma_i reaches 0 the reference holds the path's start with zero derivatives
    (:class:`fleetsync.geometry.trajectory.Trajectory`), then steps to the path's start
    velocity: for gamma_i(0) < 0 on a path that starts at speed, the commanded speed is 0,
    below v_min, and then jumps, which Theorem 1's feasibility argument excludes (16 flights
    with offsets inside (21)'s admissible range tracked 1.3-4.8 m off and saturated).

    Parameters
    ----------
    names : sequence of str
        The vehicles.
    gamma0 : ndarray, shape (n,)
        gamma_i(0), s.
    trajectories : sequence of Trajectory
        Their paths.

    Returns
    -------
    str or None
        The reason, naming the vehicles and what to change; None when every vehicle starts
        at gamma_i(0) >= 0 or at rest.
    """
    late = []
    for name, g, tr in zip(names, gamma0, trajectories, strict=True):
        speed = float(np.linalg.norm(tr.evaluate(np.array([0.0]), derivative=1)[0]))
        if g < 0.0 and speed > 1e-9:
            late.append(f"{name} (gamma(0) = {g:.3g} s, {speed:.3g} m/s at its start)")
    if not late:
        return None
    return (
        f"{', '.join(late)} start behind a path that starts at speed: until gamma reaches 0 "
        "the reference holds the start at rest, then steps to the path's speed, so (6)-(7) "
        "and (21) do not hold there; add the same amount to every "
        "coordination.initial_gamma so that none is below 0 (the coordination errors stay "
        "the same), or start at rest (start_velocity: [0, 0, 0])"
    )


def verdict(
    table: Sequence[CertificateRow],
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
    held = [r.guaranteed_separation_m for r in guaranteeing_rows(table)]
    if any(g is not None and g >= clearance_m for g in held):
        return True, []
    valid = [r for r in table if r.valid]
    if not valid:
        # the full-state row is the least conservative: its reason says what fails
        full = [r for r in table if r.source == "SDP full" and r.reason]
        detail = f" (SDP full: {full[0].reason})" if full else ""
        return False, [f"no certificate is valid for this mission's gains and network{detail}"]
    covering = [r for r in valid if r.covers_flown]
    why = []
    if rho is None:
        why.append("no path-following bound rho: give --rho (m) or following.tracking_bound_m")
    pool = covering or valid  # (21) and Remark 6 fail on the family if they fail on the plan
    why += _bound_reasons(pool, rho, clearance_m, margin_auto=margin_auto,
                          offsets_move=offsets_move, covers_flown=bool(covering))  # fmt: skip
    why += _network_reasons(table, covering, rho, delay_s=delay_s, directed=directed)
    return False, why


def _bound_reasons(
    pool: Sequence[CertificateRow],
    rho: float | None,
    clearance_m: float,
    *,
    margin_auto: bool,
    offsets_move: bool,
    covers_flown: bool = True,
) -> list[str]:
    """Why the rows that count fail (21), bound no separation, or one below E.

    ``covers_flown`` False: the rows are certificates of the planned network only, so what
    they would keep is not a guarantee for the flight and is not called one."""
    if not any(r.meets_21 for r in pool):
        reach = [r for r in pool if r.source in REACHABLE_ROWS and r.meets_21 is False]
        # the reachable-set row has no (21): it checks (6)-(7) directly, and says which fails
        why = [f"(6)-(7) fail on the reachable set: {r.binding}" for r in reach]
        chain = [r for r in pool if r.source not in REACHABLE_ROWS]
        if not chain:
            return why
        best = max(chain, key=lambda r: r.admissible_error or 0.0)
        if best.meets_21 is not False:
            return why
        # what would restore (21) for the best row: gains, planning limits, initial errors
        fixes = list(best.restore)[1:]
        bound = best.admissible_error if best.admissible_error is not None else math.inf
        return [f"(21) fails for every certificate (best: {best.source}, bound {bound:.4g})"
                + (f"; what would meet it: {'; '.join(fixes)}" if fixes else ""), *why]  # fmt: skip
    if rho is None:
        return []
    if offsets_move:
        return [OFFSETS_REASON]
    kept = max((r.guaranteed_separation_m or -math.inf) for r in pool if r.meets_21)
    if kept >= clearance_m:
        return []
    shown = "none" if kept <= 0 else f"{kept:.4g} m"
    if not covers_flown:
        # the network reason says why none covers the flight; a number here would read as
        # a guarantee that the summary (rightly) says does not exist
        return [f"the separation that the certificates of the planned network would keep "
                f"({shown}) is below E = {clearance_m:g} m, and they do not cover the "
                "network that is flown (below)"]  # fmt: skip
    remedy = (
        "planner.clearance_margin: auto did not restore it: the safety chain's reason "
        "says why (a plan given with --plan is certified as it is)"
        if margin_auto
        else "plan with planner.clearance_margin: auto (or a margin in metres) to keep E in flight"
    )
    return [f"the guaranteed separation ({shown}) is below E = {clearance_m:g} m: {remedy}"]


def _network_reasons(
    table: Sequence[CertificateRow],
    covering: Sequence[CertificateRow],
    rho: float | None,
    *,
    delay_s: float,
    directed: bool,
) -> list[str]:
    """Why the certificates do not cover the network that is flown."""
    why = []
    if directed:
        why.append(DIRECTED_REASON)
    if delay_s > 0:
        why.append(
            f"the certificates cover the network without its delay, and the flown one delivers "
            f"every message {delay_s:g} s late (network.delay_s), which is outside the paper's "
            "guarantee: set delay_s: 0 to certify, or fly it with `fleetsync simulate`"
        )
    if not (directed or delay_s > 0) and not covering and rho is not None:
        flown = [r for r in table if r.source == "flown network"]
        why.append(
            "the certificates cover the planned network only, not the range network that is "
            "flown: " + (flown[0].reason if flown else "no certificate over the flown network")
        )
    return why


def _lossy_coverage(
    m: Mission,
    trajectories: Sequence[Trajectory],
    inputs: Theorem1Inputs,
    note: Callable[[str], None] = lambda text: None,
    *,
    initial: tuple[np.ndarray, np.ndarray],
) -> LossyCoverage:
    """How likely a flight's own loss realisation is certified (a lossy network's coverage).

    The table certifies the realisation of ``network.seed``, the one the simulation flies;
    a real flight draws its own. N = ceil(ln(1 - confidence) / ln(1 - epsilon)) realisations
    of ``network.loss_scenario`` (seeds from ``SeedSequence([network.seed, 1])``) are
    certified, each by the reachable set from the ``initial`` state and, where that alone
    does not keep E, by the full-state certificate held to (21)
    (:func:`fleetsync.verify.mission_certificate.lossy_draws`), on up to two threads. With
    every one certified, a flight's own realisation is, with probability >= 1 - epsilon at
    that confidence (scenario approach); the verdict asks for that.
    """
    from fleetsync.verify.scenario import scenario_size

    net = m.network
    assert isinstance(net, LossyNetwork)  # the caller asks net.random
    horizon = max(tr.duration for tr in trajectories)
    losses = (
        f"each link lost with p = {net.loss_probability:g}, redrawn every "
        f"{net.update_period_s:g} s over the {horizon:.3g} s mission, then the final network held"
    )
    wanted = net.loss_scenario
    count = scenario_size(wanted.epsilon, wanted.confidence)
    seeds = np.random.SeedSequence([net.seed, 1]).generate_state(count)

    def schedule_of(seed: int) -> LaplacianSchedule:
        draw = m.model_copy(update={"network": net.model_copy(update={"seed": int(seed)})})
        return mission_schedule(draw, *nominal_schedule(draw, trajectories))

    d = lossy_draws(schedule_of, [int(s) for s in seeds], inputs, m.clearance, initial=initial,
                    confidence=wanted.confidence, workers=min(2, usable_cpus()), note=note)  # fmt: skip
    if d.valid is not None:
        full = (
            f"{d.reachable_only} held by the reachable set alone, {d.valid} of the other "
            f"{d.draws - d.reachable_only} with a valid full-state certificate"
        )
    elif d.ceiling_m is not None and d.ceiling_m < m.clearance:
        full = (
            f"the plan's separation less the following loss sqrt2 rho is {d.ceiling_m:.4g} m "
            f"< E = {m.clearance:g} m, which no certificate of a realisation can exceed, so "
            "only the reachable set was computed"
        )
    else:
        full = (
            f"(21) fails even at kappa = 1 with no links (bound {d.best_case.bound:.4g} < "
            f"max(||x_TC(0)||, rho) = {max(inputs.x_tc0_norm, inputs.rho or 0.0):.4g}), so "
            "only the reachable set was computed"
        )
    covers = (
        f"a loss realisation ({losses}) is certified with probability >= "
        f"{d.probability_lower:.3g} ({100 * wanted.confidence:.3g} % confidence: {d.certified} "
        f"of {d.draws} independent draws certified; {full})"
    )
    return LossyCoverage(d.draws, d.valid, d.certified, d.probability_lower, d.min_rate_per_s,
                         covers, d.min_guaranteed_m, wanted.epsilon, wanted.confidence)  # fmt: skip


def _lossy_reason(lossy: LossyCoverage, clearance_m: float) -> str:
    """Why a lossy mission is not certified for a flight's own loss realisation."""
    return (
        f"a flight draws its own loss realisation: only {lossy.certified} of {lossy.draws} "
        f"independent realisations keep E = {clearance_m:g} m (probability >= "
        f"{lossy.probability_lower:.3g} at {100 * lossy.confidence:.3g} % confidence, not the "
        f"{1 - lossy.epsilon:.3g} of network.loss_scenario); lower network.loss_probability or "
        "update_period_s, tune the gains (--tune), or plan with planner.clearance_margin: auto "
        "to pay the worst realisation's loss"
    )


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
            progress=progress or (lambda text: None),
        )


def certify_plan_outcome(
    m: Mission,
    outcome: PlanOutcome,
    rho: float | None,
    rho_source: str | None,
    *,
    tune: bool = False,
    progress: Callable[[str], None] | None = None,
) -> CertifyOutcome:
    """:func:`certify_mission` along a :class:`fleetsync.mission.pipeline.PlanOutcome`: its paths, and
    its certified minimum separation as the planned one; ``rho_source`` counts only with a
    ``rho``."""
    return certify_mission(m, list(outcome.plan.trajectories),
                           planned_separation_m=outcome.planned_separation_m,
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
    progress: Callable[[str], None],
) -> CertifyOutcome:
    # Directed links are outside Assumption 2: the rows certify the network with every link
    # made two-way (what the user would fly with directed: false) and cover nothing flown.
    directed = m.network.directed
    if directed:
        m = m.model_copy(update={"network": m.network.model_copy(update={"directed": False})})
    c = m.coordination
    window = m.network.qos_window_s
    times, adjacency = nominal_schedule(m, trajectories)
    schedule = mission_schedule(m, times, adjacency)
    times, adjacency_held, held_s = held_to_window(times, adjacency, window)
    estimate = mu_hat(times, adjacency_held, window)
    fleet = _fleet(m, schedule, planned_separation_m, rho, rho_source)
    inputs = fleet.inputs
    certs = certify_schedule(schedule, c.a, c.b, window, progress)
    rows, record = _rows(m, trajectories, schedule, certs, fleet, progress, directed=directed)
    lossy = (
        _lossy_coverage(m, trajectories, inputs, progress, initial=fleet.initial_state)
        if m.network.random
        else None
    )
    certified, why = verdict(
        rows, inputs.rho, m.clearance, delay_s=m.network.delay_s, directed=directed,
        margin_auto=m.planner.clearance_margin == "auto" and not m.paths,
        offsets_move=inputs.offsets_move,
    )  # fmt: skip
    if lossy is not None and not lossy.all_certified:
        # the realisation simulated may be certified; a flight's own is so only as likely
        why = (list(why) if not certified else []) + [_lossy_reason(lossy, m.clearance)]
        certified = False
    if certified and fleet.rho_source == "measured":
        certified, why = False, [MEASURED_REASON]
    behind = behind_a_moving_start(m.names, fleet.gamma0, trajectories)
    if behind:
        certified, why = False, [*([] if certified else why), behind]
    cert = MissionCertificate(
        mission=m.name,
        a=c.a,
        b=c.b,
        delta=c.delta,
        n_vehicles=len(m.vehicles),
        network=m.network.type,
        qos_window_s=window,
        qos_mu=certs.qos.mu,
        qos_mu_t_s=certs.qos.t_at,
        qos_mu_hat_max=float(np.nanmax(estimate)) if np.isfinite(estimate).any() else None,
        qos_final_network_held_s=held_s,
        schedule_intervals=len(schedule.laplacians),
        schedule_horizon_s=schedule.period,
        schedule_sample_dt_s=SAMPLE_DT_S,
        schedule_closure=schedule.closure,
        covers=schedule.covers(),
        x_tc0_norm=inputs.x_tc0_norm,
        gamma_offset_s=fleet.spread_s,
        gamma_offset_position_m=inputs.v_dmax * fleet.spread_s,
        rho=inputs.rho,
        rho_source=fleet.rho_source,
        g_alpha=inputs.g_alpha,
        laplacian_norm_max=inputs.laplacian_norm,
        planned_separation_m=planned_separation_m,
        record=record,
        rows=tuple(rows),
        certified=certified,
        not_certified_because=tuple(why),
        lossy=lossy,
    )
    if tune:
        cert = _tune(cert, schedule, fleet, m, progress)
    return CertifyOutcome(cert, times, estimate)


def _rows(
    m: Mission,
    trajectories: Sequence[Trajectory],
    schedule: LaplacianSchedule,
    certs: ScheduleCertificates,
    fleet: _Fleet,
    note: Callable[[str], None],
    *,
    directed: bool,
) -> tuple[list[CertificateRow], dict[str, object]]:
    """The table's rows, and the engines' record (their flat keys, in the order computed).

    A range network links the flown positions: only the family row covers what is flown; no
    row covers a delayed network's late messages or ``directed`` links (outside Theorem 1;
    ``m`` has them made two-way already).
    """
    net = m.network
    inputs = fleet.inputs
    delayed = net.delay_s > 0
    position_free = not net.needs_positions and not delayed
    outside_theorem = delayed or directed
    record: dict[str, object] = {
        **certs.paper.to_dict(), **certs.reduced.to_dict(), **certs.full.to_dict(),
    }  # fmt: skip
    held = [
        hold_to_theorem_1(source, inputs, covers_flown=position_free and not outside_theorem)
        for source in schedule_sources(certs)
    ]
    for h in held:
        record.update(h.record())
    changes = validating_changes(certs, schedule, inputs.a, inputs.b, net.qos_window_s)
    record.update(changes.record())
    rows = _with_valid_if([_mission_row(h, fleet) for h in held], changes, certs,
                          net.qos_window_s)  # fmt: skip
    # the flown references: the paths with their braking stops
    refs = _references(m, trajectories)
    # (6)-(7) and Remark 6 of the reachable rows at the speeds and accelerations the flown
    # references reach, which the planning limits only bound
    path_inputs = replace(inputs, limits=_path_limits(inputs.limits, refs))
    reach, timing = _reachable_row(schedule, fleet, note, path_inputs,
                                   covers_flown=position_free and not outside_theorem)  # fmt: skip
    record.update(timing.to_dict())
    record.update(reach.record())
    rows.append(_mission_row(reach, fleet))
    family_inputs = inputs
    if net.needs_positions and inputs.rho is not None:
        # at a speed bound that covers the stops too
        family_inputs = replace(
            inputs, v_dmax=max(inputs.v_dmax, _braking_speed_bound(trajectories, refs))
        )
    if net.needs_positions and inputs.rho is not None and timing.valid:
        note("the reachable set over the flown range network (every link the fleet can make)")
        flown_timing = flown_reachable(
            refs, offsets=fleet.offsets, gamma0=fleet.gamma0, gamma_dot0=fleet.gamma_dot0,
            range_m=net.flown_range_m, inputs=family_inputs,
        )  # fmt: skip
        record.update(flown_timing.to_dict())
        flown_reach = hold_reachable(flown_timing.bound, path_inputs, name=REACHABLE_SET_FLOWN,
                                     prefix="reach_flown_", covers_flown=not outside_theorem)  # fmt: skip
        record.update(flown_reach.record())
        rows.append(_mission_row(flown_reach, fleet))
    if net.needs_positions and inputs.rho is not None and certs.full.valid:
        note("the flown range network (every link the flown fleet can make)")
        family = flown_family(
            schedule, certs.full, refs, offsets=fleet.offsets, gamma0=fleet.gamma0,
            gamma_dot0=fleet.gamma_dot0, range_m=net.flown_range_m, inputs=family_inputs,
            sample_dt_s=SAMPLE_DT_S,
        )  # fmt: skip
        record.update(family.to_dict())
        # (21) over the flown networks: their largest ||L||, not the nominal schedule's
        fam_norm = math.nan if family.family is None else family.family.laplacian_norm
        flown_inputs = family_inputs if not math.isfinite(fam_norm) else replace(
            family_inputs, laplacian_norm=max(fam_norm, inputs.laplacian_norm)
        )  # fmt: skip
        flown = hold_to_theorem_1(family_source(family), flown_inputs,
                                  covers_flown=not outside_theorem)  # fmt: skip
        record.update(flown.record())
        rows.append(_mission_row(flown, fleet))
    # the tightest sound source is the one the verdict and the safety chain use: name it
    best = max(guaranteeing_rows(rows), key=lambda r: r.guaranteed_separation_m or -math.inf,
               default=None)  # fmt: skip
    record["guarantee_source"] = None if best is None else best.source
    return rows, record


REACH_NEEDS_RHO = (
    "needs a path-following bound rho: the inputs alpha of law (20) are bounded by g_alpha rho"
)
REACH_OFFSETS = (
    "the desired offsets change in flight: the reachable set covers constant offsets only"
)


def _reachable_row(
    schedule: LaplacianSchedule,
    fleet: _Fleet,
    note: Callable[[str], None],
    held_to: Theorem1Inputs,
    *,
    covers_flown: bool,
) -> tuple[SourceRow, TimingBound]:
    """The reachable-set row (:func:`fleetsync.verify.mission_certificate.hold_reachable`) on
    the certified schedule, with the inputs ||alpha|| <= g_alpha rho and the mission's exact
    initial state, held to ``held_to``'s limits; invalid, saying why, without rho or with
    offsets that change in flight."""
    # scipy.linalg with it: a reused run never gets here
    from fleetsync.verify.timing import TimingBound, reachable_timing

    inputs = fleet.inputs
    offsets = np.asarray(fleet.offsets, dtype=float)
    rho = inputs.rho
    reason = REACH_NEEDS_RHO if rho is None else None
    if rho is not None and np.any(offsets != offsets[0]):
        reason = REACH_OFFSETS
    if reason is not None or rho is None:
        nan = math.nan
        empty = np.full(schedule.n, nan)
        timing = TimingBound(False, reason or REACH_NEEDS_RHO, np.full((schedule.n,) * 2, nan), empty, empty,
                             empty, nan, nan, nan, nan, 0, nan, empty, schedule.covers())  # fmt: skip
    else:
        note("the reachable set of the coordination dynamics")
        timing = reachable_timing(
            schedule, inputs.a, inputs.b, *fleet.initial_state,
            alpha_ball=inputs.g_alpha * rho,
        )  # fmt: skip
    return hold_reachable(timing, held_to, covers_flown=covers_flown), timing


#: sub-intervals of the references' hulls in _path_limits (their maxima within 3 %)
PATH_SPLITS = 64


def _path_limits(limits: MissionLimits, references: Sequence[Trajectory]) -> MissionLimits:
    """``limits`` with v_d,max and a_d,max lowered to what each flown reference reaches.

    (6)-(7) bound ||x_d'(gamma) gamma_dot|| and ||x_d''(gamma) gamma_dot^2 + x_d'(gamma)
    gamma_ddot|| by the path's own max ||x_d'|| and ||x_d''||, for which the largest control
    point of each hodograph is a certified bound (convex hull); the planning limits bound
    those only from above."""
    fine = [r.subdivided(PATH_SPLITS) for r in references]
    speed = np.array([r.derivative_norm_bound(1) for r in fine])
    accel = np.array([r.derivative_norm_bound(2) for r in fine])
    tiny = 1e-9  # a vehicle that holds still: no speed, but MissionLimits wants it positive
    return replace(
        limits,
        v_dmax=np.minimum(limits.v_dmax, np.maximum(speed, tiny)),
        a_dmax=np.minimum(limits.a_dmax, np.maximum(accel, tiny)),
    )


def _tune(
    cert: MissionCertificate,
    schedule: LaplacianSchedule,
    fleet: _Fleet,
    m: Mission,
    progress: Callable[[str], None],
) -> MissionCertificate:
    """``cert`` with the gains a, b, delta that --tune found, and its advice updated."""
    from fleetsync.verify.tuning import tune_gains

    inputs, c = fleet.inputs, m.coordination
    objective: Literal["admissible_error", "separation"] = (
        "admissible_error" if inputs.rho is None else "separation"
    )

    def step(done: int, total: int) -> None:
        progress(f"tuning a, b, delta for the {objective.replace('_', ' ')}: "
                 f"candidate {done} of ~{total} (default engine)")  # fmt: skip

    tuned = tune_gains(
        schedule, inputs.limits, objective=objective, start=(c.a, c.b),
        deltas=(c.delta, 2.0 * c.delta, 4.0 * c.delta), x_tc0_norm=inputs.x_tc0_norm,
        rho=inputs.rho, planned_separation_m=inputs.planned_separation_m, v_dmax=inputs.v_dmax,
        progress=step,
    )  # fmt: skip
    record: dict[str, object] = dict(tuned.to_dict())
    record["tuned_own_value"] = json_num(float(tuned.history[0, 3]))
    cert = replace(cert, tuned_record=record)
    hint = _tuned_hint(_tuned(cert))
    return replace(
        cert,
        not_certified_because=tuple(w.replace(TUNE_HINT, hint) for w in cert.not_certified_because),
        rows=tuple(
            replace(r, restore=tuple(line.replace(TUNE_HINT, hint) for line in r.restore))
            for r in cert.rows
        ),
    )
