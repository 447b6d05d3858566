r"""Gain tuning: search a, b (and delta) for the best certified coordination.

Objectives (for a fixed network schedule):

- ``"admissible_error"``: maximise bound (21) (:func:`verify.feasibility.admissible_error`)
  with the full-state certificate's kappa1, kappa2: the largest max(||x_TC(0)||, rho) for which
  (6)-(7) are guaranteed;
- ``"rate"``: maximise the certified rate lambda subject to (6)-(7) being guaranteed for the
  mission, i.e. max(||x_TC(0)||, rho) <= bound (21) (or bound (21) > 0 if the mission's
  ||x_TC(0)|| and rho are not given).

delta enters only through g_alpha = v_max/(v_max + delta) (:func:`verify.feasibility.alpha_gain`),
which shrinks kappa2's share; every bound improves as delta grows, so delta is searched over
the values the user allows (the paper asks delta > v_max - v_min).

The search is a logarithmic grid over (a, b) evaluated with the cheap transition-matrix
certificate, refined once around the best point; the winner is certified again with the
requested engine. Deterministic: no random choices.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np

from verify.certificate import FullStateCertificate, LaplacianSchedule, TuningResult
from verify.feasibility import MissionLimits, admissible_error, alpha_gain
from verify.sdp_full import Engine, certify_full_state

__all__ = ["tune_gains"]

Objective = Literal["admissible_error", "rate"]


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
) -> float:
    if not cert.valid:
        return -math.inf
    adm = admissible_error(
        cert.kappa1, cert.kappa2, limits, a=a, b=b, laplacian_norm=lnorm, g_alpha=g_alpha,
        x_tc0_norm=x_tc0_norm, rho=rho,
    )  # fmt: skip
    if objective == "admissible_error":
        return adm.bound
    ok = adm.meets if adm.meets is not None else adm.bound > 0
    return cert.rate if ok else -math.inf


def tune_gains(
    schedule: LaplacianSchedule,
    limits: MissionLimits,
    *,
    objective: Objective = "admissible_error",
    a_range: tuple[float, float] = (0.2, 5.0),
    b_range: tuple[float, float] = (0.5, 20.0),
    deltas: Sequence[float] = (3.0,),
    grid: int = 5,
    x_tc0_norm: float | None = None,
    rho: float | None = None,
    kappa1_max: float = 10.0,
    engine: Engine = "auto",
) -> TuningResult:
    r"""Search gains (a, b, delta) for the best certified coordination (module docstring).

    Parameters
    ----------
    schedule : LaplacianSchedule
        The network the certificates must cover.
    limits : MissionLimits
        Vehicle and planned limits for (21).
    objective : {"admissible_error", "rate"}
    a_range, b_range : (float, float)
        Search intervals (log scale), 0 < lo < hi.
    deltas : sequence of float
        delta values allowed (m/s), > 0.
    grid : int
        Points per axis of the coarse grid (>= 2); the refinement uses 3 x 3 more.
    x_tc0_norm, rho : float, optional
        The mission's ||x_TC(0)|| and path-following bound (needed for ``"rate"`` to mean
        "guaranteed for this mission").
    kappa1_max : float
        Cap of the certificates' bisection.
    engine : str
        Engine of the final certificate (the search itself uses "lyapunov").

    Returns
    -------
    TuningResult
        With ``value = -inf`` and an invalid certificate if no candidate was certified.
    """
    if objective not in ("admissible_error", "rate"):
        raise ValueError(f"objective must be 'admissible_error' or 'rate', got {objective!r}")
    for name, (lo, hi) in (("a_range", a_range), ("b_range", b_range)):
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"{name} must satisfy 0 < lo < hi, got {(lo, hi)}")
    if int(grid) != grid or grid < 2:
        raise ValueError(f"grid must be an integer >= 2, got {grid}")
    deltas = [float(d) for d in deltas]
    if not deltas or any(not (math.isfinite(d) and d > 0) for d in deltas):
        raise ValueError(f"deltas must be a non-empty list of values > 0 (m/s), got {deltas}")
    lnorm = schedule.laplacian_norm
    v_top = float(limits.v_max.max())
    g_alphas = {d: alpha_gain(v_top, d) for d in deltas}
    history: list[tuple[float, float, float, float]] = []
    cache: dict[tuple[float, float], FullStateCertificate] = {}

    def certify(a: float, b: float, eng: Engine) -> FullStateCertificate:
        key = (round(a, 12), round(b, 12))
        if eng == "lyapunov" and key in cache:
            return cache[key]
        cert = certify_full_state(schedule, a, b, engine=eng, kappa1_max=kappa1_max, rate_tol=1e-2)
        if eng == "lyapunov":
            cache[key] = cert
        return cert

    def evaluate(a: float, b: float) -> tuple[float, float]:
        cert = certify(a, b, "lyapunov")
        best_val, best_delta = -math.inf, max(deltas)
        for d in sorted(deltas, reverse=True):  # ties go to the larger delta (smaller g_alpha)
            val = _score(cert, objective, limits, a, b, lnorm, g_alphas[d], x_tc0_norm, rho)
            if val > best_val:
                best_val, best_delta = val, d
        history.append((a, b, best_delta, best_val if math.isfinite(best_val) else math.nan))
        return best_val, best_delta

    a_grid = np.geomspace(*a_range, grid)
    b_grid = np.geomspace(*b_range, grid)
    best = (-math.inf, float(a_grid[0]), float(b_grid[0]), deltas[0])
    for a in a_grid:
        for b in b_grid:
            val, d = evaluate(float(a), float(b))
            if val > best[0]:
                best = (val, float(a), float(b), d)
    # one refinement: 3 x 3 around the best, half a coarse step apart (log scale)
    sa = (math.log(a_range[1]) - math.log(a_range[0])) / (grid - 1) / 2.0
    sb = (math.log(b_range[1]) - math.log(b_range[0])) / (grid - 1) / 2.0
    a0, b0 = best[1], best[2]
    for da in (-1, 0, 1):
        for db in (-1, 0, 1):
            if da == 0 and db == 0:
                continue
            a = float(np.clip(a0 * math.exp(da * sa), *a_range))
            b = float(np.clip(b0 * math.exp(db * sb), *b_range))
            val, d = evaluate(a, b)
            if val > best[0]:
                best = (val, a, b, d)
    _, a_best, b_best, d_best = best
    final = certify(a_best, b_best, engine)
    g_alpha = g_alphas[d_best]
    value = _score(final, objective, limits, a_best, b_best, lnorm, g_alpha, x_tc0_norm, rho)
    adm = admissible_error(
        final.kappa1 if final.valid else math.nan,
        final.kappa2 if final.valid else math.nan,
        limits, a=a_best, b=b_best, laplacian_norm=lnorm, g_alpha=g_alpha,
        x_tc0_norm=x_tc0_norm, rho=rho,
    )  # fmt: skip
    return TuningResult(
        a=a_best,
        b=b_best,
        delta=d_best,
        objective=objective,
        value=value,
        certificate=final,
        admissible=adm,
        evaluated=len(history),
        history=np.asarray(history, dtype=float).reshape(-1, 4),
    )
