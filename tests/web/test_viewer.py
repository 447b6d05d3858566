"""The viewer's server side: timeline control, layers, batched fleets, serve and export."""

from __future__ import annotations

import colorsys
import os
import signal
import subprocess
import sys
import threading
import urllib.request

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleetsync.web import geometry
from fleetsync.web.charts import VIOLATION_HEX
from fleetsync.web.errors import RunDataError
from fleetsync.web.export import DEFAULT_FPS, MAX_FRAMES, default_fps, export_html, frame_times
from fleetsync.web.rundata import load_run
from fleetsync.web.viewer import build_scene, close_server, open_server, serve
from tests.web import runs
from tests.web.conftest import wait_until

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return runs.write_run(tmp_path_factory.mktemp("viewer") / "run")


@pytest.fixture
def server():
    s = open_server("127.0.0.1", 0)
    yield s
    close_server(s)


def test_seeking_moves_every_vehicle_to_its_logged_position(server, run_dir):
    run = load_run(run_dir)
    viewer = build_scene(server, run)
    np.testing.assert_allclose(viewer.vehicle_positions(), run.sim.x[0], atol=1e-6)
    k = 333
    viewer.seek(float(run.sim.t[k]))
    np.testing.assert_allclose(viewer.vehicle_positions(), run.sim.x[k], atol=1e-5)
    viewer.seek(1e9)  # clamped to the end of the timeline
    assert viewer.time == run.duration_s
    np.testing.assert_allclose(viewer.vehicle_positions(), run.goals, atol=1e-5)


def test_the_time_slider_drives_the_scene_and_follows_seek(server, run_dir):
    viewer = build_scene(server, load_run(run_dir))
    viewer.gui.time.value = 2.5
    assert viewer.time == 2.5
    viewer.seek(4.0)
    assert viewer.gui.time.value == 4.0


def test_playback_advances_at_the_chosen_speed_and_stops_at_the_end(server, run_dir):
    viewer = build_scene(server, load_run(run_dir))
    viewer.speed = 2.0
    viewer.play()
    viewer.tick(0.5)
    assert viewer.time == pytest.approx(1.0)
    viewer.tick(100.0)
    assert viewer.time == viewer.duration_s
    assert not viewer.playing
    assert viewer.gui.play.label == "Play"
    viewer.play()  # from the end, play starts over
    assert viewer.time == 0.0 and viewer.gui.play.label == "Pause"
    with pytest.raises(ValueError, match="speed"):
        viewer.speed = 0.0


def test_hidden_layers_are_hidden_in_the_scene(server, run_dir):
    viewer = build_scene(server, load_run(run_dir))
    viewer.seek(1.0)
    assert viewer._links.visible and viewer._trails.visible and viewer._paths.visible
    viewer.set_layer("links", False)
    viewer.set_layer("trails", False)
    viewer.set_layer("paths", False)
    viewer.set_layer("labels", False)
    assert not viewer.gui.toggles["links"].value
    assert not (viewer._links.visible or viewer._trails.visible or viewer._paths.visible)
    assert viewer.labels_shown() == []
    with pytest.raises(ValueError, match="layer"):
        viewer.set_layer("clouds", True)


def test_pairs_closer_than_e_are_drawn_only_while_they_are(server, run_dir):
    run = load_run(run_dir)
    viewer = build_scene(server, run)
    k = int(np.argmin(np.linalg.norm(run.sim.x[:, 0] - run.sim.x[:, 1], axis=1)))
    viewer.seek(float(run.sim.t[k]))
    assert viewer._close.visible
    np.testing.assert_allclose(viewer._close.points[0], run.sim.x[k, :2], atol=1e-5)
    assert viewer._halos.visible
    np.testing.assert_array_equal(viewer._halos.batched_scales > 0.5, [True, True, False, False])
    viewer.seek(0.5)
    assert not viewer._close.visible and not viewer._halos.visible


