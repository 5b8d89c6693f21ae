"""Every engine's episode drawn by one renderer: MuJoCo's, on a model built from the scene.

Contract:
- `ScenePoses` is what an engine produced at one instant, read through the robot interface
  alone (`read_poses`): each arm's joint angles and finger positions, the box's, the obstacles'
  and the free peg's poses. Nothing else of the engine's state reaches a picture.
- `SceneModel(scene)` is the scene's MuJoCo model as `MujocoSceneBuilder` builds it for the
  MuJoCo adapter (the same builders, not a second description), with colours, lights and the
  named cameras added. `show(poses)` writes the poses into its data (joint
  positions, the free bodies' poses, the box's mocap pose) and computes the kinematics only:
  nothing is simulated, so the same poses look the same whichever engine produced them. Its
  cameras are `backends.cameras.CAMERAS`, by name, each framed for its scene.
- `open_passive_viewer(model, timeout)` opens MuJoCo's passive viewer on the model's data, or
  raises WindowUnavailable (one line) when GLFW or the window fails, never hanging.
- `FrameRenderer(model, width, height)` draws the model's data from a named camera into an RGB
  array (height, width, 3) with `mujoco.Renderer`, offscreen. Choose the OpenGL platform
  (`backends.offscreen_gl`) before this module is imported: MuJoCo reads it at import.
"""

from __future__ import annotations

import queue
import threading
import warnings
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from backends.cameras import CAMERAS
from backends.mujoco_backend import ARM_PREFIXES, MujocoSceneBuilder
from backends.offscreen_gl import OffscreenGLUnavailable, choose_offscreen_gl
from backends.robot_interface import ARM_JOINTS, Pose, RobotBackend, quaternion_to_rotation
from backends.scene import SceneDescription


@dataclass(frozen=True)
class ScenePoses:
    """Where everything that moves is at one instant, in the world frame (quaternions w, x, y, z)."""

    arm_joints: tuple[np.ndarray, ...]  # rad, the 7 joints of each arm
    fingers: tuple[tuple[float, float] | None, ...]  # m, (left, right) of each arm's gripper; None: no gripper
    box: Pose  # the centre of its bottom face
    obstacles: tuple[Pose, ...]  # their centres, in scene.obstacles' order
    peg: Pose | None  # the free peg's tip face; None: the peg is welded to the flange


def read_poses(robot: RobotBackend) -> ScenePoses:
    """The poses of `robot`'s scene now (copies), through the robot interface."""
    scene = robot.scene
    arms = range(len(robot.states))
    gripper = scene.gripper is not None
    return ScenePoses(
        arm_joints=tuple(state.q.copy() for state in robot.states),
        fingers=tuple(robot.finger_positions(arm) if gripper else None for arm in arms),
        box=robot.object_pose("box"),
        obstacles=tuple(robot.object_pose(obstacle.name) for obstacle in scene.obstacles),
        peg=robot.object_pose("peg") if gripper else None,
    )


# kuka_iiwa/model.urdf's visual materials per link (MuJoCo's URDF import keeps the uncoloured
# collision meshes only): grey base and flange, blue links, orange joints 3 and 6
GREY, BLUE, ORANGE = (0.25, 0.25, 0.27, 1.0), (0.5, 0.7, 1.0, 1.0), (1.0, 0.42, 0.04, 1.0)
LINK_COLOURS = (GREY, BLUE, BLUE, ORANGE, BLUE, BLUE, ORANGE, GREY)
HAND_COLOUR = (0.15, 0.15, 0.15, 1.0)
OBSTACLE_COLOUR = (0.85, 0.15, 0.15, 1.0)
RING_SINK = 1e-4  # m (see _style)


