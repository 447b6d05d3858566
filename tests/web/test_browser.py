"""The viewer in a real headless Chromium: connect, play, seek, toggle, reconnect, export."""

from __future__ import annotations

import numpy as np
import pytest

from tests.web import runs
from tests.web.conftest import changed_fraction, non_blank_fraction, wait_until
from web.export import export_html
from web.rundata import load_run
from web.viewer import build_scene, close_server, open_server


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return runs.write_run(tmp_path_factory.mktemp("browser") / "run")


@pytest.fixture(scope="module")
def live(browser, run_dir):
    """A served run with its playback loop, and one connected page."""
    server = open_server("127.0.0.1", 0)
    viewer = build_scene(server, load_run(run_dir), environment_map=False)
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
    wait_until(lambda: not viewer.layer_visible("links"), what="the links toggle")
    assert not viewer._links.visible
    page.get_by_role("checkbox", name="links").click()
    wait_until(lambda: viewer._links.visible, what="the links to come back")


def test_a_reloaded_page_gets_the_current_time(live):
    server, viewer, page = live
    viewer.seek(4.5)
    page.reload()
    wait_until(server.get_clients, what="the reconnect")
    slider = page.get_by_role("slider").first
    wait_until(lambda: slider.get_attribute("aria-valuenow") == "4.5", what="the replayed time")


def test_the_exported_html_animates_from_a_file_url(browser, run_dir, tmp_path):
    out = export_html(run_dir, tmp_path / "mission.html", fps=10, environment_map=False)
    assert out.read_text(encoding="utf-8").lstrip().lower().startswith("<!doctype html")
    page = browser.new_page(viewport={"width": 1000, "height": 700})
    try:
        page.goto(out.resolve().as_uri())
        canvas = page.locator("canvas").first
        canvas.wait_for(timeout=60_000)
        page.wait_for_timeout(1000)
        first = canvas.screenshot()
        page.wait_for_timeout(2000)
        second = canvas.screenshot()
        assert non_blank_fraction(first) > 0.02
        assert changed_fraction(first, second) > 0.001
    finally:
        page.close()
