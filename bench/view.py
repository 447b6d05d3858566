"""The viewer in headless Chromium for 8, 64 and 256 vehicles: first frame, the page's drawing
rate paused, orbiting and playing, and websocket traffic.

One JSON line per fleet size. A synthetic run (vehicles on a ring fly to the opposite side,
a 10 s log at 100 Hz, range-limited links) is served with the viewer's defaults; the system
``chromium`` (software WebGL, as in BROWSER.md) opens it at 1280 x 800.

How frames are counted. Viser draws on demand (three.js ``frameloop="demand"``): an idle page
keeps ticking requestAnimationFrame at the display rate without drawing anything. So the
page is instrumented (an init script) at two levels:

- *ticks*: requestAnimationFrame callbacks, whether or not anything is drawn;
- *draws*: calls of the three.js scene's ``onBeforeRender``, one per drawn frame;
- *moved draws*: draws in which the fleet differs from the previous draw: a signature of
  every instanced mesh's instance positions (vehicles, references, halos) is computed at
  each draw and compared with the last one. A frame where nothing moved does not count.

Figures, per case:

- ``build_s``: building the scene, panel and charts on the server;
- ``first_frame_s``: from loading the page until the page has drawn the scene (a render
  request, answered only after every earlier message has been applied);
- ``paused_fps``: rAF ticks per second of the idle paused page (what earlier versions of
  this script called the paused rate: an upper bound set by the display, not a drawing rate;
  ``paused_draws_per_s`` is how often it actually drew meanwhile);
- ``orbit_fps``: draws per second while paused and the camera is dragged with the mouse:
  every tick redraws the whole scene, so this is the rate at which the page can draw the
  scene at all (the honest paused baseline);
- ``playing_fps``: moved draws per second while the viewer's playback loop runs at 1x
  (``playing_draws_per_s``: all draws; ``playing_ticks_per_s``: rAF ticks);
- ``playing_vs_orbit``: playing_fps / orbit_fps, what playback costs beyond drawing;
  ``playing_vs_paused``: playing_fps / paused_fps, which issue 16 asks to be at least
  ``target_playing_vs_paused`` (0.8) at 64 vehicles; ``meets_target`` says whether it is.
  ``playing_vs_paused_cap`` = playback_target_hz / paused_fps is the most the playback
  loop's rate allows however fast the page draws (30 Hz over a ~50 Hz idle page: ~0.6);
  at 0.8 of the idle rAF rate a drawn frame would have to take under about 25 ms;
- ``frame_ms_orbit`` / ``frame_ms_playing``: median time between consecutive draws;
- ``cpu_ms_per_draw_orbit`` / ``_playing``: CPU time of every browser process (user +
  system, from /proc) per drawn frame: what a frame costs, less hostage to the other jobs
  on a shared machine than the wall-clock rates (software WebGL runs on the CPU);
- ``playback_hz``: scene updates per second the loop sent meanwhile (its target is
  ``playback_target_hz``);
- ``ws_kb_per_s_paused`` / ``ws_kb_per_s_playing``: websocket bytes received by the page;
- ``canvas_px_playing``: the 3D canvas's drawing buffer while playing (Viser's adaptive pixel
  ratio lowers it to 0.75 of the CSS size once the page draws slowly; the canvas is the window
  less the docked panel); ``charts_shown_playing``: whether the panel's charts stayed up;
- ``load_avg_1m``: the machine's 1-minute load average at the end of the case.

With ``--floor``, a last line ``view-floor`` gives the same orbit figures for an empty Viser
page (no scene nodes, no panel, the viewer's lights): what any drawn frame of this page costs
under software WebGL before a single vehicle is drawn, and so the most any fleet can reach.

With ``--breakdown``, a second line per size gives ``[orbit_fps, cpu_ms_per_draw]`` with all
of the scene, with each part of it hidden in turn (what that part costs a drawn frame), and
with everything hidden ("nothing": clearing, antialiasing, reading back and compositing the
canvas, and the panel).

Why 0.8 of the paused rate is out of reach under software WebGL. The paused rate is the idle
page's rAF ticks (about 55 Hz), so 0.8 of it needs a drawn frame in under about 23 ms. Viser's
canvas is antialiased and keeps its drawing buffer (its own ``<Canvas>`` settings; the server
sets neither), and with software compositing every drawn frame is read back from SwiftShader:
a trace of playback at 64 vehicles has the page's main thread waiting on the GPU process
(``CommandBufferProxyImpl::WaitForGetOffset`` under ``GLES2::ReadPixels``) for 2.5-2.8 s of
every 3.2 s, while that process executes the frame's GL commands. The server cannot lower the
resolution either: Viser's adaptive pixel ratio already drops to its floor, 0.75, once the page
draws slowly, and a fixed ratio is only a developer setting of the page (``?fixedDpr=`` in its
URL). ``--floor`` measures what is left: an empty Viser page draws at about 0.4 of its paused
rate (36-37 CPU ms per draw, 2 cores at load 6-7), before any vehicle, panel or chart.
The playback loop's 30 Hz caps the ratio at about 0.55 as well.

The machine is shared: figures vary by tens of percent between runs; give ``uptime`` with
them (``load_avg_1m`` is in every line).

Usage::

    python bench/view.py [--seconds 4] [--sizes 8 64 256] [--breakdown] [--floor]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import time

import numpy as np

from fleetsync.geometry.trajectory import bezier_trajectory
from fleetsync.web.rundata import RunData, sim_from_arrays
from fleetsync.web.viewer import PLAYBACK_FPS, build_scene, close_server, open_server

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


#: What issue 16 asks of playback at 64 vehicles: playing_fps / paused_fps.
TARGET_PLAYING_VS_PAUSED = 0.8

#: The page's instruments: rAF ticks, draws of the three.js scene, and draws where the fleet
#: (every instanced mesh's instance positions) moved since the previous draw.
PAGE_PROBE = """
(function () {
  var b = window.__bench = {ticks: 0, draws: 0, moved: 0, gaps: [], last: -1, sig: null};
  function signature(scene) {
    var s = 0, k = 1;
    scene.traverse(function (o) {
      var m = o.matricesTexture && o.matricesTexture._data;
      if (!m || !o.visible) return;
      for (var i = 12; i < m.length; i += 16) { s += k * (m[i] + 3 * m[i + 1] + 7 * m[i + 2]); k++; }
    });
    return s;
  }
  function hook() {
    var mutable = window.__viserMutable;
    var scene = mutable && mutable.scene;
    if (!scene || scene.__benchHooked) return false;
    scene.__benchHooked = true;
    var before = scene.onBeforeRender;
    scene.onBeforeRender = function () {
      var now = performance.now();
      b.draws++;
      if (b.last >= 0) b.gaps.push(now - b.last);
      b.last = now;
      var sig = signature(scene);
      if (b.sig !== null && sig !== b.sig) b.moved++;
      b.sig = sig;
      return before.apply(this, arguments);
    };
    return true;
  }
  (function tick() { b.ticks++; hook(); requestAnimationFrame(tick); })();
})();
"""


def _probe(page) -> dict:
    """The page's counters, and the gaps between draws since the last call (ms)."""
    return dict(
        page.evaluate(
            "() => { const b = window.__bench; const g = b.gaps.splice(0);"
            " return {ticks: b.ticks, draws: b.draws, moved: b.moved, gaps: g}; }"
        )
    )


