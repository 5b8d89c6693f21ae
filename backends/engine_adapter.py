"""What the engine adapters share: one scene of one or two arms, started and read the same way.

Contract of every adapter built on `EngineAdapter` (on top of RobotBackend's):
- The scene is checked first (`validate_scene`): a gripper needs the helper arm and the helper
  the grippers; a peg on the table needs grippers; object names are unique.
- Arms are one list (`layouts`): the peg arm, and the helper arm when the scene has one. An arm
  carries the peg welded to its flange (single-arm scene) or a parallel gripper (dual-arm scene);
  every step of building, placing, actuating and reading loops over that list.
- An episode starts where `episode_start(scene, setup)` says: the arms at their start
  configurations at rest, fingers open (the peg arm's closed on the peg with the full force when
  it holds it), the box at `setup.box_position`, every obstacle at `setup.obstacle_position`
  (relative to the hole when `on_hole`, in either scene, plus the episode's offset) turned by
  `setup.obstacle_yaw`, with the episode's mass (`setup.obstacle_masses`, or its declared one)
  and its friction against the table (`setup.obstacle_frictions`, or its declared surface:
  each adapter's `_begin_episode` applies yaws and frictions), the free peg in the peg arm's
  hand or standing on the table. Without those per-episode values an episode is bit-identical
  to one of a setup that does not know them.
- A scripted drop (`Obstacle.drop_at`) happens in `advance`, after the control period that
  reaches its time: the obstacle is set at rest over the hole where the box is
  (`EpisodeSetup.drop_position`), by the adapter's `_move_obstacle`, and the states refreshed.
  A scene without drops pays one empty-list test per control period.
- Fingers follow one rule (`finger_force`): closing with F, each finger joint is driven with -F
  (towards the hand axis); open (F = 0), with +max_force outwards to its end stop.
- The peg's contact wrench is the sum of the contacts the adapter reports between the peg and
  anything but a hand, about the peg's tip (`peg_contact_wrench`).
- Construction ends with `reset(NOMINAL_SETUP)` (see RobotBackend).

An adapter supplies, for its engine:
- `_prepare()`: what every episode reuses (engine connection, loaded arm models, MuJoCo's model);
- element builders `_build_arm`, `_build_table`, `_build_box`, `_build_peg` (the free peg only),
  `_build_obstacle`, called by `_build_scene` in the adapter's BUILD_ORDER (`SceneBuilder`, which
  a builder that is no backend shares: MuJoCo's scene model, used by the adapter and the renderer);
- `_begin_episode(start)` (a new world, or the data reset and the box and obstacles moved),
  `_set_joints`, `_place_peg`, `_move_obstacle` and `_positions_set` (positions written: refresh
  the states);
- readers: `_refresh_states`, `_finger_positions`, `_free_peg_pose`, `_body_pose`, and the
  contact reader `_peg_contacts`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass, replace

import numpy as np

from backends.robot_interface import ARM_JOINTS, Pose, RobotBackend
from backends.scene import EpisodeSetup, Obstacle, SceneDescription

#: the episode a backend is in after construction
NOMINAL_SETUP = EpisodeSetup(box_offset=(0.0, 0.0), start_configuration=0)
IDENTITY_QUATERNION = (1.0, 0.0, 0.0, 0.0)
# a half turn about x: the peg standing on its tip, its z axis (out of the tip) pointing down
TIP_DOWN_QUATERNION = (0.0, 1.0, 0.0, 0.0)


def validate_scene(scene: SceneDescription) -> None:
    """ValueError for a scene no adapter can build, with what is wrong."""
    if scene.gripper is not None and scene.helper is None:
        raise ValueError("a scene with a gripper needs the helper arm")
    if scene.helper is not None and scene.gripper is None:
        raise ValueError("the helper arm needs a gripper (scene.gripper)")
    if scene.peg_on_table is not None and scene.gripper is None:
        raise ValueError("a peg on the table needs a gripper to be picked (scene.gripper)")
    names = [obstacle.name for obstacle in scene.obstacles]
    for name in names:
        if name in ("box", "peg") or names.count(name) > 1:
            raise ValueError(f"obstacle name {name!r}: expected a unique name other than 'box' and 'peg'")


@dataclass(frozen=True)
class ArmLayout:
    """One arm of the scene: where its base stands and what its flange carries."""

    index: int  # 0 the peg arm, 1 the helper
    name: str
    base_position: tuple[float, float, float]
    base_yaw: float  # rad about z
    tcp_offset: float  # m from the last link's frame to the TCP along its z axis
    gripper: bool  # True: a parallel gripper; False: the peg welded to the flange


def arm_layouts(scene: SceneDescription) -> tuple[ArmLayout, ...]:
    bases = [(scene.robot_base, 0.0)]
    if scene.helper is not None:
        bases.append((scene.helper.base_position, scene.helper.base_yaw))
    return tuple(
        ArmLayout(arm, name, base, yaw, scene.tcp_offset(arm), scene.gripper is not None)
        for arm, (name, (base, yaw)) in enumerate(zip(scene.arm_names, bases, strict=True))
    )


@dataclass(frozen=True)
class ArmStart:
    q: tuple[float, ...]  # rad, the 7 arm joints; velocities are zero
    finger_opening: float | None  # m, each finger's inner face from the hand axis; None: no gripper
    grip_force: float  # N per finger commanded at the start (0: open)


@dataclass(frozen=True)
class PegStart:
    """The free peg's start: its centre and (w, x, y, z) orientation in the frame of arm
    `held_by`'s last link (held in its hand), or in the world frame (`held_by` None)."""

    held_by: int | None
    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]


