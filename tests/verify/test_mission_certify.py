"""The certify stage as a user meets it: short missions, (21) in the user's terms, exit codes."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import beta

from fleetsync.coordination.qos import mu_exact, mu_hat
from fleetsync.mission.certify import held_to_window
from fleetsync.mission.safety import CHAIN_NOT_COVERED
from fleetsync.verify.certificate import LaplacianSchedule

HOP = """
name: hop
vehicles:
  - {name: a, start: [0, 0, 1], goal: [2, 0, 1]}
  - {name: b, start: [0, 3, 1], goal: [2, 3, 1]}
network: {type: all_to_all, qos_window_s: 1.0}
"""


def _at_rest(text: str) -> str:
    """The mission ending at rest at its goals: no braking stop follows the arrival."""
    text = re.sub(r"goal: (\[[^]]*\])\}", r"goal: \1, goal_velocity: [0, 0, 0]}", text)
    return text + "vehicle_defaults: {limits: {v_min: 0.0}, planning_limits: {v_min: 0.0}}\n"


def test_a_mission_shorter_than_the_qos_window_is_certified_not_crashed(tmp_path, cli) -> None:
    mission = tmp_path / "hop.yaml"
    # HOP at speed brakes for 2.7 s after its arrival, longer than T: a short hop to rest
    mission.write_text(_at_rest(HOP.replace("goal: [2, ", "goal: [0.5, ")))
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


def _rows(stdout: str) -> dict[str, list[str]]:
    """The certificate table's rows by source (box-drawn rich table, one line per row)."""
    out = {}
    for line in stdout.splitlines():
        cells = [c.strip() for c in line.strip("│┃ ").split("│")]
        if cells and cells[0] in ("paper", "SDP (28)", "SDP full"):
            out[cells[0]] = cells
    return out


def test_swap8_is_not_certified_and_says_why_and_what_to_change(tmp_path, cli) -> None:
    """swap8's initial errors (||x_TC(0)|| = 3.04) exceed (21): exit 3, "no", remedies."""
    from tests.conftest import EXAMPLES

    # ending at rest: no braking stop carries the fleet past its goals, out of range of each
    # other (swap8 as written ends at speed: its flown network is disconnected at the end)
    text = re.sub(r"goal: (\[[^]]*\])\}", r"goal: \1, goal_velocity: [0, 0, 0]}",
                  (EXAMPLES / "swap8.yaml").read_text()).replace("v_min: 0.5", "v_min: 0.0")  # fmt: skip
    mission = tmp_path / "swap8.yaml"
    mission.write_text(text)
    r = cli("certify", mission, "-o", tmp_path / "run", "--rho", "0.3")
    assert r.exit_code == 3, r.stdout + r.stderr
    text = " ".join(r.stdout.split())
    full = _rows(r.stdout)["SDP full"]
    assert full[7] == "no"  # meets (21): answered, never "-"
    # the separation bound is negative, and the row covers the planned range links only (not
    # the flown ones): no distance printed
    assert full[8] == "- (not flown)"
    assert "guaranteed separation: none (bound -" in text
    assert "no gains can" in text and "smaller initial errors" in text
    doc = json.loads((tmp_path / "run" / "certificate.json").read_text())
    assert doc["certified"] is False
    assert doc["full_guaranteed_separation_m"] < 0
    assert "(21) fails" in r.stderr


def test_a_rate_error_alone_is_named_in_what_would_meet_21(tmp_path, cli) -> None:
    """No gamma offsets, but b starts with gamma_dot(0) = 0: the advice names that, not +-0 s."""
    mission = tmp_path / "hop.yaml"
    mission.write_text(
        HOP + "following: {type: ideal}\ncoordination: {initial_gamma_dot: {b: 0.0}}\n"
    )
    r = cli("certify", mission, "-o", tmp_path / "run")
    assert r.exit_code == 3, r.stdout + r.stderr
    text = " ".join(r.stdout.split())
    assert "|gamma_dot_i(0) - 1| up to 1 (b, coordination.initial_gamma_dot)" in text


ORBIT4 = (
    """\
name: orbit4
vehicle_defaults:
  limits: {v_min: 0.0, v_max: 3.0, a_max: 12.0}
  planning_limits: {v_min: 0.3, v_max: 1.5, a_max: 1.5}
  model: {type: quadrotor, preset: crazyflie}
vehicles:
"""
    + "".join(
        f"  - {{name: u{i}, start: [{3 * c:.6f}, {3 * s:.6f}, 1.0], goal: [{3 * c:.6f}, {3 * s:.6f}, 1.0]}}\n"
        for i, (c, s) in enumerate([(1, 0), (0, 1), (-1, 0), (0, -1)])
    )
    + "paths:\n"
    + "".join(
        f"  u{i}: {{type: circle, center: [0, 0, 1.0], radius: 3.0, speed: 1.0, phase_deg: {90 * i}, "
        "duration: 49.5}\n"
        for i in range(4)
    )
    + """\
clearance: 0.4
coordination: {a: 3.0, b: 5.0, delta: 5.0}
network: {type: all_to_all}
following: {type: se3, tracking_bound_m: 0.112}
"""
)


