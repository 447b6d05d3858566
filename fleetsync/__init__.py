"""fleetsync: plan, certify, simulate and preview time-critical missions for multirotor fleets.

After Cichella et al., "Cooperative Path Following of Multiple Multirotors Over Time-Varying
Networks" (IEEE T-ASE 2015). The few calls a Python user needs are here, each what a command
does, with typed results; they load their libraries on first use, so ``import fleetsync``
stays cheap:

- :func:`load_mission` (and :func:`mission_from_text`): a validated :class:`Mission` from
  YAML, or :class:`BadInput` naming the field;
- :func:`plan_mission` -> :class:`PlanOutcome`: Problem 1 and the plan's certificate;
- :func:`certify_mission` -> :class:`CertifyOutcome`: the coordination certificate along a
  plan (QoS (17), kappa1, kappa2, lambda, bound (21), Remark 6);
- :func:`simulate_mission` -> :class:`SimulationOutcome`: the closed loop and the flight
  verdict;
- :func:`run_mission` -> :class:`RunResult`: ``fleetsync run`` into a run folder, stages
  reused when their inputs did not change.

:class:`NotCertified` is what the stages raise when a mission cannot be planned or
certified. Each engine is a subpackage usable alone on numpy arrays, in layers, each
importing only those below it (CONTRIBUTING.md, "Layout" and "Layer rules")::

    fleetsync.mission       the user's layer: YAML schema, pipeline, run folder, CLI
    fleetsync.web           Viser viewer and HTML export (reads run folders)
    fleetsync.verify        certificates: plan checks, kappa bounds, SDPs, the mission's
                            coordination certificate
    fleetsync.planner       Problem 1: Bernstein trajectories with CasADi/IPOPT
    fleetsync.coordination  graphs, network models, QoS (17), law (20)
    fleetsync.following     quadrotor on SE(3), geometric controller
    fleetsync.geometry      Bernstein algebra, trajectories, obstacles

examples/python/ in the repository holds short scripts that use them.

Examples
--------
>>> import fleetsync
>>> sorted(set(fleetsync.__all__) & {"load_mission", "plan_mission", "certify_mission"})
['certify_mission', 'load_mission', 'plan_mission']
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

#: public name -> module that defines it; imported on first use so that ``import fleetsync``
#: (and ``fleetsync --help``) does not load CasADi, numba or cvxpy
_HOME = {
    "Mission": "fleetsync.mission.spec",
    "BadInput": "fleetsync.mission.errors",
    "NotCertified": "fleetsync.mission.errors",
    "load_mission": "fleetsync.mission.loader",
    "mission_from_text": "fleetsync.mission.loader",
    "PlanOutcome": "fleetsync.mission.pipeline",
    "plan_mission": "fleetsync.mission.pipeline",
    "CertifyOutcome": "fleetsync.mission.certify",
    "certify_mission": "fleetsync.mission.certify",
    "SimulationOutcome": "fleetsync.mission.simulate",
    "simulate_mission": "fleetsync.mission.simulate",
    "RunResult": "fleetsync.mission.api",
    "run_mission": "fleetsync.mission.api",
}

__all__ = [
    "BadInput",
    "CertifyOutcome",
    "Mission",
    "NotCertified",
    "PlanOutcome",
    "RunResult",
    "SimulationOutcome",
    "__version__",
    "certify_mission",
    "load_mission",
    "mission_from_text",
    "plan_mission",
    "run_mission",
    "simulate_mission",
]

if TYPE_CHECKING:
    from fleetsync.mission import __version__
    from fleetsync.mission.api import RunResult, run_mission
    from fleetsync.mission.certify import CertifyOutcome, certify_mission
    from fleetsync.mission.errors import BadInput, NotCertified
    from fleetsync.mission.loader import load_mission, mission_from_text
    from fleetsync.mission.pipeline import PlanOutcome, plan_mission
    from fleetsync.mission.simulate import SimulationOutcome, simulate_mission
    from fleetsync.mission.spec import Mission


def __getattr__(name: str) -> object:
    if name == "__version__":  # importlib.metadata reads the installation: not at every import
        from fleetsync.mission import __version__

        return __version__
    if name in _HOME:
        return getattr(import_module(_HOME[name]), name)
    raise AttributeError(f"module 'fleetsync' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
