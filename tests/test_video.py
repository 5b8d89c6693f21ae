"""Seeing the robot as a user does: `--video` files on every engine, decoded; the viewer without a display.

Real engines and the real renderer (EGL or OSMesa offscreen); a 2 s static-recovery, small
frames and a low frame rate keep the runs short. In 2 s the peg arm makes room and the free arm
goes for the block, so the frames of an episode differ.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from tests.conftest import SCENARIOS_FILE
from tests.test_cli import assert_one_line_error

ROOT = Path(__file__).resolve().parent.parent
DURATION, FPS, WIDTH, HEIGHT = 2.0, 5, 160, 120
FRAMES = round(DURATION * FPS)
SMALL = ("--size", f"{WIDTH}x{HEIGHT}", "--fps", str(FPS))


def btmg(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "btmg_cli", *args],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
        env=env,
    )


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory) -> Path:
    """The bundled scenarios and `short-static`: static-recovery cut to DURATION seconds."""
    path = tmp_path_factory.mktemp("video") / "scenarios.toml"
    path.write_text(
        SCENARIOS_FILE.read_text()
        + f'\n[short-static]\nextends = "static-recovery"\nepisode_duration = {DURATION}\n'
    )
    return path


def run_json(scenarios: Path, *args: str) -> dict:
    result = btmg("run", "short-static", "--scenarios", str(scenarios), "--json", *args)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def assert_episode_video(path: Path) -> None:
    """DURATION x FPS frames (within one) of WIDTHxHEIGHT, in which things move."""
    frames = iio.imread(path, index=None)
    assert abs(len(frames) - FRAMES) <= 1, len(frames)
    assert frames.shape[1:] == (HEIGHT, WIDTH, 3)
    first, middle, last = (frames[i].astype(float) for i in (0, len(frames) // 2, -1))
    for a, b in ((first, middle), (middle, last), (first, last)):
        assert np.abs(a - b).mean() > 1.0  # of 255: the arms moved (and the time in the overlay)


SLOW = pytest.mark.slow  # compare-backends' video below draws all three engines in the default run


@pytest.mark.parametrize("backend", ["mujoco", pytest.param("pybullet", marks=SLOW), pytest.param("dart", marks=SLOW)])
def test_videos_on_every_engine_show_the_episode_and_leave_its_results_unchanged(backend, scenarios, tmp_path):
    """mp4 and gif of the same episodes; their results are those of the episodes run without a video."""
    from btmg_cli.scenarios.catalog import load_catalogued_scenarios
    from btmg_cli.scenarios.episode import EpisodeRunner

    seeds = [2, 3] if backend == "mujoco" else [0]  # two episodes: one file each
    runner = EpisodeRunner(load_catalogued_scenarios(scenarios)["short-static"], backend)
    plain = [json.loads(json.dumps(runner.run(seed).to_json())) for seed in seeds]
    episodes = ("--seed", str(seeds[0]), "--episodes", str(len(seeds)))
    for suffix in ("mp4", "gif"):
        video = ("--video", str(tmp_path / f"v.{suffix}"))
        recorded = run_json(scenarios, "--backend", backend, *episodes, *video, *SMALL)
        assert recorded["episodes"] == plain
    names = ["v-seed2", "v-seed3"] if len(seeds) > 1 else ["v"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{n}.{s}" for n in names for s in ("gif", "mp4"))
    for path in tmp_path.iterdir():
        assert_episode_video(path)


def test_compare_backends_writes_one_side_by_side_video_per_seed(scenarios, tmp_path):
    folder = tmp_path / "videos"
    result = btmg(
        "compare-backends", "short-static", "--episodes", "1", "--video", str(folder),
        "--scenarios", str(scenarios), *SMALL,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert [p.name for p in folder.iterdir()] == ["short-static-seed0.mp4"]
    frames = iio.imread(folder / "short-static-seed0.mp4", index=None)
    assert abs(len(frames) - FRAMES) <= 1
    assert frames.shape[1:] == (HEIGHT, 3 * WIDTH, 3)  # dart, mujoco, pybullet left to right
    panels = np.split(frames[-1].astype(float), 3, axis=1)
    assert all(np.abs(panels[0] - other).mean() < 10.0 for other in panels[1:])  # the same scene, drawn alike


@pytest.mark.parametrize(
    ("args", "fragments"),
    [
        (("--video", "v.avi"), ("--video v.avi", ".mp4 or .gif")),
        (("--video", "no-such-folder/v.mp4"), ("--video no-such-folder/v.mp4", "does not exist")),
        (("--video", "v.mp4", "--size", "161x120"), ("--size 161x120", "even")),
        (("--video", "v.gif", "--size", "large"), ("--size large", "WIDTHxHEIGHT")),
        (("--video", "v.mp4", "--camera", "drone"), ("--camera drone", "front, side, top, close")),
    ],
)
def test_bad_video_options_fail_in_one_line(args, fragments, tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "btmg_cli", "run", "baseline", *args],
        capture_output=True, text=True, timeout=120, cwd=tmp_path,
        env=os.environ | {"PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    assert_one_line_error(result, *fragments)
    assert list(tmp_path.iterdir()) == []


def test_the_viewer_without_a_display_points_at_video():
    headless = {key: value for key, value in os.environ.items() if key not in ("DISPLAY", "WAYLAND_DISPLAY")}
    assert_one_line_error(btmg("run", "baseline", "--viewer", env=headless), "--viewer", "no display", "--video")


def test_compare_backends_video_options_fail_in_one_line(tmp_path):
    folder = str(tmp_path / "videos")
    assert_one_line_error(
        btmg("compare-backends", "baseline", "--video", folder, "--workers", "2"), "--video", "--workers 1"
    )
    assert_one_line_error(btmg("compare-backends", "baseline", "--video", folder, "--size", "99x99"), "even")
    assert not (tmp_path / "videos").exists()


def test_offscreen_gl_keeps_the_users_choice_and_names_what_is_missing():
    from backends.offscreen_gl import OffscreenGLUnavailable, choose_offscreen_gl

    assert choose_offscreen_gl({"MUJOCO_GL": "osmesa"}) == "osmesa"
    with_display = {"DISPLAY": ":0"}
    assert choose_offscreen_gl(with_display) == "glfw" and "MUJOCO_GL" not in with_display
    # PyOpenGL serves one platform per process: one that is neither EGL nor OSMesa leaves none
    with pytest.raises(OffscreenGLUnavailable, match="libEGL .* or libOSMesa"):
        choose_offscreen_gl({"PYOPENGL_PLATFORM": "glx"})
