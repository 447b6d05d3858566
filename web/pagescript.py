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
  var out = null;
  function show(t) {
    if (!out) out = document.getElementById('fleetsync-readout');
    if (!out || !frames.length) return;
    var lo = 0, hi = frames.length - 1;
    while (lo < hi) { var mid = (lo + hi + 1) >> 1; if (frames[mid][0] <= t + 1e-6) lo = mid; else hi = mid - 1; }
    out.textContent = frames[lo][1];
  }
  var paused = false;
  setInterval(function () {
    var slider = document.querySelector('[role="slider"]');
    if (!slider) return;
    if (!paused) {
      // start paused at t = 0: the player's own slider, moved to its start, pauses it
      slider.dispatchEvent(new KeyboardEvent('keydown', {key: 'Home', code: 'Home', bubbles: true}));
      paused = true;
    }
    var now = parseFloat(slider.getAttribute('aria-valuenow'));
    if (isFinite(now)) show(now);
  }, 100);
})();
"""

_OVERLAY = (
    '<div id="fleetsync-overlay" style="position:fixed;top:10px;right:10px;z-index:5;'
    "max-width:60%%;background:rgba(255,255,255,0.88);color:#111;padding:6px 10px;"
    'border-radius:4px;font:13px/1.4 system-ui,sans-serif;pointer-events:none">'
    '<div style="font-weight:600">%(title)s</div><div>%(summary)s</div>'
    '<div id="fleetsync-readout" style="font-variant-numeric:tabular-nums"></div></div>'
)


def export_head(title: str, summary: str, frames: Sequence[tuple[float, str]]) -> tuple[str, str]:
    """What the exported page adds to Viser's player: (title tag, body overlay and script).

    Parameters
    ----------
    title : str
        Page title and overlay heading (the mission name).
    summary : str
        One line under the title (fleet, duration, verdict).
    frames : sequence of (t s, readout text)
        The readout at each recorded frame time, shown as the player's time passes them.
    """
    frames_json = json.dumps([[round(float(t), 6), text] for t, text in frames])
    overlay = _OVERLAY % {"title": html.escape(title), "summary": html.escape(summary)}
    script = "<script>" + _EXPORT_JS % {"frames": frames_json.replace("</", "<\\/")} + "</script>"
    return f"<title>{html.escape(title)}</title>", overlay + script
