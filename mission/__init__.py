"""fleetsync's user layer: the mission schema, the run folder, the pipeline and the CLI.

The top of the layers (:mod:`fleetsync`, README "Architecture"); the calls of
``import fleetsync`` (``load_mission``, ``plan_mission``, ``certify_mission``,
``simulate_mission``, ``run_mission``) live here. Its modules, in the repository's
``mission/`` folder (``fleetsync.mission.<module>``)::

    fleetsync.mission   spec, loader (YAML -> Mission), translate (Mission -> engine inputs),
                        pipeline, certify, simulate, closed_loop, verdict, safety (the chain
                        of Theorem 1 and Remark 6), stages + runner (reuse of a run folder's
                        results), runfolder (the run folder's files, scene.json),
                        atomicfile (atomic writes), certfile (the typed certificate.json),
                        api (run_mission), commands + cli (printing, exit codes)
      |  imports                                      | writes
      v                                               v
    fleetsync.verify  .planner  .coordination     run folder  <-- read by fleetsync.web
    .following  .geometry

The engines (:mod:`fleetsync.verify`, :mod:`fleetsync.planner`, :mod:`fleetsync.coordination`,
:mod:`fleetsync.following`, :mod:`fleetsync.geometry`) know nothing of missions; this package
translates a :class:`fleetsync.mission.spec.Mission` (the schema, ``mission/spec.py``) into
their inputs and composes them. :mod:`fleetsync.web` never imports this package: it reads
the run folder this package writes (README, "Files a run writes").
"""

from __future__ import annotations

__all__ = ["__version__"]

_version: list[str] = []


def __getattr__(name: str) -> str:
    # The installed version, read on first use: importlib.metadata costs 20-40 ms at start-up,
    # which ``fleetsync --help`` does not need.
    if name != "__version__":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    if not _version:
        from importlib.metadata import PackageNotFoundError, version

        try:
            _version.append(version("fleetsync"))
        except PackageNotFoundError:  # running from a source tree without installation
            _version.append("0.0.0+unknown")
    return _version[0]
