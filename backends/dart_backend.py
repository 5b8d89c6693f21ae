"""DART (dartpy) adapter: builds the scene from the URDF-with-peg and serves the robot interface.

Engine facts this module handles:
- The URDF loader gives the arm a FreeJoint root; it is loaded with a fixed root (WeldJoint),
  placed at the scene's robot base. The peg and TCP links are fixed joints, so they stay body
  nodes of the arm: mass matrix and bias include the peg, as in MuJoCo's model. The massless
  TCP link would get DART's default inertia (1 kg), so it is removed and the TCP is served as a
  fixed offset on the peg body. The arm's 7 DOFs are joints 1..7 in order.
- The URDF's base link has zero mass, which DART warns about at every load; it is welded to the
  world (no DOF depends on it), so it is given 1 kg before loading, with no effect on the arm.
- Joint damping is 0 on every joint (damping is the controller's job); joint position limits
  are enforced (DART does not unless asked).
- Collision detection is ODE's (`OdeCollisionDetector`): it handles cylinder-box contacts and
  gives bit-identical rollouts. Arm links never collide with each other or with the peg (one
  skeleton, self-collision off), only with the world, as in MuJoCo; the welded base link is not
  checked against the table it stands on (in MuJoCo both belong to the world body).
- The arm links' collision meshes are replaced by their convex hulls, which is what MuJoCo
  collides. ODE collides meshes triangle by triangle: the raw flange mesh resting on the box top
  (the end stop of a full insertion) gave ~300 contacts and made those steps ~20x slower; the
  hull has fewer, larger triangles, so fewer contacts.
- Friction: DART combines the two surfaces' coefficients by the MINIMUM, with a pyramid (box)
  cone of two tangent directions. Every scene surface declares its coefficient (0.3 for all of
  them: peg, box, table, obstacles), so the effective pair coefficient is that value.
  Restitution is 0 everywhere. Arm links keep DART's default 1.0, so a link touching the world
  slides at the world's 0.3 (MuJoCo's maximum rule gives 1.0 there; no choice matches both).
- Sleeping of resting bodies ("deactivation", on by default in this DART) is switched off: no
  other engine freezes bodies, and the arm must never sleep under a changing torque.
- Jacobians come angular rows first from DART; they are reordered to linear rows first.
- Torques are held by setting the skeleton's joint forces once per control period and stepping
  with `step(resetCommand=False)`, which keeps them for the period's physics steps.
- `reset` builds a new world (the arm is cloned from the skeleton loaded once): DART's worlds
  and collision detectors keep caches across steps, and a new world makes every episode start
  from exactly the same engine state.
- Contact forces: after a step, each contact of the last collision result holds the force on
  its first collision object (normal from the second object to the first); the peg's wrench
  flips the sign where the peg is the second object.
"""

from __future__ import annotations

import math
import tempfile
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import dartpy as dart
import numpy as np
from scipy.spatial import ConvexHull

from backends.robot_interface import Pose, RobotBackend, rotation_to_quaternion
from backends.robot_model import FLANGE_LINK, PEG_LINK, TCP_LINK, urdf_with_peg
from backends.scene import EpisodeSetup, Obstacle, SceneDescription

ARM_JOINTS = 7
_LINEAR_FIRST = np.array([3, 4, 5, 0, 1, 2])
ROOT_LINK_MASS = 1.0  # kg, given to a massless root link (welded: no effect on the dynamics)


