"""What a new skill relies on: a skill defined here, in the test, goes through every command.

`TINY_REACH` moves the TCP to a point above the box and holds it there for `hold_time` (HeldFor).
It declares its own scenario keys (a top-level setting, a section, its success key), its own
task (objectives, results table, overlay, trace, comparison metrics) and reads its parameters
in `begin`. Registered for one `btmg` process (`run_btmg`), it must run, learn, compare on the
three engines, trace, record a video and export its tree, with nothing else in btmg told of it.
"""

from __future__ import annotations

import ast
import json
import math
import re
import subprocess
import sys
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backends.robot_interface import RobotBackend
from backends.scene import EpisodeSetup, SceneDescription
from skills.behavior_tree import HeldFor, Node
from skills.behavior_tree import Sequence as SequenceNode
from skills.controller import CartesianImpedanceController
from skills.motion_nodes import GoToLinear, NamedTarget, PositionSource, TcpNear, WaitUntil
from skills.parameters import ParameterSpec
from skills.settings import Number, ScenarioSchema, Section
from skills.skill import Skill
from skills.task import Metric, Objectives, ResultColumn, Task, TraceColumn, TracePanel, shown

ROOT = Path(__file__).resolve().parent.parent
REACH_TOLERANCE = 0.002  # m


def reach_point(scene: SceneDescription, height: float) -> np.ndarray:
    x, y = scene.box.nominal_position
    return np.array([x, y, scene.box.height + height])


def _reach_point(robot: RobotBackend, arm: int, parameters: Mapping[str, float]) -> PositionSource:
    point = reach_point(robot.scene, parameters["height"])
    return lambda: point


PARAMETERS = (ParameterSpec("height", "m", 0.02, 0.15, 0.08, "height of the point above the box top"),)
TARGETS = (NamedTarget("reach point", "above the box's nominal position, at `height`", _reach_point),)


def build(parameters: Mapping[str, float], scenario: Any) -> Node:
    near = TcpNear("Near", point="reach point", tolerance=REACH_TOLERANCE)
    return SequenceNode("TinyReach", [
        GoToLinear("ToPoint", target="reach point"),
        WaitUntil("UntilHeld", HeldFor("Held", near, seconds=scenario.hold_time)),
    ])  # fmt: skip


@dataclass(frozen=True)
class Weights:
    distance_weight: float = 1.0


class TinyReachTask(Task):
    objectives = Objectives(
        reward="reach_reward", objective="reach_objective", cost="reach_cost", measured="distance_integral",
        reward_label="reach reward, higher is better", cost_label="distance_weight x distance integral (m s)",
        measured_label="distance integral (m s)", success_verb="reached",
    )  # fmt: skip
    objectives_help = "tiny_reach: reach reward, the samples' closeness to the point; cost, the distance integral."
    comparison_metrics = (Metric("mean_final_distance", "final distance", "final_distance", "mean", 1000.0, "mm"),)
    trace_columns = (TraceColumn("distance_m", "m", "the TCP's distance to the reach point"),)
    trace_panels = (TracePanel("distance_m", "distance to the reach point", 1000.0, "mm"),)
    result_columns = (ResultColumn("d mm", shown("final_distance", 1000.0)),)
    result_legend = "d: the TCP's distance to the reach point at the end."

    def __init__(self, scene: SceneDescription, weights: Weights, sample_dt: float) -> None:
        self.scene, self.weights, self.sample_dt = scene, weights, sample_dt
        self.point = reach_point(scene, PARAMETERS[0].default)
        self.reward = self.integral = 0.0

    @classmethod
    def for_scenario(cls, scene: SceneDescription, scenario: Any) -> TinyReachTask:
        return cls(scene, scenario.weights, scenario.timing.tree_dt)

    def hypervolume_reference(self, episode_duration: float) -> tuple[float, float]:
        return 0.0, self.weights.distance_weight * 1.0 * episode_duration

    def draw_setup(self, seed: int) -> EpisodeSetup:
        return EpisodeSetup((0.0, 0.0), int(np.random.default_rng(seed).integers(5)))

    def begin(
        self, robot: RobotBackend, controllers: Sequence[CartesianImpedanceController], setup: EpisodeSetup,
        parameters: Mapping[str, float],
    ) -> None:  # fmt: skip
        self.point = reach_point(self.scene, parameters["height"])  # where this episode's tree aims
        self.reward = self.integral = 0.0

    def distance(self, robot: RobotBackend) -> float:
        return float(np.linalg.norm(robot.state.tcp_position - self.point))

    def measure(self, robot: RobotBackend, succeeded: bool) -> None:
        d = self.distance(robot)
        self.integral += d * self.sample_dt
        self.reward += math.exp(-d / 0.05) + (1.0 if succeeded else 0.0)

    def results(self, robot: RobotBackend) -> dict[str, Any]:
        return {
            "final_distance": self.distance(robot), "distance_integral": self.integral, "reach_reward": self.reward,
            "reach_objective": -self.weights.distance_weight * self.integral,
        }  # fmt: skip

    def failure(self, robot: RobotBackend, tree_failed: bool) -> str:
        return f"not reached: the TCP {self.distance(robot) * 1000:.1f} mm from the reach point"

    def trace_fields(self, robot: RobotBackend) -> dict[str, float]:
        return {"distance_m": self.distance(robot)}

    def overlay_lines(self, robot: RobotBackend) -> list[str]:
        return [f"to the point: {self.distance(robot) * 1000:.1f} mm"]


