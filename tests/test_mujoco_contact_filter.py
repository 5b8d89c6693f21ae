"""MuJoCo's contact filter (backends/mujoco_contact_filter.py): it drops only pairs that cannot
touch, keeps MuJoCo's own bitmask rule, and leaves every contact, so every episode, as it was."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from backends import mujoco_contact_filter
from backends.scene import single_arm_scene

pytestmark = pytest.mark.skipif(mujoco_contact_filter.compiled_filter() is None, reason="fields not found")


def rejects(model: mujoco.MjModel, data: mujoco.MjData, geom1: int, geom2: int) -> bool:
    return bool(mujoco_contact_filter.compiled_filter().ctypes(model._address, data._address, geom1, geom2))


@pytest.fixture
def without_filter():
    """Runs the test with MuJoCo's own filter, and puts this one back after it."""
    mujoco.set_mjcb_contactfilter(None)
    yield
    mujoco.set_mjcb_contactfilter(None)
    assert mujoco_contact_filter.install()


def cylinder_and_box(margin: float) -> tuple[mujoco.MjModel, mujoco.MjData]:
    xml = f"""<mujoco><worldbody>
      <geom name="box" type="box" size="0.03 0.01 0.05" pos="0.01 -0.02 0.3" euler="0.3 -0.2 0.7" margin="{margin}"/>
      <body name="peg"><freejoint/><geom name="peg" type="cylinder" size="0.0235 0.06"/></body>
    </worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    return model, mujoco.MjData(model)


@pytest.mark.parametrize("cylinder_first", [True, False])
@pytest.mark.parametrize("margin, override", [(0.0, False), (0.004, False), (0.004, True)])
def test_a_cylinder_box_pair_is_dropped_only_when_the_two_are_farther_apart_than_the_margin(
    margin, override, cylinder_first
):
    model, data = cylinder_and_box(0.0 if override else margin)
    if override:  # MuJoCo's margin override: every pair gets o_margin
        model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_OVERRIDE
        model.opt.o_margin = margin
    box, peg = model.geom("box").id, model.geom("peg").id
    # MuJoCo's midphase passes a pair in geom order: the box first when its geom comes first
    first, second = (peg, box) if cylinder_first else (box, peg)
    rng = np.random.default_rng(7)
    dropped = separated = 0
    for _ in range(3000):
        data.qpos[:3] = model.geom_pos[box] + rng.uniform(-0.11, 0.11, 3)
        quaternion = rng.normal(size=4)
        data.qpos[3:] = quaternion / np.linalg.norm(quaternion)
        mujoco.mj_kinematics(model, data)
        distance = mujoco.mj_geomDistance(model, data, peg, box, 1.0, None)
        if rejects(model, data, first, second):
            assert distance > margin, (distance, data.qpos.tolist())
            dropped += 1
        separated += distance > margin + 1e-3
    assert dropped > 0.6 * separated  # it drops most pairs that are apart, not only far ones


def test_it_keeps_mujocos_contype_conaffinity_rule():
    bits = [(1, 1), (1, 2), (2, 1), (4, 0), (0, 4), (3, 6)]
    geoms = "".join(
        f'<body pos="{i} 0 0"><freejoint/><geom type="box" size="1 1 1" contype="{t}" conaffinity="{a}"/></body>'
        for i, (t, a) in enumerate(bits)
    )
    model = mujoco.MjModel.from_xml_string(f"<mujoco><worldbody>{geoms}</worldbody></mujoco>")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for i, (type1, affinity1) in enumerate(bits):
        for j, (type2, affinity2) in enumerate(bits):
            mujoco_rejects = not (type1 & affinity2) and not (type2 & affinity1)
            assert rejects(model, data, i, j) == mujoco_rejects, (bits[i], bits[j])


def hole_with_peg(offset: float) -> tuple[mujoco.MjModel, mujoco.MjData, list[int]]:
    """The single-arm scene's box and a peg standing in its hole, its tip 20 mm below the box
    top and its axis `offset` (m) from the hole's along +x; the ring's geom ids."""
    scene = single_arm_scene()
    parts = scene.box.primitives()
    ring_start = len(parts) - scene.box.ring_segments
    boxes = "".join(
        f'<geom type="box" pos="{p.center[0]} {p.center[1]} {p.center[2]}" size="{p.half_size[0]} {p.half_size[1]} '
        f'{p.half_size[2]}" euler="0 0 {p.yaw}"/>'
        for p in parts
    )
    half = scene.peg.length / 2
    z = scene.box.height - 0.020 + half
    xml = f"""<mujoco><compiler angle="radian"/><worldbody>{boxes}
      <body pos="{offset} 0 {z}"><freejoint/><geom type="cylinder" size="{scene.peg.diameter / 2} {half}"/></body>
    </worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return model, data, list(range(ring_start, len(parts)))


