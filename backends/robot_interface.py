"""The one robot interface skills and controllers are written against; backends adapt an engine to it.

Conventions (the same on every engine):
- SI units; world frame z up, origin on the table surface below the arm base.
- Quaternions are (w, x, y, z), scalar first.
- The end effector (TCP) is the centre of the peg's tip face; its frame is the flange frame
  moved along the flange z axis, so z points out of the peg.
- Twists and Jacobians are [linear; angular] (linear rows first), in the world frame, at the TCP.
- Wrenches are [force; torque] in the world frame, torques about the TCP.
- Arms are numbered: 0 is the peg arm, 1 the helper arm of the dual-arm scene. Each arm has its
  own `RobotState`; `state` is the peg arm's. Joint torques for a control period are one array
  of shape (arms, 7) (or (7,) in the single-arm scene).
- Grippers (dual-arm scene): `command_gripper(arm, force)` closes the arm's gripper with `force`
  newtons per finger, or opens it with force 0; the backend applies the command at every
  physics step until it changes. `gripper_opening(arm)` is the distance between the fingers.
- Object poses: the peg's pose is that of its tip face (centre, z out of the tip), wherever the
  peg is; a box obstacle's is its centre.

After construction a backend is in the nominal episode: as after `reset(EpisodeSetup((0, 0), 0))`
(box at its nominal position, arms at their first start configurations at rest, time 0, every
`RobotState` filled), on every engine.

Why a state buffer: the controller runs at 500 Hz and must not allocate or call back into the
engine piecemeal. A backend fills one preallocated `RobotState` in place after every control
period; the controller reads it directly. Everything slower (object poses, contact wrench)
is a method, called at the tree rate.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from backends.scene import EpisodeSetup, SceneDescription

ARM_JOINTS = 7  # joints of each arm; a state, a torque row and a Jacobian have this many columns


def state_offsets(n_joints: int) -> tuple[int, ...]:
    """Where each part of a RobotState buffer starts (q, dq, jacobian, mass matrix, bias, TCP
    position, TCP rotation, TCP twist), then its size: compiled code reads the buffer by these."""
    n = n_joints
    sizes = (n, n, 6 * n, n * n, n, 3, 9, 6)
    return tuple(int(sum(sizes[:i])) for i in range(len(sizes) + 1))


def compiled_state_layout(written: tuple[int, ...], where: str) -> tuple[int, ...]:
    """`state_offsets(ARM_JOINTS)`, for compiled code that `where` caches on disk; ImportError
    unless `written` is (ARM_JOINTS, *those offsets).

    numba keys a cached function on its own file, not on the modules whose constants it compiled
    in: a module whose cached code reads the state buffer writes the layout out, so a change of
    the layout here stops it at import until its own file, and with it the cache, changes too."""
    actual = (ARM_JOINTS, *state_offsets(ARM_JOINTS))
    if tuple(written) != actual:
        raise ImportError(
            f"{where} is compiled for the RobotState layout {tuple(written)} (joints, offsets), but"
            f" backends/robot_interface.py now gives {actual}: write the new layout in {where}"
        )
    return actual[1:]


class RobotState:
    """Arm state at the current simulated time, as views into one contiguous float64 buffer.

    Layout (n = number of arm joints): q[n], dq[n], jacobian[6, n], mass_matrix[n, n],
    bias[n] (gravity + Coriolis/centrifugal torques), tcp_position[3], tcp_rotation[3, 3]
    (columns are the TCP axes in world), tcp_twist[6].
    """

    def __init__(self, n_joints: int) -> None:
        n = n_joints
        self.n_joints = n
        offsets = state_offsets(n)
        self.buffer = np.zeros(offsets[-1])
        views = [self.buffer[a:b] for a, b in zip(offsets[:-1], offsets[1:], strict=True)]
        self.q, self.dq = views[0], views[1]
        self.jacobian = views[2].reshape(6, n)
        self.mass_matrix = views[3].reshape(n, n)
        self.bias = views[4]
        self.tcp_position = views[5]
        self.tcp_rotation = views[6].reshape(3, 3)
        self.tcp_twist = views[7]

    def tcp_quaternion(self) -> np.ndarray:
        """TCP orientation as (w, x, y, z)."""
        return rotation_to_quaternion(self.tcp_rotation)


def rotation_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a 3x3 rotation matrix (Shepperd's method).

    In Python floats: the same IEEE operations as on numpy scalars (sqrt included), read from
    one list instead of nine numpy indexings (several times faster; called per tick)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = np.asarray(rotation, dtype=float).tolist()
    trace = m00 + m11 + m22
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        quat = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        quat = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        quat = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        quat = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    result = np.array(quat)
    return result if result[0] >= 0 else -result


def quaternion_to_rotation(quaternion: tuple[float, float, float, float]) -> np.ndarray:
    """3x3 rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = quaternion
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True)
class Pose:
    """A position and a (w, x, y, z) quaternion in the world frame."""

    position: np.ndarray
    quaternion: np.ndarray


class ArmController(Protocol):
    """What an engine needs of an arm's controller to run control periods itself.

    `step()` computes this period's joint torques from the arm's state. `compiled_step` is the
    address of a C function `void step(int64_t *data)` doing the same computation, and
    `compiled_data` the address to call it with: compiled code (an engine's loop over control
    periods) calls it as `step(data)`. Both stay valid while the controller lives.
    """

    compiled_step: int
    compiled_data: int

    def step(self) -> np.ndarray: ...