def test_a_plan_only_run_animates_at_nominal_pace(server, tmp_path):
    run = load_run(runs.write_run(tmp_path / "run", sim=False))
    viewer = build_scene(server, run)
    viewer.seek(runs.DURATION_S / 2)
    expected = np.stack([tr.evaluate(runs.DURATION_S / 2) for tr in run.trajectories])
    np.testing.assert_allclose(viewer.vehicle_positions(), expected, atol=1e-5)
    assert "references" not in viewer.gui.toggles
    assert not viewer._links.visible


def test_charts_mark_the_current_time_without_resending_their_series(server, run_dir):
    viewer = build_scene(server, load_run(run_dir))
    handles = viewer.gui.plots.handles
    # gamma, gamma_dot, mu_hat, min separation, position error, speed, acceleration
    assert len(handles) == 7
    before = [h.data for h in handles]
    viewer.seek(3.0)
    viewer.pause()  # forces the marker update
    for handle, data in zip(handles, before, strict=True):
        assert handle.data is data  # the series were not sent again
        marker = handle.axes[-1]
        assert marker["scale"] == "x" and marker["splits"] == (3.0,)
    assert all(h.legend["show"] for h in handles)


def test_speed_and_acceleration_charts_are_drawn_against_the_limits(server, run_dir):
    viewer = build_scene(server, load_run(run_dir))
    speed, accel = viewer.gui.plots.handles[-2:]
    labels = [s["label"] for s in speed.series]
    assert "v_max 6" in labels and "v_d,max 4" in labels
    assert "a_max 4" in [s["label"] for s in accel.series]
    # the crossing flies 20 m in 6 s: 3.33 m/s, under v_max everywhere
    over = speed.data[labels.index("over v_max")]
    assert np.all(np.isnan(over))


def test_serve_prints_nothing_itself_when_given_on_ready_and_serves_the_page(run_dir, capsys):
    stop = threading.Event()
    urls: list[str] = []
    thread = threading.Thread(
        target=serve,
        args=(run_dir,),
        kwargs={"port": 0, "on_ready": urls.append, "stop_event": stop},
    )
    thread.start()
    try:
        wait_until(lambda: urls, what="the server")
        with urllib.request.urlopen(urls[0], timeout=10) as response:
            assert response.status == 200
            assert b"<html" in response.read().lower()
    finally:
        stop.set()
        thread.join(timeout=20)
    assert not thread.is_alive()
    assert capsys.readouterr().out == ""