def _descendants_cpu_s() -> float:
    """CPU time (user + system, s) of every process started by this one: the browser's.

    Under a shared machine a window's wall time says as much about the other jobs as about
    the page; CPU seconds per drawn frame say what a frame costs the browser.
    """
    import os

    tick = os.sysconf("SC_CLK_TCK")
    parent: dict[int, int] = {}
    cpu: dict[int, float] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parent[int(entry)] = int(fields[1])
        cpu[int(entry)] = (int(fields[11]) + int(fields[12])) / tick
    me, total = os.getpid(), 0.0
    for pid in cpu:
        p = pid
        while p in parent and p not in (0, 1, me):
            p = parent[p]
        if p == me and pid != me:
            total += cpu[pid]
    return total


def _median(values: list[float]) -> float | None:
    return round(float(np.median(values)), 1) if values else None


class _Page:
    """One tab on a served viewer, with its counters and the websocket bytes it received."""

    def __init__(self, browser, port: int) -> None:
        self.page = browser.new_page(viewport={"width": 1280, "height": 800})
        self.received = 0
        self.page.on("websocket", self._on_socket)
        self.page.add_init_script(PAGE_PROBE)
        self.page.goto(f"http://127.0.0.1:{port}")

    def _on_socket(self, ws) -> None:
        ws.on("framereceived", self._count)

    def _count(self, payload) -> None:
        self.received += len(payload)

    def window(self, seconds: float, action=None) -> dict:
        """Rates over a window of about seconds, running action(seconds) (or sleeping)."""
        a, b0, w0 = _probe(self.page), self.received, time.perf_counter()
        c0 = _descendants_cpu_s()
        if action is None:
            time.sleep(seconds)
        else:
            action(seconds)
        b, elapsed = _probe(self.page), time.perf_counter() - w0
        draws = b["draws"] - a["draws"]
        return {
            "cpu_ms_per_draw": (
                round(1e3 * (_descendants_cpu_s() - c0) / draws, 1) if draws else None
            ),
            "ticks": (b["ticks"] - a["ticks"]) / elapsed,
            "draws": (b["draws"] - a["draws"]) / elapsed,
            "moved": (b["moved"] - a["moved"]) / elapsed,
            "frame_ms": _median(b["gaps"]),
            "kb_per_s": (self.received - b0) / elapsed / 1e3,
            "elapsed": elapsed,
        }

    def canvas_px(self) -> list[int]:
        """The 3D canvas's drawing buffer, [width, height] px (the largest canvas)."""
        sizes = self.page.evaluate(
            "() => Array.from(document.querySelectorAll('canvas'), c => [c.width, c.height])"
        )
        return list(max(sizes, key=lambda wh: wh[0] * wh[1], default=[0, 0]))

    def orbit(self, seconds: float) -> None:
        """Drag the camera in small circles for seconds (every tick redraws the scene)."""
        mouse = self.page.mouse
        mouse.move(700, 400)
        mouse.down()
        k, w0 = 0, time.perf_counter()
        while time.perf_counter() - w0 < seconds:
            k += 1
            mouse.move(700 + 40 * np.sin(0.05 * k), 400 + 10 * np.cos(0.05 * k))
        mouse.up()


