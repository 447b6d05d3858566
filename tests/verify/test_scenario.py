"""Scenario bounds: N draws give P(next > max) <= epsilon at confidence 1 - beta."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fleetsync.verify.scenario import scenario_bound, scenario_epsilon, scenario_size

probabilities = st.floats(min_value=1e-4, max_value=0.5)
confidences = st.floats(min_value=0.5, max_value=0.9999)


@given(probabilities, confidences)
def test_the_size_is_the_smallest_that_holds(epsilon, confidence):
    n = scenario_size(epsilon, confidence)
    # (1 - eps)^N is the probability that N draws all fall below the (1 - eps)-quantile
    assert (1 - epsilon) ** n <= (1 - confidence) * (1 + 1e-9)
    if n > 1:
        assert (1 - epsilon) ** (n - 1) > (1 - confidence) * (1 - 1e-9)


@given(st.integers(min_value=1, max_value=10_000), confidences)
def test_epsilon_inverts_the_size(flights, confidence):
    epsilon = scenario_epsilon(flights, confidence)
    assert math.isclose((1 - epsilon) ** flights, 1 - confidence, rel_tol=1e-9)
    assert scenario_size(epsilon, confidence) <= flights


def test_the_figures_of_the_design():
    assert scenario_size(0.01, 0.95) == 299
    assert scenario_size(0.05, 0.95) == 59


def test_the_bound_holds_at_its_confidence_on_an_independent_distribution():
    """Uniform draws: the next draw exceeds max M with probability 1 - M exactly, so the
    statement fails (1 - M > epsilon) in a fraction beta of the campaigns."""
    epsilon, confidence = 0.05, 0.9
    n = scenario_size(epsilon, confidence)
    rng = np.random.default_rng(1)
    campaigns = rng.uniform(size=(20_000, n))
    bounds = [scenario_bound(c, confidence) for c in campaigns[:50]]
    assert all(b.flights == n and b.epsilon <= epsilon for b in bounds)
    failed = np.mean(1.0 - campaigns.max(axis=1) > epsilon)
    beta = (1 - epsilon) ** n
    assert beta <= 1 - confidence
    # binomial standard error of 20 000 campaigns: about 0.002
    assert abs(failed - beta) < 0.01
    assert failed <= (1 - confidence) + 0.01


def test_the_worst_draw_is_named():
    b = scenario_bound([0.1, 0.4, 0.2], 0.95)
    assert (b.value, b.worst, b.flights) == (0.4, 1, 3)
    assert "3 independent flights" in b.describe()


@pytest.mark.parametrize("bad", [[], [1.0, float("nan")], [[1.0]]])
def test_bad_draws_are_refused(bad):
    with pytest.raises(ValueError, match="draws"):
        scenario_bound(bad, 0.95)


@pytest.mark.parametrize(("epsilon", "confidence"), [(0.0, 0.9), (1.0, 0.9), (0.1, 1.0)])
def test_bad_probabilities_are_refused(epsilon, confidence):
    with pytest.raises(ValueError):
        scenario_size(epsilon, confidence)
