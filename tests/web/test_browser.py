"""The viewer in a real headless Chromium: connect, play, seek, toggle, reconnect, keys, the
closest-approach control, the shipped examples, and the exported file (offline, paused)."""

from __future__ import annotations

import numpy as np
import pytest

from fleetsync.web.export import export_html
from fleetsync.web.rundata import load_run
from fleetsync.web.viewer import build_scene, close_server, open_server
from tests.conftest import EXAMPLES
from tests.web import runs
from tests.web.conftest import changed_fraction, non_blank_fraction, wait_until


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return runs.write_run(tmp_path_factory.mktemp("browser") / "run")


@pytest.fixture(scope="module")
def live(browser, run_dir):
    """A served run with its playback loop, and one connected page."""
    server = open_server("127.0.0.1", 0)
    viewer = build_scene(server, load_run(run_dir))
    viewer.start()
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.goto(f"http://127.0.0.1:{server.get_port()}")
    wait_until(server.get_clients, what="the page's websocket")
    client = next(iter(server.get_clients().values()))
    client.get_render(64, 64, timeout=60)  # warm-up: the scene has reached the page
    yield server, viewer, page
    page.close()
    viewer.stop()
    close_server(server)


def test_the_page_connects_and_the_scene_is_not_blank(live):
    server, viewer, page = live
    assert len(server.get_clients()) == 1
    viewer.seek(2.0)
    canvas = page.locator("canvas").first
    assert non_blank_fraction(canvas.screenshot()) > 0.02


def test_play_advances_time_on_the_server_and_pause_stops_it(live):
    _, viewer, page = live
    viewer.seek(0.0)
    page.get_by_role("button", name="Play").click()
    wait_until(lambda: viewer.time > 0.3, what="playback to advance")
    assert viewer.playing
    page.get_by_role("button", name="Pause").click()
    wait_until(lambda: not viewer.playing, what="pause")
    stopped = viewer.time
    page.wait_for_timeout(300)
    assert viewer.time == stopped


def test_the_slider_at_its_end_puts_every_vehicle_at_its_goal(live):
    _, viewer, page = live
    viewer.seek(1.0)
    slider = page.get_by_role("slider").first
    slider.focus()
    page.keyboard.press("End")
    wait_until(lambda: viewer.time == viewer.duration_s, what="the slider to reach the end")
    np.testing.assert_allclose(viewer.vehicle_positions(), viewer.run.goals, atol=1e-6)


def test_the_links_toggle_hides_the_links(live):
    _, viewer, page = live
    viewer.set_layer("links", True)
    viewer.seek(1.0)
    assert viewer._links.visible and len(viewer.current_frame().links) > 0
    page.get_by_role("checkbox", name="links").click()
    # the checkbox's callback runs on Viser's thread: the layer flag flips before the render
    wait_until(
        lambda: not viewer.layer_visible("links") and not viewer._links.visible,
        what="the links toggle to hide the links",
    )
    page.get_by_role("checkbox", name="links").click()
    wait_until(lambda: viewer._links.visible, what="the links to come back")


def test_a_reloaded_page_gets_the_current_time(live):
    server, viewer, page = live
    viewer.seek(4.5)
    page.reload()
    wait_until(server.get_clients, what="the reconnect")
    slider = page.get_by_role("slider").first
    wait_until(lambda: slider.get_attribute("aria-valuenow") == "4.5", what="the replayed time")


def test_the_page_title_is_the_mission_name(live):
    _, _, page = live
    wait_until(lambda: page.title().startswith("crossing"), what="the page title")


