"""Small run folders written by hand, so the viewer tests do not depend on the planner."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

#: Straight-line flights at 5 m height (uav2 0.6 m higher); vehicles 0 and 1 cross above
#: the origin at t = T / 2, 0.6 m apart: closer than E = 1 m.
STARTS = [(-10.0, 0.0, 5.0), (0.0, -10.0, 5.6), (-10.0, 6.0, 5.0), (10.0, -6.0, 5.0)]
GOALS = [(10.0, 0.0, 5.0), (0.0, 10.0, 5.6), (10.0, 6.0, 5.0), (-10.0, -6.0, 5.0)]
NAMES = ["uav1", "uav2", "uav3", "uav4"]
DURATION_S = 6.0
SIM_S = 7.0
RANGE_M = 12.0
#: gamma_i(0) - 0; the log converges as gamma_i(t) = t + d_i exp(-2 t).
GAMMA0 = [0.0, 0.6, -0.4, 0.3]


def line_points(start, goal, degree: int = 3) -> np.ndarray:
    """Control points of a straight segment flown at constant speed."""
    s, g = np.asarray(start, float), np.asarray(goal, float)
    return s + np.linspace(0.0, 1.0, degree + 1)[:, None] * (g - s)


def plan_dict(n: int = 4) -> dict:
    return {
        "format": "fleetsync.plan/1",
        "mission": "crossing",
        "degree": 3,
        "vehicles": [
            {
                "name": NAMES[i],
                "t_final": DURATION_S,
                "control_points": line_points(STARTS[i], GOALS[i]).tolist(),
            }
            for i in range(n)
        ],
        "certified": {},
    }


def sim_arrays(n: int = 4, rate_hz: float = 100.0) -> dict[str, np.ndarray]:
    """A log of law-(20)-like convergence: gamma_i = t + d_i e^{-2t}, ideal following."""
    t = np.linspace(0.0, SIM_S, int(SIM_S * rate_hz) + 1)
    d = np.asarray(GAMMA0[:n])
    gamma = t[:, None] + d[None, :] * np.exp(-2.0 * t)[:, None]
    gamma_dot = 1.0 - 2.0 * d[None, :] * np.exp(-2.0 * t)[:, None]
    tau = np.clip(gamma / DURATION_S, 0.0, 1.0)
    s, g = np.asarray(STARTS[:n]), np.asarray(GOALS[:n])
    x = s[None] + tau[:, :, None] * (g - s)[None]
    dist = np.linalg.norm(x[:, :, None, :] - x[:, None, :, :], axis=-1)
    adjacency = (dist <= RANGE_M) & ~np.eye(n, dtype=bool)[None]
    return {
        "t": t,
        "names": np.array(NAMES[:n]),
        "gamma": gamma,
        "gamma_dot": gamma_dot,
        "gamma_ddot": np.gradient(gamma_dot, t, axis=0),
        "x": x,
        "x_des": x.copy(),
        "adjacency": adjacency,
    }


MISSION_YAML = """\
name: crossing
vehicles:
{vehicles}
clearance: 1.0
geofence: {{min: [-12, -12, 0], max: [12, 12, 10]}}
obstacles:
  - {{type: sphere, center: [5, 3, 8], radius: 1.0}}
  - {{type: box, center: [-5, 3, 1], size: [2, 1, 2]}}
  - {{type: cylinder, center: [5, -3, 1.5], radius: 0.8, height: 3}}
