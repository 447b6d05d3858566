"""The closed loop's links and consensus equal the brute-force adjacency and law (20).

:func:`fleetsync.coordination.network_kernels.links_core` keeps the links of a run in place
(weights refreshed at switches, the range mask tested between rebuilds only near R) and
:func:`fleetsync.coordination.law.coordination_acceleration_links` sums law (20) over them;
both must give the numbers of the dense reference (:func:`adjacency_kernel`,
:func:`coordination_acceleration_delayed`) exactly, on random fleets moving step by step,
with pairs exactly at R, coincident vehicles and jumps that must rebuild the list.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.coordination.law import (
    coordination_acceleration_delayed,
    coordination_acceleration_links,
)
from fleetsync.coordination.network_kernels import (
    LinkScratch,
    adjacency_kernel,
    links_adjacency,
    links_kernel,
)
from fleetsync.coordination.networks import (
    AllToAll,
    CompiledNetwork,
    Lossy,
    RangeLimited,
    Scheduled,
)

DURATION = 4.0


def _flight(rng: np.random.Generator, n: int, steps: int, grid: bool) -> np.ndarray:
    """Positions (steps, n, 3): each vehicle at its own velocity (vehicles close in on each
    other head-on, as fast as the band allows and faster), on a grid of 0.25 m (exact ties at R)
    or not, with a jump of one vehicle now and then (which must rebuild the band)."""
    if grid:
        start = rng.integers(-8, 9, (n, 3)) * 0.25
        moves = np.broadcast_to(rng.integers(-1, 2, (n, 3)) * 0.25, (steps, n, 3)).copy()
    else:
        start = rng.uniform(-3.0, 3.0, (n, 3))
        speed = rng.choice([0.02, 0.1, 0.3])
        moves = rng.uniform(-speed, speed, (n, 3)) + rng.normal(0.0, 0.01, (steps, n, 3))
    jumps = rng.random((steps, n)) < 0.02
    moves[jumps] = rng.integers(-12, 13, (int(jumps.sum()), 3)) * 0.25
    path = start + np.cumsum(moves, axis=0)
    if n > 1:
        path[:, 1] = path[:, 0]  # two coincident vehicles all along
    return path


def test_two_vehicles_closing_head_on_link_at_the_step_they_reach_r():
    # Each moves 0.1 m per step towards the other from 2.2 m apart (R = 1 m, skin 1 m): out of
    # the band at the start, at R after 6 steps, when each has moved 0.6 m > skin / 2.
    net = RangeLimited(1.0).compile(2, DURATION)
    links = LinkScratch.empty(2, 1.0)
    for k in range(12):
        positions = np.array([[-1.1 + 0.1 * k, 0.0, 0.0], [1.1 - 0.1 * k, 0.0, 0.0]])
        args = (net.schedule_times, net.schedule_adjacency, 1.0, net.loss_period_s,
                net.loss_masks, 0.0, positions)  # fmt: skip
        links_kernel(*args, links)
        truth = adjacency_kernel(*args)
        assert np.array_equal(links_adjacency(links), truth), k
        assert truth[0, 1] == (1.0 if k >= 6 else 0.0)


def _network(kind: str, rng: np.random.Generator, n: int, range_m: float) -> CompiledNetwork:
    if kind == "range":
        return RangeLimited(range_m).compile(n, DURATION)
    if kind == "all":
        return AllToAll().compile(n, DURATION)
    if kind == "lossy":
        return Lossy(0.4, 0.3, int(rng.integers(0, 2**31)), base=RangeLimited(range_m)).compile(
            n, DURATION
        )
    times = np.array([0.0, 1.0, 2.5])
    edges = [
        [(i, j) for i in range(n) for j in range(n) if i != j and rng.random() < 0.5]
        for _ in range(2)
    ]
    base = Scheduled(times, edges, n_vehicles=n, directed=True)
    return RangeLimited(range_m, base=base).compile(n, DURATION)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 24),
    seed=st.integers(0, 2**32 - 1),
    range_m=st.sampled_from([0.25, 0.5, 1.0, 1.75, 3.0, 0.3141]),
    skin_m=st.sampled_from([0.0, 0.1, 0.3, 0.6, 2.0]),
    grid=st.booleans(),
    kind=st.sampled_from(["range", "all", "lossy", "scheduled"]),
)
def test_links_equal_the_brute_force_at_every_step(n, seed, range_m, skin_m, grid, kind):
    rng = np.random.default_rng(seed)
    net = _network(kind, rng, n, range_m)
    links = LinkScratch.empty(n, skin_m)
    dt = DURATION / 40
    gamma = rng.normal(0.0, 1.0, n)
    for k, positions in enumerate(_flight(rng, n, 40, grid)):
        t = k * dt
        args = (net.schedule_times, net.schedule_adjacency, net.range_m, net.loss_period_s,
                net.loss_masks, t, positions)  # fmt: skip
        truth = adjacency_kernel(*args)
        links_kernel(*args, links)
        assert np.array_equal(links_adjacency(links), truth), (k, links.key)
        # law (20) on the same links: the dense sum's numbers, bit for bit
        heard = gamma + rng.normal(0.0, 0.1, n)
        rest = (rng.normal(0.0, 0.1, n), np.zeros(n), 1.5, 3.6, (rng.random(n) < 0.3) * 1.0, t)
        dense = coordination_acceleration_delayed(gamma, np.ones(n), heard, truth, *rest)
        fast = coordination_acceleration_links(gamma, np.ones(n), heard, links, *rest)
        assert np.array_equal(fast.view(np.int64), dense.view(np.int64))
        gamma = gamma + dt


def test_pairs_exactly_at_the_range_and_coincident_ones_are_linked():
    # d^2 = R^2 exactly (3-4-5 and 1-2-2 triangles), coincident vehicles, one just beyond R
    positions = np.array(
        [
            [0.0, 0.0, 0.0],
            [3.0, 4.0, 0.0],
            [0.0, 0.0, 0.0],
            [1.0, 2.0, 2.0],
            [0.0, 0.0, 5.0 + 1e-15 * 8],
        ]
    )
    net = RangeLimited(5.0).compile(5, DURATION)
    links = LinkScratch.empty(5, 1.0)
    args = (net.schedule_times, net.schedule_adjacency, 5.0, net.loss_period_s, net.loss_masks,
            0.0, positions)  # fmt: skip
    links_kernel(*args, links)
    adjacency = links_adjacency(links)
    assert np.array_equal(adjacency, adjacency_kernel(*args))
    assert adjacency[0, 1] == adjacency[1, 0] == 1.0  # exactly at R
    assert adjacency[0, 2] == 1.0 and adjacency[2, 0] == 1.0  # coincident
    assert adjacency[0, 4] == 0.0  # 5 + 8e-15 m: beyond R
    assert np.all(np.diag(adjacency) == 0.0)
    assert links.key[3] == 1 and links.key[4] >= 4  # a valid list whose band holds those pairs


def test_a_non_finite_position_is_linked_to_nobody_and_forces_a_rebuild():
    positions = np.zeros((3, 3))
    positions[1, 0] = 1.0
    for range_m in (2.0, math.inf):
        net = (RangeLimited(range_m) if math.isfinite(range_m) else AllToAll()).compile(3, 1.0)
        links = LinkScratch.empty(3, 0.5)
        for value in (0.0, math.nan, math.inf, 0.0):
            moved = positions.copy()
            moved[2, 0] = value
            args = (net.schedule_times, net.schedule_adjacency, net.range_m, net.loss_period_s,
                    net.loss_masks, 0.0, moved)  # fmt: skip
            links_kernel(*args, links)
            assert np.array_equal(links_adjacency(links), adjacency_kernel(*args)), value