def test_keys_play_step_and_jump_to_the_ends(live):
    _, viewer, page = live
    viewer.pause()
    viewer.seek(1.0)
    page.mouse.click(200, 300)  # away from the slider, which keeps its own keys
    page.keyboard.press("ArrowRight")
    wait_until(lambda: viewer.time == pytest.approx(1.01), what="a step forward")
    page.keyboard.press("ArrowLeft")
    wait_until(lambda: viewer.time == pytest.approx(1.0), what="a step back")
    page.keyboard.press("End")
    wait_until(lambda: viewer.time == viewer.duration_s, what="End")
    page.keyboard.press("Home")
    wait_until(lambda: viewer.time == 0.0, what="Home")
    page.keyboard.press("Space")
    wait_until(lambda: viewer.playing, what="space to play")
    page.keyboard.press("Space")
    wait_until(lambda: not viewer.playing, what="space to pause")


def _project(client, points):
    """Pixel coordinates (m, 2) of world points in a tab's canvas (its pinhole camera)."""
    cam = client.camera
    pos, target = np.asarray(cam.position), np.asarray(cam.look_at)
    f = (target - pos) / np.linalg.norm(target - pos)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    w, h = float(cam.image_width), float(cam.image_height)
    tan_v = np.tan(0.5 * float(cam.fov))
    d = np.asarray(points) - pos
    depth = d @ f
    x = (d @ r) / (depth * tan_v * w / h)
    y = (d @ u) / (depth * tan_v)
    return np.stack([(x + 1) * w / 2, (1 - y) * h / 2], axis=1)


_LARGEST_CANVAS_JS = (
    "() => { let best = null; for (const c of document.querySelectorAll('canvas')) {"
    " const r = c.getBoundingClientRect();"
    " if (!best || r.width * r.height > best.width * best.height) best = r; }"
    " return {x: best.left, y: best.top, width: best.width, height: best.height}; }"
)


def _canvas_shot(page):
    """The 3D canvas (the largest one on the page) as PNG bytes."""
    return page.screenshot(clip=page.evaluate(_LARGEST_CANVAS_JS))


def test_the_closest_approach_control_frames_the_worst_pair(live):
    """The control moves time to the closest approach and the camera onto its pair: both
    vehicles inside the canvas, much farther apart on screen than in the fitted view, the
    segment labelled with both names and its length against E, the rest dimmed."""
    import io

    from PIL import Image

    server, viewer, page = live
    client = next(iter(server.get_clients().values()))
    run = viewer.run
    viewer.seek(0.2)
    viewer.set_view("fit", client)
    d01 = np.linalg.norm(run.sim.x[:, 0] - run.sim.x[:, 1], axis=1)
    k = int(np.argmin(d01))
    pair = run.sim.x[k, :2]
    wait_until(lambda: np.allclose(client.camera.look_at, viewer._center, atol=0.5), what="fit")
    # apart on screen, as a fraction of the canvas height
    fitted = np.linalg.norm(np.subtract(*_project(client, pair))) / client.camera.image_height
    page.get_by_role("button", name="Go to closest approach").click()
    wait_until(lambda: viewer.time == pytest.approx(run.sim.t[k]), what="the closest approach")
    wait_until(
        lambda: np.allclose(client.camera.look_at, pair.mean(axis=0), atol=1e-3),
        what="the camera on the pair",
    )
    assert viewer.focus == ("uav1", "uav2")
    shot = Image.open(io.BytesIO(_canvas_shot(page)))
    # the tab reports its canvas in drawn pixels (Viser lowers the pixel ratio of a slow
    # page): the same shape as the screenshot's
    reported = np.array([client.camera.image_width, client.camera.image_height], dtype=float)
    scale = np.array(shot.size) / reported
    assert scale[0] == pytest.approx(scale[1], rel=0.01)
    xy = _project(client, pair) * scale  # in the screenshot's pixels
    assert np.all((xy > 0) & (xy < np.array(shot.size)))  # both inside the canvas
    apart = float(np.linalg.norm(xy[0] - xy[1]))
    assert apart > 4 * fitted * shot.size[1] and apart > 0.2 * min(shot.size)
    # the pair's segment, its length and both names, against E (scene labels are drawn on
    # a canvas of the page: asserted on what it was sent); both names labelled
    label = f"uav1-uav2 {d01[k]:.2f} m < E = 1 m"
    assert viewer._pair_label.visible and viewer._pair_label.text == label
    assert viewer._pair_segment.visible
    np.testing.assert_allclose(viewer._pair_segment.points[0], pair, atol=1e-5)
    assert {"uav1", "uav2"} <= set(viewer.labels_shown())
    assert page.get_by_role("button", name=label, exact=True).count() == 1  # first pair now
    rgb = np.asarray(viewer._bodies.batched_colors)
    assert np.all(rgb[2:].min(axis=1) > rgb[:2].min(axis=1))  # the rest of the fleet dimmed
    readout = page.get_by_text("closest uav1-uav2")
    wait_until(
        lambda: f"{d01[k]:.2f} m < E" in (readout.first.text_content() or ""), what="readout"
    )
    assert page.get_by_text("1 pair(s) closer than E").count() == 1


