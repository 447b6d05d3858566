r"""The safety chain: a tracking bound rho, and the clearance margin that makes Remark 6 hold.

Theorem 1 and Remark 6 turn a certificate into a separation the flown fleet keeps. A plan
whose certified minimum separation is E_plan, flown under a coordination certificate
(kappa1, kappa2) with initial error ||x_TC(0)|| and a path-following bound rho, keeps

.. math::
    \|x_i - x_j\| \ge E_{plan} - \sqrt2\, v_{d,\max}
        \big(\kappa_1 \|x_{TC}(0)\| + \kappa_2 g_\alpha \rho\big) - \sqrt2 \rho

(docs/math.md, "The safety chain"; :func:`fleetsync.verify.feasibility.guaranteed_separation`). The
two subtracted terms are the separation lost to timing and to following. With
``planner.clearance_margin: auto`` the mission is planned at E plus that loss, certified
again (the loss depends on the plan through the network schedule and, when measured, rho),
and replanned until the guaranteed separation of the plan that is flown is at least E.

rho bounds the fleet's position error sup_t ||(e_x,1, ..., e_x,n)(t)||. Both places it
enters use only position errors: the following loss ||e_x,i|| + ||e_x,j|| <=
sqrt(2) ||e_x|| and the coupling alpha_i = xdot_d,i^T e_x,i / (||xdot_d,i|| + delta) of law
(20), whose norm is at most g_alpha ||e_x||. Its sources, in order of precedence:

- ``--rho`` on the command line, then ``following.tracking_bound_m`` (declared by the user:
  the guarantee holds if the vehicles do track that well);
- 0 for ideal following (x = x_d, proved);
- otherwise, with a stated probability: the largest fleet position error over N independent
  flights of the mission's disturbance model (``following.tracking_scenario``: N = 299 for
  epsilon = 1 %, confidence 95 %; :mod:`fleetsync.verify.scenario`), flown as a campaign
  (:func:`fleetsync.mission.sweep.fly_campaign`) of the plan that is certified. A model with
  nothing random (no random disturbance, no lossy links) has one flight, which is flown once.

A rho measured on one flight of a random model ("measured", what earlier versions did) is
a measurement, never a guarantee: :func:`fleetsync.mission.certify.verdict` does not certify
a mission on it. The flight verdict holds every flight to the rho that was used.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import ArrayLike

from fleetsync.mission.certfile import (
    OFFSETS_REASON,
    CertificateRow,
    ChainRound,
    guaranteeing_rows,
    lossy_guarantee,
)
from fleetsync.mission.errors import NotCertified
from fleetsync.mission.spec import Mission
from fleetsync.verify.scenario import ScenarioBound

if TYPE_CHECKING:
    from fleetsync.mission.certfile import CertifyOutcome
    from fleetsync.mission.pipeline import PlanOutcome

__all__ = [
    "ChainOutcome",
    "ChainRound",
    "TrackingBound",
    "close_chain",
    "declared_tracking_bound",
    "margin_named",
    "measured_tracking_bound",
    "next_margin",
    "planning_mission",
]

RhoSource = Literal["--rho", "declared", "ideal following", "scenario", "deterministic", "measured"]

#: certificate.json's ``rho_source`` values, and how the report says them
RHO_SOURCES: dict[str, str] = {
    "--rho": "given with --rho",
    "declared": "declared (following.tracking_bound_m)",
    "ideal following": "ideal following (proved: x = x_d)",
    "scenario": (
        "the largest position error of independent flights of the disturbance model (with a "
        "stated probability, not proved)"
    ),
    "deterministic": (
        "simulated: the disturbance model has nothing random, so its one flight is every "
        "flight of it (for this model, not proved)"
    ),
    "measured": "measured on one flight (not a guarantee)",
}

#: the sources the certificate may build a guarantee on
GUARANTEEING_SOURCES = frozenset(RHO_SOURCES) - {"measured"}


CHAIN_NO_CERTIFICATE = "no coordination certificate is valid, so no separation is guaranteed"
"""Why the chain stops when no row of the certificate is valid."""

CHAIN_NOT_COVERED = (
    "no coordination certificate covers the network that is flown, so no separation is guaranteed"
)
"""Why the chain stops when valid rows cover only another network than the flown one (a
range network's planned links, a delayed network without its delay, directed links made
two-way); the certificate's verdict says which."""

