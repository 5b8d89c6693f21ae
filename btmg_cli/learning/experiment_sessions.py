"""The sessions of an experiment folder (`sessions.jsonl`): when each `btmg experiment` started and how
long it took, across interruptions and resumes; what the report's timings read."""

from __future__ import annotations

import datetime
import time
from pathlib import Path
from typing import Any

from btmg_cli.learning.checkpoint import RunFolder
from btmg_cli.learning.config import CheckpointError


def session_start(out: Path) -> dict[str, Any]:
    sessions = read_sessions(out)
    started = {"session": len(sessions), "started": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")}
    RunFolder.append(out / "sessions.jsonl", started)
    return started | {"clock": time.perf_counter()}


def session_end(out: Path, started: dict[str, Any]) -> None:
    seconds = round(time.perf_counter() - started["clock"], 3)
    RunFolder.append(out / "sessions.jsonl", {"session": started["session"], "seconds": seconds})


def session_check(record: Any, where: str) -> None:
    """A line of sessions.jsonl: a session's index, and when it started or how long it took."""
    if not isinstance(record, dict) or isinstance(record.get("session"), bool) or not isinstance(
        record.get("session"), int
    ) or record["session"] < 0:
        raise CheckpointError(f"{where}: session: expected an index >= 0 (a line btmg experiment wrote)")
    seconds = record.get("seconds")
    if "seconds" in record and (
        isinstance(seconds, bool) or not isinstance(seconds, int | float) or not 0 <= seconds < float("inf")
    ):
        raise CheckpointError(f"{where}: seconds: expected a finite number >= 0")
    if "started" in record and not isinstance(record["started"], str):
        raise CheckpointError(f"{where}: started: expected a date and time (a string)")


def read_sessions(out: Path) -> list[dict[str, Any]]:
    """One entry per session: when it started and, if it finished, how long it took."""
    sessions: dict[int, dict[str, Any]] = {}
    for line in RunFolder.read(out / "sessions.jsonl", session_check):
        sessions.setdefault(line["session"], {"seconds": None}).update(line)
    return [sessions[k] for k in sorted(sessions)]
