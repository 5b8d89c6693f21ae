"""Videos of episodes: frames sampled in simulated time, drawn by the one scene renderer, overlaid.

Contract:
- `FrameRecorder(runner, fps)` is an `EpisodeRunner.run(after_period=...)` hook. Frame k holds
  the poses (`backends.scene_renderer.read_poses`) and the overlay's facts (simulated time, the
  running actions, the task's own lines, `Task.overlay_lines`) at the end of the first control
  period at or after k / fps, for k < duration x fps. It only reads the robot and the tree, so
  an episode's result is the same recorded or not.
- `write_video(path, recordings, renderer, camera, fps)` draws every recorded frame with one
  `FrameRenderer` (whichever engine produced the poses), one panel per recording from left to
  right, and writes it: `.mp4` as H.264 in yuv420p (imageio's ffmpeg plugin, which brings its own
  ffmpeg; width and height even) or `.gif` (Pillow; its frames are kept in memory until the end).
- The overlay, the same font on every engine (Pillow's bundled one): its lines are plain strings
  (`overlay_lines`: the engine and the simulated time, the running action nodes
  (`skills.behavior_tree.running_actions`), the task's lines (PegInsertion: the peg's contact
  force); `outcome_line`: from the time of success on, that it succeeded, in the task's words
  (`Objectives.success_verb`), in green). `overlay_layout` scales them with the frame: the font is
  a 24th of its height (11 to 64 px, readable at 320x240), rows wrap at words to its width, and the
  band covers at most `MAX_BAND` of its height.
- `parse_size`, `check_video_path` and `video_paths` check what a user typed (VideoError, one line).
"""

from __future__ import annotations

import math
import os
import re
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from btmg_cli.execution.progress import OnProgress, Step
from btmg_cli.files.output_files import write_with
from skills.behavior_tree import running_actions

if TYPE_CHECKING:  # the renderer imports mujoco: only after backends.offscreen_gl chose its OpenGL
    from backends.robot_interface import RobotBackend
    from backends.scene_renderer import FrameRenderer, ScenePoses
    from btmg_cli.scenarios.episode import EpisodeRunner

FORMATS = (".mp4", ".gif")
MAX_SIDE = 4096  # pixels
MIN_SIDE = 16


class VideoError(ValueError):
    """A video option a user gave that cannot be used; the message names it."""


def parse_size(text: str, suffix: str = ".mp4") -> tuple[int, int]:
    """(width, height) of 'WxH'; an mp4 needs both even (H.264 in yuv420p halves the colour planes)."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    size = (int(match.group(1)), int(match.group(2))) if match else None
    if size is None or not all(MIN_SIDE <= side <= MAX_SIDE for side in size):
        raise VideoError(f"--size {text}: expected WIDTHxHEIGHT in pixels, e.g. 640x480, each {MIN_SIDE} to {MAX_SIDE}")
    if suffix == ".mp4" and any(side % 2 for side in size):
        raise VideoError(f"--size {text}: an mp4 needs an even width and height (H.264 in yuv420p)")
    return size


def check_video_path(path: Path, option: str = "--video") -> str:
    """The format (its suffix) of a video file a user named, checked writable before any work."""
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise VideoError(f"{option} {path}: expected a file name ending in {' or '.join(FORMATS)}")
    if path.is_dir():
        raise VideoError(f"{option} {path}: is a folder; expected a video file name")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise VideoError(f"{option} {path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise VideoError(f"{option} {path}: cannot write there; expected a writable file name")
    return suffix


def video_paths(path: Path, seeds: Sequence[int]) -> list[Path]:
    """One file per episode: `path` itself for one episode, else NAME-seed<S>.SUFFIX beside it."""
    if len(seeds) == 1:
        return [path]
    return [path.with_name(f"{path.stem}-seed{seed}{path.suffix}") for seed in seeds]


@dataclass(frozen=True)
class RecordedFrame:
    time: float  # s, simulated
    poses: ScenePoses
    actions: tuple[str, ...]  # the running action nodes' names
    task_lines: tuple[str, ...]  # what the task says about itself now (`Task.overlay_lines`)


@dataclass
class Recording:
    """One episode's frames on one engine, and when it succeeded (None: it did not)."""

    engine: str
    success_verb: str = "succeeded"  # what a successful episode did (`Objectives.success_verb`)
    frames: list[RecordedFrame] = field(default_factory=list)
    time_to_success: float | None = None


