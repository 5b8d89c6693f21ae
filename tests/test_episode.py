"""Episodes: the baseline inserts, doing nothing does not, seeds reproduce exactly, and a simulation
that blows up ends its episode with that reason on every engine."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from backends import BACKENDS
from btmg_cli.scenarios.catalog import load_catalogued_scenarios
from btmg_cli.scenarios.episode import EpisodeRunner, draw_setup
from tests.conftest import SCENARIOS_FILE


def test_default_parameters_insert_the_peg(mujoco_runner, baseline):
    result = mujoco_runner.run(seed=2)
    assert result.success, result.failure_reason
    assert result.time_to_success is not None and result.time_to_success < baseline.episode_duration
    assert result.insertion_depth >= baseline.insertion_depth
    assert result.failure_reason is None
    assert result.final_goal_distance < 0.005
    # the force objective pays for the measured contact force
    assert result.force_objective == -baseline.objectives.force_weight * result.contact_force_integral
    assert result.contact_force_integral > 0


def test_an_engine_steps_at_the_physics_rate_its_scenario_gives_it(mujoco_runner, baseline):
    """The bundled baseline steps MuJoCo at 2 ms, one step per control period; the episode still lasts its 18 s."""
    assert dict(baseline.timing.physics_rate_by_engine) == {"mujoco": 500.0}
    assert mujoco_runner.robot.physics_dt == 0.002 and mujoco_runner.timing.physics_steps_per_control == 1
    result = mujoco_runner.run(seed=2)
    assert result.simulated_time == pytest.approx(baseline.episode_duration)
    assert mujoco_runner.robot.time == pytest.approx(baseline.episode_duration)


def test_without_force_the_peg_is_not_inserted(mujoco_runner, baseline):
    params = dict(baseline.parameters, force=0.0)
    result = mujoco_runner.run(seed=2, parameters=params)
    assert not result.success
    assert result.insertion_depth < baseline.insertion_depth
    assert "not inserted" in result.failure_reason
    assert result.commanded_force_integral == 0.0


def test_same_seed_gives_bit_identical_episodes(mujoco_runner, baseline):
    short = dataclasses.replace(baseline, episode_duration=2.0)
    from btmg_cli.scenarios.episode import EpisodeRunner

    runner = EpisodeRunner(short, "mujoco")
    first = runner.run(seed=7).to_json()
    runner.run(seed=3)  # something else in between must not leak into the next episode
    again = runner.run(seed=7).to_json()
    fresh = EpisodeRunner(short, "mujoco").run(seed=7).to_json()
    assert first == again == fresh


def test_randomization_is_seeded_truncated_and_covers_the_starts(baseline):
    setups = [draw_setup(baseline, seed) for seed in range(300)]
    assert draw_setup(baseline, 11) == draw_setup(baseline, 11)
    offsets = np.array([s.box_offset for s in setups])
    limit = baseline.randomization.box_offset_truncation * baseline.randomization.box_offset_sigma
    assert np.abs(offsets).max() <= limit
    assert 0.006 < offsets.std() < 0.010  # sigma 8 mm, slightly narrowed by the truncation
    assert {s.start_configuration for s in setups} == set(baseline.randomization.start_configurations)


def test_default_parameters_insert_in_at_least_four_of_the_first_five_seeds(mujoco_runner):
    results = [mujoco_runner.run(seed=seed) for seed in range(5)]
    assert sum(r.success for r in results) >= 4, [r.failure_reason for r in results]
    # different seeds really are different episodes
    assert len({(r.box_offset, r.start_configuration) for r in results}) == 5


@pytest.mark.parametrize("backend", sorted(BACKENDS))
def test_a_nan_in_the_state_ends_the_episode_as_diverged_and_the_next_one_runs(baseline, backend, tmp_path, monkeypatch):  # noqa: E501
    """The test hook is the robot interface's own set_arm_state: a NaN velocity at t = 0.5 s."""
    monkeypatch.chdir(tmp_path)  # MuJoCo would write MUJOCO_LOG.TXT here
    short = dataclasses.replace(baseline, episode_duration=1.5)
    runner = EpisodeRunner(short, backend)

    def inject(robot):
        if abs(robot.time - 0.5) < 1e-6:
            robot.set_arm_state(robot.states[0].q.copy(), np.full(7, np.nan))

    diverged = runner.run(0, after_tick=inject)
    assert not diverged.success and diverged.failure_reason.startswith("simulation diverged at t = 0.50 s")
    assert diverged.simulated_time == pytest.approx(0.5)
    json.dumps(diverged.to_json(), allow_nan=False)  # strict JSON: nothing NaN or infinite
    assert runner.run(0).to_json() == EpisodeRunner(short, backend).run(0).to_json()  # the next one is clean
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("name", "physics_rate"), [("baseline", None), ("static-recovery", 1000.0), ("block-falls-on-the-hole", None)]
)
def test_mujoco_runs_the_control_periods_compiled_with_the_reference_loops_results(name, physics_rate):
    """An `after_period` hook makes the episode take the reference loop (one Python step and
    advance per period); without it MuJoCo runs the periods compiled. One arm and two (grippers),
    one and two physics steps per period, an obstacle dropped at 1 s (the reference loop runs until
    it falls): the same episode."""
    scenario = load_catalogued_scenarios(SCENARIOS_FILE)[name]
    timing = scenario.timing if physics_rate is None else dataclasses.replace(
        scenario.timing, physics_rate=physics_rate, physics_rate_by_engine=()
    )
    scenario = dataclasses.replace(scenario, episode_duration=6.0, timing=timing)
    compiled, reference = EpisodeRunner(scenario, "mujoco"), EpisodeRunner(scenario, "mujoco")
    periods = []
    assert compiled.run(3).to_json() == reference.run(3, after_period=periods.append).to_json()
    assert len(periods) == round(6.0 / compiled.timing.controller_dt)
    for a, b in zip(compiled.robot.states, reference.robot.states, strict=True):
        assert np.array_equal(a.buffer, b.buffer)