class SceneModel:
    """The scene's MuJoCo model for drawing: `show(poses)`, then a renderer or a viewer draws `data`."""

    def __init__(self, scene: SceneDescription, offscreen_size: tuple[int, int] = (640, 480)) -> None:
        self.scene = scene
        spec = MujocoSceneBuilder(scene, physics_dt=0.001).scene_spec()
        _style(spec, scene, offscreen_size)
        self.model = m = spec.compile()
        self.data = mujoco.MjData(m)
        self._arm_qpos = []
        self._finger_qpos: list[list[int] | None] = []
        for arm in range(len(scene.arm_names)):
            prefix = ARM_PREFIXES[arm]
            first = m.joint(f"{prefix}lbr_iiwa_joint_1").qposadr[0]
            self._arm_qpos.append(slice(first, first + ARM_JOINTS))
            fingers = [f"{prefix}finger_{side}_joint" for side in ("left", "right")]
            self._finger_qpos.append(
                [int(m.joint(name).qposadr[0]) for name in fingers] if scene.gripper is not None else None
            )
        self._box_mocap = m.body_mocapid[m.body("box").id]
        self._obstacle_qpos = [m.joint(f"{o.name}_free").qposadr[0] for o in scene.obstacles]
        self._peg_qpos = m.joint("peg_free").qposadr[0] if scene.gripper is not None else None

    def show(self, poses: ScenePoses) -> None:
        """Put the model where `poses` says and compute what drawing needs (positions, cameras, lights)."""
        m, d = self.model, self.data
        for qpos, q in zip(self._arm_qpos, poses.arm_joints, strict=True):
            d.qpos[qpos] = q
        for qpos, fingers in zip(self._finger_qpos, poses.fingers, strict=True):
            if qpos is not None and fingers is not None:
                d.qpos[qpos] = fingers
        d.mocap_pos[self._box_mocap] = poses.box.position
        d.mocap_quat[self._box_mocap] = poses.box.quaternion
        for address, pose in zip(self._obstacle_qpos, poses.obstacles, strict=True):
            d.qpos[address : address + 3] = pose.position
            d.qpos[address + 3 : address + 7] = pose.quaternion
        if self._peg_qpos is not None and poses.peg is not None:
            # the peg's body origin is its centre, half its length behind the tip face
            axis = quaternion_to_rotation(tuple(poses.peg.quaternion))[:, 2]
            address = self._peg_qpos
            d.qpos[address : address + 3] = poses.peg.position - axis * (self.scene.peg.length / 2)
            d.qpos[address + 3 : address + 7] = poses.peg.quaternion
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_camlight(m, d)


class FrameRenderer:
    """Draws a SceneModel's data offscreen: `render(camera)` -> RGB uint8 (height, width, 3)."""

    def __init__(self, scene_model: SceneModel, width: int, height: int) -> None:
        platform = choose_offscreen_gl()
        model = scene_model.model
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise ValueError(f"{width}x{height} is larger than the model's offscreen buffer")
        self.scene_model, self.width, self.height = scene_model, width, height
        try:
            self._renderer = mujoco.Renderer(model, height, width)
        except Exception as error:  # the GL platform's own errors (missing library, no device, ...)
            reason = " ".join(str(error).split()) or type(error).__name__
            message = f"MuJoCo's offscreen renderer (MUJOCO_GL={platform}) did not start: {reason}"
            raise OffscreenGLUnavailable(message) from error
        self._cameras = {name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name) for name in CAMERAS}

    def render(self, camera: str) -> np.ndarray:
        self._renderer.update_scene(self.scene_model.data, self._cameras[camera])
        return self._renderer.render()

    def close(self) -> None:
        self._renderer.close()


