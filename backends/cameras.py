"""The named cameras every engine's episode is pictured from (videos, the viewer's first view).

Contract: `CAMERAS[name].for_scene(scene)` is the `Camera` (position, target, vertical field of
view) that name gives in that scene; no engine is imported here.

- `work` (the default) is framed per scene on where the work happens (`work_region`): the box,
  the height the peg searches and inserts in above it, the obstacles, the dropped peg and the
  free arm's spot on the table where it puts things down. It looks from the front and above
  (`WORK_AZIMUTH`, `WORK_ELEVATION`) from the distance at which that region just fits a 4:3
  frame with `WORK_MARGIN` to spare, so the box is at least a fifth of the frame's height in every
  bundled scene (tests/test_video.py measures it by projecting the box's corners). The approach
  from 0.3 m above the box starts above the frame: it is travel, not work.
- `front`, `side`, `top` and `close` are fixed in the world frame, framed on the recovery scenes
  (the arms' bases at x = 0 and 1.1 m, the box at x = 0.55 m, the block's place and the dropped
  peg on the free arm's side, y about -0.3 m); the single-arm scene is the left half of `front`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from backends.robot_interface import rotation_to_quaternion
from backends.scene import SceneDescription

WORK_AZIMUTH = math.radians(-100.0)  # the camera seen from the target, about z from +x: in front, a bit left
WORK_ELEVATION = math.radians(28.0)  # above the table's plane
WORK_FOVY = 40.0  # degrees
WORK_ASPECT = 4 / 3  # the frame the region is fitted into (the default 640x480)
WORK_MARGIN = 0.12  # of the frame's half-extent, kept free around the region
SEARCH_HEIGHT = 0.12  # m above the box top: the end of the approach, the spiral and the insertion


@dataclass(frozen=True)
class Camera:
    """A fixed camera looking from `position` at `target` (m, world frame)."""

    position: tuple[float, float, float]
    target: tuple[float, float, float]
    fovy: float  # degrees, vertical field of view
    description: str

    def quaternion(self) -> np.ndarray:
        """The camera frame's orientation: x to the image's right, y up, looking along -z."""
        forward = np.subtract(self.target, self.position)
        forward /= np.linalg.norm(forward)
        up = np.array([0.0, 0.0, 1.0]) if abs(forward[2]) < 0.99 else np.array([0.0, 1.0, 0.0])
        right = np.cross(forward, up)
        right /= np.linalg.norm(right)
        return rotation_to_quaternion(np.column_stack((right, np.cross(right, forward), -forward)))

    def for_scene(self, scene: SceneDescription) -> Camera:
        return self

    def project(self, point: np.ndarray) -> tuple[float, float]:
        """Where `point` (world, m) appears: (x, y) in the frame, -1 to 1 across its height (y up), x
        in the same unit (so a 4:3 frame spans -4/3 to 4/3); points behind the camera are not handled."""
        rotation = quaternion_matrix(self.quaternion())
        local = rotation.T @ (np.asarray(point, dtype=float) - np.asarray(self.position))
        scale = 1.0 / math.tan(math.radians(self.fovy) / 2)
        return local[0] / -local[2] * scale, local[1] / -local[2] * scale


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def work_region(scene: SceneDescription) -> np.ndarray:
    """The corners (8, 3) of the box around the scene's work (module docstring), world frame."""
    bx, by = scene.box.nominal_position
    sx, sy, sz = scene.box.size
    low = [bx - sx / 2, by - sy / 2, 0.0]
    high = [bx + sx / 2, by + sy / 2, sz + SEARCH_HEIGHT]
    points = []
    for obstacle in scene.obstacles:
        hx, hy, hz = obstacle.half_size
        centre = np.array(obstacle.position) + ((bx, by, sz) if obstacle.on_hole else (0.0, 0.0, 0.0))
        points += [centre - (hx, hy, hz), centre + (hx, hy, hz)]
    if scene.peg_on_table is not None:
        x, y = scene.peg_on_table
        points += [(x, y, 0.0), (x, y, scene.peg.length)]
    if scene.helper is not None:  # where it puts things down: below its idle pose, on the table
        x, y, _ = scene.helper.idle_position
        points += [(x, y, 0.0)]
    for point in points:
        low = np.minimum(low, point)
        high = np.maximum(high, point)
    return np.array([[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1]) for z in (low[2], high[2])])


@dataclass(frozen=True)
class WorkCamera:
    """A camera framed per scene on its `work_region` (module docstring)."""

    description: str
    azimuth: float = WORK_AZIMUTH
    elevation: float = WORK_ELEVATION
    fovy: float = WORK_FOVY

    def for_scene(self, scene: SceneDescription) -> Camera:
        corners = work_region(scene)
        target = corners.mean(axis=0)
        direction = np.array([math.cos(self.elevation) * math.cos(self.azimuth),
                              math.cos(self.elevation) * math.sin(self.azimuth), math.sin(self.elevation)])  # fmt: skip
        limit_y, limit_x = 1.0 - WORK_MARGIN, WORK_ASPECT * (1.0 - WORK_MARGIN)

        def camera(distance: float) -> Camera:
            position = target + distance * direction
            return Camera(tuple(position), tuple(target), self.fovy, self.description)

        def fits(distance: float) -> bool:
            seen = [camera(distance).project(corner) for corner in corners]
            return all(abs(x) <= limit_x and abs(y) <= limit_y for x, y in seen)

        near, far = 0.05, 10.0  # m; bisection on the distance at which the region just fits
        for _ in range(50):
            middle = (near + far) / 2
            near, far = (near, middle) if fits(middle) else (middle, far)
        return camera(far)


CAMERAS: dict[str, Camera | WorkCamera] = {
    "work": WorkCamera("framed per scene on the box, the peg's search and what the recoveries handle"),
    "front": Camera((0.55, -1.7, 0.9), (0.55, 0.0, 0.28), 42.0, "both arms, the box and the block, from the front"),
    "side": Camera((-0.6, -1.0, 0.9), (0.5, -0.1, 0.2), 45.0, "from behind the peg arm's left shoulder"),
    "top": Camera((0.58, -0.12, 1.7), (0.58, -0.12, 0.0), 45.0, "straight down on the table"),
    "close": Camera((0.55, 0.34, 0.36), (0.55, 0.0, 0.1), 40.0, "the hole and the peg's tip, from the free side"),
}
DEFAULT_CAMERA = "work"
