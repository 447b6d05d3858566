"""Fixtures shared by the mission-level tests: swap8 planned once per test session."""

from __future__ import annotations

import pytest

from fleetsync.mission.loader import load_mission
from fleetsync.mission.pipeline import plan_mission
from tests.conftest import EXAMPLES


@pytest.fixture(scope="session")
def swap8():
    return load_mission(EXAMPLES / "swap8.yaml")


@pytest.fixture(scope="session")
def swap8_plan(swap8):
    return plan_mission(swap8)
