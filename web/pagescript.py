"""Small scripts for the page: its title, playback keys, the charts' moving time marker, and
the exported player's readout.

Viser has no API for the page title or for keyboard events, and its GUI HTML element does not
run ``<script>`` tags. The live page therefore gets its script as the error handler of an
image that cannot load (``<img src="data:,">``: no request leaves the page); the script only
sets ``document.title`` and presses the panel's own buttons, so every action still goes
through Viser's GUI messages and every tab sees it. An arrow key steps one logged frame (the
panel's Step and Back), on the time slider too, whose own arrow keys would move it by its
step instead. The exported file is ours to write, and
gets a plain ``<script>``.

While playing, the charts' time marker is moved by the page itself: the script watches the
time slider (the input whose range is [0, duration]) and places a 1.5 px line over each uPlot
chart at that time, with the chart's own scale (``valToPos``), from the chart instances Viser
registers in ``window.__viserTestpoints.uplots``. Moving a DOM element costs nothing like
what re-sending a chart's axes did: the page rebuilt all six charts each time. Where that
registry is missing (another Viser), the server's marker, set when playback pauses, remains.
"""

from __future__ import annotations

import html
import json
from collections.abc import Sequence

__all__ = ["KEYS", "export_head", "live_page_html"]

#: Keyboard shortcut -> label of the panel button it presses.
KEYS = {
    "Space": "Play|Pause",
    "ArrowRight": "Step",
    "ArrowLeft": "Back",
    "Home": "Start",
    "End": "End",
}

_LIVE_JS = """
(function () {
  document.title = %(title)s;
  if (window.__fleetsyncKeys) return;
  window.__fleetsyncKeys = true;
  // chart titles clear of the expand icon the page shows over a chart's top-right corner
  var style = document.createElement('style');
  style.textContent = '.uplot .u-title{padding-left:2.2em;padding-right:2.2em;' +
    'line-height:1.25;white-space:normal}';
  document.head.appendChild(style);
  var keys = %(keys)s;
  function press(labels) {
    var names = labels.split('|');
    var buttons = document.querySelectorAll('button');
    for (var i = 0; i < buttons.length; i++) {
      if (names.indexOf(buttons[i].textContent.trim()) >= 0) { buttons[i].click(); return true; }
    }
    return false;
  }
  window.addEventListener('keydown', function (e) {
    var el = document.activeElement;
    var tag = el ? el.tagName : '';
    if (tag === 'INPUT' || tag === 'TEXTAREA' || tag === 'SELECT') return;
    if (el && el.getAttribute && el.getAttribute('role') === 'slider') {
      // the time slider's own arrow keys would move it by its step, not by a logged frame
      var arrow = e.code === 'ArrowLeft' || e.code === 'ArrowRight';
      if (!(arrow && el === timeSlider())) return;
    }
    var labels = keys[e.code];
    if (labels && press(labels)) { e.preventDefault(); e.stopPropagation(); }
  }, true);

  var duration = %(duration)s;
  var shown = NaN;
  function timeSlider() {
    var sliders = document.querySelectorAll('[role="slider"]');
    for (var i = 0; i < sliders.length; i++) {
      var s = sliders[i];
      if (parseFloat(s.getAttribute('aria-valuemin')) === 0 &&
          Math.abs(parseFloat(s.getAttribute('aria-valuemax')) - duration) < 1e-6) return s;
    }
    return null;
  }
  function markCharts() {
    var tp = window.__viserTestpoints;
    var reg = tp && tp.uplots;
    var slider = timeSlider();
    if (!reg || !slider) return;
    var t = parseFloat(slider.getAttribute('aria-valuenow'));
    if (!isFinite(t)) return;
    var moved = t !== shown;
    shown = t;
    for (var key in reg) {
      var u = reg[key].chart;
      if (!u || !u.over) continue;
      var line = u.over.querySelector('.fleetsync-time');
      if (!line) {
        line = document.createElement('div');
        line.className = 'fleetsync-time';
        line.style.cssText = 'position:absolute;top:0;bottom:0;width:1.5px;margin-left:-0.75px;' +
          'background:#000;pointer-events:none;z-index:2';
        u.over.appendChild(line);
        moved = true;
      }
      if (moved) line.style.left = u.valToPos(t, 'x') + 'px';
    }
  }
  setInterval(markCharts, 50);
})();
"""


def live_page_html(title: str, duration_s: float) -> str:
    """HTML for a hidden GUI element: sets the page title and the playback keys (KEYS) and
    moves the charts' time marker with the time slider, whose range is [0, duration_s]."""
    js = _LIVE_JS % {
        "title": json.dumps(title),
        "keys": json.dumps(KEYS),
        "duration": json.dumps(float(duration_s)),
    }
    return f'<img alt="" src="data:," style="display:none" onerror="{html.escape(js, quote=True)}">'


