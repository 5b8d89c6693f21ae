"""Traces and their figures as a user meets them: `btmg run --trace DIR --plot out.png|svg` on real
engines, one row per tree tick in SI units, the running nodes in order, the same results as without."""

from __future__ import annotations

import csv
import dataclasses
import json
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest

from btmg_cli.observation.trace import trace_episode, write_trace
from btmg_cli.scenarios.episode import EpisodeRunner
from tests.test_cli import assert_one_line_error, btmg, short_scenarios

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as stream:
        return list(csv.DictReader(stream))


def distinct_in_order(values: list[str]) -> list[str]:
    return [value for i, value in enumerate(values) if i == 0 or value != values[i - 1]]


def test_a_traced_baseline_episode_on_mujoco_has_a_row_per_tick_and_the_same_results(tmp_path, baseline):
    """Seed 2 inserts at 4.5 s with the defaults; 6 s of it is enough to see the depth reached."""
    scenarios = short_scenarios(tmp_path, duration=6.0)
    run = ("run", "baseline", "--seed", "2", "--json", "--scenarios", str(scenarios))
    traced = btmg(*run, "--trace", str(tmp_path / "trace"), "--plot", str(tmp_path / "figure.png"))
    plain = btmg(*run)
    assert traced.returncode == 0, traced.stderr
    assert traced.stdout == plain.stdout  # observing the episode changed nothing
    episode = json.loads(plain.stdout)["episodes"][0]
    assert episode["success"]

    rows = read_csv(tmp_path / "trace" / "baseline-mujoco-seed2.csv")
    assert len(rows) == round(6.0 * baseline.timing.tree_rate)  # one row per tree tick
    assert [float(r["time_s"]) for r in rows] == pytest.approx([0.1 * (i + 1) for i in range(len(rows))])
    description = json.loads((tmp_path / "trace" / "baseline-mujoco-seed2.json").read_text())
    assert description["result"] == episode and description["rows"] == len(rows)
    units = {column["name"]: column["unit"] for column in description["columns"]}
    assert list(units) == list(rows[0])  # every CSV column has its unit, in the same order
    assert units["time_s"] == "s" and units["tcp_x_m"] == "m" and units["tcp_vx_m_s"] == "m/s"
    assert units["contact_fz_n"] == "N" and units["insertion_depth_m"] == "m" and units["tcp_qw"] == "1"

    depth = [float(r["insertion_depth_m"]) for r in rows]
    assert depth[0] < -0.2  # starts about 0.3 m above the box
    assert max(depth) >= baseline.insertion_depth and depth[-1] == pytest.approx(episode["insertion_depth"])
    inserted = next(i for i, value in enumerate(depth) if value >= baseline.insertion_depth)
    assert float(rows[inserted]["time_s"]) == pytest.approx(episode["time_to_success"])  # the tick that saw it
    assert float(rows[-1]["lateral_error_m"]) < 0.002  # in the hole: within its 1.5 mm clearance
    running = [r["running_actions"] for r in rows]
    assert distinct_in_order(running) == ["GoToApproach", "GoToHole+SoftenZ+PushDown+Spiral", ""]
    quaternion = [float(rows[-1][f"tcp_q{axis}"]) for axis in "wxyz"]
    assert sum(q * q for q in quaternion) == pytest.approx(1.0)

    # the trace is what the task integrates: |F| sums over the rows give the episode's integrals
    def integral(prefix: str) -> float:
        return sum(sum(abs(float(r[f"{prefix}_f{axis}_n"])) for axis in "xyz") for r in rows) * 0.1

    assert integral("contact") == pytest.approx(episode["contact_force_integral"], rel=1e-9)
    assert integral("commanded") == pytest.approx(episode["commanded_force_integral"], rel=1e-9)
    assert (tmp_path / "figure.png").read_bytes()[:8] == PNG_MAGIC


def test_several_episodes_plot_one_svg_each_without_a_trace(tmp_path):
    scenarios = short_scenarios(tmp_path, duration=1.0)
    figure = tmp_path / "out.svg"
    result = btmg("run", "baseline", "--episodes", "2", "--plot", str(figure), "--scenarios", str(scenarios))
    assert result.returncode == 0, result.stderr
    for seed in (0, 1):
        root = ElementTree.parse(tmp_path / f"out-seed{seed}.svg").getroot()
        assert root.tag.endswith("svg")
        assert f"out-seed{seed}.svg" in result.stdout
    assert not (tmp_path / "out.svg").exists()


@pytest.mark.parametrize("backend", ["dart", "pybullet"])
def test_a_short_trace_on_the_other_engines_leaves_the_result_unchanged(baseline, backend, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    short = dataclasses.replace(baseline, episode_duration=1.0)
    runner = EpisodeRunner(short, backend)
    untraced = runner.run(0).to_json()
    trace = trace_episode(runner, 0)
    assert trace.result is not None and trace.result.to_json() == untraced
    write_trace(trace, tmp_path)
    rows = read_csv(tmp_path / f"baseline-{backend}-seed0.csv")
    assert len(rows) == 10
    assert {r["running_actions"] for r in rows} == {"GoToApproach"}
    assert float(rows[-1]["tcp_z_m"]) == pytest.approx(runner.robot.state.tcp_position[2])


def test_a_dual_arm_trace_has_the_helper_arms_tcp_and_each_arms_running_node(tmp_path):
    from btmg_cli.scenarios.catalog import load_catalogued_scenarios
    from tests.conftest import SCENARIOS_FILE

    scenario = load_catalogued_scenarios(SCENARIOS_FILE)["static-recovery"]
    runner = EpisodeRunner(dataclasses.replace(scenario, episode_duration=2.5), "mujoco")
    trace = trace_episode(runner, 0)
    last = dict(zip((c.name for c in trace.columns), trace.rows[-1], strict=True))
    helper = [last[f"helper_arm_tcp_{axis}_m"] for axis in "xyz"]
    assert helper == pytest.approx(runner.robot.states[1].tcp_position.tolist())
    assert distinct_in_order(trace.column("running_actions")) == ["PegArmMakesRoom", "OpenHand", "AboveObstacle"]


@pytest.mark.parametrize(
    ("option", "make", "fragments"),
    [
        ("--plot", lambda tmp: tmp / "out.pdf", ("--plot", "'.pdf'", ".png or .svg")),
        ("--plot", lambda tmp: (tmp / "figure.png", (tmp / "figure.png").mkdir())[0], ("--plot", "is a folder")),
        ("--trace", lambda tmp: (tmp / "file.txt", (tmp / "file.txt").write_text(""))[0], ("--trace", "is a file")),
    ],
)
def test_bad_trace_and_plot_paths_end_in_one_line_naming_the_option(tmp_path, option, make, fragments):
    result = btmg("run", "baseline", option, str(make(tmp_path)))
    assert_one_line_error(result, *fragments)
