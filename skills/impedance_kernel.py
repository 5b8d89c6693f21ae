"""The compiled per-step core of the motion generator and Cartesian impedance controller.

Why compiled: the controller runs at 500 Hz and a plain numpy version spends most of an
episode in Python call overhead (about 0.13 of physics-only speed). One numba function per
control period, reading the backend's state buffer and writing into preallocated arrays,
does all of it: motion generation, spiral overlay, rate limits and the control law.

Buffers (float64, all made once by `CartesianImpedanceController`):
- state: the `RobotState` buffer of a 7-joint arm (see backends/robot_interface.py).
- command: what the tree asks for (layout C_* below), written at the tree rate.
- internal: the controller's own evolving state (layout I_* below).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from llvmlite import ir
from numba import carray, cfunc, njit, types
from numba.core.ccallback import CFunc
from numba.extending import intrinsic

from backends.robot_interface import ARM_JOINTS, compiled_state_layout

N = ARM_JOINTS

# RobotState layout for N joints, written out for numba's cache (robot_interface.compiled_state_layout)
S_Q, S_DQ, S_J, S_M, S_BIAS, S_POS, S_ROT, S_TWIST, STATE_SIZE = compiled_state_layout(
    (7, 0, 7, 14, 56, 105, 112, 115, 124, 130), "skills/impedance_kernel.py"
)

# command layout
C_GOAL_POS = 0  # 3: linear motion goal, world frame (m)
C_GOAL_ROT = 3  # 9: goal orientation, row-major rotation matrix
C_MAX_VEL = 12  # m/s
C_MAX_ACC = 13  # m/s^2
C_MAX_DEC = 14  # m/s^2
C_STIFFNESS = 15  # 6: target stiffness, N/m x3 then N m/rad x3
C_WRENCH = 21  # 6: target superimposed wrench, world frame, N and N m
C_SPIRAL_ON = 27  # 1.0 while the spiral overlay runs
C_SPIRAL_VEL = 28  # path velocity, m/s
C_SPIRAL_PITCH = 29  # radius growth per turn, m
C_SPIRAL_RADIUS = 30  # maximum radius, m
C_POSTURE = 31  # 7: null-space posture, rad
C_POSTURE_K = 38  # null-space stiffness, N m/rad
C_DAMPING_RATIO = 39
C_K_RATE_T = 40  # stiffness rate limit, N/m/s
C_K_RATE_R = 41  # N m/rad/s
C_W_RATE_F = 42  # wrench rate limit, N/s
C_W_RATE_T = 43  # N m/s
C_TAU_RATE = 44  # joint torque rate limit, N m/s
C_TAU_MAX = 45  # 7: joint torque limits, N m
C_MIN_DAMPING_T = 52  # N s/m, damping floor of a translational axis
C_MIN_DAMPING_R = 53  # N m s/rad
C_SPIRAL_TILT = 54  # rad: the TCP leans its leading edge down, into the spiral's direction of travel
C_HOLE_FOUND_DROP = 55  # m below the goal's height at which the spiral holds where the TCP is (0: never)
COMMAND_SIZE = 56

# internal layout
I_SETPOINT = 0  # 3: current point of the linear motion
I_SPEED = 3  # current speed along the path, m/s
I_STIFFNESS = 4  # 6: current (ramped) stiffness
I_WRENCH = 10  # 6: current (ramped) superimposed wrench
I_TAU_PREV = 16  # 7: torque sent last period
I_SPIRAL_ANGLE = 23
I_SPIRAL_R = 24
I_SPIRAL_DIR = 25  # +1 growing, -1 shrinking
I_OFFSET = 26  # 3: spiral offset applied this period
I_REMAINING = 29  # distance from setpoint to goal, m
I_IMPEDANCE_WRENCH = 30  # 6: K e - D v + F asked of the arm at the TCP this period, world frame (before torque limits)
I_HOLE_FOUND = 36  # 1.0 while the spiral holds where the TCP dropped (C_HOLE_FOUND_DROP)
INTERNAL_SIZE = 37


@njit(cache=True)
def _approach(current: float, target: float, max_step: float) -> float:
    if target > current + max_step:
        return current + max_step
    if target < current - max_step:
        return current - max_step
    return target


@njit(cache=True)
def _cholesky_solve(a: np.ndarray, b: np.ndarray, work: np.ndarray) -> None:
    """Solve a x = b in place of b for symmetric positive definite a (n x n), b (n x m)."""
    n = a.shape[0]
    for i in range(n):
        for j in range(i + 1):
            s = a[i, j]
            for k in range(j):
                s -= work[i, k] * work[j, k]
            if i == j:
                work[i, i] = math.sqrt(max(s, 1e-12))
            else:
                work[i, j] = s / work[j, j]
    m = b.shape[1]
    for c in range(m):
        for i in range(n):
            s = b[i, c]
            for k in range(i):
                s -= work[i, k] * b[k, c]
            b[i, c] = s / work[i, i]
        for i in range(n - 1, -1, -1):
            s = b[i, c]
            for k in range(i + 1, n):
                s -= work[k, i] * b[k, c]
            b[i, c] = s / work[i, i]


@njit(cache=True)
def _advance_spiral(command: np.ndarray, internal: np.ndarray, pos: np.ndarray, remaining: float, dt: float) -> None:
    """One period of the spiral overlay, or of its hold where the hole was found.

    Hole found: once the linear motion has arrived, a TCP more than C_HOLE_FOUND_DROP below the
    goal's height has dropped into the hole; the offset then puts the setpoint on the TCP and the
    spiral stops there. Should the TCP rise above half that depth again (it rode out over the
    rim), the spiral goes on from where it stopped.
    """
    drop = command[C_HOLE_FOUND_DROP]
    if drop > 0.0:
        depth = command[C_GOAL_POS + 2] - pos[2]
        if internal[I_HOLE_FOUND] > 0.5:
            if depth > 0.5 * drop:
                return
            internal[I_HOLE_FOUND] = 0.0
        elif remaining == 0.0 and depth > drop:
            internal[I_HOLE_FOUND] = 1.0
            internal[I_OFFSET] = pos[0] - internal[I_SETPOINT]
            internal[I_OFFSET + 1] = pos[1] - internal[I_SETPOINT + 1]
            return
    r = internal[I_SPIRAL_R]
    dtheta = command[C_SPIRAL_VEL] * dt / (r + 0.001)
    internal[I_SPIRAL_ANGLE] += dtheta
    r += internal[I_SPIRAL_DIR] * dtheta * command[C_SPIRAL_PITCH] / (2.0 * math.pi)
    if r >= command[C_SPIRAL_RADIUS]:
        r = command[C_SPIRAL_RADIUS]
        internal[I_SPIRAL_DIR] = -1.0
    elif r <= 0.0:
        r = 0.0
        internal[I_SPIRAL_DIR] = 1.0
    internal[I_SPIRAL_R] = r
    internal[I_OFFSET] = r * math.cos(internal[I_SPIRAL_ANGLE])
    internal[I_OFFSET + 1] = r * math.sin(internal[I_SPIRAL_ANGLE])


@njit(cache=True)
def control_step(
    state: np.ndarray,
    command: np.ndarray,
    internal: np.ndarray,
    scratch: np.ndarray,
    torque: np.ndarray,
    dt: float,
) -> None:
    """One control period: advance the motion generator, then write joint torques."""
    q = state[S_Q : S_Q + N]
    dq = state[S_DQ : S_DQ + N]
    jac = state[S_J : S_J + 6 * N].reshape(6, N)
    mass = state[S_M : S_M + N * N].reshape(N, N)
    bias = state[S_BIAS : S_BIAS + N]
    pos = state[S_POS : S_POS + 3]
    rot = state[S_ROT : S_ROT + 9].reshape(3, 3)
    twist = state[S_TWIST : S_TWIST + 6]

    # --- linear motion: speed profile toward the goal with acceleration limits
    remaining = 0.0
    for i in range(3):
        d = command[C_GOAL_POS + i] - internal[I_SETPOINT + i]
        remaining += d * d
    remaining = math.sqrt(remaining)
    speed = internal[I_SPEED]
    stop_speed = math.sqrt(2.0 * command[C_MAX_DEC] * remaining)
    target_speed = min(command[C_MAX_VEL], stop_speed)
    if speed < target_speed:
        speed = min(speed + command[C_MAX_ACC] * dt, target_speed)
    else:
        speed = max(speed - command[C_MAX_DEC] * dt, target_speed)
    travel = speed * dt
    if remaining <= travel or remaining < 1e-9:
        for i in range(3):
            internal[I_SETPOINT + i] = command[C_GOAL_POS + i]
        remaining = 0.0
        speed = 0.0
    else:
        for i in range(3):
            d = command[C_GOAL_POS + i] - internal[I_SETPOINT + i]
            internal[I_SETPOINT + i] += d * travel / remaining
        remaining -= travel
    internal[I_SPEED] = speed
    internal[I_REMAINING] = remaining

    # --- spiral overlay: the radius grows by the pitch per turn up to the maximum, then shrinks
    if command[C_SPIRAL_ON] > 0.5:
        _advance_spiral(command, internal, pos, remaining, dt)
    else:
        internal[I_SPIRAL_ANGLE] = 0.0
        internal[I_SPIRAL_R] = 0.0
        internal[I_SPIRAL_DIR] = 1.0
        internal[I_HOLE_FOUND] = 0.0
        internal[I_OFFSET] = 0.0
        internal[I_OFFSET + 1] = 0.0
    internal[I_OFFSET + 2] = 0.0

    # --- rate-limited stiffness and superimposed wrench
    for i in range(6):
        k_rate = command[C_K_RATE_T] if i < 3 else command[C_K_RATE_R]
        w_rate = command[C_W_RATE_F] if i < 3 else command[C_W_RATE_T]
        internal[I_STIFFNESS + i] = _approach(
            internal[I_STIFFNESS + i], command[C_STIFFNESS + i], k_rate * dt
        )
        internal[I_WRENCH + i] = _approach(internal[I_WRENCH + i], command[C_WRENCH + i], w_rate * dt)

    # --- pose error [position; orientation] in the world frame
    error = scratch[0, :6]
    for i in range(3):
        error[i] = internal[I_SETPOINT + i] + internal[I_OFFSET + i] - pos[i]
    # orientation error: 0.5 * sum_i (r_i x rd_i), r_i the columns of the rotations
    ex = 0.0
    ey = 0.0
    ez = 0.0
    for c in range(3):
        ax, ay, az = rot[0, c], rot[1, c], rot[2, c]
        bx = command[C_GOAL_ROT + c]
        by = command[C_GOAL_ROT + 3 + c]
        bz = command[C_GOAL_ROT + 6 + c]
        ex += ay * bz - az * by
        ey += az * bx - ax * bz
        ez += ax * by - ay * bx
    error[3] = 0.5 * ex
    error[4] = 0.5 * ey
    error[5] = 0.5 * ez
    tilt = command[C_SPIRAL_TILT]
    if tilt != 0.0 and command[C_SPIRAL_ON] > 0.5 and internal[I_HOLE_FOUND] < 0.5:
        # the leading edge down: a turn about the radial axis (cos, sin of the spiral's angle)
        # against the direction of travel (-sin, cos); the hole found, the TCP stands upright
        angle = internal[I_SPIRAL_ANGLE]
        error[3] -= tilt * math.cos(angle)
        error[4] -= tilt * math.sin(angle)

    # --- task-space inertia: lambda = (J M^-1 J^T)^-1
    minv_jt = scratch[1 : 1 + N, :6]  # M^-1 J^T, N x 6
    for i in range(N):
        for j in range(6):
            minv_jt[i, j] = jac[j, i]
    chol = scratch[8 : 8 + N, :N]
    _cholesky_solve(mass, minv_jt, chol)
    task_inv = scratch[15:21, :6]
    for i in range(6):
        for j in range(6):
            s = 0.0
            for k in range(N):
                s += jac[i, k] * minv_jt[k, j]
            task_inv[i, j] = s
        task_inv[i, i] += 1e-6  # keeps lambda finite near singularities
    task_inertia = scratch[21:27, :6]
    for i in range(6):
        for j in range(6):
            task_inertia[i, j] = 1.0 if i == j else 0.0
    _cholesky_solve(task_inv, task_inertia, scratch[27:33, :6])

    # --- impedance wrench: K e - D v + F, D = 2 zeta sqrt(k lambda_ii), at least the floor
    force = internal[I_IMPEDANCE_WRENCH : I_IMPEDANCE_WRENCH + 6]  # kept for readers, at no extra cost
    zeta = command[C_DAMPING_RATIO]
    for i in range(6):
        k = internal[I_STIFFNESS + i]
        damping = 2.0 * zeta * math.sqrt(max(k, 0.0) * task_inertia[i, i])
        floor = command[C_MIN_DAMPING_T] if i < 3 else command[C_MIN_DAMPING_R]
        if damping < floor:
            damping = floor
        force[i] = k * error[i] - damping * twist[i] + internal[I_WRENCH + i]

    # --- null-space posture torque, projected with the dynamically consistent inverse
    posture = scratch[33, :N]
    k_ns = command[C_POSTURE_K]
    for i in range(N):
        d_ns = 2.0 * math.sqrt(k_ns * mass[i, i])
        posture[i] = k_ns * (command[C_POSTURE + i] - q[i]) - d_ns * dq[i]
    # jbar^T tau0 = lambda J M^-1 tau0 = task_inertia (minv_jt^T tau0)
    tmp = scratch[34, :6]
    for j in range(6):
        s = 0.0
        for k in range(N):
            s += minv_jt[k, j] * posture[k]
        tmp[j] = s
    projected = scratch[35, :6]
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += task_inertia[i, j] * tmp[j]
        projected[i] = s

    # --- joint torques with rate and magnitude limits
    max_step = command[C_TAU_RATE] * dt
    for i in range(N):
        s = bias[i] + posture[i]
        for j in range(6):
            s += jac[j, i] * (force[j] - projected[j])
        s = _approach(internal[I_TAU_PREV + i], s, max_step)
        limit = command[C_TAU_MAX + i]
        if s > limit:
            s = limit
        elif s < -limit:
            s = -limit
        internal[I_TAU_PREV + i] = s
        torque[i] = s


SCRATCH_SHAPE = (36, 12)
STEP_DATA_SIZE = 6  # what control_step_c's data holds: the addresses of its six buffers


@intrinsic
def _float64_pointer(typing_context, address):
    def generate(context, builder, signature, values):
        return builder.inttoptr(values[0], ir.DoubleType().as_pointer())

    return types.CPointer(types.float64)(address), generate


@functools.cache
def control_step_c() -> CFunc:
    """`control_step` as a C function `void step(int64_t *data)` (its `.address`), for compiled
    callers (an engine's loop over control periods). data holds the addresses of state, command,
    internal, scratch, torque and of a one-element array holding dt, in that order. Compiled, or
    loaded from numba's cache, at the first call: a process that never needs it does not pay."""
    return cfunc(types.void(types.CPointer(types.int64)), cache=True)(_control_step_c)


def _control_step_c(data):
    addresses = carray(data, STEP_DATA_SIZE)
    control_step(
        carray(_float64_pointer(addresses[0]), STATE_SIZE),
        carray(_float64_pointer(addresses[1]), COMMAND_SIZE),
        carray(_float64_pointer(addresses[2]), INTERNAL_SIZE),
        carray(_float64_pointer(addresses[3]), SCRATCH_SHAPE),
        carray(_float64_pointer(addresses[4]), N),
        carray(_float64_pointer(addresses[5]), 1)[0],
    )


def cached_on_disk() -> bool:
    """Whether this process has `control_step` compiled, or numba's on-disk cache holds it for this
    source (its index matches the file's stamp); False: the first call compiles it, about 10 s.
    Read from numba's cache index without compiling anything; an unreadable index counts as cached
    (nothing to announce that can be known)."""
    if control_step.signatures:
        return True
    try:
        return bool(control_step._cache._cache_file._load_index())
    except Exception:  # numba's private layout changed: say nothing rather than something wrong
        return True