class FrameRecorder:
    """An `after_period` hook keeping one frame per 1 / fps of simulated time (module docstring)."""

    def __init__(self, runner: EpisodeRunner, fps: float) -> None:
        from backends.scene_renderer import read_poses

        self._read_poses = read_poses
        self.runner = runner
        self.fps = fps
        self.frame_count = math.ceil(runner.scenario.episode_duration * fps - 1e-9)
        self._early = runner.timing.controller_dt / 2  # a period's end counts for the frame time it rounds to
        self.recording = Recording(runner.robot.name, runner.task.objectives.success_verb)

    def __call__(self, robot: RobotBackend) -> None:
        frames = self.recording.frames
        t = robot.time
        frame: RecordedFrame | None = None
        # a frame rate above the control rate repeats a period's frame
        while len(frames) < self.frame_count and t >= len(frames) / self.fps - self._early:
            if frame is None:
                tree = self.runner.tree
                actions = tuple(node.name for node in running_actions(tree.root)) if tree is not None else ()
                task_lines = tuple(self.runner.task.overlay_lines(robot))
                frame = RecordedFrame(t, self._read_poses(robot), actions, task_lines)
            frames.append(frame)

    def finish(self, time_to_success: float | None) -> Recording:
        self.recording.time_to_success = time_to_success
        return self.recording


class VideoWriter:
    """One video file, frame by frame (the format from the file's suffix)."""

    def __init__(self, path: Path, fps: float) -> None:
        self.path, self.fps = path, fps
        self._gif_frames: list[Image.Image] = []
        self._mp4 = None
        if path.suffix.lower() == ".mp4":
            import imageio.v2 as imageio

            self._mp4 = imageio.get_writer(
                path, format="FFMPEG", mode="I", fps=fps, codec="libx264", pixelformat="yuv420p",
                macro_block_size=1, quality=8, ffmpeg_log_level="error",
            )  # fmt: skip

    def append(self, frame: np.ndarray) -> None:
        if self._mp4 is not None:
            self._mp4.append_data(frame)
        else:  # 256 colours per frame, chosen per frame
            self._gif_frames.append(Image.fromarray(frame).quantize(colors=256, dither=Image.Dither.NONE))

    def close(self) -> None:
        if self._mp4 is not None:
            self._mp4.close()
            # imageio does not look at ffmpeg's exit status: an encoder that could not write (a full
            # disk) leaves a file without its index, which no player opens
            if not complete_mp4(self.path):
                raise OSError("the video encoder stopped before the file was complete (no space left?)")
            return
        first, *rest = self._gif_frames
        first.save(self.path, save_all=True, append_images=rest, duration=1000.0 / self.fps, loop=0)


def complete_mp4(path: Path) -> bool:
    """Whether the file's top-level MP4 boxes cover it exactly and include the index (`moov`) and
    the media data (`mdat`): what ffmpeg writes last, so a file cut short lacks it."""
    size, position, kinds = path.stat().st_size, 0, set()
    with path.open("rb") as stream:
        while position < size:
            stream.seek(position)
            header = stream.read(8)
            if len(header) < 8:
                return False
            length, kind = struct.unpack(">I4s", header)
            if length == 1:  # a 64-bit length follows
                wide = stream.read(8)
                if len(wide) < 8:
                    return False
                length = struct.unpack(">Q", wide)[0]
            elif length == 0:  # to the end of the file
                length = size - position
            if length < 8 or position + length > size:
                return False
            kinds.add(kind)
            position += length
    return {b"moov", b"mdat"} <= kinds


def write_video(
    path: Path,
    recordings: Sequence[Recording],
    renderer: FrameRenderer,
    camera: str,
    fps: float,
    on_progress: OnProgress | None = None,
) -> int:
    """Every frame of the recordings side by side (a shorter one holds its last frame, one without
    any is black), the file replaced in one step; returns the count. At least one recording must have a frame.
    `on_progress` hears of every frame rendered and encoded (task "video")."""
    count = max(len(recording.frames) for recording in recordings)
    write_with(
        path, lambda temporary: _write_frames(temporary, recordings, renderer, camera, fps, count, on_progress, path)
    )
    return count


