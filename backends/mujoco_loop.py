"""MuJoCo's control periods as one compiled loop: no Python between two periods.

Contract: `run_periods(...)` does, period by period, exactly what `MujocoBackend.advance` does
after each controller's step: the same MuJoCo calls in the same order on the same arrays, and
the same arithmetic (the TCP twist through the same BLAS routine as numpy's `np.dot`), so an
episode's result is bit-identical either way. It stops after a period in which MuJoCo reported
a divergence (before the state refresh, as `advance` raises) and returns the periods it ran.

MuJoCo's C functions are reached through ctypes pointers into the libmujoco the mujoco package
ships; `AVAILABLE` is False where that library is not found or is not MuJoCo 4 (whose C
signatures these are), and the backend keeps its Python loop. numba cannot cache the loop (its
ctypes pointers, and the controller's kernel passed as a dispatcher, whose type names the
function's address), so it compiles once per process (~1.7 s on the 2-core machine).
"""

from __future__ import annotations

import ctypes
import glob
import os

import mujoco
import numpy as np
from numba import njit

from backends.robot_interface import ARM_JOINTS, state_offsets


def _library() -> ctypes.CDLL | None:
    folder = os.path.dirname(mujoco.__file__)
    patterns = ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll")  # Linux, macOS, Windows
    names = sorted(name for pattern in patterns for name in glob.glob(os.path.join(folder, pattern)))
    for name in names:
        try:
            return ctypes.CDLL(name)
        except OSError:
            continue
    return None


_Q, _DQ, _J, _M, _BIAS, _POS, _ROT, _TWIST, _ = state_offsets(ARM_JOINTS)  # the RobotState buffer's parts
# the C signatures below are MuJoCo 4's (mj_fullM took (m, dst, M) in 3.x)
_LIB = _library() if int(mujoco.__version__.split(".")[0]) == 4 else None
AVAILABLE = _LIB is not None
_ADDRESS = ctypes.c_uint64  # mjModel*, mjData*, mjtNum*: pointers passed as 64-bit addresses

if _LIB is not None:
    _step = ctypes.CFUNCTYPE(None, _ADDRESS, _ADDRESS)(("mj_step", _LIB))
    _step1 = ctypes.CFUNCTYPE(None, _ADDRESS, _ADDRESS)(("mj_step1", _LIB))
    _step2 = ctypes.CFUNCTYPE(None, _ADDRESS, _ADDRESS)(("mj_step2", _LIB))
    _full_mass = ctypes.CFUNCTYPE(None, _ADDRESS, _ADDRESS, _ADDRESS)(("mj_fullM", _LIB))
    _jacobian = ctypes.CFUNCTYPE(None, _ADDRESS, _ADDRESS, _ADDRESS, _ADDRESS, ctypes.c_int)(("mj_jacSite", _LIB))


@njit(cache=False)
def run_periods(
    periods, physics_steps, model, data, control_step, controls, torques, applied, arm_dofs, finger_dofs,
    finger_commands, warnings, watched, states, qpos, qvel, bias, site_xpos, site_xmat, qpos_starts, sites,
    jacobian, full_mass,
):  # fmt: skip
    """Run `periods` control periods; returns how many ran (fewer: MuJoCo warned in the last).

    controls[a]: arm a's control_step arguments; torques[a]: its torques, which they write;
    arm_dofs[a] / qpos_starts[a]: its first dof / qpos address; finger_dofs[g] and
    finger_commands[g]: a gripper's two finger dofs and its force for these periods; watched:
    indices into warnings (MuJoCo's per-kind counts) that mean divergence; states[a]: arm a's
    RobotState buffer (layout in backends/robot_interface.py); jacobian (6, nv) and full_mass
    (nv, nv): where MuJoCo writes them (the state's own arrays when the arm is the whole model).
    """
    n_arms, n = torques.shape[0], ARM_JOINTS
    nv = full_mass.shape[0]
    jacobian_rows = jacobian.ctypes.data
    rotation_rows = jacobian_rows + 3 * nv * 8
    for period in range(periods):
        for arm in range(n_arms):
            control_step(*controls[arm])
        for arm in range(n_arms):
            for i in range(n):
                applied[arm_dofs[arm] + i] = torques[arm, i]
        for gripper in range(finger_dofs.shape[0]):
            applied[finger_dofs[gripper, 0]] = finger_commands[gripper]
            applied[finger_dofs[gripper, 1]] = finger_commands[gripper]
        _step2(model, data)
        for _ in range(physics_steps - 1):
            _step(model, data)
        _step1(model, data)
        for kind in watched:
            if warnings[kind]:
                return period + 1
        _full_mass(model, data, full_mass.ctypes.data)
        for arm in range(n_arms):
            state, dof, address, site = states[arm], arm_dofs[arm], qpos_starts[arm], sites[arm]
            _jacobian(model, data, jacobian_rows, rotation_rows, site)
            for i in range(n):
                state[_Q + i] = qpos[address + i]
                state[_DQ + i] = qvel[dof + i]
                state[_BIAS + i] = bias[dof + i]
                for row in range(6):
                    state[_J + row * n + i] = jacobian[row, dof + i]
                for column in range(n):
                    state[_M + i * n + column] = full_mass[dof + i, dof + column]
            for i in range(3):
                state[_POS + i] = site_xpos[site, i]
            for i in range(9):
                state[_ROT + i] = site_xmat[site, i]
            np.dot(state[_J:_M].reshape(6, n), state[_DQ:_J], state[_TWIST : _TWIST + 6])
    return periods
