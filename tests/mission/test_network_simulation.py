"""The mission's network as the closed loop flies it: schedule and loss timing, range links on
flown positions, schedule gaps and periods from YAML, the virtual leader, lossy determinism
through the command line, and field errors for bad schedules.

Every run starts from square4 (tests/data/square4.yaml: four vehicles swap corners of a 12 m
square, gamma_a(0) = 0.5 s, gamma_c(0) = 0.2 s, gamma_b(0) = gamma_d(0) = 0, gamma_dot(0) = 1)
with its network, coordination or following changed. With ideal following x = x_d, so
e_x = 0 and alpha = 0, and law (20) reduces to

    gamma_ddot_i = -b (gamma_dot_i - 1) - a sum_j A_ij (gamma_i - gamma_j) - a m_i (gamma_i - t),

where m_i = 1 for the vehicles linked to the virtual leader gamma_0(t) = t. With no links
gamma_dot = 1 is an equilibrium, so every gamma_i - t keeps its initial value.
"""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
import yaml

from fleetsync.mission.loader import mission_from_dict
from fleetsync.mission.simulate import simulate_mission
from fleetsync.mission.sweep import mission_trajectories
from fleetsync.mission.translate import network_model
from tests.conftest import ROOT

SQUARE4 = ROOT / "tests" / "data" / "square4.yaml"
NAMES = ["a", "b", "c", "d"]
ALL_EDGES = [[u, w] for k, u in enumerate(NAMES) for w in NAMES[k + 1 :]]


@pytest.fixture(scope="module")
def base():
    """square4 as a dict (each test changes a deep copy)."""
    return yaml.safe_load(SQUARE4.read_text())


@pytest.fixture(scope="module")
def paths(base):
    """square4's planned paths: the network settings do not change Problem 1, so one plan
    serves every variant."""
    return mission_trajectories(mission_from_dict(copy.deepcopy(base)))


def _variant(base, **sections):
    """square4 with whole top-level sections replaced, e.g. network={...}."""
    d = copy.deepcopy(base)
    d.update(sections)
    return mission_from_dict(d)


def _simulate(base, paths, duration_s=6.0, **sections):
    sections.setdefault("simulation", {"step_s": 0.01, "duration_s": duration_s})
    return simulate_mission(_variant(base, **sections), paths)


def _linked_pairs(adjacency):
    """The links of one (n, n) adjacency sample as a set of name pairs (u, w), u before w;
    the links are undirected, so the sample must be symmetric."""
    assert (adjacency == adjacency.T).all()
    return {(NAMES[i], NAMES[j]) for i, j in zip(*np.nonzero(adjacency), strict=True) if i < j}


def _at(log, t0, t1):
    """Log samples with t0 < t < t1, s (open, so no sample sits on a switching time)."""
    return (log.t > t0 + 1e-6) & (log.t < t1 - 1e-6)


def _range_links(x, range_m):
    """A_ij = [||x_i - x_j|| <= R], i != j, per sample of x (K, n, 3), and where
    ||x_i - x_j|| is within 1 um of R (where rounding may decide the link either way)."""
    d = np.linalg.norm(x[:, :, None, :] - x[:, None, :, :], axis=-1)
    n = x.shape[1]
    return (d <= range_m) & ~np.eye(n, dtype=bool), np.abs(d - range_m) < 1e-6


# --------------------------------------------------------------------------- timing
def test_schedule_links_act_from_their_start_time(base, paths):
    """No links on [0, 2) s, all links from 2 s on: the spread of gamma is frozen at its
    initial 0.5 s before 2 s (only -b (gamma_dot - 1) acts, and gamma_dot = 1 stays) and
    converges after."""
    network = {
        "type": "schedule",
        "schedule": [
            {"t_start": 0.0, "t_end": 2.0, "edges": []},
            {"t_start": 2.0, "t_end": 6.0, "edges": ALL_EDGES},
        ],
    }
    log = _simulate(base, paths, network=network).log
    spread = log.gamma.max(axis=1) - log.gamma.min(axis=1)
    before = log.t < 2.0 - 1e-6
    np.testing.assert_allclose(spread[before], 0.5, atol=1e-9)
    np.testing.assert_allclose(log.gamma_dot[before], 1.0, atol=1e-12)
    # after 2 s the links pull the fleet together: s^2 + b s + 4 a has roots -1.8 +- 1.65 i
    # (all-to-all on 4 vehicles), so 4 s later the spread is ~1e-3 of what it was
    assert spread[_at(log, 2.5, 3.0)].max() < 0.5 - 0.05
    assert spread[-1] < 0.01
    assert not log.adjacency[before].any()
    assert log.adjacency[log.t > 2.0 + 1e-6].sum(axis=(1, 2)).min() == 12


