"""Progress of long work, reported through a callback: the library prints nothing itself.

Contract: work that takes more than a moment (episodes, engines of a comparison, a video's
frames) takes an optional `OnProgress` and calls it with a `Step` whenever it advances: first
with `done = 0` before anything slow starts (so a display shows at once), then as work
completes. `task` is a stable key (one display line per key), `total` what `done` counts up to
in `unit`, `note` what is happening now. Calls come from the thread doing the work; a callback
must be cheap (the command line's draws at most ten times a second, btmg_cli/commands/progress.py).
Reporting never changes a result: it only reads clocks and counters.

`first_run_compiles()` says whether numba's on-disk cache lacks the compiled controller, so the
first episode of this process spends about 10 s compiling it (skills/impedance_kernel.py).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from backends.robot_interface import RobotBackend


@dataclass(frozen=True)
class Step:
    task: str  # a stable key: "episodes", "mujoco", "video"
    done: float
    total: float | None  # None: not known yet
    unit: str = ""  # what done and total count: "episodes", "sim s", "frames"
    note: str = ""  # what is happening now, e.g. "episode 2/5, seed 1"


OnProgress = Callable[[Step], None]


def episode_clock(
    on_progress: OnProgress, task: str, index: int, episodes: int, duration: float, note: str
) -> Callable[[RobotBackend], None]:
    """An `after_tick` hook reporting episode `index` (0-based) of `episodes`, each `duration`
    simulated seconds long, as simulated seconds of the whole run."""

    def tick(robot: RobotBackend) -> None:
        on_progress(Step(task, index * duration + min(robot.time, duration), episodes * duration, "sim s", note))

    return tick


def first_run_compiles() -> bool:
    """Whether numba has no compiled controller on disk for this source: then the first episode
    compiles it (about 10 s) before it moves; afterwards every process loads it from the cache."""
    from skills.impedance_kernel import cached_on_disk

    return not cached_on_disk()
