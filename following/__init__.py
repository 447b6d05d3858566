"""Path following on SE(3) (Section II-B): quadrotor model, geometric controller, disturbances.

Usable alone from Python on numpy arrays; imports nothing else of fleetsync. The closed loop
of a mission (:mod:`fleetsync.mission.closed_loop`) calls these kernels; a new follower starts
here (CONTRIBUTING.md, "Adding a follower").

::

    quadrotor      QuadrotorParams (presets quadrotor_1p5kg, crazyflie), QuadrotorState,
                   FleetParams, the rigid-body RK4 and rotor saturation kernels
    controller     the geometric controller of Lee, Leok and McClamroch, GeometricGains
    reference      the chain rule for x_d(gamma(t)) and its derivatives
    disturbances   bounded thrust and moment disturbances (constant, sinusoid, seeded random)
    errors         x_PF = [e_x; e_v; e_R] (11), hat and vee on so(3)
    tracking       one fleet step, and a tracking run along sampled references
    _so3           3-vector and 3x3 helpers for compiled code

The numba kernels take grouped arguments, NamedTuples of arrays named once:
:class:`FleetArrays` (vehicle parameters), :class:`DisturbanceArrays`, :class:`ControlOutput`
and :class:`FleetScratch` (buffers written in place). The ``*_core`` kernels (called from
compiled code only) stay in their modules.

Examples
--------
>>> from fleetsync.following import crazyflie, quadrotor_1p5kg
>>> quadrotor_1p5kg().mass_kg, round(crazyflie().mass_kg, 3)
(1.5, 0.027)
"""

from fleetsync.following.controller import (
    ControlOutput,
    GeometricGains,
    flat_attitude_kernel,
    geometric_control,
    geometric_control_kernel,
    pack_gains,
)
from fleetsync.following.disturbances import (
    DisturbanceArrays,
    InputDisturbance,
    constant_disturbance,
    disturbance_kernel,
    no_disturbance,
    random_disturbance,
    sinusoidal_disturbance,
)
from fleetsync.following.errors import attitude_error, hat, path_following_error, vee
from fleetsync.following.quadrotor import (
    STATE_SIZE,
    FleetArrays,
    FleetParams,
    QuadrotorParams,
    QuadrotorState,
    crazyflie,
    quadrotor_1p5kg,
    rigid_body_rk4_kernel,
    saturate_wrench_kernel,
)
from fleetsync.following.reference import chain_rule, chain_rule_kernel
from fleetsync.following.tracking import (
    FleetScratch,
    TrackingLog,
    fleet_step_kernel,
    simulate_tracking,
)

__all__ = [
    "STATE_SIZE",
    "ControlOutput",
    "DisturbanceArrays",
    "FleetArrays",
    "FleetParams",
    "FleetScratch",
    "GeometricGains",
    "InputDisturbance",
    "QuadrotorParams",
    "QuadrotorState",
    "TrackingLog",
    "attitude_error",
    "chain_rule",
    "chain_rule_kernel",
    "constant_disturbance",
    "crazyflie",
    "disturbance_kernel",
    "flat_attitude_kernel",
    "fleet_step_kernel",
    "geometric_control",
    "geometric_control_kernel",
    "hat",
    "no_disturbance",
    "pack_gains",
    "path_following_error",
    "quadrotor_1p5kg",
    "random_disturbance",
    "rigid_body_rk4_kernel",
    "saturate_wrench_kernel",
    "simulate_tracking",
    "sinusoidal_disturbance",
    "vee",
]