def test_lossy_links_are_redrawn_every_update_period(base, paths):
    """The logged links are the lossy model's A(t) at each logged t: held within an update
    period, redrawn at the next, and not one pattern for the whole run."""
    network = {"type": "lossy", "loss_probability": 0.5, "update_period_s": 0.1, "seed": 3}
    m = _variant(base, network=network, simulation={"step_s": 0.01, "duration_s": 3.0})
    log = simulate_mission(m, paths).log
    model = network_model(m, 3.0)
    for k in range(len(log.t)):
        np.testing.assert_array_equal(
            log.adjacency[k], model.adjacency(log.t[k], log.x[k]), err_msg=f"t = {log.t[k]}"
        )
    patterns = {log.adjacency[k].tobytes() for k in range(len(log.t))}
    assert len(patterns) > 5
    # within one period [0.5, 0.6) the links do not change
    inside = np.nonzero((log.t >= 0.5 - 1e-9) & (log.t < 0.6 - 1e-6))[0]
    assert len(inside) == 10
    assert all((log.adjacency[k] == log.adjacency[inside[0]]).all() for k in inside)


# --------------------------------------------------------------------------- range, SE(3)
def test_range_links_use_the_flown_positions_under_se3(base, paths):
    """Vehicle a starts 1.5 m off its reference, away from b: at t = 0 the flown a and b are
    12.5 m apart (no link at R = 12 m) while their references are 11 m apart. The links the
    loop uses are range(R) on the flown positions log.x, and that differs from range(R) on
    the references log.x_des."""
    log = _simulate(
        base,
        paths,
        network={"type": "range", "range_m": 12.0},
        following={
            "type": "se3",
            "initial_offsets": {"a": {"position": [-1.5, 0.0, 0.0]}},
        },
        simulation={"step_s": 0.001, "duration_s": 2.0},
    ).log
    assert log.follower == "se3"
    flown, on_edge = _range_links(log.x, 12.0)
    desired, _ = _range_links(log.x_des, 12.0)
    assert on_edge.sum() < 4  # a sample on the circle |x_i - x_j| = R is a rare accident
    np.testing.assert_array_equal(log.adjacency[~on_edge], flown[~on_edge])
    assert (log.adjacency != desired).any(axis=(1, 2))[0]
    assert not log.adjacency[0, 0, 1] and desired[0, 0, 1]  # a-b: 12.5 m flown, 11 m desired
    # the follower closes the 1.5 m within the run, and the a-b link comes with it
    assert log.e_x_norm[-1, 0] < 0.2
    assert log.adjacency[-1, 0, 1]


# --------------------------------------------------------------------------- schedules
def test_schedule_gaps_have_no_links_and_the_last_links_are_held(base, paths):
    """Intervals [1, 2) a-b and [3, 4) b-c: no links on [0, 1) and [2, 3), and after the last
    interval its links are held."""
    network = {
        "type": "schedule",
        "schedule": [
            {"t_start": 1.0, "t_end": 2.0, "edges": [["a", "b"]]},
            {"t_start": 3.0, "t_end": 4.0, "edges": [["b", "c"]]},
        ],
    }
    log = _simulate(base, paths, network=network).log
    expected = [
        ((0.0, 1.0), set()),
        ((1.0, 2.0), {("a", "b")}),
        ((2.0, 3.0), set()),
        ((3.0, 4.0), {("b", "c")}),
        ((4.0, 6.0 + 1e-3), {("b", "c")}),
    ]
    for (t0, t1), links in expected:
        ks = np.nonzero(_at(log, t0, t1))[0]
        assert len(ks) > 50
        for k in ks:
            assert _linked_pairs(log.adjacency[k]) == links, f"t = {log.t[k]:.2f} s"
    # no interval names d, so nothing ever acts on it: gamma_d(t) = gamma_d(0) + t = t
    np.testing.assert_allclose(log.gamma[:, 3], log.t, atol=1e-9)
    # on [0, 1) nothing is linked at all: every gamma_i - t is still gamma_i(0)
    first = _at(log, 0.0, 1.0)
    np.testing.assert_allclose(
        log.gamma[first] - log.t[first, None], [[0.5, 0.0, 0.2, 0.0]] * first.sum(), atol=1e-9
    )


def test_periodic_schedule_from_yaml_repeats(base, paths):
    """[0, 0.5) a-b, [1, 1.5) c-d, periodic: the period is 1.5 s (the last t_end), so a-b is
    back on [1.5, 2), the gap [0.5, 1) repeats as [2, 2.5), and c-d on [2.5, 3), ..."""
    network = {
        "type": "schedule",
        "periodic": True,
        "schedule": [
            {"t_start": 0.0, "t_end": 0.5, "edges": [["a", "b"]]},
            {"t_start": 1.0, "t_end": 1.5, "edges": [["c", "d"]]},
        ],
    }
    log = _simulate(base, paths, network=network).log
    for period in range(4):
        t0 = 1.5 * period
        for (u0, u1), links in (
            ((0.0, 0.5), {("a", "b")}),
            ((0.5, 1.0), set()),
            ((1.0, 1.5), {("c", "d")}),
        ):
            ks = np.nonzero(_at(log, t0 + u0, t0 + u1))[0]
            assert len(ks) >= 45
            for k in ks:
                assert _linked_pairs(log.adjacency[k]) == links, f"t = {log.t[k]:.2f} s"


