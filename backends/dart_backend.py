"""DART (dartpy) adapter: builds the scene from the arm URDF and serves the robot interface.

Engine facts this module handles (both scenes):
- The URDF loader gives the arm a FreeJoint root; it is loaded with a fixed root (WeldJoint),
  placed at the scene's robot base. The peg (single-arm scene), palm and fingers (dual-arm
  scene) and TCP links are children of the flange, so they stay body nodes of the arm: mass
  matrix and bias include them, as in MuJoCo's model. The massless TCP link would get DART's
  default inertia (1 kg), so it is removed and the TCP is served as a fixed offset on its parent.
  The arm's 7 DOFs are the skeleton's DOFs 0..6 in order (the fingers, if any, are 7 and 8).
- The URDF's base link has zero mass, which DART warns about at every load; it is welded to the
  world (no DOF depends on it), so it is given 1 kg before loading, with no effect on the arm.
- Joint damping is 0 on every arm joint (damping is the controller's job); joint position
  limits are enforced (DART does not unless asked).
- Collision detection is ODE's (`OdeCollisionDetector`): it handles cylinder-box contacts and
  gives bit-identical rollouts. Arm links never collide with their own arm (self-collision
  off), only with the world, the objects and the other arm; a welded base link is not checked
  against the table it stands on (in MuJoCo both belong to the world body).
- The hole's 16 ring segments are a welded body of their own (`box_ring`) met by the peg only
  (blacklisted against every other body node); everything else meets, in its place, a cover of
  4 boxes (`box_cover`, blacklisted against the peg) filling the frame's square opening down to
  the square circumscribing the hole, inside the ring's material with the box top as its top (as
  in MuJoCo's backend). The light block resting on the hole touched all 16 segments (~72 ODE
  contacts a step, ~2.5 ms); on the cover it has ~4 (~0.4 ms). Only the hole's 4 corners between
  the circle and the square differ, where nothing but the peg goes.
- The arm links' collision meshes are replaced by their convex hulls, which is what MuJoCo
  collides. ODE collides meshes triangle by triangle: the raw flange mesh resting on the box top
  (the end stop of a full insertion) gave ~300 contacts and made those steps ~20x slower; the
  hull has fewer, larger triangles, so fewer contacts.
- The flange keeps its hull in the single-arm scene, where MuJoCo and PyBullet collide cylinders
  fitted to it (`robot_model.FLANGE_CYLINDERS`): ODE's cylinder-box contact on the flange's face
  resting on the cover made it stick (the conformance test's 48.5 mm peg then showed 1.16 mm of
  its 1.5 mm play in the hole, against 1.33 mm with the hull), and ODE collides the hull fast
  (baseline seed 1: 115 us a step before the insertion, 100 us after it, on the flange).
- Friction: DART combines the two surfaces' coefficients by the MINIMUM. Restitution is 0
  everywhere. Single-arm scene: every scene surface declares its coefficient (0.3 for all of
  them: peg, box, table, obstacles), so the pair coefficient is that value; arm links keep
  DART's default 1.0, so a link touching the world slides at the world's 0.3 (MuJoCo's maximum
  rule gives 1.0 there; no choice matches both). An episode's obstacle frictions
  (`EpisodeSetup.obstacle_frictions`, the world is built anew for each episode): each obstacle's
  shape carries its value, and the table and the welded peg the highest of them if that is above
  their own, so an obstacle slides on the table, and is pushed by the peg, at exactly its value
  (against the box min(value, box); the raised table meets the peg and arm links at min of the
  two, unlike the declared 0.3, in places the single-arm skills do not touch). In the dual-arm
  scene the obstacles carry the gripper's 1.0 (below), so the table carries the episode's value,
  which must then be one for all obstacles (the free peg meets the table at it too).
- Friction cone: DART's default contact solve (ODE's Dantzig LCP, PGS as fallback) bounds each
  of a contact's two tangent directions separately, a pyramid. The single-arm scene solves its
  contacts with DART's NsgsFrictionSolver and the Coulomb law instead (a circular cone per
  contact, as MuJoCo's elliptic one and PyBullet's cone; NSGS_TOLERANCE, NSGS_SWEEPS): the peg
  dragged across the box top off the world axes felt 0.70-0.77 of the normal force as friction
  with the LCP, 0.30 with the cone, the pair's coefficient (docs/engines.md). The dual-arm scene
  keeps the Dantzig LCP: its grasps are tuned on it (below), and with NSGS static-recovery seed 4
  no longer inserted and its episodes took 1.5-4x as long.
- Sleeping of resting bodies ("deactivation", on by default in this DART) is switched off: no
  other engine freezes bodies, and the arm must never sleep under a changing torque.
- Jacobians come angular rows first from DART; they are reordered to linear rows first.
- Torques are held by setting the skeletons' joint forces once per control period and stepping
  with `step(resetCommand=False)`, which keeps them for the period's physics steps.
- `reset` builds a new world from `EngineAdapter`'s element builders, skeletons added in
  BUILD_ORDER (the arms are cloned from the skeletons loaded once): DART's worlds and collision
  detectors keep caches across steps, and a new world makes every episode start from exactly
  the same engine state. One code path builds one arm with the welded peg or two with grippers.
- Contact forces: after a step, each contact of the last collision result holds the force on
  its first collision object (normal from the second object to the first); the peg's wrench
  flips the sign where the peg is the second object.

Dual-arm scene (scene.gripper set):
- Both arms come from `urdf_with_gripper` (the helper's base turned by its yaw about z): DOFs
  0..6 the arm, 7 the left finger, 8 the right. The peg is a free skeleton (one body, a solid
  cylinder, frame at its centre, z along its axis); obstacles are free boxes.
- Finger coupling: DartLoader does read the right finger's <mimic> tag (it makes that joint a
  MIMIC actuator; dartpy 6.20 has no setMimicJoint, only setUseCouplerConstraint to choose the
  bilateral "coupler" variant over the default one-way "motor"). Both were measured and
  rejected: the follower is driven to where the leader was at the start of the step (desired
  velocity = position error / dt, the leader's own velocity ignored), so it lags one step,
  v dt = 0.5 mm at the fingers' 0.5 m/s (0.7-1.2 mm measured in the open/close check); the
  coupler variant also rings against a held peg (2.7 mm), and a MIMIC joint ignores its joint
  force. So the right finger is made a FORCE joint again and the two are coupled by a stiff
  spring-damper on s_left - s_right (5e4 N/m, 40 N s/m at 1 ms; the gains follow physics_dt),
  applied as equal and opposite joint forces at every physics step. Identical fingers under
  identical forces move identically (|s_left - s_right| < 1e-9 m measured through open and
  close), and under a sideways load f on a held object the difference is f / 5e4 m (20 um per
  newton); the load moves both fingers and the squeeze is shared, as with a gear. Explicit and
  stable: per step k dt^2 / m = 1 and (c + c_coupling) dt / m = 1.2 (stability needs the first
  below 4 - 2x the second); the difference decays ~2x per step.
- Finger damping (20 N s/m per joint) is applied explicitly with the actuation, not as DART joint
  damping: DART's joint damping and springs are implicit in its forward dynamics but its contact
  impulses do not see them, so a finger pressing an object with F transmits only
  F m / (m + c dt + k dt^2) (measured 11.1 N of 20 N with the damping and a 2e4 N/m coupling
  spring as joint properties, exactly that formula; 0.71 F with the damping alone). Explicit, the
  contact force is the commanded force (20.0 N measured); c dt / m = 0.4 is well inside stability.
- Actuation at every physics step: joint force -F per finger when closing with F, +max_force
  when opening (until the enforced upper limit), plus damping and coupling; when closing, also
  the grip layer's step and the impact settling (below). The URDF's finger velocity limit
  (0.5 m/s) is enforced by DART with the position limits.
- Friction (minimum rule): fingers, palms, other arm links, peg and obstacles 1.0, table and
  box 0.3. So finger/palm against the peg or an obstacle is 1.0 and peg or obstacle against the
  table or the box 0.3, as specified. Deviating: peg-obstacle and obstacle-obstacle pairs come out
  1.0 (specified 0.3: under the minimum rule an object carrying 1.0 for the fingers carries it for
  every partner, and DART's per-pair hook, ContactSurfaceHandler, is not in dartpy), arm links
  against the peg or an obstacle 1.0 (unspecified), and a finger against the table or box 0.3.
  DART's contacts have no torsional friction (the gripper's `torsional_friction` is not used):
  a pad's line contact on the peg is held by its several ODE points, which resist a pivot
  (0.07 mm at the tip through static-recovery's insertion, where PyBullet's pivoted 2.2 mm).
- Contact solving: split impulse (DART's position-level penetration correction, separate from
  the velocity solve) is on in the dual-arm world. DART pushes penetration out by ERP 0.01 of it
  per step (at most 1 mm/s) and with no allowance, so a resting contact sits at zero depth and
  ODE drops it now and then for one step (the grip layer below handles that for the fingers).
  With the velocity-level (Baumgarte) correction such events made the cylinder pivot between
  the fingers (3-12 mm of slip in fast motions from four of five start configurations,
  measured); with split impulse the held peg stayed within 0.29-0.32 mm of its place in the hand
  through the same motions and a 20 N push on the box (0.07-0.08 mm with the grip layer), at
  ~25% more time per step. (Faceted grip geometry, boxes against boxes, was tried too: ODE drops
  box-box contacts at zero depth the same way, and it slipped worse.)
- Grip layer: at zero depth ODE's box-box test, which reports only points at depth >= 0, keeps a
  changing subset of a finger pad's corners: 1 to 4 per face from step to step under the 1-2 mrad
  by which an impedance-held hand meets an object. The squeeze then sits on one edge or corner of
  each face; when the loaded points of the two faces line up with the grip axis nothing resists a
  rotation about it (ODE's Dantzig LCP also bounds each contact's friction by its normal force in
  the frictionless solution, so friction can stay at a corner the final solution leaves
  unloaded: 9.6 N of friction at 0 N measured), and when a face loses all its points for a step
  its finger, pushed with 20 N, jumps 0.3-0.45 mm into the object. A light block carried sideways
  (static recovery) slid 17-20 mm and turned 45 degrees about the grip axis; a longer carry with
  turns dropped it. So at every physics step a closing finger is moved CONTACT_ERP * GRIP_LAYER
  (0.3 um) towards the hand axis, which the push-out (CONTACT_ERP of the depth per step) balances
  at GRIP_LAYER = 30 um of depth: an allowance (ODE's "surface layer"), about what a pad gives
  under the squeeze (PyBullet's contacts here rest ~10 um deep at 20 N, MuJoCo's soft ones
  0.5-1 mm). All four corners of a face then stay in contact and share the squeeze (4.8-5.2 N
  each), none is lost and no finger jumps: the block moves < 0.1 mm in the hand through the
  static recovery's carry (seeds 0-4) and 0.16 mm through the longer one. Positions only: the
  split impulse's push-out does not touch velocities, so the squeeze is still the commanded force
  and no energy is added; a finger is never moved past its end stop (s = 0). (Rejected, measured:
  PGS instead of the Dantzig LCP keeps each contact's friction within its own cone but not the
  corners; the block still pivoted in the longer carry, the held peg crept ~0.7 mm/s under the
  20 N push with PGS's 30 sweeps, and a step took twice as long.)
- Finger impacts: a finger closing at its 0.5 m/s limit ends up to v dt = 0.5 mm inside what it
  hits (0.66 mm measured, the object moving towards it), and the push-out, capped at
  CONTACT_MAX_ERV = 1 mm/s, needs up to 0.66 s to remove that; at such depths ODE's box-box test
  can give a face a single point, and a block lifted meanwhile pivoted out of the grasp. A
  closing finger whose speed away from the hand axis rises by more than FINGER_IMPACT_SPEED in
  one step has hit something: it is moved back out to the layer's depth at once, by the deepest
  of the last step's contacts on its inner face (a perfectly inelastic impact of rigid bodies
  keeps no penetration). Only those steps read the contacts. (Without the layer this settling
  leaves the finger at zero depth, where it loses the contact again: a held peg was dropped.)
- `peg_contact_wrench`: contacts of the peg with anything but the fingers and palms of either
  arm, about the peg's tip (centre of its tip face).
- `set_arm_state` moves only the arm (a held peg is not carried along, as in MuJoCo's backend).
"""

