"""One rollout: a scenario's tree on a backend with one parameter set and one seed.

Contract: the loop builds the tree (`scenario_tree`, which needs no engine), validates it
against the scene, binds it to the robot, its controllers and the targets resolver
(`BehaviorTree.setup`), ticks it at the tree rate and, between ticks, runs each arm's
controller for its control periods with all arms' torques (one array) held for the physics
steps of one period. Everything about what the episode is for (its randomization, its
measurements, objectives and result fields) is the skill's task's (`skills/task.py`), asked
after every tree period. After the tree succeeds it is no longer ticked: the controller keeps
holding and the episode runs to its end, so an early success earns more. The same (scenario,
backend, parameters, seed) gives a bit-identical result, and every backend meets the same setup.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from backends import make_backend
from backends.robot_interface import RobotBackend, SimulationDiverged
from backends.scene import EpisodeSetup, SceneDescription
from btmg_cli.scenarios.model import Scenario
from recovery import RECOVERIES
from recovery.production import build_production, production_targets
from skills.behavior_tree import BehaviorTree, Node, Status, decisions, validate, walk
from skills.conditions import provided_conditions
from skills.controller import CartesianImpedanceController, ControllerSettings
from skills.motion_nodes import Targets, provided_by
from skills.recovery_history import RecoveryHistory
from skills.registry import SKILLS
from skills.task import Task
from skills.tree_xml import TreeFileError, read_tree

DIVERGED_DISTANCE = 3.0  # m from the base: the simulation blew up


def scenario_tree(
    scenario: Scenario, parameters: Mapping[str, float], with_recovery: bool = True
) -> tuple[Node, Targets]:
    """A scenario's tree and the resolver of the targets it names, built with no engine.

    Print it with `btmg_cli.commands.tree_display`, check it with `skills.behavior_tree.validate` against
    `provided_by(scene, targets)`; an `EpisodeRunner` binds the same tree to its robot. A
    scenario with a tree file (`tree = "FILE.xml"`) gets that file's tree, with the targets of
    its skill and recoveries; it has no version without recovery (TreeFileError).
    """
    skill = SKILLS[scenario.skill]
    if scenario.tree_xml is not None:
        source = scenario.tree_file or "tree file"
        if not with_recovery:
            raise TreeFileError([f"{source}: scenario {scenario.name} runs this file's tree, which has no version "
                                 "without recovery; expected the scenario's own tree for that"])  # fmt: skip
        root = read_tree(scenario.tree_xml, source, parameters).root
        if root is None:  # cannot be: with parameters given every reference is resolved or reported
            raise TreeFileError([f"{source}: parameter references left unresolved"])
        return root, production_targets(skill.targets, parameters, scenario.recoveries)
    recoveries = scenario.recoveries if with_recovery else ()
    skill_tree = skill.build(parameters, scenario)
    root = build_production(skill_tree, parameters, recoveries, skill.preconditions, scenario.auto_recoveries)
    return root, production_targets(skill.targets, parameters, recoveries)


def parameters_the_file_fixes(scenario: Scenario, names: Iterable[str]) -> list[str]:
    """Of `names`, the parameters the scenario's own tree writes into node ports but its tree file
    gives as plain values (no `{name}` reference): changing one changes nothing the file's nodes
    do. Found by building the scenario's own tree with each parameter changed. None without a file."""
    if scenario.tree_xml is None:
        return []
    own = dataclasses.replace(scenario, tree_file=None, tree_xml=None)

    def ports(parameters: Mapping[str, float]) -> list[dict[str, Any]] | None:
        try:
            return [dict(node.ports) for node in walk(scenario_tree(own, parameters)[0])]
        except ValueError:
            return None

    referenced = set(re.findall(r"\{([A-Za-z_][A-Za-z0-9_]*)\}", scenario.tree_xml))
    base = ports(scenario.parameters)
    changed = {name: dict(scenario.parameters, **{name: scenario.parameters[name] + 1.0}) for name in names}
    return [name for name, parameters in changed.items() if name not in referenced and ports(parameters) != base]


