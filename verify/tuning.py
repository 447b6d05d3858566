r"""Gain tuning: search a, b (and delta) for the best certified coordination of a mission.

Objectives (for a fixed network schedule), each scored with the certificate of the default
engine (:func:`fleetsync.verify.sdp_full.certify_full_state`, ``engine="auto"``), the one the mission
is certified with, so a tuned value is a value the user gets:

- ``"admissible_error"``: maximise bound (21) (:func:`fleetsync.verify.feasibility.admissible_error`),
  the largest max(||x_TC(0)||, rho) for which (6)-(7) are guaranteed;
- ``"separation"``: maximise the guaranteed separation of Remark 6
  (:func:`fleetsync.verify.feasibility.guaranteed_separation`) for the mission's ||x_TC(0)||, rho,
  among the gains that meet (21), which the guarantee needs; while none does, the search
  ranks gains by how close they come to meeting it;
- ``"rate"``: maximise the certified rate lambda subject to (6)-(7) being guaranteed for the
  mission, i.e. max(||x_TC(0)||, rho) <= bound (21) (or bound (21) > 0 if not given).

delta enters only through g_alpha = v_max/(v_max + delta) (:func:`fleetsync.verify.feasibility.alpha_gain`),
so the certificate is computed once per (a, b) and every allowed delta is scored on it.

Search (deterministic): the mission's own gains, then a 3 x 3 logarithmic grid over the
box, then a pattern search from the best point (steps x2 in log a and log b, halved when no
neighbour improves) until the step is below 10 % or the time budget is spent. The result is
never worse than the mission's own gains, which are always evaluated first.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Literal

import numpy as np

from fleetsync.verify.certificate import FullStateCertificate, LaplacianSchedule, TuningResult
from fleetsync.verify.feasibility import (
    MissionLimits,
    admissible_error,
    alpha_gain,
    guaranteed_separation,
)
from fleetsync.verify.sdp_full import Engine, certify_full_state

__all__ = ["TuningOptions", "tune_gains"]

Objective = Literal["admissible_error", "separation", "rate"]

if TYPE_CHECKING:
    from typing_extensions import TypedDict, Unpack

    class _TuningOverrides(TypedDict, total=False):
        """The fields of :class:`TuningOptions` that :func:`tune_gains` takes as keywords."""

        objective: Objective
        a_range: tuple[float, float]
        b_range: tuple[float, float]
        deltas: tuple[float, ...]
        kappa1_max: float
        engine: Engine
        time_budget_s: float


# a candidate that fails (21) ranks below every one that meets it (objective "separation")
_FAILS_21 = -1e12


def _score(
    cert: FullStateCertificate,
    objective: Objective,
    limits: MissionLimits,
    a: float,
    b: float,
    lnorm: float,
    g_alpha: float,
    x_tc0_norm: float | None,
    rho: float | None,
    separation: tuple[float, float] | None,
) -> tuple[float, float]:
    """(rank, value): the search maximises the rank; ``value`` is the objective reported.

    For "separation" the value is Remark 6's bound, which Theorem 1 guarantees only where
    (21) holds: a candidate that fails (21) ranks at ``_FAILS_21`` plus its shortfall
    bound (21) - max(||x_TC(0)||, rho), so the search climbs toward (21) first and never
    prefers a larger separation that nothing guarantees.
    """
    if not cert.valid:
        return -math.inf, math.nan
    adm = admissible_error(
        cert.kappa1, cert.kappa2, limits, a=a, b=b, laplacian_norm=lnorm, g_alpha=g_alpha,
        x_tc0_norm=x_tc0_norm, rho=rho,
    )  # fmt: skip
    if objective == "separation":
        assert separation is not None and x_tc0_norm is not None and rho is not None
        planned, v_dmax = separation
        value = guaranteed_separation(
            planned, kappa1=cert.kappa1, kappa2=cert.kappa2, x_tc0_norm=x_tc0_norm, rho=rho,
            v_dmax=v_dmax, g_alpha=g_alpha,
        ).guaranteed_m  # fmt: skip
        if adm.meets is False:
            return _FAILS_21 + (adm.bound - max(x_tc0_norm, rho)), value
        return value, value
    if objective == "admissible_error":
        return adm.bound, adm.bound
    ok = adm.meets if adm.meets is not None else adm.bound > 0
    return (cert.rate, cert.rate) if ok else (-math.inf, math.nan)


@dataclass(frozen=True)
class TuningOptions:
    r"""What :func:`tune_gains` optimises and where it searches (one argument check).

    Attributes
    ----------
    objective : {"admissible_error", "separation", "rate"}
        The objective (module docstring).
    a_range, b_range : (float, float)
        Search box (log scale), 0 < lo < hi; the pattern search stays inside it.
    deltas : tuple of float
        delta values allowed (m/s), > 0 (any sequence is stored as a tuple of floats).
    kappa1_max : float
        Cap of the certificates' bisection.
    engine : str
        Engine of every certificate (default: the mission's, "auto").
    time_budget_s : float
        No new candidate is certified after this (s); the grid is always completed.
    """

    objective: Objective = "admissible_error"
    a_range: tuple[float, float] = (0.2, 5.0)
    b_range: tuple[float, float] = (0.5, 20.0)
    deltas: tuple[float, ...] = (3.0,)
    kappa1_max: float = 10.0
    engine: Engine = "auto"
    time_budget_s: float = 12.0

    def __post_init__(self) -> None:
        if self.objective not in ("admissible_error", "separation", "rate"):
            raise ValueError(
                f"objective must be admissible_error, separation or rate, got {self.objective!r}"
            )
        for name, (lo, hi) in (("a_range", self.a_range), ("b_range", self.b_range)):
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
                raise ValueError(f"{name} must satisfy 0 < lo < hi, got {(lo, hi)}")
        deltas = [float(d) for d in self.deltas]
        if not deltas or any(not (math.isfinite(d) and d > 0) for d in deltas):
            raise ValueError(f"deltas must be a non-empty list of values > 0 (m/s), got {deltas}")
        object.__setattr__(self, "deltas", tuple(deltas))


class _Search:
    """The candidates certified so far, each scored once: the search's memory."""

    def __init__(
        self,
        schedule: LaplacianSchedule,
        limits: MissionLimits,
        opts: TuningOptions,
        mission: tuple[float | None, float | None, tuple[float, float] | None],
        progress: Callable[[int, int], None] | None,
    ) -> None:
        self.schedule, self.limits, self.opts, self.progress = schedule, limits, opts, progress
        self.x_tc0_norm, self.rho, self.separation = mission
        self.lnorm = schedule.laplacian_norm
        v_top = float(limits.v_max.max())
        self.g_alphas = {d: alpha_gain(v_top, d) for d in opts.deltas}
        self.history: list[tuple[float, float, float, float]] = []
        self.certs: dict[tuple[float, float], FullStateCertificate] = {}
        self.scores: dict[tuple[float, float], tuple[float, float]] = {}
        self.values: dict[tuple[float, float], float] = {}
        self.expected = 1 + 9 + 8

    def evaluate(self, a: float, b: float) -> tuple[float, float]:
        """(rank, delta) of the best delta at (a, b); the reported value goes to history."""
        key = _key(a, b)
        if key in self.scores:
            return self.scores[key]
        opts = self.opts
        cert = certify_full_state(
            self.schedule, a, b, engine=opts.engine, kappa1_max=opts.kappa1_max, rate_tol=1e-2
        )
        self.certs[key] = cert
        best_rank, best_val, best_delta = -math.inf, math.nan, max(opts.deltas)
        for d in sorted(opts.deltas, reverse=True):  # ties go to the larger delta (smaller g_alpha)
            rank, val = _score(
                cert, opts.objective, self.limits, a, b, self.lnorm, self.g_alphas[d],
                self.x_tc0_norm, self.rho, self.separation,
            )  # fmt: skip
            if rank > best_rank:
                best_rank, best_val, best_delta = rank, val, d
        self.history.append((a, b, best_delta, best_val if math.isfinite(best_val) else math.nan))
        self.scores[key] = (best_rank, best_delta)
        self.values[key] = best_val
        if self.progress is not None:
            self.expected = max(self.expected, len(self.history) + 4)
            self.progress(len(self.history), self.expected)
        return self.scores[key]


def _key(a: float, b: float) -> tuple[float, float]:
    return (round(a, 12), round(b, 12))


def tune_gains(
    schedule: LaplacianSchedule,
    limits: MissionLimits,
    options: TuningOptions | None = None,
    *,
    start: tuple[float, float] | None = None,
    x_tc0_norm: float | None = None,
    rho: float | None = None,
    planned_separation_m: float | None = None,
    v_dmax: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    **overrides: Unpack[_TuningOverrides],
) -> TuningResult:
    r"""Search gains (a, b, delta) for the best certified coordination (module docstring).

    Parameters
    ----------
    schedule : LaplacianSchedule
        The network the certificates must cover.
    limits : MissionLimits
        Vehicle and planned limits for (21).
    options : TuningOptions, optional
        Objective, search box, deltas, engine and time budget (default: ``TuningOptions()``).
    start : (float, float), optional
        The mission's own (a, b), evaluated first: the result is never worse.
    x_tc0_norm, rho : float, optional
        The mission's ||x_TC(0)|| and path-following bound (``"separation"`` needs both).
    planned_separation_m, v_dmax : float, optional
        The plan's certified separation (m) and largest planned speed (m/s), for
        ``"separation"``.
    progress : callable, optional
        progress(done, total) after each candidate (total is an estimate, >= done).
    **overrides
        Fields of :class:`TuningOptions` (``objective="separation"``, ``deltas=(1.0, 3.0)``,
        ...) that replace those of ``options``; an unknown name is a TypeError.

    Returns
    -------
    TuningResult
        With ``value = -inf`` and an invalid certificate if no candidate was certified.
    """
    t0 = time.perf_counter()
    opts = replace(options or TuningOptions(), **overrides)
    separation = None
    if opts.objective == "separation":
        if None in (x_tc0_norm, rho, planned_separation_m, v_dmax):
            raise ValueError(
                "objective 'separation' needs x_tc0_norm, rho, planned_separation_m and v_dmax"
            )
        assert planned_separation_m is not None and v_dmax is not None
        separation = (planned_separation_m, v_dmax)
    search = _Search(schedule, limits, opts, (x_tc0_norm, rho, separation), progress)
    best = (-math.inf, 0.0, 0.0, opts.deltas[0])
    if start is not None:
        val, d = search.evaluate(*start)
        best = (val, float(start[0]), float(start[1]), d)
    for a in np.geomspace(*opts.a_range, 3):
        for b in np.geomspace(*opts.b_range, 3):
            val, d = search.evaluate(float(a), float(b))
            if val > best[0]:
                best = (val, float(a), float(b), d)
    best = _pattern_search(search, best, t0)
    return _result(search, best)


def _pattern_search(
    search: _Search, best: tuple[float, float, float, float], t0: float
) -> tuple[float, float, float, float]:
    """From the best (rank, a, b, delta): steps x2 in log a and log b, the first neighbour
    that improves taken, the step halved (in log) when none does, until it is below 10 % or
    the time budget (since ``t0``) is spent."""
    opts = search.opts
    step = 2.0
    while step > 1.1 and time.perf_counter() - t0 < opts.time_budget_s and math.isfinite(best[0]):
        improved = False
        for fa, fb in ((step, 1.0), (1.0 / step, 1.0), (1.0, step), (1.0, 1.0 / step)):
            if time.perf_counter() - t0 >= opts.time_budget_s:
                break
            a = float(np.clip(best[1] * fa, *opts.a_range))
            b = float(np.clip(best[2] * fb, *opts.b_range))
            val, d = search.evaluate(a, b)
            if val > best[0]:
                best, improved = (val, a, b, d), True
                break
        if not improved:
            step = math.sqrt(step)
    return best


def _result(search: _Search, best: tuple[float, float, float, float]) -> TuningResult:
    """The tuning result at the best candidate (the first one if none was certified)."""
    opts, history = search.opts, search.history
    rank, a_best, b_best, d_best = best
    if not math.isfinite(rank):  # nothing certified: report the first candidate
        a_best, b_best = history[0][0], history[0][1]
    value = search.values[_key(a_best, b_best)] if math.isfinite(rank) else -math.inf
    final = search.certs[_key(a_best, b_best)]
    adm = admissible_error(
        final.kappa1 if final.valid else math.nan,
        final.kappa2 if final.valid else math.nan,
        search.limits, a=a_best, b=b_best, laplacian_norm=search.lnorm,
        g_alpha=search.g_alphas[d_best], x_tc0_norm=search.x_tc0_norm, rho=search.rho,
    )  # fmt: skip
    if search.progress is not None:
        search.progress(len(history), len(history))
    edges = [
        f"{name} = {val:.4g} at the {end} end of its range {rng}"
        for name, val, rng in (("a", a_best, opts.a_range), ("b", b_best, opts.b_range))
        for end, bound in (("lower", rng[0]), ("upper", rng[1]))
        if math.isclose(val, bound, rel_tol=1e-9)
    ]
    if len(opts.deltas) > 1 and d_best == max(opts.deltas):
        edges.append(f"delta = {d_best:.4g} m/s, the largest tried")
    return TuningResult(
        a=a_best,
        b=b_best,
        delta=d_best,
        objective=opts.objective,
        value=value,
        certificate=final,
        admissible=adm,
        evaluated=len(history),
        history=np.asarray(history, dtype=float).reshape(-1, 4),
        at_edge=tuple(edges),
    )
