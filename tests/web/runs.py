"""Small run folders written by hand, so the viewer tests do not depend on the planner."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

#: Straight-line flights at 5 m height; vehicles 0 and 1 cross the origin at t = T / 2.
STARTS = [(-10.0, 0.0, 5.0), (0.0, -10.0, 5.0), (-10.0, 6.0, 5.0), (10.0, -6.0, 5.0)]
GOALS = [(10.0, 0.0, 5.0), (0.0, 10.0, 5.0), (10.0, 6.0, 5.0), (-10.0, -6.0, 5.0)]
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


def write_run(folder: Path, n: int = 4, *, sim: bool = True, mission: bool = True) -> Path:
    """Write plan.json (+ sim.npz, mission.yaml) for n <= 4 crossing vehicles."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "plan.json").write_text(json.dumps(plan_dict(n), indent=1))
    if sim:
        np.savez_compressed(folder / "sim.npz", **sim_arrays(n))
    if mission:
        vehicles = "\n".join(
            f"  - {{name: {NAMES[i]}, start: {list(STARTS[i])}, goal: {list(GOALS[i])}}}"
            for i in range(n)
        )
        (folder / "mission.yaml").write_text(MISSION_YAML.format(vehicles=vehicles))
    return folder
