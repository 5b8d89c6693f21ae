"""What an episode is for: its randomization, its measurements, its objectives and its result fields.

Contract (the models are dm_control's composer Task and robosuite's reward / _check_success):
the episode loop (`btmg_cli/episode.py`) builds the tree, ticks it, steps the controllers and
the physics, and asks the task everything else, in this order:

- `draw_setup(seed)`: the episode's randomization, from its own numpy Generator, so the same
  seed gives the same setup on every engine;
- `begin(robot, controllers, setup)`: once, after the robot was reset to that setup;
- `measure(robot, succeeded)`: after every tree period's physics (at the tree rate);
- `results(robot)`: the task's result fields, JSON-ready, merged into the episode's result;
- `failure(robot, tree_failed)`: why an episode that did not succeed failed, in one line.

Success itself is the tree's: the task's skill ends in a condition that says it is done.
`objectives` names the two result fields the learner maximizes, the first a reward, the second
a (negative) force objective. A task never imports an engine; it sees the robot interface only.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

from backends.robot_interface import RobotBackend
from backends.scene import EpisodeSetup
from skills.controller import CartesianImpedanceController


class Task(ABC):
    objectives: tuple[str, str]

    @abstractmethod
    def draw_setup(self, seed: int) -> EpisodeSetup: ...

    @abstractmethod
    def begin(
        self, robot: RobotBackend, controllers: Sequence[CartesianImpedanceController], setup: EpisodeSetup
    ) -> None: ...

    @abstractmethod
    def measure(self, robot: RobotBackend, succeeded: bool) -> None: ...

    @abstractmethod
    def results(self, robot: RobotBackend) -> dict[str, Any]: ...

    @abstractmethod
    def failure(self, robot: RobotBackend, tree_failed: bool) -> str: ...
