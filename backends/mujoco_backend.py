"""MuJoCo adapter: builds the scene with MjSpec from the URDF and serves the robot interface.

Engine facts this module handles:
- The URDF's joint damping (0.5) is set to 0 on every engine so all of them see the same arm;
  damping is the controller's job.
- Robot links would collide with each other (link 0 is welded to the world): robot geoms get
  contype 2 / conaffinity 0, so they touch the world but never each other.
- MuJoCo combines friction by taking the maximum of the two geoms; every geom in the scene gets
  the same coefficient, so the effective coefficient is that value (0.3).
- Contacts: elliptic cone, multi-point convex collision (on by default in MuJoCo 4),
  implicitfast integration.
- Quaternions are (w, x, y, z) in MuJoCo already.
- The control period uses mj_step1 / mj_step2: the state the controller reads is exactly the one
  the next integration starts from, at no extra cost over plain mj_step.
"""

from __future__ import annotations

import mujoco
import numpy as np

from backends.robot_interface import Pose, RobotBackend
from backends.robot_model import peg_inertia
from backends.scene import EpisodeSetup, SceneDescription

ROBOT_COLLISION = (2, 0)  # contype, conaffinity: touches the world, never itself
WORLD_COLLISION = (1, 3)
PEG_COLLISION = (1, 1)


class MujocoBackend(RobotBackend):
    name = "mujoco"

    def __init__(self, scene: SceneDescription, physics_dt: float) -> None:
        super().__init__(scene, physics_dt)
        self.model = build_model(scene, physics_dt)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._tcp_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp")
        self._peg_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "peg")
        self._box_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "box")
        self._box_mocap = m.body_mocapid[self._box_body]
        self._full_mass = np.zeros((m.nv, m.nv))
        self._jac_linear = self.state.jacobian[:3]
        self._jac_angular = self.state.jacobian[3:]
        self._jac_scratch = np.zeros((6, m.nv)) if m.nv != 7 else None
        self._contact_force = np.zeros(6)
        self._arm_dofs = slice(0, 7)  # the arm's joints come first in the model (URDF loaded first)

    @staticmethod
    def engine_version() -> str:
        return mujoco.__version__

    def reset(self, setup: EpisodeSetup) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self._arm_dofs] = self.scene.start_configurations[setup.start_configuration]
        d.mocap_pos[self._box_mocap] = setup.box_position(self.scene)
        mujoco.mj_step1(m, d)
        self._refresh_state()

    def set_arm_state(self, q: np.ndarray, dq: np.ndarray) -> None:
        m, d = self.model, self.data
        d.qpos[self._arm_dofs] = q
        d.qvel[self._arm_dofs] = dq
        mujoco.mj_step1(m, d)
        self._refresh_state()

    def advance(self, joint_torques: np.ndarray, physics_steps: int) -> None:
        self.replay(joint_torques, physics_steps)
        self._refresh_state()

    def replay(self, joint_torques: np.ndarray, physics_steps: int) -> None:
        m, d = self.model, self.data
        d.qfrc_applied[self._arm_dofs] = joint_torques
        mujoco.mj_step2(m, d)
        if physics_steps > 1:
            mujoco.mj_step(m, d, physics_steps - 1)
        mujoco.mj_step1(m, d)

    def _refresh_state(self) -> None:
        m, d, s = self.model, self.data, self.state
        s.q[:] = d.qpos[self._arm_dofs]
        s.dq[:] = d.qvel[self._arm_dofs]
        if self._jac_scratch is None:
            mujoco.mj_jacSite(m, d, self._jac_linear, self._jac_angular, self._tcp_site)
            mujoco.mj_fullM(m, d, s.mass_matrix)
        else:
            mujoco.mj_jacSite(m, d, self._jac_scratch[:3], self._jac_scratch[3:], self._tcp_site)
            s.jacobian[:] = self._jac_scratch[:, self._arm_dofs]
            mujoco.mj_fullM(m, d, self._full_mass)
            s.mass_matrix[:] = self._full_mass[self._arm_dofs, self._arm_dofs]
        s.bias[:] = d.qfrc_bias[self._arm_dofs]
        s.tcp_position[:] = d.site_xpos[self._tcp_site]
        s.tcp_rotation.flat[:] = d.site_xmat[self._tcp_site]
        np.dot(s.jacobian, s.dq, out=s.tcp_twist)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def object_pose(self, name: str) -> Pose:
        if name == "peg":
            return Pose(self.state.tcp_position.copy(), self.state.tcp_quaternion())
        body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
        if body < 0:
            raise KeyError(f"no object named {name!r} in the scene")
        return Pose(self.data.xpos[body].copy(), self.data.xquat[body].copy())

    def peg_contact_wrench(self) -> np.ndarray:
        # After mj_step1 the contact list is the current one but constraint forces are not yet
        # solved: solve them now for the torques being held (mj_step2 repeats exactly this work,
        # so the trajectory is unchanged).
        d = self.data
        mujoco.mj_fwdActuation(self.model, d)
        mujoco.mj_fwdAcceleration(self.model, d)
        mujoco.mj_fwdConstraint(self.model, d)
        wrench = np.zeros(6)
        tcp = d.site_xpos[self._tcp_site]
        for i in range(d.ncon):
            contact = d.contact[i]
            if self._peg_geom != contact.geom1 and self._peg_geom != contact.geom2:
                continue
            mujoco.mj_contactForce(self.model, d, i, self._contact_force)
            frame = contact.frame.reshape(3, 3)  # rows: normal, tangent 1, tangent 2
            force = frame.T @ self._contact_force[:3]  # on geom2, from geom1
            if contact.geom1 == self._peg_geom:
                force = -force
            wrench[:3] += force
            wrench[3:] += np.cross(contact.pos - tcp, force)
        return wrench