from __future__ import annotations

import itertools
import math
import tempfile
import xml.etree.ElementTree as ElementTree
from collections.abc import Iterator
from pathlib import Path

import dartpy as dart
import numpy as np
from scipy.spatial import ConvexHull

from backends.engine_adapter import ArmLayout, EngineAdapter, EpisodeStart, PegStart
from backends.robot_interface import ARM_JOINTS, Pose, quaternion_to_rotation, rotation_to_quaternion
from backends.robot_model import (
    FINGER_JOINTS,
    FINGER_LINKS,
    FLANGE_LINK,
    PALM_LINK,
    PEG_LINK,
    TCP_LINK,
    peg_inertia,
    urdf_for_arm,
)
from backends.scene import HOLE_COVER, BoxPrimitive, Obstacle, SceneDescription, hole_cover

_LINEAR_FIRST = np.array([3, 4, 5, 0, 1, 2])
ROOT_LINK_MASS = 1.0  # kg, given to a massless root link (welded: no effect on the dynamics)
PEG_NAME = "peg"  # skeleton, body and shape name of the free peg (dual-arm scene)
# finger coupling gains per physics step, k dt^2 / m and (c_finger + c) dt / m: 5e4 N/m and 40 N s/m
# at 1 ms; explicit and stable (needs the first below 4 - 2x the second), the difference decays ~2x per step
COUPLING_STEP_STIFFNESS = 1.0
COUPLING_STEP_DAMPING = 1.2
ARM_LINK_FRICTION = 1.0  # DART's default, made explicit
# DART's contact error reduction (ContactConstraint defaults, not exposed by dartpy): the split impulse
# pushes a penetration out by CONTACT_ERP of it per step, at most CONTACT_MAX_ERV * dt
CONTACT_ERP = 0.01
CONTACT_MAX_ERV = 1e-3  # m/s
GRIP_LAYER = 30e-6  # m: the depth a closing finger keeps in what it presses (see the module docstring)
# m/s: a closing finger whose speed away from the hand axis rises by more than this in one step has hit something
# (no force of the scene does that: closing pushes it inwards; 0.05 m/s is 50 um of travel in a 1 ms step)
FINGER_IMPACT_SPEED = 0.05
# single-arm scene's contact solve (see the module docstring): NSGS stops once no contact's velocity-level
# violation exceeds NSGS_TOLERANCE (m/s), at most NSGS_SWEEPS sweeps (DART's defaults 1e-5 and 100 cost
# 1.6x the Dantzig LCP's time an episode for the same statistics: 5.47 N mean force against 5.42 N)
NSGS_TOLERANCE = 1e-4
NSGS_SWEEPS = 30


