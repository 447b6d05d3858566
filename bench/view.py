"""Sustained scene update rate of the viewer for 8, 64 and 256 vehicles.

One JSON line per fleet size. A synthetic run (vehicles on a ring fly to the opposite side,
a 10 s log at 100 Hz, range-limited links) is served; a headless Chromium (the system
``chromium``, if installed) connects; then the timeline is stepped as fast as the server
can send it for a few seconds, and a render request (answered by the page only after it
has applied every earlier message) closes the measurement.

Figures, per case:
- ``updates_per_s``: scene updates (every vehicle, trail, link and close pair of one
  instant) per second, up to the page's confirmation;
- ``server_updates_per_s``: the same without waiting for the page;
- ``page_fps``: frames the page rendered per second meanwhile (software WebGL here);
- ``playback_hz``: scene updates per second of the viewer's own playback loop over 3 s
  (its target is ``playback_target_hz``), and ``playback_page_fps`` the page's frame
  rate meanwhile;
- ``build_s``: time to build the scene and plots; ``sync_s``: the closing round trip.

Usage::

    python bench/view.py [--seconds 4] [--sizes 8 64 256]
"""

from __future__ import annotations

import argparse
import json
import shutil
import time

import numpy as np

from planner.trajectory import bezier_trajectory
from web.rundata import RunData, sim_from_arrays
from web.viewer import PLAYBACK_FPS, build_scene, close_server, open_server

CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-dev-shm-usage",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def ring_run(n: int, duration_s: float = 8.0, log_hz: float = 100.0) -> RunData:
    """n vehicles on a ring flying straight to the opposite point, on 8 altitude layers."""
    radius = max(15.0, 2.0 * n / np.pi)
    ang = 2.0 * np.pi * np.arange(n) / n
    z = 5.0 + 1.5 * (np.arange(n) % 8)
    starts = np.stack([radius * np.cos(ang), radius * np.sin(ang), z], axis=1)
    goals = np.stack([-starts[:, 0], -starts[:, 1], z], axis=1)
    s = np.linspace(0.0, 1.0, 4)[:, None, None]
    points = starts[None] + s * (goals - starts)[None]  # (4, n, 3), degree 3
    trajectories = tuple(bezier_trajectory(points[:, i], duration_s) for i in range(n))
    t = np.linspace(0.0, duration_s + 2.0, int((duration_s + 2.0) * log_hz) + 1)
    gamma = t[:, None] + 0.5 * np.sin(ang)[None] * np.exp(-2.0 * t)[:, None]
    gamma_dot = np.gradient(gamma, t, axis=0)
    tau = np.clip(gamma / duration_s, 0.0, 1.0)
    x = starts[None] + tau[:, :, None] * (goals - starts)[None]
    adjacency = np.empty((len(t), n, n), dtype=bool)
    for k in range(len(t)):
        d = np.linalg.norm(x[k, :, None] - x[k, None], axis=-1)
        adjacency[k] = (d <= 20.0) & ~np.eye(n, dtype=bool)
    sim = sim_from_arrays(
        {"t": t, "gamma": gamma, "gamma_dot": gamma_dot, "x": x, "adjacency": adjacency}, n
    )
    names = tuple(f"uav{i + 1}" for i in range(n))
    return RunData("bench", f"ring{n}", names, trajectories, sim, clearance_m=1.0)


def measure(n: int, seconds: float, browser) -> dict:
    run = ring_run(n)
    server = open_server("127.0.0.1", 0)
    try:
        t0 = time.perf_counter()
        viewer = build_scene(server, run, environment_map=False)
        build_s = time.perf_counter() - t0
        page = None
        client = None
        if browser is not None:
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(f"http://127.0.0.1:{server.get_port()}")
            deadline = time.monotonic() + 60
            while not server.get_clients() and time.monotonic() < deadline:
                time.sleep(0.05)
            client = next(iter(server.get_clients().values()))
            client.get_render(64, 64, timeout=120)
            page.evaluate(
                "() => { window.__frames = 0; const f = () => { window.__frames++;"
                " requestAnimationFrame(f); }; requestAnimationFrame(f); }"
            )
        times = np.asarray(run.sim.t)
        updates = 0
        frames0 = page.evaluate("() => window.__frames") if page else 0
        start = time.perf_counter()
        while time.perf_counter() - start < seconds:
            viewer.seek(float(times[updates % len(times)]))
            updates += 1
        pushed = time.perf_counter() - start
        sync_s = None
        if client is not None:
            s0 = time.perf_counter()
            client.get_render(64, 64, timeout=120)
            sync_s = time.perf_counter() - s0
        total = time.perf_counter() - start
        page_fps = None
        if page is not None:
            page_fps = (page.evaluate("() => window.__frames") - frames0) / total
        # real playback: the viewer's own loop at its nominal rate
        viewer.seek(0.0)
        viewer.start()
        f0 = page.evaluate("() => window.__frames") if page else 0
        before, p0 = viewer.frames_rendered, time.perf_counter()
        viewer.play()
        time.sleep(3.0)
        viewer.pause()
        elapsed = time.perf_counter() - p0
        playback_hz = (viewer.frames_rendered - before) / elapsed
        playback_page_fps = None
        if page is not None:
            playback_page_fps = (page.evaluate("() => window.__frames") - f0) / elapsed
        viewer.stop()
        if page is not None:
            page.close()
        return {
            "bench": "view",
            "vehicles": n,
            "batched": viewer.batched,
            "layers": {k: v for k, v in viewer.layers.items() if v},
            "client": "chromium (software WebGL)" if client is not None else "none",
            "updates": updates,
            "updates_per_s": round(updates / total, 1),
            "server_updates_per_s": round(updates / pushed, 1),
            "page_fps": None if page_fps is None else round(page_fps, 1),
            "playback_hz": round(playback_hz, 1),
            "playback_target_hz": PLAYBACK_FPS,
            "playback_page_fps": None if playback_page_fps is None else round(playback_page_fps, 1),
            "sync_s": None if sync_s is None else round(sync_s, 3),
            "build_s": round(build_s, 3),
        }
    finally:
        close_server(server)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=4.0, help="push phase per case, s")
    parser.add_argument("--sizes", type=int, nargs="+", default=[8, 64, 256])
    args = parser.parse_args()
    chromium = shutil.which("chromium")
    if chromium is None:
        for n in args.sizes:
            print(json.dumps(measure(n, args.seconds, None)), flush=True)
        return
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        try:
            for n in args.sizes:
                print(json.dumps(measure(n, args.seconds, browser)), flush=True)
        finally:
            browser.close()


if __name__ == "__main__":
    main()
