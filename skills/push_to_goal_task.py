"""PushToGoal's task: where the block starts and how it slides, what is measured, and the two objectives.

Randomization (`Randomization`), from the seed's own numpy Generator, in this order: the block's
start offset from its declared position, uniform in a disc of radius `offset_radius`; its start
yaw, uniform in +-`max_yaw`; its friction coefficient against the table, uniform in
[`friction_min`, `friction_max`] (`EpisodeSetup.obstacle_offsets`, `obstacle_yaws`, `obstacle_frictions`: the
same on every engine). The arm starts at start configuration 0, the box (unused) where the scene
puts it. The skill is not told the friction.

Objectives, sampled once per tree period and summed over an episode:

push reward, per sample:
    success_weight                                  once the tree has succeeded (from then on)
  + proximity_weight * exp(-0.5 (d / proximity_scale)^2) * cos(yaw error)
with d the distance (m) of the block's centre to its goal and the yaw error modulo 90 degrees.

force objective: -force_weight * sum(|Fx| + |Fy| + |Fz|) * tree_dt, the contact force measured
on the peg (the push effort, N s).

Success is the tree's (BlockAtGoal after the retreat: within 10 mm and 10 degrees). The goal's
geometry lives here too (the block by name, its goal pose, its yaw modulo the footprint's
symmetry), since the task measures against it and the tree aims at it.
Trace: per tick the block's distance and yaw error to the goal, the contact force on the peg.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from backends.robot_interface import RobotBackend
from backends.scene import EpisodeSetup, Obstacle, SceneDescription
from skills.controller import CartesianImpedanceController
from skills.task import Metric, Objectives, ResultColumn, Task, TraceColumn, TracePanel, shown

BLOCK = "block"  # the scene's obstacle the skill pushes

GOAL_OFFSET = (0.15, 0.0)  # m, from the block's declared position: the goal's x, y

GOAL_YAW = 0.0  # rad

POSITION_TOLERANCE = 0.010  # m: success

YAW_TOLERANCE = math.radians(10.0)  # rad: success



def block_of(scene: SceneDescription) -> Obstacle:
    """The scene's block (ValueError if it has none)."""
    for obstacle in scene.obstacles:
        if obstacle.name == BLOCK:
            return obstacle
    raise ValueError(f"PushToGoal needs an obstacle named {BLOCK!r} in the scene")


def has_block(scene: SceneDescription) -> bool:
    return any(obstacle.name == BLOCK for obstacle in scene.obstacles)


def goal_position(scene: SceneDescription) -> np.ndarray:
    """The goal of the block's centre (m, world): GOAL_OFFSET from where the scene declares it."""
    x, y, z = block_of(scene).position
    return np.array([x + GOAL_OFFSET[0], y + GOAL_OFFSET[1], z])


def yaw_of(quaternion: np.ndarray) -> float:
    """Yaw (rad about world z) of a (w, x, y, z) quaternion."""
    w, x, y, z = quaternion
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def yaw_error(yaw: float, goal: float, half_size: tuple[float, float, float]) -> float:
    """Smallest turn (rad, signed) from `goal` to `yaw` of a box that looks the same every
    90 degrees (square footprint) or every 180."""
    period = math.pi / 2 if math.isclose(half_size[0], half_size[1]) else math.pi
    return (yaw - goal + period / 2) % period - period / 2


def block_errors(robot: RobotBackend) -> tuple[float, float]:
    """(distance in m of the block's centre to the goal in x, y; |yaw error| in rad)."""
    block = block_of(robot.scene)
    pose = robot.object_pose(BLOCK)
    distance = float(np.hypot(*(pose.position[:2] - goal_position(robot.scene)[:2])))
    return distance, abs(yaw_error(yaw_of(pose.quaternion), GOAL_YAW, block.half_size))



REFERENCE_FORCE = 15.0  # N: the hypervolume reference pushes this hard for the whole episode


@dataclass(frozen=True)
class Randomization:
    """Per-episode randomization of the block: start offset (disc), start yaw, friction against the table."""

    offset_radius: float = 0.015  # m
    max_yaw: float = math.radians(8.0)  # rad
    friction_min: float = 0.3  # against the table, drawn uniformly between these
    friction_max: float = 0.6


@dataclass(frozen=True)
class ObjectiveWeights:
    success_weight: float = 10.0  # per sample once succeeded
    proximity_weight: float = 1.0  # per sample at the goal
    proximity_scale: float = 0.03  # m
    force_weight: float = 1.0