def test_what_would_meet_21_names_only_the_planning_limits_that_must_change(tmp_path, cli):
    """Four Crazyflies on one orbit (a fuzzed mission): v_d,max = 1.5 m/s already meets its
    bound, so only a_d,max is named, with its value now; the advice read "v_max <= 1.865"."""
    mission = tmp_path / "orbit4.yaml"
    mission.write_text(ORBIT4)
    r = cli("certify", mission, "-o", tmp_path / "run")
    # the reachable set keeps (6)-(7) directly and certifies it; SDP full's (21) still fails,
    # and its advice is the one under test
    assert r.exit_code == 0, r.stdout + r.stderr
    rows = {row["source"]: row for row in json.loads((tmp_path / "run" / "certificate.json")
                                                   .read_text())["table"]}  # fmt: skip
    assert rows["reachable set"]["meets_21"] and rows["SDP full"]["meets_21"] is False
    text = " ".join(r.stdout.split())
    pattern = r"lower planning limits \(with these gains\): planning_limits\.a_max <= [0-9.]+ m/s\^2 \(now 1\.5\)( -|;|$)"
    assert re.search(pattern, text), text
    assert "planning_limits.v_max <=" not in text


def test_a_mission_within_21_is_certified_and_exits_0(tmp_path, cli) -> None:
    """Starting coordinated (x_TC(0) = 0) with ideal following: (21) holds, separation > 0."""
    mission = tmp_path / "hop.yaml"
    mission.write_text(HOP + "following: {type: ideal}\n")
    r = cli("certify", mission, "-o", tmp_path / "run")
    assert r.exit_code == 0, r.stdout + r.stderr
    full = _rows(r.stdout)["SDP full"]
    assert full[7] == "yes"
    assert float(full[8]) > 0
    assert "mission certified (Theorem 1, Remark 6): yes" in " ".join(r.stdout.split())


def test_declared_tracking_bound_is_rho_unless_rho_is_given(tmp_path, cli) -> None:
    def certify(following: str, *extra: str):
        mission = tmp_path / "m.yaml"
        mission.write_text(HOP + f"following: {following}\n")
        out = tmp_path / f"run{len(list(tmp_path.iterdir()))}"
        r = cli("certify", mission, "-o", out, *extra)
        doc = json.loads((out / "certificate.json").read_text()) if out.exists() else None
        return r, doc

    r, doc = certify("{type: ideal, tracking_bound_m: 0.2}")
    assert doc["rho"] == 0.2 and doc["rho_source"] == "declared"
    assert "rho = 0.2 m (declared (following.tracking_bound_m))" in " ".join(r.stdout.split())
    r, doc = certify("{type: ideal, tracking_bound_m: {a: 0.3, b: 0.4}}")
    assert doc["rho"] == 0.5 and doc["rho_source"] == "declared"  # sqrt(0.3^2 + 0.4^2)
    r, doc = certify("{type: ideal, tracking_bound_m: 0.2}", "--rho", "0.1")
    assert doc["rho"] == 0.1 and doc["rho_source"] == "--rho"
    r, doc = certify("{type: ideal}")
    assert doc["rho"] == 0.0 and doc["rho_source"] == "ideal following"
    r, doc = certify("{type: ideal, tracking_bound_m: {a: 0.3}}")
    assert r.exit_code == 2 and doc is None
    assert "following.tracking_bound_m" in r.stderr and "'b'" in r.stderr
    r, doc = certify("{type: ideal, tracking_bound_m: -1}")
    assert r.exit_code == 2 and "tracking_bound_m" in r.stderr


def test_tune_writes_gains_that_improve_the_objective_and_a_valid_tuned_mission(
    tmp_path, cli
) -> None:
    import yaml

    from fleetsync.mission.loader import load_mission

    mission = tmp_path / "hop.yaml"
    mission.write_text(
        HOP.replace("name: hop", "name: hop\ncoordination: {initial_gamma: {a: 0.3}}")
    )
    r = cli("certify", mission, "-o", tmp_path / "run", "--tune", "--apply")
    assert r.exit_code in (0, 3), r.stdout + r.stderr
    doc = json.loads((tmp_path / "run" / "certificate.json").read_text())
    assert doc["tuned_objective"] == "separation"  # rho = 0: ideal following (the default)
    assert doc["tuned_value"] > doc["tuned_own_value"]
    fragment = yaml.safe_load((tmp_path / "run" / "tuned.yaml").read_text())
    assert fragment["coordination"]["a"] == doc["tuned_a"]
    assert fragment["coordination"]["b"] == doc["tuned_b"]
    tuned = load_mission(tmp_path / "run" / "mission_tuned.yaml")
    assert (tuned.coordination.a, tuned.coordination.b) == (doc["tuned_a"], doc["tuned_b"])
    assert tuned.coordination.initial_gamma == {"a": 0.3}  # the rest of the mission is kept
    r = cli("certify", mission, "-o", tmp_path / "run2", "--apply")
    assert r.exit_code == 2 and "--apply needs --tune" in r.stderr


def _certificate(tmp_path, cli, text: str, *args: str) -> tuple[object, dict]:
    mission = tmp_path / "m.yaml"
    mission.write_text(text)
    r = cli("certify", mission, "-o", tmp_path / "run", *args)
    assert "internal error" not in r.stdout + r.stderr
    return r, json.loads((tmp_path / "run" / "certificate.json").read_text())


def test_a_range_network_is_certified_only_over_the_links_the_flown_fleet_can_make(
    tmp_path, cli
) -> None:
    """Far inside R the flown links are the planned ones; at R they are not covered: exit 3."""
    inside, doc = _certificate(tmp_path, cli, HOP.replace("all_to_all", "range, range_m: 10"),
                               "--rho", "0.01")  # fmt: skip
    rows = {r["source"]: r for r in doc["table"]}
    assert rows["flown network"]["valid"] and rows["flown network"]["covers_flown"]
    assert not rows["SDP full"]["covers_flown"]  # it covers the planned links only
    assert doc["flown_possible_link_intervals"] == 0 and doc["certified"] is True
    assert inside.exit_code == 0, inside.stdout + inside.stderr
    at_range, doc = _certificate(tmp_path, cli, HOP.replace("all_to_all", "range, range_m: 3.02"),
                                 "--rho", "0.01", "--force")  # fmt: skip
    assert doc["full_valid"] and not doc["flown_valid"] and doc["certified"] is False
    assert at_range.exit_code == 3
    assert "range network that is flown" in " ".join(at_range.stderr.split())


