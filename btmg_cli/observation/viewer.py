"""Watching episodes in MuJoCo's passive viewer, in real time or `speed` times it.

Contract:
- `check_display()` first: ViewerUnavailable (one line, pointing at --video) without a display
  (neither DISPLAY nor WAYLAND_DISPLAY set); `EpisodeViewer(scene_model, camera, speed)` opens
  the window (`backends.scene_renderer.open_passive_viewer`) on the render model there,
  its free camera where the named camera looks from, or raises ViewerUnavailable when it cannot.
- On the MuJoCo backend the viewer follows an episode live: `live(runner)` is an `after_period`
  hook that poses the render model from the engine (60 times per simulated second) and waits
  for the wall clock. On any other engine the episode runs first with a `FrameRecorder` and
  `replay(recording)` shows its poses at the same pace, through the same render model.
- The viewer only reads the robot: an episode's result is the same watched or not.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from backends.offscreen_gl import has_display
from btmg_cli.observation.pace import Pace

if TYPE_CHECKING:
    from backends.cameras import Camera, WorkCamera
    from backends.robot_interface import RobotBackend
    from backends.scene_renderer import SceneModel, ScenePoses
    from btmg_cli.observation.video import Recording
    from btmg_cli.scenarios.episode import EpisodeRunner

VIEWER_FPS = 60.0  # poses shown per simulated second
OPEN_TIMEOUT = 20.0  # s to wait for the window


class ViewerUnavailable(RuntimeError):
    """The viewer cannot open here; the message says why and what to do instead."""


def check_display() -> None:
    if not has_display():
        raise ViewerUnavailable(
            "--viewer: no display (DISPLAY and WAYLAND_DISPLAY are unset); record a video instead with --video out.mp4"
        )


class EpisodeViewer:
    def __init__(self, scene_model: SceneModel, named: Camera | WorkCamera, speed: float) -> None:
        check_display()
        self.scene_model, self.speed = scene_model, speed
        self.handle = _open(scene_model)
        camera = named.for_scene(scene_model.scene)  # a framed camera frames this scene
        cam = self.handle.cam  # the free camera, looking from where `camera` does
        offset = np.subtract(camera.target, camera.position)
        cam.lookat[:] = camera.target
        cam.distance = float(np.linalg.norm(offset))
        cam.azimuth = math.degrees(math.atan2(offset[1], offset[0]))
        cam.elevation = math.degrees(math.asin(offset[2] / cam.distance))
        self.handle.sync()

    @property
    def is_open(self) -> bool:
        return self.handle.is_running()

    def live(self, runner: EpisodeRunner) -> Any:
        """An `after_period` hook showing the engine's poses as the episode runs."""
        from backends.scene_renderer import read_poses

        pace = Pace(self.speed)
        next_time = [0.0]

        def show(robot: RobotBackend) -> None:
            t = robot.time
            if t < next_time[0] or not self.is_open:
                return
            next_time[0] = t + 1.0 / VIEWER_FPS
            self.show(read_poses(robot))
            pace.wait(t)

        return show

    def replay(self, recording: Recording) -> None:
        pace = Pace(self.speed)
        for frame in recording.frames:
            if not self.is_open:
                return
            self.show(frame.poses)
            pace.wait(frame.time)

    def wait_closed(self) -> None:
        while self.is_open:
            time.sleep(0.1)

    def show(self, poses: ScenePoses) -> None:
        with self.handle.lock():
            self.scene_model.show(poses)
        self.handle.sync()


def _open(scene_model: SceneModel) -> Any:
    """The passive viewer's handle; ViewerUnavailable (one line) if the window cannot open."""
    from backends.scene_renderer import WindowUnavailable, open_passive_viewer

    try:
        return open_passive_viewer(scene_model, OPEN_TIMEOUT)
    except WindowUnavailable as error:
        raise ViewerUnavailable(f"--viewer: {error}; record a video with --video") from None
