"""The engine-neutral description of the peg-in-hole world that every backend builds.

Frames: the world frame has z up and its origin on the table surface, below the peg arm's
base. Lengths are metres, masses kilograms, angles radians. Orientations are unit quaternions
in (w, x, y, z) order, scalar first, everywhere at the backend interface.

A backend turns this description into its engine's model; nothing here knows an engine, so
the same scene (and the same randomized episode) exists on every engine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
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

    def primitives(self) -> list[BoxPrimitive]:
        sx, sy, sz = (s / 2 for s in self.size)
        r_in = self.hole_diameter / 2
        opening = r_in + 0.015  # half side of the square opening in the outer frame
        r_out = opening * math.sqrt(2) + 0.001  # the ring covers the opening's corners
        floor = sz * 2 - self.hole_depth
        wall_h = self.hole_depth / 2
        wall_z = floor + wall_h
        parts = [BoxPrimitive((0.0, 0.0, floor / 2), (sx, sy, floor / 2))]
        # outer frame: two slabs along x, two along y, around a square opening
        slab_y = (sy - opening) / 2
        for sign in (-1.0, 1.0):
            parts.append(BoxPrimitive((0.0, sign * (opening + slab_y), wall_z), (sx, slab_y, wall_h)))
            parts.append(BoxPrimitive((sign * (opening + slab_y), 0.0, wall_z), (slab_y, opening, wall_h)))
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


@dataclass(frozen=True)
class Obstacle:
    """A free box that may lie on the table or on the box (slots used by recovery scenarios)."""

    name: str
    half_size: tuple[float, float, float]
    mass: float
    position: tuple[float, float, float]
    friction: float = 0.3


# Five arm start configurations (rad). Each puts the peg tip about 0.30 m above the top of the
# box at its nominal position, pointing straight down, 0 to 9 cm off the hole axis (solved
# once by damped least-squares IK on the model; tests/test_scene.py checks these properties).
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


@dataclass(frozen=True)
class EpisodeSetup:
    """What the seed decided for one episode: where the box is and how the arm starts."""

    box_offset: tuple[float, float]  # m, from the box's nominal x, y
    start_configuration: int  # index into SceneDescription.start_configurations

    def box_position(self, scene: SceneDescription) -> np.ndarray:
        x, y = scene.box.nominal_position
        return np.array([x + self.box_offset[0], y + self.box_offset[1], 0.0])

    def hole_goal(self, scene: SceneDescription) -> np.ndarray:
        """Where the TCP is when the peg is fully inserted (moves with the box).

        The hole (94 mm) is deeper than the peg (49 mm): fully inserted, the flange is at the top.
        """
        depth = min(scene.box.hole_depth, scene.peg.length)
        return self.box_position(scene) + np.array([0.0, 0.0, scene.box.height - depth])

    def hole_entry(self, scene: SceneDescription) -> np.ndarray:
        """Centre of the hole's opening in the box's top face."""
        return self.box_position(scene) + np.array([0.0, 0.0, scene.box.height])
