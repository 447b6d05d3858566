"""Desired offsets o(t) and the virtual leader."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.coordination.law import coordination_acceleration
from fleetsync.coordination.offsets import OffsetSchedule, VirtualLeader, offsets_kernel


def test_at_is_piecewise_constant_and_holds_the_ends() -> None:
    sched = OffsetSchedule([0.0, 94.0, 108.0, 150.0], [[1.0, 0.0], [0.5, 0.0], [1.5, 0.0]])
    np.testing.assert_array_equal(sched.at(0.0), [1.0, 0.0])
    np.testing.assert_array_equal(sched.at(93.999), [1.0, 0.0])
    np.testing.assert_array_equal(sched.at(94.0), [0.5, 0.0])
    np.testing.assert_array_equal(sched.at(200.0), [1.5, 0.0])
    np.testing.assert_array_equal(sched.at(-1.0), [1.0, 0.0])
    np.testing.assert_array_equal(sched.at(np.array([10.0, 100.0])), [[1.0, 0.0], [0.5, 0.0]])
    np.testing.assert_array_equal(sched.switch_times, [94.0, 108.0])
    # a floating-point t on a switch belongs to the interval it starts: 3 * 0.1 s
    fine = OffsetSchedule([0.0, 0.3, 1.0], [[0.0], [1.0]])
    np.testing.assert_array_equal(fine.at(0.1 * 3), [1.0])
    np.testing.assert_array_equal(fine.at(0.3 - 1e-6), [0.0])


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_kernel_equals_at(seed: int) -> None:
    rng = np.random.default_rng(seed)
    s_count, n = int(rng.integers(1, 6)), int(rng.integers(1, 6))
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 3.0, s_count))])
    sched = OffsetSchedule(times, rng.normal(size=(s_count, n)))
    for t in [*rng.uniform(-1.0, times[-1] + 1.0, 10), *times]:
        np.testing.assert_array_equal(offsets_kernel(sched.times, sched.offsets, t), sched.at(t))


def test_phase_on_orbit_offsets() -> None:
    # Fig. 10b: 180 deg, then 90, 180, 270 deg between the two vehicles, orbit of 8 s
    sched = OffsetSchedule.from_phase_deg(
        [0.0, 94.0, 108.0, 130.0, 200.0], [[180, 0], [90, 0], [180, 0], [270, 0]], 8.0
    )
    np.testing.assert_allclose(sched.offsets[:, 0] - sched.offsets[:, 1], [4.0, 2.0, 4.0, 6.0])
    assert OffsetSchedule.constant([0.0, 2.0]).at(55.0).tolist() == [0.0, 2.0]
    forever = OffsetSchedule([0.0, 5.0, np.inf], [[0.0, 0.0], [0.0, 1.0]])
    assert forever.at(1e9).tolist() == [0.0, 1.0]


def test_virtual_leader_mask_and_clock() -> None:
    leader = VirtualLeader([0, 2], n_vehicles=4, weight=2.0, gamma0_at_zero=1.0)
    np.testing.assert_array_equal(leader.gain_mask(), [2.0, 0.0, 2.0, 0.0])
    assert leader.gamma0(3.0) == 4.0
    # a vehicle ahead of the leader is slowed down, one behind sped up
    n = 4
    gamma = np.array([6.0, 0.0, 2.0, 0.0])
    acc = coordination_acceleration(
        gamma, np.ones(n), np.zeros((n, n)), np.zeros(n), np.zeros(n), 1.0, 1.0,
        leader.gain_mask(), leader.gamma0(3.0),
    )  # fmt: skip
    assert acc[0] < 0 < acc[2]
    assert acc[1] == acc[3] == 0.0


def test_bad_input_raises() -> None:
    with pytest.raises(ValueError, match="offsets must have shape"):
        OffsetSchedule([0.0, 1.0, 2.0], [[0.0, 1.0]])
    with pytest.raises(ValueError, match="strictly increasing"):
        OffsetSchedule([0.0, 1.0, 1.0], [[0.0], [1.0]])
    with pytest.raises(ValueError, match="times\\[0\\]"):
        OffsetSchedule([1.0, 2.0], [[0.0]])
    with pytest.raises(ValueError, match="finite"):
        OffsetSchedule([0.0, 2.0], [[np.nan]])
    with pytest.raises(ValueError, match="times must be"):
        OffsetSchedule([0.0, np.inf, np.inf], [[0.0], [1.0]])
    with pytest.raises(ValueError, match="orbit_period_s"):
        OffsetSchedule.from_phase_deg([0.0, 1.0], [[0.0]], 0.0)
    with pytest.raises(ValueError, match="vehicle 4"):
        VirtualLeader([4], n_vehicles=4)
    with pytest.raises(ValueError, match="twice"):
        VirtualLeader([1, 1], n_vehicles=4)
    with pytest.raises(ValueError, match="weight"):
        VirtualLeader([1], n_vehicles=4, weight=0.0)
