r"""The paper's analytical certificate of Theorem 1 (Appendix A): (23), (28), (31), (34), (35).

For the reduced system phi' = -(a/b) Lbar(t) phi (27) under PE(mu, T) (17), [34, Lemma 5]
gives the rate

.. math::
    \gamma_\lambda \ \ge\ \bar\gamma_\lambda = \frac{a}{b}\,
        \frac{n\mu}{T\,(1 + \frac{a}{b} n T)^2} \qquad (23)

and a P(t) with c1 I <= P <= c2 I, P' - (a/b)(Lbar P + P Lbar) <= -c3 I (28). With
V = chi^T P chi + beta1/2 ||z||^2 (30), chi = b xi + Q z, the chain closes if the 2x2 matrix
of (31) is positive semidefinite; then (22) holds with kappa1 (34) and kappa2 (35).

Everything in (31)-(35) is homogeneous of degree 0 in (c1, c2, c3, beta1), so only ratios
matter; :func:`chain_bounds` takes any constants of (28) (the paper's, or an SDP's) and
:func:`paper_bounds` fills in the paper's, recording every free choice in ``conventions``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from fleetsync.verify.certificate import ChainBounds, LaplacianSchedule, PaperBounds

if TYPE_CHECKING:
    from fleetsync.coordination.qos import QoS

__all__ = [
    "chain_bounds",
    "gamma_bar",
    "gamma_lambda_used",
    "min_gain_b",
    "min_qos_mu",
    "paper_bounds",
    "paper_bounds_for_schedule",
    "s_norms",
    "valid_gains_a",
]


def _brentq(f: Callable[[float], float], lo: float, hi: float, xtol: float) -> float:
    """``scipy.optimize.brentq`` (Brent's method on a sign change in [lo, hi]), imported here:
    scipy.optimize takes 0.1-0.3 s to import, and the certificate's readers (a reused run,
    ``fleetsync validate``) need none of the roots."""
    from scipy.optimize import brentq

    return float(brentq(f, lo, hi, xtol=xtol))


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value}")
    return value


def _vehicles(n: int) -> int:
    if int(n) != n or n < 2:
        raise ValueError(f"n must be an integer >= 2 (vehicles), got {n}")
    return int(n)


def gamma_bar(a: float, b: float, n: int, mu: float, window_s: float) -> float:
    r"""The guaranteed rate (23) of phi' = -(a/b) Lbar phi under PE(mu, T), in 1/s.

    .. math:: \bar\gamma_\lambda = \frac{a}{b} \frac{n\mu}{T(1 + \frac{a}{b} n T)^2}

    Parameters
    ----------
    a, b : float
        Gains of (20), > 0.
    n : int
        Number of vehicles, >= 2.
    mu : float
        QoS of (17), > 0.
    window_s : float
        T of (17) (s), > 0.
    """
    a, b = _positive("a", a), _positive("b", b)
    n = _vehicles(n)
    mu, t = _positive("mu", mu), _positive("window_s", window_s)
    k = a / b
    return k * n * mu / (t * (1.0 + k * n * t) ** 2)


def gamma_lambda_used(a: float, b: float, n: int, mu: float, window_s: float) -> float:
    r"""The rate the chain uses: min of (23) as printed and its dimensionally consistent form.

    (23) as printed, (a/b) n mu / (T (1 + (a/b) n T)^2), has units 1/s^2 (mu is
    dimensionless); the form (a/b) n mu / (1 + (a/b) n T)^2 (1/s) is what a PE lemma with
    int_t^{t+T} Lbar >= n T mu I gives. They agree at T = 1 s (all the paper's figures); for
    T < 1 s the printed form can exceed the true rate of (27) (e.g. a constant network with
    lambda_2 = n mu decays at exactly (a/b) n mu), so the smaller one is used.
    """
    g = gamma_bar(a, b, n, mu, window_s)
    return min(g, g * window_s)


def s_norms(b: float) -> tuple[float, float]:
    r"""(||S||, ||S^-1||) for S = [[b I, Q], [0, I]] of x_bar = S x_TC (Appendix A).

    Q has orthonormal rows orthogonal to 1, so on each direction of range(Q^T) S acts as
    [[b, 1], [0, 1]] and on span(1) as the identity: the singular values are those of the
    2x2 matrix and 1.
    """
    b = _positive("b", b)
    sv = np.linalg.svd(np.array([[b, 1.0], [0.0, 1.0]]), compute_uv=False)
    return float(max(sv[0], 1.0)), float(max(1.0 / sv[-1], 1.0))


def chain_bounds(
    c1: float,
    c2: float,
    c3: float,
    *,
    a: float,
    b: float,
    laplacian_norm: float,
    beta1: float | None = None,
) -> ChainBounds:
    r"""(31), (34), (35) from constants (c1, c2, c3) of (28).

    Condition (31), with k = (a/b) ||L||_max and the paper's off-diagonal entry
    (a/b) n c3/gamma_bar + beta1 (a/b) n written as k (2 c2 + beta1):

    .. math::
        D(\lambda) = (c_3 - 2\lambda c_2)\,\beta_1 (b - k - \lambda)
                     - k^2 (2 c_2 + \beta_1)^2 \ \ge 0 .

    D is decreasing on the region where both diagonal entries are >= 0, so the largest
    admissible lambda_TC is the smaller root of D. beta1 = 2 c2 maximises
    beta1 / (2 c2 + beta1)^2 and so the set of lambda satisfying (31) (the default).

    Parameters
    ----------
    c1, c2, c3 : float
        Constants of (28), > 0, c1 <= c2.
    a, b : float
        Gains of (20).
    laplacian_norm : float
        Bound on ||L(t)|| (the paper uses n).
    beta1 : float, optional
        Weight of ||z||^2 in V (30); default 2 c2.

    Returns
    -------
    ChainBounds
        With lambda_TC and kappa2 NaN when (31) has no solution for lambda_TC > 0.
    """
    c1, c2, c3 = _positive("c1", c1), _positive("c2", c2), _positive("c3", c3)
    if c1 > c2 * (1.0 + 1e-12):
        raise ValueError(f"c1 must be <= c2, got c1 = {c1}, c2 = {c2}")
    a, b = _positive("a", a), _positive("b", b)
    lnorm = _positive("laplacian_norm", laplacian_norm)
    beta1 = 2.0 * c2 if beta1 is None else _positive("beta1", beta1)
    k = (a / b) * lnorm
    beta = b - k
    s, s_inv = s_norms(b)
    lo, hi = min(c1, beta1 / 2.0), max(c2, beta1 / 2.0)
    kappa1 = s_inv * math.sqrt(hi / lo) * s
    margin = beta - k * k * (2.0 * c2 + beta1) ** 2 / (c3 * beta1)
    lam = math.nan
    if beta > 0.0 and margin > 0.0:
        # D(lam)/beta1 = 2 c2 lam^2 - (c3 + 2 c2 beta) lam + c3 beta - k^2 (2c2 + beta1)^2 / beta1
        qa = 2.0 * c2
        qb = -(c3 + 2.0 * c2 * beta)
        qc = c3 * beta - k * k * (2.0 * c2 + beta1) ** 2 / beta1
        disc = max(qb * qb - 4.0 * qa * qc, 0.0)
        # smaller root, written to avoid cancellation
        lam = 2.0 * qc / (-qb + math.sqrt(disc))
    solvable = math.isfinite(lam) and lam > 0.0
    if solvable:
        kappa2 = s_inv * (2.0 * c2 + beta1) / (lam * lo)
        kappa2_lit = s_inv * math.sqrt(hi / lo) * (2.0 * c2) + beta1
    else:
        lam, kappa2, kappa2_lit = math.nan, math.nan, math.nan
    return ChainBounds(
        c1=c1,
        c2=c2,
        c3=c3,
        beta1=beta1,
        lambda_tc=lam,
        solvable=solvable,
        condition31_margin=margin,
        s_norm=s,
        s_inv_norm=s_inv,
        kappa1=kappa1,
        kappa2=kappa2,
        kappa2_paper_literal=kappa2_lit,
    )


def _paper_c1(a: float, b: float, n: int, c3: float) -> float:
    # ERRATA: c3/(2n) assumes a/b <= 1; the converse-Lyapunov value c3/(2 (a/b) n) is valid always
    return c3 / (2.0 * n * max(1.0, a / b))


def _paper_margin(a: float, b: float, n: int, mu: float, window_s: float) -> float:
    """(31) at lambda_TC -> 0 with the paper's constants, > 0 iff (31) is solvable."""
    g = gamma_lambda_used(a, b, n, mu, window_s)
    if g > (a / b) * n:
        return -math.inf  # (23) outside its range, see paper_bounds
    c3 = 1.0
    c2 = c3 / (2.0 * g)
    return chain_bounds(
        _paper_c1(a, b, n, c3), c2, c3, a=a, b=b, laplacian_norm=n
    ).condition31_margin


def min_gain_b(a: float, n: int, mu: float, window_s: float) -> float:
    r"""Smallest b for which (31) has a solution lambda_TC > 0 under the paper's conventions.

    With c2 = c3/(2 gamma_lambda) and beta1 = c3/gamma_lambda (:func:`gamma_lambda_used`),
    (31) is solvable iff

    .. math:: (b - \tfrac{a n}{b})\,\gamma_\lambda(b) > 4 (\tfrac{a n}{b})^2 ,

    which holds for all large b (the left side tends to a n mu / T). The first crossing is
    found on a logarithmic scan and refined by Brent's method.

    Returns
    -------
    float
        b_min (> sqrt(a n)); inf if no b up to 1e9 works.
    """
    a = _positive("a", a)
    n = _vehicles(n)
    mu, window_s = _positive("mu", mu), _positive("window_s", window_s)
    b_lo = math.sqrt(a * n) * (1.0 + 1e-9)
    grid = np.geomspace(b_lo, 1e9, 400)
    values = np.array([_paper_margin(a, float(bb), n, mu, window_s) for bb in grid])
    pos = np.flatnonzero(values > 0.0)
    if pos.size == 0:
        return math.inf
    i = int(pos[0])
    if i == 0:
        return float(grid[0])
    return float(
        _brentq(lambda bb: _paper_margin(a, bb, n, mu, window_s), grid[i - 1], grid[i], xtol=1e-10)
    )


def min_qos_mu(a: float, b: float, n: int, window_s: float) -> float:
    r"""Smallest QoS mu in (0, 1] for which (31) is solvable with the paper's constants.

    (23) grows with mu, so c2 = c3/(2 gamma_lambda) shrinks and the margin of (31) grows:
    the set of mu that work is an interval [mu_min, mu_top), mu_top where (23) leaves the
    lemma's range. mu <= lambda_2(L)/n <= 1 for 0/1 links. Returns inf if no mu <= 1 works.
    """
    a, b = _positive("a", a), _positive("b", b)
    n = _vehicles(n)
    window_s = _positive("window_s", window_s)
    grid = np.geomspace(1e-6, 1.0, 200)
    values = np.array([_paper_margin(a, b, n, float(m), window_s) for m in grid])
    pos = np.flatnonzero(values > 0.0)
    if pos.size == 0:
        return math.inf
    i = int(pos[0])
    if i == 0:
        return float(grid[0])
    return float(
        _brentq(lambda m: _paper_margin(a, b, n, m, window_s), grid[i - 1], grid[i], xtol=1e-12)
    )


def valid_gains_a(b: float, n: int, mu: float, window_s: float) -> tuple[float, float] | None:
    r"""The range (a_lo, a_hi) of a for which (31) is solvable with b, mu, T fixed, or None.

    Found on a logarithmic scan of a in [1e-4, 1e4] (200 points) and refined at both ends
    by Brent's method; the valid set is an interval there (too small an a: (23) is too slow;
    too large: the coupling k = (a/b) n exceeds what b damps).
    """
    b = _positive("b", b)
    n = _vehicles(n)
    mu, window_s = _positive("mu", mu), _positive("window_s", window_s)
    grid = np.geomspace(1e-4, 1e4, 200)
    values = np.array([_paper_margin(float(aa), b, n, mu, window_s) for aa in grid])
    pos = np.flatnonzero(values > 0.0)
    if pos.size == 0:
        return None

    def margin(aa: float) -> float:
        return _paper_margin(aa, b, n, mu, window_s)

    i, j = int(pos[0]), int(pos[-1])
    lo = float(grid[0]) if i == 0 else float(_brentq(margin, grid[i - 1], grid[i], xtol=1e-12))
    hi = (
        float(grid[-1])
        if j == grid.size - 1
        else float(_brentq(margin, grid[j], grid[j + 1], xtol=1e-12))
    )
    return lo, hi


def paper_bounds(a: float, b: float, n: int, mu: float, window_s: float) -> PaperBounds:
    r"""The paper's chain (23) -> (28) -> (31) -> (34), (35) for gains (a, b) under PE(mu, T).

    Conventions (the proof leaves these free; all are recorded in the result):

    - c3 = 1 (every quantity in (31)-(35) is homogeneous of degree 0 in the constants);
    - c4 = c3 and gamma_lambda = gamma_bar (the only value of gamma_lambda the theorem
      guarantees), so c2 = c4/(2 gamma_lambda) = c3/(2 gamma_bar);
    - c1 = c3/(2n) if a/b <= 1, else c3/(2 (a/b) n) (ERRATA: the valid one for the gains);
    - ||L(t)|| <= n ([33, Cor. 13.1.4]);
    - beta1 = c3/gamma_bar (= 2 c2), which maximises the set of lambda_TC satisfying (31);
    - lambda_TC = the largest value satisfying (31) (strictly below gamma_bar);
    - kappa2 in ERRATA's derived form (the literal print is reported as well).

    Returns
    -------
    PaperBounds
        ``valid`` is False, with the reason and the b that would be needed, when (31) has no
        solution: the bound is then vacuous.
    """
    a, b = _positive("a", a), _positive("b", b)
    n = _vehicles(n)
    mu, window_s = _positive("mu", mu), _positive("window_s", window_s)
    g_printed = gamma_bar(a, b, n, mu, window_s)
    g = gamma_lambda_used(a, b, n, mu, window_s)
    c3 = 1.0
    c4 = c3
    c2 = c4 / (2.0 * g)
    c1 = _paper_c1(a, b, n, c3)
    b_min = min_gain_b(a, n, mu, window_s)
    reason = ""
    fastest = (a / b) * n
    if g > fastest:
        # no P can satisfy (28) with c2 = c3/(2 gamma_bar) < c3/(2 (a/b) n) <= inf P
        chain = chain_bounds(c1, max(c1, c2), c3, a=a, b=b, laplacian_norm=float(n))
        chain = ChainBounds(**{**chain.__dict__, "lambda_tc": math.nan, "solvable": False,
                               "kappa2": math.nan, "kappa2_paper_literal": math.nan})  # fmt: skip
        reason = (
            f"(23) gives gamma_bar = {g:.4g} 1/s, above (a/b) n = {fastest:.4g} 1/s, the fastest "
            f"rate (27) can have: mu = {mu:g} is outside the range of the lemma; no bound"
        )
    else:
        chain = chain_bounds(c1, c2, c3, a=a, b=b, laplacian_norm=float(n), beta1=c3 / g)
    if not reason and not chain.solvable:
        reason = (
            f"condition (31) has no solution for any lambda_TC > 0: the bound is vacuous for "
            f"a = {a:g}, b = {b:g}, n = {n}, mu = {mu:g}, T = {window_s:g} s "
            f"(b must exceed {b_min:.4g} for these a, n, mu, T)"
        )
    conventions = (
        "c3 = 1 (only ratios of the constants matter)",
        "gamma_lambda = min((23) as printed, (a/b) n mu/(1 + (a/b) n T)^2): equal at T = 1 s, "
        "the printed form has units 1/s^2 and over-claims for T < 1 s",
        "c4 = c3, c2 = c3/(2 gamma_lambda)",
        "c1 = c3/(2 n max(1, a/b)) (ERRATA)",
        "||L(t)|| <= n",
        "beta1 = c3/gamma_lambda (= 2 c2, widest lambda_TC range in (31))",
        "lambda_TC = largest value satisfying (31)",
        "kappa2 = ERRATA derived form; paper's literal (35) reported separately",
    )
    return PaperBounds(
        a=a,
        b=b,
        n=n,
        mu=mu,
        window_s=window_s,
        gamma_bar=g_printed,
        gamma_lambda=g,
        c4=c4,
        chain=chain,
        b_min=b_min,
        valid=chain.solvable and not reason,
        reason=reason,
        conventions=conventions,
        covers=f"any undirected network of {n} vehicles with PE(mu = {mu:g}, T = {window_s:g} s)",
    )


def paper_bounds_for_schedule(
    schedule: LaplacianSchedule, a: float, b: float, window_s: float, *, qos: QoS | None = None
) -> PaperBounds:
    r"""The paper's chain for a schedule: mu from the exact QoS (17) of its Laplacians.

    mu = inf_t lambda_min((1/(nT)) int_t^{t+T} Lbar) by :func:`fleetsync.coordination.qos.mu_exact`
    (periodic schedules repeat; terminal ones hold the last Laplacian). When mu = 0 (PE fails
    for this T) the chain has nothing to start from and the result is vacuous. The chain
    bounds ||L(t)|| by n, as the paper does: a schedule with heavier weights than 0/1 links
    is outside its class and reported so. ``qos``: that QoS when the caller has it already
    (for this schedule and ``window_s``), so that it is computed once.
    """
    from fleetsync.coordination.qos import mu_exact

    a, b = _positive("a", a), _positive("b", b)
    window_s = _positive("window_s", window_s)
    n = schedule.n
    if qos is None:
        qos = mu_exact(
            schedule.switch_times,
            schedule.laplacians,
            window_s,
            extension="periodic" if schedule.closure == "periodic" else "hold",
        )
    elif qos.window_s != window_s:
        raise ValueError(f"qos is for T = {qos.window_s} s, not window_s = {window_s} s")
    reason = ""
    if schedule.laplacian_norm > n * (1.0 + 1e-9):
        reason = (
            f"||L(t)|| reaches {schedule.laplacian_norm:.4g} > n = {n}: weighted links are "
            "outside the paper's class (||L|| <= n)"
        )
    elif not qos.mu > 1e-12:
        reason = (
            f"PE (17) fails for T = {window_s:g} s: mu = {qos.mu:.3g} (worst window at "
            f"t = {qos.t_at:g} s); the paper's chain has nothing to start from"
        )
    if reason:
        nan = math.nan
        chain = ChainBounds(nan, nan, nan, nan, nan, False, nan, *s_norms(b), nan, nan, nan)
        return PaperBounds(
            a=a, b=b, n=n, mu=qos.mu, window_s=window_s, gamma_bar=nan, gamma_lambda=nan,
            c4=nan, chain=chain, b_min=nan, valid=False, reason=reason, conventions=(),
            covers=schedule.covers(),
        )  # fmt: skip
    return paper_bounds(a, b, n, qos.mu, window_s)
