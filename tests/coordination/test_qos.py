"""QoS (17): the exact mu of a schedule, and the running estimate of Fig. 5."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.coordination.graphs import laplacian, projected_laplacian
from fleetsync.coordination.qos import QoS, mu_exact, mu_hat

N = 4
MATCHING_A = np.zeros((N, N))
MATCHING_B = np.zeros((N, N))
for i, j in [(0, 1), (2, 3)]:
    MATCHING_A[i, j] = MATCHING_A[j, i] = 1.0
for i, j in [(1, 2), (3, 0)]:
    MATCHING_B[i, j] = MATCHING_B[j, i] = 1.0


def _brute_window_value(times, laps, start, window, n_sub=4000):
    """lambda_min of the window average by midpoint quadrature (no use of the exact integral)."""
    tau = start + (np.arange(n_sub) + 0.5) * window / n_sub
    s = np.clip(np.searchsorted(times, tau, side="right") - 1, 0, len(laps) - 1)
    lbar = projected_laplacian(laps[s]).mean(axis=0)
    n = laps.shape[-1]
    return np.linalg.eigvalsh(lbar / n)[0]


def _lambda_min_of_average(window_integral, window):
    n = window_integral.shape[-1]
    return np.linalg.eigvalsh(projected_laplacian(window_integral) / (n * window))[0]


def test_all_to_all_has_mu_one() -> None:
    n = 8
    lap = laplacian(np.ones((n, n)))
    qos = mu_exact([0.0, 10.0], lap[None], 1.0)
    assert isinstance(qos, QoS)
    assert qos.mu == pytest.approx(1.0, abs=1e-12)
    t = np.linspace(0.0, 5.0, 501)
    est = mu_hat(t, np.ones((t.size, n, n), dtype=bool), 1.0)
    assert np.all(np.isnan(est[t < 1.0 - 1e-9]))
    np.testing.assert_allclose(est[t >= 1.0 - 1e-9], 1.0, atol=1e-12)


def test_alternating_disconnected_graphs() -> None:
    # each matching alone is disconnected; their union (a 4-cycle) is connected
    times = np.arange(0.0, 9.0, 1.0)
    laps = laplacian(np.stack([MATCHING_A, MATCHING_B] * 4))
    covering = mu_exact(times, laps, 2.0, extension="periodic")
    # a window of two phases always holds one of each: (1/(nT)) T/2 (L_A + L_B) = cycle / (2n)
    cycle_gap = 2.0  # second-smallest Laplacian eigenvalue of the 4-cycle
    assert covering.mu == pytest.approx(cycle_gap / (2 * N), rel=1e-12)
    short = mu_exact(times, laps, 0.5, extension="periodic")
    assert short.mu == pytest.approx(0.0, abs=1e-12)
    assert short.window_s == 0.5
    # finite mission with the last matching held forever: long windows see one graph only
    held = mu_exact(times, laps, 2.0, extension="hold")
    assert held.mu == pytest.approx(0.0, abs=1e-12)
    assert held.t_at >= times[-1] - 2.0 - 1e-12
    inside = mu_exact(times, laps, 2.0, extension="none")
    assert inside.mu == pytest.approx(covering.mu, rel=1e-12)


def test_mu_hat_of_the_alternating_schedule() -> None:
    dt = 0.01
    t = np.arange(0.0, 6.0 + dt / 2, dt)
    phase = (np.floor(t + 1e-9) % 2).astype(int)
    adj = np.where(phase[:, None, None] == 0, MATCHING_A, MATCHING_B)
    est = mu_hat(t, adj, 2.0)
    full = t >= 2.0 - 1e-9
    assert np.all(np.isnan(est[~full]))
    np.testing.assert_allclose(est[full], 2.0 / (2 * N), rtol=1e-9)
    # T = 0.5 s: a window inside one phase sees a disconnected graph; the window [0.75, 1.25]
    # sees each matching for T/2: (1/(nT)) (T/2) L_cycle, lambda_min = 2 / (2n) = 0.25
    half = mu_hat(t, adj, 0.5)
    assert half[np.argmin(np.abs(t - 0.9))] == pytest.approx(0.0, abs=1e-12)
    assert half[np.argmin(np.abs(t - 1.25))] == pytest.approx(0.25, rel=1e-9)
    assert np.nanmin(half) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("extension", ["hold", "none", "periodic"])
def test_infimum_where_the_window_end_meets_a_switch(extension: str) -> None:
    # n = 2: (1/(nT)) int Lbar is the window average of the link weight w(t). With w = 1, 0, 5
    # on [0, 2), [2, 3), [3, 4) and T = 1.5 the least average, 1/3, is over [1.5, 3]: the
    # window start is no switching time, its end is (t_3 - T), and every window starting at a
    # switching time averages at least 2/3.
    link = np.array([[0.0, 1.0], [1.0, 0.0]])
    laps = laplacian(np.stack([1.0 * link, 0.0 * link, 5.0 * link]))
    qos = mu_exact([0.0, 2.0, 3.0, 4.0], laps, 1.5, extension=extension)
    assert qos.mu == pytest.approx(1.0 / 3.0, rel=1e-12)
    assert qos.t_at == pytest.approx(1.5, abs=1e-12)


@st.composite
def schedules(draw):
    n = draw(st.integers(2, 5))
    s_count = draw(st.integers(1, 6))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    durations = rng.uniform(0.1, 2.0, s_count)
    times = np.concatenate([[0.0], np.cumsum(durations)])
    adj = (rng.random((s_count, n, n)) < 0.7) * rng.uniform(0.0, 1.0, (s_count, n, n))
    adj = np.triu(adj, 1) + np.swapaxes(np.triu(adj, 1), 1, 2)
    window = float(rng.uniform(0.05, 1.2) * times[-1])
    return times, laplacian(adj), window


@settings(max_examples=60, deadline=None)
@given(sched=schedules(), extension=st.sampled_from(["hold", "none", "periodic"]))
def test_mu_exact_is_the_infimum_over_a_fine_scan(sched, extension) -> None:
    times, laps, window = sched
    t_end = times[-1]
    if extension == "none" and window > t_end:
        with pytest.raises(ValueError, match="window_s"):
            mu_exact(times, laps, window, extension=extension)
        return
    qos = mu_exact(times, laps, window, extension=extension)
    if extension == "none":
        starts = np.linspace(0.0, t_end - window, 1501)
    elif extension == "hold":
        starts = np.linspace(0.0, t_end + window, 1501)
    else:
        starts = np.linspace(0.0, t_end, 1501)
    if extension == "periodic":
        reps = int(np.ceil(window / t_end)) + 2
        ext_times = np.concatenate([times[:-1] + k * t_end for k in range(reps)] + [[reps * t_end]])
        ext_laps = np.concatenate([laps] * reps)
    else:
        ext_times, ext_laps = times, laps

    # every scanned window, integrated independently: overlap of [start, start + T] with each
    # interval (the last one open-ended when the final graph is held)
    seg_lo = ext_times[:-1]
    seg_hi = ext_times[1:].copy()
    if extension != "none":
        seg_hi[-1] = np.inf
    lo = np.maximum(starts[:, None], seg_lo[None])
    hi = np.minimum(starts[:, None] + window, seg_hi[None])
    overlap = np.clip(hi - lo, 0.0, None)  # (M, S)
    w = np.einsum("ms,sij->mij", overlap, ext_laps)
    scan = np.array([_lambda_min_of_average(wk, window) for wk in w])
    # no window is below mu (up to rounding), and the fine scan comes down to mu
    assert scan.min() >= qos.mu - 1e-9
    step = starts[1] - starts[0]
    lipschitz = 2 * np.abs(laps).sum(axis=(1, 2)).max() / (laps.shape[-1] * window)
    assert scan.min() - qos.mu <= lipschitz * step + 1e-9
    # the reported window really has value mu (checked by quadrature, independently)
    brute = _brute_window_value(ext_times, ext_laps, qos.t_at, window)
    assert brute == pytest.approx(qos.mu, abs=1e-3 * max(1.0, abs(qos.mu)))
    assert -1e-12 <= qos.mu <= 1.0 + 1e-12  # weights <= 1 give ||Lbar|| <= n


@settings(max_examples=20, deadline=None)
@given(sched=schedules())
def test_mu_hat_on_a_sampled_schedule_never_goes_below_mu_exact(sched) -> None:
    times, laps, window = sched
    if window > times[-1]:
        window = 0.9 * times[-1]
    # sample on a grid that contains every switching time, so the hold is exact
    t = np.unique(np.concatenate([np.linspace(0, times[-1], 301), times]))
    seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(laps) - 1)
    adj = -laps[seg]  # off-diagonal weights; laplacian() ignores the diagonal
    est = mu_hat(t, adj, window)
    qos = mu_exact(times, laps, window, extension="none")
    assert np.nanmin(est) >= qos.mu - 1e-9


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(2, 5),
    runs=st.lists(st.tuples(st.integers(0, 3), st.integers(1, 12)), min_size=1, max_size=8),
    seed=st.integers(0, 2**32 - 1),
    window_fraction=st.floats(0.01, 1.0),
)
def test_mu_hat_is_every_window_of_the_held_samples_integrated(n, runs, seed, window_fraction):
    # runs of equal samples drawn from a pool of four graphs, on uneven sample times: each
    # window is integrated here sample by sample (the hold of [t_j, t_j+1)), not by pieces
    rng = np.random.default_rng(seed)
    pool = (rng.random((4, n, n)) < 0.6) * rng.uniform(0.0, 1.0, (4, n, n))
    pool = np.triu(pool, 1) + np.swapaxes(np.triu(pool, 1), 1, 2)
    adj = np.concatenate([np.repeat(pool[g][None], k, axis=0) for g, k in runs] + [pool[:1]])
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 0.3, adj.shape[0] - 1))])
    window = max(window_fraction * (t[-1] - t[0]), 1e-3)
    est = mu_hat(t, adj, window)
    laps = laplacian(adj[:-1])
    for k, t_k in enumerate(t):
        lo = t_k - window
        if lo < t[0] - 1e-9:
            assert np.isnan(est[k])
            continue
        overlap = np.clip(np.minimum(t[1:], t_k) - np.maximum(t[:-1], max(lo, t[0])), 0, None)
        expected = _lambda_min_of_average(np.einsum("j,jab->ab", overlap, laps), window)
        assert est[k] == pytest.approx(expected, abs=1e-12)


def test_bad_input_raises() -> None:
    lap = laplacian(np.ones((3, 3)))[None]
    with pytest.raises(ValueError, match="window_s"):
        mu_exact([0.0, 1.0], lap, 0.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        mu_exact([1.0, 0.0], lap, 0.5)
    with pytest.raises(ValueError, match="laplacians"):
        mu_exact([0.0, 1.0, 2.0], lap, 0.5)
    with pytest.raises(ValueError, match="not a Laplacian"):
        mu_exact([0.0, 1.0], np.ones((1, 3, 3)), 0.5)
    with pytest.raises(ValueError, match="extension"):
        mu_exact([0.0, 1.0], lap, 0.5, extension="loop")
    with pytest.raises(ValueError, match="longer than the recorded history"):
        mu_hat(np.linspace(0, 1, 11), np.ones((11, 3, 3)), 2.0)
    with pytest.raises(ValueError, match="adjacency_history"):
        mu_hat(np.linspace(0, 1, 11), np.ones((10, 3, 3)), 0.5)
