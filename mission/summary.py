"""A short, human-readable summary of a mission (``fleetsync validate``)."""

from __future__ import annotations

from rich.console import Group
from rich.table import Table
from rich.text import Text

from fleetsync.mission.spec import IdealModel, Mission

__all__ = [
    "final_time_note",
    "format_value",
    "mission_summary",
    "network_description",
    "space_description",
    "stages_description",
]


def format_value(value: object, unit: str = "", none: str = "-", digits: int = 4) -> str:
    """One value for a table: None as ``none``, booleans as yes/no, floats to ``digits``."""
    if value is None:
        return none
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}g}{unit}"
    if isinstance(value, list | tuple):
        return ", ".join(format_value(v, "", none, digits) for v in value)
    return f"{value}{unit}"


def final_time_note(m: Mission, t_final_s: float) -> str | None:
    """What to change when a free final time t* of the plan ended on one of its bounds.

    A minimum-energy plan with a free t* gets cheaper the slower it flies (from a hover, the
    energy of a time-scaled curve falls as t*^-3), so it runs to ``final_time.max``: 600 s
    by default, a mission of ten minutes at a fraction of its speed limits. None when t* is
    fixed or inside its bounds.
    """
    ft = m.planner.final_time
    if ft.type != "free":
        return None
    objective = m.planner.objective
    if abs(t_final_s - ft.max) <= 1e-3 * ft.max:
        change = {
            "energy": "the energy objective is lower the slower the fleet flies",
            "weighted": "its energy term, lower the slower the fleet flies, outweighs "
            f"planner.time_weight ({m.planner.time_weight:g}) times t*",
            "time": "no faster plan was found",
        }[objective]
        fix = {
            "energy": "give planner.final_time a fixed value or a smaller max, or use "
            "objective: weighted or time",
            "weighted": "raise planner.time_weight, or give planner.final_time a fixed value "
            "or a smaller max",
            "time": "check the speed limits (v_d,max) and planner.final_time.max",
        }[objective]
        return f"t* = {t_final_s:.4g} s is planner.final_time.max: {change}; {fix}"
    if abs(t_final_s - ft.min) <= 1e-3 * ft.min:
        return (
            f"t* = {t_final_s:.4g} s is planner.final_time.min: the plan would be faster "
            "still; lower planner.final_time.min for a faster flight"
        )
    return None


def network_description(m: Mission) -> str:
    """One line that says which network the mission uses."""
    net = m.network
    text = net.description()
    extras = []
    if net.directed:
        extras.append("directed")
    if net.delay_s > 0:
        extras.append(f"delay {net.delay_s:g} s")
    if extras:
        text += f" ({', '.join(extras)}: outside the paper's guarantee)"
    return f"{text}; QoS window T = {net.qos_window_s:g} s"


def space_description(m: Mission) -> str:
    """Where the fleet may fly: the geofence (a pinned axis is named) and the obstacles."""
    if m.geofence is None:
        fence = "no geofence"
    else:
        axes = []
        for axis, lo, hi in zip("xyz", m.geofence.min, m.geofence.max, strict=True):
            axes.append(
                f"{axis} = {lo:g} m (pinned)" if lo == hi else f"{axis} in [{lo:g}, {hi:g}] m"
            )
        fence = "geofence " + ", ".join(axes)
    if not m.obstacles:
        return f"{fence}; no obstacles"
    kept = f", kept {m.planner.obstacle_clearance:g} m away" if not m.paths else ""
    listed = "; ".join(o.geometry().describe() for o in m.obstacles)
    return f"{fence}; {len(m.obstacles)} obstacle(s){kept}: {listed}"


def _all_at_rest(m: Mission) -> bool:
    """Every vehicle starts and ends at rest (``planner.PlanningProblem.at_rest``)."""
    from fleetsync.mission.translate import planning_problem

    return bool(planning_problem(m).at_rest.all())