CHAIN_NO_BOUND = (
    "no coordination certificate bounds the flown coordination error ((21) fails), so no "
    "separation is guaranteed"
)
"""Why the chain stops when the rows that cover the flown network do not meet (21)."""

CHAIN_LOSSY_NONE = (
    "a loss realisation of the lossy network keeps no certified separation, so a flight's "
    "own realisation is not guaranteed one (the certificate says how many were certified)"
)
"""Why the chain stops when some loss realisation drawn has no certificate that holds."""


@dataclass(frozen=True)
class TrackingBound:
    """rho, the bound on the fleet's path-following (position) error, and where it came from.

    Attributes
    ----------
    rho_m : float
        sup_t ||(e_x,1(t), ..., e_x,n(t))||, m.
    source : {"--rho", "declared", "ideal following", "scenario", "deterministic", "measured"}
        See the module docstring.
    scenario : ScenarioBound, optional
        The campaign's bound, for the source "scenario": its flights, epsilon, confidence.
    """

    rho_m: float
    source: RhoSource
    scenario: ScenarioBound | None = None

    @property
    def proved(self) -> bool:
        """Whether the bound is a proof (ideal following) rather than a claim or a measurement."""
        return self.source == "ideal following"

    @property
    def statement(self) -> str:
        """What the bound rests on, as the summary and certificate.json say it."""
        if self.scenario is not None:
            return self.scenario.describe()
        return RHO_SOURCES[self.source]

    def describe(self) -> str:
        """``rho = 0.12 m, with probability >= 99 % at confidence 95 % (299 ...)``."""
        return f"rho = {self.rho_m:.4g} m, {self.statement}"


def measured_tracking_bound(e_x_norm: ArrayLike) -> float:
    r"""rho measured on a flight: :math:`\max_t \sqrt{\sum_i \|e_{x,i}(t)\|^2}`, m.

    Parameters
    ----------
    e_x_norm : (K, n) array_like
        ||e_x,i|| at each logged time (sim.npz ``e_x_norm``), m.

    Returns
    -------
    float
        The largest fleet position error of the flight, m.

    Examples
    --------
    >>> measured_tracking_bound([[0.3, 0.4], [0.0, 0.1]])
    0.5
    """
    e = np.asarray(e_x_norm, dtype=float)
    if e.ndim != 2 or e.size == 0 or not np.all(np.isfinite(e)) or np.any(e < 0):
        raise ValueError(f"e_x_norm must be a finite (K, n) array of norms, got shape {e.shape}")
    return float(np.sqrt(np.max(np.sum(e * e, axis=1))))


def next_margin(clearance_m: float, margin_m: float, loss_m: float) -> float:
    """The margin of the next round: the loss just certified, with a little to spare.

    Planning at E + loss makes the next plan's guaranteed separation E when the loss does
    not change with the plan; 0.1 % of E more absorbs the planner's own rounding.

    Parameters
    ----------
    clearance_m : float
        E of (3), m.
    margin_m : float
        The margin of the round just certified, m.
    loss_m : float
        Separation that round lost to timing and following, m.

    Returns
    -------
    float
        The margin to plan with next, m (never below ``margin_m``).
    """
    return max(margin_m, loss_m + 1e-3 * clearance_m)


@dataclass(frozen=True)
class ChainOutcome:
    """The plan that is flown, its certificate, rho, and whether Remark 6 guarantees E.

    Attributes
    ----------
    plan : mission.pipeline.PlanOutcome
        The last round's plan (planned at E + ``margin_m``).
    certificate : mission.certify.CertifyOutcome
        Its coordination certificate, computed with ``tracking``.
    tracking : TrackingBound or None
        rho and its source; None when none could be had (no flights to measure it).
    margin_m : float
        The clearance margin of the plan that is flown, m.
    rounds : tuple of ChainRound
        Every round certified, in order.
    closed : bool
        The guaranteed separation of the flown plan is at least E.
    reason : str or None
        Why the chain did not close, and what to change.
    """

    plan: PlanOutcome
    certificate: CertifyOutcome
    tracking: TrackingBound | None
    margin_m: float
    rounds: tuple[ChainRound, ...]
    closed: bool
    reason: str | None

    @property
    def guaranteed_m(self) -> float | None:
        """The guaranteed separation of the flown plan, m (None without a certificate)."""
        return self.rounds[-1].guaranteed_m if self.rounds else None