def test_the_closest_pairs_now_are_listed_and_each_frames_its_pair(live):
    """A pair that keeps E is framed too, with its halo, segment and label against E."""
    server, viewer, page = live
    client = next(iter(server.get_clients().values()))
    viewer.pause()
    viewer.seek(1.0)
    pairs = viewer.pairs_now()
    assert [d for *_, d in pairs] == sorted(d for *_, d in pairs)
    a, b, d = pairs[1]
    assert d > viewer.run.clearance_m
    button = page.get_by_role("button", name=f"{a}-{b} {d:.2f} m >= E = 1 m", exact=True)
    button.wait_for(timeout=60_000)
    button.click()
    wait_until(lambda: viewer.focus == tuple(sorted((a, b))), what="the pair framed")
    x = viewer.vehicle_positions()
    i, j = viewer.run.names.index(a), viewer.run.names.index(b)
    wait_until(
        lambda: np.allclose(client.camera.look_at, 0.5 * (x[i] + x[j]), atol=1e-3),
        what="the camera on the pair",
    )
    xy = _project(client, x[[i, j]])
    assert np.all((xy > 0) & (xy < [client.camera.image_width, client.camera.image_height]))
    assert viewer._halos.visible
    assert np.count_nonzero(np.asarray(viewer._halos.batched_scales) > 1e-3) == 2
    assert viewer._pair_label.visible
    assert viewer._pair_label.text == f"{a}-{b} {d:.2f} m >= E = 1 m"
    assert {a, b} <= set(viewer.labels_shown())
    page.get_by_role("button", name="Fit").click()
    wait_until(lambda: viewer.focus is None, what="Fit to release the pair")


def test_camera_views_and_following_a_vehicle(live):
    server, viewer, page = live
    client = next(iter(server.get_clients().values()))
    page.get_by_role("button", name="Top").click()
    wait_until(
        lambda: (
            client.camera.position[2] - client.camera.look_at[2] > 10
            and np.linalg.norm((client.camera.position - client.camera.look_at)[:2]) < 0.1
        ),
        what="the top view",
    )
    viewer.pause()
    viewer.follow("uav3")
    viewer.seek(2.0)
    wait_until(
        lambda: np.allclose(client.camera.look_at, viewer.vehicle_positions()[2], atol=1e-3),
        what="the camera on uav3",
    )
    viewer.follow(None)
    page.get_by_role("button", name="Fit").click()


