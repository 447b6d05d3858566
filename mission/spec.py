"""The mission file: pydantic v2 models of a fleetsync mission, SI units throughout.

A mission names the vehicles and their limits, the clearance E, the arrival schedule, the
geofence and obstacles, optional given paths, and the settings of every stage (planner,
coordination, network, following, simulation). Every model forbids unknown keys, so a typo
is an error rather than a silently ignored setting.

The cross-field rules of the paper are checked here too:

- (1a)-(1b): ``0 <= v_min < v_d,min <= v_d,max < v_max`` and ``a_d,max < a_max`` per vehicle,
  except that ``v_min = v_d,min = 0`` is allowed: the lower speed bound is then vacuous and
  the vehicle may hover (start or end at rest, or hold still when its start is its goal);
- a zero boundary velocity (at rest) needs that vacuous lower bound, ``v_d,min = 0``;
- (3): starts (and goals) at least E apart, since a plan cannot separate them; when the
  planner plans the paths, at least E (1 + planner.margin) apart, the clearance it plans with
  (a certificate cannot prove a distance of exactly E through rounded arithmetic);
- the geofence contains every start, goal and given path.

Errors raised by these checks are :class:`MissionFieldError` carrying the field path
(``vehicles[3].limits.v_max``), which :mod:`fleetsync.mission.loader` turns into one clear message.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator, Mapping, Sequence
from typing import TYPE_CHECKING, Annotated, Literal, NamedTuple

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, field_validator, model_validator
from pydantic_core import PydanticCustomError

from fleetsync.geometry import obstacles as geometry_obstacles
from fleetsync.mission.numbers import shown_below

if TYPE_CHECKING:
    from fleetsync.coordination.networks import NetworkModel

__all__ = [
    "AllToAllNetwork",
    "Arrival",
    "BezierPath",
    "BoxObstacle",
    "CapsuleObstacle",
    "CirclePath",
    "Coordination",
    "CylinderObstacle",
    "Disturbance",
    "Disturbances",
    "FinalTime",
    "Following",
    "Geofence",
    "IdealModel",
    "InitialOffset",
    "Limits",
    "LossyNetwork",
    "Mission",
    "MissionFieldError",
    "Network",
    "OffsetStep",
    "PlannerSettings",
    "PlanningLimits",
    "QuadrotorModel",
    "RangeNetwork",
    "ScheduleInterval",
    "ScheduleNetwork",
    "Simulation",
    "SphereObstacle",
    "Vehicle",
]


def _not_boolean(value: object) -> object:
    """Refuse a YAML boolean where a number is needed.

    pydantic's lax mode takes ``true`` for 1 and ``false`` for 0, so ``clearance: true``
    would be a clearance of 1 m; every number of the schema is a :data:`Number` or an
    :data:`Integer`, which refuse booleans with this error (``number_not_boolean``).

    Raises
    ------
    pydantic_core.PydanticCustomError
        ``value`` is a boolean.
    """
    if isinstance(value, bool):
        raise PydanticCustomError(
            "number_not_boolean",
            "a number is needed, not a boolean ({shown})",
            {"shown": "true" if value else "false"},
        )
    return value


#: A float of the mission file: an int or a float, never a boolean.
Number = Annotated[float, BeforeValidator(_not_boolean)]
#: An int of the mission file, never a boolean.
Integer = Annotated[int, BeforeValidator(_not_boolean)]
Vec3 = Annotated[list[Number], Field(min_length=3, max_length=3)]
PositiveFloat = Annotated[Number, Field(gt=0)]
NonNegativeFloat = Annotated[Number, Field(ge=0)]
NonNegativeInt = Annotated[Integer, Field(ge=0, le=2**63 - 1)]  # a seed


class MissionFieldError(ValueError):
    """A mission rule broken at a field path such as ``vehicles[3].limits.v_max``."""

    def __init__(self, path: str, message: str) -> None:
        super().__init__(f"{path}: {message}")
        self.path = path
        self.message = message


class MissionFieldErrors(ValueError):
    """Several mission rules broken at once (:attr:`errors`, each a :class:`MissionFieldError`)."""

    def __init__(self, errors: list[MissionFieldError]) -> None:
        super().__init__("; ".join(str(e) for e in errors))
        self.errors = errors


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


# --------------------------------------------------------------------------- vehicles
class Limits(_Model):
    """Physical limits of a vehicle, the right-hand sides of (1a)-(1b) and (6)-(7).

    The defaults are a 1.5 kg-class vehicle's; a vehicle with the ``crazyflie`` preset gets
    :data:`CRAZYFLIE_LIMITS` for every key its mission does not give.
    """

    v_min: NonNegativeFloat = Field(
        0.0, description="Minimum speed v_min the vehicle can fly, m/s."
    )
    v_max: PositiveFloat = Field(14.0, description="Maximum speed v_max, m/s.")
    a_max: PositiveFloat = Field(10.0, description="Maximum acceleration a_max, m/s^2.")


class PlanningLimits(_Model):
    """Desired (planning) limits v_d,min, v_d,max, a_d,max of (1a)-(1b).

    They must lie strictly inside the physical limits, so that the coordination law has room
    to speed vehicles up and slow them down ((6)-(7)); the one exception is a vehicle that
    may hover, ``v_d,min = v_min = 0`` (the lower speed bound of (1a) is then vacuous). A
    ``crazyflie`` vehicle gets :data:`CRAZYFLIE_PLANNING_LIMITS` for the keys not given.
    """

    v_min: NonNegativeFloat = Field(0.5, description="Desired minimum speed v_d,min, m/s.")
    v_max: PositiveFloat = Field(10.0, description="Desired maximum speed v_d,max, m/s.")
    a_max: PositiveFloat = Field(5.0, description="Desired maximum acceleration a_d,max, m/s^2.")


class IdealModel(_Model):
    """A point that is exactly where its reference is (x = x_d, so x_PF = 0)."""

    type: Literal["ideal"] = "ideal"


class QuadrotorModel(_Model):
    """A rigid-body quadrotor on SE(3); a preset with optional overrides."""

    type: Literal["quadrotor"] = "quadrotor"
    preset: Literal["1.5kg", "crazyflie"] = Field(
        "1.5kg", description="Parameter set: a 1.5 kg-class vehicle, or a Crazyflie-class one."
    )
    mass_kg: PositiveFloat | None = Field(None, description="Mass override, kg.")
    inertia_kg_m2: Vec3 | None = Field(None, description="Principal inertia override, kg m^2.")
    arm_length_m: PositiveFloat | None = Field(None, description="Rotor arm length override, m.")
    rotor_thrust_max_n: PositiveFloat | None = Field(
        None, description="Maximum thrust of one rotor override, N."
    )
    yaw_moment_coefficient_m: PositiveFloat | None = Field(
        None, description="Rotor drag-moment to thrust ratio override, m."
    )


VehicleModel = Annotated[IdealModel | QuadrotorModel, Field(discriminator="type")]

#: Physical limits of a Crazyflie 2.x-class vehicle (following.quadrotor.crazyflie: 27 g,
#: four rotors of 0.15 N, thrust-to-weight 0.6 N / 0.265 N = 2.3). Full thrust gives
#: 0.6 / 0.027 = 22 m/s^2 along the body axis; straight up that leaves 22 - 9.81 = 12 m/s^2,
#: the least over all directions, hence a_max = 12 m/s^2 (examples/orbit2.yaml flies these).
#: 3 m/s is an indoor speed at which its position estimate and the controller still track.
CRAZYFLIE_LIMITS = {"v_min": 0.0, "v_max": 3.0, "a_max": 12.0}
#: Desired limits of a Crazyflie: half the physical speed, and a_d,max = 5 m/s^2, which needs
#: (9.81 + 5) * 0.027 = 0.40 N climbing, two thirds of the thrust, the rest left to the
#: coordination law and the attitude control.
CRAZYFLIE_PLANNING_LIMITS = {"v_min": 0.2, "v_max": 1.5, "a_max": 5.0}


def _preset(model: object) -> str | None:
    """The quadrotor preset of a vehicle's (raw or parsed) model, if any."""
    if isinstance(model, QuadrotorModel):
        return model.preset
    if isinstance(model, dict) and model.get("type", "quadrotor") == "quadrotor":
        preset = model.get("preset", "1.5kg")
        return preset if isinstance(preset, str) else None
    return None