class DartBackend(RobotBackend):
    name = "dart"

    def __init__(self, scene: SceneDescription, physics_dt: float) -> None:
        super().__init__(scene, physics_dt)
        self._arm_template = load_arm(scene)
        self._tcp_offset = np.array([0.0, 0.0, scene.peg.length / 2])  # in the peg body frame
        self._tcp_point = np.append(self._tcp_offset, 1.0)  # homogeneous
        self._build(EpisodeSetup(box_offset=(0.0, 0.0), start_configuration=0))
        self._refresh_state()

    @staticmethod
    def engine_version() -> str:
        return str(dart.__version__)

    # ------------------------------------------------------------------ world

    def _build(self, setup: EpisodeSetup) -> None:
        """A new world for `setup`: handles to everything the interface reads are cached here."""
        scene = self.scene
        world = dart.simulation.World()
        world.setTimeStep(self.physics_dt)
        world.setGravity(np.array([0.0, 0.0, -scene.gravity]))
        world.setCollisionDetector(dart.collision.OdeCollisionDetector())
        options = world.getDeactivationOptions()
        options.mEnabled = False
        world.setDeactivationOptions(options)

        arm = self._arm_template.clone()
        arm.setName("arm")
        configure_arm(arm, scene)
        table = build_table(scene)
        box = build_box(scene, setup.box_position(scene))
        obstacles = {obstacle.name: build_obstacle(obstacle) for obstacle in scene.obstacles}
        world.addSkeleton(arm)
        world.addSkeleton(table)
        world.addSkeleton(box)
        for skeleton in obstacles.values():
            world.addSkeleton(skeleton)
        collision_filter = world.getConstraintSolver().getCollisionOption().collisionFilter
        collision_filter.addBodyNodePairToBlackList(arm.getRootBodyNode(), table.getRootBodyNode())

        arm.setPositions(np.asarray(scene.start_configurations[setup.start_configuration], dtype=float))
        arm.setVelocities(np.zeros(ARM_JOINTS))

        self.world = world
        self.arm = arm
        self._peg = arm.getBodyNode(PEG_LINK)
        self._peg_shape_name = peg_collision_shape(self._peg).getName()
        self._bodies = {"box": box.getRootBodyNode()}
        self._bodies.update({name: skeleton.getRootBodyNode() for name, skeleton in obstacles.items()})

    def reset(self, setup: EpisodeSetup) -> None:
        self._build(setup)
        self._refresh_state()

    def set_arm_state(self, q: np.ndarray, dq: np.ndarray) -> None:
        self.arm.setPositions(np.asarray(q, dtype=float))
        self.arm.setVelocities(np.asarray(dq, dtype=float))
        self._refresh_state()

    # ------------------------------------------------------------------ stepping

    def advance(self, joint_torques: np.ndarray, physics_steps: int) -> None:
        self.replay(joint_torques, physics_steps)
        self._refresh_state()

    def replay(self, joint_torques: np.ndarray, physics_steps: int) -> None:
        self.arm.setForces(joint_torques)
        step = self.world.step
        for _ in range(physics_steps):
            step(False)

    def _refresh_state(self) -> None:
        s, arm, peg = self.state, self.arm, self._peg
        s.q[:] = arm.getPositions()
        s.dq[:] = arm.getVelocities()
        # DART's Jacobian is [angular; linear]: one take reorders it to [linear; angular]
        np.take(peg.getWorldJacobian(self._tcp_offset), _LINEAR_FIRST, axis=0, out=s.jacobian)
        s.mass_matrix[:] = arm.getMassMatrix()
        s.bias[:] = arm.getCoriolisAndGravityForces()
        transform = peg.getTransform().matrix()  # world frame; getWorldTransform is much slower
        s.tcp_rotation[:] = transform[:3, :3]
        np.dot(transform[:3], self._tcp_point, out=s.tcp_position)
        np.dot(s.jacobian, s.dq, out=s.tcp_twist)

    @property
    def time(self) -> float:
        return float(self.world.getTime())

    # ------------------------------------------------------------------ scene queries

    def object_pose(self, name: str) -> Pose:
        if name == "peg":
            return Pose(self.state.tcp_position.copy(), self.state.tcp_quaternion())
        body = self._bodies.get(name)
        if body is None:
            raise KeyError(f"no object named {name!r} in the scene")
        transform = body.getTransform().matrix()
        return Pose(transform[:3, 3].copy(), rotation_to_quaternion(transform[:3, :3]))

    def peg_contact_wrench(self) -> np.ndarray:
        # The contacts of the last physics step (found at the state it started from) with the
        # forces the solver applied in it, under the torques being held. Zero before the first
        # step after a reset.
        wrench = np.zeros(6)
        tcp = self.state.tcp_position
        peg_name = self._peg_shape_name
        peg_skeleton = self.arm.getName()
        result = self.world.getLastCollisionResult()
        for i in range(result.getNumContacts()):
            contact = result.getContact(i)
            if is_shape(contact.collisionObject1, peg_name, peg_skeleton):
                sign = 1.0  # the stored force acts on the first object
            elif is_shape(contact.collisionObject2, peg_name, peg_skeleton):
                sign = -1.0
            else:
                continue
            force = sign * np.asarray(contact.force)
            wrench[:3] += force
            wrench[3:] += np.cross(np.asarray(contact.point) - tcp, force)
        return wrench