def build_model(scene: SceneDescription, physics_dt: float) -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(str(scene.robot_urdf))
    spec.option.timestep = physics_dt
    spec.option.gravity = (0.0, 0.0, -scene.gravity)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    for joint in spec.joints:
        joint.damping = (0.0, 0.0, 0.0)
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = ROBOT_COLLISION
    world = spec.worldbody
    world.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=scene.table_half_size,
        pos=(0.0, 0.0, -scene.table_half_size[2]),
        friction=(scene.table_friction, 0.005, 0.0001),
        contype=WORLD_COLLISION[0],
        conaffinity=WORLD_COLLISION[1],
    )
    box = world.add_body(name="box", mocap=True)
    for i, part in enumerate(scene.box.primitives()):
        box.add_geom(
            name=f"box_part_{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=part.half_size,
            pos=part.center,
            euler=(0.0, 0.0, part.yaw),
            friction=(scene.box.friction, 0.005, 0.0001),
            contype=WORLD_COLLISION[0],
            conaffinity=WORLD_COLLISION[1],
            rgba=(0.9, 0.5, 0.1, 1.0),
        )
    for obstacle in scene.obstacles:
        body = world.add_body(name=obstacle.name, pos=obstacle.position)
        body.add_freejoint(name=f"{obstacle.name}_free")
        body.add_geom(
            name=obstacle.name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=obstacle.half_size,
            mass=obstacle.mass,
            friction=(obstacle.friction, 0.005, 0.0001),
            contype=WORLD_COLLISION[0],
            conaffinity=WORLD_COLLISION[1],
        )
    flange = spec.body("lbr_iiwa_link_7")
    peg = scene.peg
    radius = peg.diameter / 2
    half_length = peg.length / 2
    # a welded child body: MuJoCo fuses it into the flange link, keeping its inertia
    peg_body = flange.add_body(name="peg", pos=(0.0, 0.0, peg.flange_offset + half_length))
    peg_body.mass = peg.mass
    peg_body.inertia = peg_inertia(scene)
    peg_body.ipos = (0.0, 0.0, 0.0)  # centre of mass at the body origin (left unset, MuJoCo misplaces it)
    peg_body.explicitinertial = True
    peg_body.add_geom(
        name="peg",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=(radius, half_length, 0.0),
        friction=(peg.friction, 0.005, 0.0001),
        contype=PEG_COLLISION[0],
        conaffinity=PEG_COLLISION[1],
        rgba=(0.5, 0.2, 0.8, 1.0),
    )
    peg_body.add_site(name="tcp", pos=(0.0, 0.0, half_length))
    return spec.compile()