def _with_preset_limits(data: object) -> object:
    """Fill a crazyflie vehicle's limits and planning limits with the preset's defaults.

    Keys the mission gives (on the vehicle or in vehicle_defaults, merged before) win.
    """
    if not isinstance(data, dict) or _preset(data.get("model")) != "crazyflie":
        return data
    out = dict(data)
    for key, preset in (
        ("limits", CRAZYFLIE_LIMITS),
        ("planning_limits", CRAZYFLIE_PLANNING_LIMITS),
    ):
        own = out.get(key, {})
        if isinstance(own, dict):
            out[key] = {**preset, **own}
    return out


def _hover_ends(data: object) -> object:
    """An end at rest is a hover: zero acceleration there too, unless the file gives one.

    A path that reaches its goal at rest but still accelerating cannot stay there: the
    reference's acceleration (and the vehicle's attitude) would have to jump at arrival, as
    they would at a start at rest with a free acceleration, and the geometric controller's
    answer to that jump saturates the rotors. ``goal_acceleration: null`` keeps it free.
    """
    if not isinstance(data, dict):
        return data
    out = dict(data)
    for end in ("start", "goal"):
        velocity = out.get(f"{end}_velocity")
        at_rest = (
            isinstance(velocity, list | tuple)
            and len(velocity) == 3
            and all(isinstance(c, int | float) and c == 0 for c in velocity)
        )
        if at_rest and f"{end}_acceleration" not in out:
            out[f"{end}_acceleration"] = [0.0, 0.0, 0.0]
    return out


class Vehicle(_Model):
    """One vehicle: its name, where it starts and ends, and its limits."""

    name: str = Field(min_length=1, max_length=64, description="Unique vehicle name.")
    start: Vec3 = Field(description="Start position x_i(0), m (z up).")
    goal: Vec3 = Field(description="Goal position x_i(t_i*), m.")
    start_velocity: Vec3 | None = Field(None, description="Boundary velocity at the start, m/s.")
    goal_velocity: Vec3 | None = Field(None, description="Boundary velocity at the goal, m/s.")
    start_acceleration: Vec3 | None = Field(
        None,
        description="Boundary acceleration at the start, m/s^2; [0, 0, 0] by default where the "
        "start velocity is [0, 0, 0] (a hover), free (null) otherwise.",
    )
    goal_acceleration: Vec3 | None = Field(
        None,
        description="Boundary acceleration at the goal, m/s^2; [0, 0, 0] by default where the "
        "goal velocity is [0, 0, 0] (a hover), free (null) otherwise.",
    )
    limits: Limits = Field(default_factory=Limits, description="Physical limits.")
    planning_limits: PlanningLimits = Field(
        default_factory=PlanningLimits, description="Desired limits for planning."
    )
    model: VehicleModel = Field(default_factory=QuadrotorModel, description="Vehicle model.")

    @model_validator(mode="before")
    @classmethod
    def _preset_limits(cls, data: object) -> object:
        return _hover_ends(_with_preset_limits(data))

    @property
    def may_hover(self) -> bool:
        """True when the lower speed bound of (1a) is vacuous: v_min = v_d,min = 0."""
        return self.limits.v_min == 0.0 and self.planning_limits.v_min == 0.0


# --------------------------------------------------------------------------- geometry
class Geofence(_Model):
    """An axis-aligned box every position of the mission must stay inside, m.

    An axis with min == max pins every vehicle to that coordinate: ``min: [-25, -25, 10],
    max: [25, 25, 10]`` is a planar mission at 10 m ("constant equal height", Section V).
    """

    min: Vec3 = Field(description="Lower corner, m.")
    max: Vec3 = Field(
        description="Upper corner, m; equal to min on an axis to pin that coordinate."
    )

    @model_validator(mode="after")
    def _ordered(self) -> Geofence:
        for axis, (lo, hi) in enumerate(zip(self.min, self.max, strict=True)):
            if not lo <= hi:
                raise MissionFieldError(f"max[{axis}]", f"must not be below min[{axis}] = {lo}")
        return self


class _ObstacleModel(_Model):
    """An obstacle of the mission file: its keys are the plain form of its
    :mod:`fleetsync.geometry.obstacles` shape (the same form scene.json carries)."""

    def geometry(self) -> geometry_obstacles.Obstacle:
        """The obstacle as its geometry shape (``geometry.obstacles.from_scene``)."""
        return geometry_obstacles.from_scene(self.model_dump(mode="json"))


class SphereObstacle(_ObstacleModel):
    type: Literal["sphere"] = "sphere"
    center: Vec3 = Field(description="Centre, m.")
    radius: PositiveFloat = Field(description="Radius, m.")


class BoxObstacle(_ObstacleModel):
    type: Literal["box"] = "box"
    center: Vec3 = Field(description="Centre, m.")
    size: Annotated[list[PositiveFloat], Field(min_length=3, max_length=3)] = Field(
        description="Edge lengths along x, y, z, m."
    )


class CylinderObstacle(_ObstacleModel):
    type: Literal["cylinder"] = "cylinder"
    center: Vec3 = Field(description="Centre, m (the axis is vertical).")
    radius: PositiveFloat = Field(description="Radius, m.")
    height: PositiveFloat = Field(description="Height, m.")