class DartBackend(EngineAdapter):
    name = "dart"
    BUILD_ORDER = ("arms", "peg", "table", "box", "obstacles")

    def _prepare(self) -> None:
        scene = self.scene
        self._arm_templates = [load_arm(scene, layout) for layout in self.layouts]
        # per arm: the body the TCP is fixed on (the welded peg, or the flange) and its offset there
        self._tcp_links = [FLANGE_LINK if layout.gripper else PEG_LINK for layout in self.layouts]
        self._tcp_offsets = [
            np.array([0.0, 0.0, layout.tcp_offset if layout.gripper else scene.peg.length / 2])
            for layout in self.layouts
        ]
        self._tcp_points = [np.append(offset, 1.0) for offset in self._tcp_offsets]  # homogeneous
        self._forces = [np.zeros(template.getNumDofs()) for template in self._arm_templates]
        self._arm_dofs = list(range(ARM_JOINTS))
        self._peg_tip = np.array([0.0, 0.0, scene.peg.length / 2, 1.0])  # in the peg body's frame
        gripper = scene.gripper
        if gripper is not None:
            mass = gripper.finger_mass
            self._coupling_stiffness = COUPLING_STEP_STIFFNESS * mass / self.physics_dt**2
            damping = COUPLING_STEP_DAMPING * mass / self.physics_dt - gripper.finger_damping
            self._coupling_damping = max(damping, 0.0)
            # m per physics step; the push-out balances it at GRIP_LAYER of depth (it must stay below the
            # push-out's cap, or the depth would grow: at dt = 1 ms the step is 0.3 um, the cap 1 um)
            self._grip_layer_step = min(CONTACT_ERP * GRIP_LAYER, 0.5 * CONTACT_MAX_ERV * self.physics_dt)

    @staticmethod
    def engine_version() -> str:
        return str(dart.__version__)

    # ------------------------------------------------------------------ world

    def _begin_episode(self, start: EpisodeStart) -> None:
        """A new world for the episode: handles to everything the interface reads are cached here."""
        scene = self.scene
        world = dart.simulation.World()
        world.setTimeStep(self.physics_dt)
        world.setGravity(np.array([0.0, 0.0, -scene.gravity]))
        world.setCollisionDetector(dart.collision.OdeCollisionDetector())
        options = world.getDeactivationOptions()
        options.mEnabled = False
        world.setDeactivationOptions(options)
        if scene.gripper is not None:  # for the grasps (see the module docstring)
            world.getConstraintSolver().setSplitImpulseEnabled(True)
        else:  # a Coulomb cone instead of the pyramid (see the module docstring)
            world.getConstraintSolver().setBoxedLcpSolver(coulomb_friction_solver())
        self.world = world
        self.arms: list[dart.dynamics.Skeleton] = []
        self._bodies: dict[str, dart.dynamics.BodyNode] = {}
        self._build_scene(start)
        self._place_obstacles(start)
        collision_filter = world.getConstraintSolver().getCollisionOption().collisionFilter
        for arm in self.arms:
            collision_filter.addBodyNodePairToBlackList(arm.getRootBodyNode(), self._table.getRootBodyNode())
        if HOLE_COVER:  # the ring meets the peg only, the cover everything but the peg
            ring, cover = self._hole_parts
            collision_filter.addBodyNodePairToBlackList(cover, self._peg)
            others = [arm.getBodyNode(i) for arm in self.arms for i in range(arm.getNumBodyNodes())]
            others += [body for name, body in self._bodies.items() if name != "box"]
            for body in others:
                if body.getName() not in (PEG_NAME, PEG_LINK):  # the free peg or the welded one
                    collision_filter.addBodyNodePairToBlackList(ring, body)

        self._tcp_bodies = [arm.getBodyNode(link) for arm, link in zip(self.arms, self._tcp_links, strict=True)]
        self._flanges = [arm.getBodyNode(FLANGE_LINK) for arm in self.arms]
        self._peg_shapes = {(self._peg.getSkeleton().getName(), node.getName()) for node in shape_nodes(self._peg)}
        grippers = [self.arms[arm] for arm in self.gripper_arms]  # every arm of a gripper scene, or none
        # the fingers' DegreeOfFreedom handles: ~20x faster to call from Python than their Joints
        self._finger_dofs = [
            tuple(arm.getDof(arm.getJoint(name).getIndexInSkeleton(0)) for name in FINGER_JOINTS) for arm in grippers
        ]
        self._finger_shapes = [
            tuple(
                frozenset((arm.getName(), node.getName()) for node in shape_nodes(arm.getBodyNode(link)))
                for link in FINGER_LINKS
            )
            for arm in grippers
        ]
        self._finger_velocities = [[0.0, 0.0] for _ in self._finger_dofs]  # at the previous physics step
        self._gripper_shapes = {
            (arm.getName(), node.getName())
            for arm in grippers
            for link in (PALM_LINK, *FINGER_LINKS)
            for node in shape_nodes(arm.getBodyNode(link))
        }

    def _build_arm(self, layout: ArmLayout) -> None:
        arm = self._arm_templates[layout.index].clone()
        arm.setName(layout.name)
        configure_arm(arm, self.scene, layout)
        self.world.addSkeleton(arm)
        self.arms.append(arm)
        if not layout.gripper:
            self._peg = arm.getBodyNode(PEG_LINK)  # welded to the flange

    def _build_peg(self) -> None:
        peg = build_peg(self.scene)
        self.world.addSkeleton(peg)
        self._peg_skeleton = peg
        self._peg = peg.getRootBodyNode()

    def _build_table(self) -> None:
        self._table = build_table(self.scene)
        self.world.addSkeleton(self._table)

    def _build_box(self, position: np.ndarray) -> None:
        box = build_box(self.scene, position, "box", with_ring=not HOLE_COVER)
        self.world.addSkeleton(box)
        self._bodies["box"] = box.getRootBodyNode()
        if HOLE_COVER:
            hole = self.scene.box
            parts = hole.primitives()
            ring = build_boxes("box_ring", parts[len(parts) - hole.ring_segments :], position, hole.friction)
            frame = parts[1 : len(parts) - hole.ring_segments]
            cover = build_boxes("box_cover", hole_cover(frame, hole.hole_diameter / 2), position, hole.friction)
            self.world.addSkeleton(ring)
            self.world.addSkeleton(cover)
            self._hole_parts = (ring.getRootBodyNode(), cover.getRootBodyNode())

    def _build_obstacle(self, obstacle: Obstacle, position: np.ndarray) -> None:
        # under the minimum rule an object that meets the fingers at theirs carries it (module docstring)
        gripper = self.scene.gripper
        friction = obstacle.friction if gripper is None else gripper.friction
        skeleton = build_obstacle(obstacle, position, friction)
        self.world.addSkeleton(skeleton)
        self._bodies[obstacle.name] = skeleton.getRootBodyNode()

    def _place_obstacles(self, start: EpisodeStart) -> None:
        """The episode's obstacle yaws and frictions (module docstring), where it has them."""
        if start.turned:
            for obstacle, position, yaw in zip(
                self.scene.obstacles, start.obstacle_positions, start.obstacle_yaws, strict=True
            ):
                positions = np.zeros(6)  # the free joint's rotation vector, then its translation
                positions[2], positions[3:] = yaw, position
                self._bodies[obstacle.name].getSkeleton().setPositions(positions)
        frictions = start.obstacle_frictions
        if frictions is None:
            return
        table = self._table.getRootBodyNode()
        if self.scene.gripper is None:  # the obstacles carry theirs; the table and the peg go up to the highest
            for obstacle, friction in zip(self.scene.obstacles, frictions, strict=True):
                _set_friction(self._bodies[obstacle.name], friction)
            _set_friction(table, max(self.scene.table_friction, *frictions))
            _set_friction(self._peg, max(self.scene.peg.friction, *frictions))
            return
        if len(set(frictions)) > 1:  # the obstacles carry the gripper's: one table coefficient for all
            raise ValueError(
                f"{self.name}: obstacle frictions {frictions} in a gripper scene: expected one value for all"
                " (the table carries it under DART's minimum rule)"
            )
        _set_friction(table, frictions[0])

    def _move_obstacle(self, name: str, position: np.ndarray) -> None:
        skeleton = self._bodies[name].getSkeleton()
        positions = np.zeros(6)  # the free joint's rotation vector, then its translation
        positions[3:] = position
        skeleton.setPositions(positions)
        skeleton.setVelocities(np.zeros(6))

    def _set_joints(self, arm: int, q: np.ndarray, dq: np.ndarray, finger_opening: float | None) -> None:
        skeleton = self.arms[arm]
        if finger_opening is None:
            skeleton.setPositions(self._arm_dofs, np.asarray(q, dtype=float))
            skeleton.setVelocities(self._arm_dofs, np.asarray(dq, dtype=float))
            return
        positions = np.full(skeleton.getNumDofs(), finger_opening)
        positions[:ARM_JOINTS] = q
        velocities = np.zeros(skeleton.getNumDofs())
        velocities[:ARM_JOINTS] = dq
        skeleton.setPositions(positions)
        skeleton.setVelocities(velocities)

    def _place_peg(self, start: PegStart) -> None:
        pose = np.eye(4)
        pose[:3, :3] = quaternion_to_rotation(start.quaternion)
        pose[:3, 3] = start.position
        if start.held_by is not None:
            pose = self._flanges[start.held_by].getTransform().matrix() @ pose
        self._peg_skeleton.setPositions(dart.dynamics.FreeJoint.convertToPositions(dart.math.Isometry3(pose)))
        self._peg_skeleton.setVelocities(np.zeros(6))

    # ------------------------------------------------------------------ stepping

    def switch_off_contacts(self) -> None:
        world = self.world
        blacklist = world.getConstraintSolver().getCollisionOption().collisionFilter
        skeletons = [world.getSkeleton(i) for i in range(world.getNumSkeletons())]
        bodies = [skeleton.getBodyNode(j) for skeleton in skeletons for j in range(skeleton.getNumBodyNodes())]
        for first, second in itertools.combinations(bodies, 2):
            blacklist.addBodyNodePairToBlackList(first, second)

    def replay(self, joint_torques: np.ndarray, physics_steps: int) -> None:
        torques = np.reshape(joint_torques, self._torque_shape)
        for skeleton, forces, arm_torques in zip(self.arms, self._forces, torques, strict=True):
            forces[:ARM_JOINTS] = arm_torques
            skeleton.setForces(forces)  # a gripper's finger entries are set at every physics step
        step = self.world.step
        if not self._finger_dofs:
            for _ in range(physics_steps):
                step(False)
            return
        self._update_finger_commands()
        actuate = self._actuate_fingers
        for _ in range(physics_steps):
            actuate()
            step(False)

    def _actuate_fingers(self) -> None:
        """This physics step's finger forces (command, viscous damping, symmetric coupling) and, for a
        closing gripper, the grip layer's step and the settling of an impact (see the module docstring)."""
        stiffness, damping, layer = self._coupling_stiffness, self._coupling_damping, self._grip_layer_step
        finger_damping = self.scene.gripper.finger_damping
        for arm, ((left, right), command) in enumerate(zip(self._finger_dofs, self.finger_commands, strict=True)):
            s_left = left.getPosition()
            s_right = right.getPosition()
            v_left = left.getVelocity()
            v_right = right.getVelocity()
            previous = self._finger_velocities[arm]
            if command < 0.0:  # closing: the grip layer (see the module docstring), never past the end stop
                if v_left - previous[0] > FINGER_IMPACT_SPEED or v_right - previous[1] > FINGER_IMPACT_SPEED:
                    out_left, out_right = self._impact_excess(arm)
                    s_left += out_left
                    s_right += out_right
                s_left = max(s_left - layer, 0.0)
                s_right = max(s_right - layer, 0.0)
                left.setPosition(s_left)
                right.setPosition(s_right)
            previous[0] = v_left
            previous[1] = v_right
            coupling = 0.5 * (stiffness * (s_left - s_right) + damping * (v_left - v_right))
            left.setForce(command - finger_damping * v_left - coupling)
            right.setForce(command - finger_damping * v_right + coupling)

    def _impact_excess(self, arm: int) -> tuple[float, float]:
        """How far (m) each finger of `arm` is deeper than the grip layer in what its inner face hit.

        From the contacts of the last step whose normal is along the finger's travel and points
        out of its inner face (the contact normal points from the second object to the first).
        """
        hand_y = self._flanges[arm].getTransform().matrix()[:3, 1]
        depths = [0.0, 0.0]
        result = self.world.getLastCollisionResult()
        for i in range(result.getNumContacts()):
            contact = result.getContact(i)
            first, second = shape_key(contact.collisionObject1), shape_key(contact.collisionObject2)
            for finger, (shapes, outward) in enumerate(zip(self._finger_shapes[arm], (1.0, -1.0), strict=True)):
                if first in shapes:
                    alignment = outward * float(np.dot(contact.normal, hand_y))
                elif second in shapes:
                    alignment = -outward * float(np.dot(contact.normal, hand_y))
                else:
                    continue
                if alignment > 0.9:
                    depths[finger] = max(depths[finger], float(contact.penetrationDepth))
        return max(depths[0] - GRIP_LAYER, 0.0), max(depths[1] - GRIP_LAYER, 0.0)

    def _refresh_states(self) -> None:
        """Every arm's state; a gripper's finger DOFs (7, 8) are not part of it."""
        n = ARM_JOINTS
        for s, arm, body, offset, point in zip(
            self.states, self.arms, self._tcp_bodies, self._tcp_offsets, self._tcp_points, strict=True
        ):
            s.q[:] = arm.getPositions()[:n]
            s.dq[:] = arm.getVelocities()[:n]
            # DART's Jacobian is [angular; linear]: one take reorders it to [linear; angular]
            np.take(body.getWorldJacobian(offset)[:, :n], _LINEAR_FIRST, axis=0, out=s.jacobian)
            s.mass_matrix[:] = arm.getMassMatrix()[:n, :n]
            s.bias[:] = arm.getCoriolisAndGravityForces()[:n]
            transform = body.getTransform().matrix()  # world frame; getWorldTransform is much slower
            s.tcp_rotation[:] = transform[:3, :3]
            np.dot(transform[:3], point, out=s.tcp_position)
            np.dot(s.jacobian, s.dq, out=s.tcp_twist)

    def _finger_positions(self, arm: int) -> tuple[float, float]:
        left, right = self._finger_dofs[arm]
        return float(left.getPosition()), float(right.getPosition())

    @property
    def time(self) -> float:
        return float(self.world.getTime())

    # ------------------------------------------------------------------ scene queries

    def _free_peg_pose(self) -> Pose:
        transform = self._peg.getTransform().matrix()
        return Pose(transform[:3] @ self._peg_tip, rotation_to_quaternion(transform[:3, :3]))

    def _body_pose(self, name: str) -> Pose:
        transform = self._bodies[name].getTransform().matrix()
        return Pose(transform[:3, 3].copy(), rotation_to_quaternion(transform[:3, :3]))

    def _peg_contacts(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        # The contacts of the last physics step (found at the state it started from) with the
        # forces the solver applied in it, under the torques being held. None before the first
        # step after a reset.
        result = self.world.getLastCollisionResult()
        for i in range(result.getNumContacts()):
            contact = result.getContact(i)
            first, second = shape_key(contact.collisionObject1), shape_key(contact.collisionObject2)
            if first in self._peg_shapes:
                sign, other = 1.0, second  # the stored force acts on the first object
            elif second in self._peg_shapes:
                sign, other = -1.0, first
            else:
                continue
            if other not in self._gripper_shapes:
                yield sign * np.asarray(contact.force), np.asarray(contact.point)


def coulomb_friction_solver() -> dart.constraint.NsgsFrictionSolver:
    """DART's non-smooth Gauss-Seidel contact solve with the exact Coulomb law (one per world:
    it keeps statistics)."""
    solver = dart.constraint.NsgsFrictionSolver()
    options = solver.getOptions()
    options.law = dart.constraint.NsgsFrictionSolver.Law.Coulomb
    options.tolerance = NSGS_TOLERANCE
    options.maxSweeps = NSGS_SWEEPS
    solver.setOptions(options)
    return solver


def shape_key(collision_object: dart.collision.CollisionObject) -> tuple[str, str]:
    """(skeleton name, shape node name) of a collision object's shape."""
    frame = collision_object.getShapeFrame()
    node = frame.asShapeNode()
    if node is None:
        return ("", frame.getName())
    return (node.getSkeleton().getName(), node.getName())


def shape_nodes(body: dart.dynamics.BodyNode) -> list[dart.dynamics.ShapeNode]:
    return [body.getShapeNode(index) for index in range(body.getNumShapeNodes())]


def _set_friction(body: dart.dynamics.BodyNode, friction: float) -> None:
    """Every colliding shape of `body` gets the friction coefficient `friction`."""
    for node in shape_nodes(body):
        aspect = node.getDynamicsAspect()
        if aspect is not None:
            aspect.setFrictionCoeff(friction)


# ---------------------------------------------------------------------- model building


def _load_fixed_root(text: str, what: str) -> dart.dynamics.Skeleton:
    """A URDF text as a skeleton with a fixed root, convex-hull collision meshes and no TCP link."""
    with tempfile.TemporaryDirectory(prefix="btmg_dart_") as hull_dir:
        text = _prepare_urdf(text, Path(hull_dir))
        loader = dart.utils.DartLoader()
        options = dart.utils.DartLoader.Options()
        options.mDefaultRootJointType = dart.utils.DartLoaderRootJointType.FIXED
        loader.setOptions(options)
        skeleton = loader.parseSkeletonString(text, "")
    if skeleton is None:
        raise RuntimeError(f"DART could not load {what}'s URDF")
    tcp = skeleton.getBodyNode(TCP_LINK)
    if tcp is not None:
        tcp.remove()
    return skeleton


def load_arm(scene: SceneDescription, layout: ArmLayout) -> dart.dynamics.Skeleton:
    """An arm from the URDF text, fixed root, TCP link removed (served as an offset): with the welded
    peg, or with its parallel gripper (DOFs: the 7 arm joints, then the left and the right finger)."""
    links, joints = (
        ((FLANGE_LINK, PALM_LINK, *FINGER_LINKS), FINGER_JOINTS) if layout.gripper else ((FLANGE_LINK, PEG_LINK), ())
    )
    urdf = urdf_for_arm(scene, layout.index, joint_damping=0.0, flange_cylinders=False)  # the hull (module notes)
    skeleton = _load_fixed_root(urdf, layout.name)
    if skeleton.getNumDofs() != ARM_JOINTS + len(joints):
        raise RuntimeError(
            f"expected {ARM_JOINTS + len(joints)} DOFs of {layout.name}, DART made {skeleton.getNumDofs()}"
        )
    for link in links:
        if skeleton.getBodyNode(link) is None:
            raise RuntimeError(f"the URDF of {layout.name} lacks the link {link}")
    for index, name in enumerate(joints):
        if skeleton.getJoint(name).getIndexInSkeleton(0) != ARM_JOINTS + index:
            raise RuntimeError(f"finger joint {name} is not DOF {ARM_JOINTS + index}")
    return skeleton


def configure_arm(arm: dart.dynamics.Skeleton, scene: SceneDescription, layout: ArmLayout) -> None:
    """Fixed base where the layout says; no DART damping (a gripper's is explicit); every limit
    enforced; fingers force-driven; no self-collision; restitution 0 and the friction of the
    module docstring on every surface."""
    placement = dart.math.Isometry3()
    c, s = math.cos(layout.base_yaw), math.sin(layout.base_yaw)
    placement.set_rotation(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]))
    placement.set_translation(np.asarray(layout.base_position, dtype=float))
    arm.getRootJoint().setTransformFromParentBodyNode(placement)
    for index in range(arm.getNumJoints()):
        joint = arm.getJoint(index)
        for dof in range(joint.getNumDofs()):
            joint.setDampingCoefficient(dof, 0.0)
        if joint.getNumDofs() > 0:
            joint.setLimitEnforcement(True)
    friction = {PEG_LINK: scene.peg.friction}
    if layout.gripper:
        # DartLoader made the right finger a MIMIC of the left; the coupling is explicit instead
        for name in FINGER_JOINTS:
            arm.getJoint(name).setActuatorType(dart.dynamics.ActuatorType.FORCE)
        friction = dict.fromkeys((PALM_LINK, *FINGER_LINKS), scene.gripper.friction)
    arm.disableSelfCollisionCheck()
    for index in range(arm.getNumBodyNodes()):
        body = arm.getBodyNode(index)
        for node in shape_nodes(body):
            if node.hasDynamicsAspect():
                aspect = node.getDynamicsAspect()
                aspect.setRestitutionCoeff(0.0)
                aspect.setFrictionCoeff(friction.get(body.getName(), ARM_LINK_FRICTION))