def draw_setup(scenario: Scenario, seed: int) -> EpisodeSetup:
    """The randomization of episode `seed`, as the scenario's task draws it."""
    return SKILLS[scenario.skill].task.for_scenario(scenario.scene_description, scenario).draw_setup(seed)


@dataclass
class EpisodeResult:
    """What every episode reports, and its task's fields (`measurements`, read as attributes too).

    `to_json()` puts the task's fields beside the loop's, so a task's results keep the field
    names it declares in its `results()`.
    """

    scenario: str
    backend: str
    seed: int
    parameters: dict[str, float]
    success: bool
    time_to_success: float | None  # s
    recoveries_run: list[str]  # recovery subtrees that were ticked, in tree order
    failure_reason: str | None
    tree_status: str
    simulated_time: float  # s
    measurements: dict[str, Any] = field(default_factory=dict)
    decisions: list[str] = field(default_factory=list)  # what the tree's self-explaining nodes decided, in time order

    def __getattr__(self, name: str) -> Any:
        measurements = self.__dict__.get("measurements", {})
        if name in measurements:
            return measurements[name]
        raise AttributeError(f"{type(self).__name__} has no field {name!r}")

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> EpisodeResult:
        """The inverse of to_json (what executors return)."""
        loop = {name: data[name] for name in _LOOP_FIELDS}
        extra = {name: value for name, value in data.items() if name not in (*_LOOP_FIELDS, "decisions")}
        return cls(**loop, measurements=extra, decisions=list(data.get("decisions", [])))

    def to_json(self) -> dict[str, Any]:
        fields = {
            "scenario": self.scenario,
            "backend": self.backend,
            "seed": self.seed,
            "parameters": dict(self.parameters),
            "success": self.success,
            # engines add the step to the clock, so 3.7 s arrives as 3.6999999999997; a nanosecond is exact enough
            "time_to_success": None if self.time_to_success is None else round(self.time_to_success, 9),
            "recoveries_run": list(self.recoveries_run),
            "failure_reason": self.failure_reason,
            "tree_status": self.tree_status,
            "simulated_time": round(self.simulated_time, 9),
            "decisions": list(self.decisions),
        }
        return fields | {
            name: list(value) if isinstance(value, tuple) else value for name, value in self.measurements.items()
        }


_LOOP_FIELDS = (
    "scenario", "backend", "seed", "parameters", "success", "time_to_success", "recoveries_run",
    "failure_reason", "tree_status", "simulated_time",
)  # fmt: skip