def stages_description(m: Mission) -> list[str]:
    """What each stage will do with this mission."""
    if m.paths:
        plan = f"given paths ({', '.join(sorted({p.type for p in m.paths.values()}))})"
    else:
        ft = m.planner.final_time
        final = (
            f"t* = {ft.value:g} s"
            if ft.type == "fixed"
            else f"free t* in [{ft.min:g}, {ft.max:g}] s"
        )
        arrival = "simultaneous arrival" if m.arrival.type == "simultaneous" else "arrival offsets"
        plan = (
            f"plan degree-{m.planner.degree} Bezier curves, {m.planner.objective} objective, "
            f"{final}, {arrival}, E = {m.clearance:g} m"
        )
        if ft.type == "free" and m.planner.objective == "energy" and _all_at_rest(m):
            # the energy of a rest-to-rest curve flown s times slower is s^-3 times its own
            plan += f" (minimum energy hover to hover: t* goes to its upper bound, {ft.max:g} s)"
    c = m.coordination
    coord = f"law (20) with a = {c.a:g}, b = {c.b:g}, delta = {c.delta:g}" + (
        "" if c.use_alpha else ", without alpha"
    )
    if c.offsets:
        coord += f", {len(c.offsets)} offset step(s)"
    if c.leader:
        coord += f", virtual leader linked to {', '.join(c.leader)}"
    f = m.following
    follow = "ideal following (x = x_d)" if f.type == "ideal" else "SE(3) geometric controller"
    if f.type == "se3":
        d = f.disturbances
        kinds = [
            f"{name} {dist.kind} <= {dist.bound:g}"
            for name, dist in (("thrust", d.thrust), ("moment", d.moment))
            if dist.kind != "none"
        ]
        if kinds:
            follow += f", disturbances: {', '.join(kinds)}"
    if f.initial_offsets:
        follow += f", initial offsets for {', '.join(f.initial_offsets)}"
    step = m.simulation_step_s
    sim = m.simulated_duration
    duration = (
        f"{sim.seconds:g} s" + ("" if m.simulation.duration_s else " (path length + 2 s)")
        if sim.exact
        else f"path length + 2 s (at most {sim.seconds:g} s)"
    )
    return [
        f"space:      {space_description(m)}",
        f"plan:       {plan}",
        f"network:    {network_description(m)}",
        f"coordinate: {coord}",
        f"follow:     {follow}",
        f"simulate:   step {step:g} s for {duration}",
    ]


def mission_summary(m: Mission, plannable: bool = True) -> Group:
    """A rich renderable: a vehicle table, the stage lines and the verdict of ``validate``.

    ``plannable=False``: the file is valid but a necessary condition of the planner fails
    (:func:`fleetsync.mission.pipeline.pre_check_mission`, which the caller then reports).
    """
    table = Table(title=f"mission '{m.name}': {len(m.vehicles)} vehicles", title_justify="left")
    for col in ("vehicle", "start -> goal [m]", "v_d [m/s]", "a_d [m/s2]", "v/a max", "model"):
        table.add_column(col)
    for v in m.vehicles:
        model = "ideal" if isinstance(v.model, IdealModel) else f"quad {v.model.preset}"
        table.add_row(
            v.name,
            f"{_vec(v.start)} -> {_vec(v.goal)}",
            f"{v.planning_limits.v_min:g}-{v.planning_limits.v_max:g}",
            f"<= {v.planning_limits.a_max:g}",
            f"{v.limits.v_max:g} / {v.limits.a_max:g}",
            model,
        )
    lines = [Text(line) for line in stages_description(m)]
    if not plannable:
        verdict = Text(
            "the mission file is valid, but the mission cannot be planned:", style="bold red"
        )
    else:
        verdict = Text("mission is valid", style="bold green")
    return Group(table, *lines, verdict)


def _vec(p: list[float]) -> str:
    return "(" + ",".join(f"{x:g}" for x in p) + ")"
