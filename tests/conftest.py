"""Shared fixtures: the real scenario file, its physics step per engine, one MuJoCo episode runner per session."""

from __future__ import annotations

import functools
from pathlib import Path

import pytest

from btmg_cli.scenarios.catalog import load_catalogued_scenarios
from btmg_cli.scenarios.model import Scenario

SCENARIOS_FILE = Path(__file__).resolve().parent.parent / "scenarios.toml"


@functools.cache
def physics_dt(engine: str) -> float:
    """The physics step (s) the bundled scenarios give `engine`: tests that build a backend
    themselves check it at the step users run it at."""
    return load_catalogued_scenarios(SCENARIOS_FILE)["baseline"].timing.for_engine(engine).physics_dt


@pytest.fixture(scope="session")
def baseline() -> Scenario:
    return load_catalogued_scenarios(SCENARIOS_FILE)["baseline"]


@pytest.fixture(scope="session")
def mujoco_runner(baseline):
    from btmg_cli.scenarios.episode import EpisodeRunner

    return EpisodeRunner(baseline, "mujoco")
