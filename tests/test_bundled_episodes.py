"""Every bundled scenario, run with its hand-set parameters, gives the episode it gave before the
PegInsertion search gained its tilt and hole-found hold: the same numbers, bit for bit.

`data/bundled_episodes.json` was recorded with the code of bf76e9d (the engine releases it names):
seed 0 of each scenario on MuJoCo, and the baseline's on every engine. A knob a scenario does not
set must leave its episodes exactly as they were; one that changes them shows here, with the
field that moved.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from backends import backend_info
from btmg_cli.scenarios.catalog import load_catalogued_scenarios, scenario_specs
from btmg_cli.scenarios.episode import EpisodeRunner
from tests.conftest import SCENARIOS_FILE

RECORDED = json.loads((Path(__file__).parent / "data" / "bundled_episodes.json").read_text())


@pytest.mark.parametrize("case", sorted(RECORDED["episodes"]))
def test_a_bundled_scenario_gives_its_recorded_episode(case):
    name, backend, seed = case.split()
    recorded = RECORDED["episodes"][case]
    if backend_info(backend).version != RECORDED["recorded_with"][backend]:
        pytest.fail(f"{backend} {backend_info(backend).version} is not the recorded release: re-record the file")
    scenario = load_catalogued_scenarios(SCENARIOS_FILE)[name]
    result = EpisodeRunner(scenario, backend).run(int(seed)).to_json()
    # parameters declared since the recording are in the result, at their defaults
    defaults = {spec.name: spec.default for spec in scenario_specs(scenario)}
    added = {key: value for key, value in result["parameters"].items() if key not in recorded["parameters"]}
    assert added == {key: defaults[key] for key in added}
    result["parameters"] = {key: value for key, value in result["parameters"].items() if key not in added}
    moved = {key: (recorded.get(key), result.get(key)) for key in recorded.keys() | result.keys()
             if recorded.get(key) != result.get(key)}  # fmt: skip
    assert not moved, f"{case}: (recorded, now) {moved}"
