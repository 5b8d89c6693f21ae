"""PyBullet adapter: loads the arm(s) from the URDF text and serves the robot interface.

Engine facts this module handles:
- Each backend owns its own physics server (`p.DIRECT`) and passes its client id to every
  call, so several backends can live in one process.
- PyBullet's defaults are undone: gravity (0 by default) and the time step (1/240 s) are set
  from the scene and `physics_dt`; the default link damping (0.04 linear and angular) and the
  joint damping are set to 0 (damping is the controller's job, as on every engine); the
  velocity motors every revolute joint gets at load time are switched off (zero force), so
  TORQUE_CONTROL is the only actuation.
- The arm is loaded with URDF_USE_INERTIA_FROM_FILE (PyBullet otherwise recomputes link
  inertias from the collision meshes) and a fixed base. A URDF link without <inertial> gets
  mass 1 kg and unit inertia in PyBullet, so the massless `tcp` link is given an explicit
  zero inertial before loading; the peg is a fixed link of the arm's multibody, so the mass
  matrix, bias and Jacobian include it exactly as in MuJoCo's model.
- Torques set with TORQUE_CONTROL last for one stepSimulation only: they are re-applied
  before every physics step.
- Quaternions are (x, y, z, w) in PyBullet; they are converted to (w, x, y, z) here.
- The TCP pose is the `tcp` link's frame (getLinkState indices 4, 5), not its inertial frame;
  the Jacobian is taken at that frame's origin (its inertial frame coincides with it).
- Bias = calculateInverseDynamics(q, dq, 0): gravity plus Coriolis/centrifugal torques.
- Friction: PyBullet multiplies the lateral friction coefficients of the two surfaces in
  contact (MuJoCo takes their maximum). Every surface gets the square root of its declared
  coefficient, so a pair of scene surfaces, which all declare 0.3, has the effective
  coefficient 0.3 (in general the pair gets the geometric mean of the two declared values).
  An episode's obstacle friction f (`EpisodeSetup.obstacle_frictions`) is set on the obstacle's
  surface as f / sqrt(table friction), so its pair with the table is exactly f; against another
  surface declaring mu it is f sqrt(mu / table) (f against the welded peg and the box, which
  declare the table's 0.3 in the presets). Start yaws are set after the obstacle is built.
  The arm's other links declare no friction: MuJoCo gives them its default 1.0, and max(1.0,
  0.3) = 1.0, so here they get 1.0 / sqrt(box friction), i.e. 1.0 against the box (where the
  flange lands when the peg is fully inserted). Rolling and spinning friction are 0 (except
  the grippers' spinning friction, below), restitution is 0; friction uses the cone model
  (MuJoCo: elliptic), not the default pyramid.
- URDF cylinders become polygonal convex hulls in PyBullet unless URDF_USE_IMPLICIT_CYLINDER
  is given: the peg, and the flange's collision cylinders (`robot_model.FLANGE_CYLINDERS`, in
  place of link 7's mesh), are loaded as true cylinders, like MuJoCo's.
- Bullet pads convex hulls with a 1 mm collision margin (PyBullet cannot change it for an
  arm link), so the arm's mesh links are 1 mm larger than in MuJoCo. Boxes and cylinders keep
  their exact size (their margin lies inside the shape): the flange's face, the end stop of a
  full insertion, stops the peg tip at 49.0 mm below the box top, as on MuJoCo (48.0 mm with
  the mesh).
- The flange's mesh resting on the box's primitives once the peg was fully inserted cost most
  of a step (baseline seed 1: 420 us a step after the insertion, 64 us before it); with its
  cylinders 224 us. Solver iterations and SAT collision did not change that.
- Robot self-collision is off (PyBullet's default for URDFs), the arm collides with the world;
  a welded base is never checked against the table it stands on.
- Collision groups (group in the partner's mask both ways): world (table, the box's floor and
  frame), arm links, peg, obstacles, ring, cover. The hole's 16 ring segments are a static body
  of their own met by the peg only; hands, links and obstacles meet, in its place, a cover of 4
  boxes (another static body) filling the frame's square opening down to the square
  circumscribing the hole, inside the ring's material with the box top as its top (as in
  MuJoCo's backend). A block resting on the hole, or fingers at full insertion, touch 4 large
  faces instead of 16 narrow ones (the light block: ~10 contacts a step on the ring before,
  ~3.6 on the cover); only the hole's 4 corners between the circle and the square differ,
  where nothing but the peg goes.
- Contact points and forces are those of the last stepSimulation. `peg_contact_wrench` sums
  normal and both lateral friction forces of the peg link's contacts as forces on the peg.
  It reads the contact list unfiltered: asked for the contacts of one body, PyBullet swaps A
  and B where that body is B and flips the normal but not the friction directions, which
  would turn friction the wrong way. In the solver's own order the forces act on A (normal
  along contactNormalOnB, friction along its directions) and their opposite on B.
- Determinism: `reset` calls resetSimulation and rebuilds the world (the arm from the cached
  URDF file), so no solver warm start, contact manifold or broadphase order survives from an
  earlier episode; the same setup then gives a bit-identical episode.

Dual-arm scene (`scene.gripper` set; the same code builds one arm with the welded peg or two with grippers):
- Two fixed-base bodies from `urdf_with_gripper(scene, 0)` and `(scene, 1)`, the helper's base
  turned by `helper.base_yaw`. Without URDF_USE_SELF_COLLISION an arm's links never touch
  each other; different bodies (the other arm, the peg, obstacles, table, box) do collide.
- calculateJacobian answers in the BASE frame of a fixed-base body (checked against finite
  differences): the helper's Jacobian is turned into the world frame with its base rotation.
  Mass matrix and bias do not depend on a yaw of the base. All model calls take every
  movable joint (7 arm joints, then the two fingers); the state keeps the arm's block, the
  fingers where they are (their masses move with the hand).
- Fingers: prismatic URDF joints with their limits [0, max_opening / 2] (PyBullet enforces
  URDF limits as unilateral constraints); the <mimic> tag is ignored by PyBullet. The
  coupling is a JOINT_GEAR constraint between the two finger links: its row is
  v_left + ratio * v_right = 0 on the joint velocities, and its erp term corrects
  q_left + ratio * q_right. Both axes point away from the hand axis (+y, -y), so s_left =
  s_right is ratio -1. The gear starts with erp 0 (drift never corrected) and a 500 N force
  cap: here erp GEAR_ERP (full correction per step), GEAR_MAX_FORCE, and the solver makes
  NON_CONTACT_INNER_ITERATIONS passes over joint rows per iteration (an off-centre finger
  sliding off a 5 kg block keeps |s_left - s_right| below 0.5 mm).
- Finger damping: PyBullet's jointDamping is an explicit force -d * v applied in C++ before
  every step (there is no implicit joint damping; linearDamping would damp the links'
  absolute velocities, i.e. the arm's motion too). Explicit is stable here: d dt / m = 20 *
  0.001 / 0.05 = 0.4 (< 2); terminal closing speed F / d is 1 m/s at 20 N, reached in ~3 ms.
- Actuation: the finger forces (-F towards the axis, or +max_force outwards to the upper
  limit when the command is 0) go with the arm torques in one TORQUE_CONTROL call per arm
  and physics step (they last one step, like the torques); the arm's 7 torques and the two
  finger forces are one preallocated (arms, 9) array, turned into lists once per `advance`.
- The free peg is a GEOM_CYLINDER collision shape, which PyBullet makes an implicit
  btCylinderShapeZ (exact radius at every roll angle, checked): the 1 mm collision margin
  lies inside it and inside the box fingers, so a closed grasp measures the peg's 47 mm
  (46.98 mm, 10 um contact penetration per side) instead of 49 mm with a padded hull. Its
  frame is its centre with z towards the tip; its inertia is set to the solid cylinder's.
  Maximal-coordinate (btRigidBody) free bodies were tried: the grasped peg diverged to NaN,
  and they were not faster; the peg and obstacles are one-link multibodies.
- Friction with the product rule, per surface: peg sqrt(peg), table, box and obstacles
  sqrt(their own), gripper palm and fingers gripper / sqrt(peg) = 1.826, other arm links
  1.0 / sqrt(box) as in the single-arm scene. Effective pairs: finger or palm with the peg
  1.0 and with an obstacle gripper * sqrt(obstacle / peg) = 1.0 (all declare 0.3); peg or
  obstacle with the table, the box or another obstacle 0.3 (the declared geometric mean).
  Pairs that deviate (no product of per-surface values can make all pairs right, and
  PyBullet has no per-pair friction): finger or palm with the table or box 1.0 (MuJoCo
  max 1.0, DART min 0.3); hand with the other hand 3.33; hand or arm link with the other
  arm 3.33; an obstacle declaring mu != peg's meets the fingers at gripper * sqrt(mu / peg).
- Grasp stability: the default rigid contacts (ERP-corrected, ~10 um penetration at 20 N)
  with friction anchors (frictionAnchor=1 on palm, fingers and peg: static friction keeps
  the contact point instead of re-anchoring each step; without anchors the peg slipped
  0.28 mm under the 20 N tip push, with them 0.18 mm) and cone friction; the box finger on
  the cylinder gives a line contact whose manifold holds 2 to 4 points, so the peg does not
  pivot about the grasp line through the test's motions and push (< 0.13 degree). It did when
  its tip was knocked sideways dropping into the hole: 2.1 degrees, 2.2 mm at the tip in
  static-recovery, 5.7 mm in the hand of the exchange. So the palm and fingers get spinning
  friction, the gripper's torsional_friction / sqrt(peg friction) (Bullet's pair value is
  spinning_a * friction_b + spinning_b * friction_a, and every other surface has spinning 0,
  so only hand pairs get it, at the declared value against the peg): 0.04 and 0.38 mm.
- `peg_contact_wrench` sums the free peg's contacts with everything but the palms and
  fingers of both arms, in the solver's own (A, B) order as above, torques about the tip.
- Speed: two 9-DOF multibodies with mesh hulls whose bounding boxes overlap near the helper's
  idle pose, the grasp contacts and the resting obstacles make a physics step ~5-10x the
  single-arm one (solver iterations and contact breaking threshold do not change that); the
  states of both arms are gathered per arm into one list and written into the state buffer
  at once.
"""

