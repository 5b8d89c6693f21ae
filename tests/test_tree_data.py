"""Trees as data: every scenario's tree is built, printed, written as XML and validated with no engine loaded.

A tree is configuration (names, typed ports, named targets); the robot is bound at setup. So
the checks a user runs before an episode (is the tree well-formed, does this scene provide
every arm and target it names) need no backend, and say every problem at once.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from backends.scene import SCENES
from btmg_cli.commands.tree_display import render_text
from btmg_cli.scenarios.episode import scenario_tree
from skills import peg_insertion
from skills.behavior_tree import BehaviorTree, Sequence, problems, walk
from skills.motion_nodes import (
    WORLD_TARGETS,
    ApplyForce,
    ChangeStiffness,
    GoToLinear,
    GripperClose,
    NamedTarget,
    PegInserted,
    Targets,
    fixed,
    provided_by,
)
from tests.conftest import SCENARIOS_FILE

ENGINE_MODULES = ("mujoco", "dartpy", "pybullet")

BUILD_EVERY_SCENARIO = f"""
import json, sys
from btmg_cli.scenarios.catalog import load_catalogued_scenarios
from btmg_cli.scenarios.episode import scenario_tree
from tests.conftest import SCENARIOS_FILE
from skills.behavior_tree import problems, walk
from skills.motion_nodes import provided_by
from btmg_cli.commands.tree_display import render_text
from skills.tree_xml import read_tree, tree_to_xml

report = {{}}
for name, scenario in load_catalogued_scenarios({str(SCENARIOS_FILE)!r}).items():
    for with_recovery in (True, False):
        root, targets = scenario_tree(scenario, scenario.parameters, with_recovery)
        text = render_text(root, show_ports=True, width=400)
        written = tree_to_xml(read_tree(tree_to_xml(root, name), name).root, name)  # as a file and back
        report[f"{{name}} {{with_recovery}}"] = {{
            "printed": all(node.name in text for node in walk(root)),
            "written": written == tree_to_xml(root, name),
            "lines": len(text.splitlines()),
            "nodes": sum(1 for _ in walk(root)),
            "problems": problems(root, provided_by(scenario.scene_description, targets)),
        }}