def _hideable(viewer) -> dict[str, list]:
    """Handles of each part of the scene, to hide one at a time (--breakdown)."""
    nodes = viewer.server.scene._handle_from_node_name  # Viser keeps every node by name
    parts = {
        "ground": ["/ground", "/ground/cells", "/ground/sections"],
        "paths": ["/paths"],
        "trails": ["/trails"],
        "bodies": ["/fleet/bodies"],
        "references": ["/references"],
        "links": ["/links"],
        "halos": ["/close_halos", "/close_pairs"],
        "geofence": ["/geofence"],
    }
    out = {k: [nodes[p] for p in v if p in nodes] for k, v in parts.items()}
    out["labels"] = list(viewer._labels)
    return {k: v for k, v in out.items() if v}


def breakdown(viewer, tab: _Page, seconds: float) -> dict:
    """orbit_fps with each part hidden in turn, then with all of them hidden."""

    def cost(window: dict) -> list:
        return [round(window["draws"], 1), window["cpu_ms_per_draw"]]

    out: dict[str, list] = {"all": cost(tab.window(seconds, tab.orbit))}
    parts = _hideable(viewer)
    viewer.stop()  # no playback loop meanwhile: it would show the parts again
    for name, handles in parts.items():
        was = [h.visible for h in handles]
        for h in handles:
            h.visible = False
        tab.page.wait_for_timeout(300)
        out[f"without_{name}"] = cost(tab.window(seconds, tab.orbit))
        for h, v in zip(handles, was, strict=True):
            h.visible = v
    for handles in parts.values():
        for h in handles:
            h.visible = False
    tab.page.wait_for_timeout(300)
    out["nothing"] = cost(tab.window(seconds, tab.orbit))
    return out