def test_a_lossy_network_says_how_likely_a_flights_own_losses_are_certified(tmp_path, cli) -> None:
    """network.loss_scenario's N realisations are certified; the mission only when all are."""
    lossless, doc = _certificate(
        tmp_path, cli,
        HOP.replace("{type: all_to_all", "{type: lossy, loss_probability: 0.0"), "--rho", "0",
    )  # fmt: skip
    # eps 5 %, confidence 95 %: N = ceil(ln 0.05 / ln 0.95) = 59, and (0.05)^(1/59) >= 0.95
    assert doc["lossy_certified"] == doc["lossy_draws"] == 59
    assert doc["lossy_probability_lower"] == pytest.approx(0.05 ** (1 / 59))
    assert doc["lossy_probability_lower"] >= 1 - doc["lossy_epsilon"]
    assert doc["certified"] is True and lossless.exit_code == 0
    # no realisation keeps more than the least of them: the printed guarantee is that one
    assert doc["guaranteed_separation_m"] <= doc["lossy_min_guaranteed_separation_m"] + 1e-12
    lossy, doc = _certificate(
        tmp_path, cli,
        HOP.replace("{type: all_to_all", "{type: lossy, loss_probability: 0.9, "
                    "loss_scenario: {epsilon: 0.1, confidence: 0.9}"), "--rho", "0", "--force",
    )  # fmt: skip
    assert doc["lossy_draws"] == 22  # ceil(ln 0.1 / ln 0.9)
    assert 0 < doc["lossy_certified"] < 22 and doc["lossy_probability_lower"] < 0.8
    # the one-sided Clopper-Pearson bound at the confidence asked (90 %), not at 95 %
    k = doc["lossy_certified"]
    assert doc["lossy_probability_lower"] == pytest.approx(beta.ppf(0.1, k, 22 - k + 1), rel=1e-12)
    assert "probability >=" in doc["lossy_covers"] and "90 % confidence" in doc["lossy_covers"]
    # the realisation simulated may be certified; a flight's own is not, so neither is the mission
    assert doc["certified"] is False and lossy.exit_code == 3
    said = " ".join((lossy.stdout + lossy.stderr).split())
    assert f"only {doc['lossy_certified']} of 22 independent realisations keep E" in said
    # a rho (21) cannot admit at kappa = 1: only the reachable set is tried on each draw
    _, doc = _certificate(
        tmp_path, cli,
        HOP.replace("{type: all_to_all", "{type: lossy, loss_probability: 0.2"), "--rho", "5",
        "--force",
    )  # fmt: skip
    assert doc["lossy_draws"] == 59 and doc["lossy_valid"] is None
    assert doc["lossy_certified"] == 0 and doc["lossy_probability_lower"] == 0.0
    assert "only the reachable set was computed" in doc["lossy_covers"]


def test_each_loss_draw_takes_the_coarse_cells_first_and_the_fine_ones_only_if_needed(
    tmp_path, cli, monkeypatch
) -> None:
    """A draw the DRAW_CELL_S cells certify is not computed again; one they leave below E is
    tried on the default cells as well, unless no certificate could reach E."""
    import fleetsync.verify.timing as timing
    from fleetsync.verify.mission_certificate import DRAW_CELL_S
    from fleetsync.verify.timing import ReachOptions

    cells: list[float] = []
    real = timing.reachable_timing

    def counted(*args, **kwargs):
        cells.append((kwargs.get("options") or ReachOptions()).cell_s)
        return real(*args, **kwargs)

    monkeypatch.setattr(timing, "reachable_timing", counted)
    lossless = HOP.replace("{type: all_to_all", "{type: lossy, loss_probability: 0.0")
    _, doc = _certificate(tmp_path, cli, lossless, "--rho", "0")
    assert doc["lossy_certified"] == 59
    assert cells.count(DRAW_CELL_S) == 59 and cells.count(ReachOptions().cell_s) == 1  # the table
    # rho = 1.4 m: 3 m planned less sqrt2 rho is 1.02 m, within reach of E = 1 m, but no draw
    # keeps it on either cells
    cells.clear()
    _, doc = _certificate(tmp_path, cli, lossless, "--rho", "1.4", "--force")
    assert doc["lossy_certified"] == 0
    assert cells.count(DRAW_CELL_S) == 59 and cells.count(ReachOptions().cell_s) == 59 + 1
    # rho = 5 m: 3 m less sqrt2 rho is below E for every realisation: the coarse cells alone
    # give each draw's guarantee (the margin the safety chain needs), and the covers say why
    cells.clear()
    _, doc = _certificate(tmp_path, cli, lossless, "--rho", "5", "--force")
    assert doc["lossy_certified"] == 0 and doc["lossy_valid"] is None
    assert cells.count(DRAW_CELL_S) == 59 and cells.count(ReachOptions().cell_s) == 1
    said = " ".join(doc["lossy_covers"].split())
    assert "which no certificate of a realisation can exceed" in said


