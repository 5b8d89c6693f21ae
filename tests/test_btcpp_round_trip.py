"""Every bundled scenario's exported tree, with and without recovery, loads in BehaviorTree.CPP
4.8.2 itself (behaviortreepy) with stand-in leaves of the same IDs and ticks there as in btmg.

The stand-ins are scripted (`tests/btcpp_oracle.py`): each world condition a condition, each
motion node a stateful action, WaitUntil a simple decorator with btmg's semantics; seeded scripts
make both engines walk the same branches, compared step by step. Two things behaviortreepy
0.1.4 cannot express are adapted, the same way for both engines: its `register_simple_*` take no
port list, so the attributes of btmg's own node types are left out (BT.CPP's own nodes keep theirs,
`success_count`, `msec`, which BT.CPP checks); it registers no control nodes, so Backchain, btmg's
planner node, stands as a Fallback of the same children. The stand-ins declare no motion, so the
two engines must agree exactly.
"""

from __future__ import annotations

import random
import re

import pytest

from btmg_cli.scenarios.catalog import load_catalogued_scenarios
from btmg_cli.scenarios.episode import scenario_tree
from skills.behavior_tree import Condition, walk
from skills.node_types import NODES
from skills.tree_xml import tree_to_xml
from tests.btcpp_oracle import TICK, run_btcpp, run_btmg
from tests.conftest import SCENARIOS_FILE

SCENARIOS = load_catalogued_scenarios(SCENARIOS_FILE)


def stand_in_document(name: str, with_recovery: bool) -> tuple[str, dict[str, str], dict[str, str]]:
    """The exported tree as BT.CPP can load it with stand-ins, the stand-ins' kinds by XML ID
    ("Cond" or "Act"), and the same by leaf name."""
    scenario = SCENARIOS[name]
    root, _ = scenario_tree(scenario, scenario.parameters, with_recovery)
    xml = tree_to_xml(root, name)
    stand_ins: dict[str, str] = {}
    leaves: dict[str, str] = {}
    for node in walk(root):
        entry = NODES.of(node)
        if entry is None or entry.builtin or entry.id in ("WaitUntil", "Backchain"):
            continue
        stand_ins[entry.id] = leaves[node.name] = "Cond" if isinstance(node, Condition) else "Act"
    own = "|".join(sorted(stand_ins) + ["Backchain"])
    xml = re.sub(rf'<({own}) name="([^"]*)"[^>]*?(/?>)', r'<\1 name="\2"\3', xml)
    xml = xml.replace("<Backchain ", "<Fallback ").replace("</Backchain>", "</Fallback>")
    return xml, stand_ins, leaves


@pytest.mark.parametrize("with_recovery", [True, False])
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_an_exported_bundled_tree_loads_and_ticks_in_btcpp_as_in_btmg(name, with_recovery):
    xml, stand_ins, leaves = stand_in_document(name, with_recovery)
    assert "<TreeNodesModel>" in xml and "Parallel" in xml  # the model section and BT.CPP's own nodes
    events = 0
    for seed in range(5):
        rng = random.Random(seed)
        scripts = {
            leaf: rng.choices(("SUCCESS", "FAILURE"), (4, 1), k=rng.randint(1, 4)) if kind == "Cond"
            else rng.choices(("SUCCESS", "FAILURE", "RUNNING"), (6, 1, 3), k=rng.randint(1, 4))
            for leaf, kind in leaves.items()
        }  # fmt: skip
        steps = [TICK] * 30
        theirs = run_btcpp(xml, scripts, steps, stand_ins)
        assert run_btmg(xml, scripts, steps, stand_ins) == theirs, f"{name} seed {seed}"
        events += sum(len(step_events) for _, step_events in theirs)
    assert events > 30  # the stand-ins were ticked: the tree ran in BT.CPP
