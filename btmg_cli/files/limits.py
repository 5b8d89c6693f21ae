"""The upper bounds of everything a user gives btmg: counts, seeds, workers, and what files may hold.

Contract: every count on the command line (typer's `max=`) and in a file (scenario, experiment,
config.json) is checked against these bounds before any work, and a refusal is one line naming
the option or file and key, the bound and the value. The bounds are documented in docs/limits.md
and docs/reproducibility.md's errors section; a test reads them from here.

Why bounds at all: without them a typo (`--episodes 1000000000000`) ends in a MemoryError or an
OverflowError after minutes, or in a run that can never finish; with them it ends at once, in one
line. They are far above any study the paper runs (10 repetitions x (40 x 5 + 100) episodes per run).
"""

from __future__ import annotations

MAX_COUNT = 1_000_000  # episodes, iterations, evals, repetitions, initial, batch, held-out, transfer episodes
MAX_REPETITIONS = 1_000  # per learning run: each has its own optimizer state and progress line
MAX_WORKERS = 1_024  # processes or Ray actors running episodes
MAX_SEED = 2**63 - 1  # every seed, and every episode's seed (run's seed + i)
MAX_EPISODES_PER_RUN = 1_000_000  # a learning run's repetitions x (iterations x evals + held-out)
MAX_TRANSFER_EPISODES = 1_000_000  # a study's transfer matrix: policies x engines x transfer episodes

# what a file btmg reads may hold (btmg_cli/files/bounded_input.py)
MAX_FILE_BYTES = 1 << 20  # a scenario, experiment, pareto.json, config.json or recovery-history file
MAX_NESTING = 32  # arrays and tables (objects) inside each other
MAX_ELEMENTS = 200_000  # values in one document (or one checkpoint line)
MAX_INTEGER_DIGITS = 30  # an integer in a file: seeds are at most 19 digits
MAX_NAME_LENGTH = 64  # a scenario name, which becomes part of file names


class LimitError(ValueError):
    """A value above its bound; `str()` is one line naming where it came from, the bound and the value."""


def check_count(value: int, where: str, limit: int, what: str = "") -> None:
    """LimitError if `value` exceeds `limit`; `what` says what the bound counts, when it is a product."""
    if value > limit:
        counted = f" ({what})" if what else ""
        raise LimitError(f"{where}: {value:,}{counted} is above the limit of {limit:,}")


def run_episodes(repetitions: int, iterations: int, evals: int, held_out: int) -> int:
    """The episodes a learning run spends: every evaluation's, and its race's held-out ones."""
    return repetitions * (iterations * evals + held_out)
