r"""Bound (21) (as corrected in docs/errata.md) and the guaranteed separation of Remark 6.

With m = max(||x_TC(0)||, rho), a certificate ||x_TC(t)|| <= kappa1 ||x_TC(0)|| e^{-lambda t} +
kappa2 sup ||alpha|| and ||alpha|| <= g_alpha ||x_PF|| <= g_alpha rho
(g_alpha = v/(v + delta) < 1, :func:`alpha_gain`, or 1) give, with kappa = kappa1 + g_alpha kappa2,

.. math::
    |\dot\gamma_i - 1| \le \kappa m, \qquad
    |\ddot\gamma_i| \le G \kappa m + g_\alpha m, \qquad G = \sqrt{b^2 + (a \|L\|_{\max})^2},

(gamma_ddot = -b z - a L Q^T xi - alpha), so (6)-(7) hold when

.. math::
    m \le \min\Big( \frac{\min(1 - v_{\min}/v_{d,\min},\ v_{\max}/v_{d,\max} - 1)}{\kappa},\
    \frac{\sqrt{a_{\max}/a_{d,\max}} - 1}{\kappa},\
    \max\{m : v_{d,\max}(G\kappa + g_\alpha) m + a_{d,\max}(1 + \kappa m)^2 \le a_{\max}\} \Big).

Remark 6 made quantitative: |gamma_i - gamma_j| <= sqrt(2) ||xi||, and a planned pair at least
E apart at equal times loses at most v_d,max |gamma_i - gamma_j| to timing and
||e_x,i|| + ||e_x,j|| <= sqrt(2) ||x_PF|| to following, so

.. math::
    \|x_i - x_j\| \ge E - \sqrt2\, v_{d,\max} \sup\|\xi\| - \sqrt2 \rho, \qquad
    \sup\|\xi\| \le \kappa_1 \|x_{TC}(0)\| + \kappa_2 g_\alpha \rho .

From the reachable set of the coordination dynamics (:mod:`fleetsync.verify.timing`), the
same two facts per pair and per vehicle, without kappa1, kappa2 or sqrt(2) ||xi||
(:func:`reachable_separation`, :func:`range_feasibility`): with g_ij = sup_t |gamma_i -
gamma_j| and any tau between gamma_i and gamma_j, ||p_i(gamma_i) - p_j(gamma_j)|| >=
||p_i(tau) - p_j(tau)|| - v_d,max,i |gamma_i - tau| - v_d,max,j |tau - gamma_j|; tau at the
end of the slower vehicle gives

.. math::
    \|x_i - x_j\| \ge E_{ij} - \min(v_{d,\max,i}, v_{d,\max,j})\, g_{ij} - \sqrt2 \rho,

and (6)-(7) (ERRATA form) hold when, per vehicle, v_d,min,i gamma_dot_min,i >= v_min,i,
v_d,max,i gamma_dot_max,i <= v_max,i and a_d,max,i gamma_dot_max,i^2 + v_d,max,i
sup |gamma_ddot_i| <= a_max,i (commanded motion xddot_d = x'' gamma_dot^2 + x' gamma_ddot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fleetsync.coordination.graphs import q_matrix
from fleetsync.verify.certificate import AdmissibleError, SeparationBound

if TYPE_CHECKING:  # verify.timing pulls scipy.linalg, which a reused run never needs
    from fleetsync.verify.timing import TimingBound

__all__ = [
    "MissionLimits",
    "RangeFeasibility",
    "RestoringLimits",
    "admissible_error",
    "alpha_gain",
    "coordination_gain_bound",
    "guaranteed_separation",
    "range_feasibility",
    "reachable_separation",
    "required_clearance",
    "restoring_limits",
    "x_tc_norm",
]

FloatArray = NDArray[np.float64]


def _vec(name: str, value: ArrayLike, n: int | None, allow_zero: bool = False) -> FloatArray:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1 or (n is not None and arr.size not in (1, n)):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0) or (not allow_zero and np.any(arr == 0)):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound} (SI units), got {arr}")
    return arr


@dataclass(frozen=True, eq=False)
class MissionLimits:
    r"""Vehicle limits and the desired (planning) limits of (1) and (6)-(7), per vehicle or shared.

    Attributes
    ----------
    v_min, v_max : ndarray, shape (n,) or (1,)
        Vehicle speed limits (m/s).
    a_max : ndarray
        Vehicle acceleration limit (m/s^2).
    v_dmin, v_dmax, a_dmax : ndarray
        Planned (desired) limits v_d,min, v_d,max, a_d,max of (1a)-(1b).
    """

    v_min: FloatArray
    v_max: FloatArray
    a_max: FloatArray
    v_dmin: FloatArray
    v_dmax: FloatArray
    a_dmax: FloatArray

    def __post_init__(self) -> None:
        sizes = {np.atleast_1d(np.asarray(getattr(self, k))).size for k in self._names()}
        n = max(sizes)
        for k in self._names():
            # (1a) allows a vehicle that can hover, 0 <= v_min, and a hover mission plans
            # v_min = v_d,min = 0 (a plan that may stop)
            zero_ok = k in ("v_min", "v_dmin")
            object.__setattr__(self, k, _vec(k, getattr(self, k), n, allow_zero=zero_ok))
        if np.any((self.v_dmin == 0) & (self.v_min > 0)):
            raise ValueError("v_dmin = 0 (a plan that may stop) needs v_min = 0 (1a)")

    @staticmethod
    def _names() -> tuple[str, ...]:
        return ("v_min", "v_max", "a_max", "v_dmin", "v_dmax", "a_dmax")


def x_tc_norm(gamma0: ArrayLike, gamma_dot0: ArrayLike, offsets0: ArrayLike | None = None) -> float:
    r"""||x_TC(0)|| = ||[Q (gamma(0) - o(0)); gamma_dot(0) - 1]|| (18)-(19).

    Parameters
    ----------
    gamma0, gamma_dot0 : array_like, shape (n,)
        Initial coordination states (s) and rates (-).
    offsets0 : array_like, shape (n,), optional
        Desired offsets o(0) (gamma_i - gamma_j -> o_i - o_j); zero if omitted.
    """
    g = np.asarray(gamma0, dtype=float)
    gd = np.asarray(gamma_dot0, dtype=float)
    if g.ndim != 1 or g.size < 2 or gd.shape != g.shape:
        raise ValueError(
            f"gamma0 and gamma_dot0 must have the same shape (n,), n >= 2, got {g.shape}, {gd.shape}"
        )
    o = np.zeros_like(g) if offsets0 is None else np.asarray(offsets0, dtype=float)
    if o.shape != g.shape:
        raise ValueError(f"offsets0 must have shape {g.shape}, got {o.shape}")
    if not (np.all(np.isfinite(g)) and np.all(np.isfinite(gd)) and np.all(np.isfinite(o))):
        raise ValueError("gamma0, gamma_dot0 and offsets0 must be finite")
    xi = q_matrix(g.size) @ (g - o)
    return float(math.sqrt(xi @ xi + (gd - 1.0) @ (gd - 1.0)))


def alpha_gain(v_max: float, delta: float) -> float:
    r"""g_alpha = v_max / (v_max + delta): |alpha_i| <= g_alpha ||e_x,i|| when ||xdot_d,i|| <= v_max."""
    if not (math.isfinite(v_max) and v_max > 0):
        raise ValueError(f"v_max must be finite and > 0 (m/s), got {v_max}")
    if not (math.isfinite(delta) and delta > 0):
        raise ValueError(f"delta must be finite and > 0 (m/s), got {delta}")
    return v_max / (v_max + delta)


def coordination_gain_bound(a: float, b: float, laplacian_norm: float) -> float:
    r"""G = sqrt(b^2 + (a ||L||_max)^2) >= ||[b I, a L Q^T]||, so |gamma_ddot_i| <= G ||x_TC|| + |alpha_i|."""
    for name, v in (("a", a), ("b", b), ("laplacian_norm", laplacian_norm)):
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be finite and >= 0, got {v}")
    return math.hypot(b, a * laplacian_norm)


def admissible_error(
    kappa1: float,
    kappa2: float,
    limits: MissionLimits,
    *,
    a: float,
    b: float,
    laplacian_norm: float,
    g_alpha: float = 1.0,
    x_tc0_norm: float | None = None,
    rho: float | None = None,
) -> AdmissibleError:
    r"""Bound (21), ERRATA form: the largest max(||x_TC(0)||, rho) for which (6)-(7) hold.

    Parameters
    ----------
    kappa1, kappa2 : float
        Constants of a valid certificate (kappa2 w.r.t. sup ||alpha||).
    limits : MissionLimits
    a, b : float
        Gains of (20).
    laplacian_norm : float
        ||L||_max over the networks the certificate covers (<= n).
    g_alpha : float
        |alpha| <= g_alpha ||x_PF|| (:func:`alpha_gain`, or 1).
    x_tc0_norm, rho : float, optional
        The mission's ||x_TC(0)|| (:func:`x_tc_norm`) and path-following bound; when both are
        given, ``meets`` says whether max(x_tc0_norm, rho) <= bound.

    Returns
    -------
    AdmissibleError
        bound = 0 when the limits leave no room (v_min >= v_d,min, v_max <= v_d,max or
        a_max <= a_d,max for some vehicle); NaN constants give NaN.
    """
    for name, v in (("kappa1", kappa1), ("kappa2", kappa2)):
        if not (v >= 0 or math.isnan(v)):
            raise ValueError(f"{name} must be >= 0, got {v}")
    if not (0 < g_alpha <= 1):
        raise ValueError(f"g_alpha must be in (0, 1], got {g_alpha}")
    for name, given in (("x_tc0_norm", x_tc0_norm), ("rho", rho)):
        if given is not None and not (math.isfinite(given) and given >= 0):
            raise ValueError(f"{name} must be finite and >= 0, got {given}")
    kappa = kappa1 + g_alpha * kappa2
    g = coordination_gain_bound(a, b, laplacian_norm)
    nan = math.nan
    if not math.isfinite(kappa) or kappa <= 0:
        return AdmissibleError(nan, nan, nan, nan, "no certificate", kappa, g,
                               nan if x_tc0_norm is None else x_tc0_norm,
                               nan if rho is None else rho, None)  # fmt: skip
    lim = limits
    speed_i = np.minimum(_min_speed_room(lim), lim.v_max / lim.v_dmax - 1.0)
    speed = max(float(speed_i.min()), 0.0) / kappa
    ratio = lim.a_max / lim.a_dmax
    accel = max(float(np.min(np.sqrt(ratio) - 1.0)), 0.0) / kappa
    # a_dmax kappa^2 m^2 + (v_dmax (G kappa + g_alpha) + 2 a_dmax kappa) m + a_dmax - a_max <= 0
    qa = lim.a_dmax * kappa**2
    qb = lim.v_dmax * (g * kappa + g_alpha) + 2.0 * lim.a_dmax * kappa
    qc = lim.a_dmax - lim.a_max
    root = np.where(qc < 0, 2.0 * (-qc) / (qb + np.sqrt(qb * qb - 4.0 * qa * qc)), 0.0)
    combined = float(np.broadcast_to(root, np.broadcast(qa, qb, qc).shape).min())
    terms = {
        "speed (6)": speed,
        "acceleration (7), gamma_dot^2 term": accel,
        "acceleration (7), combined": combined,
    }
    binding = min(terms, key=terms.__getitem__)
    bound = terms[binding]
    meets = None
    if x_tc0_norm is not None and rho is not None:
        meets = bool(max(x_tc0_norm, rho) <= bound)
    elif (x_tc0_norm is not None and x_tc0_norm > bound) or (rho is not None and rho > bound):
        meets = False  # the other one cannot make max(||x_TC(0)||, rho) smaller
    return AdmissibleError(
        bound=bound,
        speed_term=speed,
        accel_term=accel,
        combined_term=combined,
        binding=binding,
        kappa=kappa,
        g_gain=g,
        x_tc0_norm=nan if x_tc0_norm is None else float(x_tc0_norm),
        rho=nan if rho is None else float(rho),
        meets=meets,
    )


def _min_speed_room(lim: MissionLimits) -> FloatArray:
    """1 - v_min / v_d,min of (6), per vehicle; inf where v_d,min = 0 (= v_min: nothing to keep)."""
    safe = np.where(lim.v_dmin > 0, lim.v_dmin, 1.0)
    return np.where(lim.v_dmin > 0, 1.0 - lim.v_min / safe, math.inf)


@dataclass(frozen=True)
class RestoringLimits:
    r"""What would make bound (21) reach a needed m = max(||x_TC(0)||, rho), gains kept.

    Each (6)-(7) term of :func:`admissible_error` must be >= m (kappa = kappa1 + g_alpha
    kappa2, G as there; vehicle limits v_min, v_max, a_max fixed, so the planning limits are
    what can move):

    - (6) high side: v_max / v_d,max - 1 >= kappa m  <=>  v_d,max <= v_max / (1 + kappa m);
    - (6) low side: 1 - v_min / v_d,min >= kappa m  <=>  v_d,min >= v_min / (1 - kappa m)
      (impossible for kappa m >= 1 unless v_min = 0 and the plan may stop, v_d,min = 0,
      which makes the term vacuous);
    - (7) gamma_dot^2 term: a_d,max <= a_max / (1 + kappa m)^2;
    - (7) combined, with v_d,max as above: a_d,max <= (a_max - v_d,max (G kappa + g) m) /
      (1 + kappa m)^2 (impossible when the numerator is <= 0).

    Attributes
    ----------
    needed : float
        m.
    v_dmax_max, v_dmin_min, a_dmax_max : float
        Most permissive planning limits that meet (21) (fleet-wide: the min / max over the
        vehicles), m/s and m/s^2; NaN where no value can (see ``v_dmin_zero``).
    v_dmin_zero : bool
        The low-speed side needs v_d,min = 0 (kappa m >= 1 and v_min = 0).
    feasible : bool
        Every term can be met by planning limits alone.
    """

    needed: float
    v_dmax_max: float
    v_dmin_min: float
    a_dmax_max: float
    v_dmin_zero: bool
    feasible: bool


def restoring_limits(
    adm: AdmissibleError, limits: MissionLimits, needed: float, *, g_alpha: float = 1.0
) -> RestoringLimits:
    """Planning limits v_d,max, v_d,min, a_d,max under which (21) admits ``needed`` (:class:`RestoringLimits`)."""
    if not (math.isfinite(needed) and needed >= 0):
        raise ValueError(f"needed must be finite and >= 0, got {needed}")
    km = adm.kappa * needed
    lim = limits
    v_dmax = float(np.min(lim.v_max / (1.0 + km)))
    v_dmin_zero = False
    feasible = True
    if km < 1.0:
        v_dmin = float(np.max(lim.v_min / (1.0 - km)))
    elif np.all(lim.v_min == 0):
        v_dmin, v_dmin_zero = 0.0, True
    else:
        v_dmin, feasible = math.nan, False
    v_dmax_use = np.minimum(lim.v_dmax, v_dmax)
    combined = (lim.a_max - v_dmax_use * (adm.g_gain * adm.kappa + g_alpha) * needed) / (
        1.0 + km
    ) ** 2
    a_dmax_i = np.minimum(lim.a_max / (1.0 + km) ** 2, combined)
    a_dmax = float(np.min(a_dmax_i))
    if not a_dmax > 0:
        a_dmax, feasible = math.nan, False
    return RestoringLimits(needed, v_dmax, v_dmin, a_dmax, v_dmin_zero, feasible)


def _timing_and_following(
    kappa1: float, kappa2: float, x_tc0_norm: float, rho: float, v_dmax: float, g_alpha: float
) -> tuple[float, float, float]:
    for name, v in (("x_tc0_norm", x_tc0_norm), ("rho", rho), ("v_dmax", v_dmax)):
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be finite and >= 0, got {v}")
    if not (0 < g_alpha <= 1):
        raise ValueError(f"g_alpha must be in (0, 1], got {g_alpha}")
    xi_sup = kappa1 * x_tc0_norm + kappa2 * g_alpha * rho
    return xi_sup, math.sqrt(2.0) * v_dmax * xi_sup, math.sqrt(2.0) * rho


def required_clearance(
    kappa1: float,
    kappa2: float,
    *,
    x_tc0_norm: float,
    rho: float,
    v_dmax: float,
    g_alpha: float = 1.0,
    min_separation_m: float = 0.0,
) -> float:
    r"""Smallest planned clearance E (m) that guarantees ``min_separation_m`` for this rho.

    E = min_separation + sqrt(2) v_d,max (kappa1 ||x_TC(0)|| + kappa2 g_alpha rho) + sqrt(2) rho.
    """
    _, timing, following = _timing_and_following(kappa1, kappa2, x_tc0_norm, rho, v_dmax, g_alpha)
    return min_separation_m + timing + following


def guaranteed_separation(
    planned_separation_m: float,
    *,
    kappa1: float,
    kappa2: float,
    x_tc0_norm: float,
    rho: float,
    v_dmax: float,
    g_alpha: float = 1.0,
    min_separation_m: float = 0.0,
) -> SeparationBound:
    r"""Remark 6 made quantitative (module docstring).

    Parameters
    ----------
    planned_separation_m : float
        E of (3), or the certified minimum separation of the plan (m).
    kappa1, kappa2 : float
        A valid certificate's constants.
    x_tc0_norm : float
        ||x_TC(0)||.
    rho : float
        Bound on the fleet's path-following error ||x_PF(t)|| (14) (m).
    v_dmax : float
        Largest planned speed (m/s).
    g_alpha : float
        |alpha| <= g_alpha ||x_PF||.
    min_separation_m : float
        Physical separation asked for (m), for the required clearance.
    """
    if not (math.isfinite(planned_separation_m) and planned_separation_m >= 0):
        raise ValueError(
            f"planned_separation_m must be finite and >= 0, got {planned_separation_m}"
        )
    xi_sup, timing, following = _timing_and_following(
        kappa1, kappa2, x_tc0_norm, rho, v_dmax, g_alpha
    )
    return SeparationBound(
        planned_separation_m=float(planned_separation_m),
        xi_sup=xi_sup,
        timing_loss_m=timing,
        following_loss_m=following,
        guaranteed_m=planned_separation_m - timing - following,
        required_clearance_m=min_separation_m + timing + following,
        min_separation_m=float(min_separation_m),
    )


def reachable_separation(
    timing: TimingBound,
    planned_separation_m: ArrayLike,
    *,
    v_dmax: ArrayLike,
    rho: float,
    min_separation_m: float = 0.0,
) -> SeparationBound:
    r"""Remark 6 with the reachable set's pair gaps (module docstring): min over pairs.

    .. math::
        \min_{i<j} \big(E_{ij} - \min(v_{d,\max,i}, v_{d,\max,j}) g_{ij}\big) - \sqrt2 \rho

    Parameters
    ----------
    timing : TimingBound
        A valid bound (its ``pair_gap_s`` are g_ij, s).
    planned_separation_m : float or array_like, shape (n, n)
        E, the plan's certified minimum separation, or per-pair lower bounds E_ij (m).
    v_dmax : float or array_like, shape (n,)
        Largest planned speed of each vehicle's reference (m/s).
    rho : float
        Bound on the fleet's position error ||e_x|| (m).
    min_separation_m : float
        Physical separation asked for (m), for the required clearance.

    Returns
    -------
    SeparationBound
        ``xi_sup`` is NaN (no ||xi|| is bounded); ``timing_loss_m`` the largest pair loss.
    """
    n = timing.pair_gap_s.shape[0]
    e = np.broadcast_to(np.asarray(planned_separation_m, dtype=float), (n, n))
    v = np.broadcast_to(np.asarray(v_dmax, dtype=float), (n,))
    if not (math.isfinite(rho) and rho >= 0) or np.any(~np.isfinite(v)) or np.any(v < 0):
        raise ValueError(f"rho and v_dmax must be finite and >= 0, got {rho}, {v}")
    iu, ju = np.triu_indices(n, 1)
    loss = np.minimum(v[iu], v[ju]) * timing.pair_gap_s[iu, ju]
    kept = e[iu, ju] - loss
    worst = int(np.argmin(kept))
    following = math.sqrt(2.0) * rho
    planned = float(e[iu, ju][worst])
    return SeparationBound(
        planned_separation_m=planned,
        xi_sup=math.nan,
        timing_loss_m=float(loss[worst]),
        following_loss_m=following,
        guaranteed_m=float(kept[worst]) - following,
        required_clearance_m=min_separation_m + float(loss.max()) + following,
        min_separation_m=float(min_separation_m),
    )


@dataclass(frozen=True)
class RangeFeasibility:
    r"""(6)-(7) checked with a bounded gamma_dot range and sup |gamma_ddot| (module docstring).

    Attributes
    ----------
    meets : bool
        Every vehicle meets (6) and (7).
    speed_low_margin, speed_high_margin, accel_margin : float
        The smallest over the vehicles of v_d,min gamma_dot_min - v_min, v_max - v_d,max
        gamma_dot_max (m/s; +inf where v_d,min = 0) and a_max - a_d,max gamma_dot_max^2 -
        v_d,max sup |gamma_ddot| (m/s^2); >= 0 where met.
    binding : str
        The check with the smallest relative margin, and its margin.
    """

    meets: bool
    speed_low_margin: float
    speed_high_margin: float
    accel_margin: float
    binding: str

    def to_dict(self, prefix: str = "") -> dict[str, object]:
        """Flat keys with ``prefix``."""

        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {
            f"{prefix}feasibility_met": bool(self.meets),
            f"{prefix}speed_low_margin_m_per_s": num(self.speed_low_margin),
            f"{prefix}speed_high_margin_m_per_s": num(self.speed_high_margin),
            f"{prefix}accel_margin_m_per_s2": num(self.accel_margin),
            f"{prefix}feasibility_binding": self.binding,
        }


def range_feasibility(limits: MissionLimits, timing: TimingBound) -> RangeFeasibility:
    """(6)-(7) for the reachable set's gamma_dot range and |gamma_ddot| (:class:`RangeFeasibility`)."""
    lim = limits
    gd_min, gd_max, gdd = timing.gamma_dot_min, timing.gamma_dot_max, timing.gamma_ddot_max
    low = np.where(lim.v_dmin > 0, lim.v_dmin * gd_min - lim.v_min, math.inf)
    # a plan that may stop (v_d,min = 0) still needs gamma to advance: gamma_dot > 0
    low = np.where((lim.v_dmin == 0) & (gd_min <= 0), -math.inf, low)
    high = lim.v_max - lim.v_dmax * gd_max
    accel = lim.a_max - lim.a_dmax * gd_max**2 - lim.v_dmax * gdd
    rel = {
        "speed (6), low": float(np.min(low / np.maximum(lim.v_min, 1e-300))),
        "speed (6), high": float(np.min(high / lim.v_max)),
        "acceleration (7)": float(np.min(accel / lim.a_max)),
    }
    binding = min(rel, key=rel.__getitem__)
    margins = (float(np.min(low)), float(np.min(high)), float(np.min(accel)))
    meets = bool(timing.valid and all(x >= 0 for x in margins))
    unit = "m/s^2" if binding.startswith("acc") else "m/s"
    value = dict(zip(rel, margins, strict=True))[binding]
    return RangeFeasibility(meets, *margins, f"{binding} from the reachable set, margin "
                            f"{value:.4g} {unit}")  # fmt: skip
