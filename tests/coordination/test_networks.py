"""Network models: the numba kernel equals the numpy reference, and each model's semantics."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.coordination.law import coordination_acceleration, coordination_acceleration_delayed
from fleetsync.coordination.networks import (
    AllToAll,
    Delayed,
    Lossy,
    NetworkModel,
    RangeLimited,
    Scheduled,
    adjacency_kernel,
    adjacency_series,
)

DURATION = 6.0


def _random_schedule(rng: np.random.Generator, n: int, directed: bool) -> Scheduled:
    n_seg = int(rng.integers(1, 5))
    times = np.concatenate([[0.0], np.sort(rng.uniform(0.1, DURATION, n_seg))])
    times = np.unique(times)
    edges = []
    for _ in range(times.size - 1):
        pairs = [(i, j) for i in range(n) for j in range(n) if i != j and rng.random() < 0.4]
        edges.append(pairs)
    return Scheduled(times, edges, n_vehicles=n, directed=directed)


def _models(rng: np.random.Generator, n: int) -> list[NetworkModel]:
    seed = int(rng.integers(0, 2**31))
    return [
        AllToAll(),
        RangeLimited(float(rng.uniform(0.5, 15.0))),
        Lossy(0.3, 0.25, seed),
        Lossy(0.5, 0.1, seed, base=RangeLimited(8.0)),
        Lossy(0.4, 0.2, seed, directed=True),
        _random_schedule(rng, n, directed=False),
        _random_schedule(rng, n, directed=True),
        RangeLimited(6.0, base=_random_schedule(rng, n, directed=False)),
        Lossy(0.3, 0.5, seed, base=_random_schedule(rng, n, directed=True)),
        Delayed(Lossy(0.2, 0.3, seed, base=RangeLimited(9.0)), 0.05),
    ]


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 7), seed=st.integers(0, 2**32 - 1))
def test_kernel_equals_reference_for_every_model(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    for model in _models(rng, n):
        compiled = model.compile(n, DURATION)
        assert compiled.directed == model.directed
        assert compiled.within_paper_guarantee == model.within_paper_guarantee
        # random instants, and the boundaries where an off-by-one would show
        times = [*rng.uniform(-0.5, DURATION, 6), 0.0, DURATION, 0.5, 0.25 * 7]
        if isinstance(model, Scheduled):
            times += list(model.times)
        for t in times:
            pos = rng.uniform(-10, 10, (n, 3))
            want = model.adjacency(t, pos)
            assert want.dtype == bool and want.shape == (n, n)
            assert not want.diagonal().any()
            got = adjacency_kernel(
                compiled.schedule_times,
                compiled.schedule_adjacency,
                compiled.range_m,
                compiled.loss_period_s,
                compiled.loss_masks,
                float(t),
                pos,
            )
            assert got.dtype == np.float64
            np.testing.assert_array_equal(got, want.astype(float), err_msg=f"{model!r} t={t}")
            np.testing.assert_array_equal(compiled.adjacency(t, pos), got)
            if not model.directed:
                np.testing.assert_array_equal(want, want.T)


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 7), seed=st.integers(0, 2**32 - 1))
def test_a_series_of_samples_has_the_links_of_each_sample(n: int, seed: int) -> None:
    # a lossy model draws each update's mask once for the series: the same links as drawn
    # at every sample, on sample times that repeat updates and cross their boundaries
    rng = np.random.default_rng(seed)
    times = np.sort(np.concatenate([rng.uniform(-0.5, DURATION, 30), np.arange(0.0, 2.0, 0.05)]))
    positions = rng.uniform(-10, 10, (times.size, n, 3))
    for model in _models(rng, n):
        got = adjacency_series(model, times, positions)
        want = np.stack([model.adjacency(t, positions[k]) for k, t in enumerate(times)])
        assert got.dtype == bool
        np.testing.assert_array_equal(got, want, err_msg=repr(model))
    with pytest.raises(ValueError, match="positions"):
        adjacency_series(AllToAll(), times, positions[1:])


def test_range_limited_links_exactly_within_range() -> None:
    pos = np.array([[0.0, 0, 0], [20.0, 0, 0], [20.0, 20.0, 0], [0, 0, 19.999]])
    adj = RangeLimited(20.0).adjacency(0.0, pos)
    expected = np.array(
        [
            [0, 1, 0, 1],  # 0-1 at exactly 20 m is a link (<= R)
            [1, 0, 1, 0],
            [0, 1, 0, 0],
            [1, 0, 0, 0],
        ],
        dtype=bool,
    )
    np.testing.assert_array_equal(adj, expected)


def test_lossy_is_deterministic_symmetric_and_held_within_an_update() -> None:
    n = 6
    pos = np.zeros((n, 3))
    a = Lossy(0.5, 0.1, seed=7)
    b = Lossy(0.5, 0.1, seed=7)
    c = Lossy(0.5, 0.1, seed=8)
    m1 = a.adjacency(0.33, pos)
    np.testing.assert_array_equal(m1, b.adjacency(0.33, pos))
    np.testing.assert_array_equal(m1, m1.T)
    np.testing.assert_array_equal(m1, a.adjacency(0.3, pos))  # same update [0.3, 0.4)
    np.testing.assert_array_equal(m1, a.adjacency(0.3999, pos))
    draws_a = np.stack([a.mask(u, n) for u in range(40)])
    draws_c = np.stack([c.mask(u, n) for u in range(40)])
    assert not np.array_equal(draws_a, draws_c)  # the seed matters
    assert len({m.tobytes() for m in draws_a}) > 30  # redrawn at every update
    np.testing.assert_array_equal(a.compile(n, 3.95).loss_masks, draws_a.astype(float))


def test_lossy_drop_rate_and_independence() -> None:
    n, p, n_upd = 10, 0.3, 400
    model = Lossy(p, 0.05, seed=123)
    iu = np.triu_indices(n, 1)
    kept = np.stack([model.mask(u, n)[iu] for u in range(n_upd)]).astype(float)  # (U, pairs)
    trials = kept.size
    # binomial: the observed survival rate is within 5 standard deviations of 1 - p
    assert abs(kept.mean() - (1 - p)) < 5 * np.sqrt(p * (1 - p) / trials)
    # independence across links and across updates: correlations near zero
    corr_links = np.corrcoef(kept.T)[np.triu_indices(kept.shape[1], 1)]
    assert np.abs(corr_links).max() < 0.25
    lag = np.array([np.corrcoef(kept[:-1, k], kept[1:, k])[0, 1] for k in range(kept.shape[1])])
    assert np.abs(lag).mean() < 0.06
    # directed loss drops the two directions independently
    dmask = np.stack([Lossy(p, 0.05, 5, directed=True).mask(u, n) for u in range(50)])
    assert np.any(dmask != np.swapaxes(dmask, 1, 2))


def test_lossy_extremes_and_base() -> None:
    rng = np.random.default_rng(0)
    pos = rng.uniform(-10, 10, (5, 3))
    base = RangeLimited(9.0)
    np.testing.assert_array_equal(
        Lossy(0.0, 0.1, 1, base=base).adjacency(0.7, pos), base.adjacency(0.7, pos)
    )
    assert not Lossy(1.0, 0.1, 1, base=base).adjacency(0.7, pos).any()


def test_scheduled_switches_and_holds_the_last_graph() -> None:
    sched = Scheduled([0.0, 1.0, 2.5], [[(0, 1)], [(1, 2), (0, 2)]], n_vehicles=3)
    pos = np.zeros((3, 3))
    np.testing.assert_array_equal(sched.adjacency(0.5, pos), [[0, 1, 0], [1, 0, 0], [0, 0, 0]])
    at_switch = sched.adjacency(1.0, pos)  # the new list holds from its start time on
    np.testing.assert_array_equal(at_switch, [[0, 0, 1], [0, 0, 1], [1, 1, 0]])
    np.testing.assert_array_equal(sched.adjacency(100.0, pos), at_switch)
    directed = Scheduled([0.0, 1.0], [[(0, 1)]], n_vehicles=2, directed=True)
    np.testing.assert_array_equal(directed.adjacency(0.0, np.zeros((2, 3))), [[0, 1], [0, 0]])
    assert not directed.within_paper_guarantee
    assert sched.within_paper_guarantee


def test_guarantee_flags() -> None:
    assert AllToAll().within_paper_guarantee
    assert RangeLimited(20.0).within_paper_guarantee
    assert Lossy(0.2, 0.1, 0).within_paper_guarantee
    assert not Lossy(0.2, 0.1, 0, directed=True).within_paper_guarantee
    assert not Delayed(AllToAll(), 0.1).within_paper_guarantee
    assert Delayed(AllToAll(), 0.0).within_paper_guarantee
    compiled = Delayed(Delayed(RangeLimited(20.0), 0.1), 0.05).compile(3, 1.0)
    assert compiled.delay_s == pytest.approx(0.15)
    assert compiled.range_m == 20.0
    assert not compiled.within_paper_guarantee


def test_delayed_law_reduces_to_the_law_without_delay() -> None:
    rng = np.random.default_rng(3)
    n = 5
    gamma, gamma_dot, alpha, offsets = rng.normal(size=(4, n))
    adj = RangeLimited(12.0).adjacency(0.0, rng.uniform(-10, 10, (n, 3))).astype(float)
    mask = np.array([1.0, 0, 0, 0, 0])
    args = (adj, alpha, offsets, 1.5, 3.6, mask, 0.7)
    same = coordination_acceleration_delayed(gamma, gamma_dot, gamma - offsets, *args)
    np.testing.assert_allclose(same, coordination_acceleration(gamma, gamma_dot, *args))
    heard = gamma - offsets - 0.3  # everyone's message is 0.3 s old, at rate 1
    late = coordination_acceleration_delayed(gamma, gamma_dot, heard, *args)
    np.testing.assert_allclose(late - same, -1.5 * 0.3 * adj.sum(axis=1))


def test_bad_input_raises() -> None:
    with pytest.raises(ValueError, match="range_m"):
        RangeLimited(0.0)
    with pytest.raises(ValueError, match="p "):
        Lossy(1.5, 0.1, 0)
    with pytest.raises(ValueError, match="period_s"):
        Lossy(0.1, 0.0, 0)
    with pytest.raises(ValueError, match="seed"):
        Lossy(0.1, 0.1, -1)
    with pytest.raises(ValueError, match="Lossy"):
        Lossy(0.1, 0.1, 0, base=Lossy(0.2, 0.1, 1)).compile(3, 1.0)
    with pytest.raises(ValueError, match="vehicle 3"):
        Scheduled([0.0, 1.0], [[(0, 3)]], n_vehicles=3)
    with pytest.raises(ValueError, match="self-loop"):
        Scheduled([0.0, 1.0], [[(1, 1)]], n_vehicles=3)
    with pytest.raises(ValueError, match="one edge list per interval"):
        Scheduled([0.0, 1.0, 2.0], [[(0, 1)]], n_vehicles=3)
    with pytest.raises(ValueError, match="strictly increasing"):
        Scheduled([0.0, 2.0, 1.0], [[], []], n_vehicles=3)
    with pytest.raises(ValueError, match="times\\[0\\]"):
        Scheduled([0.5, 1.0], [[]], n_vehicles=3)
    with pytest.raises(ValueError, match="n_vehicles"):
        Scheduled([0.0, 1.0], [[]], n_vehicles=3).compile(4, 1.0)
    with pytest.raises(ValueError, match="positions"):
        AllToAll().adjacency(0.0, np.zeros((3, 2)))
    with pytest.raises(ValueError, match="positions"):
        AllToAll().compile(3, 1.0).adjacency(0.0, np.zeros((4, 3)))
    with pytest.raises(ValueError, match="duration_s"):
        AllToAll().compile(3, -1.0)
    with pytest.raises(ValueError, match="delay_s"):
        Delayed(AllToAll(), -0.1)