def _write_frames(
    path: Path,
    recordings: Sequence[Recording],
    renderer: FrameRenderer,
    camera: str,
    fps: float,
    count: int,
    on_progress: OnProgress | None = None,
    shown_as: Path | None = None,
) -> None:
    writer = VideoWriter(path, fps)
    note = f"rendering and encoding {(shown_as or path).name}"
    try:
        for k in range(count):
            if on_progress is not None:
                on_progress(Step("video", k, count, "frames", note))
            panels = []
            for recording in recordings:
                if not recording.frames:  # that engine's episode ended at once: a black panel
                    panels.append(np.zeros((renderer.height, renderer.width, 3), dtype=np.uint8))
                    continue
                frame = recording.frames[min(k, len(recording.frames) - 1)]
                renderer.scene_model.show(frame.poses)
                panels.append(draw_overlay(renderer.render(camera), recording, frame))
            writer.append(panels[0] if len(panels) == 1 else np.hstack(panels))
        if on_progress is not None:
            on_progress(Step("video", count, count, "frames", note))
    finally:
        writer.close()


@lru_cache(maxsize=8)
def overlay_font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    """Pillow's bundled font at `size` px: the same on every engine and machine."""
    return ImageFont.load_default(size=size)


SUCCESS_GREEN = (120, 230, 120)
TEXT_WHITE = (255, 255, 255)
FONT_PER_HEIGHT = 1 / 24  # the overlay's font size, a fraction of the frame's height...
MIN_FONT, MAX_FONT = 11, 64  # ...within these (px): 11 px stays readable at 320x240
MAX_BAND = 0.45  # of the frame's height: the overlay never covers more (lines past it are left out)


def overlay_lines(recording: Recording, frame: RecordedFrame) -> list[str]:
    """The overlay's facts, one string a line: the loop's, then the task's (`Task.overlay_lines`)."""
    return [
        f"{recording.engine}   t = {frame.time:.2f} s",
        "running: " + (", ".join(frame.actions) or "-"),
        *frame.task_lines,
    ]


def outcome_line(recording: Recording, frame: RecordedFrame) -> str | None:
    """The success line, from the time of success on (drawn in green), else None."""
    success = recording.time_to_success
    if success is not None and frame.time >= success - 1e-9:
        return f"{recording.success_verb} at {success:.1f} s: success"
    return None


def overlay_layout(
    lines: Sequence[str], width: int, height: int
) -> tuple[ImageFont.FreeTypeFont | ImageFont.ImageFont, int, int, list[tuple[int, str]]]:
    """How `lines` are drawn on a width x height frame: (font, margin, line step, [(index of the
    line, text of one row)]), each line wrapped at word boundaries to the frame's width (a word
    wider than the frame is cut with an ellipsis), all scaled with the frame's height."""
    size = min(MAX_FONT, max(MIN_FONT, round(height * FONT_PER_HEIGHT)))
    font = overlay_font(size)
    margin, step = max(2, round(size * 0.4)), round(size * 1.25)
    room = width - 2 * margin
    rows: list[tuple[int, str]] = []
    for index, line in enumerate(lines):
        row = ""
        for word in line.split(" "):
            candidate = f"{row} {word}" if row else word
            if row and font.getlength(candidate) > room:
                rows.append((index, row))
                row = "  " + word  # a continued line is indented
            else:
                row = candidate
        rows.append((index, _fit(row, font, room)))
    fitting = max(1, int((height * MAX_BAND - 2 * margin) // step))
    return font, margin, step, rows[:fitting]


def draw_overlay(image: np.ndarray, recording: Recording, frame: RecordedFrame) -> np.ndarray:
    """The frame with the overlay's lines top left, on a darkened band as wide as the longest row."""
    height, width = image.shape[:2]
    lines = overlay_lines(recording, frame)
    outcome = outcome_line(recording, frame)
    colours = [TEXT_WHITE] * len(lines) + ([SUCCESS_GREEN] if outcome is not None else [])
    font, margin, step, rows = overlay_layout([*lines, *([outcome] if outcome is not None else [])], width, height)
    band_width = min(width, int(max(font.getlength(text) for _, text in rows)) + 2 * margin)
    band_height = min(height, step * len(rows) + 2 * margin)
    shaded = image.copy()
    shaded[:band_height, :band_width] = (shaded[:band_height, :band_width] * 0.4).astype(np.uint8)
    picture = Image.fromarray(shaded)
    draw = ImageDraw.Draw(picture)
    for row, (index, text) in enumerate(rows):
        draw.text((margin, margin + row * step), text, font=font, fill=colours[index])
    return np.asarray(picture)


def _fit(text: str, font: ImageFont.FreeTypeFont | ImageFont.ImageFont, width: int) -> str:
    """`text`, cut with an ellipsis where it would be wider than `width` pixels."""
    if font.getlength(text) <= width:
        return text
    while text and font.getlength(text + "...") > width:
        text = text[:-1]
    return text + "..."
