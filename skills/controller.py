"""Cartesian impedance controller with its motion generator, written only against the robot interface.

tau = J^T (K e - D v + F) + bias + N^T tau_posture, where e is the pose error to the motion
generator's setpoint (plus any overlay motion), v the TCP twist, F the superimposed wrench,
bias the gravity and Coriolis torques, and N^T the dynamically consistent null-space projector.

Damping: D_i = 2 zeta sqrt(k_i lambda_ii), lambda the task-space inertia (zeta = 1 by default),
never below a small floor (so a zero-stiffness axis is still damped).
This is the "2 sqrt(k)" rule of the reference made independent of the apparent mass: taken
per unit mass, 2 sqrt(50) N m s/rad on a wrist of ~1e-3 kg m^2 diverges at 500 Hz in every engine.

Limits (reference values): joint torque rate 1000 N m/s; wrench ramp 10 N/s and 5 N m/s;
stiffness ramp 500 N/m/s (and 500 N m/rad/s for rotation); motion 0.2 m/s, 0.3 m/s^2
acceleration, 0.15 m/s^2 deceleration. All of them live in `ControllerSettings`.

Nodes write commands (goal, stiffness, wrench, overlay) at the tree rate; `step` runs the
compiled kernel once per control period and allocates nothing. What it asked of the arm in the
last period (`impedance_wrench`) is kept in its internal buffer, for traces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from backends.robot_interface import RobotState
from skills import impedance_kernel as kernel

IIWA7_TORQUE_LIMITS = (176.0, 176.0, 110.0, 110.0, 110.0, 40.0, 40.0)  # N m


@dataclass(frozen=True)
class ControllerSettings:
    stiffness: tuple[float, ...] = (400.0, 400.0, 400.0, 50.0, 50.0, 50.0)  # N/m, N m/rad
    damping_ratio: float = 1.0
    # damping floors: an axis with stiffness 0 (z during insertion) would otherwise be undamped
    # and a force-driven peg would bounce on its contact
    min_damping_translation: float = 10.0  # N s/m
    min_damping_rotation: float = 0.0  # N m s/rad
    posture_stiffness: float = 5.0  # N m/rad, null space
    max_velocity: float = 0.2  # m/s
    max_acceleration: float = 0.3  # m/s^2
    max_deceleration: float = 0.15  # m/s^2
    stiffness_rate_translation: float = 500.0  # N/m/s
    stiffness_rate_rotation: float = 500.0  # N m/rad/s
    force_rate: float = 10.0  # N/s
    torque_rate_cartesian: float = 5.0  # N m/s (superimposed wrench)
    joint_torque_rate: float = 1000.0  # N m/s
    joint_torque_limits: tuple[float, ...] = IIWA7_TORQUE_LIMITS


class CartesianImpedanceController:
    """Owns the command and internal buffers of the kernel; the single writer of joint torques."""

    def __init__(
        self,
        state: RobotState,
        control_dt: float,
        settings: ControllerSettings,
        torque: np.ndarray | None = None,
    ) -> None:
        """`torque`: where to write the joint torques (e.g. this arm's row of a two-arm array)."""
        if state.n_joints != kernel.N:
            raise ValueError(f"the impedance kernel is built for {kernel.N} joints, got {state.n_joints}")
        self.state = state
        self.control_dt = control_dt
        self.settings = settings
        self.command = np.zeros(kernel.COMMAND_SIZE)
        self.internal = np.zeros(kernel.INTERNAL_SIZE)
        self.torque = np.zeros(kernel.N) if torque is None else torque
        if self.torque.shape != (kernel.N,) or not self.torque.flags.c_contiguous:
            raise ValueError(f"torque buffer must be a contiguous array of {kernel.N}")
        self._scratch = np.zeros(kernel.SCRATCH_SHAPE)
        # bound once: the step is called 500 times a simulated second
        self._arguments = (state.buffer, self.command, self.internal, self._scratch, self.torque, control_dt)
        # the same step for compiled callers (robot_interface.ArmController): its data are the
        # addresses of the buffers above and of dt in an array of its own (all kept alive here)
        self._period = np.array([control_dt])
        buffers = (*self._arguments[:-1], self._period)
        self._step_data = np.array([buffer.ctypes.data for buffer in buffers], dtype=np.int64)
        self.compiled_data: int = self._step_data.ctypes.data

    def reset(self) -> None:
        """Hold the current pose with the default stiffness and posture; call after a backend reset."""
        s, c, i = self.settings, self.command, self.internal
        c[:] = 0.0
        i[:] = 0.0
        c[kernel.C_GOAL_POS : kernel.C_GOAL_POS + 3] = self.state.tcp_position
        c[kernel.C_GOAL_ROT : kernel.C_GOAL_ROT + 9] = self.state.tcp_rotation.ravel()
        c[kernel.C_MAX_VEL] = s.max_velocity
        c[kernel.C_MAX_ACC] = s.max_acceleration
        c[kernel.C_MAX_DEC] = s.max_deceleration
        c[kernel.C_STIFFNESS : kernel.C_STIFFNESS + 6] = s.stiffness
        c[kernel.C_POSTURE : kernel.C_POSTURE + kernel.N] = self.state.q
        c[kernel.C_POSTURE_K] = s.posture_stiffness
        c[kernel.C_DAMPING_RATIO] = s.damping_ratio
        c[kernel.C_MIN_DAMPING_T] = s.min_damping_translation
        c[kernel.C_MIN_DAMPING_R] = s.min_damping_rotation
        c[kernel.C_K_RATE_T] = s.stiffness_rate_translation
        c[kernel.C_K_RATE_R] = s.stiffness_rate_rotation
        c[kernel.C_W_RATE_F] = s.force_rate
        c[kernel.C_W_RATE_T] = s.torque_rate_cartesian
        c[kernel.C_TAU_RATE] = s.joint_torque_rate
        c[kernel.C_TAU_MAX : kernel.C_TAU_MAX + kernel.N] = s.joint_torque_limits
        i[kernel.I_SETPOINT : kernel.I_SETPOINT + 3] = self.state.tcp_position
        i[kernel.I_STIFFNESS : kernel.I_STIFFNESS + 6] = s.stiffness
        i[kernel.I_TAU_PREV : kernel.I_TAU_PREV + kernel.N] = self.state.bias
        i[kernel.I_SPIRAL_DIR] = 1.0

    @property
    def compiled_step(self) -> int:
        return kernel.control_step_c().address

    def step(self) -> np.ndarray:
        """Compute the joint torques for this control period (returns the controller's own buffer)."""
        kernel.control_step(*self._arguments)
        return self.torque

    # --- commands, written by motion-generator nodes
    def set_goal(self, position: np.ndarray, rotation: np.ndarray | None = None) -> None:
        """Move the setpoint linearly to `position` (m, world); keep or set the orientation."""
        self.command[kernel.C_GOAL_POS : kernel.C_GOAL_POS + 3] = position
        # known at once, so a node that set a goal never sees the previous motion as arrived
        self.internal[kernel.I_REMAINING] = np.linalg.norm(self.goal - self.setpoint)
        if rotation is not None:
            self.command[kernel.C_GOAL_ROT : kernel.C_GOAL_ROT + 9] = np.asarray(rotation).ravel()

    def stop_motion(self) -> None:
        """Make the current setpoint the goal (an interrupted motion stops where it is)."""
        self.command[kernel.C_GOAL_POS : kernel.C_GOAL_POS + 3] = self.setpoint
        self.internal[kernel.I_SPEED] = 0.0

    def set_max_velocity(self, velocity: float) -> None:
        """Speed limit (m/s) of the linear motion; the settings' value is restored by `reset`."""
        self.command[kernel.C_MAX_VEL] = velocity

    def set_stiffness(self, stiffness: np.ndarray) -> None:
        self.command[kernel.C_STIFFNESS : kernel.C_STIFFNESS + 6] = stiffness

    def set_wrench(self, wrench: np.ndarray) -> None:
        self.command[kernel.C_WRENCH : kernel.C_WRENCH + 6] = wrench

    def set_spiral(
        self, path_velocity: float, path_distance: float, radius: float, tilt: float = 0.0, hole_found_drop: float = 0.0
    ) -> None:
        """Start a fresh spiral (radius 0) about the current setpoint. `tilt` (rad) leans the TCP's
        leading edge down into the direction of travel; with `hole_found_drop` > 0 (m) the spiral
        holds where the TCP is, upright, once the TCP is that far below the goal (the impedance
        kernel's `_advance_spiral`)."""
        self._clear_spiral()
        c = self.command
        c[kernel.C_SPIRAL_VEL] = path_velocity
        c[kernel.C_SPIRAL_PITCH] = path_distance
        c[kernel.C_SPIRAL_RADIUS] = radius
        c[kernel.C_SPIRAL_TILT] = tilt
        c[kernel.C_HOLE_FOUND_DROP] = hole_found_drop
        c[kernel.C_SPIRAL_ON] = 1.0

    def stop_spiral(self) -> None:
        """Stop the spiral where it is: its offset becomes part of the setpoint, from which the
        linear motion generator returns to the goal within its limits (no step in the setpoint)."""
        self.command[kernel.C_SPIRAL_ON] = 0.0
        i = self.internal
        i[kernel.I_SETPOINT : kernel.I_SETPOINT + 3] += i[kernel.I_OFFSET : kernel.I_OFFSET + 3]
        self._clear_spiral()
        self.internal[kernel.I_REMAINING] = np.linalg.norm(self.goal - self.setpoint)

    def _clear_spiral(self) -> None:
        i = self.internal
        i[kernel.I_OFFSET : kernel.I_OFFSET + 3] = 0.0
        i[kernel.I_SPIRAL_ANGLE] = 0.0
        i[kernel.I_SPIRAL_R] = 0.0
        i[kernel.I_SPIRAL_DIR] = 1.0
        i[kernel.I_HOLE_FOUND] = 0.0

    # --- what the nodes read back
    @property
    def goal(self) -> np.ndarray:
        return self.command[kernel.C_GOAL_POS : kernel.C_GOAL_POS + 3].copy()

    @property
    def goal_rotation(self) -> np.ndarray:
        return self.command[kernel.C_GOAL_ROT : kernel.C_GOAL_ROT + 9].reshape(3, 3).copy()

    @property
    def setpoint(self) -> np.ndarray:
        return self.internal[kernel.I_SETPOINT : kernel.I_SETPOINT + 3].copy()

    @property
    def hole_found(self) -> bool:
        """The spiral holds where the TCP dropped (`set_spiral`'s `hole_found_drop`)."""
        return bool(self.internal[kernel.I_HOLE_FOUND] > 0.5)

    @property
    def remaining_distance(self) -> float:
        return float(self.internal[kernel.I_REMAINING])

    @property
    def stiffness(self) -> np.ndarray:
        return self.internal[kernel.I_STIFFNESS : kernel.I_STIFFNESS + 6].copy()

    @property
    def target_stiffness(self) -> np.ndarray:
        return self.command[kernel.C_STIFFNESS : kernel.C_STIFFNESS + 6].copy()

    @property
    def wrench(self) -> np.ndarray:
        """The superimposed wrench being applied now (after its ramp), world frame."""
        return self.internal[kernel.I_WRENCH : kernel.I_WRENCH + 6].copy()

    @property
    def impedance_wrench(self) -> np.ndarray:
        """The whole Cartesian wrench K e - D v + F the last control period asked of the arm at the
        TCP (world frame, before the joint torque limits); `wrench` is its superimposed part F."""
        return self.internal[kernel.I_IMPEDANCE_WRENCH : kernel.I_IMPEDANCE_WRENCH + 6].copy()

    @property
    def target_wrench(self) -> np.ndarray:
        return self.command[kernel.C_WRENCH : kernel.C_WRENCH + 6].copy()