@dataclass(frozen=True)
class EpisodeStart:
    """Where everything is at the start of an episode, in the world frame."""

    arms: tuple[ArmStart, ...]
    box_position: np.ndarray
    obstacle_positions: tuple[np.ndarray, ...]  # in scene.obstacles' order, at rest
    peg: PegStart | None  # None: the peg is welded to the peg arm's flange
    obstacle_masses: tuple[float, ...] = ()  # kg, in scene.obstacles' order: this episode's
    obstacle_yaws: tuple[float, ...] = ()  # rad about z, in scene.obstacles' order (0: axis-aligned)
    # each obstacle's coefficient against the table this episode; None: the surfaces the scene declares
    obstacle_frictions: tuple[float, ...] | None = None

    @property
    def turned(self) -> bool:
        """Whether any obstacle starts turned (an adapter then sets its orientation)."""
        return any(yaw != 0.0 for yaw in self.obstacle_yaws)


def episode_start(scene: SceneDescription, setup: EpisodeSetup) -> EpisodeStart:
    setup.check_obstacles(scene)
    gripper, peg = scene.gripper, scene.peg
    in_hand = gripper is not None and scene.peg_on_table is None
    configurations = [scene.start_configurations[setup.start_configuration]]
    if scene.helper is not None:
        configurations.append(scene.helper.start_configuration)
    arms = []
    for arm, q in enumerate(configurations):
        if gripper is None:
            arms.append(ArmStart(q, None, 0.0))
        elif arm == 0 and in_hand:  # nominal grasp, fingers touching the peg, holding
            arms.append(ArmStart(q, peg.diameter / 2, gripper.max_force))
        else:
            arms.append(ArmStart(q, gripper.max_opening / 2, 0.0))
    if gripper is None:
        peg_start = None
    elif in_hand:
        peg_start = PegStart(0, (0.0, 0.0, peg.flange_offset + peg.length / 2), IDENTITY_QUATERNION)
    else:
        x, y = scene.peg_on_table
        peg_start = PegStart(None, (x, y, peg.length / 2), TIP_DOWN_QUATERNION)
    obstacles = tuple(setup.obstacle_position(scene, obstacle) for obstacle in scene.obstacles)
    masses = tuple(setup.obstacle_mass(scene, index) for index in range(len(scene.obstacles)))
    yaws = tuple(setup.obstacle_yaw(scene, obstacle) for obstacle in scene.obstacles)
    return EpisodeStart(
        tuple(arms), setup.box_position(scene), obstacles, peg_start, masses, yaws, setup.obstacle_frictions
    )


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a turn by `yaw` rad about the world z axis."""
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def finger_force(grip_force: float, max_force: float) -> float:
    """Force (N) on each finger joint, positive opening: -grip_force closing, +max_force when open (0)."""
    return -grip_force if grip_force > 0.0 else max_force


class SceneBuilder(ABC):
    """Builds a scene element by element, in BUILD_ORDER, through one builder per element.

    A subclass sets `scene` and `layouts` (`arm_layouts(scene)`) and supplies the builders;
    every engine adapter is one, and so is a builder of an engine's model that is no backend.
    """

    #: the order in which `_build_scene` builds the elements: it fixes the engine's body numbering,
    #: and with it the order of contacts and the bits of every result
    BUILD_ORDER: tuple[str, ...] = ("arms", "table", "box", "peg", "obstacles")
    scene: SceneDescription
    layouts: tuple[ArmLayout, ...]

    def _build_scene(self, start: EpisodeStart) -> None:
        """Every element through the builders, in BUILD_ORDER (each obstacle with the episode's mass)."""
        masses = start.obstacle_masses or tuple(obstacle.mass for obstacle in self.scene.obstacles)
        builders = {
            "arms": lambda: [self._build_arm(layout) for layout in self.layouts],
            "table": self._build_table,
            "box": lambda: self._build_box(start.box_position),
            "peg": lambda: None if start.peg is None else self._build_peg(),
            "obstacles": lambda: [
                self._build_obstacle(obstacle if obstacle.mass == mass else replace(obstacle, mass=mass), position)
                for obstacle, position, mass in zip(self.scene.obstacles, start.obstacle_positions, masses, strict=True)
            ],
        }
        for element in self.BUILD_ORDER:
            builders[element]()

    @abstractmethod
    def _build_arm(self, layout: ArmLayout) -> None:
        """The arm at its base, with the welded peg or its gripper on the flange."""

    @abstractmethod
    def _build_table(self) -> None: ...

    @abstractmethod
    def _build_box(self, position: np.ndarray) -> None:
        """The box with the hole, the centre of its bottom face at `position`, static."""

    @abstractmethod
    def _build_peg(self) -> None:
        """The free peg of a gripper scene (placed later by `_place_peg`)."""

    @abstractmethod
    def _build_obstacle(self, obstacle: Obstacle, position: np.ndarray) -> None:
        """A free box obstacle centred at `position`, axis-aligned, at rest, of mass `obstacle.mass`
        (an engine whose model is built once sets each episode's masses in `_begin_episode`)."""


class EngineAdapter(RobotBackend, SceneBuilder):
    """A RobotBackend built from per-element builders; see the module docstring for the contract."""

    def __init__(self, scene: SceneDescription, physics_dt: float) -> None:
        validate_scene(scene)
        super().__init__(scene, physics_dt)
        self.layouts = arm_layouts(scene)
        self.peg_welded = scene.gripper is None
        self.gripper_arms = tuple(layout.index for layout in self.layouts if layout.gripper)
        # force (N) on each finger joint of each arm for the current control period (`finger_force`)
        self.finger_commands = [0.0 for _ in self.layouts]
        self._torque_shape = (len(self.layouts), ARM_JOINTS)
        self._zero_velocity = np.zeros(ARM_JOINTS)
        self._object_names = frozenset(("box", *(obstacle.name for obstacle in scene.obstacles)))
        self._prepare()
        self.reset(NOMINAL_SETUP)

    # ------------------------------------------------------------------ the shared rules

    def reset(self, setup: EpisodeSetup) -> None:
        start = episode_start(self.scene, setup)
        drops = [(o.drop_at, index) for index, o in enumerate(self.scene.obstacles) if o.drop_at is not None]
        self._pending_drops = sorted(drops)  # (time, obstacle index), the next first
        self._setup = setup
        self._begin_episode(start)
        for arm, arm_start in enumerate(start.arms):
            self._set_joints(arm, arm_start.q, self._zero_velocity, arm_start.finger_opening)
        if start.peg is not None:
            self._place_peg(start.peg)
        self.gripper_force[:] = [arm_start.grip_force for arm_start in start.arms]
        self._positions_set()

    def set_arm_state(self, q: np.ndarray, dq: np.ndarray, arm: int = 0) -> None:
        if not 0 <= arm < len(self.layouts):
            raise IndexError(f"arm {arm}: this scene has arms 0 to {len(self.layouts) - 1}")
        self._set_joints(arm, np.asarray(q, dtype=float), np.asarray(dq, dtype=float), None)
        self._positions_set()

    def advance(self, joint_torques: np.ndarray, physics_steps: int) -> None:
        self.check_finite()
        self.replay(joint_torques, physics_steps)
        if self._pending_drops:
            self._drop_due()
        self._refresh_states()

    def _drop_due(self) -> None:
        """Set every obstacle whose drop time has come over the hole, at rest (see the module docstring)."""
        moved = False
        while self._pending_drops and self.time >= self._pending_drops[0][0] - 1e-9:
            _, index = self._pending_drops.pop(0)
            obstacle = self.scene.obstacles[index]
            box = self._body_pose("box").position
            self._move_obstacle(obstacle.name, self._setup.drop_position(self.scene, box, obstacle))
            moved = True
        if moved:
            self._positions_set()

    def _update_finger_commands(self) -> None:
        """Each gripper's finger force for the coming control period, from its command (once per period)."""
        gripper = self.scene.gripper
        for arm in self.gripper_arms:  # none in the single-arm scene
            self.finger_commands[arm] = finger_force(self.gripper_force[arm], gripper.max_force)

    def finger_positions(self, arm: int) -> tuple[float, float]:
        if arm not in self.gripper_arms:
            raise ValueError(f"{self.name}: arm {arm} has no gripper in this scene")
        return self._finger_positions(arm)

    def object_pose(self, name: str) -> Pose:
        if name == "peg":
            if self.peg_welded:  # its tip face is the peg arm's TCP
                return Pose(self.state.tcp_position.copy(), self.state.tcp_quaternion())
            return self._free_peg_pose()
        if name not in self._object_names:
            raise KeyError(f"no object named {name!r} in the scene")
        return self._body_pose(name)

    def peg_contact_wrench(self) -> np.ndarray:
        # summed in Python floats, contact after contact: the same additions, in the same order,
        # as into a numpy array, without an array operation per contact
        wx = wy = wz = tx = ty = tz = 0.0
        tip = None  # read at the first contact: many ticks have none
        for force, point in self._peg_contacts():
            if tip is None:
                tip = self.state.tcp_position if self.peg_welded else self._free_peg_position()
            (fx, fy, fz), (rx, ry, rz) = force.tolist(), (point - tip).tolist()
            wx, wy, wz = wx + fx, wy + fy, wz + fz
            # np.cross costs ~10x
            tx, ty, tz = tx + (ry * fz - rz * fy), ty + (rz * fx - rx * fz), tz + (rx * fy - ry * fx)
        return np.array((wx, wy, wz, tx, ty, tz))

    def _positions_set(self) -> None:
        """Positions were written (reset, set_arm_state): bring the states up to date."""
        self._refresh_states()

    # ------------------------------------------------------------------ what each engine supplies

    @abstractmethod
    def _prepare(self) -> None:
        """Set up what every episode reuses; called once, before the first reset."""

    @abstractmethod
    def _begin_episode(self, start: EpisodeStart) -> None:
        """The engine's world at time 0 with every element where `start` puts the box and obstacles."""

    @abstractmethod
    def _set_joints(self, arm: int, q: np.ndarray, dq: np.ndarray, finger_opening: float | None) -> None:
        """Write an arm's joint positions and velocities, and (if given) both fingers' opening at rest."""

    @abstractmethod
    def _move_obstacle(self, name: str, position: np.ndarray) -> None:
        """Put a free obstacle's centre at `position`, axis-aligned and at rest (a scripted drop)."""

    @abstractmethod
    def _place_peg(self, start: PegStart) -> None:
        """Put the free peg where `start` says, at rest (the arms are already placed)."""

    @abstractmethod
    def _refresh_states(self) -> None:
        """Fill every arm's RobotState from the engine (the hot path: allocate nothing)."""

    @abstractmethod
    def _finger_positions(self, arm: int) -> tuple[float, float]: ...

    @abstractmethod
    def _free_peg_pose(self) -> Pose:
        """Pose of the free peg's tip face."""

    def _free_peg_position(self) -> np.ndarray:
        """The free peg's tip position (an engine may read it without the orientation)."""
        return self._free_peg_pose().position

    @abstractmethod
    def _body_pose(self, name: str) -> Pose:
        """Pose of the box or an obstacle (its centre)."""

    @abstractmethod
    def _peg_contacts(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """(force on the peg, point), world frame, of each contact of the last step between the
        peg and anything but the fingers and palms of either arm."""
