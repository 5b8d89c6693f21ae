"""PegInsertion's task: where the box is, what is measured on the peg, and the paper's two objectives.

Randomization: the box's x/y offset from a truncated Gaussian (each axis redrawn until inside
the truncation) and one of the start configurations, from the seed's own numpy Generator; with
`obstacle_masses`, then each obstacle's mass, one of those, uniformly (drawn last, so every
other draw of a seed is what it is without them).

Objectives, sampled once per tree period (10 Hz) and summed over an episode:

insertion reward, per sample:
    success_weight                                  once the tree has succeeded (from then on)
  + goal_proximity_weight * exp(-0.5 / 0.4^2 * (d^2 + 0.25))
  + box_distance_weight / (2 * (d + 0.006))
with d the distance (m) from the peg tip to its fully inserted position in the box *where it
really is*.

force objective: -force_weight * sum(|Fx| + |Fy| + |Fz|) * tree_dt, the contact force measured
on the peg (not the commanded wrench, which is reported separately). With the defaults
(weight 10, 10 Hz) it equals the plain per-sample sum of the reference. In the recovery
scenarios the force the free arm commands (a push) is added: a recovery that presses harder
than it needs to pays for it, which is what lets the push force be learned.

Trace (`btmg run --trace`): per tick the insertion depth, the lateral error to the hole axis
and the contact wrench on the peg, the same readings the measurements integrate; the figure
draws depth, lateral error and contact force.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from backends.robot_interface import RobotBackend
from backends.scene import EpisodeSetup, SceneDescription
from skills.controller import CartesianImpedanceController
from skills.motion_nodes import insertion_depth, lateral_error, peg_tip
from skills.task import Metric, Objectives, ResultColumn, Task, TraceColumn, TracePanel, shown

# hypervolume reference: no reward, and the force cost of pressing this hard for the whole episode
REFERENCE_FORCE = 20.0  # N


@dataclass(frozen=True)
class Randomization:
    """Per-episode randomization: box offset (truncated Gaussian), start configurations, obstacle masses."""

    box_offset_sigma: float = 0.008
    box_offset_truncation: float = 3.0
    start_configurations: tuple[int, ...] = (0, 1, 2, 3, 4)
    obstacle_masses: tuple[float, ...] = ()  # kg: each obstacle's mass is one of these per episode; (): declared


@dataclass(frozen=True)
class ObjectiveWeights:
    """Weights of the reward terms."""

    success_weight: float = 10.0
    goal_proximity_weight: float = 50.0
    box_distance_weight: float = 0.15
    force_weight: float = 10.0


def draw_setup(randomization: Randomization, seed: int, obstacles: int = 0) -> EpisodeSetup:
    """Episode `seed` of a scene with `obstacles` obstacles."""
    rng = np.random.default_rng(seed)
    r = randomization
    limit = r.box_offset_truncation * r.box_offset_sigma
    offset = [0.0, 0.0]
    for axis in range(2):
        value = rng.normal(0.0, r.box_offset_sigma) if r.box_offset_sigma > 0 else 0.0
        while abs(value) > limit:
            value = rng.normal(0.0, r.box_offset_sigma)
        offset[axis] = float(value)
    start = int(r.start_configurations[rng.integers(len(r.start_configurations))])
    masses = None
    if r.obstacle_masses and obstacles:
        masses = tuple(float(r.obstacle_masses[rng.integers(len(r.obstacle_masses))]) for _ in range(obstacles))
    return EpisodeSetup(box_offset=(offset[0], offset[1]), start_configuration=start, obstacle_masses=masses)


def finite_or_none(value: Any) -> Any:
    return None if isinstance(value, float) and not math.isfinite(value) else value


class PegInsertionTask(Task):
    """The peg in the hole: measured on the free or welded peg's tip, against the real box."""

    objectives = Objectives(
        reward="insertion_reward",
        objective="force_objective",
        cost="force_cost",
        measured="contact_force_integral",
        reward_label="insertion reward (sum over 10 Hz samples), higher is better",
        cost_label="force cost (weighted): force_weight x contact-force integral in N s, lower is gentler",
        measured_label="contact-force integral (N s)",
        success_verb="inserted",
    )
    objectives_help = (
        "Objectives (docs/learning.md, Objectives), with the scenario's weights (baseline's in brackets): insertion"
        " reward, to maximize, a sum over the episode's 10 Hz samples of success_weight [10] once inserted +"
        " goal_proximity_weight [50] x exp(-(d^2 + 0.25) / 0.32) + box_distance_weight [0.15] / (2 (d + 0.006)),"
        " d (m) the distance of the peg tip to its fully inserted position in the real box; dimensionless, about"
        " 23 per sample with the peg on the box top and 45 fully inserted, so ~4200 for an 18 s episode that"
        " never inserts and ~6900 for one that inserts at 4 s. Force cost, to minimize: force_weight [10] x"
        " the time integral of |Fx|+|Fy|+|Fz| measured on the peg (N s), plus that of the force a recovery"
        " commands; 10 x 6.4 N s = 64 for the hand-set insertion of seed 0. The force objective of the paper"
        " is minus the force cost."
    )
    result_columns = (
        ResultColumn("start", lambda r: str(r["start_configuration"])),
        ResultColumn("box mm", lambda r: f"{r['box_offset'][0] * 1000:+.1f},{r['box_offset'][1] * 1000:+.1f}"),
        ResultColumn("depth mm", shown("insertion_depth", 1000.0)),
        ResultColumn("F N s", shown("contact_force_integral")),
        ResultColumn("cmd N s", shown("commanded_force_integral")),
        ResultColumn("reward", shown("insertion_reward")),
        ResultColumn("force", shown("force_objective")),
    )
    result_legend = (
        "start: start configuration; box: its offset from the nominal position; depth: of the tip below the"
        " box top at the end; F: measured contact force |Fx|+|Fy|+|Fz| integrated over time; cmd: the same of"
        " the commanded wrench; reward and force: the two objectives."
    )
    comparison_metrics = (
        Metric("mean_insertion_depth", "mean insertion depth", "insertion_depth", "mean_of_known", 1000.0, "mm"),
        Metric("mean_contact_force", "mean contact force (N)", "contact_force_integral", "per_simulated_second"),
        Metric("max_contact_force", "max contact force (N)", "max_contact_force", "max"),
        Metric("mean_insertion_reward", "mean insertion reward", "insertion_reward", "mean"),
        Metric("mean_force_objective", "mean force objective", "force_objective", "mean"),
    )

    trace_columns = (
        TraceColumn("insertion_depth_m", "m", "peg tip below the box's top face (negative: above it)"),
        TraceColumn("lateral_error_m", "m", "horizontal distance from the peg tip to the hole axis"),
        TraceColumn("contact_fx_n", "N", "contact force on the peg, x (world)"),
        TraceColumn("contact_fy_n", "N", "contact force on the peg, y"),
        TraceColumn("contact_fz_n", "N", "contact force on the peg, z"),
        TraceColumn("contact_tx_nm", "N m", "contact torque on the peg about its tip, x"),
        TraceColumn("contact_ty_nm", "N m", "contact torque on the peg about its tip, y"),
        TraceColumn("contact_tz_nm", "N m", "contact torque on the peg about its tip, z"),
        TraceColumn("contact_force_n", "N", "magnitude of the contact force on the peg"),
    )
    WRENCH_COLUMNS = tuple(column.name for column in trace_columns[2:8])

    def __init__(
        self,
        scene: SceneDescription,
        randomization: Randomization,
        weights: ObjectiveWeights,
        required_depth: float,
        sample_dt: float,
    ) -> None:
        self.scene = scene
        self.randomization = randomization
        self.weights = weights
        self.required_depth = required_depth
        self.sample_dt = sample_dt
        self.begin_values(EpisodeSetup((0.0, 0.0), 0), np.zeros(3))

    @classmethod
    def for_scenario(cls, scene: SceneDescription, scenario: Any) -> PegInsertionTask:
        values = scenario.randomization, scenario.objectives, scenario.insertion_depth
        return cls(scene, *values, scenario.timing.tree_dt)

    def draw_setup(self, seed: int) -> EpisodeSetup:
        return draw_setup(self.randomization, seed, len(self.scene.obstacles))

    def hypervolume_reference(self, episode_duration: float) -> tuple[float, float]:
        return 0.0, self.weights.force_weight * REFERENCE_FORCE * episode_duration

    def begin_values(self, setup: EpisodeSetup, goal: np.ndarray) -> None:
        self.setup = setup
        self.goal = goal
        self.insertion_reward = 0.0
        self.contact_force_integral = 0.0
        self.commanded_force_integral = 0.0
        self.recovery_force_integral = 0.0
        self.max_contact_force = 0.0
        self.max_insertion_depth = -math.inf

    def begin(
        self,
        robot: RobotBackend,
        controllers: Sequence[CartesianImpedanceController],
        setup: EpisodeSetup,
        parameters: Mapping[str, float],
    ) -> None:
        self.peg_arm = controllers[0]
        self.helpers = list(controllers[1:])  # a free arm's commanded force counts in the force objective
        self.begin_values(setup, setup.hole_goal(self.scene))

    def measure(self, robot: RobotBackend, succeeded: bool) -> None:
        self.max_insertion_depth = max(self.max_insertion_depth, insertion_depth(robot))
        w = self.weights
        d = float(np.linalg.norm(peg_tip(robot) - self.goal))
        reward = w.goal_proximity_weight * math.exp(-0.5 / 0.4**2 * (d * d + 0.25))
        reward += w.box_distance_weight / (2.0 * (d + 0.006))
        if succeeded:
            reward += w.success_weight
        self.insertion_reward += reward
        force = robot.peg_contact_wrench()[:3]
        self.contact_force_integral += float(np.abs(force).sum()) * self.sample_dt
        self.commanded_force_integral += float(np.abs(self.peg_arm.wrench[:3]).sum()) * self.sample_dt
        recovery_force = sum(float(np.abs(helper.wrench[:3]).sum()) for helper in self.helpers)
        self.recovery_force_integral += recovery_force * self.sample_dt
        self.max_contact_force = max(self.max_contact_force, float(np.linalg.norm(force)))

    @property
    def force_objective(self) -> float:
        return -self.weights.force_weight * (self.contact_force_integral + self.recovery_force_integral)

    def results(self, robot: RobotBackend) -> dict[str, Any]:
        """JSON-ready: a value that does not exist (no tick measured, a diverged state) is None."""
        values = {
            "box_offset": self.setup.box_offset,
            "start_configuration": self.setup.start_configuration,
            "insertion_depth": insertion_depth(robot),  # m below the box top at the end (negative: above)
            "max_insertion_depth": self.max_insertion_depth,  # m
            "contact_force_integral": self.contact_force_integral,  # N s, |Fx|+|Fy|+|Fz| measured on the peg
            "commanded_force_integral": self.commanded_force_integral,  # N s, of the superimposed wrench
            "recovery_force_integral": self.recovery_force_integral,  # N s, commanded by the free arm
            "max_contact_force": self.max_contact_force,  # N, largest |F| sample
            "final_goal_distance": float(np.linalg.norm(peg_tip(robot) - self.goal)),  # m
            "insertion_reward": self.insertion_reward,
            "force_objective": self.force_objective,
        }
        if self.setup.obstacle_masses is not None:  # drawn for this episode: what the robot was not told
            values["obstacle_masses"] = self.setup.obstacle_masses  # kg, in the scene's obstacle order
        return {name: finite_or_none(value) for name, value in values.items()}

    @property
    def trace_panels(self) -> tuple[TracePanel, ...]:
        """Depth from 30 mm above the box top (the approach from 0.3 m above is cut off), lateral
        error up to the hole's radius (beyond it the peg is not over the hole at all)."""
        clearance = (self.scene.box.hole_diameter - self.scene.peg.diameter) / 2
        hole_radius = self.scene.box.hole_diameter / 2
        return (
            TracePanel(
                "insertion_depth_m", "insertion depth", 1000.0, "mm",
                self.required_depth, f"required depth {self.required_depth * 1000:.0f} mm", (-0.03, None),
            ),
            TracePanel(
                "lateral_error_m", "lateral error to the hole axis", 1000.0, "mm",
                clearance, f"radial clearance {clearance * 1000:.1f} mm", (0.0, hole_radius),
            ),
            TracePanel("contact_force_n", "contact force on the peg", 1.0, "N"),
        )  # fmt: skip

    def trace_fields(self, robot: RobotBackend) -> dict[str, float]:
        wrench = robot.peg_contact_wrench()
        fields = {"insertion_depth_m": insertion_depth(robot), "lateral_error_m": lateral_error(robot)}
        fields.update(zip(self.WRENCH_COLUMNS, wrench.tolist(), strict=True))
        fields["contact_force_n"] = float(np.linalg.norm(wrench[:3]))
        return fields

    def overlay_lines(self, robot: RobotBackend) -> list[str]:
        return [f"peg contact force: {float(np.linalg.norm(robot.peg_contact_wrench()[:3])):.1f} N"]

    def failure(self, robot: RobotBackend, tree_failed: bool) -> str:
        if tree_failed:
            return "the tree failed"
        depth = insertion_depth(robot)
        where = f"tip {abs(depth) * 1000:.1f} mm {'below' if depth >= 0 else 'above'} the box top"
        return (
            f"not inserted within the episode: {where}, {lateral_error(robot) * 1000:.1f} mm from the hole axis"
            f" (needs {self.required_depth * 1000:.0f} mm deep)"
        )