class CapsuleObstacle(_ObstacleModel):
    """A segment grown by a radius: a lying pole, a tilted beam."""

    type: Literal["capsule"] = "capsule"
    a: Vec3 = Field(description="One end of the segment, m.")
    b: Vec3 = Field(description="The other end, m (not a).")
    radius: PositiveFloat = Field(description="Radius, m.")

    @model_validator(mode="after")
    def _two_ends(self) -> CapsuleObstacle:
        if list(self.a) == list(self.b):
            raise MissionFieldError("b", "must differ from a (a ball is a sphere)")
        return self


Obstacle = Annotated[
    SphereObstacle | BoxObstacle | CylinderObstacle | CapsuleObstacle,
    Field(discriminator="type"),
]


# --------------------------------------------------------------------------- paths
class CirclePath(_Model):
    """A given circular path at constant speed (the flight test of Fig. 10)."""

    type: Literal["circle"] = "circle"
    center: Vec3 = Field(description="Centre of the circle, m (horizontal circle).")
    radius: PositiveFloat = Field(description="Radius, m.")
    speed: PositiveFloat = Field(description="Speed along the circle, m/s.")
    phase_deg: Number = Field(0.0, description="Phase at t = 0, degrees, counter-clockwise.")
    duration: PositiveFloat = Field(description="Duration of the path, s.")


class BezierPath(_Model):
    """A given Bezier curve x(t) = sum_k P_k b_{k,N}(t / duration)."""

    type: Literal["bezier"] = "bezier"
    control_points: Annotated[list[Vec3], Field(min_length=2)] = Field(
        description="Control points P_0..P_N, m."
    )
    duration: PositiveFloat = Field(description="Duration of the curve, s.")


GivenPath = Annotated[CirclePath | BezierPath, Field(discriminator="type")]


# --------------------------------------------------------------------------- stages
class Arrival(_Model):
    """Arrival schedule: simultaneous (2), or per-vehicle offsets t_i* = t* + offset_i."""

    type: Literal["simultaneous", "offsets"] = "simultaneous"
    offsets: dict[str, Number] = Field(
        default_factory=dict, description="Arrival offset per vehicle name, s (type offsets)."
    )


class FinalTime(_Model):
    """The shared final time t*: fixed, or free within bounds."""

    type: Literal["fixed", "free"] = "free"
    value: PositiveFloat | None = Field(None, description="t* for type fixed, s.")
    min: PositiveFloat = Field(0.5, description="Lower bound of a free t*, s.")
    max: PositiveFloat = Field(600.0, description="Upper bound of a free t*, s.")


class PlannerSettings(_Model):
    """Settings of Problem 1."""

    degree: Annotated[Integer, Field(ge=3, le=20)] = Field(8, description="Bezier degree N.")
    objective: Literal["energy", "time", "weighted"] = Field(
        "weighted", description="energy: int ||x''||^2; time: t*; weighted: both."
    )
    time_weight: NonNegativeFloat = Field(
        10.0, description="Weight of t* against the energy in the weighted objective."
    )
    final_time: FinalTime = Field(default_factory=FinalTime)
    obstacle_clearance: NonNegativeFloat = Field(
        0.5, description="Distance kept from obstacles, m."
    )
    clearance_margin: Annotated[
        Literal["auto"] | NonNegativeFloat, BeforeValidator(_not_boolean)
    ] = Field(
        0.0,
        description="Added to E for planning, m, so that the separation lost to timing and "
        "following errors (Remark 6) still leaves E; 'auto' takes it from the certificate and "
        "replans until the guaranteed separation of the flown plan is at least E.",
    )
    margin: Annotated[Number, Field(ge=0.0, le=0.1)] = Field(
        1e-3,
        description="Relative margin the planner keeps on every limit (E (1 + margin), "
        "v_d,max (1 - margin), ...) so that the certificate proves the plan.",
    )
    max_iterations: Annotated[Integer, Field(ge=1, le=100_000)] = Field(
        1000, description="IPOPT iteration limit per lazy round."
    )
    max_wall_time_s: PositiveFloat = Field(600.0, description="IPOPT wall-time limit per round, s.")


class OffsetStep(_Model):
    """From time ``t`` on, the desired offsets gamma_i - gamma_j = d_i - d_j, s."""

    t: NonNegativeFloat = Field(description="Start of this step, s.")
    offsets: dict[str, Number] = Field(description="Desired offset d_i per vehicle name, s.")


class Coordination(_Model):
    """Gains and initial state of the coordination law (20)."""

    a: PositiveFloat = Field(1.5, description="Consensus gain a, 1/s^2.")
    b: PositiveFloat = Field(3.6, description="Speed-tracking gain b, 1/s.")
    delta: PositiveFloat = Field(3.0, description="delta in alpha_i, m/s.")
    gains: Literal["given", "auto"] = Field(
        "given",
        description="given: fly a, b, delta as written. auto: `run`, `certify`, `simulate` (and "
        "`plan` under clearance_margin: auto) first search a, b, delta for the largest guaranteed separation (or admissible error "
        "(21)), as `certify --tune` does, starting from the gains written, and then certify "
        "and fly the tuned gains; the run folder keeps tuned.yaml and mission_tuned.yaml.",
    )
    use_alpha: bool = Field(True, description="Use the path-following term alpha of (20).")
    initial_gamma: dict[str, Number] = Field(
        default_factory=dict, description="gamma_i(0) per vehicle name, s (default 0)."
    )
    initial_gamma_dot: dict[str, Number] = Field(
        default_factory=dict, description="gamma_dot_i(0) per vehicle name (default 1)."
    )
    offsets: list[OffsetStep] = Field(
        default_factory=list, description="Desired offsets over time (piecewise constant)."
    )
    leader: list[str] = Field(
        default_factory=list,
        description="Vehicles linked to a virtual leader gamma_0(t) = t (absolute time).",
    )


#: The range of a ``range`` network when the file gives none, m (Section V-B's 20 m).
DEFAULT_RANGE_M = 20.0