def test_a_lossy_guarantee_is_the_least_over_the_realisations_drawn() -> None:
    """The separation printed for a lossy mission is no more than any realisation drawn keeps,
    and a realisation that keeps none leaves none guaranteed."""
    from fleetsync.mission.certfile import LossyCoverage, lossy_guarantee

    def coverage(least: float | None) -> LossyCoverage:
        return LossyCoverage(59, 59, 59, 0.05 ** (1 / 59), 1.0, "", least)

    assert lossy_guarantee(1.3, None) == 1.3  # not lossy: the table's own
    assert lossy_guarantee(1.3, coverage(1.1)) == 1.1
    assert lossy_guarantee(1.0, coverage(1.1)) == 1.0
    assert lossy_guarantee(1.3, coverage(None)) is None
    assert coverage(1.1).all_certified
    assert "at confidence 95 % (59 independent realisations certified)" in coverage(1.1).statement


TDMA = """
name: tdma
vehicles:
  - {name: a, start: [0, 0, 2], goal: [10, 10, 2]}
  - {name: b, start: [10, 0, 2], goal: [0, 10, 2]}
  - {name: c, start: [10, 10, 3], goal: [0, 0, 3]}
  - {name: d, start: [0, 10, 3], goal: [10, 0, 3]}
planner: {final_time: {type: fixed, value: 8}, clearance_margin: 0.5}
network:
  type: schedule
  periodic: true
  schedule:
    - {t_start: 0, t_end: 0.5, edges: [[a, b], [c, d]]}
    - {t_start: 0.5, t_end: 1.0, edges: [[b, c], [d, a]]}
coordination: {initial_gamma: {a: 0.01}}
following: {type: ideal}
"""


def test_a_periodic_schedule_is_certified_over_its_period_not_its_last_interval(
    tmp_path, cli
) -> None:
    """Alternating links (each graph disconnected, their union a ring) are PE with mu > 0 for
    T = 1 s, and the flown network repeats them for ever: the certificate must cover that,
    not the final interval held after t* (which alone is disconnected: nothing certifies)."""
    mission = tmp_path / "tdma.yaml"
    mission.write_text(TDMA)
    r = cli("certify", mission, "-o", tmp_path / "run")
    assert "internal error" not in r.stdout + r.stderr
    doc = json.loads((tmp_path / "run" / "certificate.json").read_text())
    assert doc["schedule_closure"] == "periodic"
    assert doc["schedule_horizon_s"] == pytest.approx(1.0) and doc["schedule_intervals"] == 2
    assert doc["qos_mu"] == pytest.approx(0.25, rel=1e-6)
    assert doc["full_valid"] and doc["full_rate_per_s"] > 0
    assert r.exit_code == 0, r.stdout + r.stderr


def test_a_directed_network_is_not_certified_and_says_so(tmp_path, cli) -> None:
    """Directed links are outside Assumption 2: certify says so (exit 3), never crashes;
    its rows certify the two-way network (the same mission undirected is certified) and
    cover nothing flown; run still flies and writes every file; clearance_margin: auto, which
    needs a certificate, is refused by validate."""
    text = TDMA.replace("periodic: true", "periodic: true\n  directed: true")
    mission = tmp_path / "directed.yaml"
    mission.write_text(text)
    r = cli("certify", mission, "-o", tmp_path / "run")
    assert r.exit_code == 3, r.stdout + r.stderr
    assert "internal error" not in r.stdout + r.stderr
    assert "network.directed" in r.stderr and "Assumption 2" in r.stderr
    doc = json.loads((tmp_path / "run" / "certificate.json").read_text())
    assert not doc["certified"] and doc["full_valid"]
    assert not any(row["covers_flown"] for row in doc["table"])
    r = cli("run", mission, "-o", tmp_path / "flown")
    assert r.exit_code == 3 and "network.directed" in r.stderr, r.stdout + r.stderr
    for name in ("sim.npz", "metrics.json", "certificate.json", "report.md"):
        assert (tmp_path / "flown" / name).exists(), name
    mission.write_text(text.replace("clearance_margin: 0.5", "clearance_margin: auto"))
    r = cli("validate", mission)
    assert r.exit_code == 2 and "planner.clearance_margin" in r.stderr, r.stderr
    mission.write_text(text)
    r = cli("simulate", mission, "-o", tmp_path / "sim")  # flown outside the guarantee
    assert r.exit_code in (0, 3) and (tmp_path / "sim" / "metrics.json").exists(), r.stderr


def test_a_delayed_network_is_not_certified_as_if_it_had_no_delay(tmp_path, cli) -> None:
    """The rows certify the undelayed network; the flown one is late (outside the paper's
    guarantee), so the same mission that is certified without delay is not with it."""
    mission = tmp_path / "tdma.yaml"
    mission.write_text(TDMA.replace("periodic: true", "periodic: true\n  delay_s: 0.05"))
    r = cli("certify", mission, "-o", tmp_path / "run")
    assert r.exit_code == 3, r.stdout + r.stderr
    doc = json.loads((tmp_path / "run" / "certificate.json").read_text())
    assert doc["full_valid"] and not doc["certified"]
    assert not any(row["covers_flown"] for row in doc["table"])
    assert "network.delay_s" in r.stderr and "0.05 s late" in r.stderr
    # with clearance_margin: auto, run closes the safety chain too: its reason is the
    # verdict's, told once
    mission.write_text(
        mission.read_text().replace("clearance_margin: 0.5", "clearance_margin: auto")
    )
    r = cli("run", mission, "-o", tmp_path / "flown")
    assert r.exit_code == 3, r.stdout + r.stderr
    doc = json.loads((tmp_path / "flown" / "certificate.json").read_text())
    assert doc["chain_reason"] == CHAIN_NOT_COVERED
    assert r.stderr.count(" late") == 1, r.stderr