def build_peg(scene: SceneDescription) -> dart.dynamics.Skeleton:
    """The free peg of the dual-arm scene: a solid cylinder, body frame at its centre, z along its axis.

    Its surface carries the gripper's friction (the minimum rule then gives 1.0 against the
    fingers and the environment's 0.3 against table and box).
    """
    peg = scene.peg
    skeleton = dart.dynamics.Skeleton(PEG_NAME)
    joint, body = skeleton.createFreeJointAndBodyNodePair()
    joint.setName(f"{PEG_NAME}_free")
    body.setName(PEG_NAME)
    body.setInertia(dart.dynamics.Inertia(peg.mass, np.zeros(3), np.diag(peg_inertia(scene))))
    node = body.createShapeNode(dart.dynamics.CylinderShape(peg.diameter / 2, peg.length))
    node.setName(PEG_NAME)
    node.createVisualAspect()
    node.createCollisionAspect()
    aspect = node.createDynamicsAspect()
    aspect.setFrictionCoeff(scene.gripper.friction)
    aspect.setRestitutionCoeff(0.0)
    return skeleton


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


def build_box(
    scene: SceneDescription, position: np.ndarray, name: str = "box", with_ring: bool = True
) -> dart.dynamics.Skeleton:
    """The hole box: floor, frame and (`with_ring`) the ring of the hole, as one welded body."""
    parts = scene.box.primitives()
    if not with_ring:
        parts = parts[: len(parts) - scene.box.ring_segments]
    return build_boxes(name, parts, position, scene.box.friction)


