"""MuJoCo adapter: builds the scene with MjSpec from the URDF and serves the robot interface.

Engine facts this module handles:
- The URDF's joint damping (0.5) is set to 0 on every engine so all of them see the same arm;
  damping is the controller's job.
- MuJoCo combines friction by taking the maximum of the two geoms; every geom in the scene gets
  the same coefficient, so the effective coefficient is that value (0.3). An episode's obstacle
  frictions (`EpisodeSetup.obstacle_frictions`) are written into the model at reset: each
  obstacle's geom gets its value and the table's geom the lowest of them if that is below its
  own, so an obstacle on the table slides at exactly its value; its other pairs take the larger
  coefficient (against the welded peg max(peg, value), against fingers the gripper's 1.0); the
  lowered table changes no pair whose other surface carries at least the table's declared value
  (every surface of the presets does).
  Without them the declared coefficients are written back (only when they differ).
- Contacts: elliptic cone, multi-point convex collision (on by default in MuJoCo 4),
  implicitfast integration.
- The table is a plane at z = 0 (its top face; nothing reaches its edges or its underside):
  MuJoCo rejects a plane pair by one distance test, where the box table's huge bounding sphere
  sent every link mesh to the convex narrowphase on every step.
- Quaternions are (w, x, y, z) in MuJoCo already.
- The model is compiled once, at construction, from `MujocoSceneBuilder`'s element builders (the
  renderer of every engine builds its model with them too); `reset` resets the data and places
  the arms, the box (a mocap body), the obstacles and the free peg. An obstacle mass drawn
  for the episode is written into the model (its inertia scaled with it, then `mj_setConst`),
  only when it differs from the model's.
- Collision bits: world 1, peg arm 2, helper arm 4, free objects 8, the welded peg 1 (it
  touches the world and the objects, never its own arm). An arm never touches itself, but
  touches the world, the other arm and the objects; objects touch everything.
- The hole's ring (16 segments, bit 32) is met by the peg only. Everything else (hands,
  links, obstacles: bit 64) meets, in its place, a cover of 4 boxes filling the frame's square
  opening down to the square circumscribing the hole; the cover lies inside the ring's
  material and its top is the box top. A block resting on the hole, or the flange or fingers at
  full insertion, touch 4 large faces instead of 16 narrow ones (the light block: 16 box-box
  pairs and ~33 contacts a step before); only the hole's 4 corners between the circle and the
  square differ, and nothing but the peg reaches into the hole.
- Single-arm scene: the flange collides as `robot_model.FLANGE_CYLINDERS` (its face is the end
  stop of a full insertion, on the box top), as on PyBullet; link 7's mesh is only drawn (its
  masks 0, kept by `discardvisual` off, which the URDF import turns on).
- MuJoCo's contact filter is `mujoco_contact_filter`'s (installed for the process at
  construction): MuJoCo's own bitmask rule, plus an exact test that drops cylinder-box pairs
  that cannot touch (the peg and the ring segments it is near but not touching) before the
  convex narrowphase. It changes no contact: episodes are bit-identical without it.
- The control period uses mj_step1 / mj_step2: the state the controller reads is exactly the one
  the next integration starts from, at no extra cost over plain mj_step. An episode's periods
  between two ticks run as one compiled loop of the same calls (`mujoco_loop.py`).

Dual-arm scene (scene.gripper set):
- Both arms come from `urdf_with_gripper`; MuJoCo's URDF import fuses the fixed palm into link 7
  and turns the right finger's <mimic> into a joint equality, which is the finger coupling. The
  helper is attached with the prefix "helper_" on a frame at its base pose.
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
import itertools
from collections.abc import Callable, Iterator, Sequence

import mujoco
import numpy as np

from backends import mujoco_contact_filter, mujoco_loop
from backends.engine_adapter import (
    NOMINAL_SETUP,
    ArmLayout,
    EngineAdapter,
    EpisodeStart,
    PegStart,
    SceneBuilder,
    arm_layouts,
    episode_start,
    validate_scene,
    yaw_quaternion,
)
from backends.robot_interface import (
    ARM_JOINTS,
    ArmController,
    Pose,
    RobotBackend,
    SimulationDiverged,
    rotation_to_quaternion,
)
from backends.robot_model import FLANGE_CYLINDERS, FLANGE_LINK, peg_inertia, urdf_with_gripper
from backends.scene import HOLE_COVER, Obstacle, SceneDescription, hole_cover

WORLD_COLLISION = (1, 2 | 4 | 8)  # contype, conaffinity
RING, COVER = 32, 64  # the hole's ring, met by the peg only; the hole's cover, met by all but the peg
ARM_COLLISION = ((2, 4 | 8 | COVER), (4, 2 | 8 | COVER))  # per arm: the other arm, the objects, the cover
OBSTACLE_COLLISION = (8, 1 | 2 | 4 | 8 | COVER)
FREE_PEG_COLLISION = (8, 1 | 2 | 4 | 8 | RING)
WELDED_PEG_COLLISION = (1, 1 | RING)  # the world's type; meets the objects, not its own arm
RING_COLLISION = (RING, 0)
COVER_COLLISION = (COVER, 0)
GRIP_SOLREF = (0.005, 1.0)
IMPRATIO = 100.0
LIMIT_SOLREF = (0.002, 1.0)  # finger end stops: stiff, so the opening force does not push through them
NOSLIP_ITERATIONS = 0  # the noslip post-pass (removes creep) doubles the step cost; impratio 100 holds grasps as well
ARM_PREFIXES = ("", "helper_")
TABLE_AS_PLANE = True  # the table's top face as a plane (module docstring); False: the scene's box, for comparisons
# MuJoCo's alarms that it reset its data (bad position, velocity or acceleration): a divergence
_BAD = mujoco.mjtWarning
DIVERGENCE_WARNINGS = tuple(int(w) for w in (_BAD.mjWARN_BADQPOS, _BAD.mjWARN_BADQVEL, _BAD.mjWARN_BADQACC))
# MuJoCo's warnings come here, not to stdout and a MUJOCO_LOG.TXT where the user stands: the
# divergence they announce is reported by the episode instead
ENGINE_WARNINGS: collections.deque[str] = collections.deque(maxlen=20)
mujoco.set_mju_user_warning(ENGINE_WARNINGS.append)


def arm_torque_view(applied: np.ndarray, starts: list[int]) -> np.ndarray:
    """A writable (arms, 7) view of qfrc_applied whose row i is the 7 dofs from starts[i]."""
    spacing = starts[1] - starts[0] if len(starts) > 1 else ARM_JOINTS
    if any(b - a != spacing for a, b in itertools.pairwise(starts)) or spacing < ARM_JOINTS:
        raise ValueError(f"the arms' dofs start at {starts}: not evenly spaced, no single view holds them")
    row, column = applied.strides[0] * spacing, applied.strides[0]
    return np.lib.stride_tricks.as_strided(applied[starts[0] :], (len(starts), ARM_JOINTS), (row, column))


class MujocoSceneBuilder(SceneBuilder):
    """The scene as one MjSpec, element by element: the model MujocoBackend simulates, and the one
    `backends/scene_renderer.py` draws every engine's poses with (names: see the builders)."""

    BUILD_ORDER = ("arms", "table", "box", "obstacles", "peg")
    physics_dt: float

    def __init__(self, scene: SceneDescription, physics_dt: float) -> None:
        validate_scene(scene)
        self.scene, self.physics_dt, self.layouts = scene, physics_dt, arm_layouts(scene)

    def scene_spec(self) -> mujoco.MjSpec:
        """The scene's spec, built at the nominal episode (a reset places the box and the objects)."""
        self._build_scene(episode_start(self.scene, NOMINAL_SETUP))
        spec = self._spec
        del self._spec
        return spec

    # ------------------------------------------------------------------ builders (into the spec)

    def _build_arm(self, layout: ArmLayout) -> None:
        scene = self.scene
        prefix = ARM_PREFIXES[layout.index]
        if not layout.gripper:
            arm = mujoco.MjSpec.from_file(str(scene.robot_urdf))
        else:
            arm = mujoco.MjSpec.from_string(urdf_with_gripper(scene, layout.index))
        if layout.index == 0:  # the first arm's spec is the scene's
            self._spec = spec = arm
            spec.option.timestep = self.physics_dt
            spec.option.gravity = (0.0, 0.0, -scene.gravity)
            spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
            spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
            if layout.gripper:  # friction grasps (see the module docstring)
                spec.option.impratio = IMPRATIO
                spec.option.noslip_iterations = NOSLIP_ITERATIONS
        else:
            spec = self._spec
            yaw = layout.base_yaw / 2
            frame = spec.worldbody.add_frame(pos=layout.base_position, quat=(np.cos(yaw), 0.0, 0.0, np.sin(yaw)))
            frame.attach_body(arm.body("lbr_iiwa_link_0"), prefix, "")
        hand = {f"{prefix}palm", f"{prefix}finger_left", f"{prefix}finger_right"}
        for body in spec.bodies:
            if not body.name.startswith(prefix) or (layout.index == 0 and body.name.startswith(ARM_PREFIXES[1])):
                continue
            for geom in body.geoms:
                geom.contype, geom.conaffinity = ARM_COLLISION[layout.index]
                if body.name in hand and geom.type == mujoco.mjtGeom.mjGEOM_BOX:  # palm and fingers
                    gripper = scene.gripper
                    geom.friction = (gripper.friction, gripper.torsional_friction, 0.0001)
                    geom.condim = 4  # with torsional friction
                    geom.solref = GRIP_SOLREF
        for coupling in spec.equalities:  # the fingers' mimic couplings
            coupling.solref = LIMIT_SOLREF
        for joint in spec.joints:
            finger = "finger" in joint.name
            joint.damping = (scene.gripper.finger_damping if finger else 0.0, 0.0, 0.0)
            if finger:
                joint.solref_limit = LIMIT_SOLREF
        flange = spec.body(f"{prefix}{FLANGE_LINK}")
        if layout.gripper:
            flange.add_site(name=f"{prefix}tcp", pos=(0.0, 0.0, layout.tcp_offset))
            return
        for geom in flange.geoms:  # the link's mesh is drawn; its cylinders collide (robot_model)
            geom.contype = geom.conaffinity = 0
        self._spec.compiler.discardvisual = False  # the URDF import's default drops such a geom
        for index, (radius, bottom, top) in enumerate(FLANGE_CYLINDERS):
            flange.add_geom(
                name=f"flange_{index}",
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=(radius, (top - bottom) / 2, 0.0),
                pos=(0.0, 0.0, (bottom + top) / 2),
                contype=ARM_COLLISION[0][0],
                conaffinity=ARM_COLLISION[0][1],
                rgba=(0.0, 0.0, 0.0, 0.0),
            )
        peg = scene.peg
        # a welded child body: MuJoCo fuses it into the flange link, keeping its inertia
        body = flange.add_body(name="peg", pos=(0.0, 0.0, peg.flange_offset + peg.length / 2))
        self._add_peg_geom(body, WELDED_PEG_COLLISION)
        body.add_site(name="tcp", pos=(0.0, 0.0, peg.length / 2))

    def _add_peg_geom(self, body: mujoco.MjsBody, collision: tuple[int, int]) -> None:
        """The peg's mass and solid cylinder on `body`, centred at its origin, z along its axis."""
        peg = self.scene.peg
        body.mass = peg.mass
        body.inertia = peg_inertia(self.scene)
        body.ipos = (0.0, 0.0, 0.0)  # centre of mass at the body origin (left unset, MuJoCo misplaces it)
        body.explicitinertial = True
        body.add_geom(
            name="peg",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=(peg.diameter / 2, peg.length / 2, 0.0),
            friction=(peg.friction, 0.005, 0.0001),
            contype=collision[0],
            conaffinity=collision[1],
            rgba=(0.5, 0.2, 0.8, 1.0),
        )

    def _build_table(self) -> None:
        scene = self.scene
        hx, hy, hz = scene.table_half_size
        plane = TABLE_AS_PLANE
        self._spec.worldbody.add_geom(
            name="table",
            type=mujoco.mjtGeom.mjGEOM_PLANE if plane else mujoco.mjtGeom.mjGEOM_BOX,
            size=(hx, hy, 0.05) if plane else scene.table_half_size,
            pos=(0.0, 0.0, 0.0 if plane else -hz),
            friction=(scene.table_friction, 0.005, 0.0001),
            contype=WORLD_COLLISION[0],
            conaffinity=WORLD_COLLISION[1],
        )

    def _build_box(self, position: np.ndarray) -> None:
        """A mocap body: `reset` moves it to the episode's position."""
        hole = self.scene.box
        box = self._spec.worldbody.add_body(name="box", mocap=True)
        parts = hole.primitives()
        ring = len(parts) - hole.ring_segments  # the ring's segments are the last parts
        collisions = [WORLD_COLLISION] * ring + [RING_COLLISION if HOLE_COVER else WORLD_COLLISION] * hole.ring_segments
        if HOLE_COVER:
            parts += hole_cover(parts[1:ring], hole.hole_diameter / 2)
            collisions += [COVER_COLLISION] * (len(parts) - len(collisions))
        for i, (part, (contype, conaffinity)) in enumerate(zip(parts, collisions, strict=True)):
            box.add_geom(
                name=f"box_part_{i}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=part.half_size,
                pos=part.center,
                euler=(0.0, 0.0, part.yaw),
                friction=(hole.friction, 0.005, 0.0001),
                contype=contype,
                conaffinity=conaffinity,
                rgba=(0.9, 0.5, 0.1, 1.0 if contype != COVER else 0.0),
            )

    def _build_peg(self) -> None:
        body = self._spec.worldbody.add_body(name="peg")
        body.add_freejoint(name="peg_free")
        self._add_peg_geom(body, FREE_PEG_COLLISION)
        body.add_site(name="peg_tip", pos=(0.0, 0.0, self.scene.peg.length / 2))

    def _build_obstacle(self, obstacle: Obstacle, position: np.ndarray) -> None:
        """A free body at the obstacle's declared position (`reset` moves it to the episode's)."""
        body = self._spec.worldbody.add_body(name=obstacle.name, pos=obstacle.position)
        body.add_freejoint(name=f"{obstacle.name}_free")
        body.add_geom(
            name=obstacle.name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=obstacle.half_size,
            mass=obstacle.mass,
            friction=(obstacle.friction, 0.005, 0.0001),
            contype=OBSTACLE_COLLISION[0],
            conaffinity=OBSTACLE_COLLISION[1],
        )