class _NetworkBase(_Model):
    """What every network type of the mission file shares, and what the stages ask it.

    Each network type is one member of the :data:`Network` union, chosen by ``type``, with
    the keys of its own (``range_m`` only on ``range``, ...) and these common ones. The
    stages never switch on the type's name: they ask the model.

    - :meth:`to_model`: the :mod:`fleetsync.coordination.networks` model that the
      certificate and the simulation use (wrapped in ``Delayed`` when ``delay_s > 0``);
    - :attr:`random`: its links are drawn at random from ``seed`` (a sweep varies it);
    - :attr:`needs_positions`: its links depend on where the vehicles are, so the flown
      network differs from the planned one (certify adds the flown-family row);
    - :attr:`period_s`: the period of a periodic network, certified over one period;
    - :meth:`description` and :meth:`problems`: the one-line summary, the cross-field rules.
    """

    type: str
    directed: bool = Field(
        False, description="Directed links (outside the paper's guarantee, Assumption 2)."
    )
    delay_s: NonNegativeFloat = Field(
        0.0, description="Communication delay, s (outside the paper's guarantee)."
    )
    qos_window_s: PositiveFloat = Field(1.0, description="QoS window T of (17), s.")

    @property
    def random(self) -> bool:
        """True when the links are drawn at random (from the network's ``seed``)."""
        return False

    @property
    def needs_positions(self) -> bool:
        """True when the links depend on the vehicles' positions (a range network)."""
        return False

    @property
    def period_s(self) -> float | None:
        """The period of a network that repeats (s), certified over one period; else None."""
        return None

    @property
    def flown_range_m(self) -> float:
        """The range R (m) that certify's flown-family row links the flown positions with.

        A range network's ``range_m``. The row is also computed, as information (it covers
        nothing flown), for a delayed network whose links do not depend on positions; it
        then uses :data:`DEFAULT_RANGE_M`, the value every network type carried before the
        types had their own keys, so its certificate is unchanged.
        """
        return DEFAULT_RANGE_M

    def description(self) -> str:
        """The network in a few words, without the common settings (``validate``'s line)."""
        raise NotImplementedError

    def links(self, names: Sequence[str], horizon_s: float) -> NetworkModel:
        """The coordination model of the links, without the delay.

        Parameters
        ----------
        names : sequence of str
            The vehicles' names, in the order of the mission (index i is vehicle i).
        horizon_s : float
            The time the model must cover, s (a periodic schedule is repeated up to it).
        """
        raise NotImplementedError

    def to_model(self, names: Sequence[str], horizon_s: float) -> NetworkModel:
        """The network as a :mod:`fleetsync.coordination.networks` model.

        Parameters
        ----------
        names : sequence of str
            The vehicles' names, in the order of the mission.
        horizon_s : float
            The time the model must cover, s.

        Returns
        -------
        NetworkModel
            :meth:`links`, wrapped in ``Delayed`` when ``delay_s > 0``.
        """
        from fleetsync.coordination.networks import Delayed

        model = self.links(names, horizon_s)
        return Delayed(model, self.delay_s) if self.delay_s > 0 else model

    def problems(self, names: Sequence[str]) -> Iterator[MissionFieldError]:
        """The cross-field rules this network breaks, at paths below ``network``.

        Parameters
        ----------
        names : sequence of str
            The vehicles' names (a schedule's links name them).
        """
        return iter(())

    def as_type(self, network_type: str) -> Network:
        """This network as another type (an ablation: ``simulate_mission(network_type=...)``).

        The common keys, and those of this network that the other type has too, are kept;
        the other type's own keys take their defaults.

        Parameters
        ----------
        network_type : str
            The other type's tag (``all_to_all``, ``range``, ``lossy``, ``schedule``).
        """
        member = _NETWORK_TYPES.get(network_type)
        if member is None:
            raise ValueError(f"no network type {network_type!r}; types are {list(_NETWORK_TYPES)}")
        kept = {k: v for k, v in self.model_dump().items() if k in member.model_fields}
        return member.model_validate({**kept, "type": network_type})


class AllToAllNetwork(_NetworkBase):
    """Every vehicle hears every other at all times (Section V-A)."""

    type: Literal["all_to_all"] = "all_to_all"

    def description(self) -> str:
        """``all-to-all``."""
        return "all-to-all"

    def links(self, names: Sequence[str], horizon_s: float) -> NetworkModel:
        """``AllToAll()``."""
        from fleetsync.coordination.networks import AllToAll

        return AllToAll()


class RangeNetwork(_NetworkBase):
    """A link between two vehicles iff they are at most ``range_m`` apart (Section V-B)."""

    type: Literal["range"] = "range"
    range_m: PositiveFloat = Field(DEFAULT_RANGE_M, description="Link range R, m.")

    @property
    def needs_positions(self) -> bool:
        """True: the links are those of the flown positions."""
        return True

    @property
    def flown_range_m(self) -> float:
        """``range_m``."""
        return float(self.range_m)

    def description(self) -> str:
        """``range-limited, R = 20 m``."""
        return f"range-limited, R = {self.range_m:g} m"

    def links(self, names: Sequence[str], horizon_s: float) -> NetworkModel:
        """``RangeLimited(range_m)``."""
        from fleetsync.coordination.networks import RangeLimited

        return RangeLimited(self.range_m)


class LossScenario(_Model):
    """How a lossy network's certificate covers the loss realisation a flight draws.

    The simulation flies the realisation of ``network.seed``; a real flight draws its own.
    N = ceil(ln(1 - confidence) / ln(1 - epsilon)) independent realisations are each
    certified; when every one is, a flight's own realisation is certified, and keeps the
    smallest of their guaranteed separations, with probability at least 1 - epsilon, at
    ``confidence`` (the scenario approach, :mod:`fleetsync.verify.scenario`). When one is
    not, the mission is not certified, and the refusal says how many were.
    """

    epsilon: Annotated[Number, Field(gt=0, lt=1)] = Field(
        0.05, description="Probability that a flight's realisation is not covered (5 %: 59)."
    )
    confidence: Annotated[Number, Field(gt=0, lt=1)] = Field(
        0.95, description="Confidence 1 - beta of that statement over the realisations drawn."
    )


class LossyNetwork(_NetworkBase):
    """All-to-all links, each lost with a probability at every update, seeded."""

    type: Literal["lossy"] = "lossy"
    loss_probability: Annotated[Number, Field(ge=0, le=1)] = Field(
        0.2, description="Probability that a link drops per update."
    )
    update_period_s: PositiveFloat = Field(0.1, description="Update period of the losses, s.")
    seed: NonNegativeInt = Field(0, description="Seed of the link drops.")
    loss_scenario: LossScenario = Field(
        default_factory=LossScenario,
        description="How many independent loss realisations the certificate covers, and "
        "what that states of a flight's own.",
    )

    @property
    def random(self) -> bool:
        """True: the losses are drawn from ``seed``."""
        return True

    def description(self) -> str:
        """``lossy all-to-all, p = 0.2 per 0.1 s update, seed 0``."""
        return (
            f"lossy all-to-all, p = {self.loss_probability:g} per {self.update_period_s:g} s "
            f"update, seed {self.seed}"
        )

    def links(self, names: Sequence[str], horizon_s: float) -> NetworkModel:
        """``Lossy(loss_probability, update_period_s, seed)``, directed losses if ``directed``."""
        from fleetsync.coordination.networks import Lossy

        return Lossy(
            self.loss_probability, self.update_period_s, self.seed, base=None,
            directed=self.directed,
        )  # fmt: skip


class ScheduleInterval(_Model):
    """Links held over [t_start, t_end)."""

    t_start: NonNegativeFloat = Field(description="Start of the interval, s.")
    t_end: PositiveFloat = Field(description="End of the interval, s.")
    edges: list[Annotated[list[str], Field(min_length=2, max_length=2)]] = Field(
        default_factory=list, description="Links as pairs of vehicle names."
    )