TINY_REACH = Skill(
    "tiny_reach",
    "move the TCP to a point above the box and hold it there",
    ScenarioSchema(
        PARAMETERS,
        settings=(Number("hold_time", 0.0, 5.0, "s"),),
        sections=(Section("weights", Weights, (Number("distance_weight", 0.0, 100.0),)),),
        success_key="min_reaches",
    ),
    build,
    TinyReachTask,
    TARGETS,
)

SCENARIO = """
[tiny]
description = "TinyReach: to a point above the box, held there for half a second."
skill = "tiny_reach"
episode_duration = 4.0
hold_time = 0.5
min_reaches = 1
evaluations = 2

[tiny.parameters]
height = 0.1

[tiny.weights]
distance_weight = 2.0

[tiny.timing]
physics_rate_by_engine = { mujoco = 500.0 }

[tiny.learning]
iterations = 3
initial_points = 2
held_out_episodes = 2
"""

REGISTER_AND_RUN = """
import sys
from skills.registry import SKILLS
from tests.test_architecture import TINY_REACH
SKILLS[TINY_REACH.name] = TINY_REACH
from btmg_cli.commands.app import main
sys.argv = ["btmg", *sys.argv[1:]]
main()
"""


def run_btmg(folder: Path, *args: str, scenarios: str = "tiny.toml") -> subprocess.CompletedProcess:
    """`btmg ARGS` with the tiny skill registered, on the test's scenario file."""
    return subprocess.run(
        [sys.executable, "-c", REGISTER_AND_RUN, *args, "--scenarios", str(folder / scenarios)],
        capture_output=True, text=True, timeout=600, check=False, cwd=ROOT,
    )  # fmt: skip


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("tiny")
    (path / "tiny.toml").write_text(textwrap.dedent(SCENARIO))
    return path


def test_a_new_skill_runs_with_its_own_table_trace_and_video(folder: Path) -> None:
    out = run_btmg(folder, "run", "tiny", "--trace", str(folder / "trace"), "--plot", str(folder / "t.png"),
                   "--video", str(folder / "v.mp4"), "--fps", "5", "--size", "160x120")  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "reached in 1/1 (21-100%)" in out.stdout and "d mm" in out.stdout, out.stdout
    trace = json.loads((folder / "trace" / "tiny-mujoco-seed0.json").read_text())
    assert "distance_m" in json.dumps(trace)
    assert (folder / "t.png").stat().st_size > 0 and (folder / "v.mp4").stat().st_size > 0
    episode = json.loads(run_btmg(folder, "run", "tiny", "--json").stdout)["episodes"][0]
    assert episode["success"] and episode["final_distance"] < REACH_TOLERANCE


