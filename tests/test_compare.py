"""The cross-engine summary: which pair of engines disagrees most, per metric."""

from __future__ import annotations

from btmg_cli.observation.engine_comparison import Comparison, EngineSummary
from skills.peg_insertion_task import PegInsertionTask


def summary(backend: str, success_rate: float, force: float, time: float | None) -> EngineSummary:
    metrics = {
        "mean_insertion_depth": 0.04,
        "mean_contact_force": force,
        "max_contact_force": 2 * force,
        "mean_insertion_reward": 5000.0,
        "mean_force_objective": -900.0,
    }
    return EngineSummary(backend, "1.0", 10, success_rate, time, metrics, 15.0)


def test_largest_differences_name_the_pair_that_disagrees_most():
    comparison = Comparison(
        "baseline",
        {},
        list(range(10)),
        [summary("a", 0.9, 5.0, 4.0), summary("b", 0.6, 5.5, None), summary("c", 0.8, 7.0, 6.0)],
        {},
        {},
        PegInsertionTask.comparison_metrics,
    )
    by_metric = {d.metric: d for d in comparison.largest_differences()}
    assert set(by_metric) == set(comparison.metric_labels())
    rate = by_metric["success_rate"]
    assert (rate.first, rate.second) == ("a", "b") and abs(rate.difference - 0.3) < 1e-12
    force = by_metric["mean_contact_force"]
    assert (force.first, force.second) == ("a", "c") and abs(force.difference - 2.0) < 1e-12
    # an engine without any success has no time to success: it is left out of that comparison
    timing = by_metric["median_time_to_success"]
    assert (timing.first, timing.second, timing.difference) == ("a", "c", 2.0)


def test_an_engine_that_cannot_be_imported_is_reported_and_the_others_still_run(monkeypatch, baseline):
    import dataclasses

    import backends
    from btmg_cli.observation.engine_comparison import compare

    monkeypatch.setitem(backends.BACKENDS, "ode", "backends.ode_backend:OdeBackend")  # no such module
    short = dataclasses.replace(baseline, episode_duration=1.0)
    comparison = compare(short, ["ode", "mujoco"], [0, 1])
    assert "ode_backend" in comparison.unavailable["ode"]
    assert [s.backend for s in comparison.summaries] == ["mujoco"]
    assert [r.seed for r in comparison.episodes["mujoco"]] == [0, 1]


def test_two_workers_give_every_engine_the_same_episodes_as_one(baseline):
    import dataclasses

    from btmg_cli.observation.engine_comparison import compare

    short = dataclasses.replace(baseline, episode_duration=2.0)
    one, two = (compare(short, ["mujoco", "pybullet"], [0, 1, 2], workers) for workers in (1, 2))
    for backend in ("mujoco", "pybullet"):
        assert [r.to_json() for r in two.episodes[backend]] == [r.to_json() for r in one.episodes[backend]]
    assert [s.success_rate for s in two.summaries] == [s.success_rate for s in one.summaries]