class ScheduleNetwork(_NetworkBase):
    """Scripted links: edge lists held over time intervals, optionally repeated."""

    type: Literal["schedule"] = "schedule"
    schedule: list[ScheduleInterval] = Field(
        default_factory=list, description="Intervals of links, in time order."
    )
    periodic: bool = Field(False, description="Repeat the schedule after its last interval.")

    @property
    def period_s(self) -> float | None:
        """The last interval's end when ``periodic`` (the schedule repeats), else None."""
        return self.schedule[-1].t_end if self.periodic and self.schedule else None

    def description(self) -> str:
        """``scripted schedule of 2 interval(s), periodic``."""
        text = f"scripted schedule of {len(self.schedule)} interval(s)"
        return text + ", periodic" if self.periodic else text

    def links(self, names: Sequence[str], horizon_s: float) -> NetworkModel:
        """``Scheduled``: each interval's links over [t_start, t_end), no links in the gaps.

        After the last interval its links are held, or, with ``periodic``, the schedule
        repeats up to ``horizon_s``.
        """
        from fleetsync.coordination.networks import Scheduled

        idx = {name: i for i, name in enumerate(names)}
        intervals = [
            (iv.t_start, iv.t_end, [(idx[a], idx[b]) for a, b in iv.edges]) for iv in self.schedule
        ]
        if self.periodic:
            period = intervals[-1][1]
            repeated = []
            k = 0
            while k * period < horizon_s:
                repeated += [(t0 + k * period, t1 + k * period, e) for t0, t1, e in intervals]
                k += 1
            intervals = repeated
        times: list[float] = [0.0]
        edges: list[list[tuple[int, int]]] = []
        for t0, t1, e in intervals:
            if t0 > times[-1] + 1e-12:  # a gap: no links
                edges.append([])
                times.append(t0)
            edges.append(e)
            times.append(t1)
        return Scheduled(np.array(times), edges, len(names), directed=self.directed)

    def problems(self, names: Sequence[str]) -> Iterator[MissionFieldError]:
        """At least one interval; intervals in order, not overlapping; links between two
        distinct vehicles of the mission."""
        if not self.schedule:
            yield MissionFieldError(
                "network.schedule", "a schedule network needs at least one interval"
            )
        for k, interval in enumerate(self.schedule):
            p = f"network.schedule[{k}]"
            if not interval.t_start < interval.t_end:
                yield MissionFieldError(f"{p}.t_end", f"must exceed t_start = {interval.t_start}")
            if k and interval.t_start < self.schedule[k - 1].t_end - 1e-12:
                yield MissionFieldError(f"{p}.t_start", "intervals must not overlap")
            for e, (u, w) in enumerate(interval.edges):
                for side, name in enumerate((u, w)):
                    if name not in names:
                        yield MissionFieldError(
                            f"{p}.edges[{e}][{side}]", _unknown_vehicle(name, list(names))
                        )
                if u == w:
                    yield MissionFieldError(f"{p}.edges[{e}]", f"a link from '{u}' to itself")


_NetworkMember = AllToAllNetwork | RangeNetwork | LossyNetwork | ScheduleNetwork

_NETWORK_TYPES: dict[str, type[_NetworkMember]] = {
    "all_to_all": AllToAllNetwork,
    "range": RangeNetwork,
    "lossy": LossyNetwork,
    "schedule": ScheduleNetwork,
}

#: The communication network and the QoS window T of (17): one member per ``type``
#: (``all_to_all`` when the file gives none), each with its own keys.
Network = Annotated[_NetworkMember, Field(discriminator="type")]


def _network_type_default(data: object) -> object:
    """A network section without ``type`` is ``all_to_all``, as before the types had keys."""
    if isinstance(data, dict) and "type" not in data:
        return {"type": "all_to_all", **data}
    return data


class Disturbance(_Model):
    """A bounded input disturbance."""

    kind: Literal["none", "constant", "sinusoid", "random"] = "none"
    bound: NonNegativeFloat = Field(0.0, description="Amplitude bound (N or N m).")
    frequency_hz: PositiveFloat = Field(1.0, description="Frequency of a sinusoid or random hold.")


class Disturbances(_Model):
    thrust: Disturbance = Field(default_factory=Disturbance, description="On total thrust, N.")
    moment: Disturbance = Field(default_factory=Disturbance, description="On body moments, N m.")
    seed: NonNegativeInt = Field(0, description="Seed of random disturbances.")


class InitialOffset(_Model):
    """Initial deviation of a vehicle from its reference."""

    position: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0], description="m.")
    velocity: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0], description="m/s.")
    attitude_deg: Vec3 = Field(
        default_factory=lambda: [0.0, 0.0, 0.0], description="Roll, pitch, yaw offset, degrees."
    )


class GeometricGains(_Model):
    """Gains of the geometric controller (Lee, Leok, McClamroch)."""

    k_x: PositiveFloat | None = Field(None, description="Position gain, N/m (default by preset).")
    k_v: PositiveFloat | None = Field(None, description="Velocity gain, N s/m.")
    k_R: PositiveFloat | None = Field(None, description="Attitude gain, N m.")
    k_omega: PositiveFloat | None = Field(None, description="Angular-rate gain, N m s.")


_Bound = Annotated[Number, Field(ge=0, allow_inf_nan=False)]


class TrackingScenario(_Model):
    """rho with a stated probability: the largest position error of independent flights.

    Where no bound is declared and the follower is not ideal, rho is the largest fleet
    position error over N independent flights of the mission's disturbance model (each
    with its own seeds for what is random), N = ceil(ln(1 - confidence) / ln(1 - epsilon)):
    the next flight exceeds it with probability at most ``epsilon``, at ``confidence``
    (:mod:`fleetsync.verify.scenario`). A model with nothing random is flown once: each of
    its flights is that one.
    """

    epsilon: Annotated[Number, Field(gt=0, lt=1)] = Field(
        0.01, description="Probability that a flight exceeds rho (1 % needs 299 flights)."
    )
    confidence: Annotated[Number, Field(gt=0, lt=1)] = Field(
        0.95, description="Confidence 1 - beta of that statement over the flights drawn."
    )


class Following(_Model):
    """How the vehicles follow their references."""

    type: Literal["ideal", "se3"] = "ideal"
    gains: GeometricGains = Field(default_factory=GeometricGains)
    disturbances: Disturbances = Field(default_factory=Disturbances)
    initial_offsets: dict[str, InitialOffset] = Field(
        default_factory=dict, description="Initial offsets per vehicle name."
    )
    tracking_bound_m: Annotated[
        _Bound | dict[str, _Bound] | None, BeforeValidator(_not_boolean)
    ] = Field(
        None,
        description=(
            "Declared path-following bound rho of (14), m: a number bounds the fleet's "
            "||x_PF(t)|| (as --rho does); a mapping gives each vehicle's ||e_x,i(t)|| bound "
            "(every vehicle named), combined as sqrt(sum rho_i^2). certify uses it when --rho "
            "is not given."
        ),
    )
    tracking_scenario: TrackingScenario = Field(
        default_factory=TrackingScenario,
        description=(
            "Without a declared bound (and not ideal): rho from independent flights, with a "
            "stated probability."
        ),
    )