def declared_tracking_bound(m: Mission, rho_option: float | None) -> TrackingBound | None:
    """rho from ``--rho``, ``following.tracking_bound_m`` or ideal following; else None.

    A mapping ``following.tracking_bound_m`` of per-vehicle bounds rho_i on ||e_x,i|| (the
    schema makes it name every vehicle) gives rho = sqrt(sum rho_i^2), the bound on the
    stacked fleet error.
    """
    if rho_option is not None:
        return TrackingBound(float(rho_option), "--rho")
    declared = m.following.tracking_bound_m
    if isinstance(declared, dict):
        return TrackingBound(float(np.sqrt(sum(declared[n] ** 2 for n in m.names))), "declared")
    if declared is not None:
        return TrackingBound(float(declared), "declared")
    if m.following.type == "ideal":
        return TrackingBound(0.0, "ideal following")
    return None


def planning_mission(m: Mission, margin_m: float) -> Mission:
    """``m`` with its clearance raised to E + margin for the planner (and its certificate)."""
    if margin_m == 0:
        return m
    return m.model_copy(update={"clearance": m.clearance + margin_m})


def margin_named(exc: NotCertified, m: Mission, margin_m: float) -> NotCertified:
    """``exc`` of a plan (or given paths) held to E + margin, saying that its "E" is that sum.

    The planner and the path certificate only see the raised clearance: a fuzzed mission with
    E = 0.35 m and a margin of 0.5 m read "clearance (3) violated ..., E = 0.85 m".
    """
    if margin_m == 0 or not exc.clearance_may_help:
        return exc
    return NotCertified(
        f"{exc} (E there is E + planner.clearance_margin = {m.clearance:g} + {margin_m:g} = "
        f"{m.clearance + margin_m:g} m: a smaller margin or E also helps)"
    )


def _best_row(table: Sequence[CertificateRow]) -> CertificateRow | None:
    return max(
        guaranteeing_rows(table), key=lambda r: r.guaranteed_separation_m or 0.0, default=None
    )


def _closest_ends(m: Mission) -> tuple[float, str]:
    """The smallest start-start or goal-goal distance and the pair, which E + margin cannot pass."""
    best = (float("inf"), "")
    for field in ("start", "goal"):
        pts = np.array([getattr(v, field) for v in m.vehicles], dtype=float)
        for i in range(len(pts)):
            for j in range(i):
                d = float(np.linalg.norm(pts[i] - pts[j]))
                if d < best[0]:
                    best = (d, f"{m.vehicles[j].name} and {m.vehicles[i].name} {field}s")
    return best


WHAT_SHRINKS_THE_LOSS = (
    "smaller initial coordination errors (coordination.initial_gamma, ||x_TC(0)||), a tighter "
    "tracking bound (gains of the follower, smaller disturbances) or a lower v_d,max "
    "(planning_limits.v_max: the timing loss is sqrt(2) v_d,max sup||xi||)"
)


