"""PyBullet adapter: loads the arm (peg included) from the URDF text and serves the robot interface.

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
  The arm's other links declare no friction: MuJoCo gives them its default 1.0, and max(1.0,
  0.3) = 1.0, so here they get 1.0 / sqrt(box friction), i.e. 1.0 against the box (where the
  flange lands when the peg is fully inserted). Rolling and spinning friction are 0,
  restitution is 0; friction uses the cone model (MuJoCo: elliptic), not the default pyramid.
- URDF cylinders become polygonal convex hulls in PyBullet unless URDF_USE_IMPLICIT_CYLINDER
  is given: the peg is loaded as a true cylinder, like MuJoCo's.
- Bullet pads convex hulls with a 1 mm collision margin (PyBullet cannot change it for an
  arm link), so the arm's mesh links are 1 mm larger than in MuJoCo: fully inserted, the
  flange stops the peg tip at 48.0 mm below the box top instead of 49.0 mm. Boxes and the
  cylinder keep their exact size (their margin lies inside the shape).
- Most of the physics time goes into contacts of the flange's mesh hull with the box's
  primitives once the peg is fully inserted (measured ~0.7 ms per step, ~0.05 ms in free
  space); solver iterations and SAT collision do not change that.
- Robot self-collision is off (PyBullet's default for URDFs), the arm collides with the world.
- Contact points and forces are those of the last stepSimulation. `peg_contact_wrench` sums
  normal and both lateral friction forces of the peg link's contacts as forces on the peg.
  It reads the contact list unfiltered: asked for the contacts of one body, PyBullet swaps A
  and B where that body is B and flips the normal but not the friction directions, which
  would turn friction the wrong way. In the solver's own order the forces act on A (normal
  along contactNormalOnB, friction along its directions) and their opposite on B.
- Determinism: `reset` calls resetSimulation and rebuilds the world (the arm from the cached
  URDF file), so no solver warm start, contact manifold or broadphase order survives from an
  earlier episode; the same setup then gives a bit-identical episode.
"""

from __future__ import annotations

import importlib.metadata
import math
import os
import tempfile
import weakref

import numpy as np

from backends.quiet_import import import_quietly
from backends.robot_interface import Pose, RobotBackend
from backends.robot_model import PEG_LINK, TCP_LINK, urdf_with_peg
from backends.scene import EpisodeSetup, SceneDescription

p = import_quietly("pybullet")  # it prints a build-time banner when imported

N_ARM_JOINTS = 7
SOLVER_ITERATIONS = 100  # the default 50 also passes the force checks; 100 costs nothing measurable
ARM_LINK_FRICTION = 1.0  # MuJoCo's default geom friction, which the arm's links get there
ZERO_INERTIAL = (
    '<inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0"/>'
    '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>'
)


def _arm_urdf(scene: SceneDescription) -> str:
    """`urdf_with_peg` with an explicit zero inertial on the massless TCP link (see the module notes)."""
    text = urdf_with_peg(scene, joint_damping=0.0)
    empty = f'<link name="{TCP_LINK}"/>'
    if empty not in text:
        raise ValueError(f"unexpected URDF: no empty {TCP_LINK!r} link")
    return text.replace(empty, f'<link name="{TCP_LINK}">{ZERO_INERTIAL}</link>')


def _write_urdf(text: str) -> str:
    handle, path = tempfile.mkstemp(prefix="btmg_arm_", suffix=".urdf")
    with os.fdopen(handle, "w") as file:
        file.write(text)
    return path


def _close(client: int, urdf_path: str, owner_pid: int) -> None:
    if os.getpid() != owner_pid:  # a forked child owns neither the server nor the file
        return
    try:
        if p.isConnected(physicsClientId=client):
            p.disconnect(physicsClientId=client)
    finally:
        if os.path.exists(urdf_path):
            os.remove(urdf_path)