class EpisodeRunner:
    """Keeps one backend and its controllers for many episodes of a scenario (models are built once).

    `with_recovery=False` runs the production skill alone, without the recovery subtrees, in the
    same scene: how a scenario shows that its recovery is necessary. `recovery_history` (if given)
    is what the planner's nodes read and record into (`skills/recovery_history.py`): each episode learns
    from the ones before it.
    """

    def __init__(
        self,
        scenario: Scenario,
        backend_name: str,
        scene: SceneDescription | None = None,
        with_recovery: bool = True,
        recovery_history: RecoveryHistory | None = None,
    ) -> None:
        self.scenario = scenario
        self.recovery_history = recovery_history
        self.scene = scene or scenario.scene_description
        self.timing = scenario.timing.for_engine(backend_name)
        self.with_recovery = with_recovery
        self.robot: RobotBackend = make_backend(backend_name, self.scene, self.timing.physics_dt)
        self.torques = np.zeros((len(self.robot.arm_names), 7))
        self.controllers = [
            CartesianImpedanceController(state, self.timing.controller_dt, ControllerSettings(), torque=self.torques[i])
            for i, state in enumerate(self.robot.states)
        ]
        self.controller = self.controllers[0]  # arm 0's, the one the skill moves
        self.skill = SKILLS[scenario.skill]
        self.task: Task = self.skill.task.for_scenario(self.scene, scenario)
        self.recovery_labels = {RECOVERIES[name].label for name in scenario.recoveries}
        self.tree: BehaviorTree | None = None

    def build_tree(self, parameters: dict[str, float]) -> BehaviorTree:
        """The scenario's tree, validated against this scene and bound to this robot and its controllers."""
        root, targets = scenario_tree(self.scenario, parameters, self.with_recovery)
        validate(root, provided_by(self.scene, targets) | provided_conditions())
        tree = BehaviorTree(root, now=lambda: self.robot.time)
        tree.setup(
            robot=self.robot, controllers=self.controllers, targets=targets, recovery_history=self.recovery_history
        )
        return tree

    def run(
        self,
        seed: int,
        parameters: dict[str, float] | None = None,
        after_tick: Callable[[RobotBackend], None] | None = None,
        after_period: Callable[[RobotBackend], None] | None = None,
        on_tree: Callable[[BehaviorTree], None] | None = None,
    ) -> EpisodeResult:
        """One episode. `after_tick` (if given) sees the robot after every tree period's physics:
        how a test or a trace watches an episode without copying this loop. `after_period` sees it
        after every control period's (a video's frames; on MuJoCo it takes the reference loop).
        `on_tree` (if given) gets the episode's tree once it is bound, before its first tick: how a
        tick log subscribes to its status changes (`BehaviorTree.subscribe`). They only watch: the
        episode's result is the same with or without them."""
        scenario, robot, timing, task = self.scenario, self.robot, self.timing, self.task
        params = {**scenario.parameters, **(parameters or {})}  # a run folder older than a parameter: its default
        setup = task.draw_setup(seed)
        robot.reset(setup)
        for arm_controller in self.controllers:
            arm_controller.reset()
        self.tree = tree = self.build_tree(params)
        if on_tree is not None:
            on_tree(tree)
        task.begin(robot, self.controllers, setup, params)
        ticks = int(round(scenario.episode_duration * timing.tree_rate))
        periods = timing.control_steps_per_tick
        substeps = timing.physics_steps_per_control
        status = Status.RUNNING
        time_to_success: float | None = None
        failure: str | None = None
        diverged_at: float | None = None
        for tick in range(ticks):
            if status is Status.RUNNING:
                status = tree.tick()
                if status is Status.SUCCESS:
                    time_to_success = robot.time
            try:
                robot.run_control_periods(self.controllers, self.torques, periods, substeps, after_period)
            except SimulationDiverged as error:  # the loop's clock: an engine that reset itself lost its own
                diverged_at = tick * timing.tree_dt
                failure = f"simulation diverged at t = {diverged_at:.2f} s ({error})"
                break
            if not all(np.isfinite(s.buffer).all() for s in robot.states) or any(
                np.linalg.norm(s.tcp_position) > DIVERGED_DISTANCE for s in robot.states
            ):
                failure = f"simulation diverged at t = {robot.time:.2f} s"
                break
            if after_tick is not None:
                after_tick(robot)
            task.measure(robot, succeeded=time_to_success is not None)
        success = time_to_success is not None and failure is None
        if not success and failure is None:
            failure = task.failure(robot, tree_failed=status is Status.FAILURE)
            if status is Status.FAILURE:
                failure = f"{failure}: {tree.root.why_failed()}"
        return EpisodeResult(
            scenario=scenario.name,
            backend=robot.name,
            seed=seed,
            parameters=params,
            success=success,
            time_to_success=time_to_success,
            recoveries_run=[node.name for node in walk(tree.root) if node.name in self.recovery_labels and node.ticks],
            failure_reason=failure,
            tree_status=status.name,
            simulated_time=robot.time if diverged_at is None else diverged_at,
            measurements=task.results(robot),
            decisions=[str(decision) for decision in decisions(tree.root)],
        )
