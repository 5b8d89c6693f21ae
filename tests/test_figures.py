"""Figures fit for a paper (issue 32): what a reader must be able to see is drawn so it can be seen.

The Pareto figure's hand-set point stays visible when it is on a front and is the picked best, and
no "n/m" label covers a marker; the trace figure's node lanes, clipped ranges and notes; the tree
SVG's XML values and page width.
"""

from __future__ import annotations

import random

import matplotlib.pyplot as plt
import pytest

from btmg_cli.observation.pareto_plot import pareto_figure
from skills.peg_insertion_task import PegInsertionTask

OBJECTIVES = PegInsertionTask.objectives


def learning_records(seed: int = 3) -> tuple[list[dict], dict]:
    """Records and a pareto.json shaped like a learning run's, the hand-set parameters (the first
    proposal of each repetition) on every repetition's front and the picked best."""
    rng = random.Random(seed)
    cost, reward = OBJECTIVES.cost, OBJECTIVES.reward
    records = []
    for repetition in range(3):
        for index in range(40):
            hand = index == 0
            x = 683.0 if hand else rng.uniform(300, 1800)
            y = 6900.0 if hand else 7500 - 2.5e6 / (x + 200) + rng.gauss(0, 300)
            records.append({"repetition": repetition, "successful": hand or rng.random() < 0.7,
                            "proposed_by": "hand-set" if hand else "bo", cost: x, reward: y})  # fmt: skip
    policies = []
    for repetition in range(3):
        mine = [r for r in records if r["repetition"] == repetition and r["successful"]]
        for r in mine:
            dominated = any(o is not r and o[cost] <= r[cost] and o[reward] >= r[reward] for o in mine)
            held = {"successes": rng.randint(1, 5), "evaluations": 5} if not dominated else None
            policies.append({"repetition": repetition, "on_front": not dominated, cost: r[cost], reward: r[reward],
                             "held_out": held})  # fmt: skip
    best = max((i for i, p in enumerate(policies) if p["on_front"]), key=lambda i: policies[i][reward])
    return records, {"policies": policies, "best": best}


@pytest.fixture
def pareto():
    records, pareto = learning_records()
    figure = pareto_figure(records, pareto, OBJECTIVES, "test")
    figure.canvas.draw()
    yield figure, records, pareto
    plt.close(figure)


def test_the_hand_set_point_is_drawn_above_every_marker_even_the_best_on_the_front(pareto):
    figure, records, data = pareto
    axes = figure.axes[0]
    hand = next(r for r in records if r["proposed_by"] == "hand-set")
    best = data["policies"][data["best"]]
    assert (best[OBJECTIVES.cost], best[OBJECTIVES.reward]) == (hand[OBJECTIVES.cost], hand[OBJECTIVES.reward])
    point = (hand[OBJECTIVES.cost], hand[OBJECTIVES.reward])
    under = [c for c in axes.collections if any(tuple(offset) == point for offset in c.get_offsets())]
    labelled = {c.get_label(): c for c in axes.collections}
    hand_set = labelled["hand-set parameters (learning estimate)"]
    assert len(under) >= 3, "the test puts the point on a front, under the star"
    assert all(hand_set.get_zorder() > c.get_zorder() for c in under if c is not hand_set)
    assert tuple(hand_set.get_facecolor()[0][:3]) == (1.0, 1.0, 1.0), "a white centre: not the star's gold"


def test_no_held_out_label_covers_a_marker_or_another_label(pareto):
    figure, records, data = pareto
    axes = figure.axes[0]
    renderer = figure.canvas.get_renderer()
    texts = [t for t in axes.texts if "/" in t.get_text()]
    assert len(texts) == sum(p["held_out"] is not None for p in data["policies"]) > 10
    boxes = [t.get_window_extent(renderer) for t in texts]
    for i, box in enumerate(boxes):
        assert not any(box.overlaps(other) for other in boxes[i + 1 :]), texts[i].get_text()
    centres = [axes.transData.transform((r[OBJECTIVES.cost], r[OBJECTIVES.reward])) for r in records]
    for box, text in zip(boxes, texts, strict=True):
        assert not any(box.contains(x, y) for x, y in centres), f"{text.get_text()} covers a marker's centre"


# --------------------------------------------------------------------------- tree SVG