from __future__ import annotations

import importlib.metadata
import math
import os
import tempfile
import weakref
from collections.abc import Iterator

import numpy as np

from backends.engine_adapter import ArmLayout, EngineAdapter, EpisodeStart, PegStart, yaw_quaternion
from backends.quiet_import import import_quietly
from backends.robot_interface import ARM_JOINTS, Pose, RobotState
from backends.robot_model import FINGER_JOINTS, FLANGE_LINK, PALM_LINK, PEG_LINK, TCP_LINK, peg_inertia, urdf_for_arm
from backends.scene import HOLE_COVER, BoxPrimitive, Obstacle, hole_cover

p = import_quietly("pybullet")  # it prints a build-time banner when imported

SOLVER_ITERATIONS = 100  # the default 50 also passes the force checks; 100 costs nothing measurable
ARM_LINK_FRICTION = 1.0  # MuJoCo's default geom friction, which the arm's links get there
ZERO_INERTIAL = (
    '<inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0"/>'
    '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>'
)
# dual-arm scene (see the module notes)
GEAR_MAX_FORCE = 1000.0  # N the finger coupling may exert
FRICTION_ANCHOR = 1  # finger, palm and peg contacts keep their friction anchors
NON_CONTACT_INNER_ITERATIONS = 4  # solver passes over joint rows (finger gears, limits) per iteration
GEAR_ERP = 5.0  # the finger gear removes drift GEAR_ERP times as fast as the global ERP (0.2 per step): at once
# collision groups (a pair collides when each one's group is in the other's mask; see the module notes)
WORLD, ARM, PEG, OBJECT, RING, COVER = 1, 2, 4, 8, 16, 32
MASKS = {
    WORLD: ARM | PEG | OBJECT,  # table and the box's floor and frame
    ARM: WORLD | ARM | PEG | OBJECT | COVER,  # every arm link but a welded peg; an arm never meets itself
    PEG: WORLD | ARM | PEG | OBJECT | RING,
    OBJECT: WORLD | ARM | PEG | OBJECT | COVER,  # obstacles
    RING: PEG,  # the hole's 16 ring segments: the peg only
    COVER: ARM | OBJECT,  # the hole's cover: everything but the peg
}


