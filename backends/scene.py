"""The engine-neutral description of the peg-in-hole world that every backend builds.

Frames: the world frame has z up and its origin on the table surface, below the peg arm's
base. Lengths are metres, masses kilograms, angles radians. Orientations are unit quaternions
in (w, x, y, z) order, scalar first, everywhere at the backend interface.

A backend turns this description into its engine's model; nothing here knows an engine, so
the same scene (and the same randomized episode) exists on every engine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np


def kuka_iiwa_urdf() -> Path:
    """The arm every engine can load: pybullet_data's kuka_iiwa/model.urdf.

    Its link lengths are those of the LBR iiwa 14 R820 (0.36 m to the shoulder, 0.42 m to the
    elbow), not of the iiwa 7 R800 of the paper; the seven-joint structure is the same.
    """
    import pybullet_data  # data files only; no engine is started

    return Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "model.urdf"


@dataclass(frozen=True)
class BoxPrimitive:
    """A solid box: centre and half sizes in the frame of the object it belongs to."""

    center: tuple[float, float, float]
    half_size: tuple[float, float, float]
    yaw: float = 0.0  # rad, about the object's z axis


# m: the square opening in the box's outer frame is this much wider than the hole on each side,
# and the ring of segments reaches this far past the opening's corners
FRAME_MARGIN = 0.015
RING_OVERLAP = 0.001


@dataclass(frozen=True)
class HoleBox:
    """A box with a round vertical hole through its top, built from box primitives.

    The hole is the regular polygon left by `ring_segments` boxes whose inner faces lie at
    `hole_diameter / 2` from the axis (so its inscribed diameter is exactly the hole diameter).
    A bottom plate closes the hole `hole_depth` below the top. Origin: centre of the bottom face.
    """

    size: tuple[float, float, float] = (0.150, 0.150, 0.100)
    hole_diameter: float = 0.050
    hole_depth: float = 0.094
    ring_segments: int = 16
    nominal_position: tuple[float, float] = (0.55, 0.0)  # x, y of the origin on the table
    friction: float = 0.3

    @property
    def height(self) -> float:
        return self.size[2]

    @property
    def max_hole_diameter(self) -> float:
        """The widest hole whose ring of segments stays inside the box's footprint."""
        half = min(self.size[:2]) / 2
        return 2 * ((half - RING_OVERLAP) / math.sqrt(2) - FRAME_MARGIN)

    @staticmethod
    def side_for_hole(hole_diameter: float) -> float:
        """The narrowest box side (m) that holds a hole of this diameter (see max_hole_diameter)."""
        return 2 * ((hole_diameter / 2 + FRAME_MARGIN) * math.sqrt(2) + RING_OVERLAP)

    def primitives(self) -> list[BoxPrimitive]:
        sx, sy, sz = (s / 2 for s in self.size)
        r_in = self.hole_diameter / 2
        opening = r_in + FRAME_MARGIN  # half side of the square opening in the outer frame
        r_out = opening * math.sqrt(2) + RING_OVERLAP  # the ring covers the opening's corners
        floor = sz * 2 - self.hole_depth
        wall_h = self.hole_depth / 2
        wall_z = floor + wall_h
        parts = [BoxPrimitive((0.0, 0.0, floor / 2), (sx, sy, floor / 2))]
        # outer frame: two slabs along x, two along y, around a square opening
        slab_x, slab_y = (sx - opening) / 2, (sy - opening) / 2
        for sign in (-1.0, 1.0):
            parts.append(BoxPrimitive((0.0, sign * (opening + slab_y), wall_z), (sx, slab_y, wall_h)))
            parts.append(BoxPrimitive((sign * (opening + slab_x), 0.0, wall_z), (slab_x, opening, wall_h)))
        # ring: each segment tangent to the hole, wide enough to close the gaps at r_out
        half_width = r_out * math.tan(math.pi / self.ring_segments)
        half_depth = (r_out - r_in) / 2
        for i in range(self.ring_segments):
            angle = 2 * math.pi * i / self.ring_segments
            radius = r_in + half_depth
            parts.append(
                BoxPrimitive(
                    (radius * math.cos(angle), radius * math.sin(angle), wall_z),
                    (half_depth, half_width, wall_h),
                    yaw=angle,
                )
            )
        return parts


