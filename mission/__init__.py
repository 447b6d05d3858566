"""fleetsync's user layer: the mission schema, the run folder, the pipeline and the CLI.

The engines (:mod:`planner`, :mod:`coordination`, :mod:`following`, :mod:`verify`) know
nothing of missions; this package translates a :class:`mission.spec.Mission` into their
inputs and composes them.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("fleetsync")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