def test_certify_says_which_certificate_it_is_computing() -> None:
    """A long certify stage is not a silent spinner: every phase and every loss realisation of
    a lossy network is announced to the progress callback."""
    from fleetsync.mission.certify import certify_mission
    from fleetsync.mission.loader import mission_from_text
    from fleetsync.mission.pipeline import plan_mission

    m = mission_from_text(
        HOP.replace(
            "{type: all_to_all, qos_window_s: 1.0}",
            "{type: lossy, loss_probability: 0.2, update_period_s: 0.5, qos_window_s: 1.0, "
            "loss_scenario: {epsilon: 0.14}}",  # 20 realisations
        )
    )
    LOSSY_DRAWS = 20
    outcome = plan_mission(m)
    notes: list[str] = []
    certify_mission(m, list(outcome.plan.trajectories), planned_separation_m=3.0, rho=0.0,
                    rho_source="ideal", progress=notes.append)  # fmt: skip
    assert any("full-state certificate" in n for n in notes)
    assert any("SDP (28)" in n for n in notes)
    done = [n.split(" done")[0] for n in notes if " done (" in n]
    assert done == [f"loss realisation {k + 1} of {LOSSY_DRAWS}" for k in range(LOSSY_DRAWS)]
    # the table's own: the rates tried and the re-check, not one line for minutes
    assert any(n.startswith("the full-state certificate (") and "(try 1)" in n for n in notes)
    # the reachable set keeps E on every realisation: no full-state certificate inside them
    assert not any("loss realisation" in n and "re-check" in n for n in notes)


def test_no_valid_certificate_says_why_once(tmp_path, cli) -> None:
    """A schedule that ends on a disconnected graph (not periodic: held after t*) has no
    certificate; the one error line says why (the full-state row's reason), once."""
    mission = tmp_path / "ends-cut.yaml"
    text = TDMA.replace("periodic: true", "periodic: false")
    mission.write_text(text.replace("clearance_margin: 0.5", "clearance_margin: auto"))
    r = cli("certify", mission, "-o", tmp_path / "run")
    assert r.exit_code == 3, r.stdout + r.stderr
    error = r.stderr.strip().splitlines()[-1]
    assert "no certificate is valid" in error and "(SDP full: " in error
    assert "not exponentially stable" in error
    assert "no coordination certificate is valid" not in error  # the chain's, implied


def test_the_loss_draws_give_the_same_numbers_on_one_thread_or_two(monkeypatch) -> None:
    """The draws run on two threads where two CPUs are usable: the figures do not depend on it."""
    import fleetsync.mission.certify as mission_certify
    from fleetsync.mission.loader import mission_from_text
    from fleetsync.mission.pipeline import plan_mission

    m = mission_from_text(
        HOP.replace(
            "{type: all_to_all, qos_window_s: 1.0}",
            "{type: lossy, loss_probability: 0.7, update_period_s: 0.3, qos_window_s: 1.0, "
            "loss_scenario: {epsilon: 0.14}}",  # 20 realisations
        )
    )
    trajectories = list(plan_mission(m).plan.trajectories)

    def lossy(cpus: int) -> dict:
        monkeypatch.setattr(mission_certify, "usable_cpus", lambda: cpus)
        doc = mission_certify.certify_mission(
            m, trajectories, planned_separation_m=3.0, rho=0.0, rho_source="ideal"
        ).document
        return {k: v for k, v in doc.items() if k.startswith("lossy_")}

    two = lossy(2)
    assert two["lossy_draws"] == 20 and 0 < two["lossy_certified"] < 20
    assert lossy(1) == two


RING6 = """
name: ring6
vehicles:
  - {name: a, start: [10, 0, 2], goal: [-10, 0, 2]}
  - {name: b, start: [5, 8.66, 2], goal: [-5, -8.66, 2]}
  - {name: c, start: [-5, 8.66, 2], goal: [5, -8.66, 2]}
  - {name: d, start: [-10, 0, 2], goal: [10, 0, 2]}
  - {name: e, start: [-5, -8.66, 2], goal: [5, 8.66, 2]}
  - {name: f, start: [5, -8.66, 2], goal: [-5, 8.66, 2]}
geofence: {min: [-30, -30, 2], max: [30, 30, 2]}
network: {type: range, range_m: 12.0}
following: {type: ideal}
"""


# ending at rest: no braking stop takes the ring apart after the arrival
RING6_AT_REST = (
    re.sub(r"goal: (\[[^]]*\])\}", r"goal: \1, goal_velocity: [0, 0, 0]}", RING6)
    + "vehicle_defaults: {limits: {v_min: 0.0}, planning_limits: {v_min: 0.0}}\n"
)


def test_an_uncovered_range_network_says_which_part_of_the_error_is_the_sampling(
    tmp_path, cli
) -> None:
    """With no initial error and ideal following the family row's whole band is the planned
    motion within a sample interval: its advice does not tell the user to lower errors the
    mission lacks. (That mission flies exactly its central flight, which the reachable set over
    the flown network certifies; 0.3 s of initial error is certified by neither.)"""
    mission = tmp_path / "ring6.yaml"
    mission.write_text(RING6_AT_REST)
    r = cli("certify", mission, "-o", tmp_path / "exact")
    assert r.exit_code == 0, r.stdout + r.stderr
    doc = json.loads((tmp_path / "exact" / "certificate.json").read_text())
    assert doc["guarantee_source"] == "flown reachable set"
    assert "the planned motion within one sample interval" in doc["flown_reason"]
    assert "lower the initial errors or rho" not in doc["flown_reason"]
    mission.write_text(RING6_AT_REST + "coordination: {initial_gamma: {a: 0.3}}\n")
    r = cli("certify", mission, "-o", tmp_path / "late")
    assert r.exit_code == 3, r.stdout + r.stderr
    doc = json.loads((tmp_path / "late" / "certificate.json").read_text())
    assert "lower the initial errors or rho" in doc["flown_reason"]