def _yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) quaternion of a rotation by `yaw` about z."""
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def _wxyz(quaternion: tuple[float, float, float, float]) -> np.ndarray:
    x, y, z, w = quaternion
    return np.array([w, x, y, z])


class PybulletBackend(RobotBackend):
    name = "pybullet"

    def __init__(self, scene: SceneDescription, physics_dt: float) -> None:
        super().__init__(scene, physics_dt)
        self._client = p.connect(p.DIRECT)
        self._urdf_path = _write_urdf(_arm_urdf(scene))
        self._finalizer = weakref.finalize(self, _close, self._client, self._urdf_path, os.getpid())
        self._joints = list(range(N_ARM_JOINTS))
        self._zeros = [0.0] * N_ARM_JOINTS
        self._steps = 0
        self._bodies: dict[str, int] = {}
        self._build_world(np.array([*scene.box.nominal_position, 0.0]))
        self._refresh_state()

    @staticmethod
    def engine_version() -> str:
        return importlib.metadata.version("pybullet")

    # ------------------------------------------------------------------ world

    def _build_world(self, box_position: np.ndarray) -> None:
        """Empty the physics server and build the scene, the box at `box_position`."""
        scene, c = self.scene, self._client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0.0, 0.0, -scene.gravity, physicsClientId=c)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.physics_dt,
            numSubSteps=0,
            numSolverIterations=SOLVER_ITERATIONS,
            enableConeFriction=1,
            deterministicOverlappingPairs=1,
            physicsClientId=c,
        )
        robot = p.loadURDF(
            self._urdf_path,
            basePosition=scene.robot_base,
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE | p.URDF_USE_IMPLICIT_CYLINDER,
            physicsClientId=c,
        )
        links = {
            p.getJointInfo(robot, j, physicsClientId=c)[12].decode(): j
            for j in range(p.getNumJoints(robot, physicsClientId=c))
        }
        self._robot, self._peg_link, self._tcp_link = robot, links[PEG_LINK], links[TCP_LINK]
        arm_friction = ARM_LINK_FRICTION / math.sqrt(scene.box.friction)
        for link in [-1, *links.values()]:
            p.changeDynamics(
                robot,
                link,
                linearDamping=0.0,
                angularDamping=0.0,
                jointDamping=0.0,
                lateralFriction=math.sqrt(scene.peg.friction) if link == self._peg_link else arm_friction,
                rollingFriction=0.0,
                spinningFriction=0.0,
                restitution=0.0,
                physicsClientId=c,
            )
        p.setJointMotorControlArray(
            robot, self._joints, p.VELOCITY_CONTROL, forces=self._zeros, physicsClientId=c
        )

        table = p.createCollisionShape(p.GEOM_BOX, halfExtents=scene.table_half_size, physicsClientId=c)
        table_body = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=table,
            basePosition=(0.0, 0.0, -scene.table_half_size[2]),
            physicsClientId=c,
        )
        self._set_surface(table_body, scene.table_friction)

        parts = scene.box.primitives()
        box_shape = p.createCollisionShapeArray(
            shapeTypes=[p.GEOM_BOX] * len(parts),
            halfExtents=[part.half_size for part in parts],
            collisionFramePositions=[part.center for part in parts],
            collisionFrameOrientations=[_yaw_quaternion(part.yaw) for part in parts],
            physicsClientId=c,
        )
        box_body = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=box_shape,
            basePosition=box_position.tolist(),
            physicsClientId=c,
        )
        self._set_surface(box_body, scene.box.friction)
        self._bodies = {"box": box_body}

        for obstacle in scene.obstacles:
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=obstacle.half_size, physicsClientId=c)
            body = p.createMultiBody(
                baseMass=obstacle.mass,
                baseCollisionShapeIndex=shape,
                basePosition=obstacle.position,
                physicsClientId=c,
            )
            self._set_surface(body, obstacle.friction)
            p.changeDynamics(body, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
            self._bodies[obstacle.name] = body
        self._steps = 0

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

    # ------------------------------------------------------------------ interface

    def reset(self, setup: EpisodeSetup) -> None:
        self._build_world(setup.box_position(self.scene))
        q = self.scene.start_configurations[setup.start_configuration]
        self._set_joints(np.asarray(q, dtype=float), np.zeros(N_ARM_JOINTS))
        self._refresh_state()

    def set_arm_state(self, q: np.ndarray, dq: np.ndarray) -> None:
        self._set_joints(np.asarray(q, dtype=float), np.asarray(dq, dtype=float))
        self._refresh_state()

    def _set_joints(self, q: np.ndarray, dq: np.ndarray) -> None:
        p.resetJointStatesMultiDof(
            self._robot,
            self._joints,
            targetValues=[[float(v)] for v in q],
            targetVelocities=[[float(v)] for v in dq],
            physicsClientId=self._client,
        )

    def advance(self, joint_torques: np.ndarray, physics_steps: int) -> None:
        self.replay(joint_torques, physics_steps)
        self._refresh_state()

    def replay(self, joint_torques: np.ndarray, physics_steps: int) -> None:
        c, robot, joints = self._client, self._robot, self._joints
        torques = joint_torques.tolist()
        for _ in range(physics_steps):
            p.setJointMotorControlArray(robot, joints, p.TORQUE_CONTROL, forces=torques, physicsClientId=c)
            p.stepSimulation(physicsClientId=c)
        self._steps += physics_steps

    def _refresh_state(self) -> None:
        c, robot, s = self._client, self._robot, self.state
        joint_states = p.getJointStates(robot, self._joints, physicsClientId=c)
        q = [js[0] for js in joint_states]
        dq = [js[1] for js in joint_states]
        s.q[:] = q
        s.dq[:] = dq
        linear, angular = p.calculateJacobian(
            robot, self._tcp_link, (0.0, 0.0, 0.0), q, dq, self._zeros, physicsClientId=c
        )
        s.jacobian[:3] = linear
        s.jacobian[3:] = angular
        s.mass_matrix[:] = p.calculateMassMatrix(robot, q, physicsClientId=c)
        s.bias[:] = p.calculateInverseDynamics(robot, q, dq, self._zeros, physicsClientId=c)
        link = p.getLinkState(robot, self._tcp_link, computeForwardKinematics=True, physicsClientId=c)
        s.tcp_position[:] = link[4]
        s.tcp_rotation.flat[:] = p.getMatrixFromQuaternion(link[5], physicsClientId=c)
        np.dot(s.jacobian, s.dq, out=s.tcp_twist)

    @property
    def time(self) -> float:
        return self._steps * self.physics_dt

    def object_pose(self, name: str) -> Pose:
        if name == "peg":
            return Pose(self.state.tcp_position.copy(), self.state.tcp_quaternion())
        if name not in self._bodies:
            raise KeyError(f"no object named {name!r} in the scene")
        position, quaternion = p.getBasePositionAndOrientation(
            self._bodies[name], physicsClientId=self._client
        )
        return Pose(np.array(position), _wxyz(quaternion))

    def peg_contact_wrench(self) -> np.ndarray:
        # Read the contacts unfiltered, in the solver's own (A, B) order: filtering by body makes
        # PyBullet swap A and B and flip the normal, but not the friction directions.
        robot, peg = self._robot, self._peg_link
        wrench = np.zeros(6)
        tcp = self.state.tcp_position
        for contact in p.getContactPoints(physicsClientId=self._client):
            if contact[1] == robot and contact[3] == peg:
                sign, position = 1.0, contact[5]  # the peg is A: forces on A as reported
            elif contact[2] == robot and contact[4] == peg:
                sign, position = -1.0, contact[6]  # the peg is B: the reaction
            else:
                continue
            # contactNormalOnB points from B to A; friction impulses act on A along their directions
            force = contact[9] * np.array(contact[7])
            force += contact[10] * np.array(contact[11]) + contact[12] * np.array(contact[13])
            force *= sign
            wrench[:3] += force
            wrench[3:] += np.cross(np.array(position) - tcp, force)
        return wrench
