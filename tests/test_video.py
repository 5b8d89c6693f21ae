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
# the front camera: the first 2 s are the arms' travel, which the default work camera (framed on
# the box, tested below) mostly leaves out of its frame
SMALL = ("--size", f"{WIDTH}x{HEIGHT}", "--fps", str(FPS), "--camera", "front")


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


# --------------------------------------------------------------------------- framing and overlay


BOX_ROWS = """
import json, sys
from backends.offscreen_gl import choose_offscreen_gl
choose_offscreen_gl()  # before mujoco is imported
import mujoco
import numpy as np
from backends.scene import SCENES, EpisodeSetup
from backends.scene_renderer import SceneModel
found = {}
for name in sys.argv[1:]:
    scene = SCENES[name]()
    shown = SceneModel(scene, (320, 240))
    model, data = shown.model, shown.data
    setup = EpisodeSetup((0.0, 0.0), 0)  # the box at its nominal place, the obstacles on it
    data.mocap_pos[model.body_mocapid[model.body("box").id]] = setup.box_position(scene)
    for obstacle in scene.obstacles:
        address = model.joint(f"{obstacle.name}_free").qposadr[0]
        data.qpos[address : address + 3] = setup.obstacle_position(scene, obstacle)
    mujoco.mj_forward(model, data)
    renderer = mujoco.Renderer(model, 240, 320)
    renderer.enable_segmentation_rendering()
    renderer.update_scene(data, camera="work")
    segmentation = renderer.render()
    renderer.close()
    box_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body("box").id]
    ids, kinds = segmentation[..., 0], segmentation[..., 1]
    rows = np.flatnonzero((np.isin(ids, box_geoms) & (kinds == mujoco.mjtObj.mjOBJ_GEOM)).any(axis=1))
    found[name] = [int(rows.min()), int(rows.max())] if rows.size else None
print(json.dumps(found))
"""
WORK_SCENES = ["single-arm", "light-obstacle", "heavy-obstacle", "dropped-peg"]


def test_the_work_camera_frames_each_scene_with_the_box_a_fifth_of_the_height_or_more():
    """Rendered by the real renderer with MuJoCo's segmentation (in a process of its own, which
    chooses the offscreen OpenGL first): the rows the box's geoms cover are at least a fifth of the
    frame's height; and the whole work region projects into the frame."""
    from backends.cameras import CAMERAS, work_region
    from backends.scene import SCENES

    for name in WORK_SCENES:
        camera = CAMERAS["work"].for_scene(SCENES[name]())
        for corner in work_region(SCENES[name]()):
            x, y = camera.project(corner)
            assert abs(x) <= 4 / 3 and abs(y) <= 1.0, (name, corner)
    result = subprocess.run([sys.executable, "-c", BOX_ROWS, *WORK_SCENES], capture_output=True, text=True,
                            timeout=300, cwd=ROOT)  # fmt: skip
    assert result.returncode == 0, result.stderr
    for name, rows in json.loads(result.stdout).items():
        assert rows is not None, f"{name}: the box is in the frame"
        assert (rows[1] - rows[0] + 1) / 240 >= 0.2, (name, rows)


@pytest.mark.parametrize("size", [(160, 120), (320, 240), (640, 480), (1920, 1080)])
def test_the_overlay_scales_with_the_frame_and_wraps_instead_of_cutting(size):
    from btmg_cli.observation.video import MAX_BAND, MIN_FONT, overlay_layout

    width, height = size
    lines = ["mujoco   t = 12.30 s", "running: GoToHole, SoftenZ, PushDown, Spiral, UntilInserted",
             "peg contact force: 8.1 N", "inserted at 3.7 s: success"]  # fmt: skip
    font, margin, step, rows = overlay_layout(lines, width, height)
    assert font.size == max(MIN_FONT, round(height / 24)), "a 24th of the height, never below 11 px"
    assert all(font.getlength(text) <= width - 2 * margin for _, text in rows)
    assert step * len(rows) + 2 * margin <= max(height * MAX_BAND, step + 2 * margin)
    shown = " ".join(text.strip() for _, text in rows)
    if width >= 320:  # every word of every line is there, wrapped, not cut
        assert [index for index, _ in rows] == sorted(index for index, _ in rows)
        assert shown.split() == " ".join(lines).split()