# --------------------------------------------------------------------------- leader
def test_virtual_leader_pulls_every_gamma_onto_absolute_time(base, paths):
    """coordination.leader = [a, c]: gamma_0(t) = t is heard by a and c, and through the
    all-to-all links every gamma_i - t -> 0. Without a leader the links only agree among
    themselves: sum_i (gamma_dot_i - 1) = 0 stays, so gamma_i - t -> mean_i gamma_i(0) =
    0.175 s."""
    coordination = copy.deepcopy(base["coordination"])
    # The slowest mode is s^2 + b s + a lambda_min(L + diag(1, 0, 1, 0)) = 0, lambda_min =
    # 0.438: s = -0.193 1/s, so after 20 s the 0.175 s offset has shrunk below 5 ms.
    led = _simulate(
        base, paths, duration_s=20.0, coordination={**coordination, "leader": ["a", "c"]}
    ).log
    free = _simulate(base, paths, duration_s=20.0, coordination=coordination).log
    assert np.abs(led.gamma[-1] - led.t[-1]).max() < 5e-3
    np.testing.assert_allclose(free.gamma[-1] - free.t[-1], 0.175, atol=1e-3)


# --------------------------------------------------------------------------- command line
LOSSY = {"type": "lossy", "loss_probability": 0.5, "update_period_s": 0.1, "seed": 3}


def _write(tmp_path, base, name, **sections):
    d = copy.deepcopy(base)
    d.update(sections)
    f = tmp_path / f"{name}.yaml"
    f.write_text(yaml.safe_dump(d))
    return f


def test_lossy_simulate_command_is_reproducible(base, tmp_path, cli):
    """`fleetsync simulate` twice on one lossy mission writes the same metrics.json and the
    same sim.npz arrays: the link drops come from network.seed, not from the run."""
    f = _write(
        tmp_path, base, "lossy", network=LOSSY, simulation={"step_s": 0.01, "duration_s": 3.0}
    )
    runs = (tmp_path / "one", tmp_path / "two")
    for out in runs:
        r = cli("simulate", f, "-o", out)
        # half the links drop, the fleet coordinates late and comes closer than E: exit 3,
        # with every file written
        verdict = json.loads((out / "metrics.json").read_text())["flight_verdict"]
        assert r.exit_code == (0 if verdict["ok"] else 3), r.stderr
    one, two = runs
    assert json.loads((one / "metrics.json").read_text()) == json.loads(
        (two / "metrics.json").read_text()
    )
    a, b = (np.load(run / "sim.npz") for run in runs)
    assert sorted(a.files) == sorted(b.files)
    for key in a.files:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    # links really drop (about half of them at loss_probability 0.5)
    assert 0.3 < a["adjacency"].mean() * 4 / 3 < 0.7


def test_network_seed_chooses_the_dropped_links(base, paths):
    """Another network.seed drops other links, and the fleet's gamma follows them."""
    logs = [
        _simulate(base, paths, duration_s=3.0, network={**LOSSY, "seed": seed}).log
        for seed in (3, 4)
    ]
    assert (logs[0].adjacency != logs[1].adjacency).any(axis=(1, 2)).mean() > 0.5
    assert not np.array_equal(logs[0].gamma, logs[1].gamma)


@pytest.mark.parametrize("command", ["validate", "simulate"])
def test_empty_schedule_is_a_field_error(base, tmp_path, cli, command):
    f = _write(tmp_path, base, "empty", network={"type": "schedule", "schedule": []})
    r = cli(command, f, "-o", tmp_path / "run") if command != "validate" else cli(command, f)
    assert r.exit_code == 2, r.stderr
    assert "network.schedule" in r.stderr and "at least one interval" in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("command", ["validate", "simulate"])
def test_overlapping_schedule_is_a_field_error(base, tmp_path, cli, command):
    network = {
        "type": "schedule",
        "schedule": [
            {"t_start": 0.0, "t_end": 2.0, "edges": [["a", "b"]]},
            {"t_start": 1.5, "t_end": 3.0, "edges": [["c", "d"]]},
        ],
    }
    f = _write(tmp_path, base, "overlap", network=network)
    r = cli(command, f, "-o", tmp_path / "run") if command != "validate" else cli(command, f)
    assert r.exit_code == 2, r.stderr
    assert "network.schedule[1].t_start" in r.stderr and "overlap" in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "run").exists()
