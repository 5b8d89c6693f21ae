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

Dual-arm scene (scene.gripper set):
- Both arms come from `urdf_with_gripper`; MuJoCo's URDF import fuses the fixed palm into link 7
  and turns the right finger's <mimic> into a joint equality, which is the finger coupling. The
  helper is attached with the prefix "helper_" on a frame at its base pose.
- Collision bits: world 1, peg arm 2, helper arm 4, free objects 8. An arm never touches itself,
  but touches the world, the other arm and the objects; objects touch everything.
- Friction: MuJoCo takes the larger coefficient of the pair, so the fingers and palm carry the
  gripper's 1.0 and everything else 0.3: finger-object pairs are 1.0 and object-environment
  pairs 0.3, as specified (a finger touching the table also gets 1.0; nothing relies on it).
- Grasps: impratio 100 makes friction much stiffer than the normal direction, so a soft contact
  barely creeps under a tangential load (a held peg slips < 1 mm, tests/test_dual_arm.py); the
  noslip post-pass would do the same at twice the step cost. The gripper's geoms use a stiffer
  contact (solref 0.005 s), the finger end stops and the fingers' coupling equality solref
  0.002 s (with the default 0.02 s, the sideways push of the spiral search moved a held peg
  1.2 mm along the closing axis); the finger joints have 20 N s/m damping, integrated
  implicitly. The gripper's geoms have condim 4: torsional friction, the gripper's
  torsional_friction (the pair takes the larger value: 0.015 m against everything). Finger
  forces are constant over a control period: closing, -F on each finger joint; opening,
  +max_force until the joint limit.