def draw_setup(randomization: Randomization, seed: int) -> EpisodeSetup:
    rng = np.random.default_rng(seed)
    r = randomization
    radius = r.offset_radius * math.sqrt(rng.uniform())
    angle = rng.uniform(0.0, 2 * math.pi)
    yaw = rng.uniform(-r.max_yaw, r.max_yaw)
    friction = rng.uniform(r.friction_min, r.friction_max)
    return EpisodeSetup(
        box_offset=(0.0, 0.0),
        start_configuration=0,
        obstacle_offsets=((radius * math.cos(angle), radius * math.sin(angle)),),
        obstacle_yaws=(float(yaw),),
        obstacle_frictions=(float(friction),),
    )


class PushToGoalTask(Task):
    """The block on the table pushed to its goal: measured on the block's pose and the peg's contact."""

    objectives = Objectives(
        reward="push_reward",
        objective="force_objective",
        cost="force_cost",
        measured="contact_force_integral",
        reward_label="push reward (sum over 10 Hz samples), higher is better",
        cost_label="force cost (weighted): force_weight x contact-force integral in N s, lower is gentler",
        measured_label="contact-force integral (N s)",
        success_verb="at goal",
    )
    objectives_help = (
        "push_to_goal: push reward, to maximize, a sum over the episode's 10 Hz samples of success_weight [10]"
        " once the block is at its goal + proximity_weight [1] x exp(-(d / proximity_scale [0.03 m])^2 / 2) x"
        " cos(yaw error), d (m) the block centre's distance to its goal; force cost, to minimize: force_weight"
        " [1] x the time integral of |Fx|+|Fy|+|Fz| measured on the peg (N s)."
    )
    result_columns = (
        ResultColumn("block mm", lambda r: f"{r['block_offset'][0] * 1000:+.1f},{r['block_offset'][1] * 1000:+.1f}"),
        ResultColumn("yaw0 deg", shown("block_start_yaw", 180.0 / math.pi)),
        ResultColumn("mu", shown("block_friction", digits=2)),
        ResultColumn("d mm", shown("goal_distance", 1000.0)),
        ResultColumn("yaw deg", shown("yaw_error", 180.0 / math.pi)),
        ResultColumn("F N s", shown("contact_force_integral")),
        ResultColumn("reward", shown("push_reward")),
        ResultColumn("force", shown("force_objective")),
    )
    result_legend = (
        "block: its start offset; yaw0: its start yaw; mu: its friction against the table; d and yaw: its"
        " distance and yaw error to the goal at the end; F: measured contact force on the peg |Fx|+|Fy|+|Fz|"
        " integrated over time; reward and force: the two objectives."
    )
    comparison_metrics = (
        Metric("mean_goal_distance", "mean final distance to goal", "goal_distance", "mean_of_known", 1000.0, "mm"),
        Metric("mean_yaw_error", "mean final yaw error", "yaw_error", "mean_of_known", 180.0 / math.pi, "deg"),
        Metric("mean_contact_force", "mean contact force (N)", "contact_force_integral", "per_simulated_second"),
        Metric("max_contact_force", "max contact force (N)", "max_contact_force", "max"),
        Metric("mean_push_reward", "mean push reward", "push_reward", "mean"),
        Metric("mean_force_objective", "mean force objective", "force_objective", "mean"),
    )
    trace_columns = (
        TraceColumn("goal_distance_m", "m", "horizontal distance of the block's centre to its goal"),
        TraceColumn("yaw_error_rad", "rad", "the block's yaw error to the goal, modulo its symmetry"),
        TraceColumn("block_x_m", "m", "the block's centre, x (world)"),
        TraceColumn("block_y_m", "m", "the block's centre, y"),
        TraceColumn("contact_force_n", "N", "magnitude of the contact force on the peg"),
    )
    trace_panels = (
        TracePanel("goal_distance_m", "block distance to goal", 1000.0, "mm", POSITION_TOLERANCE, "success 10 mm"),
        TracePanel("yaw_error_rad", "block yaw error", 180.0 / math.pi, "deg", YAW_TOLERANCE, "success 10 deg"),
        TracePanel("contact_force_n", "contact force on the peg", 1.0, "N"),
    )

    def __init__(
        self,
        scene: SceneDescription,
        sample_dt: float,
        randomization: Randomization | None = None,
        weights: ObjectiveWeights | None = None,
    ) -> None:
        block_of(scene)  # ValueError now, not in the first episode
        self.scene = scene
        self.sample_dt = sample_dt
        self.randomization = randomization or Randomization()
        self.weights = weights or ObjectiveWeights()
        self.setup = EpisodeSetup((0.0, 0.0), 0)
        self.begin_values()

    @classmethod
    def for_scenario(cls, scene: SceneDescription, scenario: Any) -> PushToGoalTask:
        return cls(scene, scenario.timing.tree_dt, scenario.randomization, scenario.objectives)

    def draw_setup(self, seed: int) -> EpisodeSetup:
        return draw_setup(self.randomization, seed)

    def hypervolume_reference(self, episode_duration: float) -> tuple[float, float]:
        return 0.0, self.weights.force_weight * REFERENCE_FORCE * episode_duration

    def begin_values(self) -> None:
        self.push_reward = 0.0
        self.contact_force_integral = 0.0
        self.max_contact_force = 0.0
        self.best_goal_distance = math.inf

    def begin(
        self,
        robot: RobotBackend,
        controllers: Sequence[CartesianImpedanceController],
        setup: EpisodeSetup,
        parameters: Mapping[str, float],
    ) -> None:
        self.setup = setup
        self.begin_values()

    def _errors(self, robot: RobotBackend) -> tuple[float, float]:
        """(distance m, signed yaw error rad) of the block to its goal."""
        pose = robot.object_pose(BLOCK)
        distance = float(np.hypot(*(pose.position[:2] - goal_position(self.scene)[:2])))
        return distance, yaw_error(yaw_of(pose.quaternion), 0.0, block_of(self.scene).half_size)

    def measure(self, robot: RobotBackend, succeeded: bool) -> None:
        w = self.weights
        distance, yaw = self._errors(robot)
        self.best_goal_distance = min(self.best_goal_distance, distance)
        reward = w.proximity_weight * math.exp(-0.5 * (distance / w.proximity_scale) ** 2) * math.cos(yaw)
        if succeeded:
            reward += w.success_weight
        self.push_reward += reward
        force = robot.peg_contact_wrench()[:3]
        self.contact_force_integral += float(np.abs(force).sum()) * self.sample_dt
        self.max_contact_force = max(self.max_contact_force, float(np.linalg.norm(force)))

    @property
    def force_objective(self) -> float:
        return -self.weights.force_weight * self.contact_force_integral

    def results(self, robot: RobotBackend) -> dict[str, Any]:
        distance, yaw = self._errors(robot)
        pose = robot.object_pose(BLOCK)
        values: dict[str, Any] = {
            "block_offset": self.setup.obstacle_offsets[0] if self.setup.obstacle_offsets else (0.0, 0.0),  # m
            "block_start_yaw": self.setup.obstacle_yaws[0] if self.setup.obstacle_yaws else 0.0,  # rad
            "block_friction": self.setup.obstacle_frictions[0] if self.setup.obstacle_frictions else None,
            "block_position": tuple(float(v) for v in pose.position),  # m, at the end
            "goal_distance": distance,  # m, at the end
            "yaw_error": abs(yaw),  # rad, at the end
            "best_goal_distance": self.best_goal_distance,  # m, the nearest any sample came
            "contact_force_integral": self.contact_force_integral,  # N s, |Fx|+|Fy|+|Fz| on the peg
            "max_contact_force": self.max_contact_force,  # N
            "push_reward": self.push_reward,
            "force_objective": self.force_objective,
        }
        return {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in values.items()}

    def trace_fields(self, robot: RobotBackend) -> dict[str, float]:
        distance, yaw = self._errors(robot)
        position = robot.object_pose(BLOCK).position
        return {
            "goal_distance_m": distance,
            "yaw_error_rad": yaw,
            "block_x_m": float(position[0]),
            "block_y_m": float(position[1]),
            "contact_force_n": float(np.linalg.norm(robot.peg_contact_wrench()[:3])),
        }

    def overlay_lines(self, robot: RobotBackend) -> list[str]:
        distance, yaw = self._errors(robot)
        return [f"block to goal: {distance * 1000:.1f} mm, {math.degrees(abs(yaw)):.1f} deg"]

    def failure(self, robot: RobotBackend, tree_failed: bool) -> str:
        distance, yaw = block_errors(robot)
        where = f"block {distance * 1000:.1f} mm and {math.degrees(yaw):.1f} deg from the goal"
        needs = f"(needs {POSITION_TOLERANCE * 1000:.0f} mm, {math.degrees(YAW_TOLERANCE):.0f} deg)"
        return f"{'the tree failed' if tree_failed else 'not at the goal within the episode'}: {where} {needs}"