def close_chain(
    m: Mission,
    *,
    rho_option: float | None,
    plan: Callable[..., PlanOutcome],
    certify: Callable[[Mission, PlanOutcome, float | None], CertifyOutcome],
    measure: Callable[[Mission, PlanOutcome], TrackingBound] | None = None,
    max_rounds: int = 8,
    progress: Callable[[str], None] | None = None,
    probe: Callable[[Mission, PlanOutcome], TrackingBound] | None = None,
) -> ChainOutcome:
    """Plan, find rho, certify, and (``planner.clearance_margin: auto``) replan with a margin.

    With ``auto``, rho flown for (``measure``) and a ``probe``: the margin of the first
    round is chosen before its campaign. The plan at E is certified with the probe's rho (a
    few flights, inflated), and the margin that certificate needs is where the first round
    plans; its full campaign then usually closes the chain at once, where starting at E
    flew one campaign on a plan that could not close. The probe only places the first
    margin: every round's guarantee rests on ``measure`` as before, and a margin that turns
    out short is raised by the rounds that follow.

    Parameters
    ----------
    m : Mission
        The mission; E is ``m.clearance`` and the margin is ``m.planner.clearance_margin``.
    rho_option : float, optional
        rho given on the command line, m (it wins over the mission's declaration).
    plan : callable(Mission) -> PlanOutcome
        Plans a mission (called with the clearance raised by the margin); after the first
        plan it is called with ``start=`` the last plan, to start from
        (:func:`fleetsync.mission.pipeline.plan_mission`).
    certify : callable(Mission, PlanOutcome, rho) -> CertifyOutcome
        Certifies the coordination of ``m`` along a plan, with rho (m) for the separation.
    measure : callable(Mission, PlanOutcome) -> TrackingBound, optional
        rho of ``m`` flown along a plan (a campaign of independent flights, or the one
        flight of a deterministic model), when no other source gives it.
    probe : callable(Mission, PlanOutcome) -> TrackingBound, optional
        A cheap rho (a few flights) that places the first margin before ``measure`` runs;
        never the rho the guarantee rests on.
    max_rounds : int
        Most plans to try with ``auto``.
    progress : callable(str), optional
        Told what each round does.

    Returns
    -------
    ChainOutcome
        ``closed`` says whether the guaranteed separation of the last plan reaches E.
    """
    clearance = m.clearance
    auto = m.planner.clearance_margin == "auto"
    margin = 0.0 if auto else float(m.planner.clearance_margin)
    room, ends = _closest_ends(m)
    fixed = declared_tracking_bound(m, rho_option)
    rounds: list[ChainRound] = []
    reason: str | None = None

    def note(text: str) -> None:
        if progress:
            progress(f"round {len(rounds) + 1}: {text}")

    # the last plan made: the next one starts from it (plan_mission's start), and a round
    # at the margin it was planned at takes it as it is
    last: tuple[float, PlanOutcome] | None = None
    if auto and fixed is None and measure is not None and probe is not None:
        margin, probed = _probed_margin(m, plan, certify, probe, note)
        last = (0.0, probed)
    while True:
        note(f"plan at E + {margin:.4g} m")
        if last is not None and last[0] == margin:
            outcome = last[1]
        else:
            outcome = _plan_round(plan, m, margin, first=not rounds,
                                  start=None if last is None else last[1])  # fmt: skip
        last = (margin, outcome)
        tracking = fixed
        if tracking is None and measure is not None:
            note("fly the plan to bound rho")
            tracking = measure(m, outcome)
        cert = certify(m, outcome, None if tracking is None else tracking.rho_m)
        planned = outcome.planned_separation_m
        best = _best_row(cert.certificate.rows)
        if tracking is None:
            reason = (
                "no tracking bound rho: give --rho or following.tracking_bound_m, or fly the "
                "plan to bound it"
            )
            break
        if best is None or best.guaranteed_separation_m is None:
            reason = _no_guarantee_reason(m, cert.certificate.rows)
            break
        # a lossy network: no more than the worst loss realisation drawn keeps
        kept = lossy_guarantee(float(best.guaranteed_separation_m), cert.certificate.lossy)
        if kept is None:
            reason = CHAIN_LOSSY_NONE
            break
        guaranteed = kept
        rounds.append(ChainRound(margin, planned, planned - guaranteed, guaranteed))
        if guaranteed >= clearance:
            break
        step = _next_margin(rounds, clearance, auto=auto, room=(room, ends), max_rounds=max_rounds)
        if isinstance(step, str):
            reason = step
            break
        margin = step
    closed = reason is None and bool(rounds) and rounds[-1].guaranteed_m >= clearance
    return ChainOutcome(outcome, cert, tracking, margin, tuple(rounds), closed, reason)


