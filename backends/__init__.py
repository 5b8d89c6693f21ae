"""Physics engines behind the one robot interface, looked up by name.

Adding an engine is one adapter module plus one entry in BACKENDS. Modules are imported only
when asked for, so a missing engine makes its backend unavailable without breaking the others.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from backends.robot_interface import RobotBackend
from backends.scene import SceneDescription

DEFAULT_BACKEND = "mujoco"

#: name -> "module:Class"
BACKENDS: dict[str, str] = {
    "dart": "backends.dart_backend:DartBackend",
    "mujoco": "backends.mujoco_backend:MujocoBackend",
    "pybullet": "backends.pybullet_backend:PybulletBackend",
}


class BackendUnavailable(Exception):
    """The backend exists but its engine cannot be imported here."""


@dataclass(frozen=True)
class BackendInfo:
    name: str
    available: bool
    version: str  # engine version, or the reason it is unavailable


def backend_class(name: str) -> type[RobotBackend]:
    if name not in BACKENDS:
        raise KeyError(f"unknown backend {name!r}; expected one of {', '.join(BACKENDS)}")
    module_name, class_name = BACKENDS[name].split(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise BackendUnavailable(f"backend {name!r} is unavailable: {error}") from error
    return getattr(module, class_name)


def make_backend(name: str, scene: SceneDescription, physics_dt: float) -> RobotBackend:
    return backend_class(name)(scene, physics_dt)


def backend_info(name: str) -> BackendInfo:
    try:
        return BackendInfo(name, True, backend_class(name).engine_version())
    except BackendUnavailable as error:
        return BackendInfo(name, False, str(error))