@pytest.mark.parametrize("example", sorted(EXAMPLES.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_example_views_live_and_exports(browser, planned_example, tmp_path, example):
    result, folder = planned_example(example)  # the folder the examples matrix plans
    assert result.exit_code == 0, result.stderr[-2000:]
    server = open_server("127.0.0.1", 0)
    viewer = build_scene(server, load_run(folder))
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    try:
        page.goto(f"http://127.0.0.1:{server.get_port()}")
        wait_until(server.get_clients, what="the page's websocket")
        next(iter(server.get_clients().values())).get_render(64, 64, timeout=60)
        viewer.seek(0.5 * viewer.duration_s)
        page.wait_for_timeout(500)
        assert non_blank_fraction(page.locator("canvas").first.screenshot()) > 0.02
    finally:
        page.close()
        close_server(server)
    out = export_html(folder, tmp_path / "m.html", fps=2)
    assert f"<title>{example.stem}</title>" in out.read_text(encoding="utf-8")


def test_links_default_off_at_64_vehicles_in_the_page(browser):
    from bench.view import ring_run

    server = open_server("127.0.0.1", 0)
    viewer = build_scene(server, ring_run(64))
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    try:
        page.goto(f"http://127.0.0.1:{server.get_port()}")
        wait_until(server.get_clients, what="the page's websocket")
        box = page.get_by_role("checkbox", name="links")
        box.wait_for(timeout=60_000)
        assert not box.is_checked()
        viewer.seek(2.0)
        assert not viewer._links.visible
    finally:
        page.close()
        close_server(server)


def test_the_panel_is_docked_beside_the_canvas_not_over_it(live):
    """The 3D canvas ends where the panel begins (a software-rendered page then draws fewer
    pixels and composites no panel over the scene), and the fleet is framed inside it."""
    server, viewer, page = live
    canvas = page.evaluate(
        "() => { let best = null; for (const c of document.querySelectorAll('canvas')) {"
        " const r = c.getBoundingClientRect();"
        " if (!best || r.width * r.height > best.width * best.height) best = r; }"
        " return {left: best.left, right: best.right, width: best.width}; }"
    )
    play = page.get_by_role("button", name="Play").bounding_box()
    assert play is not None
    assert canvas["right"] <= play["x"] + 1  # beside the panel
    assert canvas["width"] < 1280 - 300
    client = next(iter(server.get_clients().values()))
    wait_until(lambda: client.camera.image_width > 1, what="the tab's camera")
    viewer.set_view("fit", client)
    viewer.seek(1.0)
    page.wait_for_timeout(500)
    shot = page.locator("canvas").nth(1).screenshot()
    assert non_blank_fraction(shot) > 0.02


def test_a_big_fleet_folds_its_charts_while_playing_in_the_page(browser):
    """Above CHARTS_PLAYING_MAX vehicles the page holds no chart while playing and rebuilds
    all of them, marked at the paused time, when playback pauses."""
    from bench.view import ring_run

    server = open_server("127.0.0.1", 0)
    viewer = build_scene(server, ring_run(64))
    viewer.start()
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    charts = "() => document.querySelectorAll('.uplot').length"
    try:
        page.goto(f"http://127.0.0.1:{server.get_port()}")
        wait_until(server.get_clients, what="the page's websocket")
        count = len(viewer.gui.plots.handles)
        wait_until(lambda: page.evaluate(charts) == count, what="every chart in the page")
        page.get_by_role("button", name="Play").click()
        wait_until(lambda: viewer.playing, what="playback")
        wait_until(lambda: page.evaluate(charts) == 0, what="the charts to fold")
        assert page.get_by_text("Charts are folded away while 64 vehicles play").is_visible()
        page.get_by_role("button", name="Pause").click()
        wait_until(lambda: not viewer.playing, what="pause")
        wait_until(lambda: page.evaluate(charts) == count, what="the charts to come back")
        assert all(h.axes[-1]["splits"] == (viewer.time,) for h in viewer.gui.plots.handles)
    finally:
        page.close()
        viewer.stop()
        close_server(server)


def test_the_exported_html_opens_offline_paused_at_zero_and_plays(browser, run_dir, tmp_path):
    out = export_html(run_dir, tmp_path / "mission.html", fps=10)
    text = out.read_text(encoding="utf-8")
    assert text.lstrip().lower().startswith("<!doctype html")
    assert "<title>crossing</title>" in text
    page = browser.new_page(viewport={"width": 1000, "height": 700})
    outside: list[str] = []
    page.on(
        "request",
        lambda r: None if r.url.startswith(("file:", "data:", "blob:")) else outside.append(r.url),
    )
    try:
        page.goto(out.resolve().as_uri())
        canvas = page.locator("canvas").first
        canvas.wait_for(timeout=60_000)
        slider = page.locator('[role="slider"]')
        slider.wait_for(state="attached", timeout=60_000)
        page.wait_for_timeout(1500)
        assert slider.get_attribute("aria-valuenow") == "0"  # paused at the start
        first = canvas.screenshot()
        assert non_blank_fraction(first) > 0.02
        readout = page.locator("#fleetsync-readout")
        assert (readout.text_content() or "").startswith("t = 0.00 s · closest")
        assert "crossing" in (page.locator("#fleetsync-overlay").text_content() or "")
        page.wait_for_timeout(1000)
        assert changed_fraction(first, canvas.screenshot()) < 0.001  # still paused
        page.keyboard.press("Space")  # the player's own play/pause key
        wait_until(lambda: float(slider.get_attribute("aria-valuenow") or 0) > 1.0, what="playback")
        assert changed_fraction(first, canvas.screenshot()) > 0.001
        wait_until(
            lambda: not (readout.text_content() or "").startswith("t = 0.00 s"),
            what="the readout to follow the player",
        )
    finally:
        page.close()
    assert outside == []


def test_each_tab_has_a_timeline_of_its_own(browser, run_dir):
    from fleetsync.web.viewer import TabViewers

    server = open_server("127.0.0.1", 0)
    tabs = TabViewers(server, load_run(run_dir))
    pages = [browser.new_page(viewport={"width": 1280, "height": 800}) for _ in range(2)]
    try:
        for page in pages:
            page.goto(f"http://127.0.0.1:{server.get_port()}")
        wait_until(lambda: len(tabs.viewers()) == 2, what="two tabs")
        assert all(v.analysis is tabs.analysis for v in tabs.viewers().values())  # once
        one, two = pages
        button = one.get_by_role("button", name="End")
        button.wait_for(timeout=60_000)
        button.click()
        wait_until(
            lambda: [cid for cid, v in tabs.viewers().items() if v.time == v.duration_s],
            what="the first tab at its end",
        )
        ids = [cid for cid, v in tabs.viewers().items() if v.time == v.duration_s]
        assert len(ids) == 1  # the other tab is still at t = 0
        other = next(v for cid, v in tabs.viewers().items() if cid not in ids)
        assert other.time == 0.0
        slider = two.get_by_role("slider").first
        assert slider.get_attribute("aria-valuenow") == "0"
        two.close()
        wait_until(lambda: len(tabs.viewers()) == 1, what="the closed tab's viewer to stop")
    finally:
        for page in pages:
            if not page.is_closed():
                page.close()
        tabs.stop()
        close_server(server)


def test_the_charts_time_marker_moves_in_the_page_while_playing(live):
    """The page moves its own marker over each chart while playing (no axes re-sent)."""
    _, viewer, page = live
    viewer.pause()
    viewer.speed, viewer.loop = 1.0, True  # whatever earlier tests left
    viewer.seek(0.5)
    lefts = (
        "() => Array.from(document.querySelectorAll('.fleetsync-time'))"
        ".map(e => parseFloat(e.style.left))"
    )
    count = len(viewer.gui.plots.handles)

    def markers() -> list[float] | None:
        """Every chart's marker position, px (None while a chart is being rebuilt)."""
        now = page.evaluate(lefts)
        return now if len(now) == count else None

    first = wait_until(markers, what="a marker on every chart")
    viewer.play()
    assert all(h.axes[-1]["splits"] == () for h in viewer.gui.plots.handles)
    wait_until(lambda: viewer.time > 1.5, what="playback to advance")
    wait_until(
        lambda: (now := markers()) and all(b > a + 1 for a, b in zip(first, now, strict=True)),
        what="every chart's marker to move right",
    )
    viewer.pause()
    viewer.loop = False


_CHARTS_JS = """() => Object.values(window.__viserTestpoints?.uplots || {}).map(r => {
  const u = r.chart;
  const title = u.root.querySelector('.u-title');
  return {
    title: title ? title.textContent : '',
    labels: u.series.map(s => s.label),
    data: u.data.map(col => Array.from(col, v => (v === null || isNaN(v)) ? null : v)),
    ticks: u.axes.map(a => (a._values || []).map(String)),
  };
})"""


def _page_charts(page, count):
    """Every chart of the page once drawn (its y axis has its tick labels)."""

    def drawn():
        charts = page.evaluate(_CHARTS_JS)
        return len(charts) == count and all(c["ticks"][1] for c in charts) and charts

    return wait_until(drawn, what="the charts drawn")


def test_the_charts_in_the_page_show_the_verdicts_peak_and_readable_ticks(browser, tmp_path):
    """The commanded acceleration the verdict fails on one sample peaks in the page's chart
    at the verdict's value; a constant series (gamma_dot of a plan) has distinct ticks."""
    import json

    folder = runs.write_verdict_run(tmp_path / "run")
    check = next(
        c
        for c in json.loads((folder / "metrics.json").read_text())["flight_verdict"]["checks"]
        if c["key"] == "acceleration"
    )
    plan_only = runs.write_run(tmp_path / "plan", sim=False)
    for run_folder in (folder, plan_only):
        server = open_server("127.0.0.1", 0)
        viewer = build_scene(server, load_run(run_folder))
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        try:
            page.goto(f"http://127.0.0.1:{server.get_port()}")
            wait_until(server.get_clients, what="the page's websocket")
            charts = _page_charts(page, len(viewer.gui.plots.handles))
            if run_folder == folder:
                accel = next(c for c in charts if c["title"].startswith("commanded accel"))
                uav3 = [v for v in accel["data"][accel["labels"].index("uav3")] if v is not None]
                assert max(uav3) == pytest.approx(check["worst"], rel=1e-12)
                assert "flown (max)" in accel["labels"]
                caption = f"peak {check['worst']:.4g} m/s^2 (uav3 at t = {check['t_s']:.2f} s)"
                assert page.get_by_text(caption).count() == 1
            else:
                rate = next(c for c in charts if c["title"].startswith("gamma_dot"))
                ticks = rate["ticks"][1]
                assert len(ticks) >= 3 and len(set(ticks)) == len(ticks), ticks
        finally:
            page.close()
            close_server(server)


def test_the_first_view_is_fitted_to_the_canvas_beside_the_panel_at_800x600(browser, run_dir):
    """A small window: the first view (no click) frames the whole scene in the canvas the
    panel leaves, every geofence corner inside it."""
    import itertools

    server = open_server("127.0.0.1", 0)
    viewer = build_scene(server, load_run(run_dir))
    page = browser.new_page(viewport={"width": 800, "height": 600})
    try:
        page.goto(f"http://127.0.0.1:{server.get_port()}")
        wait_until(server.get_clients, what="the page's websocket")
        client = next(iter(server.get_clients().values()))
        wait_until(
            lambda: 1 < client.camera.image_width < 800 - 300, what="the canvas beside the panel"
        )
        width, height = client.camera.image_width, client.camera.image_height
        lo, hi = viewer.run.geofence
        corners = np.array(list(itertools.product(*zip(lo, hi, strict=True))))

        def inside():
            xy = _project(client, corners)
            return bool(np.all((xy > 0) & (xy < [width, height])))

        wait_until(inside, what="every geofence corner inside the canvas")
        assert non_blank_fraction(_canvas_shot(page)) > 0.02
    finally:
        page.close()
        close_server(server)


def test_an_arrow_key_on_the_time_slider_steps_one_logged_frame(browser, tmp_path):
    """A 30 Hz log: the slider's own step (0.033 s) is not a frame; the arrow keys step one."""
    folder = runs.write_run(tmp_path / "run")
    np.savez_compressed(folder / "sim.npz", **runs.sim_arrays(rate_hz=30.0))
    server = open_server("127.0.0.1", 0)
    viewer = build_scene(server, load_run(folder))
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    try:
        page.goto(f"http://127.0.0.1:{server.get_port()}")
        wait_until(server.get_clients, what="the page's websocket")
        t = viewer.run.sim.t
        viewer.seek(float(t[30]))
        slider = page.get_by_role("slider").first
        wait_until(
            lambda: float(slider.get_attribute("aria-valuenow") or -1) == pytest.approx(t[30]),
            what="the slider at the time",
        )
        slider.focus()
        page.keyboard.press("ArrowRight")
        wait_until(lambda: viewer.time == pytest.approx(t[31], abs=1e-9), what="one frame on")
        page.keyboard.press("ArrowLeft")
        wait_until(lambda: viewer.time == pytest.approx(t[30], abs=1e-9), what="one frame back")
        page.keyboard.press("ArrowLeft")
        wait_until(lambda: viewer.time == pytest.approx(t[29], abs=1e-9), what="two frames back")
    finally:
        page.close()
        close_server(server)


def test_clicking_a_vehicle_inspects_it_and_velocity_arrows_are_a_layer(live):
    """A click on a vehicle in the canvas shows its name, time, position, speed,
    acceleration, tracking error and nearest neighbour in the panel."""
    server, viewer, page = live
    client = next(iter(server.get_clients().values()))
    viewer.pause()
    viewer.set_view("top", client)
    viewer.seek(1.0)
    target = viewer.vehicle_positions()[2]  # uav3
    wait_until(
        lambda: client.camera.position[2] - client.camera.look_at[2] > 10, what="the top view"
    )
    page.wait_for_timeout(300)  # the page has drawn the moved camera
    box = page.evaluate(_LARGEST_CANVAS_JS)
    reported = np.array([client.camera.image_width, client.camera.image_height], dtype=float)
    x, y = _project(client, target[None])[0] * np.array([box["width"], box["height"]]) / reported
    page.mouse.click(box["x"] + x, box["y"] + y)
    wait_until(lambda: viewer.inspected == "uav3", what="the click to inspect uav3")
    panel = page.get_by_text("position (")
    wait_until(lambda: panel.count() == 1, what="the inspected state in the panel")
    text = " ".join((panel.first.text_content() or "").split())
    assert "uav3 at t = 1.00 s" in text
    assert f"position ({target[0]:.2f}, {target[1]:.2f}, {target[2]:.2f}) m" in text
    for part in ("speed ", " m/s flown", "acceleration ", "tracking error", "nearest uav"):
        assert part in text
    # velocity arrows: off by default, a layer toggle away
    assert not viewer._arrows.visible
    page.get_by_role("checkbox", name="velocities").click()
    wait_until(lambda: viewer._arrows.visible, what="the velocity arrows")
    points = np.asarray(viewer._arrows.points)
    np.testing.assert_allclose(points[:, 0], viewer.vehicle_positions(), atol=1e-4)
    assert np.all(np.linalg.norm(points[:, 1] - points[:, 0], axis=1) > 0.5)  # 3.3 m/s * 0.5 s
    page.get_by_role("checkbox", name="velocities").click()
    wait_until(lambda: not viewer._arrows.visible, what="the arrows hidden")
    viewer.inspect(None)


def test_the_export_is_the_live_panel_offline_and_every_key_seeks(browser, tmp_path):
    """The exported file holds the verdict, the flagged intervals, the closest approaches
    and the charts (the acceleration chart peaking at the verdict's value); a closest
    approach is a link to its time, and Home, End, the arrows and PageUp/PageDown seek."""
    import json

    folder = runs.write_verdict_run(tmp_path / "run")
    out = export_html(folder, tmp_path / "mission.html", fps=10)
    verdict = json.loads((folder / "metrics.json").read_text())["flight_verdict"]
    accel = next(c for c in verdict["checks"] if c["key"] == "acceleration")
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    outside: list[str] = []
    page.on(
        "request",
        lambda r: None if r.url.startswith(("file:", "data:", "blob:")) else outside.append(r.url),
    )
    try:
        page.goto(out.resolve().as_uri())
        slider = page.locator('[role="slider"]')
        slider.wait_for(state="attached", timeout=60_000)
        readout = page.locator("#fleetsync-readout")
        wait_until(lambda: (readout.text_content() or "").startswith("t = 0.00 s"), what="t = 0")

        def at(t):
            wait_until(
                lambda: float(slider.get_attribute("aria-valuenow") or -1) == pytest.approx(t),
                what=f"the player at t = {t}",
            )
            wait_until(
                lambda: (readout.text_content() or "").startswith(f"t = {t:.2f} s"),
                what=f"the readout at t = {t}",
            )

        panel = " ".join((page.locator("#fleetsync-panel").text_content() or "").split())
        assert "Flight verdict: 2 of 9 checks failed" in panel
        assert "commanded acceleration: 9 m/s^2 (limit 4.5 m/s^2)" in panel
        assert "Flagged intervals" in panel and "separation below E" in panel
        assert "Closest approaches" in panel and "uav1-uav2 0.60 m < E = 1 m" in panel
        titles = page.locator(".fleetsync-chart-box > div:first-child").all_text_contents()
        assert any(t.startswith("commanded acceleration") for t in titles)
        assert f"peak {accel['worst']:.4g} m/s^2 (uav3 at t = {accel['t_s']:.2f} s)" in panel
        # the closest approach, a link to its time
        page.locator("[data-seek]").filter(has_text="3.00 s").first.click()
        at(3.0)
        page.mouse.click(200, 300)  # the canvas
        page.keyboard.press("End")
        at(runs.SIM_S)  # the mission's end, not the recording's (where the player restarts)
        page.keyboard.press("ArrowLeft")
        at(runs.SIM_S - 0.1)
        page.keyboard.press("Home")
        at(0.0)
        page.keyboard.press("ArrowRight")
        at(0.1)
        page.keyboard.press("PageUp")
        at(1.1)
        # the charts' time marker follows the player
        marker = page.locator("svg.fleetsync-chart .fleetsync-marker").first
        box = page.locator("svg.fleetsync-chart").first
        left, width = float(box.get_attribute("data-left")), float(box.get_attribute("data-width"))
        expected = left + width * 1.1 / runs.SIM_S
        wait_until(
            lambda: abs(float(marker.get_attribute("x1")) - expected) < 0.5, what="the marker"
        )
    finally:
        page.close()
    assert outside == []


def test_each_closest_approach_of_the_run_is_a_button_that_goes_there(live):
    server, viewer, page = live
    client = next(iter(server.get_clients().values()))
    viewer.pause()
    viewer.seek(0.5)
    i, j, d, t = viewer.analysis.approaches[0]
    assert (viewer.run.names[i], viewer.run.names[j]) == ("uav1", "uav2")
    page.get_by_role("button", name=f"t = {t:.2f} s: uav1-uav2 {d:.2f} m < E = 1 m").click()
    wait_until(lambda: viewer.time == pytest.approx(t), what="the approach's time")
    assert viewer.focus == ("uav1", "uav2")
    x = viewer.vehicle_positions()
    wait_until(
        lambda: np.allclose(client.camera.look_at, 0.5 * (x[0] + x[1]), atol=1e-3),
        what="the camera on the pair",
    )
    assert viewer.analysis.approaches[1][2] >= d  # closest first
    page.get_by_role("button", name="Fit").click()
    wait_until(lambda: viewer.focus is None, what="Fit to release the pair")
