"""The decay envelope of a full-state certificate: faster rates, each with its own kappa1."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.coordination.graphs import q_matrix
from fleetsync.verify.certificate import LaplacianSchedule
from fleetsync.verify.recheck import dynamics_matrix
from fleetsync.verify.sdp_full import certify_full_state


def _random_periodic(seed: int, n: int) -> tuple[LaplacianSchedule, float, float]:
    rng = np.random.default_rng(seed)
    k = int(rng.integers(3, 8))
    adj = np.triu((rng.random((k, n, n)) < 0.5).astype(float), 1)
    adj = adj + np.swapaxes(adj, 1, 2)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 0.4, k))])
    return LaplacianSchedule.from_adjacency(times, adj, "periodic"), rng.uniform(0.5, 3), 3.0


def _transition_norms(schedule: LaplacianSchedule, a: float, b: float, periods: int):
    """||Phi(t, 0)|| at 20 points per interval over ``periods`` periods (exact exponentials)."""
    q = q_matrix(schedule.n)
    phi = np.eye(2 * schedule.n - 1)
    ts, norms = [0.0], [1.0]
    for p in range(periods):
        for s, lap in enumerate(schedule.laplacians):
            t0, h = schedule.switch_times[s], schedule.durations[s]
            step = sla.expm(dynamics_matrix(lap, a, b, q) * h / 20)
            for j in range(20):
                phi = step @ phi
                ts.append(p * schedule.period + t0 + (j + 1) * h / 20)
                norms.append(float(np.linalg.norm(phi, 2)))
    return np.array(ts), np.array(norms)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.sampled_from([3, 4, 5]))
def test_every_envelope_pair_bounds_the_true_transition(seed: int, n: int) -> None:
    schedule, a, b = _random_periodic(seed, n)
    cert = certify_full_state(schedule, a, b, kappa1_max=3.0)  # a tight cap: a real trade-off
    if not cert.valid:
        return  # not exponentially stable: nothing to bound
    assert (cert.rate, cert.kappa1) in cert.envelope
    assert cert.best_rate >= 0.95 * cert.floquet_rate * (1 - 1e-6) or cert.rate == cert.best_rate
    ts, norms = _transition_norms(schedule, a, b, periods=4)
    for rate, kappa1 in cert.envelope:
        assert np.all(norms <= kappa1 * np.exp(-rate * ts) * (1 + 1e-9)), (rate, kappa1)
    rates = [r for r, _ in cert.envelope]
    kappas = [k for _, k in cert.envelope]
    assert rates == sorted(rates)
    assert kappas[-1] >= kappas[0]  # the faster decay costs a larger kappa1


def test_a_cap_no_certificate_meets_is_rescued_uncapped_and_says_so() -> None:
    schedule, a, b = _random_periodic(3, 4)
    capped = certify_full_state(schedule, a, b, kappa1_max=1.0001, envelope=())
    assert not capped.valid and "kappa1 <=" in capped.reason
    rescued = certify_full_state(schedule, a, b, kappa1_max=1.0001)
    assert rescued.valid and rescued.kappa1 > 1.0001
    assert any("uncapped" in note for note in rescued.notes)


def test_a_disconnected_terminal_graph_is_reported_unstable_not_a_kappa1_failure():
    """A network that ends split in two (a triangle and a lone vehicle, held for ever) has a
    zero eigenvalue, which rounding returns as +3e-16 here: that is no decay rate to search
    under, and the reason must say so rather than blame kappa1_max."""
    from fleetsync.coordination.graphs import laplacian

    first = np.array([[0, 0, 1, 1], [0, 0, 1, 1], [1, 1, 0, 0], [1, 1, 0, 0]], dtype=float)
    split = np.array([[0, 1, 1, 0], [1, 0, 1, 0], [1, 1, 0, 0], [0, 0, 0, 0]], dtype=float)
    laps = laplacian(np.stack([first, split]))
    schedule = LaplacianSchedule(np.array([0.0, 1.0, 2.0]), laps, "terminal")
    cert = certify_full_state(schedule, 2.725685880011981, 1.9086303741335189)
    assert not cert.valid
    assert "not exponentially stable" in cert.reason and "kappa1" not in cert.reason