def measure(n: int, seconds: float, browser, with_breakdown: bool = False) -> list[dict]:
    run = ring_run(n)
    server = open_server("127.0.0.1", 0)
    viewer = None
    try:
        t0 = time.perf_counter()
        viewer = build_scene(server, run)
        build_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        tab = _Page(browser, server.get_port())
        deadline = time.monotonic() + 60
        while not server.get_clients() and time.monotonic() < deadline:
            time.sleep(0.02)
        client = next(iter(server.get_clients().values()))
        client.get_render(64, 64, timeout=120)
        first_frame_s = time.perf_counter() - t0
        tab.page.wait_for_timeout(1500)  # let the page settle

        viewer.start()
        paused = tab.window(seconds)
        orbit = tab.window(seconds, tab.orbit)
        r0 = viewer.frames_rendered
        seen: dict[str, object] = {}

        def play_and_look(window_s: float) -> None:
            def look() -> None:
                seen["canvas_px"] = tab.canvas_px()
                seen["charts"] = viewer.charts_shown()

            viewer.seek(0.0)
            viewer.loop = True
            viewer.play()
            time.sleep(0.5 * window_s)
            look()
            time.sleep(0.5 * window_s)
            viewer.pause()

        playing = tab.window(seconds, play_and_look)
        playback_hz = (viewer.frames_rendered - r0) / playing["elapsed"]
        ratio = playing["moved"] / paused["ticks"] if paused["ticks"] else None
        lines = [
            {
                "bench": "view",
                "vehicles": n,
                "layers": sorted(k for k, v in viewer.layers.items() if v),
                "client": "chromium (software WebGL), 1280x800",
                "build_s": round(build_s, 3),
                "first_frame_s": round(first_frame_s, 2),
                "paused_fps": round(paused["ticks"], 1),
                "paused_draws_per_s": round(paused["draws"], 1),
                "orbit_fps": round(orbit["draws"], 1),
                "playing_fps": round(playing["moved"], 1),
                "playing_draws_per_s": round(playing["draws"], 1),
                "playing_ticks_per_s": round(playing["ticks"], 1),
                "playing_vs_orbit": (
                    round(playing["moved"] / orbit["draws"], 2) if orbit["draws"] else None
                ),
                "playing_vs_paused": None if ratio is None else round(ratio, 2),
                "target_playing_vs_paused": TARGET_PLAYING_VS_PAUSED,
                "meets_target": ratio is not None and ratio >= TARGET_PLAYING_VS_PAUSED,
                "playing_vs_paused_cap": (
                    round(PLAYBACK_FPS / paused["ticks"], 2) if paused["ticks"] else None
                ),
                "frame_ms_orbit": orbit["frame_ms"],
                "cpu_ms_per_draw_orbit": orbit["cpu_ms_per_draw"],
                "cpu_ms_per_draw_playing": playing["cpu_ms_per_draw"],
                "frame_ms_playing": playing["frame_ms"],
                "playback_hz": round(playback_hz, 1),
                "playback_target_hz": PLAYBACK_FPS,
                "ws_kb_per_s_paused": round(paused["kb_per_s"], 1),
                "ws_kb_per_s_playing": round(playing["kb_per_s"], 1),
                "canvas_px_playing": seen.get("canvas_px"),
                "charts_shown_playing": seen.get("charts"),
                "load_avg_1m": round(os.getloadavg()[0], 2),
            }
        ]
        if with_breakdown:
            lines.append(
                {
                    "bench": "view-breakdown",
                    "vehicles": n,
                    "orbit_fps_and_cpu_ms_per_draw": breakdown(viewer, tab, seconds),
                }
            )
        tab.page.close()
        return lines
    finally:
        if viewer is not None:
            viewer.stop()
        close_server(server)


def floor(seconds: float, browser) -> dict:
    """Orbit figures of an empty Viser page with the viewer's lights and no panel."""
    server = open_server("127.0.0.1", 0)
    try:
        server.scene.configure_environment_map(None)
        server.scene.configure_default_lights(cast_shadow=False)
        tab = _Page(browser, server.get_port())
        deadline = time.monotonic() + 60
        while not server.get_clients() and time.monotonic() < deadline:
            time.sleep(0.02)
        next(iter(server.get_clients().values())).get_render(64, 64, timeout=120)
        tab.page.wait_for_timeout(1500)
        paused = tab.window(seconds)
        tab.window(seconds, tab.orbit)  # Viser's adaptive pixel ratio settles meanwhile
        orbit = tab.window(seconds, tab.orbit)
        line = {
            "bench": "view-floor",
            "scene": "empty Viser page, no panel",
            "client": "chromium (software WebGL), 1280x800",
            "paused_fps": round(paused["ticks"], 1),
            "orbit_fps": round(orbit["draws"], 1),
            "frame_ms_orbit": orbit["frame_ms"],
            "cpu_ms_per_draw_orbit": orbit["cpu_ms_per_draw"],
            "canvas_px": tab.canvas_px(),
            "orbit_vs_paused": (
                round(orbit["draws"] / paused["ticks"], 2) if paused["ticks"] else None
            ),
            "load_avg_1m": round(os.getloadavg()[0], 2),
        }
        tab.page.close()
        return line
    finally:
        close_server(server)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=4.0, help="each measured window, s")
    parser.add_argument("--sizes", type=int, nargs="+", default=[8, 64, 256])
    parser.add_argument(
        "--breakdown", action="store_true", help="also orbit_fps with each scene part hidden"
    )
    parser.add_argument(
        "--floor", action="store_true", help="also the orbit figures of an empty Viser page"
    )
    args = parser.parse_args()
    if args.seconds <= 0 or any(n < 1 for n in args.sizes):
        parser.error("--seconds must be > 0 and every size >= 1")
    chromium = shutil.which("chromium")
    if chromium is None:
        raise SystemExit("bench/view.py needs the system chromium (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        try:
            for n in args.sizes:
                for line in measure(n, args.seconds, browser, args.breakdown):
                    print(json.dumps(line), flush=True)
            if args.floor:
                print(json.dumps(floor(args.seconds, browser)), flush=True)
        finally:
            browser.close()


if __name__ == "__main__":
    main()