@pytest.mark.parametrize("margin_auto", [False, True], ids=["margin", "auto"])
def test_a_guaranteed_separation_below_e_says_what_the_mission_can_still_change(margin_auto):
    # a covering certificate meets (21) but keeps only 0.8 m of E = 1 m: a mission planned
    # with auto is not told to plan with auto (its safety chain says why the margin fell short)
    from fleetsync.mission.certfile import CertificateRow, RowSeparation
    from fleetsync.mission.certify import verdict

    row = CertificateRow("SDP full", True, 1.0, 1.0, 0.1, "", "", True, admissible_error=0.1,
                         meets_21=True, separation=RowSeparation(0.8, 1.2, 0.1, 0.1))  # fmt: skip
    certified, why = verdict([row], rho=0.01, clearance_m=1.0, margin_auto=margin_auto)
    assert not certified and len(why) == 1
    assert "guaranteed separation (0.8 m) is below E = 1 m" in why[0]
    assert ("plan with planner.clearance_margin: auto" in why[0]) is not margin_auto
    assert ("the safety chain's reason says why" in why[0]) is margin_auto


def test_a_separation_of_rows_that_do_not_cover_the_flight_is_not_called_guaranteed():
    # a valid row of the planned network only (a range network is flown): what it would keep
    # is no guarantee, and the refusal must not print it as one beside "guaranteed: none"
    from fleetsync.mission.certfile import CertificateRow, RowSeparation
    from fleetsync.mission.certify import verdict

    row = CertificateRow("SDP full", True, 1.0, 1.0, 0.1, "", "", False, admissible_error=0.1,
                         meets_21=True, separation=RowSeparation(0.7959, 1.2, 0.1, 0.1))  # fmt: skip
    certified, why = verdict([row], rho=0.01, clearance_m=1.0)
    assert not certified
    assert not any("guaranteed separation" in w for w in why), why
    assert "would keep (0.7959 m) is below E = 1 m" in why[0]
    assert any("not the range network that is flown" in w for w in why)


def test_a_separation_that_is_none_says_what_each_row_loses_to_timing(tmp_path, cli) -> None:
    """The note of a row whose separation bound is <= 0 names its own timing loss: the
    reachable set's is each pair's gap at the speed its paths reach (docs/math.md), not the
    sqrt2 v_d,max sup||xi|| of the full-state rows, which it printed before."""
    mission = tmp_path / "lanes.yaml"
    mission.write_text(
        "name: lanes\n"
        "vehicles:\n"
        "  - {name: a, start: [0, 0, 1], goal: [2, 0, 1]}\n"
        "  - {name: b, start: [0, 1.2, 1], goal: [2, 1.2, 1]}\n"
        "network: {type: all_to_all, qos_window_s: 1.0}\n"
        "coordination: {initial_gamma: {a: 0.6}}\n"  # 0.6 s ahead in lanes 1.2 m apart
    )
    r = cli("certify", mission, "-o", tmp_path / "run")
    assert r.exit_code == 3, r.stdout + r.stderr
    text = " ".join((r.stdout + r.stderr).split())
    reach = text.split("reachable set: guaranteed separation: none")[1].split("))")[0]
    full = text.split("SDP full: guaranteed separation: none")[1].split("))")[0]
    assert "the paths' top speed times the pair's timing gap" in reach
    assert "sqrt2 v_d,max" not in reach
    assert "sqrt2 v_d,max sup||xi||" in full


@pytest.mark.parametrize("margin", ["2.0", "auto"])
def test_where_21_fails_no_separation_is_guaranteed(tmp_path, cli, margin) -> None:
    """Theorem 1 needs (21) for the bound (6) that Remark 6's separation rests on: a fuzzed
    auto mission whose (21) failed closed its safety chain anyway and printed a guaranteed
    separation. Now the chain stops with CHAIN_NO_BOUND and nothing reads as guaranteed."""
    from fleetsync.mission.safety import CHAIN_NO_BOUND

    # rho = 1 m: beyond (21)'s 0.018 for these gains, and beyond what the reachable set's
    # (6)-(7) admit at the speeds and accelerations these paths reach (0.6 m is within them)
    mission = tmp_path / "rho.yaml"
    mission.write_text(
        TDMA.replace("following: {type: ideal}", "following: {type: ideal, tracking_bound_m: 1.0}")
        .replace("clearance_margin: 0.5", f"clearance_margin: {margin}")
    )  # fmt: skip
    r = cli("run", mission, "-o", tmp_path / "run")
    assert r.exit_code == 3, r.stdout + r.stderr
    doc = json.loads((tmp_path / "run" / "certificate.json").read_text())
    rows = {row["source"]: row for row in doc["table"]}
    full, reach = rows["SDP full"], rows["reachable set"]
    assert full["valid"] and full["meets_21"] is False and not doc["certified"]
    assert reach["valid"] and reach["meets_21"] is False
    assert doc["guaranteed_separation_m"] is None
    if margin == "auto":
        assert doc["chain_closed"] is False and doc["chain_reason"] == CHAIN_NO_BOUND
        assert doc["clearance_margin_m"] == 0.0
    else:
        assert reach["guaranteed_separation_m"] > 0.0  # the bound, were (6)-(7) met
    summary = r.stdout[r.stdout.index("mission summary") :]
    assert re.search(r"guaranteed separation \(Remark 6\) +│ +none", summary), summary


