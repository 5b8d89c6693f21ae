"""Shared fixtures: the real scenario file and one MuJoCo episode runner per session."""

from __future__ import annotations

from pathlib import Path

import pytest

from btmg_cli.scenarios import Scenario, load_scenarios
from skills.registry import skill_parameters

SCENARIOS_FILE = Path(__file__).resolve().parent.parent / "scenarios.toml"


@pytest.fixture(scope="session")
def baseline() -> Scenario:
    return load_scenarios(SCENARIOS_FILE, skill_parameters())["baseline"]


@pytest.fixture(scope="session")
def mujoco_runner(baseline):
    from btmg_cli.episode import EpisodeRunner

    return EpisodeRunner(baseline, "mujoco")
