"""Shared test helpers."""

from __future__ import annotations

import fcntl
import json
import math
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


@dataclass(frozen=True)
class CliResult:
    exit_code: int
    stdout: str
    stderr: str


@pytest.fixture
def cli(capsys, monkeypatch):
    """Run ``fleetsync ARGS`` in-process through the real entry point (mission.cli.main)."""
    from fleetsync.mission.cli import main

    def run(*args: str) -> CliResult:
        monkeypatch.setattr(sys, "argv", ["fleetsync", *map(str, args)])
        monkeypatch.setenv("COLUMNS", "120")
        code = 0
        try:
            main()
        except SystemExit as exc:
            code = int(exc.code or 0)
        out = capsys.readouterr()
        return CliResult(code, out.out, out.err)

    return run


@pytest.fixture(scope="session")
def planned_example(tmp_path_factory):
    """``planned_example(path)``: ``fleetsync plan path -o FOLDER`` run once per test session.

    Returns the :class:`CliResult` and the folder. The examples matrix continues a copy of the
    folder (certify, simulate, run) and the browser tests view it, so that a template whose
    plan is its safety chain (lab6: flights, 59 loss patterns) is planned once, not once per
    test: the command runs in a process of its own, as a user runs it, under a lock in the
    session's shared temporary folder, which every pytest-xdist worker sees. Treat the
    folder as read-only.
    """
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # the workers' basetemps are popen-gw0, popen-gw1, ... in it
    root = root / "planned-examples"
    root.mkdir(exist_ok=True)

    def plan(example: Path) -> tuple[CliResult, Path]:
        folder = root / example.stem
        record = root / f"{example.stem}.json"
        with open(root / f"{example.stem}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not record.exists():
                command = [sys.executable, "-m", "fleetsync.mission.cli", "plan", str(example)]
                done = subprocess.run(
                    [*command, "-o", str(folder)],
                    capture_output=True,
                    text=True,
                    env={**os.environ, "COLUMNS": "120"},
                )
                result = {"exit_code": done.returncode, "stdout": done.stdout,
                          "stderr": done.stderr}  # fmt: skip
                record.write_text(json.dumps(result))
        return CliResult(**json.loads(record.read_text())), folder

    return plan


def run_digest(folder) -> dict:
    """What must not change in a run folder: the plan, the certificate and the verdict."""
    plan = json.loads((folder / "plan.json").read_text())
    cert = json.loads((folder / "certificate.json").read_text())
    metrics = json.loads((folder / "metrics.json").read_text())
    return {
        "plan": [[v["name"], v["t_final"], v["control_points"]] for v in plan["vehicles"]],
        "certificate": {
            k: v
            for k, v in cert.items()
            if not k.endswith("solve_time_s") and not isinstance(v, (list, dict))
        },
        "verdict": [[c["key"], c["ok"], c["worst"]] for c in metrics["flight_verdict"]["checks"]],
    }


def digest_differences(before, now, where="") -> list[str]:
    """Where two digests differ (numbers within 1e-6 relative are the same)."""
    if isinstance(before, dict) and isinstance(now, dict):
        out = [f"{where}.{k}: missing" for k in before.keys() - now.keys()]
        out += [f"{where}.{k}: new" for k in now.keys() - before.keys()]
        for k in before.keys() & now.keys():
            out += digest_differences(before[k], now[k], f"{where}.{k}")
        return out
    if isinstance(before, list) and isinstance(now, list) and len(before) == len(now):
        return [
            d
            for k, (b, n) in enumerate(zip(before, now, strict=True))
            for d in digest_differences(b, n, f"{where}[{k}]")
        ]
    numbers = (int, float)
    if isinstance(before, numbers) and isinstance(now, numbers) and not isinstance(before, bool):
        same = math.isclose(before, now, rel_tol=1e-6, abs_tol=1e-9)
        return [] if same else [f"{where}: {before!r} -> {now!r}"]
    return [] if before == now else [f"{where}: {before!r} -> {now!r}"]