def test_desired_offsets_leave_no_separation_guaranteed(tmp_path, cli) -> None:
    """Remark 6 bounds the separation along the plan's simultaneous schedule; desired offsets
    fly another geometry. A fuzzed mission with an offset step of 0.5 s was 'guaranteed'
    4.39 m and flew 4.26 m apart. The certificate (which the same mission without offsets
    passes) now guarantees nothing and says why, once."""
    from fleetsync.mission.certify import OFFSETS_REASON

    mission = tmp_path / "offsets.yaml"
    mission.write_text(
        TDMA.replace(
            "coordination: {initial_gamma: {a: 0.01}}",
            "coordination:\n  initial_gamma: {a: 0.01}\n"
            "  offsets: [{t: 0, offsets: {a: 0.0}}, {t: 2, offsets: {a: 0.3}}]",
        ).replace("clearance_margin: 0.5", "clearance_margin: auto")
    )
    r = cli("run", mission, "-o", tmp_path / "run")
    assert r.exit_code == 3, r.stdout + r.stderr
    doc = json.loads((tmp_path / "run" / "certificate.json").read_text())
    full = next(row for row in doc["table"] if row["source"] == "SDP full")
    assert full["valid"] and full["guaranteed_separation_m"] is None
    assert not doc["certified"] and doc["not_certified_because"] == [OFFSETS_REASON]
    assert doc["chain_closed"] is False and doc["chain_reason"] == OFFSETS_REASON
    assert " ".join(r.stderr.split()).count("Remark 6 bounds the separation") == 1


@pytest.mark.parametrize(
    "network",
    [
        "{type: lossy, loss_probability: 0.5, update_period_s: 0.05, seed: 2, qos_window_s: 1.0}",
        "{type: lossy, loss_probability: 0.4, update_period_s: 0.07, seed: 5, qos_window_s: 1.0}",
    ],
)
def test_the_certified_loss_pattern_is_the_flown_one_at_its_own_switch_times(network) -> None:
    """Mask updates every 0.05 s fall off the 0.02 s sampling grid: the certified Laplacian
    was the previous sample's on 10 % of the mission. Now the certified schedule equals the
    network model (the flown links) at every instant of the mission."""
    from fleetsync.coordination.graphs import laplacian
    from fleetsync.mission.certify import mission_schedule, nominal_schedule
    from fleetsync.mission.loader import mission_from_text
    from fleetsync.mission.pipeline import plan_mission
    from fleetsync.mission.translate import network_model

    m = mission_from_text(HOP.replace("{type: all_to_all, qos_window_s: 1.0}", network))
    trajectories = list(plan_mission(m).plan.trajectories)
    schedule = mission_schedule(m, *nominal_schedule(m, trajectories))
    horizon = max(tr.duration for tr in trajectories)
    model = network_model(m, horizon)
    probe = np.linspace(0.0, horizon, 4001)[:-1] + 0.5 * horizon / 4000
    seg = np.searchsorted(schedule.switch_times, probe, side="right") - 1
    certified = schedule.laplacians[np.minimum(seg, schedule.num_intervals - 1)]
    positions = np.stack([tr.evaluate(probe) for tr in trajectories], axis=1)
    flown = laplacian(np.stack([model.adjacency(t, positions[k]) for k, t in enumerate(probe)]))
    wrong = np.abs(certified - flown).max(axis=(1, 2)) > 0
    assert not wrong.any(), f"certified != flown on {wrong.mean():.1%} of the mission"


def _planned(text: str):
    from fleetsync.mission.loader import mission_from_text
    from fleetsync.mission.pipeline import plan_mission

    m = mission_from_text(text)
    return m, list(plan_mission(m).plan.trajectories)


def test_a_delayed_network_shows_no_guaranteed_separation_and_no_range_row() -> None:
    """An all-to-all network with a delay: no row covers what is flown, so none shows a
    guaranteed separation, and there is no range-family row (it used the default 20 m)."""
    import fleetsync.mission.certify as mission_certify

    delayed = "{type: all_to_all, qos_window_s: 1.0, delay_s: 0.05}"
    m, trajectories = _planned(HOP.replace("{type: all_to_all, qos_window_s: 1.0}", delayed))
    cert = mission_certify.certify_mission(
        m, trajectories, planned_separation_m=3.0, rho=0.01, rho_source="declared"
    ).certificate
    assert "flown network" not in [r.source for r in cert.rows]
    assert not any(k.startswith("flown_") for k in cert.record)
    assert not any(r.covers_flown for r in cert.rows)
    full = next(r for r in cert.rows if r.source == "SDP full")
    assert full.valid and full.meets_21 is True  # the undelayed network would be fine
    for row in cert.rows:
        shown = mission_certify.display_row(row)[-1]
        assert not re.search(r"\d", shown), (row.source, shown)
    assert not cert.certified


def test_the_family_rows_21_uses_the_flown_familys_largest_laplacian(monkeypatch) -> None:
    """(21) of the flown-network row with the family's max ||L_F||, not the nominal max ||L||."""
    from dataclasses import replace

    import fleetsync.mission.certify as mission_certify

    m, trajectories = _planned(HOP.replace("all_to_all", "range, range_m: 10"))
    real = mission_certify.flown_family
    seen = {}

    def bigger(*args, **kwargs):
        fam = real(*args, **kwargs)
        assert fam.family is not None
        seen["norm"] = 3.0 * fam.family.laplacian_norm  # a family reaching farther links
        seen["inputs"] = kwargs["inputs"]
        return replace(fam, family=replace(fam.family, laplacian_norm=seen["norm"]))

    monkeypatch.setattr(mission_certify, "flown_family", bigger)
    cert = mission_certify.certify_mission(
        m, trajectories, planned_separation_m=3.0, rho=0.01, rho_source="declared"
    ).certificate
    row = next(r for r in cert.rows if r.source == "flown network")
    inputs = seen["inputs"]
    assert seen["norm"] > inputs.laplacian_norm
    want = replace(inputs, laplacian_norm=seen["norm"]).admissible(row.kappa1, row.kappa2)
    nominal = inputs.admissible(row.kappa1, row.kappa2)
    assert want.bound != nominal.bound
    assert row.admissible_error == pytest.approx(want.bound, rel=1e-12)