class Simulation(_Model):
    """Fixed-step simulation settings."""

    step_s: PositiveFloat | None = Field(
        None, description="Integration step, s (default 0.01 ideal, 0.001 se3)."
    )
    duration_s: PositiveFloat | None = Field(
        None, description="Simulated time, s (default: the longest path plus 2 s)."
    )
    log_rate_hz: PositiveFloat = Field(100.0, description="Logging rate, Hz.")


class VehicleDefaults(_Model):
    """Settings shared by every vehicle unless a vehicle overrides them."""

    limits: dict[str, object] = Field(default_factory=dict)
    planning_limits: dict[str, object] = Field(default_factory=dict)
    model: dict[str, object] | None = None
    start_velocity: Vec3 | None = None
    goal_velocity: Vec3 | None = None
    start_acceleration: Vec3 | None = None
    goal_acceleration: Vec3 | None = None


# --------------------------------------------------------------------------- mission
_KNOWN_STEP_LIMIT = 1_000_000

#: The longest simulation, s of mission time, that a mission gets without asking: a longer
#: one needs ``simulation.duration_s`` (a fixed t* of 20000 s is more often milliseconds
#: typed as seconds than a 5.5-hour mission).
IMPLICIT_DURATION_CAP_S = 3600.0


class SimulatedDuration(NamedTuple):
    """How long a mission's simulation flies, before planning (:attr:`Mission.simulated_duration`).

    Attributes
    ----------
    seconds : float
        The simulated time, s, or an upper bound of it when not ``exact``.
    exact : bool
        False for a free final time, whose plan decides the time (up to ``seconds``).
    source : str
        The field it comes from (``planner.final_time.value``, ``simulation.duration_s``, ...).
    """

    seconds: float
    exact: bool
    source: str


def _merge_defaults(data: object) -> object:
    if not isinstance(data, dict) or "vehicle_defaults" not in data:
        return data
    defaults = data["vehicle_defaults"]
    vehicles = data.get("vehicles")
    if not isinstance(defaults, dict) or not isinstance(vehicles, list):
        return data  # the field validators report the wrong type
    merged = []
    for vehicle in vehicles:
        if not isinstance(vehicle, dict):
            merged.append(vehicle)
            continue
        out = dict(vehicle)
        for key, value in defaults.items():
            if key in ("limits", "planning_limits") and isinstance(value, dict):
                own = out.get(key, {})
                out[key] = {**value, **own} if isinstance(own, dict) else own
            elif key == "model" and isinstance(value, dict):
                own = out.get(key)
                out[key] = {**value, **own} if isinstance(own, dict) else (own or dict(value))
            elif key not in out:
                out[key] = value
        merged.append(out)
    return {**data, "vehicles": merged}


class Mission(_Model):
    """A whole mission, as read from YAML."""

    name: str = Field("mission", min_length=1, max_length=128, description="Mission name.")
    description: str = Field("", description="Free text.")
    seed: NonNegativeInt = Field(
        0, description="Master seed (used where a stage has none of its own)."
    )
    vehicle_defaults: VehicleDefaults = Field(
        default_factory=VehicleDefaults, description="Settings shared by all vehicles."
    )
    vehicles: list[Vehicle] = Field(description="The fleet, at least 2 vehicles.")
    clearance: PositiveFloat = Field(1.0, description="Clearance E of (3), m.")
    arrival: Arrival = Field(default_factory=Arrival)
    geofence: Geofence | None = Field(None, description="Box the mission must stay inside.")
    obstacles: list[Obstacle] = Field(default_factory=list, description="Static obstacles.")
    paths: dict[str, GivenPath] = Field(
        default_factory=dict,
        description="Given paths per vehicle name; a mission gives all paths or none.",
    )
    planner: PlannerSettings = Field(default_factory=PlannerSettings)
    coordination: Coordination = Field(default_factory=Coordination)
    network: Network = Field(default_factory=AllToAllNetwork)
    following: Following = Field(default_factory=Following)
    simulation: Simulation = Field(default_factory=Simulation)

    @model_validator(mode="before")
    @classmethod
    def _apply_defaults(cls, data: object) -> object:
        return _merge_defaults(data)

    @field_validator("network", mode="before")
    @classmethod
    def _network_type(cls, data: object) -> object:
        return _network_type_default(data)

    @model_validator(mode="after")
    def _check(self) -> Mission:
        check_mission(self)
        return self

    @property
    def names(self) -> list[str]:
        return [v.name for v in self.vehicles]

    @property
    def uses_given_paths(self) -> bool:
        return bool(self.paths)

    @property
    def simulation_step_s(self) -> float:
        """The integration step, s: ``simulation.step_s``, or 1 ms for SE(3) following and
        10 ms for ideal following."""
        return self.simulation.step_s or (1e-3 if self.following.type == "se3" else 1e-2)

    @property
    def simulated_duration(self) -> SimulatedDuration:
        """How long the simulation flies, as far as the file tells before planning.

        ``simulation.duration_s`` when given; else the longest path plus 2 s, which the file
        gives for given paths and a fixed final time (t* plus the latest arrival offset),
        and bounds for a free one (``planner.final_time.max``).
        """
        if self.simulation.duration_s is not None:
            return SimulatedDuration(self.simulation.duration_s, True, "simulation.duration_s")
        if self.paths:
            name = max(self.paths, key=lambda n: self.paths[n].duration)
            longest = self.paths[name].duration
            return SimulatedDuration(longest + 2.0, True, f"paths.{name}.duration")
        ft = self.planner.final_time
        if ft.type == "free" or ft.value is None:
            return SimulatedDuration(ft.max + 2.0, False, "planner.final_time.max")
        offsets = self.arrival.offsets if self.arrival.type == "offsets" else {}
        latest = max(ft.value + offsets.get(name, 0.0) for name in self.names)
        return SimulatedDuration(latest + 2.0, True, "planner.final_time.value")


def _distance(p: list[float], q: list[float]) -> float:
    return math.dist(p, q)


def _check_names(
    mission: Mission, mapping: Mapping[str, object], path: str
) -> Iterator[MissionFieldError]:
    known = set(mission.names)
    for key in mapping:
        if key not in known:
            yield MissionFieldError(f"{path}.{key}", _unknown_vehicle(key, mission.names))


