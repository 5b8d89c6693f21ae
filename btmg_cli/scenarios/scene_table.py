"""A scenario's `[NAME.scene]` table: the preset scene it changes, every value in range and all of
them fitting together (the peg in the hole, the hole in the box, the box on the table within the
peg arm's reach, the peg starting above it, obstacles where they can be, a second arm apart)."""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable, Mapping
from typing import Any

from backends.scene import ARM_REACH, HoleBox, Obstacle, SceneDescription
from btmg_cli.scenarios.checking import Checker, Range, ScenarioError, describe, dotted_key, fmt, names_text
from btmg_cli.scenarios.model import SINGLE_ARM_SCENE

_SCENE_KEYS = (
    "preset",
    "peg_diameter",
    "peg_length",
    "peg_mass",
    "peg_friction",
    "hole_diameter",
    "hole_depth",
    "box_size",
    "box_position",
    "box_friction",
    "table_friction",
    "obstacles",
    "helper_base",
)
_OBSTACLE_KEYS = ("name", "size", "mass", "on", "position", "friction", "drop_at", "drop_offset")
_OBSTACLE_PLACES = ("table", "hole")
_PEG_DIAMETER = Range(0.005, 0.09, unit="m")  # below the gripper's 0.1 m opening
_PEG_LENGTH = Range(0.02, 0.25, unit="m")
_PEG_MASS = Range(0.0, 2.0, low_open=True, unit="kg")  # a 2 kg peg weighs half what the grasp holds
_HOLE_DIAMETER = Range(0.005, 0.3, unit="m")
_HOLE_DEPTH = Range(0.0, 0.3, low_open=True, unit="m")
_BOX_SIZE = Range(0.03, 0.4, unit="m")
_COORDINATE = Range(-2.0, 2.0, unit="m")
_FRICTION = Range(0.0, 2.0, low_open=True)
_OBSTACLE_SIZE = Range(0.01, 0.3, unit="m")
_OBSTACLE_MASS = Range(0.0, 20.0, low_open=True, unit="kg")
_DROP_TIME = Range(0.0, 600.0, low_open=True, unit="s")
_OBSTACLE_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
ARM_SPACING = 0.8  # m between the two arms' bases at least
START_CLEARANCE = 0.05  # m: the peg tip starts at least this far above the box's top


