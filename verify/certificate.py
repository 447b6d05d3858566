r"""Frozen input and result types of the coordination certificates (Theorem 1, (17)-(35)).

Input: :class:`LaplacianSchedule`, a piecewise-constant Laplacian L(t) = laplacians[s] on
[t_s, t_{s+1}) with a closure that says what follows t_S ("periodic": the schedule repeats;
"terminal": the final Laplacian is held forever).

Results, each with ``.to_dict()`` giving flat, JSON-safe keys in SI units (rates in 1/s,
times in s, gains and kappas dimensionless):

- :class:`PaperBounds`: the paper's analytical chain (23), (28), (31), (34), (35);
- :class:`ChainBounds`: (31)-(35) from constants c1, c2, c3 of (28), shared by the paper's
  chain and the SDP (28) certificate;
- :class:`ReducedCertificate`: the P(t)-certificate of (28) and the chain built on it;
- :class:`FullStateCertificate`: a Lyapunov certificate W(t) of the full error dynamics;
- :class:`RecheckReport`: the independent numpy re-check of a certificate;
- :class:`AdmissibleError`: bound (21) (corrected, docs/errata.md);
- :class:`SeparationBound`: the guaranteed separation of Remark 6;
- :class:`TuningResult`: the gains found by :mod:`fleetsync.verify.tuning`.

Every certificate says which class of networks it covers (``covers``) and whether it is
valid; a certificate that failed its re-check has ``valid = False`` and NaN constants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "RECHECK_ARITHMETIC",
    "AdmissibleError",
    "ChainBounds",
    "Closure",
    "FullStateCertificate",
    "LaplacianSchedule",
    "PaperBounds",
    "RecheckReport",
    "ReducedCertificate",
    "SeparationBound",
    "TuningResult",
]

Closure = Literal["periodic", "terminal"]
FloatArray = NDArray[np.float64]


def _num(x: float | None) -> float | None:
    """A JSON-safe float: NaN and inf become None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _readonly(a: ArrayLike) -> FloatArray:
    arr = np.array(a, dtype=np.float64)
    arr.setflags(write=False)
    return arr


# ----------------------------------------------------------------------------- the input