def _style(spec: mujoco.MjSpec, scene: SceneDescription, offscreen_size: tuple[int, int]) -> None:
    """Colours, sky, floor, lights and cameras: what only a picture needs (no body, joint or contact changes)."""
    spec.compiler.discardvisual = False  # the URDF import's default; it would drop the textures added here
    spec.visual.global_.offwidth, spec.visual.global_.offheight = offscreen_size
    spec.visual.headlight.ambient = (0.3, 0.3, 0.3)
    spec.visual.headlight.diffuse = (0.3, 0.3, 0.3)
    spec.visual.headlight.specular = (0.1, 0.1, 0.1)
    spec.add_texture(
        name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=(0.75, 0.82, 0.9), rgb2=(0.3, 0.35, 0.45), width=256, height=256,
    )  # fmt: skip
    spec.add_texture(
        name="floor", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=(0.82, 0.8, 0.76), rgb2=(0.72, 0.7, 0.66), width=256, height=256,
    )  # fmt: skip
    floor = spec.add_material(name="floor", texrepeat=(8, 8))
    floor.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "floor"
    for body in spec.bodies:
        name = body.name.removeprefix(ARM_PREFIXES[1])
        for geom in body.geoms:
            if name.startswith("lbr_iiwa_link_"):
                geom.rgba = LINK_COLOURS[int(name.rsplit("_", 1)[1])]
            elif name in ("palm", "finger_left", "finger_right"):
                geom.rgba = HAND_COLOUR
    spec.geom("table").material = "floor"
    hole = scene.box
    first_segment = len(hole.primitives()) - hole.ring_segments
    for geom in list(spec.body("box").geoms):
        part = int(geom.name.removeprefix("box_part_"))
        if part >= first_segment + hole.ring_segments:  # the hole's cover, inside the ring's material
            spec.delete(geom)
        elif part >= first_segment:
            # The ring's segments overlap each other and the frame with coplanar top faces, which
            # speckle where they are shaded differently (shadows, in the viewer); sunk by 0.1 or
            # 0.2 mm in turn, none is coplanar with another.
            geom.pos[2] -= RING_SINK * (1 + (part - first_segment) % 2)
    for obstacle in scene.obstacles:
        spec.geom(obstacle.name).rgba = OBSTACLE_COLOUR
    world = spec.worldbody
    directional = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    # No shadows: in software OpenGL (Mesa's llvmpipe, what EGL has without a GPU) they cost 3 to 4
    # times the rest of a 640x480 frame (210 against 54 ms).
    world.add_light(type=directional, dir=(0.3, 0.5, -1.9), diffuse=(0.45, 0.45, 0.45), castshadow=False)
    world.add_light(type=directional, dir=(-1.0, -0.5, -2.0), diffuse=(0.15, 0.15, 0.15), castshadow=False)
    for name, named in CAMERAS.items():
        camera = named.for_scene(scene)
        world.add_camera(name=name, pos=camera.position, quat=camera.quaternion(), fovy=camera.fovy)


class WindowUnavailable(RuntimeError):
    """MuJoCo's viewer window cannot open here; the message says why."""


def open_passive_viewer(scene_model: SceneModel, timeout: float) -> Any:
    """The passive viewer's handle on `scene_model`'s data (picture only, panels hidden)."""
    try:
        import glfw
        import mujoco.viewer
    except (ImportError, RuntimeError) as error:
        raise WindowUnavailable(f"MuJoCo's viewer cannot start ({error})") from error
    with warnings.catch_warnings(record=True) as reported:  # GLFW's errors arrive as warnings
        warnings.simplefilter("always")
        started = glfw.init()
    if not started:
        reason = " ".join(str(w.message) for w in reported) or "no reason given"
        raise WindowUnavailable(f"GLFW could not open the display ({reason})")
    # launch_passive waits forever for a window that failed to open: wait for it here, with a limit
    opened: queue.Queue = queue.Queue(1)

    def launch() -> None:
        try:
            # the picture takes the whole window; Tab and Shift+Tab bring the panels back
            handle = mujoco.viewer.launch_passive(
                scene_model.model, scene_model.data, show_left_ui=False, show_right_ui=False
            )
            opened.put(handle)
        except Exception as error:  # GLFW's or the viewer's own failure
            opened.put(error)

    threading.Thread(target=launch, daemon=True).start()
    try:
        handle = opened.get(timeout=timeout)
    except queue.Empty:
        raise WindowUnavailable(f"the viewer's window did not open within {timeout:.0f} s") from None
    if isinstance(handle, Exception):
        raise WindowUnavailable(f"the viewer did not open ({handle})")
    return handle