def _arm_urdf(scene, layout: ArmLayout) -> str:
    """The arm's URDF (welded peg or gripper) with an explicit zero inertial on its massless TCP link."""
    text = urdf_for_arm(scene, layout.index, joint_damping=0.0)
    empty = f'<link name="{TCP_LINK}"/>'
    if empty not in text:
        raise ValueError(f"unexpected URDF: no empty {TCP_LINK!r} link")
    return text.replace(empty, f'<link name="{TCP_LINK}">{ZERO_INERTIAL}</link>')


def _write_urdf(text: str) -> str:
    handle, path = tempfile.mkstemp(prefix="btmg_arm_", suffix=".urdf")
    with os.fdopen(handle, "w") as file:
        file.write(text)
    return path


def _close(client: int, urdf_paths: list[str], owner_pid: int) -> None:
    if os.getpid() != owner_pid:  # a forked child owns neither the server nor the files
        return
    try:
        if p.isConnected(physicsClientId=client):
            p.disconnect(physicsClientId=client)
    finally:
        for path in urdf_paths:
            if os.path.exists(path):
                os.remove(path)


def _yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) quaternion of a rotation by `yaw` about z."""
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def _wxyz(quaternion: tuple[float, float, float, float]) -> np.ndarray:
    x, y, z, w = quaternion
    return np.array([w, x, y, z])


def _xyzw(quaternion: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    w, x, y, z = quaternion
    return (x, y, z, w)


def _check_state_layout(state: RobotState) -> None:
    """`_refresh_states` writes q, dq, jacobian, mass matrix, bias, TCP position and rotation as one run."""
    offset = 0
    for view in (
        state.q,
        state.dq,
        state.jacobian,
        state.mass_matrix,
        state.bias,
        state.tcp_position,
        state.tcp_rotation,
    ):
        if not (np.shares_memory(view, state.buffer) and view.flags.c_contiguous):
            raise ValueError("unexpected RobotState layout")
        start = (view.__array_interface__["data"][0] - state.buffer.__array_interface__["data"][0]) // 8
        if start != offset:
            raise ValueError("unexpected RobotState layout")
        offset += view.size


class _Arm:
    """One arm's multibody and the indices the hot path needs."""

    def __init__(self, client: int, body: int, base_orientation: tuple[float, float, float, float]) -> None:
        infos = [
            p.getJointInfo(body, j, physicsClientId=client) for j in range(p.getNumJoints(body, physicsClientId=client))
        ]
        links = {info[12].decode(): j for j, info in enumerate(infos)}
        joints = {info[1].decode(): j for j, info in enumerate(infos)}
        self.body = body
        self.links = links
        self.tcp_link = links[TCP_LINK]
        self.flange_link = links[FLANGE_LINK]
        self.fingers = [joints[name] for name in FINGER_JOINTS if name in joints]  # none with the welded peg
        self.gripper_links = frozenset([links[PALM_LINK], *self.fingers]) if self.fingers else frozenset()
        # every movable joint in index order: the arm's 7, then the fingers (the palm and tcp are fixed)
        self.dofs = [*range(ARM_JOINTS), *self.fingers]
        if self.dofs != sorted(self.dofs) or (self.fingers and self.fingers[0] < ARM_JOINTS):
            raise ValueError("unexpected URDF: the finger joints do not follow the arm's")
        self.n_dofs = len(self.dofs)
        self.zeros = [0.0] * self.n_dofs
        # PyBullet's calculateJacobian answers in the base frame; None: the base frame is the world's
        rotation = np.array(p.getMatrixFromQuaternion(base_orientation, physicsClientId=client)).reshape(3, 3)
        self.base_rotation = None if np.array_equal(rotation, np.eye(3)) else rotation
        self.rotated_jacobian = np.zeros((2, 3, ARM_JOINTS))


