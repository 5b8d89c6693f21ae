"""One rollout: a scenario's tree on a backend with one parameter set and one seed.

The seed draws the domain randomization (box x/y offset from a truncated Gaussian, one of the
start configurations) from its own numpy Generator, so the same (scenario, backend,
parameters, seed) gives a bit-identical result, and every backend meets the same boxes.

Loop: the tree ticks at the tree rate; between ticks each arm's controller runs its control
periods, all arms' torques (one array) held for the physics steps of one period. Objectives are sampled after
every tree period (see `objectives.py`). After the tree succeeds it is no longer ticked: the
controller keeps holding and the episode runs to its end, so an early success earns more.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from backends import make_backend
from backends.robot_interface import RobotBackend
from backends.scene import SCENES, EpisodeSetup, SceneDescription
from btmg_cli.objectives import ObjectiveAccumulator
from btmg_cli.scenarios import Scenario
from recovery import RECOVERIES
from recovery.production import build_production
from skills.behavior_tree import BehaviorTree, Status, walk
from skills.controller import CartesianImpedanceController, ControllerSettings
from skills.motion_nodes import insertion_depth, lateral_error, peg_tip
from skills.registry import SKILLS

DIVERGED_DISTANCE = 3.0  # m from the base: the simulation blew up


def draw_setup(scenario: Scenario, seed: int) -> EpisodeSetup:
    """The randomization of episode `seed`: box offset (truncated Gaussian) and start configuration."""
    rng = np.random.default_rng(seed)
    r = scenario.randomization
    limit = r.box_offset_truncation * r.box_offset_sigma
    offset = [0.0, 0.0]
    for axis in range(2):
        value = rng.normal(0.0, r.box_offset_sigma) if r.box_offset_sigma > 0 else 0.0
        while abs(value) > limit:
            value = rng.normal(0.0, r.box_offset_sigma)
        offset[axis] = float(value)
    start = int(r.start_configurations[rng.integers(len(r.start_configurations))])
    return EpisodeSetup(box_offset=(offset[0], offset[1]), start_configuration=start)


@dataclass
class EpisodeResult:
    scenario: str
    backend: str
    seed: int
    parameters: dict[str, float]
    box_offset: tuple[float, float]
    start_configuration: int
    success: bool
    time_to_success: float | None  # s
    insertion_depth: float  # m below the box top at the end (negative: above)
    max_insertion_depth: float  # m
    contact_force_integral: float  # N s, of |Fx|+|Fy|+|Fz| measured on the peg
    commanded_force_integral: float  # N s, of the superimposed wrench's force
    recovery_force_integral: float  # N s, of the force the free arm commanded (a push)
    recoveries_run: list[str]  # recovery subtrees that were ticked, in tree order
    max_contact_force: float  # N, largest |F| sample
    final_goal_distance: float  # m, peg tip to the bottom of the (real) hole
    insertion_reward: float
    force_objective: float
    failure_reason: str | None
    tree_status: str
    simulated_time: float  # s
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


class EpisodeRunner:
    """Keeps one backend and its controllers for many episodes of a scenario (models are built once).

    `with_recovery=False` runs the production skill alone, without the recovery subtrees, in the
    same scene: how a scenario shows that its recovery is necessary.
    """

    def __init__(
        self,
        scenario: Scenario,
        backend_name: str,
        scene: SceneDescription | None = None,
        with_recovery: bool = True,
    ) -> None:
        self.scenario = scenario
        self.scene = scene or SCENES[scenario.scene]()
        self.timing = scenario.timing
        self.with_recovery = with_recovery
        self.robot: RobotBackend = make_backend(backend_name, self.scene, self.timing.physics_dt)
        self.torques = np.zeros((len(self.robot.arm_names), 7))
        self.controllers = [
            CartesianImpedanceController(state, self.timing.controller_dt, ControllerSettings(), torque=self.torques[i])
            for i, state in enumerate(self.robot.states)
        ]
        self.controller = self.controllers[0]  # the peg arm's
        self.skill = SKILLS[scenario.skill]
        self.recovery_labels = {RECOVERIES[name].label for name in scenario.recoveries}
        self.tree: BehaviorTree | None = None

    def build_tree(self, parameters: dict[str, float]) -> BehaviorTree:
        root = self.skill.build(self.controller, self.robot, parameters, self.scenario.insertion_depth)
        recoveries = self.scenario.recoveries if self.with_recovery else ()
        root = build_production(root, self.controllers, self.robot, parameters, recoveries)
        return BehaviorTree(root, now=lambda: self.robot.time)

    def run(
        self,
        seed: int,
        parameters: dict[str, float] | None = None,
        after_tick: Callable[[RobotBackend], None] | None = None,
    ) -> EpisodeResult:
        """One episode. `after_tick` (if given) sees the robot after every tree period's physics:
        how a test or a trace watches an episode without copying this loop."""
        scenario, robot, controller, timing = self.scenario, self.robot, self.controller, self.timing
        params = dict(scenario.parameters if parameters is None else parameters)
        setup = draw_setup(scenario, seed)
        robot.reset(setup)
        for arm_controller in self.controllers:
            arm_controller.reset()
        self.tree = tree = self.build_tree(params)
        goal = setup.hole_goal(self.scene)
        objectives = ObjectiveAccumulator(scenario.objectives, timing.tree_dt)
        ticks = int(round(scenario.episode_duration * timing.tree_rate))
        periods = timing.control_steps_per_tick
        substeps = timing.physics_steps_per_control
        steps, torques, advance = [c.step for c in self.controllers], self.torques, robot.advance
        helpers = self.controllers[1:]  # a free arm's commanded force counts in the force objective
        status = Status.RUNNING
        time_to_success: float | None = None
        max_depth = -math.inf
        failure: str | None = None
        for _ in range(ticks):
            if status is Status.RUNNING:
                status = tree.tick()
                if status is Status.SUCCESS:
                    time_to_success = robot.time
            for _ in range(periods):
                for step in steps:
                    step()
                advance(torques, substeps)
            if not all(np.isfinite(s.buffer).all() for s in robot.states) or any(
                np.linalg.norm(s.tcp_position) > DIVERGED_DISTANCE for s in robot.states
            ):
                failure = f"simulation diverged at t = {robot.time:.2f} s"
                break
            if after_tick is not None:
                after_tick(robot)
            depth = insertion_depth(robot)
            max_depth = max(max_depth, depth)
            objectives.sample(
                succeeded=time_to_success is not None,
                tip_to_goal=float(np.linalg.norm(peg_tip(robot) - goal)),
                contact_wrench=robot.peg_contact_wrench(),
                commanded_wrench=controller.wrench,
                recovery_force=sum(float(np.abs(helper.wrench[:3]).sum()) for helper in helpers),
            )
        success = time_to_success is not None and failure is None
        depth = insertion_depth(robot)
        if not success and failure is None:
            failure = _why_not_inserted(robot, status, depth, scenario.insertion_depth)
        return EpisodeResult(
            scenario=scenario.name,
            backend=robot.name,
            seed=seed,
            parameters=params,
            box_offset=setup.box_offset,
            start_configuration=setup.start_configuration,
            success=success,
            time_to_success=time_to_success,
            insertion_depth=depth,
            max_insertion_depth=max_depth,
            contact_force_integral=objectives.contact_force_integral,
            commanded_force_integral=objectives.commanded_force_integral,
            recovery_force_integral=objectives.recovery_force_integral,
            recoveries_run=[node.name for node in walk(tree.root) if node.name in self.recovery_labels and node.ticks],
            max_contact_force=objectives.max_contact_force,
            final_goal_distance=float(np.linalg.norm(peg_tip(robot) - goal)),
            insertion_reward=objectives.insertion_reward,
            force_objective=objectives.force_objective,
            failure_reason=failure,
            tree_status=status.name,
            simulated_time=robot.time,
        )


def _why_not_inserted(robot: RobotBackend, status: Status, depth: float, required: float) -> str:
    if status is Status.FAILURE:
        return "the tree failed"
    lateral = lateral_error(robot)
    where = f"tip {abs(depth) * 1000:.1f} mm {'below' if depth >= 0 else 'above'} the box top"
    return (
        f"not inserted within the episode: {where}, {lateral * 1000:.1f} mm from the hole axis"
        f" (needs {required * 1000:.0f} mm deep)"
    )
