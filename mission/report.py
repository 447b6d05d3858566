"""``report.md``: a run folder described in Markdown, with its figures embedded.

The report is built from the same dictionaries that go into plan.json, certificate.json and
metrics.json, so it never says anything the files do not.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, cast

from fleetsync.mission.certfile import MissionCertificate
from fleetsync.mission.metricsfile import FlightMetrics, VerdictRecord
from fleetsync.mission.spec import Mission
from fleetsync.mission.summary import final_time_note, stages_description
from fleetsync.mission.summary import format_value as _fmt

if TYPE_CHECKING:
    from fleetsync.planner.plan import PlanRecord
    from fleetsync.verify.plan_check import PlanCertificateRecord

    class PlanDocument(PlanRecord):
        """plan.json as :func:`fleetsync.mission.commands.plan_document` writes it."""

        given_paths: bool
        certified: PlanCertificateRecord


__all__ = ["markdown_table", "mission_report"]


def _cell(value: object) -> str:
    """A table cell: a literal ``|`` would end the cell, a newline the row."""
    text = value if isinstance(value, str) else _fmt(value)
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A GitHub-flavoured Markdown table; ``|`` in a cell is escaped, so ``||x_TC||`` stays
    one cell."""
    lines = ["| " + " | ".join(_cell(h) for h in header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        lines.append("| " + " | ".join(_cell(v) for v in row) + " |")
    return "\n".join(lines)


def _plan_section(m: Mission, plan_doc: PlanDocument, lengths: Sequence[float]) -> list[str]:
    cert = plan_doc["certified"]
    rows = []
    for v, length, veh in zip(cert["vehicles"], lengths, plan_doc["vehicles"], strict=True):
        rows.append(
            [
                v["name"],
                length,
                veh["t_final"],
                f"{v['speed_min_lower_mps']:.3f} .. {v['speed_max_upper_mps']:.3f}",
                v["accel_max_upper_mps2"],
                v["closest_neighbour"],
                v["closest_separation_lower_m"],
            ]
        )
    out = [
        "## Plan",
        "",
        "Certified on the Bernstein polynomials (branch and bound), not sampled: every speed, "
        "acceleration and separation below is a bound that holds for all t.",
        "",
        markdown_table(
            [
                "vehicle",
                "length [m]",
                "t* [s]",
                "speed [m/s]",
                "max accel [m/s^2]",
                "closest",
                "separation >= [m]",
            ],
            rows,
        ),
        "",
        f"- feasible: **{_fmt(cert['feasible'])}**",
        f"- certified minimum separation: {_fmt(cert['min_separation_lower_m'])} .. "
        f"{_fmt(cert['min_separation_upper_m'])} m between {_fmt(cert['min_separation_pair'])} "
        f"(E = {_fmt(cert['clearance_m'])} m, tightness {_fmt(cert['tightness'])})",
    ]
    for violation in cert["violations"]:
        out.append(f"- violation: {violation}")
    # (t_final: a float, geometry.records.trajectory_record)
    t_final = max(float(cast(float, veh["t_final"])) for veh in plan_doc["vehicles"])
    bound = None if plan_doc.get("given_paths") else final_time_note(m, t_final)
    if bound is not None:
        out.append(f"- note: {bound}")
    out += [
        "",
        "![paths](figures/plan_paths.png)",
        "",
        "![speed and acceleration](figures/plan_speed_accel.png)",
        "",
        "![separation](figures/plan_separation.png)",
        "",
    ]
    return out


def _certificate_section(cert: MissionCertificate, notes: Sequence[str]) -> list[str]:
    from fleetsync.mission.certfile import TABLE_COLUMNS, display_row

    out = ["## Coordination certificate", ""]
    if cert.rows:
        out.append(
            markdown_table(
                [*TABLE_COLUMNS, "covers"], [[*display_row(r), r.covers] for r in cert.rows]
            )
        )
    for note in notes:
        out.append(f"- {note}")
    out.append("")
    return out


def _verdict_section(verdict: VerdictRecord | None) -> list[str]:
    """The flight verdict of mission.verdict: one row per check, and where checks fail."""
    if verdict is None:
        return []
    rows = [
        [c.label, "pass" if c.ok else "**FAIL**", c.worst, c.limit, c.unit,
         ", ".join(c.vehicles) or "-", c.t_s, c.message]
        for c in verdict.checks
    ]  # fmt: skip
    out = [
        "### Flight verdict",
        "",
        "The flown state against E, the obstacles, the geofence and the physical limits "
        "(mission.verdict): "
        + ("**every check passes**." if verdict.ok else "**the flight breaks a limit**."),
        "",
        markdown_table(
            ["check", "result", "worst", "limit", "unit", "vehicles", "t [s]", "detail"], rows
        ),
        "",
    ]
    if verdict.intervals:
        out += [
            markdown_table(
                ["failing check", "from t [s]", "to t [s]", "vehicles"],
                [[i.key, i.t_start_s, i.t_end_s, ", ".join(i.vehicles)] for i in verdict.intervals],
            ),
            "",
        ]
    return out


def _metrics_section(metrics: FlightMetrics) -> list[str]:
    keys = [
        ("coordinated", "coordinated"),
        ("already_coordinated", "already coordinated (inside the band throughout)"),
        ("coordination_time_s", "coordination time [s]"),
        ("arrival_spread_s", "arrival spread [s]"),
        ("max_x_tc_norm", "max ||x_TC||"),
        ("final_x_tc_norm", "final ||x_TC||"),
        ("min_separation_m", "minimum separation [m]"),
        ("min_separation_time_s", "at t [s]"),
        ("min_separation_pair", "between"),
        ("separation_ok", "kept E"),
        ("gamma_dot_min", "min gamma_dot"),
        ("gamma_dot_max", "max gamma_dot"),
        ("speed_limit_ok", "within v_max"),
        ("accel_limit_ok", "within a_max"),
    ]
    return [
        "## Simulation",
        "",
        f"Follower: {metrics.follower}, network: {metrics.network}, "
        f"step {metrics.step_s} s over {metrics.duration_s} s.",
        "",
        markdown_table(
            ["metric", "value"],
            [
                [label, value]
                for (_, label), value in zip(
                    keys, metrics.values([k for k, _ in keys]), strict=True
                )
            ],
        ),
        "",
        *_verdict_section(metrics.verdict),
        "![coordination](figures/sim_coordination.png)",
        "",
        "![QoS](figures/sim_qos.png)",
        "",
        "![x_TC](figures/sim_x_tc.png)",
        "",
        "![separation](figures/sim_separation.png)",
        "",
    ]


def mission_report(
    m: Mission,
    *,
    plan_doc: PlanDocument | None,
    lengths: Sequence[float] = (),
    certificate: MissionCertificate | None = None,
    notes: Sequence[str] = (),
    metrics: FlightMetrics | Mapping[str, object] | None = None,
    timings: dict[str, float] | None = None,
) -> str:
    """The Markdown text of report.md (``notes``: what the certificate means, as the command
    printed it, :func:`fleetsync.mission.commands.certificate_notes`)."""
    out = [f"# Mission report: {m.name}", ""]
    if m.description:
        out += [m.description, ""]
    out += ["## Mission", "", f"{len(m.vehicles)} vehicles, clearance E = {m.clearance:g} m.", ""]
    out += [f"- {line}" for line in stages_description(m)]
    out.append("")
    if plan_doc is not None:
        out += _plan_section(m, plan_doc, lengths)
    if certificate is not None:
        out += _certificate_section(certificate, notes)
    if metrics is not None:
        if not isinstance(metrics, FlightMetrics):  # a simulation's own metrics dict
            metrics = FlightMetrics.from_document(metrics)
        out += _metrics_section(metrics)
    if timings:
        out += [
            "## Timings",
            "",
            markdown_table(["stage", "seconds"], [[k, v] for k, v in timings.items()]),
            "",
        ]
    return "\n".join(out)
