"""The viewer in headless Chromium for 8, 64 and 256 vehicles: first frame, page frame rate
paused and playing, and websocket traffic.

One JSON line per fleet size. A synthetic run (vehicles on a ring fly to the opposite side,
a 10 s log at 100 Hz, range-limited links) is served with the viewer's defaults; the system
``chromium`` (software WebGL, as in BROWSER.md) opens it.

Figures, per case:
- ``build_s``: building the scene, panel and charts on the server;
- ``first_frame_s``: from loading the page until the page has drawn the scene (a render
  request, answered only after every earlier message has been applied);
- ``paused_fps``: frames the page draws per second while paused;
- ``orbit_fps``: the same while paused and the camera is dragged with the mouse: Viser
  draws on demand, so an idle paused page ticks without drawing, and this is the rate at
  which the page can draw the scene at all;
- ``playing_fps``: frames per second while the viewer's playback loop runs at 1x;
  ``playing_vs_paused`` and ``playing_vs_orbit`` its ratios to the two above (the target is
  >= 0.8 at 64 vehicles);
- ``playback_hz``: scene updates per second the loop sent meanwhile (target
  ``playback_target_hz``);
- ``ws_kb_per_s_playing`` / ``ws_kb_per_s_paused``: websocket bytes received by the page.

The machine is shared: figures vary by tens of percent between runs.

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


def _frames(page) -> int:
    return int(page.evaluate("() => window.__frames"))


def measure(n: int, seconds: float, browser) -> dict:
    run = ring_run(n)
    server = open_server("127.0.0.1", 0)
    viewer = None
    try:
        t0 = time.perf_counter()
        viewer = build_scene(server, run)
        build_s = time.perf_counter() - t0
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        received = [0]

        def on_socket(ws) -> None:
            ws.on(
                "framereceived", lambda payload: received.__setitem__(0, received[0] + len(payload))
            )

        page.on("websocket", on_socket)
        page.add_init_script(
            "window.__frames = 0; (function f() { window.__frames++;"
            " requestAnimationFrame(f); })();"
        )
        t0 = time.perf_counter()
        page.goto(f"http://127.0.0.1:{server.get_port()}")
        deadline = time.monotonic() + 60
        while not server.get_clients() and time.monotonic() < deadline:
            time.sleep(0.02)
        client = next(iter(server.get_clients().values()))
        client.get_render(64, 64, timeout=120)
        first_frame_s = time.perf_counter() - t0
        page.wait_for_timeout(1000)  # let the page settle

        def window(play: bool) -> tuple[float, float, float]:
            f0, b0, r0, w0 = _frames(page), received[0], viewer.frames_rendered, time.perf_counter()
            if play:
                viewer.seek(0.0)
                viewer.loop = True
                viewer.play()
            time.sleep(seconds)
            elapsed = time.perf_counter() - w0
            fps = (_frames(page) - f0) / elapsed
            kbps = (received[0] - b0) / elapsed / 1e3
            hz = (viewer.frames_rendered - r0) / elapsed
            if play:
                viewer.pause()
            return fps, kbps, hz

        def orbit() -> float:
            """Page frame rate while paused and the camera is dragged (render-bound)."""
            f0, w0 = _frames(page), time.perf_counter()
            page.mouse.move(300, 400)
            page.mouse.down()
            k = 0
            while time.perf_counter() - w0 < seconds:
                k += 1
                page.mouse.move(300 + 40 * np.sin(0.05 * k), 400 + 10 * np.cos(0.05 * k))
            page.mouse.up()
            return (_frames(page) - f0) / (time.perf_counter() - w0)

        viewer.start()
        paused_fps, paused_kbps, _ = window(play=False)
        orbit_fps = orbit()
        playing_fps, playing_kbps, playback_hz = window(play=True)
        page.close()
        return {
            "bench": "view",
            "vehicles": n,
            "layers": sorted(k for k, v in viewer.layers.items() if v),
            "client": "chromium (software WebGL)",
            "build_s": round(build_s, 3),
            "first_frame_s": round(first_frame_s, 2),
            "paused_fps": round(paused_fps, 1),
            "playing_fps": round(playing_fps, 1),
            "orbit_fps": round(orbit_fps, 1),
            "playing_vs_paused": round(playing_fps / paused_fps, 2) if paused_fps else None,
            "playing_vs_orbit": round(playing_fps / orbit_fps, 2) if orbit_fps else None,
            "playback_hz": round(playback_hz, 1),
            "playback_target_hz": PLAYBACK_FPS,
            "ws_kb_per_s_paused": round(paused_kbps, 1),
            "ws_kb_per_s_playing": round(playing_kbps, 1),
        }
    finally:
        if viewer is not None:
            viewer.stop()
        close_server(server)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=4.0, help="each measured window, s")
    parser.add_argument("--sizes", type=int, nargs="+", default=[8, 64, 256])
    args = parser.parse_args()
    chromium = shutil.which("chromium")
    if chromium is None:
        raise SystemExit("bench/view.py needs the system chromium (apt-get install chromium)")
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
