r"""A mission's coordination certificate from its schedule: the sources, (21), Remark 6.

The engines of this package each certify a schedule; this module assembles what a mission
needs of them, on plain arrays and the engines' own dataclasses (no mission types):

- :func:`sampled_adjacency`, :func:`held_to_window`: a network's history along the plan, and
  its final network held to a full QoS window for mu_hat;
- :func:`certify_schedule`: the QoS (17) of the schedule (computed once) and the three sources
  of (lambda, kappa1, kappa2): the paper's chain, the SDP P(t)-certificate of (28), the
  full-state certificate;
- :func:`hold_to_theorem_1`: one source held to bound (21) for the mission's ||x_TC(0)|| and
  rho, what would restore (21) when it fails, and the guaranteed separation of Remark 6;
- :func:`validating_changes`: for invalid paper and (28) rows, the smallest changes of b, mu
  or a that would validate them;
- :func:`flown_family`: the full-state certificate over every flown range network
  (:mod:`fleetsync.verify.family`), with the drift of tau(t) from the initial errors;
- :func:`lossy_draws`: how likely a flight's own loss realisation is certified;
- :func:`hold_reachable`: the reachable set of the coordination dynamics
  (:mod:`fleetsync.verify.timing`) as a row: (6)-(7) from its gamma_dot range and
  |gamma_ddot| instead of (21), the separation from its pair gaps instead of Remark 6's
  sqrt(2) v_d,max sup ||xi||.

``fleetsync.mission.certify`` translates a Mission into these inputs and phrases the results.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from fleetsync.coordination.networks import NetworkModel, adjacency_series
from fleetsync.coordination.qos import QoS, mu_exact
from fleetsync.geometry.trajectory import Trajectory
from fleetsync.verify.certificate import (
    AdmissibleError,
    FullStateCertificate,
    LaplacianSchedule,
    PaperBounds,
    ReducedCertificate,
    SeparationBound,
)
from fleetsync.verify.family import FamilyCertificate
from fleetsync.verify.feasibility import (
    MissionLimits,
    RangeFeasibility,
    RestoringLimits,
    admissible_error,
    guaranteed_separation,
    range_feasibility,
    reachable_separation,
    restoring_limits,
)

if TYPE_CHECKING:  # verify.timing pulls scipy.linalg: imported where a bound is computed
    from fleetsync.verify.flown_timing import FlownTiming
    from fleetsync.verify.timing import TimingBound

__all__ = [
    "REACHABLE_ROWS",
    "REACHABLE_SET",
    "REACHABLE_SET_FLOWN",
    "LossyDraws",
    "ScheduleCertificates",
    "Source",
    "SourceRow",
    "Theorem1Inputs",
    "ValidatingChanges",
    "certify_schedule",
    "flown_family",
    "flown_reachable",
    "held_to_window",
    "hold_reachable",
    "hold_to_theorem_1",
    "laplacian_norm_max",
    "lossy_draws",
    "model_switch_times",
    "sample_times",
    "sampled_adjacency",
    "schedule_qos",
    "validating_changes",
]


def json_num(x: float) -> float | None:
    """``x``, or None where it is not finite (JSON has no infinity)."""
    return float(x) if math.isfinite(x) else None


def laplacian_norm_max(schedule: LaplacianSchedule) -> float:
    """max_t ||L(t)||_2 over the schedule's intervals."""
    return float(max(np.linalg.norm(lap, 2) for lap in schedule.laplacians))


def schedule_qos(schedule: LaplacianSchedule, window_s: float) -> QoS:
    """The exact QoS (17) of the schedule for window T (periodic schedules repeat, terminal
    ones hold their final Laplacian)."""
    return mu_exact(
        schedule.switch_times, schedule.laplacians, window_s,
        extension="periodic" if schedule.closure == "periodic" else "hold",
    )  # fmt: skip