@dataclass(frozen=True)
class Peg:
    """A cylinder held by the peg arm; rigidly attached to the flange in the single-arm scene.

    Its axis is the flange z axis; the tool centre point (TCP) is the centre of its tip face.
    """

    diameter: float = 0.047
    length: float = 0.049
    flange_offset: float = 0.045  # m from the last link's frame to the peg's top face
    mass: float = 0.1
    friction: float = 0.3

    @property
    def tip_offset(self) -> float:
        """Distance from the last link's frame to the TCP along its z axis."""
        return self.flange_offset + self.length


# The peg of the dual-arm scene: the same 47 mm shaft, long enough to be held by the gripper
# and handed over. Held nominally its top is 5 mm below the palm, the fingers cover the upper
# 55 mm and the lower 65 mm stick out (room for the other hand below them in a handover); its
# tip (the peg arm's TCP) is 0.195 m from the last link's frame.
GRIPPED_PEG = Peg(length=0.120, flange_offset=0.075, mass=0.2)


@dataclass(frozen=True)
class Obstacle:
    """A free box on the table or on the box, for the recovery scenarios.

    `position` is the centre of the obstacle: in the world frame, or (with `on_hole`) relative
    to the centre of the hole's opening, so the obstacle follows the randomized box.
    `friction` is its coefficient against the environment; against gripper fingers the pair
    coefficient is the gripper's (see `ParallelGripper.friction`).
    """

    name: str
    half_size: tuple[float, float, float]
    mass: float
    position: tuple[float, float, float]
    friction: float = 0.3
    on_hole: bool = False
    # what the robot is told: False when the mass is drawn per episode (`EpisodeSetup.obstacle_masses`),
    # so `mass` is only what the engine builds before the first episode
    mass_known: bool = True
    # a scripted disturbance: at this simulated time (s) the obstacle is set, at rest and axis-aligned,
    # DROP_GAP above the box's top over the hole (shifted by `drop_offset`, m), and falls; None: never
    drop_at: float | None = None
    drop_offset: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class ParallelGripper:
    """A parallel gripper on the flange: a palm and two prismatic fingers closing symmetrically.

    Hand frame = the last link's frame (z out of the flange). The palm is a box whose bottom
    face is on the flange plane (`mount_offset` along z); the fingers hang below it, closing
    along the hand's y axis. One coordinate per finger, `s` in [0, max_opening / 2], is the
    distance of its inner face from the hand's z axis; the two are coupled (s_left = s_right)
    by each engine's own mechanism (equality, mimic joint or gear constraint).

    Actuation, the same on every engine: closing, each finger pushes towards the axis with the
    commanded force (N, at most `max_force`) until it is blocked; opening, the fingers are
    driven to `max_opening` by a force-limited servo.
    """

    mount_offset: float = 0.045  # m, last link frame to the flange plane (the palm's top face)
    palm_half_size: tuple[float, float, float] = (0.02, 0.06, 0.0125)
    finger_half_size: tuple[float, float, float] = (0.01, 0.005, 0.03)  # hand x, y (thickness), z (length)
    max_opening: float = 0.10  # m between the inner faces
    palm_mass: float = 0.4
    finger_mass: float = 0.05
    finger_damping: float = 20.0  # N s/m per finger joint, viscous (each engine applies it its own way)
    max_force: float = 20.0  # N per finger: 2 x 20 N x friction 1.0 lifts 4 kg, not the 5 kg push obstacle
    friction: float = 1.0  # pair coefficient between a finger and a held object
    # m: torsional friction of a finger's contact, the torque about its normal per newton of
    # normal force. A pad presses a cylinder along a line (up to the finger's 60 mm); uniform
    # pressure on a line of length L resists a turn with friction * N * L / 4. Engines that
    # resolve a line contact to one or two points would let a held peg pivot about the grasp
    # axis when its tip is pushed sideways (2 degrees as it drops into the hole, measured on
    # PyBullet), so each engine is given this coefficient where it has one.
    torsional_friction: float = 0.015

    @property
    def finger_top(self) -> float:
        """z (hand frame) of the fingers' top faces: the palm's bottom face."""
        return self.mount_offset + 2 * self.palm_half_size[2]

    @property
    def finger_tip(self) -> float:
        """z (hand frame) of the fingertips."""
        return self.finger_top + 2 * self.finger_half_size[2]

    @property
    def grasp_center(self) -> float:
        """z (hand frame) of the middle of the fingers: the free arm's TCP."""
        return self.finger_top + self.finger_half_size[2]