def test_a_peg_centred_in_the_hole_meets_no_ring_segment_and_one_at_the_wall_meets_the_wall(without_filter):
    model, data, ring = hole_with_peg(0.0)
    peg = model.ngeom - 1
    assert all(rejects(model, data, peg, segment) for segment in ring)

    scene = single_arm_scene()
    clearance = (scene.box.hole_diameter - scene.peg.diameter) / 2
    model, data, ring = hole_with_peg(clearance + 1e-4)  # pressed 0.1 mm into segment 0 (at +x)
    mujoco.mj_collision(model, data)
    touched = {int(g) for g in data.contact.geom[: data.ncon].ravel()} - {peg}
    assert touched and touched <= set(ring)
    kept = {segment for segment in ring if not rejects(model, data, peg, segment)}
    assert touched <= kept
    assert len(kept) < len(ring) // 2  # the far side of the hole is dropped
    assert math.isclose(float(data.contact.dist[0]), -1e-4, abs_tol=2e-5)


def run_with_and_without_the_filter(runner, seed: int):
    """The episode with the filter, then without; each result and the final joint positions."""
    filtered = runner.run(seed)
    state = runner.robot.data.qpos.copy()
    mujoco.set_mjcb_contactfilter(None)
    try:
        unfiltered = runner.run(seed)
    finally:
        assert mujoco_contact_filter.install()
    return filtered, unfiltered, state, runner.robot.data.qpos.copy()


def test_an_episode_is_bit_identical_with_and_without_the_filter(mujoco_runner):
    filtered, unfiltered, state, unfiltered_state = run_with_and_without_the_filter(mujoco_runner, 0)
    assert filtered == unfiltered
    assert np.array_equal(state, unfiltered_state)


def test_a_dual_arm_episode_is_bit_identical_with_and_without_the_filter():
    """The free peg's geom comes after the box's: its ring pairs reach the filter box first."""
    from btmg_cli.scenarios.catalog import load_catalogued_scenarios
    from btmg_cli.scenarios.episode import EpisodeRunner
    from tests.conftest import SCENARIOS_FILE

    runner = EpisodeRunner(load_catalogued_scenarios(SCENARIOS_FILE)["static-recovery"], "mujoco")
    model = runner.robot.model
    peg = model.geom("peg").id
    assert peg > max(g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body("box").id)
    filtered, unfiltered, state, unfiltered_state = run_with_and_without_the_filter(runner, 0)
    assert filtered.success and filtered == unfiltered
    assert np.array_equal(state, unfiltered_state)


def test_it_keeps_a_filter_someone_else_installed(without_filter):
    def accept_all(model, data, geom1, geom2):
        return 0

    mujoco.set_mjcb_contactfilter(accept_all)
    assert not mujoco_contact_filter.install()
    assert mujoco.get_mjcb_contactfilter() is accept_all


@pytest.mark.parametrize("error", [LookupError, AttributeError])
def test_where_this_mujocos_fields_are_not_found_mujocos_own_filter_stays(without_filter, monkeypatch, error):
    def not_found() -> None:
        raise error("no such field")

    monkeypatch.setattr(mujoco_contact_filter, "_find_layout", not_found)
    assert mujoco_contact_filter.compiled_filter.__wrapped__() is None
    monkeypatch.setattr(mujoco_contact_filter, "compiled_filter", mujoco_contact_filter.compiled_filter.__wrapped__)
    assert not mujoco_contact_filter.install()
    assert mujoco.get_mjcb_contactfilter() is None
