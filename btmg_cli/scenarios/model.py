"""A validated scenario: what its episodes run (skill, scene, timing, parameters), how learning
treats it (its success rule and learning defaults) and the values its skill's own declarations
gave (`task_values`, read as attributes: `scenario.insertion_depth` for PegInsertion)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from backends.scene import SceneDescription, single_arm_scene
from btmg_cli.scenarios.checking import ScenarioError, key_part, names_text

# ---------------------------------------------------------------------------------------
# Data model


def integer_ratio(numerator: float, denominator: float) -> int | None:
    """`numerator / denominator` if it is (numerically) a positive integer, else None."""
    ratio = numerator / denominator
    nearest = round(ratio)
    if nearest >= 1 and math.isclose(ratio, nearest, rel_tol=1e-9, abs_tol=1e-9):
        return nearest
    return None


RATE_KEYS = ("physics_rate", "controller_rate", "tree_rate")  # Timing's rates, physics first


SINGLE_ARM_SCENE = "single-arm"


@dataclass(frozen=True)
class Timing:
    """Physics, controller and behavior-tree rates in Hz, nested by integer ratios.

    `physics_rate_by_engine` gives an engine its own physics rate (e.g. MuJoCo's implicit
    integrator keeps its results at 2 ms steps, where the others need 1 ms); `for_engine` is
    the timing an episode on that engine runs with.
    """

    physics_rate: float = 1000.0
    controller_rate: float = 500.0
    tree_rate: float = 10.0
    physics_rate_by_engine: tuple[tuple[str, float], ...] = ()  # (engine, Hz)

    def __post_init__(self) -> None:
        engine_rates = tuple((f"physics_rate_by_engine.{e}", rate) for e, rate in self.physics_rate_by_engine)
        for name, rate in (*((n, getattr(self, n)) for n in RATE_KEYS), *engine_rates):
            if not (math.isfinite(rate) and rate > 0):
                raise ValueError(f"{name} must be a finite number > 0 Hz, got {rate!r}")
        for name, rate in (("physics_rate", self.physics_rate), *engine_rates):
            if integer_ratio(rate, self.controller_rate) is None:
                raise ValueError(
                    f"controller_rate {self.controller_rate:g} Hz does not divide "
                    f"{name} {rate:g} Hz an integer number of times"
                )
        if integer_ratio(self.controller_rate, self.tree_rate) is None:
            raise ValueError(
                f"tree_rate {self.tree_rate:g} Hz does not divide "
                f"controller_rate {self.controller_rate:g} Hz an integer number of times"
            )

    def for_engine(self, engine: str) -> Timing:
        """The rates an episode on `engine` runs at: its own physics rate where one is given."""
        rate = dict(self.physics_rate_by_engine).get(engine)
        return self if rate is None else Timing(rate, self.controller_rate, self.tree_rate)

    @property
    def physics_dt(self) -> float:
        return 1.0 / self.physics_rate

    @property
    def controller_dt(self) -> float:
        return 1.0 / self.controller_rate

    @property
    def tree_dt(self) -> float:
        return 1.0 / self.tree_rate

    @property
    def physics_steps_per_control(self) -> int:
        return round(self.physics_rate / self.controller_rate)

    @property
    def control_steps_per_tick(self) -> int:
        return round(self.controller_rate / self.tree_rate)


@dataclass(frozen=True)
class Learning:
    """Defaults of `btmg learn` for this scenario (the command line may override them)."""

    iterations: int = 40  # parameter sets evaluated per repetition
    initial_points: int = 10  # of them drawn at random before the optimizer takes over
    repetitions: int = 1
    held_out_episodes: int = 100  # per repetition: the fresh episodes of the race that picks the best
    optimizer: str = "bo"
    success_target: float = 0.9  # the insert probability the optimizer aims its proposals at
    learn: tuple[str, ...] | None = None  # the parameters to learn; None: every one declared learnable


@dataclass(frozen=True)
class SuccessRule:
    """The paper's "successful: inserts in k of its n episodes", kept as a share of episodes so that
    it means the same for any number of evaluations (3 of 5 is 2 of 3, 6 of 10)."""

    fraction: float
    text: str  # as the scenario file gave it: "3 of 5", "60%"
    key: str = "min_successes"  # the key it was given under (the skill's `success_key`)

    def required(self, episodes: int) -> int:
        return max(1, math.ceil(self.fraction * episodes - 1e-9))

    def describe(self, episodes: int) -> str:
        return f"{self.required(episodes)} of {episodes} episodes ({self.key} {self.text})"


@dataclass(frozen=True)
class Scenario:
    """One validated scenario; `parameters` holds every declared parameter of the skill."""

    name: str
    description: str
    skill: str
    episode_duration: float
    min_successes: int  # of `evaluations` episodes; success_rule scales it to others
    evaluations: int
    parameters: dict[str, float]
    success_rule: SuccessRule = SuccessRule(0.6, "3 of 5")
    # what the skill's own settings and sections gave (skills/settings.py), by key
    task_values: Mapping[str, Any] = field(default_factory=dict)
    timing: Timing = field(default_factory=Timing)
    learning: Learning = field(default_factory=Learning)
    source: str = ""
    scene: str = "single-arm"  # the preset the scene starts from (backends/scene.py SCENES)
    # the scene every episode builds: the preset with the [NAME.scene] table's changes
    scene_description: SceneDescription = field(default_factory=single_arm_scene)
    recoveries: tuple[str, ...] = ()  # recovery behaviors the production tree may run, by name
    # recoveries = "auto": `recoveries` are every one applicable to the scene, and a planner picks among them
    auto_recoveries: bool = False
    # `tree = "FILE.xml"`: the episode runs this BT.CPP XML tree instead of the skill's own
    tree_file: str | None = None  # the file, as found from the scenario file (for messages)
    tree_xml: str | None = None  # its text, read once when the scenario is loaded

    def __getattr__(self, name: str) -> Any:
        values = self.__dict__.get("task_values")
        if values is not None and not name.startswith("__") and name in values:
            return values[name]
        raise AttributeError(f"scenario has no field {name!r}")

    def with_parameters(self, overrides: Mapping[str, float]) -> Scenario:
        """A copy whose parameters are this scenario's, updated with `overrides`.

        Values are not range-checked here (use `parse_param_overrides` for user input), but
        a name the skill does not declare raises `ScenarioError`.
        """
        unknown = [name for name in overrides if name not in self.parameters]
        if unknown:
            raise ScenarioError(
                f"scenario {key_part(self.name)}: unknown parameter {unknown[0]}; "
                f"expected one of {names_text(self.parameters)}"
            )
        merged = {**self.parameters, **{k: float(v) for k, v in overrides.items()}}
        return dataclasses.replace(self, parameters=merged)