# m: horizontal distance from an arm's base at which it holds a tool pointing down (over the box,
# or over something on the table it is to pick from above)
ARM_REACH = (0.4, 0.7)


@dataclass(frozen=True)
class HelperArm:
    """The second iiwa, facing the peg arm across the box; it runs the recoveries.

    Its base is turned by `base_yaw` about z; its TCP is the gripper's grasp centre. It waits out
    of the peg arm's way: the start configuration puts its TCP at `idle_position`, pointing down,
    fingers closing along world y (solved once by damped least-squares IK on the model).
    """

    base_position: tuple[float, float, float] = (1.10, 0.0, 0.0)
    base_yaw: float = math.pi
    idle_position: tuple[float, float, float] = (0.70, -0.30, 0.35)
    start_configuration: tuple[float, ...] = (0.0157, 0.5294, 0.8407, -1.7417, -0.443, 1.0716, -2.1354)

    def moved_to(self, x: float, y: float) -> HelperArm:
        """The same arm with its base at (x, y) on the table: its idle TCP moves with it (same joints)."""
        bx, by, bz = self.base_position
        ix, iy, iz = self.idle_position
        return replace(self, base_position=(x, y, bz), idle_position=(ix + x - bx, iy + y - by, iz))


# Five arm start configurations (rad). Each puts the peg tip about 0.30 m above the top of the
# box at its nominal position, pointing straight down, 0 to 9 cm off the hole axis (solved
# once by damped least-squares IK on the model; tests/test_scene.py checks these properties):
# the last link's frame is START_LINK_HEIGHT above the table, so a TCP offset d starts at
# START_LINK_HEIGHT - d, whatever the peg and the box.
START_LINK_HEIGHT = 0.494  # m
START_CONFIGURATIONS: tuple[tuple[float, ...], ...] = (
    (0.0, 0.4546, 0.0, -1.5341, 0.0, 1.1529, 0.0),
    (0.2346, 0.5583, -0.2778, -1.3948, 0.1559, 1.2099, 0.1234),
    (-0.2443, 0.3722, 0.4004, -1.687, -0.1586, 1.1145, -0.1943),
    (0.26, 0.5614, -0.5549, -1.4546, 0.3043, 1.2118, 0.2946),
    (-0.549, 0.3743, 0.5248, -1.7069, -0.2054, 1.1154, -0.3414),
)


@dataclass(frozen=True)
class SceneDescription:
    """Everything a backend needs to build the world, in SI units and the world frame."""

    robot_urdf: Path = field(default_factory=kuka_iiwa_urdf)
    robot_base: tuple[float, float, float] = (0.0, 0.0, 0.0)
    table_half_size: tuple[float, float, float] = (0.8, 0.8, 0.02)  # top face at z = 0
    table_friction: float = 0.3
    box: HoleBox = field(default_factory=HoleBox)
    peg: Peg = field(default_factory=Peg)
    start_configurations: tuple[tuple[float, ...], ...] = START_CONFIGURATIONS
    obstacles: tuple[Obstacle, ...] = ()
    gravity: float = 9.81
    # dual-arm scene: the peg arm has a gripper holding a free peg, and a helper arm is added
    gripper: ParallelGripper | None = None
    helper: HelperArm | None = None
    # where the peg starts standing upright on the table (x, y), dropped; None: in the peg arm's hand
    peg_on_table: tuple[float, float] | None = None

    @property
    def arm_names(self) -> tuple[str, ...]:
        return ("peg_arm", "helper_arm") if self.helper is not None else ("peg_arm",)

    @property
    def insertable_length(self) -> float:
        """How deep the peg can go into the hole before the hand (flange or fingers) meets the box."""
        if self.gripper is None:
            return min(self.box.hole_depth, self.peg.length)
        exposed = self.peg.tip_offset - self.gripper.finger_tip
        return min(self.box.hole_depth, exposed - 0.005)

    @property
    def start_tip_height(self) -> float:
        """z (m) of the peg arm's TCP, pointing down, at every start configuration."""
        return START_LINK_HEIGHT - self.tcp_offset(0)

    def tcp_offset(self, arm: int) -> float:
        """Distance (m) from an arm's last link frame to its TCP along the link's z axis."""
        if arm == 0:
            return self.peg.tip_offset
        if self.gripper is None or self.helper is None:
            raise IndexError(f"arm {arm}: this scene has only the peg arm")
        return self.gripper.grasp_center