class PybulletBackend(EngineAdapter):
    name = "pybullet"
    BUILD_ORDER = ("arms", "table", "box", "peg", "obstacles")

    def _prepare(self) -> None:
        self._client = p.connect(p.DIRECT)
        self._urdf_paths = [_write_urdf(_arm_urdf(self.scene, layout)) for layout in self.layouts]
        self._finalizer = weakref.finalize(self, _close, self._client, self._urdf_paths, os.getpid())
        self._joints = list(range(ARM_JOINTS))
        self._steps = 0
        self._bodies: dict[str, int] = {}
        # per control period: each arm's 7 joint torques followed by its finger forces (if it has a gripper)
        n_fingers = len(FINGER_JOINTS) if self.gripper_arms else 0
        self._commands = np.zeros((len(self.layouts), ARM_JOINTS + n_fingers))
        self._arm_commands = self._commands[:, :ARM_JOINTS]
        for state in self.states:
            _check_state_layout(state)

    @staticmethod
    def engine_version() -> str:
        return importlib.metadata.version("pybullet")

    # ------------------------------------------------------------------ world

    def _begin_episode(self, start: EpisodeStart) -> None:
        """Empty the physics server and build the scene for the episode."""
        c = self._client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0.0, 0.0, -self.scene.gravity, physicsClientId=c)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.physics_dt,
            numSubSteps=0,
            numSolverIterations=SOLVER_ITERATIONS,
            enableConeFriction=1,
            deterministicOverlappingPairs=1,
            physicsClientId=c,
        )
        if self.gripper_arms:  # the finger gears are joint rows (see the module docstring)
            p.setPhysicsEngineParameter(numNonContactInnerIterations=NON_CONTACT_INNER_ITERATIONS, physicsClientId=c)
        self._arms: list[_Arm] = []
        self._bodies = {}
        self._build_scene(start)
        self._place_obstacles(start)
        self._hands = {arm.body: arm.gripper_links for arm in self._arms}
        self._steps = 0

    def _build_arm(self, layout: ArmLayout) -> None:
        """The arm, the peg a fixed link of it or its gripper's fingers coupled by a gear constraint."""
        scene, c = self.scene, self._client
        orientation = _yaw_quaternion(layout.base_yaw)
        flags = p.URDF_USE_INERTIA_FROM_FILE
        if not layout.gripper:
            flags |= p.URDF_USE_IMPLICIT_CYLINDER  # the peg a true cylinder
        body = p.loadURDF(
            self._urdf_paths[layout.index],
            basePosition=layout.base_position,
            baseOrientation=orientation,
            useFixedBase=True,
            flags=flags,
            physicsClientId=c,
        )
        arm = _Arm(c, body, orientation)
        arm_friction = ARM_LINK_FRICTION / math.sqrt(scene.box.friction)
        peg_link = arm.links.get(PEG_LINK)
        gripper = scene.gripper
        for link in [-1, *arm.links.values()]:
            hand = link in arm.gripper_links
            if hand:
                friction = gripper.friction / math.sqrt(scene.peg.friction)
            else:
                friction = math.sqrt(scene.peg.friction) if link == peg_link else arm_friction
            p.changeDynamics(
                body,
                link,
                linearDamping=0.0,
                angularDamping=0.0,
                jointDamping=gripper.finger_damping if link in arm.fingers else 0.0,
                lateralFriction=friction,
                rollingFriction=0.0,
                spinningFriction=gripper.torsional_friction / math.sqrt(scene.peg.friction) if hand else 0.0,
                restitution=0.0,
                physicsClientId=c,
            )
            if hand:
                p.changeDynamics(body, link, frictionAnchor=FRICTION_ANCHOR, physicsClientId=c)
            self._set_group(body, link, PEG if link == peg_link else ARM)
        p.setJointMotorControlArray(body, arm.dofs, p.VELOCITY_CONTROL, forces=arm.zeros, physicsClientId=c)
        if arm.fingers:
            # q_left + ratio * q_right = 0 at the velocity level (and, with erp, in position):
            # both coordinates are distances from the axis (mirrored axes), so ratio = -1
            left, right = arm.fingers
            gear = p.createConstraint(
                body,
                left,
                body,
                right,
                jointType=p.JOINT_GEAR,
                jointAxis=(0.0, 1.0, 0.0),
                parentFramePosition=(0.0, 0.0, 0.0),
                childFramePosition=(0.0, 0.0, 0.0),
                physicsClientId=c,
            )
            p.changeConstraint(gear, gearRatio=-1.0, maxForce=GEAR_MAX_FORCE, erp=GEAR_ERP, physicsClientId=c)
        self._arms.append(arm)
        if not layout.gripper:
            self._peg, self._peg_link = body, arm.links[PEG_LINK]  # welded: a link of the arm

    def _build_table(self) -> None:
        scene, c = self.scene, self._client
        table = p.createCollisionShape(p.GEOM_BOX, halfExtents=scene.table_half_size, physicsClientId=c)
        body = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=table,
            basePosition=(0.0, 0.0, -scene.table_half_size[2]),
            physicsClientId=c,
        )
        self._set_surface(body, scene.table_friction)
        self._set_group(body, -1, WORLD)
        for arm in self._arms:  # a welded base stands on the table: the pair is never checked
            p.setCollisionFilterPair(arm.body, body, -1, -1, 0, physicsClientId=c)

    def _build_box(self, position: np.ndarray) -> None:
        """The box as one static body, or (HOLE_COVER) three: floor and frame, the ring, the cover."""
        hole = self.scene.box
        parts = hole.primitives()
        if not HOLE_COVER:
            self._bodies["box"] = self._static_boxes(parts, position, WORLD)
            return
        ring = len(parts) - hole.ring_segments  # the ring's segments are the last parts
        self._bodies["box"] = self._static_boxes(parts[:ring], position, WORLD)
        self._static_boxes(parts[ring:], position, RING)
        self._static_boxes(hole_cover(parts[1:ring], hole.hole_diameter / 2), position, COVER)

    def _static_boxes(self, parts: list[BoxPrimitive], position: np.ndarray, group: int) -> int:
        c = self._client
        shape = p.createCollisionShapeArray(
            shapeTypes=[p.GEOM_BOX] * len(parts),
            halfExtents=[part.half_size for part in parts],
            collisionFramePositions=[part.center for part in parts],
            collisionFrameOrientations=[_yaw_quaternion(part.yaw) for part in parts],
            physicsClientId=c,
        )
        body = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=shape,
            basePosition=position.tolist(),
            physicsClientId=c,
        )
        self._set_surface(body, self.scene.box.friction)
        self._set_group(body, -1, group)
        return body

    def _build_peg(self) -> None:
        """The dual-arm scene's free peg: a true (implicit) cylinder, its frame at its centre, z to the tip."""
        scene, c = self.scene, self._client
        peg = scene.peg
        shape = p.createCollisionShape(p.GEOM_CYLINDER, radius=peg.diameter / 2, height=peg.length, physicsClientId=c)
        body = p.createMultiBody(
            baseMass=peg.mass,
            baseCollisionShapeIndex=shape,
            physicsClientId=c,
        )
        self._set_surface(body, peg.friction)
        p.changeDynamics(
            body,
            -1,
            linearDamping=0.0,
            angularDamping=0.0,
            localInertiaDiagonal=peg_inertia(scene),
            frictionAnchor=FRICTION_ANCHOR,
            physicsClientId=c,
        )
        self._set_group(body, -1, PEG)
        self._peg, self._peg_link = body, -1

    def _build_obstacle(self, obstacle: Obstacle, position: np.ndarray) -> None:
        c = self._client
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=obstacle.half_size, physicsClientId=c)
        body = p.createMultiBody(
            baseMass=obstacle.mass,
            baseCollisionShapeIndex=shape,
            basePosition=position.tolist(),
            physicsClientId=c,
        )
        self._set_surface(body, obstacle.friction)
        p.changeDynamics(body, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        self._set_group(body, -1, OBJECT)
        self._bodies[obstacle.name] = body

    def _set_group(self, body: int, link: int, group: int) -> None:
        p.setCollisionFilterGroupMask(body, link, group, MASKS[group], physicsClientId=self._client)

    def _set_surface(self, body: int, friction: float) -> None:
        p.changeDynamics(
            body,
            -1,
            lateralFriction=math.sqrt(friction),
            rollingFriction=0.0,
            spinningFriction=0.0,
            restitution=0.0,
            physicsClientId=self._client,
        )

    # ------------------------------------------------------------------ placing

    def _place_obstacles(self, start: EpisodeStart) -> None:
        """The episode's obstacle yaws and frictions (module docstring), where it has them."""
        c = self._client
        if start.turned:
            poses = zip(self.scene.obstacles, start.obstacle_positions, start.obstacle_yaws, strict=True)
            for obstacle, position, yaw in poses:
                w, x, y, z = yaw_quaternion(yaw)
                body = self._bodies[obstacle.name]
                p.resetBasePositionAndOrientation(body, position.tolist(), (x, y, z, w), physicsClientId=c)
        if start.obstacle_frictions is not None:
            table = math.sqrt(self.scene.table_friction)  # the table's surface value
            for obstacle, friction in zip(self.scene.obstacles, start.obstacle_frictions, strict=True):
                p.changeDynamics(self._bodies[obstacle.name], -1, lateralFriction=friction / table, physicsClientId=c)

    def _move_obstacle(self, name: str, position: np.ndarray) -> None:
        body, c = self._bodies[name], self._client
        p.resetBasePositionAndOrientation(body, position.tolist(), (0.0, 0.0, 0.0, 1.0), physicsClientId=c)
        p.resetBaseVelocity(body, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), physicsClientId=c)

    def _set_joints(self, arm: int, q: np.ndarray, dq: np.ndarray, finger_opening: float | None) -> None:
        values = [[float(v)] for v in q]
        velocities = [[float(v)] for v in dq]
        joints = self._joints
        if finger_opening is not None:
            joints = self._arms[arm].dofs
            values += [[finger_opening], [finger_opening]]
            velocities += [[0.0], [0.0]]
        p.resetJointStatesMultiDof(
            self._arms[arm].body,
            joints,
            targetValues=values,
            targetVelocities=velocities,
            physicsClientId=self._client,
        )

    def _place_peg(self, start: PegStart) -> None:
        c = self._client
        centre, orientation = start.position, _xyzw(start.quaternion)
        if start.held_by is not None:
            arm = self._arms[start.held_by]
            flange = p.getLinkState(arm.body, arm.flange_link, computeForwardKinematics=True, physicsClientId=c)
            centre, orientation = p.multiplyTransforms(flange[4], flange[5], centre, orientation)
        p.resetBasePositionAndOrientation(self._peg, centre, orientation, physicsClientId=c)

    # ------------------------------------------------------------------ stepping

    def switch_off_contacts(self) -> None:
        c = self._client
        for i in range(p.getNumBodies(physicsClientId=c)):
            body = p.getBodyUniqueId(i, physicsClientId=c)
            for link in range(-1, p.getNumJoints(body, physicsClientId=c)):
                p.setCollisionFilterGroupMask(body, link, 0, 0, physicsClientId=c)

    def replay(self, joint_torques: np.ndarray, physics_steps: int) -> None:
        commands = self._commands
        self._arm_commands[:] = np.reshape(joint_torques, self._torque_shape)
        # closing: each finger towards the axis with the commanded force; open: outwards to the limit
        if self.gripper_arms:
            self._update_finger_commands()
            for arm in self.gripper_arms:
                commands[arm, ARM_JOINTS:] = self.finger_commands[arm]
        c, torque_control, motors, step = self._client, p.TORQUE_CONTROL, p.setJointMotorControlArray, p.stepSimulation
        # TORQUE_CONTROL lasts one step: re-applied before each
        rows = [(arm.body, arm.dofs, row) for arm, row in zip(self._arms, commands.tolist(), strict=True)]
        for _ in range(physics_steps):
            for body, dofs, forces in rows:
                motors(body, dofs, torque_control, forces=forces, physicsClientId=c)
            step(physicsClientId=c)
        self._steps += physics_steps

    def _refresh_states(self) -> None:
        """Every arm's state: the 7 arm joints' block of the model, a gripper's fingers where they are.

        PyBullet answers with tuples over all movable joints (the fingers last); the arm's part of
        every answer is gathered into one list and written into the state buffer at once (its
        layout is RobotState's: q, dq, jacobian, mass matrix, bias, TCP position, TCP rotation).
        """
        c, n = self._client, ARM_JOINTS
        for arm, s in zip(self._arms, self.states, strict=True):
            robot = arm.body
            joint_states = p.getJointStates(robot, arm.dofs, physicsClientId=c)
            q = [js[0] for js in joint_states]
            dq = [js[1] for js in joint_states]
            linear, angular = p.calculateJacobian(
                robot, arm.tcp_link, (0.0, 0.0, 0.0), q, dq, arm.zeros, physicsClientId=c
            )
            mass_matrix = p.calculateMassMatrix(robot, q, physicsClientId=c)
            bias = p.calculateInverseDynamics(robot, q, dq, arm.zeros, physicsClientId=c)
            link = p.getLinkState(robot, arm.tcp_link, computeForwardKinematics=True, physicsClientId=c)
            values = q[:n] + dq[:n]
            for row in linear:
                values += row[:n]
            for row in angular:
                values += row[:n]
            for row in mass_matrix[:n]:
                values += row[:n]
            values += bias[:n]
            values += link[4]
            values += p.getMatrixFromQuaternion(link[5], physicsClientId=c)
            s.buffer[: len(values)] = values  # all but the twist
            if arm.base_rotation is not None:  # calculateJacobian answers in the base frame: turn it to the world's
                np.matmul(arm.base_rotation, s.jacobian.reshape(2, 3, n), out=arm.rotated_jacobian)
                s.jacobian[:] = arm.rotated_jacobian.reshape(6, n)
            np.dot(s.jacobian, s.dq, out=s.tcp_twist)

    @property
    def time(self) -> float:
        return self._steps * self.physics_dt

    # ------------------------------------------------------------------ readers

    def _finger_positions(self, arm: int) -> tuple[float, float]:
        fingers = self._arms[arm]
        left, right = p.getJointStates(fingers.body, fingers.fingers, physicsClientId=self._client)
        return left[0], right[0]

    def _free_peg_pose(self) -> Pose:
        """The free peg's tip face: its centre moved half the peg's length along its z axis."""
        c = self._client
        centre, quaternion = p.getBasePositionAndOrientation(self._peg, physicsClientId=c)
        rotation = np.array(p.getMatrixFromQuaternion(quaternion, physicsClientId=c)).reshape(3, 3)
        tip = np.array(centre) + rotation[:, 2] * (self.scene.peg.length / 2)
        return Pose(tip, _wxyz(quaternion))

    def _body_pose(self, name: str) -> Pose:
        position, quaternion = p.getBasePositionAndOrientation(self._bodies[name], physicsClientId=self._client)
        return Pose(np.array(position), _wxyz(quaternion))

    def _peg_contacts(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        # Read the contacts unfiltered, in the solver's own (A, B) order: filtering by body makes
        # PyBullet swap A and B and flip the normal, but not the friction directions.
        peg, peg_link, hands = self._peg, self._peg_link, self._hands
        for contact in p.getContactPoints(physicsClientId=self._client):
            if contact[1] == peg and contact[3] == peg_link:
                sign, position, other, other_link = 1.0, contact[5], contact[2], contact[4]  # forces on A as reported
            elif contact[2] == peg and contact[4] == peg_link:
                sign, position, other, other_link = -1.0, contact[6], contact[1], contact[3]  # the peg is B: reaction
            else:
                continue
            if other_link in hands.get(other, ()):
                continue  # a palm or finger holding the peg is not its environment
            # contactNormalOnB points from B to A; friction impulses act on A along their directions
            force = contact[9] * np.array(contact[7])
            force += contact[10] * np.array(contact[11]) + contact[12] * np.array(contact[13])
            force *= sign
            yield force, np.array(position)