COMPILED_IN_A_NEW_PROCESS = """
import dataclasses, json
import mujoco
from backends import mujoco_contact_filter, mujoco_loop
from btmg_cli.scenarios.catalog import load_catalogued_scenarios
from btmg_cli.scenarios.episode import EpisodeRunner
from skills import impedance_kernel
scenario = load_catalogued_scenarios({file!r})["baseline"]
EpisodeRunner(dataclasses.replace(scenario, episode_duration=0.5), "mujoco").run(0)
loop = mujoco_loop.run_periods.stats
contact_filter = mujoco_contact_filter.compiled_filter()
print(json.dumps([sum(loop.cache_misses.values()), sum(loop.cache_hits.values()),
                  impedance_kernel.control_step_c().cache_hits, contact_filter.cache_hits,
                  mujoco.get_mjcb_contactfilter() is contact_filter.ctypes]))
"""


def test_a_new_process_loads_the_compiled_control_loop_instead_of_compiling_it():
    """MuJoCo's compiled loop, the controller step it calls and the contact filter are cached on
    disk (~2 s of compile at every start otherwise): after one process has run an episode, the
    next compiles none of them, and its filter is installed."""
    code = COMPILED_IN_A_NEW_PROCESS.format(file=str(SCENARIOS_FILE))
    root = Path(__file__).resolve().parent.parent
    counts = []
    for _ in range(2):
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=root)
        assert done.returncode == 0, done.stderr
        counts.append(json.loads(done.stdout.strip().splitlines()[-1]))
    assert counts[1] == [0, 1, 1, 1, True], counts


LAYOUT_CHANGED_IN_A_NEW_PROCESS = """
import importlib, sys
from backends import robot_interface
sizes = robot_interface.state_offsets
robot_interface.state_offsets = lambda n: (*sizes(n)[:-1], sizes(n)[-1] + 3)  # a field of 3 more at the end
try:
    importlib.import_module({module!r})
except ImportError as error:
    print(error)
    sys.exit(3)
"""


@pytest.mark.parametrize(("module", "file"), [
    ("skills.impedance_kernel", "skills/impedance_kernel.py"), ("backends.mujoco_loop", "backends/mujoco_loop.py"),
])  # fmt: skip
def test_compiled_code_cached_on_disk_refuses_a_changed_state_layout(module, file):
    """numba's cache of the controller step and of MuJoCo's loop is keyed on their own files, not on
    robot_interface.py, whose state layout they compile in: with that layout changed and their files
    not, they stop at import, naming the file to update, instead of loading code with the old one."""
    root = Path(__file__).resolve().parent.parent
    code = LAYOUT_CHANGED_IN_A_NEW_PROCESS.format(module=module)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=root)
    assert done.returncode == 3, (done.stdout, done.stderr)
    assert f"write the new layout in {file}" in done.stdout
    assert "(7, 0, 7, 14, 56, 105, 112, 115, 124, 133)" in done.stdout