class SimulationDiverged(RuntimeError):
    """`advance` found the engine's state no longer a simulation: non-finite values, or the
    engine's own alarm (MuJoCo resets its data on a bad acceleration). The episode ends there;
    `reset` makes the backend usable again."""


class RobotBackend(ABC):
    """A physics engine seen through the robot interface. Holds no skill logic.

    After construction the backend is reset to the nominal episode (see the module docstring);
    the engine adapters get this, and the rest of what they share, from `EngineAdapter`.
    """

    #: registry name, e.g. "mujoco"
    name: str = ""

    def __init__(self, scene: SceneDescription, physics_dt: float) -> None:
        self.scene = scene
        self.physics_dt = physics_dt
        self.arm_names = scene.arm_names
        self.states = tuple(RobotState(n_joints=ARM_JOINTS) for _ in self.arm_names)
        self.state = self.states[0]
        # closing force per finger (N) commanded to each arm's gripper; 0 means open
        self.gripper_force = np.zeros(len(self.arm_names))

    @staticmethod
    @abstractmethod
    def engine_version() -> str:
        """Version string of the engine, for reports."""

    @abstractmethod
    def reset(self, setup: EpisodeSetup) -> None:
        """Place the box and the arm as `setup` says, zero velocities and time, fill `state`."""

    @abstractmethod
    def set_arm_state(self, q: np.ndarray, dq: np.ndarray, arm: int = 0) -> None:
        """Put an arm at joint positions `q` (rad) and velocities `dq` (rad/s), fill its state.

        For tests and tools (e.g. comparing engines at the same state); time does not change.
        """

    @abstractmethod
    def advance(self, joint_torques: np.ndarray, physics_steps: int) -> None:
        """Hold `joint_torques` (N m, shape (arms, 7) or (7,)) for `physics_steps` steps, then refresh the states.

        Raises SimulationDiverged instead of stepping a state that is not finite (some engines
        slow to seconds per step on one) or when the engine reports that it diverged.
        """

    def run_control_periods(
        self,
        controllers: Sequence[ArmController],
        joint_torques: np.ndarray,
        periods: int,
        physics_steps: int,
        after_period: Callable[[RobotBackend], None] | None = None,
    ) -> None:
        """`periods` control periods: each controller's step (which writes its arm's row of
        `joint_torques`), then `advance(joint_torques, physics_steps)`, then `after_period(self)`
        if given (a video's frames, the viewer).

        The reference loop; an engine whose C API compiled code can call runs it compiled
        instead when nothing watches the periods, with bit-identical results. Raises what
        `advance` raises.
        """
        steps = [controller.step for controller in controllers]
        for _ in range(periods):
            for step in steps:
                step()
            self.advance(joint_torques, physics_steps)
            if after_period is not None:
                after_period(self)

    def check_finite(self) -> None:
        """SimulationDiverged if any arm's state holds NaN or infinity (one sum per arm, no allocation)."""
        for arm, state in enumerate(self.states):
            if not math.isfinite(state.buffer.sum()):
                raise SimulationDiverged(f"non-finite state of arm {arm} at t = {self.time:.3f} s")

    @abstractmethod
    def replay(self, joint_torques: np.ndarray, physics_steps: int) -> None:
        """As `advance`, but without refreshing `state`: physics alone, for speed measurements."""

    @abstractmethod
    def switch_off_contacts(self) -> None:
        """Every collision pair of the world switched off until the next reset: what the engine costs
        with no contact at all, for speed measurements (benchmarks/episode_speed.py)."""

    @property
    @abstractmethod
    def time(self) -> float:
        """Simulated seconds since reset."""

    @abstractmethod
    def object_pose(self, name: str) -> Pose:
        """Pose of a scene object ("box", "peg" or an obstacle's name)."""

    @abstractmethod
    def peg_contact_wrench(self) -> np.ndarray:
        """Wrench [force; torque] (N, N m) the environment exerts on the peg now, about its tip.

        The environment is everything but the hand holding it: contacts with gripper fingers
        and palms do not count.
        """

    def command_gripper(self, arm: int, force: float) -> None:
        """Close arm `arm`'s gripper with `force` N per finger, or open it (force 0)."""
        gripper = self.scene.gripper
        if gripper is None:
            raise ValueError("this scene has no gripper (the peg is welded to the flange)")
        if not 0.0 <= force <= gripper.max_force:
            raise ValueError(f"gripper force {force} N: expected 0 (open) to {gripper.max_force} N")
        self.gripper_force[arm] = force

    def finger_positions(self, arm: int) -> tuple[float, float]:
        """Distance (m) of each finger's inner face (left, right) from arm `arm`'s hand axis."""
        raise ValueError(f"{self.name}: this scene has no gripper")

    def gripper_opening(self, arm: int) -> float:
        """Distance (m) between the inner faces of arm `arm`'s fingers."""
        left, right = self.finger_positions(arm)
        return left + right

    @property
    def joint_positions(self) -> np.ndarray:
        return self.state.q

    @property
    def joint_velocities(self) -> np.ndarray:
        return self.state.dq

    def tcp_pose(self) -> Pose:
        return Pose(self.state.tcp_position.copy(), self.state.tcp_quaternion())
