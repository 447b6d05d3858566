"""The certify stage as a user meets it: short missions, (21) in the user's terms, exit codes."""

from __future__ import annotations

import json

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from coordination.qos import mu_exact, mu_hat
from mission.certify import held_to_window
from verify.certificate import LaplacianSchedule

HOP = """
name: hop
vehicles:
  - {name: a, start: [0, 0, 1], goal: [2, 0, 1]}
  - {name: b, start: [0, 3, 1], goal: [2, 3, 1]}
network: {type: all_to_all, qos_window_s: 1.0}
"""


def test_a_mission_shorter_than_the_qos_window_is_certified_not_crashed(tmp_path, cli) -> None:
    mission = tmp_path / "hop.yaml"
    mission.write_text(HOP)
    r = cli("certify", mission, "-o", tmp_path / "run")
    assert "internal error" not in r.stdout + r.stderr
    assert r.exit_code in (0, 3), r.stdout + r.stderr
    doc = json.loads((tmp_path / "run" / "certificate.json").read_text())
    assert doc["schedule_horizon_s"] < doc["qos_window_s"] == 1.0
    assert doc["qos_final_network_held_s"] > 0
    assert doc["qos_mu_hat_max"] is not None  # a full window exists once the network is held
    assert "network.qos_window_s" in " ".join(r.stdout.split())


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    samples=st.integers(3, 40),
    window=st.floats(0.05, 3.0),
)
def test_held_history_gives_mu_hat_no_smaller_than_the_exact_mu(
    seed: int, samples: int, window: float
) -> None:
    """mu (17) is the infimum over windows of the held schedule, so mu_hat(t) >= mu everywhere."""
    rng = np.random.default_rng(seed)
    n, dt = 4, 0.02
    times = dt * np.arange(samples)
    adj = np.triu(rng.random((samples, n, n)) < 0.5, 1).astype(float)
    adj = adj + np.swapaxes(adj, 1, 2)
    t_held, a_held, held_s = held_to_window(times, adj, window, dt)
    assert t_held[-1] - t_held[0] >= window - 1e-12
    assert (held_s > 0) == (window > times[-1])
    if held_s > 0:  # the schedule's final network (the last integrated sample) from t* on
        assert np.array_equal(a_held[: times.size - 1], adj[:-1])
        assert np.all(a_held[times.size - 1 :] == adj[-2])
    est = mu_hat(t_held, a_held, window)
    sched = LaplacianSchedule.from_samples(times, adj, closure="terminal")
    mu = mu_exact(sched.switch_times, sched.laplacians, window, extension="hold").mu
    full = np.isfinite(est)
    assert full.any()
    assert np.all(est[full] >= mu - 1e-9)