network: {{type: range, range_m: 12, qos_window_s: 1.0}}
"""


V_MAX = [6.0, 6.0, 7.0, 7.0]
A_MAX = [4.0, 4.0, 4.5, 4.5]


def scene_dict(n: int = 4) -> dict:
    """scene.json (fleetsync.scene/1) of the crossing: the facts of MISSION_YAML."""
    return {
        "format": "fleetsync.scene/1",
        "mission": "crossing",
        "names": NAMES[:n],
        "clearance_m": 1.0,
        "geofence": {"min": [-12, -12, 0], "max": [12, 12, 10]},
        "obstacles": [
            {"type": "sphere", "center": [5, 3, 8], "radius": 1.0},
            {"type": "box", "center": [-5, 3, 1], "size": [2, 1, 2]},
            {"type": "cylinder", "center": [5, -3, 1.5], "radius": 0.8, "height": 3},
        ],
        "qos_window_s": 1.0,
        "limits": {"v_max_mps": V_MAX[:n], "a_max_mps2": A_MAX[:n]},
        "planning_limits": {
            "v_min_mps": [0.5] * n,
            "v_max_mps": [4.0] * n,
            "a_max_mps2": [2.0] * n,
        },
    }


def write_run(
    folder: Path, n: int = 4, *, sim: bool = True, mission: bool = True, legacy: bool = False
) -> Path:
    """Write plan.json (+ sim.npz, scene.json) for n <= 4 crossing vehicles.

    legacy writes a mission.yaml instead of scene.json, as run folders did before it.
    """
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "plan.json").write_text(json.dumps(plan_dict(n), indent=1))
    if sim:
        np.savez_compressed(folder / "sim.npz", **sim_arrays(n))
    if mission and not legacy:
        (folder / "scene.json").write_text(json.dumps(scene_dict(n), indent=1))
    elif mission:
        vehicles = "\n".join(
            f"  - {{name: {NAMES[i]}, start: {list(STARTS[i])}, goal: {list(GOALS[i])}, "
            f"limits: {{v_min: 0.0, v_max: {V_MAX[i]}, a_max: {A_MAX[i]}}}, "
            f"planning_limits: {{v_min: 0.5, v_max: 4.0, a_max: 2.0}}}}"
            for i in range(n)
        )
        (folder / "mission.yaml").write_text(MISSION_YAML.format(vehicles=vehicles))
    return folder


#: A flight verdict as metrics.json holds it (mission.metrics): separation broken near the
#: crossing at t = 3 s, acceleration kept.
VERDICT = {
    "ok": False,
    "checks": [
        {
            "key": "separation",
            "label": "separation >= E",
            "ok": False,
            "worst": 0.4,
            "limit": 1.0,
            "unit": "m",
            "vehicles": ["uav1", "uav2"],
            "t_s": 3.0,
            "message": "uav1-uav2 0.40 m apart at t = 3.00 s, E = 1 m",
        },
        {
            "key": "accel",
            "label": "acceleration",
            "ok": True,
            "worst": 2.0,
            "limit": 4.0,
            "unit": "m/s^2",
            "vehicles": [],
            "t_s": None,
            "message": "",
        },
    ],
    "intervals": [
        {"key": "separation", "t_start_s": 2.9, "t_end_s": 3.1, "vehicles": ["uav1", "uav2"]}
    ],
}


#: A one-sample spike of uav3's commanded acceleration (at log index SPIKE_K), m/s^2.
SPIKE_K = 233
SPIKE_MPS2 = 9.0


def write_verdict_run(folder: Path) -> Path:
    """The crossing with the commanded derivatives logged (one sample of uav3's commanded
    acceleration spiking to about SPIKE_MPS2) and its flight verdict, computed by the
    mission layer's own :func:`fleetsync.mission.verdict.flight_verdict`."""
    from fleetsync.mission.verdict import FlightEnvelope, flight_verdict

    write_run(folder)
    arrays = sim_arrays()
    t, x = arrays["t"], arrays["x"]
    # x_d = s + (gamma / T) (g - s) on the path: xdot_d = gamma_dot / T (g - s), and
    # xddot_d = gamma_ddot / T (g - s); at rest before and after it
    on = ((arrays["gamma"] > 0) & (arrays["gamma"] < DURATION_S))[:, :, None]
    chord = (np.asarray(GOALS[:4]) - np.asarray(STARTS[:4]))[None] / DURATION_S
    xdot = on * arrays["gamma_dot"][:, :, None] * chord
    xddot = on * arrays["gamma_ddot"][:, :, None] * chord
    xddot[SPIKE_K, 2] += (0.0, 0.0, SPIKE_MPS2)
    n = x.shape[1]
    rotations = np.broadcast_to(np.eye(3), (len(t), n, 3, 3)).copy()
    arrays.update(
        xdot_des=xdot,
        xddot_des=xddot,
        e_x_norm=np.linalg.norm(arrays["x_des"] - x, axis=-1),
        R=rotations,
    )
    np.savez_compressed(folder / "sim.npz", **arrays)
    envelope = FlightEnvelope(
        names=tuple(NAMES[:n]),
        clearance_m=1.0,
        v_min_mps=np.zeros(n),
        v_max_mps=np.array(V_MAX[:n]),
        a_max_mps2=np.array(A_MAX[:n]),
        t_final_s=np.full(n, DURATION_S),
        tilt_max_deg=np.full(n, 90.0),
    )
    verdict = flight_verdict(
        t, x, R=rotations, xdot_des=xdot, xddot_des=xddot, gamma=arrays["gamma"],
        e_x_norm=arrays["e_x_norm"], rotor_thrust_n=None, envelope=envelope,
    )  # fmt: skip
    (folder / "metrics.json").write_text(json.dumps({"flight_verdict": verdict.to_dict()}))
    return folder