def test_ctrl_c_in_view_stops_the_server_exits_130_and_says_interrupted(run_dir):
    """As every other command: Ctrl-C is not a success (exit 130, "interrupted")."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "fleetsync.mission.cli", "view", str(run_dir), "--port", "0"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline()
        assert "http://127.0.0.1:" in line and "Ctrl-C" in line
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err


def test_a_port_in_use_is_an_error_naming_port_unless_any_port_was_asked(cli, run_dir):
    import socket

    from fleetsync.web.errors import PortInUseError

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(PortInUseError, match=f"port {port}"):
            open_server("127.0.0.1", port)
        result = cli("view", run_dir, "--port", str(port))
        assert result.exit_code == 2
        assert "--port" in result.stderr and str(port) in result.stderr
    server = open_server("127.0.0.1", 0)  # any free port
    try:
        assert server.get_port() > 0
    finally:
        close_server(server)


def test_serve_refuses_a_corrupt_run_folder_before_listening(tmp_path):
    folder = runs.write_run(tmp_path / "run")
    (folder / "plan.json").write_text("{")
    with pytest.raises(RunDataError, match=r"plan\.json"):
        serve(folder, port=0)


def test_export_writes_one_html_file_atomically(tmp_path, run_dir):
    out = tmp_path / "out" / "mission.html"
    out.parent.mkdir()
    assert export_html(run_dir, out, fps=5, environment_map=False) == out
    text = out.read_text(encoding="utf-8")
    assert "__VISER_EMBED_DATA__" in text and "<script" in text
    assert sorted(p.name for p in out.parent.iterdir()) == ["mission.html"]


def test_export_of_a_corrupt_folder_raises_and_writes_nothing(tmp_path):
    folder = runs.write_run(tmp_path / "run")
    (folder / "sim.npz").write_bytes(b"junk")
    with pytest.raises(RunDataError, match=r"sim\.npz"):
        export_html(folder, tmp_path / "mission.html")
    assert not (tmp_path / "mission.html").exists()


def test_frame_times_cover_the_timeline_and_refuse_bad_rates():
    t = frame_times(7.05, 10.0)
    assert t[0] == 0.0 and t[-1] == pytest.approx(7.05)
    assert np.allclose(np.diff(t[:-1]), 0.1)
    with pytest.raises(ValueError, match="fps"):
        frame_times(7.0, 0.0)
    with pytest.raises(ValueError, match="frames"):
        frame_times(MAX_FRAMES, 10.0)
    with pytest.raises(ValueError, match=r"at most 0\.00499 Hz"):  # refused before allocating
        frame_times(6e5, 1e12)


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=0.0, max_value=1e6, allow_nan=False))
def test_the_default_frame_rate_records_any_duration_within_the_frame_cap(duration_s):
    fps = default_fps(duration_s)
    times = frame_times(duration_s, fps)
    assert times.size <= MAX_FRAMES and times[-1] == pytest.approx(duration_s, abs=1e-9)
    assert 0.0 < fps <= DEFAULT_FPS
    if duration_s * DEFAULT_FPS < MAX_FRAMES - 1:
        assert fps == DEFAULT_FPS  # lowered only where it has to be


def test_logged_attitudes_turn_the_vehicles(server, tmp_path):
    folder = runs.write_run(tmp_path / "run", mission=False)
    arrays = runs.sim_arrays()
    k, n = arrays["x"].shape[:2]
    yaw = np.linspace(0.0, np.pi / 2, k)[:, None] * np.arange(1, n + 1)[None] / n
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.zeros((k, n, 3, 3))
    rot[..., 0, 0], rot[..., 0, 1], rot[..., 1, 0], rot[..., 1, 1] = c, -s, s, c
    rot[..., 2, 2] = 1.0
    np.savez(folder / "sim.npz", R=rot, **arrays)
    run = load_run(folder)
    viewer = build_scene(server, run)
    j = 400
    viewer.seek(float(run.sim.t[j]))
    wxyz = np.asarray(viewer._bodies.batched_wxyzs, dtype=float)
    expected = np.stack([np.cos(yaw[j] / 2), 0 * yaw[j], 0 * yaw[j], np.sin(yaw[j] / 2)], axis=1)
    np.testing.assert_allclose(np.abs(np.sum(wxyz * expected, axis=1)), 1.0, atol=1e-5)


def test_closest_approach_goes_to_the_worst_pair_and_the_readout_names_it(server, run_dir):
    run = load_run(run_dir)
    viewer = build_scene(server, run)
    d01 = np.linalg.norm(run.sim.x[:, 0] - run.sim.x[:, 1], axis=1)
    k = int(np.argmin(d01))
    assert viewer.closest_approach()[:3] == (pytest.approx(run.sim.t[k]), "uav1", "uav2")
    viewer.play()
    t = viewer.go_to_closest_approach()
    assert not viewer.playing
    assert t == pytest.approx(run.sim.t[k]) and viewer.time == pytest.approx(t)
    assert viewer.gui.time.value == pytest.approx(t)
    text = viewer.gui.readout.content
    assert f"closest uav1-uav2 {d01[k]:.2f} m < E = 1 m" in text
    assert "1 pair(s) closer than E" in text and VIOLATION_HEX in text
    viewer.seek(0.5)
    viewer.pause()
    assert VIOLATION_HEX not in viewer.gui.readout.content


def test_intervals_below_e_are_marked_on_the_slider_and_every_chart(server, run_dir):
    run = load_run(run_dir)
    viewer = build_scene(server, run)
    d = np.min(
        [np.linalg.norm(run.sim.x[:, i] - run.sim.x[:, j], axis=1) for i, j in [(0, 1)]], axis=0
    )
    below = run.sim.t[d < 1.0]
    assert len(viewer.intervals) == 1
    t0, t1, what = viewer.intervals[0]
    assert (t0, t1) == (pytest.approx(below[0]), pytest.approx(below[-1]))
    assert what == "separation below E"
    assert viewer.gui.time._marks[0].value == pytest.approx(t0, abs=1e-3)
    for handle in viewer.gui.plots.handles:
        flagged = handle.data[-1]
        assert handle.series[-1]["label"] == "flagged"
        x = handle.data[0]
        assert np.all(np.isnan(flagged[x < t0 - 0.1])) and np.all(np.isnan(flagged[x > t1 + 0.1]))
        assert np.any(np.isfinite(flagged))


def test_the_flight_verdict_is_shown_and_its_intervals_marked(server, tmp_path, run_dir):
    assert build_scene(open_server("127.0.0.1", 0), load_run(run_dir)).gui.verdict is None
    import json

    folder = runs.write_run(tmp_path / "run")
    (folder / "metrics.json").write_text(json.dumps({"flight_verdict": runs.VERDICT}))
    viewer = build_scene(server, load_run(folder))
    assert (2.9, 3.1, "separation >= E") in viewer.intervals
    html = viewer.gui.verdict.content
    assert "Flight verdict: 1 of 2 checks failed" in html
    assert "separation &gt;= E: 0.4 m (limit 1 m) - uav1, uav2 at t = 3.00 s" in html


def test_nothing_but_violations_is_red(server, run_dir):
    viewer = build_scene(server, load_run(run_dir))
    colors = geometry.vehicle_colors(64)
    hue = np.array([colorsys.rgb_to_hsv(*(c / 255.0))[0] for c in colors])
    assert np.all((hue > 0.05) & (hue < 0.93))  # no vehicle is red
    for handle in viewer.gui.plots.handles:
        for spec in handle.series[1:]:
            if spec.get("stroke") == VIOLATION_HEX:
                assert spec["label"] in ("below E", "flagged") or spec["label"].startswith("over")
    assert viewer._references is not None  # beads in the vehicle's pale colour, not RGB axes
    assert "batched_axes" not in type(viewer._references).__name__.lower()


def test_links_are_off_by_default_above_16_vehicles(server):
    from bench.view import ring_run

    assert not build_scene(server, ring_run(64)).layer_visible("links")
    assert build_scene(open_server("127.0.0.1", 0), ring_run(8)).layer_visible("links")


def test_step_moves_one_log_sample_and_loop_starts_over(server, run_dir):
    run = load_run(run_dir)
    viewer = build_scene(server, run)
    viewer.seek(float(run.sim.t[100]))
    viewer.step(1)
    assert viewer.time == pytest.approx(run.sim.t[101])
    viewer.step(-3)
    assert viewer.time == pytest.approx(run.sim.t[98])
    viewer.loop = True
    viewer.seek(viewer.duration_s - 0.01)
    viewer.play()
    viewer.tick(0.5)
    assert viewer.playing and viewer.time < 0.5


def test_vehicles_keep_a_minimum_size_on_screen_when_zoomed_out(server, run_dir):
    from fleetsync.web.viewer import MIN_ARM_PX

    viewer = build_scene(server, load_run(run_dir))
    viewer._meters_per_px = 0.001  # close up: the user's size holds
    viewer.set_vehicle_size(2.0)
    assert viewer.vehicle_scale == 2.0
    viewer._meters_per_px = 1.0  # far away: the floor
    viewer.set_vehicle_size(1.0)
    assert viewer.vehicle_scale * viewer._arm == pytest.approx(MIN_ARM_PX * 1.0)
    np.testing.assert_allclose(viewer._bodies.batched_scales, viewer.vehicle_scale)


def test_halos_of_close_pairs_keep_a_minimum_size_on_screen(server, run_dir):
    from fleetsync.web.viewer import MIN_HALO_PX

    run = load_run(run_dir)
    viewer = build_scene(server, run)
    k = int(np.argmin(np.linalg.norm(run.sim.x[:, 0] - run.sim.x[:, 1], axis=1)))
    viewer._meters_per_px = 0.2  # zoomed far out: E/2 = 0.5 m would be 2.5 px
    viewer.seek(float(run.sim.t[k]))
    scales = np.asarray(viewer._halos.batched_scales)
    radius_px = scales[:2] * 0.5 * run.clearance_m / 0.2
    np.testing.assert_allclose(radius_px, MIN_HALO_PX)
    assert np.all(scales[2:] < 1e-3)  # the others have none


def test_while_playing_a_big_fleet_shows_only_the_labels_of_close_pairs(server):
    from bench.view import ring_run
    from fleetsync.web.viewer import LABELS_PLAYING_MAX

    run = ring_run(64)
    assert run.n_vehicles > LABELS_PLAYING_MAX
    viewer = build_scene(server, run)
    viewer.seek(1.0)
    assert len(viewer.current_frame().close) == 0
    everyone = viewer.labels_shown()
    assert everyone  # paused: the thinned-out labels of the whole fleet
    viewer.play()
    viewer.tick(0.01)
    assert viewer.labels_shown() == []  # nobody is closer than E
    viewer.seek(4.0)  # the ring meets in the middle: pairs closer than E
    close = {run.names[i] for i in np.unique(viewer.current_frame().close)}
    assert close
    shown = set(viewer.labels_shown())
    assert shown and shown <= close
    viewer.seek(1.0)
    assert viewer.labels_shown() == []
    viewer.pause()  # every label again
    assert viewer.labels_shown() == everyone


def _count_points_sent(node, sent: list[int], k: int) -> None:
    """Count assignments of node.points into sent[k] (each one is a message to the page)."""
    base = type(node)

    def setattr_counting(self, name, value):
        if name == "points":
            sent[k] += 1
        base.__setattr__(self, name, value)

    node.__class__ = type("Counting" + base.__name__, (base,), {"__setattr__": setattr_counting})


def test_trails_resend_only_their_newest_piece_and_end_at_the_vehicles(server, run_dir):
    from fleetsync.web import timeline
    from fleetsync.web.viewer import TRAIL_CHUNKS, TRAIL_S

    viewer = build_scene(server, load_run(run_dir))
    n, chunk = viewer.run.n_vehicles, TRAIL_S / TRAIL_CHUNKS
    nodes = viewer._trail_nodes
    viewer.seek(2.5 * chunk)
    sent = [0] * len(nodes)
    for k, node in enumerate(nodes):
        _count_points_sent(node, sent, k)
    viewer.seek(2.6 * chunk)
    viewer.seek(2.7 * chunk)  # the same grid piece: only the newest one is sent, each time
    assert sent == [2] + [0] * (len(nodes) - 1)
    head = np.asarray(nodes[0].points).reshape(n, -1, 2, 3)
    np.testing.assert_allclose(head[:, -1, 1], viewer.vehicle_positions(), atol=1e-5)
    start = timeline.positions_at(viewer.run, np.array([2.0 * chunk]))[0]
    np.testing.assert_allclose(head[:, 0, 0], start, atol=1e-5)
    viewer.seek(3.2 * chunk)  # crossed a grid line: every piece moved back by one
    assert sent == [3] + [1] * (len(nodes) - 1)
    piece1 = np.asarray(nodes[1].points).reshape(n, -1, 2, 3)
    end = timeline.positions_at(viewer.run, np.array([3.0 * chunk]))[0]
    np.testing.assert_allclose(piece1[:, -1, 1], end, atol=1e-5)
    viewer.set_layer("trails", False)
    assert not any(node.visible for node in nodes)


def test_charts_drop_their_own_marker_while_playing_and_mark_where_playback_paused(server, run_dir):
    viewer = build_scene(server, load_run(run_dir))
    handles = viewer.gui.plots.handles
    before = [h.data for h in handles]
    viewer.play()  # the page moves a marker of its own over the charts meanwhile
    assert all(h.axes[-1]["splits"] == () for h in handles)
    viewer.tick(0.6)
    viewer.pause()
    assert all(h.axes[-1]["splits"] == (viewer.time,) for h in handles)
    assert all(h.data is d for h, d in zip(handles, before, strict=True))
    assert f"t = {viewer.time:.2f} s" in viewer.gui.readout.content


def test_a_big_fleet_folds_its_charts_while_playing_and_unfolds_them_marked_at_the_pause(server):
    from bench.view import ring_run
    from fleetsync.web.viewer import CHARTS_PLAYING_MAX

    viewer = build_scene(server, ring_run(CHARTS_PLAYING_MAX + 8))
    handles = viewer.gui.plots.handles
    before = [h.data for h in handles]
    assert viewer.charts_shown() and all(h.visible for h in handles)
    viewer.play()
    assert not viewer.charts_shown() and not any(h.visible for h in handles)
    viewer.tick(0.6)
    viewer.pause()
    assert viewer.charts_shown() and all(h.visible for h in handles)
    assert all(h.axes[-1]["splits"] == (viewer.time,) for h in handles)
    assert all(h.data is d for h, d in zip(handles, before, strict=True))  # nothing re-sent


def test_a_small_fleet_keeps_its_charts_while_playing(server, run_dir):
    viewer = build_scene(server, load_run(run_dir))
    viewer.play()
    viewer.tick(0.3)
    assert viewer.charts_shown() and all(h.visible for h in viewer.gui.plots.handles)
    viewer.pause()


def test_the_followed_vehicle_its_neighbour_and_a_framed_pair_are_never_thinned(server):
    """At 64 vehicles, zoomed out so far that every label would collide: the followed
    vehicle, its nearest neighbour and a framed pair keep their labels, playing or not."""
    from bench.view import ring_run

    run = ring_run(64)
    viewer = build_scene(server, run)
    viewer._meters_per_px = 50.0  # every label within the spacing of every other
    viewer.seek(1.0)
    x = viewer.current_frame().x
    d = np.linalg.norm(x - x[42], axis=1)
    d[42] = np.inf
    neighbour = run.names[int(np.argmin(d))]
    viewer.follow("uav43")
    assert {"uav43", neighbour} <= set(viewer.labels_shown())
    viewer.play()
    viewer.tick(0.01)
    assert {"uav43", neighbour} <= set(viewer.labels_shown())
    viewer.pause()
    viewer.frame_pair("uav10", "uav11")
    assert viewer._follow is None  # framing a pair stops following
    assert {"uav10", "uav11"} <= set(viewer.labels_shown())
    anchors = {viewer._labels[i].anchor for i in (9, 10)}
    assert anchors == {"bottom-left", "bottom-right"}  # side by side, not on top


def test_pairs_below_e_are_darker_red_the_deeper_inside_e(server, run_dir):
    from fleetsync.web.viewer import below_e_rgb

    shades = below_e_rgb(np.array([0.995, 0.93, 0.7, 0.2]), 1.0).astype(int)
    assert np.all(np.diff(shades.sum(axis=1)) < 0)  # darker and darker
    assert np.all(shades[:, 0] > shades[:, 1] + 60)  # and every one red
    run = load_run(run_dir)
    viewer = build_scene(server, run)
    k = int(np.argmin(np.linalg.norm(run.sim.x[:, 0] - run.sim.x[:, 1], axis=1)))
    viewer.seek(float(run.sim.t[k]))
    halos = np.asarray(viewer._halos.batched_colors)
    gap = float(np.linalg.norm(run.sim.x[k, 0] - run.sim.x[k, 1]))
    np.testing.assert_array_equal(halos[:2], [below_e_rgb(gap, 1.0)] * 2)


def _chart(viewer, title_start):
    return next(h for h in viewer.gui.plots.handles if h.title.startswith(title_start))


def test_the_acceleration_chart_plots_what_the_verdict_checks_with_its_peak(server, tmp_path):
    """The verdict fails the commanded acceleration on one sample; the chart plots the
    commanded ||xddot_d,i|| (beside the flown maximum), and its peak is the verdict's."""
    import json

    folder = runs.write_verdict_run(tmp_path / "run")
    check = next(
        c
        for c in json.loads((folder / "metrics.json").read_text())["flight_verdict"]["checks"]
        if c["key"] == "acceleration"
    )
    assert not check["ok"]
    viewer = build_scene(server, load_run(folder))
    chart = _chart(viewer, "commanded acceleration")
    labels = [s["label"] for s in chart.series]
    assert "flown (max)" in labels and "a_max 4" in labels
    uav3 = np.asarray(chart.data[labels.index("uav3")])
    assert len(uav3) <= 400 < len(viewer.run.sim.t)  # decimated, and still
    assert float(np.nanmax(uav3)) == check["worst"]  # the verdict's peak
    over = np.asarray(chart.data[labels.index("over a_max")])
    assert float(np.nanmax(over)) == check["worst"]
    caption = " ".join(c.content for c in viewer.gui.plots.captions)
    assert (
        f"peak {check['worst']:.4g} m/s^2 (uav3 at t = {check['t_s']:.2f} s) &gt; a_max" in caption
    )
    speed = _chart(viewer, "commanded speed")
    assert "flown (max)" in [s["label"] for s in speed.series]