@pytest.mark.parametrize("name", ["baseline", "static-recovery", "dynamic-recovery-behavior-change"])
def test_the_tree_svg_says_what_the_xml_says_with_units_and_fits_a_page(name):
    import xml.etree.ElementTree as ET

    from btmg_cli.observation.tree_svg import PAGE_WIDTH, tree_to_svg
    from btmg_cli.scenarios.catalog import load_catalogued_scenarios
    from btmg_cli.scenarios.episode import scenario_tree
    from skills.behavior_tree import walk
    from skills.tree_xml import tree_to_xml, xml_element
    from tests.conftest import SCENARIOS_FILE

    scenario = load_catalogued_scenarios(SCENARIOS_FILE)[name]
    root, _ = scenario_tree(scenario, scenario.parameters)
    svg = tree_to_svg(root, name)
    assert svg == tree_to_svg(root, name), "deterministic"
    document = ET.fromstring(svg)
    assert float(document.get("width")) <= PAGE_WIDTH
    texts = ["".join(element.itertext()) for element in document.iter("{http://www.w3.org/2000/svg}text")]
    shown = "\n".join(texts)
    xml = ET.fromstring(tree_to_xml(root, name))
    for element in xml.find("BehaviorTree").iter():  # every node's name, type and attribute text as in the file
        if element.tag == "BehaviorTree":
            continue
        assert any(text.startswith(element.get("name")) for text in texts), element.get("name")
        for attribute, value in element.attrib.items():
            if attribute != "name":
                assert f"{attribute} = {value}" in shown, (element.get("name"), attribute)
    nodes = list(walk(root))
    assert sum(1 for _ in document.iter("{http://www.w3.org/2000/svg}g")) == len(nodes)
    for node in nodes:
        entry, _ = xml_element(node)
        if entry.id != node.name:
            assert f"{node.name} {entry.id}" in texts
    for python in ("'", "True", "False", "(", "success_threshold", "seconds"):
        assert not any(python in text and "(N" not in text for text in texts), python
    assert "tolerance = 0.005 m" in shown and "path_velocity = 0.1 m/s" in shown
    assert "(N/m x3, N m/rad x3)" in shown
    if name == "static-recovery":
        assert "msec = 5000 ms" in shown


# --------------------------------------------------------------------------- trace figure


def synthetic_trace(node_count: int = 12):
    """A trace shaped like a recovery episode's: the peg starts 270 mm above the box top and 90 mm off
    the axis (beyond both panels' limits), `node_count` action nodes run one after another, the
    last two side by side, and it inserts."""
    from btmg_cli.observation.trace import RUNNING_ACTIONS, Trace
    from btmg_cli.scenarios.episode import EpisodeResult
    from skills.task import TraceColumn, TracePanel

    columns = (TraceColumn("time_s", "s", "simulated time"),
               TraceColumn("insertion_depth_m", "m", "peg tip below the box's top face (negative: above it)"),
               TraceColumn("lateral_error_m", "m", "horizontal distance from the peg tip to the hole axis"),
               TraceColumn(RUNNING_ACTIONS, "name", "action nodes RUNNING"))  # fmt: skip
    panels = (TracePanel("insertion_depth_m", "insertion depth", 1000.0, "mm", 0.02, "required depth 20 mm",
                         (-0.03, None)),
              TracePanel("lateral_error_m", "lateral error", 1000.0, "mm", 0.0015, "radial clearance 1.5 mm",
                         (0.0, 0.025)))  # fmt: skip
    names = [f"Step{i:02d}" for i in range(node_count)]
    rows = []
    for k in range(1, 201):
        t = k * 0.1
        stage = min(node_count - 2, int(t / 20 * (node_count - 1)))
        running = "+".join(names[stage:]) if stage == node_count - 2 else names[stage]
        depth = -0.27 + 0.32 * max(0.0, t - 15) / 5
        rows.append([t, depth, 0.09 * max(0.0, 1 - t / 18) + 0.001, running])
    result = EpisodeResult("synthetic", "mujoco", 0, {"force": 8.0}, True, 19.5, [], None, "SUCCESS", 20.0)
    return Trace("synthetic", "mujoco", 0, {"force": 8.0}, 0.1, columns, panels, "inserted", rows, result)


@pytest.fixture
def traced():
    from btmg_cli.observation.trace_plot import trace_figure

    trace = synthetic_trace()
    figure = trace_figure(trace)
    figure.canvas.draw()
    yield figure, trace
    plt.close(figure)


def test_the_trace_figure_hides_no_data_beyond_a_panels_limits(traced):
    """Depth down to -270 mm and lateral error up to 91 mm, beyond the panels' -30 mm and 25 mm:
    each panel's axes together span all its data, and the panel says what is compressed."""
    figure, trace = traced
    titles = [axis.get_title(loc="left") for axis in figure.axes]
    for panel in trace.panels:
        values = [v * panel.display_scale for v in trace.column(panel.column)]
        lines = [axis for axis in figure.axes for line in axis.get_lines() if list(line.get_ydata()) == values]
        assert len(lines) == 2, f"{panel.column}: its limits' panel and one band beyond the break"
        shown = [axis.get_ylim() for axis in lines]
        assert all(any(min(lim) - 1e-9 <= v <= max(lim) + 1e-9 for lim in shown) for v in values), panel.column
        low, high = (None if x is None else x * panel.display_scale for x in panel.limits)
        limit = f"below {low:g} mm" if low is not None and min(values) < low else f"above {high:g} mm"
        assert any(limit in title and "compressed, beyond the break" in title for title in titles), limit
    assert any("negative: above it" in title for title in titles), "what a negative depth is"


def test_the_trace_figure_names_every_node_on_its_own_row_and_no_label_on_the_data(traced):
    figure, trace = traced
    lanes = figure.axes[0]
    names = [label.get_text() for label in lanes.get_yticklabels()]
    assert names == [f"Step{i:02d}" for i in range(12)], "one named row per node, past 10"
    for axis in figure.axes[1:]:
        assert not axis.texts, "no text on a data panel"
        legend = axis.get_legend()
        if legend is not None:  # the reference level is named above the panel, outside its data area
            assert legend.get_window_extent().y0 >= axis.get_window_extent().y1 - 1
    assert not lanes.texts
