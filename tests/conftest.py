"""Shared fixtures: the real scenario file and one MuJoCo episode runner per session."""

from __future__ import annotations

from pathlib import Path

import pytest

from btmg_cli.catalog import load_catalogued_scenarios
from btmg_cli.scenarios import Scenario

SCENARIOS_FILE = Path(__file__).resolve().parent.parent / "scenarios.toml"


@pytest.fixture(scope="session")
def baseline() -> Scenario:
    return load_catalogued_scenarios(SCENARIOS_FILE)["baseline"]


@pytest.fixture(scope="session")
def mujoco_runner(baseline):
    from btmg_cli.episode import EpisodeRunner

    return EpisodeRunner(baseline, "mujoco")