def dual_arm_scene(
    obstacles: tuple[Obstacle, ...] = (),
    peg_on_table: tuple[float, float] | None = None,
    helper: HelperArm | None = None,
) -> SceneDescription:
    """The recovery scenarios' world: both arms with grippers, the peg held by friction."""
    return SceneDescription(
        table_half_size=(1.6, 1.0, 0.02),  # under both arms' bases
        peg=GRIPPED_PEG,
        obstacles=obstacles,
        gripper=ParallelGripper(),
        helper=helper or HelperArm(),
        peg_on_table=peg_on_table,
    )


@dataclass(frozen=True)
class EpisodeSetup:
    """What the seed decided for one episode: where the box is, how the arm starts, and (each
    optional, one value per obstacle in scene.obstacles' order, None: as the scene declares) the
    obstacles' masses, start poses and friction.

    `obstacle_offsets` (m) are added to each obstacle's declared start x, y (after `on_hole`
    placement); `obstacle_yaws` (rad, about world z) turn it at the start. `obstacle_frictions`
    are each obstacle's friction coefficient against the table for the episode: the pair
    coefficient an obstacle sliding on the table feels, the same on every engine whatever its
    rule for combining two surfaces' coefficients (each backend's docstring says how it gets
    there and what the obstacle's other pairs then are).
    """

    box_offset: tuple[float, float]  # m, from the box's nominal x, y
    start_configuration: int  # index into SceneDescription.start_configurations
    # kg, one per obstacle in scene.obstacles' order, when the episode draws them; None: their declared masses
    obstacle_masses: tuple[float, ...] | None = None
    obstacle_offsets: tuple[tuple[float, float], ...] | None = None  # m, x and y; None: the declared positions
    obstacle_yaws: tuple[float, ...] | None = None  # rad about z; None: axis-aligned
    obstacle_frictions: tuple[float, ...] | None = None  # against the table; None: the declared surfaces

    def __post_init__(self) -> None:
        for name in ("obstacle_masses", "obstacle_offsets", "obstacle_yaws", "obstacle_frictions"):
            values = getattr(self, name)
            if values is not None and not isinstance(values, tuple):
                raise TypeError(f"EpisodeSetup.{name}: expected a tuple or None, got {type(values).__name__}")
        frictions = self.obstacle_frictions
        if frictions is not None and not all(math.isfinite(f) and f > 0.0 for f in frictions):
            raise ValueError(f"EpisodeSetup.obstacle_frictions: expected positive numbers, got {frictions}")

    def check_obstacles(self, scene: SceneDescription) -> None:
        """ValueError unless every per-obstacle value given has one entry per obstacle of `scene`."""
        count = len(scene.obstacles)
        for name in ("obstacle_masses", "obstacle_offsets", "obstacle_yaws", "obstacle_frictions"):
            values = getattr(self, name)
            if values is not None and len(values) != count:
                raise ValueError(f"EpisodeSetup.{name}: {len(values)} values for the scene's {count} obstacles")

    def box_position(self, scene: SceneDescription) -> np.ndarray:
        x, y = scene.box.nominal_position
        return np.array([x + self.box_offset[0], y + self.box_offset[1], 0.0])

    def hole_goal(self, scene: SceneDescription) -> np.ndarray:
        """Where the TCP is when the peg is fully inserted (moves with the box).

        The hole (94 mm) is deeper than the peg (49 mm): fully inserted, the flange is at the top
        (in the dual-arm scene, the fingertips are 5 mm above it).
        """
        depth = scene.insertable_length
        return self.box_position(scene) + np.array([0.0, 0.0, scene.box.height - depth])

    def hole_entry(self, scene: SceneDescription) -> np.ndarray:
        """Centre of the hole's opening in the box's top face."""
        return self.box_position(scene) + np.array([0.0, 0.0, scene.box.height])

    def obstacle_mass(self, scene: SceneDescription, index: int) -> float:
        """The mass (kg) obstacle `index` has in this episode."""
        return scene.obstacles[index].mass if self.obstacle_masses is None else self.obstacle_masses[index]

    def drop_position(self, scene: SceneDescription, box_position: np.ndarray, obstacle: Obstacle) -> np.ndarray:
        """Where a dropped obstacle's centre is set when it falls: over the hole of the box at `box_position`."""
        x, y = obstacle.drop_offset
        above = scene.box.height + obstacle.half_size[2] + DROP_GAP
        return np.asarray(box_position, dtype=float) + np.array([x, y, above])

    def obstacle_position(self, scene: SceneDescription, obstacle: Obstacle) -> np.ndarray:
        """World position of an obstacle's centre at the start of the episode."""
        position = np.asarray(obstacle.position, dtype=float)
        if obstacle.on_hole:
            position = self.hole_entry(scene) + position
        if self.obstacle_offsets is not None:
            dx, dy = self.obstacle_offsets[scene.obstacles.index(obstacle)]
            position = position + np.array([dx, dy, 0.0])
        return position

    def obstacle_yaw(self, scene: SceneDescription, obstacle: Obstacle) -> float:
        """The obstacle's start yaw (rad about z) in this episode: 0, axis-aligned, unless drawn."""
        return 0.0 if self.obstacle_yaws is None else float(self.obstacle_yaws[scene.obstacles.index(obstacle)])