def build_boxes(name: str, parts: list[BoxPrimitive], position: np.ndarray, friction: float) -> dart.dynamics.Skeleton:
    """A welded body of box primitives (frame `position`), its shapes named `{name}_part_{i}`."""
    skeleton, body = _welded_body(name, position)
    for i, part in enumerate(parts):
        _add_box_shape(body, f"{name}_part_{i}", part.half_size, part.center, part.yaw, friction)
    return skeleton


def build_obstacle(obstacle: Obstacle, position: np.ndarray, friction: float) -> dart.dynamics.Skeleton:
    """A free box centred at `position`, axis-aligned and at rest, with the given surface friction."""
    skeleton = dart.dynamics.Skeleton(obstacle.name)
    joint, body = skeleton.createFreeJointAndBodyNodePair()
    joint.setName(f"{obstacle.name}_free")
    body.setName(obstacle.name)
    hx, hy, hz = obstacle.half_size
    m = obstacle.mass
    moments = np.diag([m * (hy**2 + hz**2) / 3, m * (hx**2 + hz**2) / 3, m * (hx**2 + hy**2) / 3])
    body.setInertia(dart.dynamics.Inertia(m, np.zeros(3), moments))
    _add_box_shape(body, obstacle.name, obstacle.half_size, (0.0, 0.0, 0.0), 0.0, friction)
    positions = np.zeros(6)
    positions[3:] = position
    skeleton.setPositions(positions)
    return skeleton
