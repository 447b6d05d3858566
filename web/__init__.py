"""The browser viewer of a run: a live Viser scene with a timeline, and a shareable HTML file.

- :func:`fleetsync.web.rundata.load_run` reads a run folder (plan.json, sim.npz, scene.json,
  metrics.json) into a :class:`fleetsync.web.rundata.RunData`, raising
  :class:`fleetsync.web.errors.RunDataError` (naming the file) for a missing or corrupt folder;
- :func:`fleetsync.web.viewer.serve` serves it until Ctrl-C, each browser tab with a timeline of its
  own; :func:`fleetsync.web.viewer.build_scene` draws it on a server of your own;
- :func:`fleetsync.web.export.export_html` writes one self-contained HTML file that plays it.

``web`` reads run folders and imports nothing of the mission layer: the run folder is the
contract between the two (README, "Files a run writes"). The names are loaded on first use,
so ``import web`` stays cheap (``fleetsync --help``).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the names as mypy sees them; at run time __getattr__ loads them
    from fleetsync.web.errors import RunDataError
    from fleetsync.web.export import export_html
    from fleetsync.web.rundata import RunData, load_run
    from fleetsync.web.viewer import build_scene, serve

__all__ = ["RunData", "RunDataError", "build_scene", "export_html", "load_run", "serve"]

_HOME = {
    "RunData": "fleetsync.web.rundata",
    "RunDataError": "fleetsync.web.errors",
    "load_run": "fleetsync.web.rundata",
    "build_scene": "fleetsync.web.viewer",
    "serve": "fleetsync.web.viewer",
    "export_html": "fleetsync.web.export",
}


def __getattr__(name: str) -> object:
    if name in _HOME:
        return getattr(import_module(_HOME[name]), name)
    raise AttributeError(f"module 'web' has no attribute {name!r}")