class MujocoBackend(EngineAdapter, MujocoSceneBuilder):
    """The MuJoCo engine behind the robot interface; its model is MujocoSceneBuilder's."""

    name = "mujoco"

    def _prepare(self) -> None:
        mujoco_contact_filter.install()
        self.model = m = self.scene_spec().compile()
        self.data = mujoco.MjData(m)
        self._collision_masks: tuple[np.ndarray, np.ndarray] | None = None  # while switch_off_contacts holds
        self._peg_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "peg")
        self._peg_tip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "peg_tip")
        self._box_mocap = m.body_mocapid[m.body("box").id]
        self._full_mass = np.zeros((m.nv, m.nv))
        self._jac_scratch = np.zeros((6, m.nv))
        self._contact_force = np.zeros(6)
        # per arm: its TCP site, flange body, and the qpos / dof ranges of its 7 joints (contiguous)
        self._tcp_sites, self._flange_bodies, self._arm_qpos, self._arm_dofs = [], [], [], []
        self._finger_qpos: dict[int, list[int]] = {}
        self._finger_dofs: dict[int, list[int]] = {}
        hand_bodies = []
        for layout in self.layouts:
            prefix = ARM_PREFIXES[layout.index]
            self._tcp_sites.append(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{prefix}tcp"))
            self._flange_bodies.append(m.body(f"{prefix}{FLANGE_LINK}").id)
            first = m.joint(f"{prefix}lbr_iiwa_joint_1")
            self._arm_qpos.append(slice(first.qposadr[0], first.qposadr[0] + ARM_JOINTS))
            self._arm_dofs.append(slice(first.dofadr[0], first.dofadr[0] + ARM_JOINTS))
            if layout.gripper:
                fingers = [m.joint(f"{prefix}finger_{side}_joint") for side in ("left", "right")]
                self._finger_qpos[layout.index] = [int(j.qposadr[0]) for j in fingers]
                self._finger_dofs[layout.index] = [int(j.dofadr[0]) for j in fingers]
                hand_bodies += [m.body(f"{prefix}{name}").id for name in (FLANGE_LINK, "finger_left", "finger_right")]
        # views into MjData made once: its array properties build a new array object on every access
        d = self.data
        # the arms' torques in qfrc_applied as one (arms, 7) view when their dofs are evenly spaced
        # (always, in the scenes built here): one assignment a period instead of one per arm
        self._arm_torques = arm_torque_view(d.qfrc_applied, [int(dofs.start) for dofs in self._arm_dofs])
        self._applied = d.qfrc_applied
        self._divergence_counters = [d.warning[kind] for kind in DIVERGENCE_WARNINGS]  # live: reset zeroes them
        # An arm that is the whole model (the single-arm scenes: nv = 7) has MuJoCo write its
        # Jacobian and mass matrix straight into its state; otherwise they are copied from the
        # model-wide arrays.
        whole_model = len(self.states) == 1 and m.nv == ARM_JOINTS
        if whole_model:
            self._full_mass = self.states[0].mass_matrix
        self._jacobian = self.states[0].jacobian if whole_model else self._jac_scratch  # (6, nv), mj_jacSite's
        self._jacobian_rows = (self._jacobian[:3], self._jacobian[3:])
        # per arm: (state, TCP site, copies into the state as (destination, source) pairs)
        self._state_sources = [
            (state, site, (
                (state.q, d.qpos[qpos]), (state.dq, d.qvel[dofs]), (state.bias, d.qfrc_bias[dofs]),
                (state.tcp_position, d.site_xpos[site]), (state.tcp_rotation.reshape(9), d.site_xmat[site]),
            ) + (() if whole_model else (
                (state.jacobian, self._jac_scratch[:, dofs]), (state.mass_matrix, self._full_mass[dofs, dofs]),
            )))
            for state, site, qpos, dofs in zip(
                self.states, self._tcp_sites, self._arm_qpos, self._arm_dofs, strict=True
            )
        ]
        # what the compiled control loop reads and writes, besides the controllers' own (mujoco_loop)
        self._finger_arms = sorted(self._finger_dofs)
        self._finger_command = np.zeros(len(self._finger_arms))
        index = np.int64
        # each arm's compiled controller step and its data (ArmController), set at each call
        self._steps, self._step_data = np.zeros(len(self.states), dtype=index), np.zeros(len(self.states), dtype=index)
        self._loop_arguments = (  # in run_periods' order, from `applied` on
            self._applied, np.array([dofs.start for dofs in self._arm_dofs], dtype=index),
            np.array([self._finger_dofs[arm] for arm in self._finger_arms], dtype=index).reshape(-1, 2),
            self._finger_command, d.warning.number, np.array(DIVERGENCE_WARNINGS, dtype=index),
            tuple(state.buffer for state in self.states), d.qpos, d.qvel, d.qfrc_bias, d.site_xpos, d.site_xmat,
            np.array([q.start for q in self._arm_qpos], dtype=index), np.array(self._tcp_sites, dtype=index),
            self._jacobian, self._full_mass,
        )  # fmt: skip
        # the palm is fused into the flange body: the hands' geoms, which are not the peg's environment
        self._hand_geom = np.isin(m.geom_bodyid, sorted(hand_bodies))
        self._hand_geoms: list[bool] = self._hand_geom.tolist()  # the same, for Python's indexing
        if not self.peg_welded:
            self._peg_qpos = m.joint("peg_free").qposadr[0]
        self._obstacle_qpos = [m.joint(f"{o.name}_free").qposadr[0] for o in self.scene.obstacles]
        self._obstacle_dofs = [m.joint(f"{o.name}_free").dofadr[0] for o in self.scene.obstacles]
        # each obstacle's body, declared mass and the inertia MuJoCo computed from it (scaled for other masses)
        self._obstacle_bodies = [m.body(o.name).id for o in self.scene.obstacles]
        self._body_ids: dict[str, int] = {}  # _body_pose's, by name
        self._declared_inertia = [(m.body_mass[b], m.body_inertia[b].copy()) for b in self._obstacle_bodies]
        # per-episode friction (module docstring): the obstacles' and the table's geoms, declared coefficients
        self._obstacle_geoms = [m.geom(o.name).id for o in self.scene.obstacles]
        self._table_geom = m.geom("table").id
        self._declared_friction = m.geom_friction[[self._table_geom, *self._obstacle_geoms], 0].copy()

    @staticmethod
    def engine_version() -> str:
        return mujoco.__version__

    # ------------------------------------------------------------------ placing

    def _begin_episode(self, start: EpisodeStart) -> None:
        m, d = self.model, self.data
        if self._collision_masks is not None:
            m.geom_contype[:], m.geom_conaffinity[:] = self._collision_masks
            self._collision_masks = None
        changed = False
        for body, mass, (declared, inertia) in zip(
            self._obstacle_bodies, start.obstacle_masses, self._declared_inertia, strict=True
        ):
            if m.body_mass[body] != mass:  # a mass drawn for this episode: scale the box's inertia with it
                m.body_mass[body] = mass
                m.body_inertia[body] = inertia * (mass / declared)
                changed = True
        if changed:
            mujoco.mj_setConst(m, d)  # the constants derived from masses (subtree masses, constraint weights)
        self._set_frictions(start.obstacle_frictions)
        mujoco.mj_resetData(self.model, d)
        d.mocap_pos[self._box_mocap] = start.box_position
        yaws = start.obstacle_yaws or (0.0,) * len(self._obstacle_qpos)
        for address, position, yaw in zip(self._obstacle_qpos, start.obstacle_positions, yaws, strict=True):
            d.qpos[address : address + 3] = position
            d.qpos[address + 3 : address + 7] = yaw_quaternion(yaw) if yaw else (1.0, 0.0, 0.0, 0.0)

    def _set_frictions(self, frictions: tuple[float, ...] | None) -> None:
        """The episode's obstacle frictions (module docstring), or the declared ones back."""
        geoms = [self._table_geom, *self._obstacle_geoms]
        if frictions is None:
            values = self._declared_friction
        else:  # the pair takes the larger coefficient: the table goes down to the lowest obstacle's
            table = min(self._declared_friction[0], *frictions)
            values = np.array([table, *frictions])
        friction = self.model.geom_friction
        if not np.array_equal(friction[geoms, 0], values):
            friction[geoms, 0] = values

    def _move_obstacle(self, name: str, position: np.ndarray) -> None:
        index = [o.name for o in self.scene.obstacles].index(name)
        address, dof = self._obstacle_qpos[index], self._obstacle_dofs[index]
        self.data.qpos[address : address + 7] = (*position, 1.0, 0.0, 0.0, 0.0)
        self.data.qvel[dof : dof + 6] = 0.0

    def _set_joints(self, arm: int, q: np.ndarray, dq: np.ndarray, finger_opening: float | None) -> None:
        d = self.data
        d.qpos[self._arm_qpos[arm]] = q
        d.qvel[self._arm_dofs[arm]] = dq
        if finger_opening is not None:
            d.qpos[self._finger_qpos[arm]] = finger_opening

    def _place_peg(self, start: PegStart) -> None:
        m, d = self.model, self.data
        pose = d.qpos[self._peg_qpos : self._peg_qpos + 7]
        if start.held_by is None:
            pose[:3] = start.position
            pose[3:] = start.quaternion
            return
        mujoco.mj_kinematics(m, d)
        flange = self._flange_bodies[start.held_by]
        pose[:3] = d.xpos[flange] + d.xmat[flange].reshape(3, 3) @ np.asarray(start.position)
        mujoco.mju_mulQuat(pose[3:], d.xquat[flange], np.asarray(start.quaternion))

    def _positions_set(self) -> None:
        mujoco.mj_step1(self.model, self.data)
        self._refresh_states()

    # ------------------------------------------------------------------ stepping

    def run_control_periods(
        self,
        controllers: Sequence[ArmController],
        joint_torques: np.ndarray,
        periods: int,
        physics_steps: int,
        after_period: Callable[[RobotBackend], None] | None = None,
    ) -> None:
        """The reference loop compiled (mujoco_loop.run_periods): bit-identical, no Python between
        periods. The reference loop runs instead when `after_period` watches the periods, while an
        obstacle's drop is pending (it is placed between periods) or where the compiled loop
        cannot be had."""
        compiled = mujoco_loop.AVAILABLE and after_period is None and not self._pending_drops
        compiled = compiled and len(controllers) == len(self.states)
        if not compiled or not all(hasattr(controller, "compiled_step") for controller in controllers):
            super().run_control_periods(controllers, joint_torques, periods, physics_steps, after_period)
            return
        self._update_finger_commands()
        for gripper, arm in enumerate(self._finger_arms):
            self._finger_command[gripper] = self.finger_commands[arm]
        steps, step_data = self._steps, self._step_data
        for arm, controller in enumerate(controllers):
            steps[arm], step_data[arm] = controller.compiled_step, controller.compiled_data
        torques = joint_torques.reshape(self._torque_shape)
        model, data = self.model._address, self.data._address
        arguments = (periods, physics_steps, mujoco_loop.FUNCTIONS, model, data, steps, step_data, torques)
        arguments += self._loop_arguments
        if mujoco_loop.run_periods(*arguments) < periods:
            self._raise_divergence()

    def _raise_divergence(self) -> None:
        last = ENGINE_WARNINGS[-1].strip() if ENGINE_WARNINGS else "a bad value in the state"
        raise SimulationDiverged(f"MuJoCo reset its state: {last}")

    def advance(self, joint_torques: np.ndarray, physics_steps: int) -> None:
        # No check_finite here: MuJoCo checks qpos, qvel and qacc itself on every step and resets
        # with a warning on a NaN or a value past 1e10, which the counters below turn into
        # SimulationDiverged (a NaN state yields NaN torques, hence a bad qacc, within the step).
        self.replay(joint_torques, physics_steps)
        for counter in self._divergence_counters:
            if counter.number:
                self._raise_divergence()
        if self._pending_drops:
            self._drop_due()
        self._refresh_states()

    def switch_off_contacts(self) -> None:
        m = self.model
        if self._collision_masks is None:
            self._collision_masks = m.geom_contype.copy(), m.geom_conaffinity.copy()
        m.geom_contype[:] = 0
        m.geom_conaffinity[:] = 0

    def replay(self, joint_torques: np.ndarray, physics_steps: int) -> None:
        m, d = self.model, self.data
        self._arm_torques[...] = joint_torques.reshape(self._torque_shape)
        if self._finger_dofs:
            self._update_finger_commands()
            for arm, fingers in self._finger_dofs.items():
                self._applied[fingers] = self.finger_commands[arm]
        mujoco.mj_step2(m, d)
        if physics_steps > 1:
            mujoco.mj_step(m, d, physics_steps - 1)
        mujoco.mj_step1(m, d)

    def _refresh_states(self) -> None:
        m, d = self.model, self.data
        mujoco.mj_fullM(m, d, self._full_mass)
        translation_rows, rotation_rows = self._jacobian_rows
        for state, site, copies in self._state_sources:
            mujoco.mj_jacSite(m, d, translation_rows, rotation_rows, site)
            for destination, source in copies:
                destination[...] = source
            np.dot(state.jacobian, state.dq, out=state.tcp_twist)

    # ------------------------------------------------------------------ readers

    def _finger_positions(self, arm: int) -> tuple[float, float]:
        left, right = self._finger_qpos[arm]
        return float(self.data.qpos[left]), float(self.data.qpos[right])

    @property
    def time(self) -> float:
        return float(self.data.time)

    def _free_peg_pose(self) -> Pose:
        rotation = self.data.site_xmat[self._peg_tip].reshape(3, 3)
        return Pose(self.data.site_xpos[self._peg_tip].copy(), rotation_to_quaternion(rotation))

    def _free_peg_position(self) -> np.ndarray:
        return self.data.site_xpos[self._peg_tip].copy()

    def _body_pose(self, name: str) -> Pose:
        body = self._body_ids.get(name)
        if body is None:  # a name lookup builds a wrapper object (~2 us): once per name
            body = self._body_ids[name] = self.model.body(name).id
        return Pose(self.data.xpos[body].copy(), self.data.xquat[body].copy())

    def _peg_contacts(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        # After mj_step1 the contact list is the current one but constraint forces are not yet
        # solved: solve them now for the torques being held (mj_step2 repeats exactly this work,
        # so the trajectory is unchanged), and only when the peg touches its environment. The
        # contacts are picked from the list's arrays: one wrapper per contact cost ~1.5 us.
        m, d = self.model, self.data
        if d.ncon == 0:
            return
        contacts = d.contact
        peg, hand = self._peg_geom, self._hand_geoms
        # the hand holding the peg is not the environment
        touching = [
            (i, first == peg) for i, (first, second) in enumerate(contacts.geom.tolist())
            if (first == peg or second == peg) and not (hand[first] or hand[second])
        ]  # fmt: skip
        if not touching:
            return
        mujoco.mj_fwdActuation(m, d)
        mujoco.mj_fwdAcceleration(m, d)
        mujoco.mj_fwdConstraint(m, d)
        frames, points = contacts.frame, contacts.pos
        for i, peg_first in touching:
            mujoco.mj_contactForce(m, d, i, self._contact_force)
            frame = frames[i].reshape(3, 3)  # rows: normal, tangent 1, tangent 2
            force = frame.T @ self._contact_force[:3]  # on geom2, from geom1
            yield (-force if peg_first else force), points[i]
