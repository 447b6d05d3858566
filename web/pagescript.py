"""Small scripts for the page: its title, playback keys, and the exported player's readout.

Viser has no API for the page title or for keyboard events, and its GUI HTML element does not
run ``<script>`` tags. The live page therefore gets its script as the error handler of an
image that cannot load (``<img src="data:,">``: no request leaves the page); the script only
sets ``document.title`` and presses the panel's own buttons, so every action still goes
through Viser's GUI messages and every tab sees it. The exported file is ours to write, and
gets a plain ``<script>``.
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
    if (el && el.getAttribute && el.getAttribute('role') === 'slider') return;
    var labels = keys[e.code];
    if (labels && press(labels)) { e.preventDefault(); e.stopPropagation(); }
  }, true);
})();
"""


def live_page_html(title: str) -> str:
    """HTML for a hidden GUI element: sets the page title and the playback keys (KEYS)."""
    js = _LIVE_JS % {"title": json.dumps(title), "keys": json.dumps(KEYS)}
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
