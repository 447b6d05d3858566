"""Real-time factor of the closed loop (SE(3) followers at 1 kHz): swap8, and rings of n vehicles.

One JSON line per case. Each case is simulated once cold (numba compiles, or loads its cache)
and then ``--repeats`` times warm; the figures are:

- ``real_time_factor``: simulated seconds per wall second of the compiled loop, best warm run
  (``loop_wall_s``), without compilation and set-up;
- ``compile_s``: first call minus a warm call (numba compilation of the loop and its kernels,
  or the load of numba's on-disk cache when ``numba_cache`` is "warm");
- ``setup_s``: Python-side set-up of a warm call (padding the paths, compiling the network);
- ``cpu_real_time_factor``: the same with the loop's CPU time (``loop_cpu_s``, the calling
  thread's), which a machine shared with other jobs inflates far less than the wall time;
- ``us_per_step``, ``us_per_vehicle_step``: loop CPU time per fixed step, and per step and
  vehicle;
- ``ideal_us_per_step``: the same loop with the ideal follower at the same step, i.e. the cost
  of references, network and law (20) alone;
- ``network``: every case uses the range network of 20 m
  (:class:`fleetsync.coordination.networks.RangeLimited`, on all-to-all), whose links the loop
  keeps in place (:func:`fleetsync.coordination.network_kernels.links_core`: the range tested
  between rebuilds only for the pairs near R) and sums law (20) over; ``mean_link_fraction`` is
  the share of the n (n - 1) ordered pairs linked, averaged over the logged samples (the ring's
  vehicles all pass the centre, so its network is dense half the flight: law (20)'s sum stays
  O(n^2) per step, in vector loops, and the range test is O(n) plus the pairs near R).

Cases: ``swap8`` (8 vehicles, corners and edge midpoints of a 40 m room at 10 m, each to the
opposite point in t* = 8.8 s, range 20 m, the paper's gains and initial gammas, random input
disturbances, UAV 8 displaced by (-3, 2, 0) m), and ``ring{n}`` (n vehicles on a circle of
radius 28.3 m, each to the antipodal point in 8.8 s, the same network, disturbances and gains,
gamma(0) = 0.2 s on every 4th vehicle: with the paper's 1-3 s spread and 28 or more neighbours,
law (20) with a = 1.5 commands up to 150 m/s^2 and the SE(3) fleet cannot follow).
The trajectories are degree-8 Bezier curves built here (the swap8 planner is not used): each
path is a straight line with a smoothstep timing, bent sideways by up to 5 m so that the
vehicles pass the centre on a roundabout instead of all at one point.

Usage::

    python bench/simulate.py [--repeats 3] [--sizes 8 32 128] [--duration 11] [--cold-cache]

(``--sizes 256`` is the size of the goal of issue 33: under 0.6 us per vehicle-step; a
1024-vehicle run logs its links, (1101, 1024, 1024) booleans, 1.2 GB, for 11 s.)

``--cold-cache`` points numba at an empty cache directory first, so that ``compile_s`` is a
real compilation.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import tempfile
import time


def _paths(starts, duration_s, degree=8, bend_m=5.0):
    import numpy as np

    from fleetsync.geometry.bernstein import elevate
    from fleetsync.geometry.trajectory import bezier_trajectory

    # Cubic smoothstep s(tau) = 3 tau^2 - 2 tau^3 (Bernstein [0, 0, 1, 1]): rest to rest, peak
    # speed 1.5 L / t*, peak acceleration 6 L / t*^2 (9.6 m/s and 4.4 m/s^2 for 57 m in 8.8 s).
    along = elevate(np.array([[0.0], [0.0], [1.0], [1.0]]), degree - 3)[:, 0]
    side = np.zeros(degree + 1)
    side[2:-2] = 1.0
    # Value of the side profile at tau = 1/2 (the curve's midpoint): 1 - 2 (b_0 + b_1)(1/2).
    side_mid = 1.0 - 2 * sum(math.comb(degree, k) / 2**degree for k in range(2))
    trajectories = []
    for s in starts:
        goal = np.array([-s[0], -s[1], s[2]])
        d = goal - s
        normal = np.array([d[1], -d[0], 0.0]) / np.linalg.norm(d[:2])
        points = s + along[:, None] * d + (bend_m / side_mid) * side[:, None] * normal
        trajectories.append(bezier_trajectory(points, duration_s))
    return trajectories


def _case(name, starts, gamma0, offsets, args, gamma0_text):
    import numpy as np

    from fleetsync.coordination.networks import RangeLimited
    from fleetsync.following import random_disturbance
    from fleetsync.mission.closed_loop import ClosedLoopOptions, SE3Follower, simulate_closed_loop

    n = len(starts)
    trajectories = _paths(np.asarray(starts, dtype=float), 8.8)
    disturbance = random_disturbance(
        n, 1.0, [0.02, 0.02, 0.005], duration_s=args.duration + 1.0, period_s=0.5, seed=7
    )
    follower = SE3Follower(disturbance=disturbance, position_offset_m=offsets)
    kwargs = dict(
        duration_s=args.duration, a=1.5, b=3.6, delta=3.0, gamma0=gamma0, dt_s=1e-3,
        log_dt_s=0.01,
    )  # fmt: skip

    def run(follower_):
        start = time.perf_counter()
        options = ClosedLoopOptions(follower=follower_, **kwargs)
        log = simulate_closed_loop(trajectories, RangeLimited(20.0), options)
        return log, time.perf_counter() - start

    cold_log, first_s = run(follower)
    warm = [run(follower) for _ in range(args.repeats)]
    best_log, best_total = min(warm, key=lambda r: r[0].wall_time_s)
    best_cpu = min(r[0].cpu_time_s for r in warm)
    ideal = [run("ideal")[0].cpu_time_s for _ in range(args.repeats)]
    steps = round(best_log.t[-1] / best_log.dt_s)
    loop_s = best_log.wall_time_s
    spread = np.ptp(best_log.gamma - best_log.offsets, axis=1)
    return {
        "case": name,
        "n": n,
        "follower": "se3",
        "step_s": best_log.dt_s,
        "simulated_s": float(best_log.t[-1]),
        "steps": steps,
        "network": "range 20 m",
        "disturbance": "random, |thrust| <= 1 N, |moment| <= (0.02, 0.02, 0.005) N m",
        "trajectories": "bench-built degree-8 Bezier (planner not used)",
        "gamma0": gamma0_text,
        "real_time_factor": round(best_log.t[-1] / loop_s, 1),
        "cpu_real_time_factor": round(best_log.t[-1] / best_cpu, 1),
        "loop_wall_s": round(loop_s, 4),
        "loop_cpu_s": round(best_cpu, 4),
        "us_per_step": round(best_cpu / steps * 1e6, 2),
        "us_per_vehicle_step": round(best_cpu / steps / n * 1e6, 3),
        "ideal_us_per_step": round(min(ideal) / steps * 1e6, 2),
        "compile_s": round(first_s - best_total, 2),
        "setup_s": round(best_total - loop_s, 4),
        "numba_cache": "cold" if args.cold_cache else "warm",
        "max_e_x_m": round(float(best_log.e_x_norm.max()), 3),
        "final_e_x_m": round(float(best_log.e_x_norm[-1].max()), 4),
        "final_gamma_spread_s": float(spread[-1]),
        "mean_link_fraction": round(float(best_log.adjacency.mean()) * n / max(n - 1, 1), 3),
        "deterministic": bool(np.array_equal(cold_log.x, best_log.x)),
        "load_average_1min": round(os.getloadavg()[0], 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sizes", type=int, nargs="*", default=[8, 32, 128])
    parser.add_argument("--duration", type=float, default=11.0, help="simulated seconds")
    parser.add_argument("--cold-cache", action="store_true")
    args = parser.parse_args()
    if args.cold_cache:
        os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="fleetsync-numba-")
    import numba
    import numpy as np  # after NUMBA_CACHE_DIR, which numba reads at import

    host = {"python": platform.python_version(), "numba": numba.__version__,
            "cpus": os.cpu_count()}  # fmt: skip
    room = np.array([[-20, -20], [0, -20], [20, -20], [20, 0], [20, 20], [0, 20], [-20, 20],
                     [-20, 0]], dtype=float)  # fmt: skip
    starts = np.column_stack([room, np.full(8, 10.0)])
    gamma0 = np.zeros(8)
    gamma0[[0, 3, 5, 7]] = [2.0, 3.0, 1.0, 1.5]
    offsets = np.zeros((8, 3))
    offsets[7] = [-3.0, 2.0, 0.0]
    offsets[2] = [0.5, 0.5, 0.0]
    swap8 = _case(
        "swap8", starts, gamma0, offsets, args, "paper: uav1 2, uav4 3, uav6 1, uav8 1.5 s"
    )
    print(json.dumps({**swap8, **host}), flush=True)
    for n in args.sizes:
        angle = 2 * np.pi * np.arange(n) / n
        ring = np.column_stack([28.3 * np.cos(angle), 28.3 * np.sin(angle), np.full(n, 10.0)])
        g0 = np.zeros(n)
        g0[::4] = 0.2  # the paper's 1-3 s spread drives a dense fleet far past its limits
        off = np.zeros((n, 3))
        off[-1] = [-3.0, 2.0, 0.0]
        case = _case(f"ring{n}", ring, g0, off, args, "0.2 s on every 4th vehicle")
        print(json.dumps({**case, **host}), flush=True)


if __name__ == "__main__":
    sys.exit(main())