_EXPORT_JS = """
(function () {
  var frames = %(frames)s;
  var duration = %(duration)s;
  var out = null;
  function slider() { return document.querySelector('[role="slider"]'); }
  function now() {
    var s = slider();
    var t = s ? parseFloat(s.getAttribute('aria-valuenow')) : NaN;
    return isFinite(t) ? t : 0;
  }
  function frameIndex(t) {
    var lo = 0, hi = frames.length - 1;
    while (lo < hi) { var mid = (lo + hi + 1) >> 1; if (frames[mid][0] <= t + 1e-6) lo = mid; else hi = mid - 1; }
    return lo;
  }
  // the player seeks (and pauses) when its time field changes: the one input it has
  function seek(t) {
    t = Math.max(0, Math.min(duration, t));
    var field = document.querySelector('input[inputmode="decimal"]');
    if (!field) return false;
    var set = Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, 'value').set;
    set.call(field, String(Math.round(t * 1e6) / 1e6));
    field.dispatchEvent(new Event('input', {bubbles: true}));
    // the player focuses its field on a change; give the focus back so that its own keys
    // (space: play and pause) keep working
    setTimeout(function () { if (document.activeElement === field) field.blur(); }, 0);
    return true;
  }
  function playButton() {
    var field = document.querySelector('input[inputmode="decimal"]');
    var bar = field && field.closest('.mantine-Paper-root');
    return bar ? bar.querySelector('button') : null;
  }
  window.fleetsyncSeek = seek;
  function show(t) {
    if (!out) out = document.getElementById('fleetsync-readout');
    if (out && frames.length) out.textContent = frames[frameIndex(t)][1];
    var charts = document.querySelectorAll('svg.fleetsync-chart');
    for (var i = 0; i < charts.length; i++) {
      var c = charts[i], m = c.querySelector('.fleetsync-marker');
      var x = parseFloat(c.dataset.left) + parseFloat(c.dataset.width) *
        Math.min(1, t / parseFloat(c.dataset.duration));
      m.setAttribute('x1', x); m.setAttribute('x2', x);
    }
  }
  // every key seeks, whatever has the focus but a text field: End is the mission's end
  // (the player's own End is its recording's, one second later, where it starts over)
  window.addEventListener('keydown', function (e) {
    var el = document.activeElement;
    // (the player's own time field keeps the focus after a seek: these keys seek there too)
    if (el && (el.tagName === 'INPUT' || el.tagName === 'TEXTAREA') &&
        el.getAttribute('inputmode') !== 'decimal') return;
    if (e.code === 'Space' && el && el.getAttribute('inputmode') === 'decimal') {
      var play = playButton();  // the player ignores space in its own field
      if (play) { e.preventDefault(); e.stopPropagation(); el.blur(); play.click(); }
      return;
    }
    var k = frameIndex(now()), t = null;
    if (e.code === 'Home') t = 0;
    else if (e.code === 'End') t = duration;
    else if (e.code === 'ArrowRight') t = frames[Math.min(frames.length - 1, k + 1)][0];
    else if (e.code === 'ArrowLeft') t = frames[Math.max(0, now() > frames[k][0] + 1e-6 ? k : k - 1)][0];
    else if (e.code === 'PageUp') t = now() + 1;
    else if (e.code === 'PageDown') t = now() - 1;
    if (t === null) return;
    e.preventDefault(); e.stopPropagation();
    seek(t);
  }, true);
  document.addEventListener('click', function (e) {
    var a = e.target.closest ? e.target.closest('[data-seek]') : null;
    if (a) { e.preventDefault(); seek(parseFloat(a.getAttribute('data-seek'))); return; }
    if (e.target.id === 'fleetsync-toggle') {
      var body = document.getElementById('fleetsync-panel');
      var open = body.style.display !== 'none';
      body.style.display = open ? 'none' : 'block';
      e.target.textContent = open ? 'show panel' : 'hide panel';
    }
  });
  var paused = false;
  setInterval(function () {
    var s = slider();
    if (!s) return;
    if (!paused) paused = seek(0);  // start paused at t = 0 (a seek pauses the player)
    show(now());
  }, 100);
})();
"""

_OVERLAY = (
    '<div id="fleetsync-overlay" style="position:fixed;top:0;right:0;bottom:48px;z-index:5;'
    "width:360px;max-width:45%%;overflow-y:auto;background:rgba(255,255,255,0.94);"
    "color:#111;padding:8px 10px;box-sizing:border-box;border-left:1px solid #ddd;"
    'font:12px/1.4 system-ui,sans-serif">'
    '<button id="fleetsync-toggle" style="float:right;font-size:11px">hide panel</button>'
    '<div style="font-weight:600;font-size:14px">%(title)s</div><div>%(summary)s</div>'
    '<div id="fleetsync-readout" style="font-variant-numeric:tabular-nums;margin-top:4px">'
    '</div><div style="color:#555;font-size:11px">keys: space play/pause, arrows one frame, '
    "PageUp/PageDown one second, Home/End start/end</div>"
    '<div id="fleetsync-panel">%(panel)s</div></div>'
)


def export_head(
    title: str,
    summary: str,
    frames: Sequence[tuple[float, str]],
    panel: str = "",
    duration_s: float | None = None,
) -> tuple[str, str]:
    """What the exported page adds to Viser's player: (title tag, body overlay and script).

    Parameters
    ----------
    title : str
        Page title and overlay heading (the mission name).
    summary : str
        One line under the title (fleet, duration, verdict).
    frames : sequence of (t s, readout text)
        The readout at each recorded frame time, shown as the player's time passes them;
        the arrow keys step from one to the next.
    panel : str
        HTML of the panel under the heading (verdict, intervals, pairs, charts), whose
        ``data-seek`` elements seek the player when clicked.
    duration_s : float or None
        The mission's end, s (End seeks there); the last frame's time by default.
    """
    end = float(duration_s) if duration_s is not None else (frames[-1][0] if frames else 0.0)
    frames_json = json.dumps([[round(float(t), 6), text] for t, text in frames])
    overlay = _OVERLAY % {
        "title": html.escape(title),
        "summary": html.escape(summary),
        "panel": panel,
    }
    script = (
        "<script>"
        + _EXPORT_JS % {"frames": frames_json.replace("</", "<\\/"), "duration": json.dumps(end)}
        + "</script>"
    )
    return f"<title>{html.escape(title)}</title>", overlay + script