def _shown(value: Any) -> str:
    """A found value after 'got': lists of numbers written out, the rest as `_describe` does."""
    numbers = isinstance(value, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    if numbers and value:
        return "[" + ", ".join(fmt(v) for v in value) + "]"
    return describe(value)


def _vector(check: Checker, value: Any, dotted: str, length: int, rule: Range, what: str) -> tuple[float, ...]:
    """A list of `length` numbers, each checked against `rule` (the error names its index)."""
    if not isinstance(value, list) or len(value) != length:
        raise check.wrong(dotted, f"a list of {length} numbers ({what})", value)
    return tuple(check.number_value(item, f"{dotted}[{index}]", rule) for index, item in enumerate(value))


def _conflict(
    check: Checker, path: tuple[str, ...], given: Mapping[str, Any], *blame: tuple[str, str]
) -> ScenarioError:
    """Scene values that do not fit together: the error names the last of `blame`'s keys the table gives,
    with what that key would have to be."""
    for key, expected in reversed(blame):
        if key in given:
            return check.fail(dotted_key(*path, key), f"expected {expected}, got {_shown(given[key])}")
    key, expected = blame[-1]
    return check.fail(dotted_key(*path, "preset"), f"the preset's {key} does not fit: expected {expected}")


def _scene_preset(
    check: Checker, name: str, table: Mapping[str, Any], scenes: Mapping[str, Callable[[], SceneDescription]]
) -> tuple[str, dict[str, Any]]:
    """The preset `scene` names (as a string, or as the table's `preset`) and the table's changes."""
    value = table.get("scene", SINGLE_ARM_SCENE)
    if isinstance(value, str):
        if value not in scenes:
            raise check.wrong(dotted_key(name, "scene"), f"one of {names_text(scenes)}", value)
        return value, {}
    if not isinstance(value, dict):
        raise check.wrong(dotted_key(name, "scene"), f"a preset name (one of {names_text(scenes)}) or a table", value)
    check.check_keys(value, _SCENE_KEYS, name, "scene")
    preset = value.get("preset", SINGLE_ARM_SCENE)
    if not isinstance(preset, str) or preset not in scenes:  # a list or table is no name (nor hashable)
        raise check.wrong(dotted_key(name, "scene", "preset"), f"one of {names_text(scenes)}", preset)
    return preset, value


def _parse_scene(
    check: Checker,
    name: str,
    table: Mapping[str, Any],
    scenes: Mapping[str, Callable[[], SceneDescription]],
    margin: float,
) -> tuple[str, SceneDescription]:
    """The preset's name and the scene the scenario's episodes build: the preset, changed by the
    [NAME.scene] table, every value in range and all of them fitting together; obstacles clear
    of the box wherever the skill's randomization may move it (up to `margin`, m)."""
    preset, given = _scene_preset(check, name, table, scenes)
    scene = scenes[preset]()
    if not given:
        return preset, scene
    path = (name, "scene")

    def number(key: str, rule: Range, default: float) -> float:
        return check.number(given, key, rule, *path, default=default)

    def vector(key: str, length: int, rule: Range, what: str, default: tuple[float, ...]) -> tuple[float, ...]:
        return _vector(check, given[key], dotted_key(*path, key), length, rule, what) if key in given else default

    box, peg = scene.box, scene.peg
    box = dataclasses.replace(
        box,
        size=vector("box_size", 3, _BOX_SIZE, "x, y, z in m", box.size),
        nominal_position=vector("box_position", 2, _COORDINATE, "x, y in m", box.nominal_position),
        hole_diameter=number("hole_diameter", _HOLE_DIAMETER, box.hole_diameter),
        hole_depth=number("hole_depth", _HOLE_DEPTH, box.hole_depth),
        friction=number("box_friction", _FRICTION, box.friction),
    )
    peg = dataclasses.replace(
        peg,
        diameter=number("peg_diameter", _PEG_DIAMETER, peg.diameter),
        length=number("peg_length", _PEG_LENGTH, peg.length),
        mass=number("peg_mass", _PEG_MASS, peg.mass),
        friction=number("peg_friction", _FRICTION, peg.friction),
    )
    scene = dataclasses.replace(
        scene, box=box, peg=peg, table_friction=number("table_friction", _FRICTION, scene.table_friction)
    )
    _check_peg_and_box(check, path, given, scene)
    if "obstacles" in given:
        obstacles = _parse_obstacles(check, given["obstacles"], dotted_key(*path, "obstacles"), scene, margin)
        scene = dataclasses.replace(scene, obstacles=obstacles)
    if "helper_base" in given:
        scene = _moved_helper(check, dotted_key(*path, "helper_base"), given["helper_base"], scene, preset)
    return preset, scene


def _check_peg_and_box(
    check: Checker, path: tuple[str, ...], given: Mapping[str, Any], scene: SceneDescription
) -> None:
    """The peg fits the hole, the hole the box, the box stands on the table within the peg arm's
    reach, and the peg starts above it."""
    box, peg = scene.box, scene.peg
    if peg.diameter >= box.hole_diameter:
        raise _conflict(
            check, path, given,
            ("peg_diameter", f"a number < {fmt(box.hole_diameter)} m (the hole_diameter: the peg fits the hole)"),
            ("hole_diameter", f"a number > {fmt(peg.diameter)} m (the peg_diameter: the hole is wider than the peg)"),
        )
    if box.hole_diameter > box.max_hole_diameter + 1e-12:
        raise _conflict(
            check, path, given,
            ("hole_diameter", f"a number <= {fmt(box.max_hole_diameter)} m (the widest hole the box's top holds)"),
            ("box_size", f"a box at least {fmt(HoleBox.side_for_hole(box.hole_diameter))} m wide in x and y "
             f"(for the {fmt(box.hole_diameter)} m hole)"),
        )
    if box.hole_depth >= box.height:
        raise _conflict(
            check, path, given,
            ("hole_depth", f"a number < {fmt(box.height)} m (the box's height: the hole needs a bottom)"),
            ("box_size", f"a box higher than the hole_depth ({fmt(box.hole_depth)} m)"),
        )
    if scene.start_tip_height - box.height < START_CLEARANCE - 1e-12:
        clearance = f"the peg tip starts {fmt(START_CLEARANCE)} m above the box's top at least"
        raise _conflict(
            check, path, given,
            ("box_size", f"a box at most {fmt(scene.start_tip_height - START_CLEARANCE)} m high ({clearance})"),
            ("peg_length", f"a number <= {fmt(peg.length - START_CLEARANCE + scene.start_tip_height - box.height)} m "
             f"({clearance})"),
        )
    x, y = box.nominal_position
    low, high = ARM_REACH
    if not low <= math.hypot(x, y) <= high:
        where = f"a position {fmt(low)} to {fmt(high)} m from the peg arm's base at (0, 0) (it reaches the hole)"
        raise _conflict(check, path, given, ("box_position", where))
    table_x, table_y = scene.table_half_size[:2]
    if abs(x) + box.size[0] / 2 > table_x or abs(y) + box.size[1] / 2 > table_y:
        where = f"a box that stands on the table (within x +-{fmt(table_x)} m, y +-{fmt(table_y)} m)"
        raise _conflict(check, path, given, ("box_size", where), ("box_position", where))
    if scene.peg_on_table is not None:
        px, py = scene.peg_on_table
        reach = peg.diameter / 2
        if abs(px - x) < box.size[0] / 2 + reach and abs(py - y) < box.size[1] / 2 + reach:
            where = f"a box clear of where the dropped peg stands ({fmt(px)}, {fmt(py)})"
            raise _conflict(check, path, given, ("box_size", where), ("box_position", where))


def _parse_obstacles(
    check: Checker, value: Any, dotted: str, scene: SceneDescription, margin: float
) -> tuple[Obstacle, ...]:
    """[[NAME.scene.obstacles]]: free boxes resting on the table or on the hole (replacing the preset's)."""
    if not isinstance(value, list):
        raise check.wrong(dotted, "a list of obstacle tables ([[NAME.scene.obstacles]])", value)
    obstacles: list[Obstacle] = []
    for index, item in enumerate(value):
        obstacle = _parse_obstacle(check, item, f"{dotted}[{index}]", scene, margin)
        if any(other.name == obstacle.name for other in obstacles):
            raise check.fail(f"{dotted}[{index}].name", f"expected distinct names, got {obstacle.name} again")
        obstacles.append(obstacle)
    return tuple(obstacles)


def _parse_obstacle(check: Checker, item: Any, dotted: str, scene: SceneDescription, margin: float) -> Obstacle:
    if not isinstance(item, dict):
        raise check.wrong(dotted, "a table of obstacle keys", item)
    check.check_keys_at(item, _OBSTACLE_KEYS, dotted)
    name_expected = "a name of letters, digits and _ (not box or peg)"
    if "name" not in item:
        raise check.missing(f"{dotted}.name", name_expected)
    name = item["name"]
    if not isinstance(name, str) or not _OBSTACLE_NAME.match(name) or name in ("box", "peg"):
        raise check.wrong(f"{dotted}.name", name_expected, name)
    for key in ("size", "mass"):
        if key not in item:
            raise check.missing(f"{dotted}.{key}", "x, y, z in m" if key == "size" else _OBSTACLE_MASS.expectation())
    size = _vector(check, item["size"], f"{dotted}.size", 3, _OBSTACLE_SIZE, "x, y, z in m")
    half = (size[0] / 2, size[1] / 2, size[2] / 2)
    mass = check.number_value(item["mass"], f"{dotted}.mass", _OBSTACLE_MASS)
    friction = check.number_value(item.get("friction", 0.3), f"{dotted}.friction", _FRICTION)
    on = item.get("on", "table")
    if on not in _OBSTACLE_PLACES:
        raise check.wrong(f"{dotted}.on", f"one of {names_text(_OBSTACLE_PLACES)}", on)
    key = f"{dotted}.position"
    box = scene.box
    drop = _parse_drop(check, item, dotted, on, box)
    if on == "hole":  # an offset from the centre of the hole's opening, resting on the box's top
        x, y = _vector(check, item.get("position", [0.0, 0.0]), key, 2, _COORDINATE, "x, y in m from the hole")
        if abs(x) > box.size[0] / 2 or abs(y) > box.size[1] / 2:
            limit = f"(|x| <= {fmt(box.size[0] / 2)} m, |y| <= {fmt(box.size[1] / 2)} m)"
            raise check.fail(key, f"expected an offset over the box top {limit}, got {_shown(item['position'])}")
        return Obstacle(name, half, mass, (x, y, half[2]), friction, on_hole=True)  # (a drop needs "table")
    if "position" not in item:
        raise check.missing(key, 'x, y in m on the table (or on = "hole")')
    x, y = _vector(check, item["position"], key, 2, _COORDINATE, "x, y in m on the table")
    table_x, table_y = scene.table_half_size[:2]
    bx, by = box.nominal_position
    if abs(x) + half[0] > table_x or abs(y) + half[1] > table_y:
        problem = f"on the table (within x +-{fmt(table_x)} m, y +-{fmt(table_y)} m)"
    elif abs(x - bx) < half[0] + box.size[0] / 2 + margin and abs(y - by) < half[1] + box.size[1] / 2 + margin:
        problem = f"clear of the box wherever the randomization puts it (up to {fmt(margin)} m off)"
    else:
        return Obstacle(name, half, mass, (x, y, half[2]), friction, **drop)
    raise check.fail(key, f"expected a position with the obstacle {problem}, got {_shown(item['position'])}")


def _parse_drop(check: Checker, item: Mapping[str, Any], dotted: str, on: str, box: HoleBox) -> dict[str, Any]:
    """`drop_at` (s) and `drop_offset` ([x, y] m from the hole's centre): a scripted fall onto the box."""
    if "drop_at" not in item:
        if "drop_offset" in item:
            raise check.fail(f"{dotted}.drop_offset", "expected drop_at with it (when the obstacle falls)")
        return {}
    if on != "table":
        raise check.fail(f"{dotted}.drop_at", 'expected an obstacle on = "table" (where it waits until it falls)')
    drop_at = check.number_value(item["drop_at"], f"{dotted}.drop_at", _DROP_TIME)
    key = f"{dotted}.drop_offset"
    x, y = _vector(check, item.get("drop_offset", [0.0, 0.0]), key, 2, _COORDINATE, "x, y in m from the hole")
    if abs(x) > box.size[0] / 2 or abs(y) > box.size[1] / 2:
        limit = f"(|x| <= {fmt(box.size[0] / 2)} m, |y| <= {fmt(box.size[1] / 2)} m)"
        raise check.fail(key, f"expected an offset over the box top {limit}, got {_shown(item['drop_offset'])}")
    return {"drop_at": drop_at, "drop_offset": (x, y)}


def _moved_helper(check: Checker, dotted: str, value: Any, scene: SceneDescription, preset: str) -> SceneDescription:
    """helper_base = [x, y]: the free arm stands there (its joints and yaw as the preset's)."""
    if scene.helper is None:
        raise check.fail(dotted, f"the scene has no helper arm (preset {preset}); expected a dual-arm preset")
    x, y = _vector(check, value, dotted, 2, _COORDINATE, "x, y in m")
    bx, by = scene.box.nominal_position
    low, high = ARM_REACH
    table_x, table_y = scene.table_half_size[:2]
    if not low <= math.hypot(x - bx, y - by) <= high:
        problem = f"{fmt(low)} to {fmt(high)} m from the box (where it reaches the hole)"
    elif math.hypot(x, y) < ARM_SPACING:
        problem = f"at least {fmt(ARM_SPACING)} m from the peg arm's base at (0, 0)"
    elif abs(x) > table_x or abs(y) > table_y:
        problem = f"on the table (within x +-{fmt(table_x)} m, y +-{fmt(table_y)} m)"
    else:
        return dataclasses.replace(scene, helper=scene.helper.moved_to(x, y))
    raise check.fail(dotted, f"expected a base {problem}, got {_shown(value)}")


