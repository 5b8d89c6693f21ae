"""MuJoCo's control periods as one compiled loop: no Python between two periods.

Contract: `run_periods(...)` does, period by period, exactly what `MujocoBackend.advance` does
after each controller's step: the same MuJoCo calls in the same order on the same arrays, and
the same arithmetic (the TCP twist through the same BLAS routine as numpy's `np.dot`), so an
episode's result is bit-identical either way. It stops after a period in which MuJoCo reported
a divergence (before the state refresh, as `advance` raises) and returns the periods it ran.

MuJoCo's C functions (`FUNCTIONS`, found in the libmujoco the mujoco package ships) and each
arm's controller step (`ArmController.compiled_step`) are called by addresses the loop receives
as arguments, never as constants of its code: so numba caches the compiled loop on disk and a
new process loads it instead of compiling it again. `AVAILABLE` is False where that library is
not found or is not MuJoCo 4 (whose C signatures these are), and the backend keeps its Python loop.
"""

from __future__ import annotations

import ctypes
import glob
import os

import mujoco
import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from backends.robot_interface import ARM_JOINTS, compiled_state_layout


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


# the RobotState buffer's parts, written out for numba's cache (robot_interface.compiled_state_layout)
_Q, _DQ, _J, _M, _BIAS, _POS, _ROT, _TWIST, _ = compiled_state_layout(
    (7, 0, 7, 14, 56, 105, 112, 115, 124, 130), "backends/mujoco_loop.py"
)
# the C signatures below are MuJoCo 4's (mj_fullM took (m, dst, M) in 3.x)
_LIB = _library() if int(mujoco.__version__.split(".")[0]) == 4 else None
AVAILABLE = _LIB is not None
_NAMES = ("mj_step", "mj_step1", "mj_step2", "mj_fullM", "mj_jacSite")
MJ_STEP, MJ_STEP1, MJ_STEP2, MJ_FULLM, MJ_JACSITE = range(len(_NAMES))  # indices into FUNCTIONS
FUNCTIONS = np.array(
    [ctypes.cast(getattr(_LIB, name), ctypes.c_void_p).value for name in _NAMES] if _LIB is not None else [],
    dtype=np.int64,
)


@intrinsic
def call_c(typing_context, address, arguments):
    """Call the C function at `address` with the tuple `arguments` (each passed as its machine
    type: an int64 for a pointer, an int32 for a C int); it returns nothing."""

    def generate(context, builder, signature, values):
        kinds = signature.args[1].types
        function_type = ir.FunctionType(ir.VoidType(), [context.get_value_type(kind) for kind in kinds])
        function = builder.inttoptr(values[0], function_type.as_pointer())
        builder.call(function, [builder.extract_value(values[1], i) for i in range(len(kinds))])
        return context.get_dummy_value()

    return types.void(address, arguments), generate


@njit(cache=True)
def run_periods(
    periods, physics_steps, functions, model, data, steps, step_data, torques, applied, arm_dofs, finger_dofs,
    finger_commands, warnings, watched, states, qpos, qvel, bias, site_xpos, site_xmat, qpos_starts, sites,
    jacobian, full_mass,
):  # fmt: skip
    """Run `periods` control periods; returns how many ran (fewer: MuJoCo warned in the last).

    functions: FUNCTIONS; model, data: the mjModel and mjData addresses; steps[a] and
    step_data[a]: arm a's `compiled_step` and `compiled_data`; torques[a]: its torques, which the step writes;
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
            call_c(steps[arm], (step_data[arm],))
        for arm in range(n_arms):
            for i in range(n):
                applied[arm_dofs[arm] + i] = torques[arm, i]
        for gripper in range(finger_dofs.shape[0]):
            applied[finger_dofs[gripper, 0]] = finger_commands[gripper]
            applied[finger_dofs[gripper, 1]] = finger_commands[gripper]
        call_c(functions[MJ_STEP2], (model, data))
        for _ in range(physics_steps - 1):
            call_c(functions[MJ_STEP], (model, data))
        call_c(functions[MJ_STEP1], (model, data))
        for kind in watched:
            if warnings[kind]:
                return period + 1
        call_c(functions[MJ_FULLM], (model, data, full_mass.ctypes.data))
        for arm in range(n_arms):
            state, dof, address, site = states[arm], arm_dofs[arm], qpos_starts[arm], sites[arm]
            call_c(functions[MJ_JACSITE], (model, data, jacobian_rows, rotation_rows, np.int32(site)))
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
