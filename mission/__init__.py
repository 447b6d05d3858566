"""fleetsync's user layer: the mission schema, the run folder, the pipeline and the CLI.

::

    mission/   spec, loader (YAML -> Mission), translate (Mission -> engine inputs),
               pipeline, certify, simulate, closed_loop, verdict, safety (the chain of
               Theorem 1 and Remark 6), stages + runner (reuse of a run folder's results),
               runfolder (atomic writes, scene.json), commands + cli (printing, exit codes)
      |  imports                         | writes
      v                                  v
    planner  coordination  following  verify        run folder  <-- read by web/

The engines (:mod:`fleetsync.planner`, :mod:`fleetsync.coordination`, :mod:`fleetsync.following`, :mod:`fleetsync.verify`) know
nothing of missions; this package translates a :class:`fleetsync.mission.spec.Mission` into their
inputs and composes them. :mod:`fleetsync.web` never imports this package: it reads the run folder
this package writes (README, "Files a run writes").
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("fleetsync")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
