"""A learning run's settings from what the user gave: a new run's, or a resumed run's with its extension.

`btmg learn` and `btmg experiment` both build their runs with `new_learn_config`, so an
experiment's runs are the runs `btmg learn` makes. `given` maps each setting to what the
command line (or the experiment file) said, None where it said nothing: the scenario's own
learning defaults fill those, then btmg's.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from backends import DEFAULT_BACKEND
from btmg_cli.learning.checkpoint import RunFolder
from btmg_cli.learning.config import CheckpointError, LearnConfig, default_initial
from btmg_cli.scenarios.catalog import learnable_names
from btmg_cli.scenarios.model import Scenario


def new_learn_config(chosen: Scenario, scenarios: Path, given: dict[str, Any]) -> LearnConfig:
    """A new run's settings: those `given` (None: not given), else the scenario's, else btmg's defaults.
    `btmg experiment` builds each of its runs with this too, so they are the runs `btmg learn` makes."""
    learning = chosen.learning
    budget = given["iterations"] or learning.iterations
    evals = given["evals"] or chosen.evaluations
    backend = given["backend"] or DEFAULT_BACKEND
    return LearnConfig(
        scenario=chosen.name,
        scenarios_file=str(Path(scenarios).resolve()),
        backend=backend,
        optimizer=given["optimizer"] or learning.optimizer,
        iterations=budget,
        initial=given["initial"] or default_initial(budget, learning.initial_points),
        evals=evals,
        repetitions=given["repetitions"] or learning.repetitions,
        held_out=learning.held_out_episodes if given["held_out"] is None else given["held_out"],
        min_successes=chosen.success_rule.required(evals),
        success_rule=chosen.success_rule.text,
        success_target=learning.success_target,
        common_seeds=True if given["common_seeds"] is None else given["common_seeds"],
        batch=given["batch"] or 1,
        start_from_hand_set=True if given["start_from_hand_set"] is None else given["start_from_hand_set"],
        seed=given["seed"] or 0,
        parameters=dict(chosen.parameters),
        learnable=learnable_names(chosen),
        physics_rate=chosen.timing.for_engine(backend).physics_rate,
        early_stop=bool(given.get("early_stop")),
    )


# settings a resumed run may grow: no proposal, learning episode or held-out seed depends on how many
# come after it, so the grown run is the run started with the larger value
EXTENDABLE = ("iterations", "repetitions", "held_out")



def resumed_config(config: LearnConfig, given: dict[str, Any], folder: RunFolder) -> LearnConfig:
    """The stored settings, with a larger --iterations, --repetitions or --held-out taken as an extension (written
    by the caller once the checkpoint verified); any other setting given differently is refused, naming it
    (CheckpointError, one line)."""
    stored = config.to_json()
    changed = [
        f"--{name.replace('_', '-')} {value!r} (the run has {stored[name]!r})"
        for name, value in given.items()
        if value is not None and value != stored[name] and not (name in EXTENDABLE and value > stored[name])
    ]
    if changed:
        raise CheckpointError(
            f"--resume: {folder.config}: cannot change " + "; ".join(changed)
            + "; only a larger --iterations, --repetitions or --held-out extends a run"
        )
    extended = {name: given[name] for name in EXTENDABLE if given[name] is not None and given[name] > stored[name]}
    if not extended:
        return config
    return LearnConfig.from_json(stored | extended, "--iterations, --repetitions, --held-out")