def is_shape(collision_object: dart.collision.CollisionObject, name: str, skeleton: str) -> bool:
    frame = collision_object.getShapeFrame()
    if frame.getName() != name:
        return False
    node = frame.asShapeNode()
    return node is not None and node.getSkeleton().getName() == skeleton


# ---------------------------------------------------------------------- model building


def load_arm(scene: SceneDescription) -> dart.dynamics.Skeleton:
    """The arm with the peg from the URDF text, fixed root, TCP link removed (served as an offset)."""
    text = urdf_with_peg(scene, joint_damping=0.0)
    with tempfile.TemporaryDirectory(prefix="btmg_dart_") as hull_dir:
        text = _prepare_urdf(text, Path(hull_dir))
        loader = dart.utils.DartLoader()
        options = dart.utils.DartLoader.Options()
        options.mDefaultRootJointType = dart.utils.DartLoaderRootJointType.FIXED
        loader.setOptions(options)
        arm = loader.parseSkeletonString(text, "")
    if arm is None:
        raise RuntimeError("DART could not load the arm's URDF")
    tcp = arm.getBodyNode(TCP_LINK)
    if tcp is not None:
        tcp.remove()
    if arm.getNumDofs() != ARM_JOINTS:
        raise RuntimeError(f"expected {ARM_JOINTS} arm DOFs, DART made {arm.getNumDofs()}")
    if arm.getBodyNode(FLANGE_LINK) is None or arm.getBodyNode(PEG_LINK) is None:
        raise RuntimeError("the arm's URDF lacks the flange or the peg link")
    return arm


def _prepare_urdf(text: str, hull_dir: Path) -> str:
    """The URDF text DART loads: STL collision meshes replaced by their convex hulls (written to
    `hull_dir`), and a zero mass of the root link (welded to the world) replaced by ROOT_LINK_MASS."""
    robot = ElementTree.fromstring(text)
    children = {joint.find("child").get("link") for joint in robot.iter("joint")}
    for link in robot.iter("link"):
        mass = link.find("inertial/mass")
        if link.get("name") not in children and mass is not None and float(mass.get("value", "0")) <= 0.0:
            mass.set("value", repr(ROOT_LINK_MASS))
        for index, mesh in enumerate(link.findall("collision/geometry/mesh")):
            source = Path(mesh.get("filename", ""))
            if source.suffix.lower() == ".stl" and source.is_file():
                hull = hull_dir / f"{link.get('name')}_{index}_hull.stl"
                write_stl(hull, convex_hull(read_stl(source)))
                mesh.set("filename", hull.as_posix())
    return ElementTree.tostring(robot, encoding="unicode")


def read_stl(path: Path) -> np.ndarray:
    """Triangle vertices [n, 3, 3] of an STL file (binary or ASCII)."""
    data = path.read_bytes()
    if len(data) >= 84:
        count = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
        if len(data) == 84 + 50 * count:
            records = np.frombuffer(data, dtype=_STL_RECORD, count=count, offset=84)
            return records["vertices"].astype(float)
    words = data.decode("ascii", errors="replace").split()
    starts = [i + 1 for i, word in enumerate(words) if word == "vertex"]
    coordinates = [float(value) for start in starts for value in words[start : start + 3]]
    return np.array(coordinates).reshape(-1, 3, 3)


def convex_hull(triangles: np.ndarray) -> np.ndarray:
    """Outward-facing triangles [m, 3, 3] of the convex hull of the given triangles' vertices."""
    points = np.unique(triangles.reshape(-1, 3), axis=0)
    hull = ConvexHull(points)
    faces = points[hull.simplices]
    normals = np.cross(faces[:, 1] - faces[:, 0], faces[:, 2] - faces[:, 0])
    flip = np.einsum("ij,ij->i", normals, hull.equations[:, :3]) < 0
    faces[flip] = faces[flip][:, ::-1]
    return faces


def write_stl(path: Path, triangles: np.ndarray) -> None:
    records = np.zeros(len(triangles), dtype=_STL_RECORD)
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    records["normal"] = normals
    records["vertices"] = triangles
    header = np.zeros(80, dtype=np.uint8).tobytes()
    path.write_bytes(header + np.uint32(len(triangles)).tobytes() + records.tobytes())


_STL_RECORD = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attribute", "<u2")])


