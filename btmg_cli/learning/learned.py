"""What earlier runs left for a new one: a learned pareto.json's parameters, and a recovery history.

Both are input files a user passes back (`btmg run --params`, `--recovery-history`): read within
the bounds of every input file, every problem one line (ScenarioError or HistoryError) naming
the file and the key.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from btmg_cli.files.bounded_input import InputError, decode, parse_json, read_bytes, read_json
from btmg_cli.scenarios.checking import ScenarioError
from skills.parameters import ParameterSpec
from skills.recovery_history import HistoryError, RecoveryHistory


def read_pareto(path: Path) -> Any:
    """A pareto.json's content, read within the bounds of every input file; ScenarioError naming --params."""
    try:
        raw = read_bytes(path, "a learned pareto.json")
    except InputError as error:
        raise ScenarioError(f"--params {error}") from None
    try:
        return parse_json(decode(raw, str(path)), str(path))
    except InputError as error:
        raise ScenarioError(f"--params {path}: not a JSON file ({str(error).removeprefix(f'{path}: ')})") from None


def read_learned_parameters(path: Path, pick: str, specs: tuple[ParameterSpec, ...]) -> dict[str, float]:
    """The parameters of one candidate of a pareto.json; ScenarioError (one line) on bad input."""
    pareto = read_pareto(path)
    candidates = pareto.get("policies") if isinstance(pareto, dict) else None
    if not isinstance(candidates, list) or not candidates:
        raise ScenarioError(f"{path}: policies: expected a non-empty list of learned parameter sets")
    if pick == "best":
        index = pareto.get("best")
        if index is None:
            raise ScenarioError(f"{path}: best: no successful policy was learned; pick one with --pick N")
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(candidates):
            raise ScenarioError(
                f"{path}: best: expected null or an index in [0, {len(candidates) - 1}] of policies, got {index!r}"
            )
    else:
        try:
            index = int(pick)
        except ValueError as error:
            raise ScenarioError(
                f"--pick {pick}: expected best or an index in [0, {len(candidates) - 1}]"
            ) from error
        if not 0 <= index < len(candidates):
            raise ScenarioError(f"--pick {pick}: expected best or an index in [0, {len(candidates) - 1}]")
    values = candidates[index].get("parameters") if isinstance(candidates[index], dict) else None
    if not isinstance(values, dict) or not values:  # an empty table would silently run the hand-set values
        raise ScenarioError(f"{path}: policies[{index}].parameters: expected a non-empty table of parameter values")
    by_name = {spec.name: spec for spec in specs}
    learned = {}
    for name, value in values.items():
        key = f"{path}: policies[{index}].parameters.{name}"
        if name not in by_name:
            raise ScenarioError(f"{key}: unknown parameter; expected one of {', '.join(by_name)}")
        if isinstance(value, bool) or not isinstance(value, int | float) or not by_name[name].contains(value):
            raise ScenarioError(f"{key}: expected {by_name[name].expectation()}, got {value!r}")
        learned[name] = float(value)
    return learned


def learned_elsewhere(path: Path, scenario: str, backend: str) -> list[str]:
    """What differs between where a pareto.json was learned and where it is replayed."""
    try:
        pareto = read_json(path, "a learned pareto.json")
    except InputError:
        return []
    if not isinstance(pareto, dict):
        return []
    found = []
    for key, here in (("scenario", scenario), ("backend", backend)):
        there = pareto.get(key)
        if isinstance(there, str) and there != here:
            found.append(f"on {key} {there}, and is replayed on {here}")
    return found


def read_recovery_history(path: Path) -> RecoveryHistory:
    """The history in `path` (empty if there is none), read within the bounds of every input file."""
    if not path.exists():
        return RecoveryHistory()
    try:
        data = read_json(path, "a recovery history (JSON)")
    except InputError as error:
        raise HistoryError(str(error)) from None
    return RecoveryHistory.from_json(data, str(path))