def test_a_new_skill_learns(folder: Path) -> None:
    out = run_btmg(folder, "learn", "tiny", "--iterations", "3", "--evals", "2", "--held-out", "0",
                   "--workers", "1", "--out", str(folder / "learned"))  # fmt: skip
    assert out.returncode == 0, out.stderr
    pareto = json.loads((folder / "learned" / "pareto.json").read_text())
    assert pareto["policies"] and all("reach_cost" in policy for policy in pareto["policies"])
    help_text = subprocess.run([sys.executable, "-c", REGISTER_AND_RUN, "learn", "--help"], capture_output=True,
                               text=True, timeout=120, check=False, cwd=ROOT).stdout  # fmt: skip
    assert "tiny_reach: reach reward" in " ".join(help_text.split())


def test_a_new_skill_compares_on_every_engine(folder: Path) -> None:
    out = run_btmg(folder, "compare-backends", "tiny", "--episodes", "1", "--out", str(folder / "compared"))
    assert out.returncode == 0, out.stderr
    assert all(engine in out.stdout for engine in ("mujoco", "dart", "pybullet")), out.stdout
    assert "final distance" in out.stdout


def test_a_new_skill_exports_its_tree(folder: Path) -> None:
    xml = run_btmg(folder, "tree", "export", "tiny")
    assert xml.returncode == 0, xml.stderr
    assert "<HeldFor" in xml.stdout and 'seconds="0.5"' in xml.stdout
    svg = run_btmg(folder, "tree", "export", "tiny", "--format", "svg", "--out", str(folder / "tree.svg"))
    assert svg.returncode == 0 and (folder / "tree.svg").read_text().startswith("<")


def test_a_new_skill_s_keys_are_checked_like_every_other(folder: Path) -> None:
    bad = folder / "bad.toml"
    bad.write_text(textwrap.dedent(SCENARIO).replace("hold_time = 0.5", "hold_time = 9.0"))
    out = run_btmg(folder, "run", "tiny", scenarios="bad.toml")
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert f"{bad}: tiny.hold_time: expected a number in [0, 5] s, got 9.0" in out.stderr


# ---------------------------------------------------------------------------------------
# where the command line ends


def imported_modules(path: Path) -> set[str]:
    """Every module `path` imports, by its full name (a function's own imports too)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
    return found


ENTRY_POINT = ROOT / "btmg_cli" / "__main__.py"  # `python -m btmg_cli`: the command line itself
LIBRARY = [p for folder in ("skills", "recovery", "backends", "btmg_cli") for p in (ROOT / folder).rglob("*.py")
           if "commands" not in p.relative_to(ROOT).parts and p != ENTRY_POINT]  # fmt: skip


@pytest.mark.parametrize("path", LIBRARY, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_library_module_imports_the_command_line(path: Path) -> None:
    found = {name for name in imported_modules(path) if name.split(".")[0] in ("typer", "rich")
             or name.startswith("btmg_cli.commands")}  # fmt: skip
    assert not found, f"{path.relative_to(ROOT)} imports {sorted(found)}: library code stays below the commands"


def declared_distributions() -> set[str]:
    """The distributions pyproject.toml declares: dependencies and optional extras but the test one."""
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    wanted = list(project["dependencies"])
    extras = project.get("optional-dependencies", {})
    wanted += [dep for extra, deps in extras.items() if extra != "test" for dep in deps]
    return {re.split(r"[\[<>=!~; ]", dep, maxsplit=1)[0].lower().replace("_", "-") for dep in wanted}


def test_every_third_party_import_is_a_declared_dependency() -> None:
    # a package another one happens to bring (click with ray) is missing on a user's fresh install
    from importlib.metadata import packages_distributions

    by_module = packages_distributions()
    first_party = {"btmg_cli", "skills", "recovery", "backends"}
    declared = declared_distributions()
    missing = set()
    for path in [*LIBRARY, *(ROOT / "btmg_cli" / "commands").rglob("*.py")]:
        for name in imported_modules(path):
            top = name.split(".")[0]
            if top in sys.stdlib_module_names or top in first_party:
                continue
            distributions = {d.lower().replace("_", "-") for d in by_module.get(top, [top])}
            if not distributions & declared:
                missing.add(f"{path.relative_to(ROOT)}: {top} ({', '.join(sorted(distributions))})")
    assert not missing, sorted(missing)
