"""The layering a new skill relies on: the generic layers read a task's results by declared names."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
GENERIC = [
    "scenarios/episode.py", "execution/executors.py", "execution/ray_cluster.py", "learning/learner.py",
    "learning/race.py", "learning/optimizers.py", "learning/pareto.py", "observation/engine_comparison.py",
    "learning/success_rates.py", "observation/trace.py", "observation/trace_plot.py",
]  # fmt: skip
SKILL_WORDS = re.compile(r"peg|hole|insert|box_offset|contact_force", re.IGNORECASE)


@pytest.mark.parametrize("module", GENERIC)
def test_generic_layers_name_no_skill(module):
    source = (ROOT / "btmg_cli" / module).read_text()
    found = sorted({m.group(0).lower() for m in SKILL_WORDS.finditer(source)})
    assert not found, f"btmg_cli/{module} names {found}: that belongs to the skill's task"