def test_a_breach_of_e_is_zoomed_onto_and_an_unbounded_error_is_not_ticked(server, tmp_path):
    folder = runs.write_verdict_run(tmp_path / "run")
    viewer = build_scene(server, load_run(folder))
    chart = _chart(viewer, "minimum separation")
    lo, hi = chart.scales["y"]["range"]
    assert lo < 0.6 < 1.0 < hi < 2.0  # 0.4 m inside E = 1 m fills the chart's height
    assert "0.4 m inside E" in " ".join(c.content for c in viewer.gui.plots.captions)
    html = viewer.gui.verdict.content
    assert "&#8211; position error: 0 m (no bound given: not checked)" in html


def test_a_constant_series_gets_a_readable_axis(server, tmp_path):
    from fleetsync.web.charts import y_range

    lo, hi = y_range([np.ones(10)])
    assert hi - lo >= 0.09  # ticks 0.96, 0.98, ..., not 1, 1, 1
    run = load_run(runs.write_run(tmp_path / "run", sim=False))
    viewer = build_scene(server, run)
    lo, hi = _chart(viewer, "gamma_dot").scales["y"]["range"]
    assert lo < 0.96 and hi > 1.04


def test_above_twelve_vehicles_the_charts_name_the_vehicle_of_their_peak(server):
    from bench.view import ring_run

    run = ring_run(64)
    viewer = build_scene(server, run)
    chart = _chart(viewer, "flown speed")
    labels = [s["label"] for s in chart.series]
    named = [label for label in labels if label in run.names]
    assert len(named) == 1 and {"min", "mean", "max"} <= set(labels)
    captions = " ".join(c.content for c in viewer.gui.plots.captions)
    assert f"({named[0]} at t = " in captions