def _unknown_vehicle(name: str, names: list[str]) -> str:
    import difflib

    close = difflib.get_close_matches(name, names, n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    return f"unknown vehicle '{name}'{hint}; vehicles are {', '.join(names)}"


def check_mission(m: Mission) -> None:
    """Check the cross-field rules of a mission.

    Raises
    ------
    MissionFieldError
        The one rule broken; :class:`MissionFieldErrors` when several are, each with its own
        field path, so that a user fixes a file in one pass.
    """
    problems = _grouped(list(mission_problems(m)), m.names)
    if len(problems) == 1:
        raise problems[0]
    if problems:
        raise MissionFieldErrors(problems)


_VEHICLE_FIELD = re.compile(r"vehicles\[(\d+)\]\.(.+)")
_GROUP_MIN = 3  # vehicles with the same problem that are reported in one line


def _grouped(problems: list[MissionFieldError], names: list[str]) -> list[MissionFieldError]:
    """The same problem of several vehicles in one line (a setting of vehicle_defaults that
    breaks a rule breaks it for every vehicle: ten Crazyflies gave twenty lines).

    Problems at ``vehicles[i].<field>`` whose messages differ only in the vehicle's name are
    merged when :data:`_GROUP_MIN` or more vehicles share them, at the place of the first.
    """
    groups: dict[tuple[str, str], list[int]] = {}
    keys: list[tuple[str, str] | None] = []
    for problem in problems:
        match = _VEHICLE_FIELD.fullmatch(problem.path)
        if match is None or int(match.group(1)) >= len(names):
            keys.append(None)
            continue
        i = int(match.group(1))
        named = re.compile(rf"(?<![\w]){re.escape(names[i])}(?![\w])")  # the name as a word
        found = (str(match.group(2)), named.sub("\0", problem.message))
        groups.setdefault(found, []).append(i)
        keys.append(found)
    out: list[MissionFieldError] = []
    done: set[tuple[str, str]] = set()
    for problem, key in zip(problems, keys, strict=True):
        if key is None or len(groups[key]) < _GROUP_MIN:
            out.append(problem)
        elif key not in done:
            done.add(key)
            which = groups[key]
            every = len(which) == len(names)
            index = "*" if every else ", ".join(map(str, which))
            who = "every vehicle" if every else "each of " + ", ".join(names[i] for i in which)
            out.append(MissionFieldError(f"vehicles[{index}].{key[0]}", key[1].replace("\0", who)))
    return out


def mission_problems(m: Mission) -> Iterator[MissionFieldError]:
    """Every cross-field rule the mission breaks, in the order of the file's sections."""
    for section in (
        _vehicle_problems,
        _end_problems,
        _arrival_problems,
        _path_problems,
        _coordination_problems,
        _network_problems,
        _following_problems,
        _simulation_problems,
    ):
        yield from section(m)


def _vehicle_problems(m: Mission) -> Iterator[MissionFieldError]:
    """The fleet's size, its names, and each vehicle's limits (1a)-(1b)."""
    if len(m.vehicles) < 2:
        yield MissionFieldError(
            "vehicles", f"a cooperative mission needs at least 2 vehicles, got {len(m.vehicles)}"
        )
    seen: dict[str, int] = {}
    for i, v in enumerate(m.vehicles):
        if v.name in seen:
            yield MissionFieldError(
                f"vehicles[{i}].name",
                f"duplicate vehicle name '{v.name}' (also vehicles[{seen[v.name]}])",
            )
        seen[v.name] = i
    for i, v in enumerate(m.vehicles):
        yield from _limit_problems(f"vehicles[{i}]", v)


def _limit_problems(p: str, v: Vehicle) -> Iterator[MissionFieldError]:
    """The limits of one vehicle (at ``p``) and its boundary velocities."""
    lim, des = v.limits, v.planning_limits
    # (1a): 0 <= v_min < v_d,min <= v_d,max < v_max, or v_min = v_d,min = 0 (hovering);
    # (1b): a_d,max < a_max
    if not (lim.v_min < des.v_min or v.may_hover):
        yield MissionFieldError(
            f"{p}.planning_limits.v_min",
            f"v_d,min = {des.v_min} must exceed the physical v_min = {lim.v_min} (1a), "
            "or both be 0 (a vehicle that may hover)",
        )
    if not des.v_min <= des.v_max:
        yield MissionFieldError(
            f"{p}.planning_limits.v_max",
            f"v_d,max = {des.v_max} must be at least v_d,min = {des.v_min} (1a)",
        )
    if not des.v_max < lim.v_max:
        yield MissionFieldError(
            f"{p}.limits.v_max",
            f"the physical v_max = {lim.v_max} must exceed v_d,max = {des.v_max} (1a)",
        )
    if not des.a_max < lim.a_max:
        yield MissionFieldError(
            f"{p}.limits.a_max",
            f"the physical a_max = {lim.a_max} must exceed a_d,max = {des.a_max} (1b)",
        )
    for field in ("start_velocity", "goal_velocity"):
        vel = getattr(v, field)
        if vel is not None and not any(vel) and not v.may_hover:
            yield MissionFieldError(
                f"{p}.{field}",
                f"{v.name} is at rest there, below v_d,min = {des.v_min} m/s (1a); to start "
                "or end hovering set both limits.v_min and planning_limits.v_min to 0",
            )


def _end_problems(m: Mission) -> Iterator[MissionFieldError]:
    """Starts and goals: apart by the clearance (3), inside the geofence."""
    # the planner keeps E (1 + margin): ends closer than that cannot be planned and certified
    e_ends = m.clearance if m.paths else m.clearance * (1.0 + m.planner.margin)

    for field in ("start", "goal"):
        pts = [getattr(v, field) for v in m.vehicles]
        for i in range(len(pts)):
            for j in range(i):
                d = _distance(pts[i], pts[j])
                if d < e_ends:
                    planned = (
                        ""
                        if m.paths
                        else f" times (1 + planner.margin) = {e_ends:.9g} m, the clearance the "
                        "planner keeps"
                    )
                    apart = shown_below(d, e_ends)
                    yield MissionFieldError(
                        f"vehicles[{i}].{field}",
                        f"{m.vehicles[i].name} and {m.vehicles[j].name} {field} {apart} m apart, "
                        f"closer than the clearance E = {m.clearance} m{planned}",
                    )
                    break  # one message per vehicle: the closest pair is enough

    if m.geofence is not None:
        lo, hi = m.geofence.min, m.geofence.max
        for i, v in enumerate(m.vehicles):
            for field in ("start", "goal"):
                pt = getattr(v, field)
                if any(not lo[k] <= pt[k] <= hi[k] for k in range(3)):
                    yield MissionFieldError(
                        f"vehicles[{i}].{field}",
                        f"{v.name} {field} {pt} is outside the geofence {lo} .. {hi}",
                    )


def _arrival_problems(m: Mission) -> Iterator[MissionFieldError]:
    """The arrival schedule and the planner's final time it needs."""
    if m.arrival.type == "offsets":
        yield from _check_names(m, m.arrival.offsets, "arrival.offsets")
    elif m.arrival.offsets:
        yield MissionFieldError("arrival.offsets", "offsets need arrival.type: offsets")

    ft = m.planner.final_time
    if ft.type == "fixed" and ft.value is None:
        yield MissionFieldError("planner.final_time.value", "a fixed final time needs a value, s")
    if m.arrival.type == "offsets" and not m.paths:
        if ft.type == "free" and any(d != 0 for d in m.arrival.offsets.values()):
            yield MissionFieldError(
                "planner.final_time", "arrival offsets need a fixed final time (type: fixed)"
            )
        for name, d in m.arrival.offsets.items():
            if ft.type == "fixed" and ft.value is not None and ft.value + d <= 0:
                yield MissionFieldError(
                    f"arrival.offsets.{name}",
                    f"{name} would arrive at t* + {d} = {ft.value + d:.6g} s; "
                    "an arrival time must be > 0 s",
                )
    if ft.type == "free" and not ft.min < ft.max:
        yield MissionFieldError("planner.final_time.max", f"must exceed min = {ft.min}")


def _path_problems(m: Mission) -> Iterator[MissionFieldError]:
    """Given paths: one per vehicle, circles inside the geofence."""
    if not m.paths:
        return
    yield from _check_names(m, m.paths, "paths")
    missing = [n for n in m.names if n not in m.paths]
    if missing:
        yield MissionFieldError(
            "paths", f"given paths must cover every vehicle; missing {', '.join(missing)}"
        )
    for name, path in m.paths.items():
        if isinstance(path, CirclePath) and m.geofence is not None:
            lo, hi = m.geofence.min, m.geofence.max
            c, r = path.center, path.radius
            if not (
                lo[0] <= c[0] - r
                and c[0] + r <= hi[0]
                and lo[1] <= c[1] - r
                and c[1] + r <= hi[1]
                and lo[2] <= c[2] <= hi[2]
            ):
                yield MissionFieldError(f"paths.{name}", "the circle leaves the geofence")


def _coordination_problems(m: Mission) -> Iterator[MissionFieldError]:
    """Initial states, offset steps and leaders of the coordination."""
    coord = m.coordination
    yield from _check_names(m, coord.initial_gamma, "coordination.initial_gamma")
    yield from _check_names(m, coord.initial_gamma_dot, "coordination.initial_gamma_dot")
    for k, step in enumerate(coord.offsets):
        yield from _check_names(m, step.offsets, f"coordination.offsets[{k}].offsets")
        if k and step.t <= coord.offsets[k - 1].t:
            yield MissionFieldError(
                f"coordination.offsets[{k}].t", "offset steps must have increasing times"
            )
    names = m.names
    for k, name in enumerate(coord.leader):
        if name not in names:
            yield MissionFieldError(f"coordination.leader[{k}]", _unknown_vehicle(name, names))
        if name in coord.leader[:k]:
            yield MissionFieldError(f"coordination.leader[{k}]", f"'{name}' is listed twice")


def _network_problems(m: Mission) -> Iterator[MissionFieldError]:
    """The network: directed links and the automatic margin, the schedule's intervals."""
    net, names = m.network, m.names
    if net.directed and m.planner.clearance_margin == "auto" and not m.paths:
        yield MissionFieldError(
            "planner.clearance_margin",
            "auto takes the margin from the coordination certificate, and a directed network "
            "(network.directed) has none, being outside the paper's guarantee: give a margin "
            "in metres, or undirected links",
        )
    yield from net.problems(names)


def _following_problems(m: Mission) -> Iterator[MissionFieldError]:
    """Path following: initial offsets, tracking bounds, the models se3 needs."""
    f = m.following
    yield from _check_names(m, f.initial_offsets, "following.initial_offsets")
    if isinstance(f.tracking_bound_m, dict):
        yield from _check_names(m, f.tracking_bound_m, "following.tracking_bound_m")
        missing = [name for name in m.names if name not in f.tracking_bound_m]
        if missing:
            yield MissionFieldError(
                "following.tracking_bound_m",
                f"no bound for {', '.join(map(repr, missing))}: name every vehicle, or give one number "
                "for the fleet",
            )
    if f.type == "se3":
        for i, v in enumerate(m.vehicles):
            if not isinstance(v.model, QuadrotorModel):
                yield MissionFieldError(
                    f"vehicles[{i}].model", "following.type se3 needs a quadrotor model"
                )


def _simulation_problems(m: Mission) -> Iterator[MissionFieldError]:
    """The simulation's length: in steps, against its cap, and the times that must fit in it.

    The rules of :func:`fleetsync.mission.translate.check_time_settings` that the file alone
    decides (the duration is known, or bounded, before planning) are checked here, so that
    ``validate`` and ``plan`` refuse them at once rather than after planning.
    """
    sim = m.simulation
    step_s = m.simulation_step_s
    if sim.duration_s is not None and sim.duration_s / step_s > 50 * _KNOWN_STEP_LIMIT:
        yield MissionFieldError(
            "simulation.duration_s", f"{sim.duration_s} s at a {step_s} s step is too many steps"
        )
    duration = m.simulated_duration
    if sim.duration_s is None and duration.exact and duration.seconds > IMPLICIT_DURATION_CAP_S:
        yield MissionFieldError(
            duration.source,
            f"the simulation would fly {duration.seconds:.6g} s "
            f"({duration.seconds / 3600:.2g} h) of mission time (the longest path plus 2 s), "
            f"more than the {IMPLICIT_DURATION_CAP_S:g} s simulated without asking: give "
            "simulation.duration_s to simulate that long (or check the unit: seconds, not "
            "milliseconds)",
        )
    yield from _time_setting_problems(m, duration, step_s)


def _time_setting_problems(
    m: Mission, duration: SimulatedDuration, step_s: float
) -> Iterator[MissionFieldError]:
    """The QoS window, the step and the delay against the simulated time (an upper bound of
    it before planning: what does not fit in the bound fits in no plan)."""
    mission = (
        f"the {duration.seconds:.3g} s mission"
        if duration.exact
        else f"a mission of at most {duration.seconds:.3g} s ({duration.source} + 2 s)"
    )
    net = m.network
    if net.qos_window_s > duration.seconds:
        yield MissionFieldError(
            "network.qos_window_s",
            f"the QoS window T = {net.qos_window_s:g} s is longer than {mission}",
        )
    if step_s > duration.seconds / 10.0:
        yield MissionFieldError(
            "simulation.step_s", f"a {step_s:g} s step leaves fewer than ten steps in {mission}"
        )
    if net.delay_s >= duration.seconds:
        yield MissionFieldError(
            "network.delay_s", f"a {net.delay_s:g} s delay is not shorter than {mission}"
        )
    if 0.0 < net.delay_s < step_s:
        yield MissionFieldError(
            "network.delay_s",
            f"a {net.delay_s:g} s delay is shorter than one {step_s:g} s step (delays are "
            "held in whole steps); use 0 or at least the step",
        )