"""

from __future__ import annotations

import collections

import mujoco
import numpy as np

from backends.robot_interface import Pose, RobotBackend, SimulationDiverged, rotation_to_quaternion
from backends.robot_model import peg_inertia, urdf_with_gripper
from backends.scene import EpisodeSetup, SceneDescription

ROBOT_COLLISION = (2, 0)  # contype, conaffinity: touches the world, never itself
WORLD_COLLISION = (1, 3)
PEG_COLLISION = (1, 1)
# dual-arm scene
DUAL_WORLD_COLLISION = (1, 2 | 4 | 8)
ARM_COLLISION = ((2, 4 | 8), (4, 2 | 8))  # per arm: the other arm and the objects
OBJECT_COLLISION = (8, 1 | 2 | 4 | 8)
FINGER_DAMPING = 20.0  # N s/m
GRIP_SOLREF = (0.005, 1.0)
IMPRATIO = 100.0
LIMIT_SOLREF = (0.002, 1.0)  # finger end stops: stiff, so the opening force does not push through them
NOSLIP_ITERATIONS = 0  # the noslip post-pass (removes creep) doubles the step cost; impratio 100 holds grasps as well
ARM_PREFIXES = ("", "helper_")
# MuJoCo's alarms that it reset its data (bad position, velocity or acceleration): a divergence
_BAD = mujoco.mjtWarning
DIVERGENCE_WARNINGS = tuple(int(w) for w in (_BAD.mjWARN_BADQPOS, _BAD.mjWARN_BADQVEL, _BAD.mjWARN_BADQACC))
# MuJoCo's warnings come here, not to stdout and a MUJOCO_LOG.TXT where the user stands: the
# divergence they announce is reported by the episode instead
ENGINE_WARNINGS: collections.deque[str] = collections.deque(maxlen=20)
mujoco.set_mju_user_warning(ENGINE_WARNINGS.append)


class MujocoBackend(RobotBackend):
    name = "mujoco"

    def __init__(self, scene: SceneDescription, physics_dt: float) -> None:
        super().__init__(scene, physics_dt)
        self.model = build_model(scene, physics_dt)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._dual = scene.gripper is not None
        self._peg_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "peg")
        self._peg_tip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "peg_tip")
        self._box_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "box")
        self._box_mocap = m.body_mocapid[self._box_body]
        self._full_mass = np.zeros((m.nv, m.nv))
        self._jac_scratch = np.zeros((6, m.nv))
        self._contact_force = np.zeros(6)
        # per arm: its TCP site, and the qpos / dof ranges of its 7 joints (contiguous in the model)
        self._tcp_sites, self._arm_qpos, self._arm_dofs = [], [], []
        self._finger_qpos, self._finger_dofs = [], []
        for prefix in ARM_PREFIXES[: len(self.arm_names)]:
            self._tcp_sites.append(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{prefix}tcp"))
            first = m.joint(f"{prefix}lbr_iiwa_joint_1")
            self._arm_qpos.append(slice(first.qposadr[0], first.qposadr[0] + 7))
            self._arm_dofs.append(slice(first.dofadr[0], first.dofadr[0] + 7))
            if self._dual:
                fingers = [m.joint(f"{prefix}finger_{side}_joint") for side in ("left", "right")]
                self._finger_qpos.append([int(j.qposadr[0]) for j in fingers])
                self._finger_dofs.append([int(j.dofadr[0]) for j in fingers])
        self._tcp_site = self._tcp_sites[0]
        self._torques = np.zeros((len(self.arm_names), 7))
        if self._dual:
            self._peg_body = m.body("peg").id
            self._peg_qpos = m.joint("peg_free").qposadr[0]
            self._flange_bodies = [m.body(f"{prefix}lbr_iiwa_link_7").id for prefix in ARM_PREFIXES]
            hand_bodies = {
                m.body(f"{prefix}{name}").id
                for prefix in ARM_PREFIXES
                for name in ("lbr_iiwa_link_7", "finger_left", "finger_right")
            }
            self._hand_geom = np.isin(m.geom_bodyid, sorted(hand_bodies))
            self._obstacle_qpos = [m.joint(f"{o.name}_free").qposadr[0] for o in scene.obstacles]

    @staticmethod
    def engine_version() -> str:
        return mujoco.__version__

    def reset(self, setup: EpisodeSetup) -> None:
        m, d, scene = self.model, self.data, self.scene
        mujoco.mj_resetData(m, d)
        d.qpos[self._arm_qpos[0]] = scene.start_configurations[setup.start_configuration]
        d.mocap_pos[self._box_mocap] = setup.box_position(scene)
        self.gripper_force[:] = 0.0
        if self._dual:
            self._place_dual_arm_objects(setup)
        mujoco.mj_step1(m, d)
        self._refresh_state()

    def _place_dual_arm_objects(self, setup: EpisodeSetup) -> None:
        m, d, scene = self.model, self.data, self.scene
        gripper, peg = scene.gripper, scene.peg
        d.qpos[self._arm_qpos[1]] = scene.helper.start_configuration
        for fingers in self._finger_qpos:
            d.qpos[fingers] = gripper.max_opening / 2
        for address, obstacle in zip(self._obstacle_qpos, scene.obstacles, strict=True):
            d.qpos[address : address + 3] = setup.obstacle_position(scene, obstacle)
            d.qpos[address + 3 : address + 7] = (1.0, 0.0, 0.0, 0.0)
        peg_pose = d.qpos[self._peg_qpos : self._peg_qpos + 7]
        if scene.peg_on_table is None:  # in the peg arm's hand, fingers touching it, holding
            mujoco.mj_kinematics(m, d)
            flange = self._flange_bodies[0]
            axis = d.xmat[flange].reshape(3, 3)[:, 2]
            peg_pose[:3] = d.xpos[flange] + axis * (peg.flange_offset + peg.length / 2)
            peg_pose[3:] = d.xquat[flange]
            d.qpos[self._finger_qpos[0]] = peg.diameter / 2
            self.gripper_force[0] = gripper.max_force
        else:  # standing on its tip on the table: its z axis (out of the tip) points down
            peg_pose[:3] = (*scene.peg_on_table, peg.length / 2)
            peg_pose[3:] = (0.0, 1.0, 0.0, 0.0)

    def set_arm_state(self, q: np.ndarray, dq: np.ndarray, arm: int = 0) -> None:
        m, d = self.model, self.data
        d.qpos[self._arm_qpos[arm]] = q
        d.qvel[self._arm_dofs[arm]] = dq
        mujoco.mj_step1(m, d)
        self._refresh_state()

    def advance(self, joint_torques: np.ndarray, physics_steps: int) -> None:
        self.check_finite()
        self.replay(joint_torques, physics_steps)
        warnings = self.data.warning
        for kind in DIVERGENCE_WARNINGS:
            if warnings[kind].number:
                last = ENGINE_WARNINGS[-1].strip() if ENGINE_WARNINGS else "a bad value in the state"
                raise SimulationDiverged(f"MuJoCo reset its state: {last}")
        self._refresh_state()

    def replay(self, joint_torques: np.ndarray, physics_steps: int) -> None:
        m, d = self.model, self.data
        if self._dual:
            torques = np.reshape(joint_torques, (2, 7))
            applied = d.qfrc_applied
            for arm in (0, 1):
                applied[self._arm_dofs[arm]] = torques[arm]
                force = self.gripper_force[arm]
                applied[self._finger_dofs[arm]] = -force if force > 0.0 else self.scene.gripper.max_force
        else:
            d.qfrc_applied[self._arm_dofs[0]] = joint_torques
        mujoco.mj_step2(m, d)
        if physics_steps > 1:
            mujoco.mj_step(m, d, physics_steps - 1)
        mujoco.mj_step1(m, d)

    def _refresh_state(self) -> None:
        m, d = self.model, self.data
        mujoco.mj_fullM(m, d, self._full_mass)
        jac = self._jac_scratch
        for s, site, qpos, dofs in zip(self.states, self._tcp_sites, self._arm_qpos, self._arm_dofs, strict=True):
            s.q[:] = d.qpos[qpos]
            s.dq[:] = d.qvel[dofs]
            mujoco.mj_jacSite(m, d, jac[:3], jac[3:], site)
            s.jacobian[:] = jac[:, dofs]
            s.mass_matrix[:] = self._full_mass[dofs, dofs]
            s.bias[:] = d.qfrc_bias[dofs]
            s.tcp_position[:] = d.site_xpos[site]
            s.tcp_rotation.flat[:] = d.site_xmat[site]
            np.dot(s.jacobian, s.dq, out=s.tcp_twist)

    def finger_positions(self, arm: int) -> tuple[float, float]:
        if not self._dual:
            return super().finger_positions(arm)
        left, right = self._finger_qpos[arm]
        return float(self.data.qpos[left]), float(self.data.qpos[right])

    @property
    def time(self) -> float:
        return float(self.data.time)

    def object_pose(self, name: str) -> Pose:
        if name == "peg" and not self._dual:
            return Pose(self.state.tcp_position.copy(), self.state.tcp_quaternion())
        if name == "peg":
            rotation = self.data.site_xmat[self._peg_tip].reshape(3, 3)
            return Pose(self.data.site_xpos[self._peg_tip].copy(), rotation_to_quaternion(rotation))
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
        tcp = d.site_xpos[self._peg_tip] if self._dual else d.site_xpos[self._tcp_site]
        for i in range(d.ncon):
            contact = d.contact[i]
            if self._peg_geom != contact.geom1 and self._peg_geom != contact.geom2:
                continue
            if self._dual and (self._hand_geom[contact.geom1] or self._hand_geom[contact.geom2]):
                continue  # the hand holding the peg is not the environment
            mujoco.mj_contactForce(self.model, d, i, self._contact_force)
            frame = contact.frame.reshape(3, 3)  # rows: normal, tangent 1, tangent 2
            force = frame.T @ self._contact_force[:3]  # on geom2, from geom1
            if contact.geom1 == self._peg_geom:
                force = -force
            wrench[:3] += force
            wrench[3:] += np.cross(contact.pos - tcp, force)
        return wrench


def build_model(scene: SceneDescription, physics_dt: float) -> mujoco.MjModel:
    if scene.gripper is not None:
        return build_dual_arm_model(scene, physics_dt)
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
    _add_world(world, scene, WORLD_COLLISION)
    _add_obstacles(world, scene, WORLD_COLLISION)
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


def build_dual_arm_model(scene: SceneDescription, physics_dt: float) -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_string(urdf_with_gripper(scene, 0))
    spec.option.timestep = physics_dt
    spec.option.gravity = (0.0, 0.0, -scene.gravity)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = IMPRATIO
    spec.option.noslip_iterations = NOSLIP_ITERATIONS
    helper_spec = mujoco.MjSpec.from_string(urdf_with_gripper(scene, 1))
    helper = scene.helper
    yaw = helper.base_yaw / 2
    frame = spec.worldbody.add_frame(pos=helper.base_position, quat=(np.cos(yaw), 0.0, 0.0, np.sin(yaw)))
    frame.attach_body(helper_spec.body("lbr_iiwa_link_0"), ARM_PREFIXES[1], "")
    gripper = scene.gripper
    for arm, prefix in enumerate(ARM_PREFIXES):
        flange = spec.body(f"{prefix}lbr_iiwa_link_7")
        flange.add_site(name=f"{prefix}tcp", pos=(0.0, 0.0, scene.tcp_offset(arm)))
        hand = {f"{prefix}palm", f"{prefix}finger_left", f"{prefix}finger_right"}
        for body in spec.bodies:
            if not body.name.startswith(prefix) or (arm == 0 and body.name.startswith(ARM_PREFIXES[1])):
                continue
            for geom in body.geoms:
                geom.contype, geom.conaffinity = ARM_COLLISION[arm]
                if body.name in hand and geom.type == mujoco.mjtGeom.mjGEOM_BOX:  # palm and fingers
                    geom.friction = (gripper.friction, gripper.torsional_friction, 0.0001)
                    geom.condim = 4  # with torsional friction
                    geom.solref = GRIP_SOLREF
    for coupling in spec.equalities:  # the fingers' mimic couplings
        coupling.solref = LIMIT_SOLREF
    for joint in spec.joints:
        joint.damping = (FINGER_DAMPING if "finger" in joint.name else 0.0, 0.0, 0.0)
        if "finger" in joint.name:
            joint.solref_limit = LIMIT_SOLREF
    world = spec.worldbody
    _add_world(world, scene, DUAL_WORLD_COLLISION)
    _add_obstacles(world, scene, OBJECT_COLLISION)
    peg = scene.peg
    peg_body = world.add_body(name="peg")
    peg_body.add_freejoint(name="peg_free")
    peg_body.mass = peg.mass
    peg_body.inertia = peg_inertia(scene)
    peg_body.ipos = (0.0, 0.0, 0.0)
    peg_body.explicitinertial = True
    peg_body.add_geom(
        name="peg",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=(peg.diameter / 2, peg.length / 2, 0.0),
        friction=(peg.friction, 0.005, 0.0001),
        contype=OBJECT_COLLISION[0],
        conaffinity=OBJECT_COLLISION[1],
        rgba=(0.5, 0.2, 0.8, 1.0),
    )
    peg_body.add_site(name="peg_tip", pos=(0.0, 0.0, peg.length / 2))
    return spec.compile()


def _add_world(world, scene: SceneDescription, collision: tuple[int, int]) -> None:
    """The table and the (mocap) box with the hole."""
    world.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=scene.table_half_size,
        pos=(0.0, 0.0, -scene.table_half_size[2]),
        friction=(scene.table_friction, 0.005, 0.0001),
        contype=collision[0],
        conaffinity=collision[1],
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
            contype=collision[0],
            conaffinity=collision[1],
            rgba=(0.9, 0.5, 0.1, 1.0),
        )


def _add_obstacles(world, scene: SceneDescription, collision: tuple[int, int]) -> None:
    """Free box obstacles, at their world position (reset moves those placed on the hole)."""
    for obstacle in scene.obstacles:
        body = world.add_body(name=obstacle.name, pos=obstacle.position)
        body.add_freejoint(name=f"{obstacle.name}_free")
        body.add_geom(
            name=obstacle.name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=obstacle.half_size,
            mass=obstacle.mass,
            friction=(obstacle.friction, 0.005, 0.0001),
            contype=collision[0],
            conaffinity=collision[1],
        )