DROP_GAP = 0.01  # m between a dropped obstacle and the box's top when it is let fall

# Obstacles of the recovery scenarios, lying centred on the hole. The light one (70 x 70 x 40 mm,
# 0.3 kg) covers the 50 mm hole and is lifted easily; the heavy one (80 x 80 x 50 mm, 5 kg weighs
# 49 N) cannot be lifted by the gripper (2 fingers x 20 N x friction 1.0 = 40 N) and slides on the
# box top once pushed with more than its friction, 0.3 x 49 N = 15 N.
LIGHT_OBSTACLE = Obstacle("light_block", (0.035, 0.035, 0.02), 0.3, (0.0, 0.0, 0.02), on_hole=True)
HEAVY_OBSTACLE = Obstacle("heavy_block", (0.04, 0.04, 0.025), 5.0, (0.0, 0.0, 0.025), on_hole=True)
# where the dropped peg stands on the table: on the free arm's side, out of the peg arm's reach
# for a grasp from above (checked by IK on the model), within the free arm's
DROPPED_PEG_POSITION = (0.78, -0.35)


def single_arm_scene() -> SceneDescription:
    return SceneDescription()


SCENES = {
    "single-arm": single_arm_scene,  # the peg welded to the flange, no second arm (issues 2-4)
    "dual-arm": dual_arm_scene,  # both arms with grippers, the peg held by friction, hole free
    "light-obstacle": lambda: dual_arm_scene(obstacles=(LIGHT_OBSTACLE,)),
    "heavy-obstacle": lambda: dual_arm_scene(obstacles=(HEAVY_OBSTACLE,)),
    "dropped-peg": lambda: dual_arm_scene(peg_on_table=DROPPED_PEG_POSITION),
}


# the hole's ring for the peg, the square cover (`hole_cover`) for everything else, on every engine;
# False builds the scene's box as one body, for comparisons
HOLE_COVER = True


def hole_cover(frame: list[BoxPrimitive], radius: float) -> list[BoxPrimitive]:
    """Four boxes filling the outer frame's square opening down to a square of half side `radius`.

    The square circumscribes the hole, so the cover lies inside the ring's material: whatever
    rests on the box top around the hole rests on it at the same height as on the ring, on 4
    large faces instead of 16 narrow ones. Engines let only the peg meet the ring, and
    everything else the cover.
    """
    top = max(part.center[2] + part.half_size[2] for part in frame)
    bottom = min(part.center[2] - part.half_size[2] for part in frame)
    opening = min(
        abs(q.center[0]) - q.half_size[0] if q.center[0] else abs(q.center[1]) - q.half_size[1] for q in frame
    )
    half_depth, z, half_height = (opening - radius) / 2, (top + bottom) / 2, (top - bottom) / 2
    cover = []
    for sign in (-1.0, 1.0):
        offset = sign * (radius + half_depth)
        cover.append(BoxPrimitive((0.0, offset, z), (opening, half_depth, half_height)))
        cover.append(BoxPrimitive((offset, 0.0, z), (half_depth, radius, half_height)))
    return cover