def _probed_margin(
    m: Mission,
    plan: Callable[..., PlanOutcome],
    certify: Callable[[Mission, PlanOutcome, float | None], CertifyOutcome],
    probe: Callable[[Mission, PlanOutcome], TrackingBound],
    note: Callable[[str], None],
) -> tuple[float, PlanOutcome]:
    """The margin the first round plans at (:func:`close_chain`): 0 where the probe's
    certificate guarantees nothing or already keeps E, else the margin it needs; and the
    plan at E it was chosen on."""
    note("plan at E + 0 m to choose the margin")
    outcome = _plan_round(plan, m, 0.0, first=True)
    tracking = probe(m, outcome)
    note(f"probe rho {tracking.rho_m:.3g} m: certify the plan at E with it")
    probed = certify(m, outcome, tracking.rho_m).certificate
    best = _best_row(probed.rows)
    if best is None or best.guaranteed_separation_m is None:
        return 0.0, outcome
    guaranteed = lossy_guarantee(float(best.guaranteed_separation_m), probed.lossy)
    if guaranteed is None or guaranteed >= m.clearance:
        return 0.0, outcome
    return next_margin(m.clearance, 0.0, outcome.planned_separation_m - guaranteed), outcome


def _plan_round(
    plan: Callable[..., PlanOutcome],
    m: Mission,
    margin: float,
    *,
    first: bool,
    start: PlanOutcome | None = None,
) -> PlanOutcome:
    """The plan of one round, at E + margin (from ``start``, the last plan, when there is
    one); infeasible after the first round, says why."""
    try:
        mission = planning_mission(m, margin)
        return plan(mission) if start is None else plan(mission, start=start)
    except NotCertified as exc:
        if first:
            raise
        raise NotCertified(
            f"clearance margin auto: the plan at E + {margin:.4g} m = "
            f"{m.clearance + margin:.4g} m was not planned ({exc}); to need a smaller margin: "
            f"{WHAT_SHRINKS_THE_LOSS}"
        ) from None


def _no_guarantee_reason(m: Mission, rows: Sequence[CertificateRow]) -> str:
    """Why no row guarantees a separation for the flight: none valid, none covers the flown
    network, the desired offsets move, or (21) fails on those that cover it."""
    from fleetsync.mission.translate import offsets_move

    valid = [r for r in rows if r.valid]
    covering = [r for r in valid if r.covers_flown]
    if not valid:
        return CHAIN_NO_CERTIFICATE
    if not covering:
        return CHAIN_NOT_COVERED
    if offsets_move(m) and any(r.meets_21 for r in covering):
        return OFFSETS_REASON
    return CHAIN_NO_BOUND


def _next_margin(
    rounds: Sequence[ChainRound],
    clearance: float,
    *,
    auto: bool,
    room: tuple[float, str],
    max_rounds: int,
) -> float | str:
    """The margin of the next round after one whose guarantee fell below E, or why there is
    none (``room``: the closest ends, which E + margin cannot pass, and which pair they are)."""
    last = rounds[-1]
    margin, loss, guaranteed = last.margin_m, last.loss_m, last.guaranteed_m
    if not auto:
        return (
            f"the guaranteed separation {guaranteed:.4g} m is below E = {clearance:g} m: "
            f"timing and following lose {loss:.4g} m; plan with planner.clearance_margin: "
            f"auto (or a margin of at least {loss:.4g} m), or make the "
            f"loss smaller: {WHAT_SHRINKS_THE_LOSS}"
        )
    new = next_margin(clearance, margin, loss)
    distance, ends = room
    if clearance + new >= distance:
        return (
            f"the plan would need E + margin = {clearance + new:.4g} m, but {ends} are only "
            f"{distance:.4g} m apart; make the loss ({loss:.4g} m) smaller: "
            f"{WHAT_SHRINKS_THE_LOSS}"
        )
    # margin = loss(margin) is a fixed-point iteration: it converges only while the loss
    # grows more slowly than the margin that causes it
    if len(rounds) >= 2 and loss - rounds[-2].loss_m >= margin - rounds[-2].margin_m:
        return (
            f"the loss grows with the margin ({rounds[-2].loss_m:.4g} m -> {loss:.4g} m "
            f"for a margin of {rounds[-2].margin_m:.4g} -> {margin:.4g} m), so no margin "
            f"closes the chain; make the loss smaller: {WHAT_SHRINKS_THE_LOSS}"
        )
    if len(rounds) >= max_rounds:
        return f"no margin closed the chain in {max_rounds} rounds"
    return new