CROSS = """
name: cross
vehicles:
  - {name: a, start: [0, 0, 2], goal: [12, 0, 2]}
  - {name: b, start: [12, 3, 2], goal: [0, 3, 2]}
network: {type: range, range_m: 13.0}
following: {type: ideal}
"""


def test_the_range_network_is_certified_along_the_references_with_their_braking_stops() -> None:
    """Two ideal vehicles crossing 3 m apart at free end velocity, range 13 m: linked at their
    goals (12.4 m), but the flown references brake on past the goals and the link drops for
    good. Certified ("mission certified: yes") while the paths were held at their goals; now
    the schedule is the flown references' network and nothing certifies the mission."""
    from fleetsync.coordination.graphs import laplacian
    from fleetsync.mission.braking import with_braking
    from fleetsync.mission.certfile import guaranteeing_rows
    from fleetsync.mission.certify import certify_mission, mission_schedule, nominal_schedule

    m, trajectories = _planned(CROSS)
    refs = [with_braking(tr, v.planning_limits.a_max)
            for v, tr in zip(m.vehicles, trajectories, strict=True)]  # fmt: skip
    assert all(r.duration > tr.duration for r, tr in zip(refs, trajectories, strict=True))
    schedule = mission_schedule(m, *nominal_schedule(m, trajectories))
    end = max(r.duration for r in refs)
    probe = np.linspace(0.0, end + 2.0, 3001)
    gap = np.linalg.norm(refs[0].evaluate(probe) - refs[1].evaluate(probe), axis=-1)
    assert gap[-1] > 13.0 and np.linalg.norm(trajectories[0].goal - trajectories[1].goal) < 13.0
    flown = laplacian(np.array([[[0.0, g <= 13.0], [g <= 13.0, 0.0]] for g in gap]))
    seg = np.searchsorted(schedule.switch_times, probe, side="right") - 1
    certified = schedule.laplacians[np.minimum(seg, schedule.num_intervals - 1)]
    wrong = np.abs(certified - flown).max(axis=(1, 2)) > 0
    # sampled every 0.02 s: only the samples' own rounding of the one switch may differ
    assert wrong.mean() < 0.01 and np.all(certified[-1] == flown[-1])
    cert = certify_mission(
        m, trajectories, planned_separation_m=3.0, rho=0.0, rho_source="ideal"
    ).certificate
    assert not cert.certified
    assert not guaranteeing_rows(cert.rows)


def test_the_flown_family_evaluates_the_references_with_their_stops(monkeypatch) -> None:
    """The family's positions are the flown references (braking stops included) and its speed
    bound covers the stops."""
    import fleetsync.mission.certify as mission_certify
    from fleetsync.mission.braking import with_braking

    m, trajectories = _planned(HOP.replace("all_to_all", "range, range_m: 10"))
    refs = [with_braking(tr, v.planning_limits.a_max)
            for v, tr in zip(m.vehicles, trajectories, strict=True)]  # fmt: skip
    assert refs[0].duration > trajectories[0].duration  # HOP ends at speed: a stop follows
    real = mission_certify.flown_family
    seen = {}

    def spy(schedule, full, paths, **kwargs):
        seen["paths"], seen["inputs"] = list(paths), kwargs["inputs"]
        return real(schedule, full, paths, **kwargs)

    monkeypatch.setattr(mission_certify, "flown_family", spy)
    mission_certify.certify_mission(
        m, trajectories, planned_separation_m=3.0, rho=0.01, rho_source="declared"
    )
    probe = np.linspace(0.0, refs[0].duration + 1.0, 500)
    for got, want in zip(seen["paths"], refs, strict=True):
        assert got.duration == pytest.approx(want.duration)
        np.testing.assert_allclose(got.evaluate(probe), want.evaluate(probe), atol=1e-12)
        speed = np.linalg.norm(want.evaluate(probe, 1), axis=-1).max()
        assert seen["inputs"].v_dmax >= speed


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 100_000), pieces=st.integers(1, 3), order=st.sampled_from([1, 2]))
def test_the_reachable_rows_path_maxima_bound_the_path_and_are_tight(seed, pieces, order):
    """The speed and acceleration the reachable rows hold (6)-(7) to: never below the path's
    own (sampled 4000 times), within 3 % of it (one piece's hull alone can be 2x off)."""
    from fleetsync.geometry.trajectory import Trajectory
    from fleetsync.mission.certify import PATH_SPLITS

    rng = np.random.default_rng(seed)
    breaks = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 3.0, pieces))])
    points = rng.uniform(-10, 10, (pieces, 9, 3))
    points[1:, 0] = points[:-1, -1]
    path = Trajectory(breaks, points)
    fine = np.linspace(0.0, path.duration, 4000)
    sampled = float(np.linalg.norm(path.evaluate(fine, order), axis=1).max())
    bound = path.derivative_norm_bound(order, PATH_SPLITS)
    assert bound >= sampled * (1 - 1e-9)
    assert bound <= 1.03 * sampled
    # the subdivision the certify stage pays once for both orders is the same curve
    split = path.subdivided(PATH_SPLITS)
    assert split.n_pieces >= PATH_SPLITS and split.derivative_norm_bound(order) == bound
    np.testing.assert_allclose(split.evaluate(fine, order), path.evaluate(fine, order),
                               rtol=1e-9, atol=1e-9 * max(1.0, sampled))  # fmt: skip