def model_switch_times(model: NetworkModel, horizon_s: float) -> np.ndarray:
    """The times in (0, horizon_s) where a network's links switch by the clock alone.

    A scripted schedule's switching times and a lossy network's mask updates u T_u, through
    the wrappers (range, delay, loss on a base); positions add no clock switches.
    """
    from fleetsync.coordination.networks import Delayed, Lossy, RangeLimited, Scheduled

    out: list[np.ndarray] = []
    node: NetworkModel | None = model
    while node is not None:
        if isinstance(node, Scheduled):
            out.append(np.asarray(node.times, dtype=float))
            node = None
        elif isinstance(node, Lossy):
            count = math.floor(horizon_s / node.period_s) + 1
            out.append(node.period_s * np.arange(1, count + 1))
            node = node.base
        elif isinstance(node, (RangeLimited, Delayed)):
            node = node.base
        else:
            node = None
    if not out:
        return np.zeros(0)
    t = np.concatenate(out)
    return np.unique(t[(t > 0.0) & (t < horizon_s)])


def sample_times(horizon_s: float, dt_s: float, switches: ArrayLike = ()) -> np.ndarray:
    """Every ``dt_s`` from 0 to the horizon, and every switching time in between.

    A schedule sampled on the uniform grid alone holds each link state from the sample before
    its switch: with mask updates every 0.05 s and samples every 0.02 s the certified
    Laplacian was not the flown one on 10 % of the mission. A grid point within 1e-9 s (the
    networks' TIME_SLACK) of a switch is replaced by the switch.
    """
    grid = np.arange(0.0, horizon_s + 0.5 * dt_s, dt_s)
    sw = np.asarray(switches, dtype=float)
    if sw.size == 0:
        return grid
    near = np.abs(grid[:, None] - sw[None, :]).min(axis=1) <= 1e-9 * max(1.0, horizon_s)
    near[0] = near[-1] = False
    return np.unique(np.concatenate([grid[~near], sw]))