def configure_arm(arm: dart.dynamics.Skeleton, scene: SceneDescription) -> None:
    """Fixed base at the scene's robot base, no damping, enforced limits, contact properties."""
    root = arm.getRootJoint()
    base = dart.math.Isometry3()
    base.set_translation(np.asarray(scene.robot_base, dtype=float))
    root.setTransformFromParentBodyNode(base)
    for index in range(arm.getNumJoints()):
        joint = arm.getJoint(index)
        for dof in range(joint.getNumDofs()):
            joint.setDampingCoefficient(dof, 0.0)
        if joint.getNumDofs() > 0:
            joint.setLimitEnforcement(True)
    arm.disableSelfCollisionCheck()
    peg = arm.getBodyNode(PEG_LINK)
    for index in range(arm.getNumBodyNodes()):
        body = arm.getBodyNode(index)
        for shape_index in range(body.getNumShapeNodes()):
            node = body.getShapeNode(shape_index)
            if node.hasDynamicsAspect():
                aspect = node.getDynamicsAspect()
                aspect.setRestitutionCoeff(0.0)
                if body.getName() == peg.getName():
                    aspect.setFrictionCoeff(scene.peg.friction)


def peg_collision_shape(peg: dart.dynamics.BodyNode) -> dart.dynamics.ShapeNode:
    for index in range(peg.getNumShapeNodes()):
        node = peg.getShapeNode(index)
        if node.hasCollisionAspect():
            return node
    raise RuntimeError("the peg has no collision shape")


def _add_box_shape(
    body: dart.dynamics.BodyNode,
    name: str,
    half_size: tuple[float, float, float],
    center: tuple[float, float, float],
    yaw: float,
    friction: float,
) -> None:
    shape = dart.dynamics.BoxShape(2.0 * np.asarray(half_size, dtype=float))
    node = body.createShapeNode(shape)
    node.setName(name)
    node.createVisualAspect()
    node.createCollisionAspect()
    aspect = node.createDynamicsAspect()
    aspect.setFrictionCoeff(friction)
    aspect.setRestitutionCoeff(0.0)
    transform = dart.math.Isometry3()
    c, s = math.cos(yaw), math.sin(yaw)
    transform.set_rotation(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]))
    transform.set_translation(np.asarray(center, dtype=float))
    node.setRelativeTransform(transform)


def _welded_body(name: str, position: np.ndarray) -> tuple[dart.dynamics.Skeleton, dart.dynamics.BodyNode]:
    skeleton = dart.dynamics.Skeleton(name)
    joint, body = skeleton.createWeldJointAndBodyNodePair()
    joint.setName(f"{name}_weld")
    body.setName(name)
    placement = dart.math.Isometry3()
    placement.set_translation(np.asarray(position, dtype=float))
    joint.setTransformFromParentBodyNode(placement)
    skeleton.setMobile(False)
    return skeleton, body


def build_table(scene: SceneDescription) -> dart.dynamics.Skeleton:
    half = scene.table_half_size
    skeleton, body = _welded_body("table", np.array([0.0, 0.0, -half[2]]))
    _add_box_shape(body, "table", half, (0.0, 0.0, 0.0), 0.0, scene.table_friction)
    return skeleton


def build_box(scene: SceneDescription, position: np.ndarray) -> dart.dynamics.Skeleton:
    skeleton, body = _welded_body("box", position)
    for i, part in enumerate(scene.box.primitives()):
        _add_box_shape(body, f"box_part_{i}", part.half_size, part.center, part.yaw, scene.box.friction)
    return skeleton


def build_obstacle(obstacle: Obstacle) -> dart.dynamics.Skeleton:
    skeleton = dart.dynamics.Skeleton(obstacle.name)
    joint, body = skeleton.createFreeJointAndBodyNodePair()
    joint.setName(f"{obstacle.name}_free")
    body.setName(obstacle.name)
    hx, hy, hz = obstacle.half_size
    m = obstacle.mass
    moments = np.diag([m * (hy**2 + hz**2) / 3, m * (hx**2 + hz**2) / 3, m * (hx**2 + hy**2) / 3])
    body.setInertia(dart.dynamics.Inertia(m, np.zeros(3), moments))
    _add_box_shape(body, obstacle.name, obstacle.half_size, (0.0, 0.0, 0.0), 0.0, obstacle.friction)
    positions = np.zeros(6)
    positions[3:] = obstacle.position
    skeleton.setPositions(positions)
    return skeleton
