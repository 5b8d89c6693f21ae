"""What watches episodes while they run: video frame recorders and the viewer, as `after_period` hooks.

Contract: nothing here changes an episode's result; a hook only reads the robot and the tree.
`EpisodeWatch` is one episode's (its video, the viewer live on MuJoCo or replayed after the
episode elsewhere); `write_comparison_videos` puts one seed's engines side by side.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from backends.cameras import CAMERAS
from backends.robot_interface import RobotBackend
from backends.scene import SceneDescription
from btmg_cli.execution.progress import OnProgress
from btmg_cli.files.output_files import inside
from btmg_cli.observation.engine_comparison import Comparison
from btmg_cli.observation.video import FrameRecorder, VideoError, write_video
from btmg_cli.observation.viewer import VIEWER_FPS, EpisodeViewer
from btmg_cli.scenarios.episode import EpisodeResult, EpisodeRunner

if TYPE_CHECKING:  # it imports mujoco, which must wait for choose_offscreen_gl
    from backends.scene_renderer import FrameRenderer


class EpisodeWatch:
    """What watches one episode: its video's frame recorder, and the viewer, live (MuJoCo keeps up
    with real time) or through a recorder whose frames it replays after the episode. Neither changes
    the episode's result."""

    def __init__(
        self, runner: EpisodeRunner, renderer: FrameRenderer | None, watcher: EpisodeViewer | None, fps: int
    ) -> None:
        self.renderer, self.watcher, self.fps = renderer, watcher, fps
        self.recorder = FrameRecorder(runner, fps) if renderer is not None else None
        live = watcher is not None and runner.robot.name == "mujoco"
        self.replay = FrameRecorder(runner, VIEWER_FPS) if watcher is not None and not live else None
        shown = watcher.live(runner) if live and watcher is not None else None
        self.hook = both([hook for hook in (self.recorder, self.replay, shown) if hook is not None])

    def finish(
        self,
        result: EpisodeResult,
        video: Path | None,
        camera: str,
        note: Callable[[str], None],
        on_progress: OnProgress | None = None,
    ) -> list[Path]:
        """Replay the episode in the viewer and write its video, as asked; the files written.
        `on_progress` hears of the video's frames as they are rendered and encoded."""
        if self.replay is not None and self.watcher is not None:
            self.watcher.replay(self.replay.finish(result.time_to_success))
        if self.recorder is None or self.renderer is None or video is None:
            return []
        recording = self.recorder.finish(result.time_to_success)
        if not recording.frames:
            note(f"no video of seed {result.seed}: its episode ended in its first control period")
            return []
        write_video(video, [recording], self.renderer, camera, self.fps, on_progress)
        return [video]


def check_camera(name: str) -> None:
    if name not in CAMERAS:
        raise VideoError(f"--camera {name}: unknown camera; expected one of {', '.join(CAMERAS)}")


def frame_renderer(scene: SceneDescription, width: int, height: int) -> FrameRenderer:
    """The offscreen renderer of `scene`'s videos (OffscreenGLUnavailable, one line, without OpenGL)."""
    from backends.scene_renderer import FrameRenderer, SceneModel

    return FrameRenderer(SceneModel(scene, (width, height)), width, height)


def both(hooks: list[Callable[[RobotBackend], None]]) -> Callable[[RobotBackend], None] | None:
    """One `after_period` hook calling each of `hooks` (None for none)."""
    if len(hooks) <= 1:
        return hooks[0] if hooks else None

    def call(robot: RobotBackend) -> None:
        for hook in hooks:
            hook(robot)

    return call


def write_comparison_videos(
    comparison: Comparison,
    recorders: dict[tuple[str, int], FrameRecorder],
    renderer: FrameRenderer,
    folder: Path,
    camera: str,
    fps: int,
    on_progress: OnProgress | None = None,
) -> list[Path]:
    """One video per seed, the engines left to right in the order they ran, each labelled;
    `on_progress` hears of each video's frames."""
    paths = []
    for i, episode_seed in enumerate(comparison.seeds):
        recordings = [
            recorders[backend, episode_seed].finish(results[i].time_to_success)
            for backend, results in comparison.episodes.items()
        ]
        path = inside(folder, f"{comparison.scenario}-seed{episode_seed}.mp4")
        if any(recording.frames for recording in recordings):  # else every engine's episode ended at once
            write_video(path, recordings, renderer, camera, fps, on_progress)
            paths.append(path)
    return paths