@dataclass(frozen=True, eq=False)
class LaplacianSchedule:
    r"""Piecewise-constant Laplacian schedule L(t) of an undirected network.

    L(t) = ``laplacians[s]`` for t in [``switch_times[s]``, ``switch_times[s+1]``).

    Attributes
    ----------
    switch_times : ndarray, shape (S+1,)
        0 = t_0 < t_1 < ... < t_S (s).
    laplacians : ndarray, shape (S, n, n)
        Symmetric Laplacians (rows sum to 0, off-diagonal <= 0), n >= 2.
    closure : {"periodic", "terminal"}
        "periodic": L(t + t_S) = L(t) for all t (period t_S); "terminal": L(t) =
        ``laplacians[-1]`` for all t >= t_S (a finite mission).

    Raises
    ------
    ValueError
        On a shape mismatch, times that do not start at 0 or do not increase, a matrix that is
        not a symmetric Laplacian (a directed network is outside the paper's guarantee,
        Assumption 2), or an unknown closure.
    """

    switch_times: FloatArray
    laplacians: FloatArray
    closure: Closure = "periodic"

    def __post_init__(self) -> None:
        t = np.asarray(self.switch_times, dtype=np.float64)
        laps = np.asarray(self.laplacians, dtype=np.float64)
        if t.ndim != 1 or t.size < 2:
            raise ValueError(f"switch_times must be 1-D with >= 2 entries, got shape {t.shape}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
            raise ValueError("switch_times must be finite and strictly increasing")
        if abs(t[0]) > 0.0:
            raise ValueError(f"switch_times must start at 0 s (the mission start), got {t[0]}")
        if laps.ndim != 3 or laps.shape[0] != t.size - 1 or laps.shape[1] != laps.shape[2]:
            raise ValueError(
                f"laplacians must have shape (S, n, n) with S = {t.size - 1}, got {laps.shape}"
            )
        if laps.shape[1] < 2:
            raise ValueError("laplacians need n >= 2 vehicles")
        if not np.all(np.isfinite(laps)):
            raise ValueError("laplacians must be finite")
        scale = max(1.0, float(np.abs(laps).max()))
        if np.abs(laps - np.swapaxes(laps, 1, 2)).max() > 1e-12 * scale:
            raise ValueError(
                "laplacians must be symmetric: a directed network is outside the paper's "
                "guarantee (Assumption 2)"
            )
        if np.abs(laps.sum(axis=2)).max() > 1e-9 * scale:
            raise ValueError("laplacians rows must sum to 0 (pass graphs.laplacian(adjacency))")
        off = laps.copy()
        idx = np.arange(laps.shape[1])
        off[:, idx, idx] = 0.0
        if off.max() > 1e-12 * scale:
            raise ValueError("laplacians must have off-diagonal entries <= 0 (link weights >= 0)")
        if self.closure not in ("periodic", "terminal"):
            raise ValueError(f"closure must be 'periodic' or 'terminal', got {self.closure!r}")
        object.__setattr__(self, "switch_times", _readonly(t))
        object.__setattr__(self, "laplacians", _readonly(0.5 * (laps + np.swapaxes(laps, 1, 2))))

    @classmethod
    def from_adjacency(
        cls, switch_times: ArrayLike, adjacency: ArrayLike, closure: Closure = "periodic"
    ) -> LaplacianSchedule:
        """Schedule from adjacency matrices (S, n, n) (bool or weights, diagonal ignored)."""
        from fleetsync.coordination.graphs import laplacian

        return cls(np.asarray(switch_times, dtype=float), laplacian(adjacency), closure)

    @classmethod
    def from_samples(
        cls, times: ArrayLike, adjacency_history: ArrayLike, closure: Closure = "terminal"
    ) -> LaplacianSchedule:
        """Schedule from a sampled adjacency history (sample and hold, as :func:`mu_hat` reads it).

        The adjacency sampled at t_j holds on [t_j, t_{j+1}); the last sample only closes the
        last interval. Consecutive equal samples are merged into one interval. Use it for a
        network sampled along planned trajectories (e.g. a range-limited one at gamma = t):
        the certificate then covers that nominal schedule only.

        Parameters
        ----------
        times : array_like, shape (K,)
            Sample times (s), t_0 = 0, strictly increasing, K >= 2.
        adjacency_history : array_like, shape (K, n, n)
            Adjacency at each sample (bool or weights).
        closure : {"periodic", "terminal"}
        """
        from fleetsync.coordination.graphs import laplacian, switch_indices

        t = np.asarray(times, dtype=np.float64)
        adj = np.asarray(adjacency_history)
        if adj.dtype != np.bool_:
            adj = adj.astype(np.float64, copy=False)
        if t.ndim != 1 or t.size < 2:
            raise ValueError(f"times must be 1-D with >= 2 samples, got shape {t.shape}")
        if adj.ndim != 3 or adj.shape[0] != t.size or adj.shape[1] != adj.shape[2]:
            raise ValueError(
                f"adjacency_history must have shape (K, n, n) with K = {t.size}, got {adj.shape}"
            )
        keep = switch_indices(adj[:-1])  # the Laplacians of the others repeat these
        return cls(np.append(t[keep], t[-1]), laplacian(adj[keep]), closure)

    @property
    def n(self) -> int:
        """Number of vehicles."""
        return int(self.laplacians.shape[1])

    @property
    def num_intervals(self) -> int:
        """Number S of constant intervals."""
        return int(self.laplacians.shape[0])

    @property
    def period(self) -> float:
        """t_S (s): the period of a periodic schedule, the switching horizon of a terminal one."""
        return float(self.switch_times[-1])

    @property
    def durations(self) -> FloatArray:
        """Interval lengths t_{s+1} - t_s (s), shape (S,)."""
        return np.diff(self.switch_times)

    @property
    def laplacian_norm(self) -> float:
        """max_s ||L_s||_2, the largest Laplacian norm the schedule reaches (<= n for 0/1 links)."""
        return float(max(np.linalg.eigvalsh(lap)[-1] for lap in self.laplacians))

    def covers(self) -> str:
        """The class of networks a certificate computed for this schedule covers."""
        if self.closure == "periodic":
            return (
                f"this schedule only: {self.num_intervals} intervals repeated with period "
                f"{self.period:.6g} s, starting at t = 0"
            )
        return (
            f"this schedule only: {self.num_intervals} intervals up to {self.period:.6g} s, "
            "then the final Laplacian held forever"
        )


# ------------------------------------------------------------------------ (31)-(35) chain


@dataclass(frozen=True)
class ChainBounds:
    r"""(31)-(35) from the constants of (28): c1 I <= P <= c2 I, P' - (a/b)(Lbar P + P Lbar) <= -c3 I.

    With W = diag(P, beta1/2 I) and the paper's M, condition (31) reads

    .. math::
        \begin{bmatrix} c_3 - 2\lambda c_2 & -k(2c_2 + \beta_1) \\
        -k(2c_2 + \beta_1) & \beta_1 (b - k - \lambda) \end{bmatrix} \ge 0,
        \qquad k = \frac{a}{b}\|L\|_{\max}

    (the paper's entries with c3/gamma_bar = 2 c2). kappa1 (34), kappa2 in ERRATA's derived
    form ||S^-1|| (2 c2 + beta1) / (lambda_TC min(c1, beta1/2)) and, for reference, the
    literal print of (35).

    Attributes
    ----------
    c1, c2, c3 : float
        Constants of (28).
    beta1 : float
        Weight of the z part of V (30).
    lambda_tc : float
        Largest rate (1/s) satisfying (31) for this beta1; NaN when (31) has no solution.
    solvable : bool
        Whether (31) holds for some lambda_TC > 0.
    condition31_margin : float
        Determinant of (31) at lambda_TC -> 0 divided by c3 beta1 (> 0 iff solvable).
    s_norm, s_inv_norm : float
        ||S||, ||S^-1|| of x_bar = S x_TC.
    kappa1 : float
        (34); finite even when (31) fails (it does not depend on lambda_TC).
    kappa2 : float
        ERRATA's derived (35); NaN when (31) fails.
    kappa2_paper_literal : float
        (35) exactly as printed; NaN when (31) fails.
    """

    c1: float
    c2: float
    c3: float
    beta1: float
    lambda_tc: float
    solvable: bool
    condition31_margin: float
    s_norm: float
    s_inv_norm: float
    kappa1: float
    kappa2: float
    kappa2_paper_literal: float
    kappa2_form: str = "errata-derived: ||S^-1|| (2 c2 + beta1) / (lambda_TC min(c1, beta1/2))"

    def to_dict(self, prefix: str = "") -> dict[str, object]:
        """Flat keys (prefix + name); NaN and inf as None."""
        return {
            f"{prefix}c1": _num(self.c1),
            f"{prefix}c2": _num(self.c2),
            f"{prefix}c3": _num(self.c3),
            f"{prefix}beta1": _num(self.beta1),
            f"{prefix}lambda_tc_per_s": _num(self.lambda_tc),
            f"{prefix}condition31_solvable": bool(self.solvable),
            f"{prefix}condition31_margin": _num(self.condition31_margin),
            f"{prefix}s_norm": _num(self.s_norm),
            f"{prefix}s_inv_norm": _num(self.s_inv_norm),
            f"{prefix}kappa1": _num(self.kappa1),
            f"{prefix}kappa2": _num(self.kappa2),
            f"{prefix}kappa2_paper_literal": _num(self.kappa2_paper_literal),
            f"{prefix}kappa2_form": self.kappa2_form,
        }


class _ChainConstants:
    """rate, kappa1 and kappa2 of a certificate's chain (22)-(35), NaN unless it is valid.

    For the certificates that hold ``chain: ChainBounds`` and ``valid: bool``.
    """

    chain: ChainBounds
    valid: bool

    @property
    def rate(self) -> float:
        """lambda_TC (1/s), NaN if not valid."""
        return self.chain.lambda_tc if self.valid else math.nan

    @property
    def kappa1(self) -> float:
        """kappa1 (34), NaN if not valid."""
        return self.chain.kappa1 if self.valid else math.nan

    @property
    def kappa2(self) -> float:
        """kappa2 (35, ERRATA form), NaN if not valid."""
        return self.chain.kappa2 if self.valid else math.nan


@dataclass(frozen=True)
class PaperBounds(_ChainConstants):
    r"""The paper's analytical certificate: gamma_bar (23), c1..c4 of (28), (31), (34), (35).

    Attributes
    ----------
    a, b : float
        Coordination gains of (20).
    n : int
        Number of vehicles.
    mu : float
        QoS of (17).
    window_s : float
        T of (17) (s).
    gamma_bar : float
        (23) as printed.
    gamma_lambda : float
        The rate the chain uses (1/s): min of (23) and its dimensionally consistent form
        (:func:`fleetsync.verify.paper_bounds.gamma_lambda_used`); equal to gamma_bar at T = 1 s.
    c4 : float
        The paper's c4 (= c3 by its convention).
    chain : ChainBounds
        (31)-(35) with the paper's constants.
    b_min : float
        Smallest b for which (31) is solvable with these a, n, mu, T (inf if none).
    valid : bool
        True iff (31) has a solution: only then is (22) proved.
    reason : str
        Why the bound is vacuous, or "".
    conventions : tuple of str
        The free choices made (c3, c4, beta1, lambda_TC, gamma_lambda, c1).
    covers : str
        The class of networks the bound covers.
    """

    a: float
    b: float
    n: int
    mu: float
    window_s: float
    gamma_bar: float
    gamma_lambda: float
    c4: float
    chain: ChainBounds
    b_min: float
    valid: bool
    reason: str
    conventions: tuple[str, ...]
    covers: str

    def to_dict(self) -> dict[str, object]:
        """Flat keys with prefix ``paper_``."""
        d: dict[str, object] = {
            "paper_valid": bool(self.valid),
            "paper_reason": self.reason,
            "paper_a": self.a,
            "paper_b": self.b,
            "paper_n": self.n,
            "paper_mu": _num(self.mu),
            "paper_window_s": _num(self.window_s),
            "paper_gamma_bar": _num(self.gamma_bar),
            "paper_gamma_lambda_per_s": _num(self.gamma_lambda),
            "paper_c4": _num(self.c4),
            "paper_b_min": _num(self.b_min),
            "paper_rate_per_s": _num(self.rate),
            "paper_kappa1_formal": _num(self.chain.kappa1),
            "paper_conventions": "; ".join(self.conventions),
            "paper_covers": self.covers,
        }
        d.update(self.chain.to_dict("paper_"))
        return d


# ---------------------------------------------------------------------------- re-check


RECHECK_ARITHMETIC = (
    "floating point (numpy/LAPACK double precision) with stated allowances, not interval "
    "arithmetic: transition matrices by scipy.linalg.expm with no error bound; generalised "
    "eigenvalues inflated by 64 m eps (||M||/lambda_min(W) + |mu| cond(W)); enclosed norms by "
    "a factor 1 + 64 m eps (N + 1); Gramians by 64 m (j + 2) eps ||G||; a claim may exceed "
    "the recomputed rate by 1e-6 relative (docs/math.md, 'What the re-check is')"
)
"""What the re-check's arithmetic is, as every certificate states it (``*_recheck_arithmetic``)."""


@dataclass(frozen=True)
class RecheckReport:
    r"""Independent numpy re-check of a certificate (:mod:`fleetsync.verify.recheck`).

    The re-check rebuilds A(t) in the original coordinates x_TC = [xi; z] from the schedule
    and the gains alone, and recomputes from the certificate's matrices the constants it
    proves (never trusting the solver's numbers).

    Attributes
    ----------
    valid : bool
        Every LMI holds and the proved constants are at least as good as claimed.
    form : str
        "sampled", "pwl" or "p28".
    rate : float
        Decay rate proved by the matrices (1/s) (for "p28": 0).
    kappa1 : float
        Transient constant proved (dimensionless); for "p28" sqrt(c2/c1).
    kappa2 : float
        Input gain proved, w.r.t. sup ||alpha|| (NaN if no gain certificate was given).
    c1, c2, c3 : float
        Matrix bounds proved (c3 only for "p28").
    worst_margin : float
        Full state: recomputed rate minus claimed rate (1/s, >= 0 up to rounding when valid);
        (28): the recomputed c3.
    failures : tuple of str
        Human-readable reasons the certificate is invalid.
    """

    valid: bool
    form: str
    rate: float
    kappa1: float
    kappa2: float
    c1: float
    c2: float
    c3: float
    worst_margin: float
    failures: tuple[str, ...] = ()

    def to_dict(self, prefix: str = "recheck_") -> dict[str, object]:
        """Flat keys with ``prefix``."""
        return {
            f"{prefix}valid": bool(self.valid),
            f"{prefix}form": self.form,
            f"{prefix}rate_per_s": _num(self.rate),
            f"{prefix}kappa1": _num(self.kappa1),
            f"{prefix}kappa2": _num(self.kappa2),
            f"{prefix}c1": _num(self.c1),
            f"{prefix}c2": _num(self.c2),
            f"{prefix}c3": _num(self.c3),
            f"{prefix}worst_margin": _num(self.worst_margin),
            f"{prefix}failures": "; ".join(self.failures),
            f"{prefix}arithmetic": RECHECK_ARITHMETIC,
        }


# ------------------------------------------------------------------------ certificates


@dataclass(frozen=True, eq=False)
class ReducedCertificate(_ChainConstants):
    r"""SDP/Lyapunov certificate of (28) for phi' = -(a/b) Lbar(t) phi, and the chain on it.

    Attributes
    ----------
    valid : bool
        The P(t)-certificate passed its re-check AND (31) is solvable with its constants;
        only then is (22) proved.
    p_valid : bool
        The P(t)-certificate of (28) itself passed its re-check.
    reason : str
        Why the result is not valid, or "".
    chain : ChainBounds
        (31)-(35) with the certified c1, c2, c3 (NaN entries if p_valid is False).
    form, engine : str
        Certificate form ("sampled", "pwl") and how it was computed ("sdp", "lyapunov").
    knot_times : ndarray, shape (K+1,)
        Knots (s).
    p_knots : ndarray, shape (K+1, n-1, n-1)
        P at the knots in the coordinates of (27), phi in R^{n-1}.
    recheck : RecheckReport
    solve_time_s : float
    covers : str
    """

    valid: bool
    p_valid: bool
    reason: str
    chain: ChainBounds
    form: str
    engine: str
    knot_times: FloatArray
    p_knots: FloatArray
    recheck: RecheckReport
    solve_time_s: float
    covers: str

    def to_dict(self) -> dict[str, object]:
        """Flat keys with prefix ``sdp28_``."""
        d: dict[str, object] = {
            "sdp28_valid": bool(self.valid),
            "sdp28_p_valid": bool(self.p_valid),
            "sdp28_reason": self.reason,
            "sdp28_form": self.form,
            "sdp28_engine": self.engine,
            "sdp28_num_knots": int(self.knot_times.size),
            "sdp28_rate_per_s": _num(self.rate),
            "sdp28_solve_time_s": float(self.solve_time_s),
            "sdp28_covers": self.covers,
        }
        d.update(self.chain.to_dict("sdp28_"))
        d.update(self.recheck.to_dict("sdp28_recheck_"))
        return d


@dataclass(frozen=True, eq=False)
class FullStateCertificate:
    r"""Lyapunov certificate of the full error dynamics d/dt x_TC = A(t) x_TC + B alpha.

    Proves, for every solution, ||x_TC(t)|| <= kappa1 ||x_TC(0)|| e^{-rate t} +
    kappa2 sup_s ||alpha(s)|| (and ||alpha|| <= ||x_PF||, so (22) with these constants).
    The constants are those of the independent re-check (``recheck``), never the solver's.

    Attributes
    ----------
    valid : bool
        The re-check passed.
    reason : str
        Why it is not valid, or "".
    rate : float
        Certified decay rate lambda (1/s); NaN if not valid.
    floquet_rate : float
        The best rate any certificate can reach for this schedule (1/s): -ln rho(Phi)/period
        (periodic) or the decay rate of the final A (terminal), and at most b.
    kappa1, kappa2 : float
        Certified constants (NaN if not valid).
    form : str
        "sampled": V(t, x) = x^T Phi(t_{k+1}, t)^T W_{k+1} Phi(t_{k+1}, t) x e^{2 rate (...)}
        between knots, jumping down at knots (exact, from the transition matrices); "pwl":
        W(t) piecewise linear, LMI at both ends of every interval (docs/math.md).
    engine : str
        "sdp" (Clarabel), "lyapunov" (transition-matrix Lyapunov equations), or
        "mixed" (per block).
    knot_times : ndarray, shape (K+1,)
    w_knots : ndarray, shape (K+1, 2n-1, 2n-1)
        W at the knots in the original coordinates [xi; z].
    gain_rate : float
        Rate lambda_u (1/s) of the gain certificate used for kappa2.
    w_gain_knots : ndarray, shape (K+1, 2n-1, 2n-1)
        W of the gain certificate (empty if none).
    sigma : float
        The solver's gain LMI sigma (gain_form "pwl" only, else NaN); the re-check
        recomputes the sigma the LMI needs from the matrices and kappa2 uses that one.
    block_sizes : tuple of int
        Sizes of the invariant blocks certified separately (2 x dim of each Laplacian block,
        and 1 for the decoupled mean-speed mode).
    bisection_steps : int
        Rate candidates tried.
    solve_time_s : float
        Wall time of the whole certificate, re-check included (s).
    recheck : RecheckReport
    covers : str
    notes : tuple of str
        Settings that shaped the result.
    gain_form : str
        Form of the gain certificate ("pwl": gain LMI; "sampled": transition-matrix recursion).
    envelope : tuple of (float, float)
        Re-checked (rate, kappa1) pairs, by rate, this one's included: each proves
        ||x_TC(t)|| <= kappa1 ||x_TC(0)|| e^{-rate t} (alpha = 0), so the decay is below their
        minimum; faster rates come with larger kappa1. The pair above is the one (21) uses.
    """

    valid: bool
    reason: str
    rate: float
    floquet_rate: float
    kappa1: float
    kappa2: float
    form: str
    engine: str
    knot_times: FloatArray
    w_knots: FloatArray
    gain_rate: float
    w_gain_knots: FloatArray
    sigma: float
    block_sizes: tuple[int, ...]
    bisection_steps: int
    solve_time_s: float
    recheck: RecheckReport
    covers: str
    notes: tuple[str, ...] = field(default=())
    gain_form: str = "sampled"
    envelope: tuple[tuple[float, float], ...] = field(default=())

    @property
    def best_rate(self) -> float:
        """The fastest certified decay rate (1/s): the envelope's, or ``rate``."""
        return max((r for r, _ in self.envelope), default=self.rate)

    def to_dict(self) -> dict[str, object]:
        """Flat keys with prefix ``full_`` (arrays omitted; sizes reported)."""
        d: dict[str, object] = {
            "full_valid": bool(self.valid),
            "full_reason": self.reason,
            "full_rate_per_s": _num(self.rate),
            "full_floquet_rate_per_s": _num(self.floquet_rate),
            "full_rate_fraction_of_floquet": _num(
                self.rate / self.floquet_rate if self.floquet_rate > 0 else math.nan
            ),
            "full_best_rate_per_s": _num(self.best_rate),
            "full_best_rate_fraction_of_floquet": _num(
                self.best_rate / self.floquet_rate if self.floquet_rate > 0 else math.nan
            ),
            "full_envelope": "; ".join(
                f"rate {r:.4g} 1/s with kappa1 {k:.4g}" for r, k in self.envelope
            ),
            "full_kappa1": _num(self.kappa1),
            "full_kappa2": _num(self.kappa2),
            "full_form": self.form,
            "full_engine": self.engine,
            "full_num_knots": int(self.knot_times.size),
            "full_gain_form": self.gain_form,
            "full_gain_rate_per_s": _num(self.gain_rate),
            "full_sigma_solver": _num(self.sigma),
            "full_block_sizes": ",".join(str(s) for s in self.block_sizes),
            "full_bisection_steps": int(self.bisection_steps),
            "full_solve_time_s": float(self.solve_time_s),
            "full_covers": self.covers,
            "full_notes": "; ".join(self.notes),
        }
        d.update(self.recheck.to_dict("full_recheck_"))
        return d


# ------------------------------------------------------------------ (21) and Remark 6


@dataclass(frozen=True)
class AdmissibleError:
    r"""Bound (21) (docs/errata.md): the largest m = max(||x_TC(0)||, rho) for which (6)-(7) hold.

    Attributes
    ----------
    bound : float
        min of the three terms (dimensionless, like x_TC); 0 if the limits leave no room.
    speed_term, accel_term, combined_term : float
        min(1 - v_min/v_dmin, v_max/v_dmax - 1)/kappa; (sqrt(a_max/a_dmax) - 1)/kappa; the
        largest m with v_dmax (G kappa + g) m + a_dmax (1 + kappa m)^2 <= a_max.
    binding : str
        Which term is the smallest ("speed (6)", "acceleration (7), gamma_dot^2 term",
        "acceleration (7), combined").
    kappa : float
        kappa1 + g_alpha kappa2.
    g_gain : float
        G = sqrt(b^2 + (a ||L||_max)^2).
    x_tc0_norm, rho : float
        The mission's ||x_TC(0)|| and path-following bound (NaN if not given).
    meets : bool | None
        Whether max(x_tc0_norm, rho) <= bound (None if either was not given).
    """

    bound: float
    speed_term: float
    accel_term: float
    combined_term: float
    binding: str
    kappa: float
    g_gain: float
    x_tc0_norm: float
    rho: float
    meets: bool | None

    def to_dict(self, prefix: str = "") -> dict[str, object]:
        """Flat keys with ``prefix``."""
        return {
            f"{prefix}admissible_error": _num(self.bound),
            f"{prefix}admissible_speed_term": _num(self.speed_term),
            f"{prefix}admissible_accel_term": _num(self.accel_term),
            f"{prefix}admissible_combined_term": _num(self.combined_term),
            f"{prefix}admissible_binding": self.binding,
            f"{prefix}admissible_kappa": _num(self.kappa),
            f"{prefix}admissible_g_gain": _num(self.g_gain),
            f"{prefix}x_tc0_norm": _num(self.x_tc0_norm),
            f"{prefix}rho_m": _num(self.rho),
            f"{prefix}admissible_met": self.meets,
        }


@dataclass(frozen=True)
class SeparationBound:
    r"""Guaranteed separation (Remark 6): ||x_i - x_j|| >= E - sqrt(2) v_dmax sup||xi|| - sqrt(2) rho.

    Attributes
    ----------
    planned_separation_m : float
        E, or the certified minimum separation of the plan (m).
    xi_sup : float
        Bound on sup_t ||xi(t)|| <= kappa1 ||x_TC(0)|| + kappa2 g_alpha rho.
    timing_loss_m : float
        sqrt(2) v_dmax xi_sup (m).
    following_loss_m : float
        ||e_x,i|| + ||e_x,j|| <= sqrt(2) ||x_PF|| <= sqrt(2) rho (m).
    guaranteed_m : float
        planned - timing loss - following loss (m); <= 0 means no guarantee.
    required_clearance_m : float
        Smallest E for which the guarantee is at least ``min_separation_m`` (m).
    min_separation_m : float
        The physical separation asked for (m).
    """

    planned_separation_m: float
    xi_sup: float
    timing_loss_m: float
    following_loss_m: float
    guaranteed_m: float
    required_clearance_m: float
    min_separation_m: float

    def to_dict(self, prefix: str = "") -> dict[str, object]:
        """Flat keys with ``prefix``."""
        return {
            f"{prefix}planned_separation_m": _num(self.planned_separation_m),
            f"{prefix}xi_sup": _num(self.xi_sup),
            f"{prefix}timing_loss_m": _num(self.timing_loss_m),
            f"{prefix}following_loss_m": _num(self.following_loss_m),
            f"{prefix}guaranteed_separation_m": _num(self.guaranteed_m),
            f"{prefix}required_clearance_m": _num(self.required_clearance_m),
            f"{prefix}min_separation_m": _num(self.min_separation_m),
        }


@dataclass(frozen=True, eq=False)
class TuningResult:
    r"""Gains found by :func:`fleetsync.verify.tuning.tune_gains`.

    Attributes
    ----------
    a, b, delta : float
        Best gains (delta in m/s).
    objective : str
        "admissible_error", "separation" or "rate".
    value : float
        Objective value at the best gains (for "separation" Remark 6's bound, guaranteed
        only if ``admissible.meets``).
    certificate : FullStateCertificate
        Certificate at the best gains.
    admissible : AdmissibleError
        Bound (21) at the best gains.
    evaluated : int
        Gain candidates certified.
    history : ndarray, shape (evaluated, 4)
        Rows (a, b, delta, objective value) in evaluation order (NaN where no certificate).
    at_edge : tuple of str
        The best gains that sit on the edge of the search (the optimum may lie beyond).
    """

    a: float
    b: float
    delta: float
    objective: str
    value: float
    certificate: FullStateCertificate
    admissible: AdmissibleError
    evaluated: int
    history: FloatArray
    at_edge: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, object]:
        """Flat keys with prefix ``tuned_``."""
        d: dict[str, object] = {
            "tuned_at_edge": "; ".join(self.at_edge),
            "tuned_a": self.a,
            "tuned_b": self.b,
            "tuned_delta_m_per_s": self.delta,
            "tuned_objective": self.objective,
            "tuned_value": _num(self.value),
            "tuned_evaluated": int(self.evaluated),
        }
        d.update({f"tuned_{k}": v for k, v in self.certificate.to_dict().items()})
        d.update(self.admissible.to_dict("tuned_"))
        return d