adapters = [m for m in sys.modules if m.startswith("backends.") and m.endswith("_backend")]
loaded = sorted([m for m in sys.modules if m in {ENGINE_MODULES!r}] + adapters)
print(json.dumps({{"loaded": loaded, "trees": report}}))
"""


def test_every_scenario_tree_builds_prints_and_validates_with_no_engine_imported() -> None:
    result = subprocess.run(
        [sys.executable, "-c", BUILD_EVERY_SCENARIO], capture_output=True, text=True, timeout=120, check=False
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["loaded"] == []
    trees = report["trees"]
    # every bundled scenario, with and without recovery
    with open(SCENARIOS_FILE, "rb") as file:
        assert len(trees) == 2 * len(tomllib.load(file))
    for name, tree in trees.items():
        assert tree["printed"] and tree["lines"] == tree["nodes"] and tree["written"], name
        assert tree["problems"] == [], name


def test_printed_ports_show_what_each_node_was_built_with(baseline) -> None:
    root, _ = scenario_tree(baseline, baseline.parameters)
    text = render_text(root, show_ports=True, width=400)
    approach = "GoToApproach [GoToLinear] arm=0 target='hole' offset=(0.0, 0.0, 0.03) tolerance=0.005 hold=False: IDLE"
    assert approach in text
    assert "PushDown [ApplyForce] arm=0 wrench=(0.0, 0.0, -8.0, 0.0, 0.0, 0.0) hold=True: IDLE" in text
    assert "Insert [Parallel] success_threshold=1 failure_threshold=1: IDLE" in text
    assert "PegInserted [PegInserted] depth=0.02: IDLE" in text
    assert "target=" not in render_text(root)  # the default rendering (btmg run's) is unchanged


def test_a_scene_that_lacks_what_a_tree_names_is_reported_line_by_line() -> None:
    """The pick-place tree checked against the single-arm scene: every free-arm node and target is named."""
    from btmg_cli.scenarios.catalog import load_catalogued_scenarios

    scenario = load_catalogued_scenarios(SCENARIOS_FILE)["static-recovery"]
    root, targets = scenario_tree(scenario, scenario.parameters)
    found = problems(root, provided_by(SCENES["single-arm"](), targets))
    free_arm_nodes = [node for node in walk(root) if node.ports.get("arm") == 1]
    assert len([line for line in found if "names arm 1" in line]) == len(free_arm_nodes)
    for target in ("obstacle grasp", "place spot", "idle pose"):
        assert any(f"names target {target!r}, which this world does not provide" in line for line in found)
    assert not any("names target 'hole'" in line for line in found)  # the skill's own target is everywhere


def test_node_ports_are_checked_at_construction_one_line_naming_node_and_port() -> None:
    with pytest.raises(ValueError, match=r"'Go' \[GoToLinear\]: port 'target' is required"):
        GoToLinear("Go")
    with pytest.raises(ValueError, match=r"'Go' \[GoToLinear\]: no port 'tolerence'"):
        GoToLinear("Go", target="hole", tolerence=0.01)
    with pytest.raises(ValueError, match=r"port 'offset' must be 3 finite numbers \(m\)"):
        GoToLinear("Go", target="hole", offset=(0.0, 0.0))
    with pytest.raises(ValueError, match=r"port 'arm' must be an int >= 0 \(an arm of the scene\), got -1"):
        ApplyForce("F", arm=-1, wrench=(0.0,) * 6)
    with pytest.raises(ValueError, match=r"port 'force' must be a finite number >= 0 \(N\) or None"):
        GripperClose("Grip", force=float("nan"))
    node = GoToLinear("Go", target=np.array([0.5, 0.0, 0.2]), offset=np.zeros(3))
    assert node.ports["target"] == (0.5, 0.0, 0.2) and node.ports["offset"] == (0.0, 0.0, 0.0)  # plain values
    assert [port.name for port in GoToLinear.provided_ports()] == ["arm", "target", "offset", "tolerance", "hold"]


def test_problems_rechecks_ports_edited_after_construction() -> None:
    stiffen = ChangeStiffness("Stiffen", stiffness=(400.0,) * 6)
    stiffen.ports["stiffness"] = (400.0, -1.0)
    inserted = PegInserted("In", depth=0.02)
    root = Sequence("S", [stiffen, inserted])
    inserted.ports["depth"] = "deep"
    found = problems(root)
    assert found == [
        "'Stiffen' [ChangeStiffness]: port 'stiffness' must be 6 finite numbers >= 0 (N/m x3, N m/rad x3), "
        "got (400.0, -1.0)",
        "'In' [PegInserted]: port 'depth' must be a finite number (m), got 'deep'",
    ]


def test_an_unbound_motion_node_says_so_and_setup_says_what_it_needs() -> None:
    tree = BehaviorTree(GoToLinear("Go", target=(0.5, 0.0, 0.3)), now=lambda: 0.0)
    with pytest.raises(RuntimeError, match=r"'Go' \[GoToLinear\] is not bound: call BehaviorTree.setup\(controllers="):
        tree.tick()
    with pytest.raises(ValueError, match=r"'Go' \[GoToLinear\]: setup needs controllers="):
        tree.setup()
    named = BehaviorTree(GoToLinear("Go", target="hole"))
    with pytest.raises(ValueError, match="setup needs targets="):
        named.setup(controllers=[object()])


def test_targets_name_each_place_once_and_say_which_a_scene_has() -> None:
    targets = Targets([*WORLD_TARGETS, *peg_insertion.TARGETS, *WORLD_TARGETS])  # the same definition twice is one
    assert targets.names(SCENES["single-arm"]()) == {"tcp", "hole"}
    assert targets.names(SCENES["dual-arm"]()) == {"tcp", "hole", "idle pose"}
    with pytest.raises(ValueError, match="two different targets are named 'hole'"):
        Targets([*peg_insertion.TARGETS, NamedTarget("hole", "another", lambda robot, arm, p: fixed((0, 0, 0)))])