def sampled_adjacency(
    model: NetworkModel, trajectories: Sequence[Trajectory], dt_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """A network's adjacency along paths at gamma = t, sampled every ``dt_s`` up to the last
    arrival and at every clock switch of the network (:func:`model_switch_times`), so that
    sample and hold reproduces a schedule or loss pattern at its own switch times:
    (times (K,), adjacency (K, n, n))."""
    horizon = max(tr.duration for tr in trajectories)
    times = sample_times(horizon, dt_s, model_switch_times(model, horizon))
    positions = np.stack([tr.evaluate(times) for tr in trajectories], axis=1)
    return times, adjacency_series(model, times, positions)


def held_to_window(
    times: np.ndarray, adjacency: np.ndarray, window_s: float, dt_s: float = 0.02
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


@dataclass(frozen=True)
class ScheduleCertificates:
    """The QoS of a schedule and its three certificates (module docstring)."""

    qos: QoS
    paper: PaperBounds
    reduced: ReducedCertificate
    full: FullStateCertificate


def certify_schedule(
    schedule: LaplacianSchedule,
    a: float,
    b: float,
    window_s: float,
    progress: Callable[[str], None] = lambda text: None,
) -> ScheduleCertificates:
    """The QoS (17) and the paper's, the SDP (28) and the full-state certificates.

    Parameters
    ----------
    schedule : LaplacianSchedule
        The schedule certified.
    a, b : float
        Gains of the coordination law (20).
    window_s : float
        T of (17), s.
    progress : callable(str)
        Told which certificate is being computed.
    """
    from fleetsync.verify.paper_bounds import paper_bounds_for_schedule
    from fleetsync.verify.sdp_full import certify_full_state
    from fleetsync.verify.sdp_reduced import certify_reduced

    qos = schedule_qos(schedule, window_s)
    progress(f"the paper's bound over {schedule.num_intervals} network interval(s)")
    paper = paper_bounds_for_schedule(schedule, a, b, window_s, qos=qos)
    progress("SDP (28), the reduced certificate")
    reduced = certify_reduced(schedule, a, b)
    states = 2 * schedule.n - 1
    full = certify_full_state(
        schedule, a, b,
        progress=lambda text: progress(f"the full-state certificate ({states} states): {text}"),
    )  # fmt: skip
    return ScheduleCertificates(qos, paper, reduced, full)


@dataclass(frozen=True)
class Theorem1Inputs:
    """What (21) and Remark 6 need of a mission beside a certificate (SI).

    Attributes
    ----------
    limits : MissionLimits
        The vehicle and planning limits of (1), (6)-(7).
    a, b : float
        Gains of (20).
    laplacian_norm : float
        max_t ||L(t)|| of the schedule.
    g_alpha : float
        The gain of alpha.
    x_tc0_norm : float
        ||x_TC(0)||.
    rho : float or None
        The path-following bound (None: (21) and the separation cannot be decided).
    n : int
        Vehicles.
    v_dmax : float
        The largest planned speed v_d,max, m/s.
    planned_separation_m : float
        The certified minimum separation of the plan, m.
    offsets_move : bool
        Some desired offset o_i(t) is not 0: the plan's separation is not the flown geometry,
        so Remark 6 bounds no separation.
    """

    limits: MissionLimits
    a: float
    b: float
    laplacian_norm: float
    g_alpha: float
    x_tc0_norm: float
    rho: float | None
    n: int
    v_dmax: float
    planned_separation_m: float
    offsets_move: bool = False

    def admissible(self, kappa1: float, kappa2: float) -> AdmissibleError:
        """Bound (21) for a certificate's constants."""
        return admissible_error(
            kappa1, kappa2, self.limits, a=self.a, b=self.b, laplacian_norm=self.laplacian_norm,
            g_alpha=self.g_alpha, x_tc0_norm=self.x_tc0_norm, rho=self.rho,
        )  # fmt: skip

    def separation(self, kappa1: float, kappa2: float, rho: float) -> SeparationBound:
        """Remark 6 for a certificate's constants."""
        return guaranteed_separation(
            self.planned_separation_m, kappa1=kappa1, kappa2=kappa2, x_tc0_norm=self.x_tc0_norm,
            rho=rho, v_dmax=self.v_dmax, g_alpha=self.g_alpha,
        )  # fmt: skip


@dataclass(frozen=True)
class Source:
    """One certificate of (lambda, kappa1, kappa2) as a row of the comparison.

    ``name`` is the row's ("paper", "SDP (28)", "SDP full", "flown network"), ``prefix`` the
    prefix of its flat keys ("paper_", "sdp28_", "full_", "flown_").
    """

    name: str
    prefix: str
    valid: bool
    rate: float
    kappa1: float
    kappa2: float
    reason: str
    covers: str


def schedule_sources(certs: ScheduleCertificates) -> tuple[Source, Source, Source]:
    """The paper's, the SDP (28) and the full-state certificate as :class:`Source` rows."""
    paper, reduced, full = certs.paper, certs.reduced, certs.full
    return (
        Source("paper", "paper_", bool(paper.valid), paper.chain.lambda_tc, paper.chain.kappa1,
               paper.chain.kappa2, paper.reason, paper.covers),
        Source("SDP (28)", "sdp28_", bool(reduced.valid), reduced.chain.lambda_tc,
               reduced.chain.kappa1, reduced.chain.kappa2, reduced.reason, reduced.covers),
        Source("SDP full", "full_", bool(full.valid), full.rate, full.kappa1, full.kappa2,
               full.reason, full.covers),
    )  # fmt: skip


def family_source(family: FamilyCertificate) -> Source:
    """The certificate over the flown range network as a :class:`Source` row."""
    return Source("flown network", "flown_", bool(family.valid), family.rate, family.kappa1,
                  family.kappa2, family.reason, family.covers)  # fmt: skip


@dataclass(frozen=True)
class SourceRow:
    """A source held to (21) and Remark 6 (:func:`hold_to_theorem_1`).

    Attributes
    ----------
    source : Source
    covers_flown : bool
        The source covers the network that is flown.
    admissible : AdmissibleError or None
        (21) (None for an invalid certificate).
    restoring : RestoringLimits or None
        The planning limits that would restore (21), when it fails.
    separation : SeparationBound or None
        Remark 6 (None without rho, or when the desired offsets move).
    gamma_offset_s : float or None
        (21) as an initial gamma offset, bound / sqrt(n), s (None when (21) is not finite).
    feasibility : RangeFeasibility or None
        (6)-(7) checked directly (the reachable-set row, which has no (21)).
    """

    source: Source
    covers_flown: bool
    admissible: AdmissibleError | None = None
    restoring: RestoringLimits | None = None
    separation: SeparationBound | None = None
    gamma_offset_s: float | None = None
    feasibility: RangeFeasibility | None = None

    def record(self) -> dict[str, object]:
        """The row's flat keys (``prefix``-ed): (21), the restoring limits, Remark 6."""
        p = self.source.prefix
        out: dict[str, object] = {}
        if self.admissible is not None:
            out.update(self.admissible.to_dict(p))
        if self.restoring is not None:
            out[f"{p}restoring_v_dmax"] = json_num(self.restoring.v_dmax_max)
            out[f"{p}restoring_v_dmin"] = json_num(self.restoring.v_dmin_min)
            out[f"{p}restoring_a_dmax"] = json_num(self.restoring.a_dmax_max)
        if self.feasibility is not None:
            out.update(self.feasibility.to_dict(p))
        if self.separation is not None:
            out.update(self.separation.to_dict(p))
        return out


def hold_to_theorem_1(source: Source, inputs: Theorem1Inputs, *, covers_flown: bool) -> SourceRow:
    """(21) for the source's constants and, with rho, the guaranteed separation (Remark 6).

    Where (21) fails, the planning limits that would restore it
    (:func:`fleetsync.verify.feasibility.restoring_limits`) for max(||x_TC(0)||, rho).
    """
    if not source.valid:
        return SourceRow(source, covers_flown)
    adm = inputs.admissible(source.kappa1, source.kappa2)
    restoring = None
    if adm.meets is False:
        needed = max(inputs.x_tc0_norm, 0.0 if inputs.rho is None else inputs.rho)
        restoring = restoring_limits(adm, inputs.limits, needed, g_alpha=inputs.g_alpha)
    separation = None
    if inputs.rho is not None and not inputs.offsets_move:
        separation = inputs.separation(source.kappa1, source.kappa2, inputs.rho)
    offset = adm.bound / math.sqrt(inputs.n) if math.isfinite(adm.bound) else None
    return SourceRow(source, covers_flown, adm, restoring, separation, offset)


REACHABLE_SET = "reachable set"
"""The name of the reachable-set row (:func:`hold_reachable`)."""
REACHABLE_SET_FLOWN = "flown reachable set"
"""The name of the reachable-set row over the flown range network (:func:`flown_reachable`)."""
REACHABLE_ROWS = (REACHABLE_SET, REACHABLE_SET_FLOWN)
"""The rows that check (6)-(7) directly and have no (21)."""


def hold_reachable(
    timing: TimingBound,
    inputs: Theorem1Inputs,
    *,
    covers_flown: bool,
    name: str = REACHABLE_SET,
    prefix: str = "reach_",
) -> SourceRow:
    r"""The reachable set of the coordination dynamics as a row: (6)-(7) and the separation.

    (6)-(7) with its gamma_dot range and sup |gamma_ddot|
    (:func:`fleetsync.verify.feasibility.range_feasibility`) take the place of (21), and the
    separation is min over pairs of E - min(v_d,max,i, v_d,max,j) g_ij - sqrt(2) rho
    (:func:`fleetsync.verify.feasibility.reachable_separation`) with g_ij its pair gaps. The
    row has no (lambda, kappa1, kappa2): its Source carries NaN there.
    """
    source = Source(name, prefix, bool(timing.valid), math.nan, math.nan, math.nan,
                    timing.reason, timing.covers)  # fmt: skip
    if not timing.valid:
        return SourceRow(source, covers_flown)
    feasible = range_feasibility(inputs.limits, timing)
    separation = None
    if inputs.rho is not None and not inputs.offsets_move:
        separation = reachable_separation(
            timing, inputs.planned_separation_m, v_dmax=inputs.limits.v_dmax, rho=inputs.rho
        )
    return SourceRow(source, covers_flown, separation=separation, feasibility=feasible)


@dataclass(frozen=True)
class ValidatingChanges:
    """The smallest changes that would validate the invalid paper and SDP (28) certificates.

    Attributes
    ----------
    paper : bool
        The paper's row has changes (it is invalid with a finite mu > 0 and b_min).
    paper_mu_min : float
        The smallest QoS mu with a, b, T kept (inf: none <= 1).
    paper_a_range : (float, float) or None
        The a that validate it with b, mu, T kept.
    sdp28 : bool
        The SDP (28) row has a change (it is invalid but its P(t) is).
    sdp28_b_min : float
        The smallest b found (within 10 %), a kept (inf: none).
    """

    paper: bool = False
    paper_mu_min: float = math.inf
    paper_a_range: tuple[float, float] | None = None
    sdp28: bool = False
    sdp28_b_min: float = math.inf

    def record(self) -> dict[str, object]:
        """The flat keys ``paper_mu_min``, ``paper_a_min``, ``paper_a_max``, ``sdp28_b_min``."""
        out: dict[str, object] = {}
        if self.paper:
            out["paper_mu_min"] = json_num(self.paper_mu_min)
            if self.paper_a_range is not None:
                out["paper_a_min"], out["paper_a_max"] = self.paper_a_range
        if self.sdp28:
            out["sdp28_b_min"] = json_num(self.sdp28_b_min)
        return out


def validating_changes(
    certs: ScheduleCertificates, schedule: LaplacianSchedule, a: float, b: float, window_s: float
) -> ValidatingChanges:
    """For the paper and SDP (28) rows that are invalid: the smallest change that validates them.

    Paper: the smallest b (a, mu, T kept; :func:`fleetsync.verify.paper_bounds.min_gain_b`,
    in ``paper.b_min``), the smallest QoS mu (:func:`~fleetsync.verify.paper_bounds.min_qos_mu`)
    and the range of a (:func:`~fleetsync.verify.paper_bounds.valid_gains_a`). SDP (28): the
    smallest b, re-certifying (28) per candidate
    (:func:`fleetsync.verify.sdp_reduced.min_gain_b_reduced`, within 10 %).
    """
    from fleetsync.verify.paper_bounds import min_qos_mu, valid_gains_a
    from fleetsync.verify.sdp_reduced import min_gain_b_reduced

    paper, reduced = certs.paper, certs.reduced
    out = ValidatingChanges()
    if (
        not paper.valid
        and math.isfinite(paper.mu)
        and paper.mu > 1e-12
        and math.isfinite(paper.b_min)
    ):
        n = schedule.n
        out = ValidatingChanges(
            paper=True,
            paper_mu_min=min_qos_mu(a, b, n, window_s),
            paper_a_range=valid_gains_a(b, n, paper.mu, window_s),
        )
    if not reduced.valid and reduced.p_valid:
        b_min = min_gain_b_reduced(schedule, a, b, rel_tol=0.1, known_invalid=True)
        out = ValidatingChanges(out.paper, out.paper_mu_min, out.paper_a_range, True, b_min)
    return out


def flown_family(
    schedule: LaplacianSchedule,
    full: FullStateCertificate,
    trajectories: Sequence[Trajectory],
    *,
    offsets: ArrayLike,
    gamma0: ArrayLike,
    gamma_dot0: ArrayLike,
    range_m: float,
    inputs: Theorem1Inputs,
    sample_dt_s: float,
) -> FamilyCertificate:
    """The full-state certificate over every flown range network (:mod:`fleetsync.verify.family`).

    Parameters
    ----------
    schedule, full
        The nominal schedule and its (valid) full-state certificate.
    trajectories : sequence of Trajectory
        The flown references, in vehicle order.
    offsets : (S, n) array_like
        The desired offsets o_i of each offset segment, s.
    gamma0, gamma_dot0 : (n,) array_like
        gamma_i(0) and gamma_dot_i(0).
    range_m : float
        The communication range, m.
    inputs : Theorem1Inputs
        With rho given.
    sample_dt_s : float
        The sampling step of the positions, s.
    """
    from fleetsync.verify.family import RangeFleet, certify_range_family
    from fleetsync.verify.flown_timing import speed_bound

    if inputs.rho is None:
        raise ValueError("the flown range network needs a path-following bound rho")
    # the planned motion sampled for the family
    horizon = max(tr.duration for tr in trajectories)
    times = np.arange(0.0, horizon + 1.5 * sample_dt_s, sample_dt_s)  # a sample at or after t*
    positions = np.stack([tr.evaluate(times) for tr in trajectories], axis=1)
    offsets = np.asarray(offsets, dtype=float)
    gamma0, gamma_dot0 = np.asarray(gamma0, dtype=float), np.asarray(gamma_dot0, dtype=float)
    # |tau(t) - t| <= |tau(0)| + |m(0)|/b + (alpha drift), and each offset step moves tau
    drift = (
        abs(float(np.mean(gamma0 - offsets[0]))) + abs(float(np.mean(gamma_dot0)) - 1.0) / inputs.b
    )
    drift += float(np.abs(np.diff(offsets, axis=0).mean(axis=1)).sum())
    fleet = RangeFleet(
        positions, times, np.array([tr.duration for tr in trajectories]), range_m=float(range_m),
        v_dmax=inputs.v_dmax, rho_m=inputs.rho, offsets_s=np.abs(offsets).max(axis=0),
        speed_bound_mps=np.stack([speed_bound(tr, times) for tr in trajectories], axis=1),
    )  # fmt: skip
    return certify_range_family(
        schedule, full, inputs.a, inputs.b, fleet, g_alpha=inputs.g_alpha,
        x_tc0_norm=inputs.x_tc0_norm, drift_s=drift,
    )  # fmt: skip


def flown_reachable(
    trajectories: Sequence[Trajectory],
    *,
    offsets: ArrayLike,
    gamma0: ArrayLike,
    gamma_dot0: ArrayLike,
    range_m: float,
    inputs: Theorem1Inputs,
) -> FlownTiming:
    """The reachable set over every flown range network (:mod:`fleetsync.verify.flown_timing`).

    Parameters as :func:`flown_family` without its schedule (the row's nominal is the
    network of the central flight) and with constant offsets (their first segment); the
    inputs are ||alpha|| <= g_alpha rho.
    """
    from fleetsync.verify.flown_timing import range_paths, reachable_flown_timing

    if inputs.rho is None:
        raise ValueError("the flown range network needs a path-following bound rho")
    paths = range_paths(
        trajectories, range_m=range_m, rho_m=inputs.rho,
        offsets_s=np.asarray(offsets, dtype=float)[0],
    )  # fmt: skip
    return reachable_flown_timing(
        paths, inputs.a, inputs.b, gamma0, gamma_dot0, alpha_ball=inputs.g_alpha * inputs.rho
    )


@dataclass(frozen=True)
class LossyDraws:
    """Independent loss realisations of a lossy network, each certified (:func:`lossy_draws`).

    Attributes
    ----------
    draws : int
        Realisations tried.
    valid : int or None
        With a valid full-state certificate, of those computed (one is where the reachable
        set does not keep the clearance alone; None when ``best_case`` shows that none can
        meet (21), or ``ceiling_m`` that none can keep the clearance, so none was computed).
    certified : int
        Certified: some certificate of the realisation keeps the clearance.
    probability_lower : float
        One-sided Clopper-Pearson lower bound, at the confidence asked, on the probability
        that a realisation is certified (0 when none is); with all N certified,
        (1 - confidence)^(1/N).
    min_rate_per_s : float or None
        The smallest rate among the valid certificates, 1/s.
    best_case : AdmissibleError
        (21) at kappa = 1 with no links, the most any realisation's full-state certificate
        can reach.
    min_guaranteed_m : float or None
        The smallest guaranteed separation over the realisations, m (None when one has none).
    reachable_only : int
        Realisations held by the reachable set alone (no full-state certificate computed).
    ceiling_m : float or None
        The plan's separation less the following loss sqrt(2) rho, m: the most any
        certificate of any realisation guarantees (None without rho). Below the clearance,
        only the reachable set was computed (``valid`` is None).
    """

    draws: int
    valid: int | None
    certified: int
    probability_lower: float
    min_rate_per_s: float | None
    best_case: AdmissibleError
    min_guaranteed_m: float | None = None
    reachable_only: int = 0
    ceiling_m: float | None = None


#: cell width (s) of the first reachable set of each loss draw (:func:`lossy_draws`)
DRAW_CELL_S = 0.1


def lossy_draws(
    schedule_of: Callable[[int], LaplacianSchedule],
    seeds: Sequence[int],
    inputs: Theorem1Inputs,
    clearance_m: float,
    *,
    initial: tuple[ArrayLike, ArrayLike],
    confidence: float = 0.95,
    workers: int = 1,
    note: Callable[[str], None] = lambda text: None,
) -> LossyDraws:
    """How likely a flight's own loss realisation is certified (a lossy network's coverage).

    Each realisation (``schedule_of(seed)``, one per seed) is certified by the reachable set
    of its coordination dynamics from the ``initial`` state
    (:func:`fleetsync.verify.timing.reachable_timing`, (6)-(7) directly; on cells of
    :data:`DRAW_CELL_S` first, and on the default cells where those do not keep
    ``clearance_m``) and, unless that
    already keeps ``clearance_m`` or (21) fails at kappa = 1 with no links (a bound no
    full-state certificate can beat), by the Lyapunov engine (fast, sound, at most as tight
    as the default; its rate searched to 1 %, a third fewer bisection steps than the table's
    0.1 %) held to (21). Its guaranteed separation is the larger of the two that hold, and it
    is certified when that reaches ``clearance_m``. With k of N certified,
    ``probability_lower`` is the one-sided Clopper-Pearson lower bound, at ``confidence``,
    on the probability that a realisation is.

    Parameters
    ----------
    schedule_of : callable(int) -> LaplacianSchedule
        The schedule of the realisation drawn with a seed (called from ``workers`` threads).
    seeds : sequence of int
        One per realisation.
    inputs : Theorem1Inputs
        The mission's (21) and Remark 6 inputs.
    clearance_m : float
        E: a realisation is certified when its guaranteed separation reaches it.
    initial : (ndarray, ndarray)
        gamma(0) - o and gamma_dot(0), shape (n,) each: the reachable set's initial state.
    confidence : float
        1 - beta of ``probability_lower``; with all N certified it is (1 - confidence)^(1/N).
    workers : int
        Threads that certify realisations at once (the results do not depend on it).
    note : callable(str)
        Told how far the draws are.
    """
    from scipy.stats import beta

    from fleetsync.verify.sdp_full import certify_full_state
    from fleetsync.verify.timing import ReachOptions, reachable_timing

    total = len(seeds)
    # Every certificate has kappa = kappa1 + g_alpha kappa2 >= 1 and (21) shrinks as kappa and
    # ||L|| grow: if it fails at kappa = 1 with no links, it fails for every realisation.
    best_case = admissible_error(
        1.0, 0.0, inputs.limits, a=inputs.a, b=inputs.b, laplacian_norm=0.0,
        g_alpha=inputs.g_alpha, x_tc0_norm=inputs.x_tc0_norm, rho=inputs.rho,
    )  # fmt: skip
    full_can_meet = inputs.rho is None or best_case.meets is not False
    # Remark 6 with no timing loss: what any certificate of any realisation keeps at most.
    # Below E (the safety chain's plan at E + 0 m) no draw can be certified, and each one's
    # guarantee (the margin the chain needs) comes from the reachable set alone.
    ceiling = None if inputs.rho is None else inputs.separation(0.0, 0.0, inputs.rho).guaranteed_m
    hopeless = ceiling is not None and ceiling < clearance_m
    full_can_meet = full_can_meet and not hopeless

    def reachable(schedule: LaplacianSchedule, own: Theorem1Inputs) -> float | None:
        if own.rho is None or own.offsets_move:
            return None
        kept = None
        # cells of DRAW_CELL_S first: a few times cheaper and within a millimetre of the
        # default cells' guarantee on lab6 (0.3726 against 0.3734 m); a draw they leave
        # below E gets the default cells too, where they could reach it, and the larger
        # guarantee counts (both are sound)
        cells = [ReachOptions(cell_s=DRAW_CELL_S)] + ([] if hopeless else [ReachOptions()])
        for options in cells:
            timing = reachable_timing(schedule, own.a, own.b, initial[0], initial[1],
                                      alpha_ball=own.g_alpha * own.rho, options=options)  # fmt: skip
            row = hold_reachable(timing, own, covers_flown=True)
            if row.feasibility is not None and row.feasibility.meets and row.separation is not None:
                got = float(row.separation.guaranteed_m)
                kept = got if kept is None else max(kept, got)
            if kept is not None and kept >= clearance_m:
                break
        return kept

    def one(k: int, seed: int) -> tuple[float | None, float | None, bool]:
        """(certified rate or None, guaranteed separation or None, full-state certificate
        computed) of realisation k."""
        schedule = schedule_of(seed)
        head = f"loss realisation {k + 1} of {total}"
        own = replace(inputs, laplacian_norm=laplacian_norm_max(schedule))
        kept = [reachable(schedule, own)]
        if not full_can_meet or (kept[0] is not None and kept[0] >= clearance_m):
            # the reachable set alone certifies it, or no full-state certificate could
            return None, kept[0], False
        cert = certify_full_state(
            schedule, inputs.a, inputs.b, engine="lyapunov", envelope=(), rate_tol=1e-2,
            progress=lambda text: note(f"{head}: {text}"),
        )  # fmt: skip
        if cert.valid and own.rho is not None and own.admissible(cert.kappa1, cert.kappa2).meets:
            kept.append(own.separation(cert.kappa1, cert.kappa2, own.rho).guaranteed_m)
        held = [g for g in kept if g is not None]
        return (cert.rate if cert.valid else None), (max(held) if held else None), True

    # The draws are independent and their LAPACK work releases the GIL: on two cores two
    # threads take 0.63 of the time at 36 vehicles and 100 intervals, 0.83 at 293 (the
    # batched SVDs then contend for memory), with the same numbers.
    pool = ThreadPoolExecutor(max_workers=max(1, workers))
    try:
        futures = [pool.submit(one, k, int(seed)) for k, seed in enumerate(seeds)]
        results: list[tuple[float | None, float | None, bool]] = []
        for k, future in enumerate(futures):
            results.append(future.result())
            done = sum(g is not None and g >= clearance_m for _, g, _ in results)
            note(f"loss realisation {k + 1} of {total} done ({done} certified so far)")
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    rates = [rate for rate, _, _ in results if rate is not None]
    kept = [g for _, g, _ in results]
    certified = sum(g is not None and g >= clearance_m for g in kept)
    lower = (
        float(beta.ppf(1.0 - confidence, certified, total - certified + 1)) if certified else 0.0
    )
    held = [g for g in kept if g is not None]
    worst = min(held) if held and len(held) == len(kept) else None  # None: one keeps none
    return LossyDraws(total, len(rates) if full_can_meet else None, certified, lower,
                      min(rates) if rates else None, best_case, worst,
                      sum(not full for _, _, full in results), ceiling)  # fmt: skip
