r"""Bounded input disturbances on total thrust and body moments (Section V-C), per vehicle.

A disturbance adds d(t) = [d_f, d_M1, d_M2, d_M3] (N, N m) to the wrench the rotors produce
(after saturation). It is the sum of three parts, any of which may be zero:

.. math::
    d(t) = c + A \odot \sin(\omega t + \phi) + r(t)

with c constant, a sinusoid of amplitude A, and r(t) a seeded random signal that interpolates
linearly between values drawn uniformly in [-r_max, r_max] every ``random_period_s`` (held at
the last value after the table ends). Hence |d_k(t)| <= |c_k| + A_k + r_max,k for all t
(:meth:`InputDisturbance.bound`), which is what the path-following bound (14) needs: bounded,
not small.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from fleetsync.following import _so3 as so3

__all__ = [
    "DisturbanceArrays",
    "InputDisturbance",
    "constant_disturbance",
    "disturbance_core",
    "disturbance_kernel",
    "no_disturbance",
    "random_disturbance",
    "sinusoidal_disturbance",
]


def _finite(value: ArrayLike, name: str) -> NDArray[np.float64]:
    a = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return a


def _wrench(thrust: ArrayLike, moment: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    f = _finite(thrust, f"{name} thrust")
    m = _finite(moment, f"{name} moment")
    try:
        f = np.broadcast_to(f, (n,))
        m = np.broadcast_to(m, (n, 3))
    except ValueError:
        raise ValueError(
            f"{name}: thrust must broadcast to ({n},) and moment to ({n}, 3), "
            f"got {np.shape(thrust)} and {np.shape(moment)}"
        ) from None
    return np.ascontiguousarray(np.column_stack([f, m]))


def _frozen(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


class DisturbanceArrays(NamedTuple):
    """An :class:`InputDisturbance` as :func:`disturbance_kernel` takes it (one argument).

    constant, amplitude, angular_frequency (rad/s), phase (rad): (n, 4); period: the knot
    spacing of the random part (s); table: (U, n, 4) random values at the knots.
    """

    constant: NDArray[np.float64]
    amplitude: NDArray[np.float64]
    angular_frequency: NDArray[np.float64]
    phase: NDArray[np.float64]
    period: float
    table: NDArray[np.float64]


@dataclass(frozen=True)
class InputDisturbance:
    """Disturbance wrench d(t) for n vehicles (module docstring); channel order [f, M1, M2, M3].

    Attributes
    ----------
    constant : ndarray (n, 4)
    amplitude : ndarray (n, 4)
        >= 0.
    angular_frequency_rad_s : ndarray (n, 4)
    phase_rad : ndarray (n, 4)
    random_period_s : float
        Knot spacing of the random part (s), > 0.
    random_table : ndarray (U, n, 4)
        Random values at t = k random_period_s; U >= 1 (zeros for no random part).
    """

    constant: NDArray[np.float64]
    amplitude: NDArray[np.float64]
    angular_frequency_rad_s: NDArray[np.float64]
    phase_rad: NDArray[np.float64]
    random_period_s: float
    random_table: NDArray[np.float64]

    def __post_init__(self) -> None:
        c = np.asarray(self.constant, dtype=float)
        if c.ndim != 2 or c.shape[1] != 4 or c.shape[0] < 1:
            raise ValueError(f"constant must have shape (n, 4), got {c.shape}")
        n = c.shape[0]
        for name in ("constant", "amplitude", "angular_frequency_rad_s", "phase_rad"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (n, 4) or not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be finite with shape ({n}, 4), got {a.shape}")
            object.__setattr__(self, name, _frozen(a))
        if np.any(self.amplitude < 0):
            raise ValueError("amplitude must be >= 0")
        table = np.asarray(self.random_table, dtype=float)
        if table.ndim != 3 or table.shape[1:] != (n, 4) or table.shape[0] < 1:
            raise ValueError(f"random_table must have shape (U, {n}, 4), got {table.shape}")
        if not np.all(np.isfinite(table)):
            raise ValueError("random_table must be finite")
        object.__setattr__(self, "random_table", _frozen(table))
        if not (math.isfinite(self.random_period_s) and self.random_period_s > 0):
            raise ValueError(f"random_period_s must be > 0, got {self.random_period_s}")

    @property
    def n(self) -> int:
        return int(self.constant.shape[0])

    def bound(self) -> NDArray[np.float64]:
        """Upper bound (n, 4) on |d_k(t)| over all t, per vehicle and channel."""
        return np.abs(self.constant) + self.amplitude + np.abs(self.random_table).max(axis=0)

    def evaluate(self, t: float) -> NDArray[np.float64]:
        """d(t), shape (n, 4)."""
        out = np.empty((self.n, 4))
        disturbance_kernel(float(t), self.kernel_arrays(), out)
        return out

    def kernel_arrays(self) -> DisturbanceArrays:
        """The arrays :func:`disturbance_kernel` takes, as one :class:`DisturbanceArrays`."""
        return DisturbanceArrays(
            self.constant,
            self.amplitude,
            self.angular_frequency_rad_s,
            self.phase_rad,
            float(self.random_period_s),
            self.random_table,
        )

    def __add__(self, other: InputDisturbance) -> InputDisturbance:
        """Sum of two disturbances (bounds add). Random parts must share a period."""
        if not isinstance(other, InputDisturbance):
            return NotImplemented
        if other.n != self.n:
            raise ValueError(f"cannot add disturbances for {self.n} and {other.n} vehicles")
        if np.any(self.amplitude * other.amplitude > 0):
            raise ValueError("cannot add two sinusoids on the same channel; build one instead")
        pick = self.amplitude > 0
        t1, t2 = self.random_table, other.random_table
        if t1.shape[0] > 1 and t2.shape[0] > 1 and self.random_period_s != other.random_period_s:
            raise ValueError("random parts must share random_period_s to be added")
        period = self.random_period_s if t1.shape[0] > 1 else other.random_period_s
        u = max(t1.shape[0], t2.shape[0])

        def pad(t: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.concatenate([t, np.repeat(t[-1:], u - t.shape[0], axis=0)])

        return InputDisturbance(
            constant=self.constant + other.constant,
            amplitude=np.where(pick, self.amplitude, other.amplitude),
            angular_frequency_rad_s=np.where(
                pick, self.angular_frequency_rad_s, other.angular_frequency_rad_s
            ),
            phase_rad=np.where(pick, self.phase_rad, other.phase_rad),
            random_period_s=period,
            random_table=pad(t1) + pad(t2),
        )


def no_disturbance(n: int) -> InputDisturbance:
    """d(t) = 0 for n vehicles."""
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    z = np.zeros((n, 4))
    return InputDisturbance(z, z, z, z, 1.0, np.zeros((1, n, 4)))


def constant_disturbance(n: int, thrust_n: ArrayLike, moment_nm: ArrayLike) -> InputDisturbance:
    """Constant d = [thrust_n, moment_nm]; thrust broadcasts to (n,), moment to (n, 3)."""
    base = no_disturbance(n)
    return InputDisturbance(
        _wrench(thrust_n, moment_nm, n, "constant_disturbance"),
        base.amplitude,
        base.angular_frequency_rad_s,
        base.phase_rad,
        1.0,
        base.random_table,
    )


def sinusoidal_disturbance(
    n: int,
    thrust_amplitude_n: ArrayLike,
    moment_amplitude_nm: ArrayLike,
    frequency_hz: ArrayLike,
    phase_rad: ArrayLike = 0.0,
) -> InputDisturbance:
    """d_k(t) = A_k sin(2 pi f_k t + phi_k); frequency and phase broadcast to (n, 4)."""
    amp = _wrench(thrust_amplitude_n, moment_amplitude_nm, n, "sinusoidal_disturbance")
    if np.any(amp < 0):
        raise ValueError("sinusoidal_disturbance: amplitudes must be >= 0")
    try:
        freq = np.broadcast_to(np.asarray(frequency_hz, dtype=float), (n, 4))
        phase = np.broadcast_to(np.asarray(phase_rad, dtype=float), (n, 4))
    except ValueError:
        raise ValueError(
            f"frequency_hz and phase_rad must broadcast to ({n}, 4), "
            f"got {np.shape(frequency_hz)} and {np.shape(phase_rad)}"
        ) from None
    if np.any(freq < 0) or not np.all(np.isfinite(freq)):
        raise ValueError(f"frequency_hz must be finite and >= 0, got {freq.tolist()}")
    base = no_disturbance(n)
    return InputDisturbance(base.constant, amp, 2 * np.pi * freq, phase, 1.0, base.random_table)


def random_disturbance(
    n: int,
    thrust_bound_n: ArrayLike,
    moment_bound_nm: ArrayLike,
    *,
    duration_s: float,
    period_s: float = 0.1,
    seed: int = 0,
) -> InputDisturbance:
    """Seeded random d(t) within |d_k| <= bound_k, linear between knots every ``period_s``.

    Parameters
    ----------
    n : int
    thrust_bound_n : array_like, broadcast to (n,)
    moment_bound_nm : array_like, broadcast to (n, 3)
    duration_s : float
        Time covered by the table (s); after it the last value is held.
    period_s : float
        Knot spacing (s).
    seed : int
        numpy Generator seed: the same seed gives the same signal.
    """
    bound = _wrench(thrust_bound_n, moment_bound_nm, n, "random_disturbance")
    if np.any(bound < 0):
        raise ValueError("random_disturbance: bounds must be >= 0")
    if not (math.isfinite(duration_s) and duration_s >= 0):
        raise ValueError(f"duration_s must be >= 0, got {duration_s}")
    if not (math.isfinite(period_s) and period_s > 0):
        raise ValueError(f"period_s must be > 0, got {period_s}")
    knots = math.ceil(duration_s / period_s) + 2
    rng = np.random.default_rng(seed)
    table = rng.uniform(-1.0, 1.0, size=(knots, n, 4)) * bound
    base = no_disturbance(n)
    return InputDisturbance(
        base.constant, base.amplitude, base.angular_frequency_rad_s, base.phase_rad, period_s, table
    )


@njit(cache=True)
def disturbance_kernel(t, d, out):
    """d(t) (module docstring) for every vehicle into ``out`` (n, 4), at time t (s).

    ``d`` is a :class:`DisturbanceArrays` (:meth:`InputDisturbance.kernel_arrays`).
    """
    disturbance_core(t, d, out)


@njit(**so3.INTERNAL)
def disturbance_core(t, d, out):
    """:func:`disturbance_kernel` for compiled callers (no Python wrapper compiled)."""
    constant = d.constant
    table = d.table
    period = d.period
    n = constant.shape[0]
    u = table.shape[0]
    s = t / period
    if s < 0.0:
        s = 0.0
    k = int(s)  # s >= 0, so truncation is floor
    if k >= u - 1:
        k = u - 1
        frac = 0.0
    else:
        frac = s - k
    k1 = k + 1 if k + 1 < u - 1 else u - 1  # min(), without compiling the builtin
    for i in range(n):
        for c in range(4):
            value = constant[i, c] + (1.0 - frac) * table[k, i, c] + frac * table[k1, i, c]
            a = d.amplitude[i, c]
            if a != 0.0:
                value += a * math.sin(d.angular_frequency[i, c] * t + d.phase[i, c])
            out[i, c] = value
