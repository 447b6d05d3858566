r"""Scenario bounds: a bound from N independent samples, with a stated probability.

Where no proof bounds a quantity of the flown system (the tracking error of the SE(3)
controller under random disturbances), the largest value over N independent, identically
distributed draws is a bound with a probability: for any distribution, the next draw
exceeds the maximum of N draws with probability at most epsilon, except on a set of
samples of probability at most

.. math:: \beta = (1 - \epsilon)^N

(the order statistic argument of the scenario approach: Campi & Garatti, "The exact
feasibility of randomized solutions of uncertain convex programs", SIAM J. Optim. 2008, with
one decision variable, the bound itself). So

.. math:: N \ge \frac{\ln \beta}{\ln(1 - \epsilon)}

draws give "P(next > max) <= epsilon at confidence 1 - beta"; N = 299 for epsilon = 1 %,
beta = 5 %. The statement is about the distribution the draws come from (the mission's
disturbance model and initial states), nothing else: a disturbance outside that model is not
covered.

Examples
--------
>>> scenario_size(0.01, 0.95)
299
>>> round(scenario_epsilon(299, 0.95), 4)
0.01
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["ScenarioBound", "scenario_bound", "scenario_epsilon", "scenario_size"]


def _check(epsilon: float, confidence: float) -> None:
    if not (0.0 < epsilon < 1.0):
        raise ValueError(f"epsilon must be in (0, 1), got {epsilon!r}")
    if not (0.0 < confidence < 1.0):
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")


def scenario_size(epsilon: float, confidence: float) -> int:
    r"""The fewest independent draws N whose maximum is exceeded with probability <= epsilon.

    Parameters
    ----------
    epsilon : float
        Probability that the next draw exceeds the bound, in (0, 1).
    confidence : float
        1 - beta: the probability, over the N draws, that the statement holds, in (0, 1).

    Returns
    -------
    int
        :math:`N = \lceil \ln\beta / \ln(1 - \epsilon) \rceil`.
    """
    _check(epsilon, confidence)
    n = math.log(1.0 - confidence) / math.log1p(-epsilon)
    # a hair of rounding must not add a draw: ln(0.05)/ln(0.99) = 298.07..., ceil 299
    return max(1, math.ceil(n - 1e-9))


def scenario_epsilon(flights: int, confidence: float) -> float:
    r"""The epsilon that N draws give at a confidence: :math:`1 - \beta^{1/N}`.

    Parameters
    ----------
    flights : int
        Number of independent draws, >= 1.
    confidence : float
        1 - beta, in (0, 1).

    Returns
    -------
    float
        The exceedance probability the maximum of the draws is certified for.
    """
    if flights < 1:
        raise ValueError(f"flights must be >= 1, got {flights!r}")
    _check(0.5, confidence)
    return float(-math.expm1(math.log(1.0 - confidence) / flights))


@dataclass(frozen=True)
class ScenarioBound:
    """A bound from independent draws, with the probability it is stated with.

    Attributes
    ----------
    value : float
        The largest of the draws.
    flights : int
        The number of independent draws N.
    epsilon : float
        P(next draw > value) <= epsilon ...
    confidence : float
        ... at this confidence (1 - beta) over the draws.
    worst : int
        Index of the draw that gave ``value``.
    """

    value: float
    flights: int
    epsilon: float
    confidence: float
    worst: int

    def describe(self) -> str:
        """``with probability >= 99 % at confidence 95 % (299 flights), for this model``."""
        return (
            f"with probability >= {100 * (1 - self.epsilon):.4g} % at confidence "
            f"{100 * self.confidence:.4g} % ({self.flights} independent flights), for this "
            "disturbance model"
        )


def scenario_bound(draws: ArrayLike, confidence: float) -> ScenarioBound:
    """The maximum of independent draws as a scenario bound (module docstring).

    Parameters
    ----------
    draws : (N,) array_like
        One value per independent draw (e.g. the fleet's largest position error of each
        flight, m); finite.
    confidence : float
        1 - beta, in (0, 1).

    Returns
    -------
    ScenarioBound
        Its ``epsilon`` is what N draws certify at ``confidence``.
    """
    d = np.asarray(draws, dtype=float)
    if d.ndim != 1 or d.size == 0 or not np.all(np.isfinite(d)):
        raise ValueError(f"draws must be a non-empty finite 1-D array, got shape {d.shape}")
    worst = int(np.argmax(d))
    return ScenarioBound(
        value=float(d[worst]),
        flights=int(d.size),
        epsilon=scenario_epsilon(d.size, confidence),
        confidence=float(confidence),
        worst=worst,
    )
