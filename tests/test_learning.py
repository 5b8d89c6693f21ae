"""Learning: the optimizer works with the installed scikit-learn, runs are reproducible, resumable
after SIGKILL and extendable, identical with 1 or 2 workers, the best is raced on held-out episodes
among every successful policy, and results replay with `btmg run --params`."""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from btmg_cli.commands.common import load_scenario
from btmg_cli.execution.executors import Executor, SerialExecutor
from btmg_cli.learning.checkpoint import RunFolder
from btmg_cli.learning.config import SEED_EPISODE, SEED_HELD_OUT, default_initial, episode_seed, fresh_seeds
from btmg_cli.learning.learner import Learner, distinct_first
from btmg_cli.learning.optimizers import (
    ExpectedHypervolumeImprovement,
    Observation,
    ParEgoGaussianProcess,
    RandomSearch,
    hypervolume_improvement,
    reliability_score,
    reliability_threshold,
    scalarize,
    tchebyshev,
)
from btmg_cli.learning.pareto import hypervolume, pareto_mask
from btmg_cli.learning.race import race
from btmg_cli.learning.settings import new_learn_config
from btmg_cli.learning.success_rates import wilson_interval
from btmg_cli.scenarios.catalog import scenario_specs
from skills.peg_insertion import PARAMETERS
from tests.conftest import SCENARIOS_FILE

ROOT = Path(__file__).resolve().parent.parent
TIMING_KEYS = {"optimizer_seconds", "evaluation_seconds"}


def history(count: int) -> list[Observation]:
    rng = np.random.default_rng(0)
    observations = []
    for _ in range(count):
        values = {spec.name: float(rng.uniform(spec.low, spec.high)) for spec in PARAMETERS}
        reward = 4000 + 200 * values["force"] - 5000 * abs(values["radius"] - 0.03)
        inserts = min(5, int(values["force"] / 3))
        observations.append(Observation(values, reward, 60.0 * values["force"], inserts, 5, inserts >= 3))
    return observations


REFERENCE = (0.0, 3600.0)


@pytest.mark.parametrize("proposer_type", [ExpectedHypervolumeImprovement, ParEgoGaussianProcess])
def test_gp_optimizers_propose_inside_the_bounds_reproducibly(proposer_type):
    proposer = proposer_type(PARAMETERS, REFERENCE)
    past = history(12)
    first = proposer.propose(past, seed=3)
    assert first == proposer.propose(past, seed=3)
    assert first != proposer.propose(past, seed=4)
    for spec in PARAMETERS:
        assert spec.low <= first[spec.name] <= spec.high
        assert type(first[spec.name]) is float  # not a numpy scalar: it goes into JSON
    random = RandomSearch(PARAMETERS, REFERENCE)
    assert random.propose(past, seed=3) == random.propose([], seed=3)


def test_hypervolume_improvement_is_what_the_point_adds_to_the_front():
    front = np.array([[6000.0, 1000.0], [5000.0, 500.0]])
    rewards = np.array([6500.0, 5500.0, 4000.0, 7000.0])
    costs = np.array([1200.0, 600.0, 800.0, 100.0])
    before = hypervolume(front[:, 0], front[:, 1], REFERENCE)
    gains = hypervolume_improvement(rewards, costs, front, REFERENCE)
    for reward, cost, gain in zip(rewards, costs, gains, strict=True):
        after = hypervolume([*front[:, 0], reward], [*front[:, 1], cost], REFERENCE)
        assert gain == pytest.approx(after - before)
    assert hypervolume_improvement(np.array([4000.0]), np.array([800.0]), front, REFERENCE)[0] == 0.0  # dominated


def test_doing_nothing_scores_worse_than_any_successful_policy_whatever_the_weights():
    # doing nothing: no force, no cost, no insertion; the others insert at a price
    nothing = Observation({}, 4100.0, 0.0, 0, 5, False)
    inserting = [Observation({}, 5000.0 + 300 * i, 200.0 + 400 * i, 5, 5, True) for i in range(5)]
    for w in np.linspace(0.0, 1.0, 11):
        scores = scalarize([nothing, *inserting], np.array([w, 1.0 - w]), 0.9)
        assert scores[0] > scores[1:].max()
    # without the penalty, a weight on force alone would prefer doing nothing
    plain = tchebyshev(np.array([4100.0, 5000.0]), np.array([0.0, 200.0]), np.array([0.0, 1.0]))
    assert plain[0] < plain[1]


def test_tchebyshev_prefers_points_good_in_the_weighted_objective():
    rewards = np.array([10.0, 5.0, 0.0])
    costs = np.array([10.0, 5.0, 0.0])
    reward_first = tchebyshev(rewards, costs, np.array([1.0, 0.0]))
    cost_first = tchebyshev(rewards, costs, np.array([0.0, 1.0]))
    assert reward_first.argmin() == 0 and cost_first.argmin() == 2


def test_held_out_and_fresh_seeds_are_never_learning_seeds():
    learning = {episode_seed(SEED_EPISODE, seed, r, i, e) for seed in range(3) for r in range(3)
                for i in range(40) for e in range(5)}  # fmt: skip
    held_out = {episode_seed(SEED_HELD_OUT, seed, j) for seed in range(3) for j in range(300)}
    fresh = set(fresh_seeds(0, 1000))
    assert len(learning) == 1800 and len(held_out) == 900 and len(fresh) == 1000
    assert not learning & held_out and not learning & fresh and not held_out & fresh


def test_wilson_interval_matches_the_textbook_values():
    assert wilson_interval(47, 50) == pytest.approx((0.8378, 0.9794), abs=1e-4)
    assert wilson_interval(5, 5) == pytest.approx((0.5655, 1.0), abs=1e-4)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(0, 0) == (0.0, 1.0)


def test_a_policy_at_the_target_rate_scores_between_its_likely_counts():
    threshold = reliability_threshold(0.9, 5)
    four, five = reliability_score(np.array([4.0, 5.0]), np.array([5.0, 5.0]))
    assert four < threshold < five
    assert reliability_threshold(0.5, 5) < reliability_threshold(0.7, 5) < threshold


def test_initial_design_is_at_most_a_quarter_of_the_budget():
    assert [default_initial(n, 10) for n in (2, 12, 40, 100)] == [1, 3, 10, 10]


def test_race_entrants_are_distinct_first_and_near_neighbours_fill_the_slots_left():
    """Distinct policies take the race's slots first, in the order given (most learning successes,
    then least cost); when too few are distinct, the next policies fill the rest instead of the
    held-out budget going to fewer runners."""
    cheap, copy, far, other_copy = (np.array(p) for p in ([0.2, 0.2], [0.25, 0.2], [0.9, 0.9], [0.2, 0.25]))
    assert distinct_first([cheap, copy, far, other_copy], 2) == [0, 2]
    assert distinct_first([cheap, copy, far, other_copy], 3) == [0, 2, 1]
    assert distinct_first([cheap, copy, far, other_copy], 9) == [0, 2, 1, 3]
    assert distinct_first([], 3) == []


def coin_policies(rates: dict[str, float]):
    """An `evaluate` for the race: policy `key` inserts on held-out seed j when j's draw is below its rate."""
    draws = np.random.default_rng(0).random(1000)
    asked = []

    def evaluate(requests):
        asked.append(requests)
        return {
            key: [{"success": bool(draws[j] < rates[key]), "force_objective": -10.0 * j}
                  for j in range(first, first + count)]
            for key, first, count in requests
        }  # fmt: skip

    return evaluate, asked


def test_race_drops_the_unreliable_and_spends_the_budget_on_the_rest():
    evaluate, asked = coin_policies({"always": 1.0, "often": 0.95, "half": 0.5, "never": 0.0})
    result = race(["never", "half", "often", "always"], 60, evaluate, "force_objective", 0.9)
    runners = {r.key: r for r in result.runners}
    assert asked[0] == [(key, 0, 5) for key in ("never", "half", "often", "always")]  # the same seeds for all
    assert runners["never"].dropped_in_round == 0  # 0 of 5 is below 5 of 5's lower bound at once
    assert runners["half"].dropped_in_round is not None
    survivors = [r for r in result.runners if r.dropped_in_round is None]
    assert 60 - len(survivors) < sum(len(r.episodes) for r in result.runners) <= 60  # no batch left unsplit
    assert result.winner in ("always", "often")
    assert runners[result.winner].successes == len(runners[result.winner].episodes)


def test_race_breaks_a_tie_in_reliability_by_the_lower_force():
    evaluate, _ = coin_policies({"a": 1.0, "b": 1.0})
    forces = {"a": 2.0, "b": 1.0}

    def gentle(requests):
        return {key: [e | {"force_objective": -forces[key]} for e in eps] for key, eps in evaluate(requests).items()}

    assert race(["a", "b"], 20, gentle, "force_objective", 0.9).winner == "b"


def with_costs(evaluate, mean_cost: dict[str, float], spread: float = 30.0):
    """Episodes whose cost is mostly the box's (the same on a seed for every policy) plus the policy's own."""
    box = np.random.default_rng(1).normal(0.0, spread, 1000)

    def costed(requests):
        episodes = evaluate(requests)
        return {
            key: [e | {"force_objective": -(mean_cost[key] + box[first + i])} for i, e in enumerate(eps)]
            for (key, first, _), eps in zip(requests, episodes.values(), strict=True)
        }

    return costed


def test_race_drops_a_policy_beaten_on_cost_once_the_gentler_one_is_credibly_reliable():
    evaluate, _ = coin_policies({"gentle": 1.0, "rough": 1.0})
    costs = with_costs(evaluate, {"gentle": 90.0, "rough": 100.0})
    result = race(["rough", "gentle"], 100, costs, "force_objective", 0.9)
    runners = {r.key: r for r in result.runners}
    # paired, five episodes tell the costs apart, but 35 of 35 is the first lower bound past 0.9
    assert (runners["rough"].dropped_in_round, runners["rough"].dropped_because) == (6, "dominated")
    assert len(runners["rough"].episodes) == 35
    assert result.winner == "gentle" and len(runners["gentle"].episodes) == 65


def test_race_keeps_the_reliable_policy_when_a_cheaper_one_starts_with_a_lucky_perfect_record():
    def evaluate(requests):  # "lucky" inserts its first ten, then fails one in ten: 90%
        return {
            key: [{"success": key == "sure" or j < 10 or j % 10 != 9} for j in range(first, first + count)]
            for key, first, count in requests
        }

    result = race(["sure", "lucky"], 100, with_costs(evaluate, {"sure": 100.0, "lucky": 95.0}), "force_objective", 0.9)
    sure = next(r for r in result.runners if r.key == "sure")
    assert sure.dropped_in_round is None and len(sure.episodes) == 50
    assert result.winner == "sure"


def test_race_prefers_reliability_until_the_target_is_credible_then_the_gentler_policy():
    def evaluate(requests):  # the gentle policy fails on every 40th box, from the third on: 97.5%
        return {
            key: [{"success": key == "sure" or j % 40 != 2} for j in range(first, first + count)]
            for key, first, count in requests
        }

    costs = with_costs(evaluate, {"sure": 100.0, "gentle": 90.0})
    for budget, winner in ((30, "sure"), (200, "gentle")):
        result = race(["sure", "gentle"], budget, costs, "force_objective", 0.9)
        gentle = next(r for r in result.runners if r.key == "gentle")
        assert gentle.dropped_in_round is None  # never beaten on both counts
        assert result.winner == winner, budget
    # with 100 episodes each the gentle policy's lower bound is past the target: cost decides
    assert wilson_interval(gentle.successes, len(gentle.episodes))[0] >= 0.9


def test_race_drops_what_cannot_reach_the_target_once_another_can():
    evaluate, _ = coin_policies({"good": 1.0, "fair": 0.6})
    result = race(["fair", "good"], 40, evaluate, "force_objective", 0.9)
    fair = next(r for r in result.runners if r.key == "fair")
    assert fair.dropped_because == "unreliable" and result.winner == "good"



def test_the_reference_is_never_dropped_and_wins_unless_a_learner_beats_it_on_the_same_episodes():
    """The hand-set parameters race as the reference: a first batch of bad luck (0 of 5, which
    drops any other runner at once) does not drop them, and a learner that inserts less often on
    the same episodes never wins, however good its first batch was (issue 28)."""

    def evaluate(requests):  # "hand" fails its first five boxes, then inserts 19 of 20; "learned" 3 of 4
        return {
            key: [{"success": (j >= 5 and j % 20 != 7) if key == "hand" else j % 4 != 3, "force_objective": -1.0}
                  for j in range(first, first + count)]
            for key, first, count in requests
        }  # fmt: skip

    result = race(["learned", "hand"], 100, evaluate, "force_objective", 0.9, reference="hand")
    hand = next(r for r in result.runners if r.key == "hand")
    assert hand.dropped_in_round is None and len(hand.episodes) == max(len(r.episodes) for r in result.runners)
    assert result.winner == "hand" and result.kept_reference
    # without the reference rule the same first batch drops the hand-set parameters at once
    plain = race(["learned", "hand"], 100, evaluate, "force_objective", 0.9)
    assert next(r for r in plain.runners if r.key == "hand").dropped_in_round == 0 and plain.winner == "learned"


def test_a_learner_beats_the_reference_with_more_successes_or_as_many_at_less_force():
    evaluate, _ = coin_policies({"hand": 1.0, "same": 1.0, "rough": 1.0})
    forces = {"hand": 2.0, "same": 1.0, "rough": 3.0}

    def forced(requests):
        return {key: [e | {"force_objective": -forces[key]} for e in eps] for key, eps in evaluate(requests).items()}

    gentler = race(["same", "hand"], 40, forced, "force_objective", 0.9, reference="hand")
    assert gentler.winner == "same" and gentler.kept_reference is None
    harder = race(["rough", "hand"], 40, forced, "force_objective", 0.9, reference="hand")
    assert harder.winner == "hand" and "as many successes" in harder.kept_reference
    reliable, _ = coin_policies({"hand": 0.5, "rough": 1.0})
    assert race(["rough", "hand"], 40, reliable, "force_objective", 0.9, reference="hand").winner == "rough"


def short_scenarios(tmp_path: Path) -> Path:
    text = SCENARIOS_FILE.read_text()
    text = text.replace("episode_duration = 18.0", "episode_duration = 4.0")
    text = text.replace("min_inserts_for_success = 3", "min_inserts_for_success = 1")
    text = text.replace("held_out_episodes = 100", "held_out_episodes = 4")
    path = tmp_path / "scenarios.toml"
    path.write_text(text)
    return path


def learn(scenarios: Path, out: Path, *extra: str, background: bool = False):
    args = [sys.executable, "-m", "btmg_cli", "learn", "baseline", "--scenarios", str(scenarios)]
    args += ["--iterations", "5", "--initial", "3", "--evals", "2", "--seed", "1", "--out", str(out), *extra]
    if background:
        return subprocess.Popen(args, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    return subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=600)


def results(out: Path) -> tuple[list[dict], dict]:
    lines = (out / "evaluations.jsonl").read_text().splitlines()
    records = [{k: v for k, v in json.loads(line).items() if k not in TIMING_KEYS} for line in lines]
    return records, json.loads((out / "pareto.json").read_text())


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("learn")
    scenarios = short_scenarios(tmp)
    done = learn(scenarios, tmp / "run")
    assert done.returncode == 0, done.stderr
    return scenarios, tmp / "run"


def test_a_learning_run_writes_its_files(reference_run):
    _, out = reference_run
    files = ("config.json", "evaluations.jsonl", "heldout.jsonl", "pareto.json", "pareto.png", "pareto.svg")
    for name in (*files, "summary.json"):
        assert (out / name).exists(), name
    records, pareto = results(out)
    assert [r["iteration"] for r in records] == list(range(5))
    assert [r["proposed_by"] for r in records] == ["hand-set"] + ["initial"] * 2 + ["bo"] * 2
    assert records[0]["parameters"] == json.loads((out / "config.json").read_text())["parameters"]
    # every candidate meets the same boxes and starts (the default), none of them a held-out episode
    per_record = [[e["seed"] for e in r["episodes"]] for r in records]
    assert all(s == per_record[0] for s in per_record) and len(set(per_record[0])) == 2
    held_out = [json.loads(line) for line in (out / "heldout.jsonl").read_text().splitlines()]
    held_out_seeds = {e["seed"] for line in held_out for e in line["episodes"]}
    assert held_out_seeds and not held_out_seeds & set(per_record[0])
    # pareto.json lists every successful policy (and the hand-set parameters, the race's reference,
    # successful or not), the front is theirs, and the best is one of them
    successful = [r for r in records if r["successful"]]
    listed = successful if records[0]["successful"] else [*successful, records[0]]
    assert len(pareto["policies"]) == len(listed) > 0
    costs = [p["force_cost"] for p in pareto["policies"]]
    assert costs == sorted(costs)
    front = [p for p in pareto["policies"] if p["on_front"]]
    assert all(p["successful"] for p in front)
    mask = pareto_mask([r["insertion_reward"] for r in successful], [r["force_cost"] for r in successful])
    assert len(front) == sum(mask)
    reference = (pareto["reference_point"]["insertion_reward"], pareto["reference_point"]["force_cost"])
    assert pareto["hypervolume_of_successful"]["0"] == pytest.approx(
        hypervolume([p["insertion_reward"] for p in front], [p["force_cost"] for p in front], reference)
    )
    best = pareto["policies"][pareto["best"]]
    # the hand-set parameters raced too: learning has to beat them on held-out episodes
    hand_set_policy = next(p for p in pareto["policies"] if p["proposed_by"] == "hand-set")
    assert hand_set_policy["held_out"] is not None
    raced = [p["held_out"]["evaluations"] for p in pareto["policies"] if p["held_out"] is not None]
    assert sum(raced) == pareto["best_selection"]["held_out_budget"] == 4 and best["held_out"] is not None
    # the hand-set parameters ran on the best's held-out episodes, for the comparison a user asks for
    def seeds_of(key):
        lines = [line for line in held_out if (line["repetition"], line["iteration"]) == key]
        return [e["seed"] for line in lines for e in line["episodes"]]

    best_key = (-1, -1) if best["proposed_by"] == "hand-set" else (best["repetition"], best["iteration"])
    count = best["held_out"]["evaluations"]
    assert seeds_of((-1, -1))[:count] == seeds_of(best_key)
    assert pareto["hand_set"]["held_out"]["evaluations"] == count
    summary = json.loads((out / "summary.json").read_text())
    assert summary["versions"]["scikit-optimize"] == "0.10.2"
    assert summary["timings"]["mean_optimizer_seconds_per_iteration"] > 0



def test_hand_set_parameters_that_fail_the_learning_rule_still_race_as_the_reference(tmp_path):
    """Pushing with no force never inserts, so the hand-set start fails its learning episodes; it
    races anyway, every batch, and a learned best beat it on the same held-out episodes."""
    scenarios = short_scenarios(tmp_path)
    done = learn(scenarios, tmp_path / "run", "--param", "force=0")
    assert done.returncode == 0, done.stderr
    records, pareto = results(tmp_path / "run")
    assert records[0]["proposed_by"] == "hand-set" and not records[0]["successful"]
    hand_set = next(p for p in pareto["policies"] if p["proposed_by"] == "hand-set")
    assert not hand_set["successful"] and not hand_set["on_front"]
    assert hand_set["held_out"] is not None and hand_set["held_out"]["dropped_in_round"] is None
    best = pareto["policies"][pareto["best"]]
    if best is not hand_set:
        n = best["held_out"]["evaluations"]
        assert pareto["hand_set"]["held_out"]["evaluations"] == n
        assert best["held_out"]["successes"] >= pareto["hand_set"]["held_out"]["successes"]


def test_without_a_race_the_hand_set_parameters_are_the_best_when_nothing_learned_beat_them(tmp_path):
    """--held-out 0 with only the hand-set parameters evaluated: they are the best (not null), the
    run says nothing learned beat them, and `run --params` replays them."""
    scenarios = short_scenarios(tmp_path)
    out = tmp_path / "run"
    done = learn(scenarios, out, "--iterations", "1", "--initial", "1", "--held-out", "0")
    assert done.returncode == 0, done.stderr
    records, pareto = results(out)
    assert records[0]["successful"], "the short baseline's hand-set parameters insert on its two boxes"
    assert pareto["policies"][pareto["best"]]["proposed_by"] == "hand-set"
    assert pareto["best_selection"]["kept_hand_set"] == "no learned policy was successful"
    assert "nothing learned beat the hand-set parameters (no learned policy was successful)" in done.stdout
    replay = subprocess.run(
        [sys.executable, "-m", "btmg_cli", "run", "baseline", "--scenarios", str(scenarios), "--params",
         str(out / "pareto.json"), "--json"], cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert replay.returncode == 0, replay.stderr
    assert json.loads(replay.stdout)["episodes"][0]["parameters"] == records[0]["parameters"]


def test_sigkill_then_resume_ends_with_the_uninterrupted_results(reference_run, tmp_path):
    scenarios, reference = reference_run
    out = tmp_path / "killed"
    process = learn(scenarios, out, background=True)
    checkpoint = out / "evaluations.jsonl"
    deadline = time.time() + 300
    while time.time() < deadline and process.poll() is None:
        if checkpoint.exists() and len(checkpoint.read_text().splitlines()) >= 2:
            break
        time.sleep(0.05)
    assert process.poll() is None, "the run ended before it could be killed"
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    kept = len(checkpoint.read_text().splitlines())
    assert 2 <= kept < 5
    resumed = subprocess.run(
        [sys.executable, "-m", "btmg_cli", "learn", "baseline", "--out", str(out), "--resume"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert resumed.returncode == 0, resumed.stderr
    assert f"{kept} evaluations done" in resumed.stdout
    assert results(out) == results(reference)


def test_one_and_two_workers_give_identical_results(reference_run, tmp_path):
    scenarios, reference = reference_run
    parallel = learn(scenarios, tmp_path / "parallel", "--workers", "2")
    assert parallel.returncode == 0, parallel.stderr
    assert results(tmp_path / "parallel") == results(reference)


def test_learned_policy_replays_with_run_params(reference_run):
    scenarios, out = reference_run
    _, pareto = results(out)
    index = pareto["best"]
    candidate = pareto["policies"][index]
    records, _ = results(out)
    key = (candidate["repetition"], candidate["iteration"])
    learned = next(r for r in records if (r["repetition"], r["iteration"]) == key)
    episode = learned["episodes"][0]
    replay = subprocess.run(
        [sys.executable, "-m", "btmg_cli", "run", "baseline", "--scenarios", str(scenarios),
         "--params", str(out / "pareto.json"), "--pick", str(index), "--seed", str(episode["seed"]), "--json"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert replay.returncode == 0, replay.stderr
    payload = json.loads(replay.stdout)
    assert payload["parameters"] == candidate["parameters"]
    # the replayed episode is the one learning saw, to the bit
    assert payload["episodes"][0] == episode


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (("--pick", "99"), "--pick 99: expected best or an index"),
        (("--pick", "first"), "--pick first"),
    ],
)
def test_bad_pick_fails_in_one_line(reference_run, args, fragment):
    scenarios, out = reference_run
    result = subprocess.run(
        [sys.executable, "-m", "btmg_cli", "run", "baseline", "--params", str(out / "pareto.json"),
         *args],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert fragment in result.stderr


def test_learn_refuses_to_overwrite_an_earlier_run(reference_run):
    scenarios, out = reference_run
    before = (out / "evaluations.jsonl").read_text()
    result = learn(scenarios, out)
    assert result.returncode == 2 and "--resume" in result.stderr and "Traceback" not in result.stderr
    assert (out / "evaluations.jsonl").read_text() == before


def resume(out: Path, *extra: str):
    args = [sys.executable, "-m", "btmg_cli", "learn", "baseline", "--out", str(out), "--resume", *extra]
    return subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=600)


def test_resume_with_a_larger_budget_gives_the_run_started_with_it(reference_run, tmp_path):
    scenarios, reference = reference_run
    out = tmp_path / "short"
    args = [sys.executable, "-m", "btmg_cli", "learn", "baseline", "--scenarios", str(scenarios)]
    args += ["--iterations", "4", "--initial", "3", "--evals", "2", "--seed", "1", "--out", str(out)]
    first = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    extended = resume(out, "--iterations", "5")
    assert extended.returncode == 0, extended.stderr
    assert "iterations 4 -> 5" in extended.stdout
    assert results(out) == results(reference)


def test_resume_with_a_larger_race_gives_the_run_started_with_it(reference_run, tmp_path):
    """A finished run whose race was too small to decide is raced again on more held-out episodes
    without learning again: the held-out seeds are one stream, so the grown race is the one a run
    started with that budget runs."""
    scenarios, reference = reference_run
    out = tmp_path / "grown"
    shutil.copytree(reference, out)
    grown = resume(out, "--held-out", "8")
    assert grown.returncode == 0, grown.stderr
    assert "held_out 4 -> 8" in grown.stdout
    started = learn(scenarios, tmp_path / "started", "--held-out", "8")
    assert started.returncode == 0, started.stderr
    assert results(out) == results(tmp_path / "started")

    def held_out_episodes(folder: Path) -> dict[tuple[int, int], list[dict]]:
        """Each policy's held-out episodes in seed order (the grown run appended to its first race's lines)."""
        episodes: dict[tuple[int, int], list[dict]] = {}
        for line in (folder / "heldout.jsonl").read_text().splitlines():
            record = json.loads(line)
            key = (record["repetition"], record["iteration"])
            assert record["first_seed_index"] == len(episodes.setdefault(key, []))
            episodes[key] += record["episodes"]
        return episodes

    assert held_out_episodes(out) == held_out_episodes(tmp_path / "started")


@pytest.mark.parametrize(
    ("extra", "named"),
    [(("--evals", "3"), "--evals 3 (the run has 2)"), (("--iterations", "4"), "--iterations 4 (the run has 5)"),
     (("--optimizer", "random"), "--optimizer 'random'"), (("--fresh-seeds",), "--common-seeds False")],
)  # fmt: skip
def test_resume_refuses_changed_settings_naming_them(reference_run, extra, named):
    _, out = reference_run
    before = {name: (out / name).read_text() for name in ("config.json", "evaluations.jsonl", "pareto.json")}
    refused = resume(out, *extra)
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
    assert named in refused.stderr and len(refused.stderr.strip().splitlines()) == 1
    assert {name: (out / name).read_text() for name in before} == before


def test_resume_refuses_a_run_learned_at_another_physics_rate(reference_run, tmp_path):
    """A run's config.json says the rate its episodes stepped at; a scenario now stepping its engine
    at another rate would mix two physics in one run."""
    _, reference = reference_run
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    config = json.loads((out / "config.json").read_text())
    assert config["physics_rate"] == 500.0  # the bundled scenarios step MuJoCo at 2 ms
    (out / "config.json").write_text(json.dumps({k: v for k, v in config.items() if k != "physics_rate"}))
    before = (out / "evaluations.jsonl").read_text()
    refused = resume(out, "--iterations", "6")  # an older run without the key stepped at 1 kHz
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1
    expected = "config.json: physics_rate: the run stepped mujoco at 1000 Hz; the scenario now gives 500 Hz"
    assert expected in refused.stderr
    assert (out / "evaluations.jsonl").read_text() == before


def test_a_resumed_race_reuses_its_episodes_and_ends_the_same(reference_run, tmp_path):
    scenarios, reference = reference_run
    out = tmp_path / "copy"
    out.mkdir()
    for name in ("config.json", "evaluations.jsonl", "heldout.jsonl"):
        (out / name).write_text((reference / name).read_text())
    lines = (out / "heldout.jsonl").read_text().splitlines(keepends=True)
    (out / "heldout.jsonl").write_text("".join(lines[:-1]) + lines[-1][:20])  # the last one cut by a kill
    resumed = resume(out)
    assert resumed.returncode == 0, resumed.stderr
    assert results(out) == results(reference)
    assert (out / "heldout.jsonl").read_text() == (reference / "heldout.jsonl").read_text()


def test_fresh_seeds_give_every_evaluation_its_own_boxes(reference_run, tmp_path):
    scenarios, _ = reference_run
    done = learn(scenarios, tmp_path / "fresh", "--fresh-seeds", "--held-out", "0")
    assert done.returncode == 0, done.stderr
    records, pareto = results(tmp_path / "fresh")
    seeds = [e["seed"] for r in records for e in r["episodes"]]
    assert len(set(seeds)) == len(seeds) == 10
    assert "fresh episodes each" in done.stdout
    assert pareto["best_selection"]["rule"].startswith("no held-out episodes")
    assert (pareto["best"] is None) == (not pareto["policies"])


@pytest.mark.parametrize("best", [99, True, -1, "0"])
def test_a_pareto_file_whose_best_is_not_a_policy_fails_in_one_line(reference_run, tmp_path, best):
    _, out = reference_run
    pareto = json.loads((out / "pareto.json").read_text()) | {"best": best}
    edited = tmp_path / "pareto.json"
    edited.write_text(json.dumps(pareto))
    result = subprocess.run(
        [sys.executable, "-m", "btmg_cli", "run", "baseline", "--params", str(edited)],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert f"{edited}: best: expected null or an index" in result.stderr


def test_repetitions_run_together_and_each_is_the_run_of_it_alone(reference_run, tmp_path):
    scenarios, reference = reference_run
    runs = {}
    for workers in ("1", "2"):
        out = tmp_path / f"w{workers}"
        done = learn(scenarios, out, "--repetitions", "2", "--held-out", "0", "--workers", workers)
        assert done.returncode == 0, done.stderr
        runs[workers] = sorted(results(out)[0], key=lambda r: (r["repetition"], r["iteration"]))
    assert runs["1"] == runs["2"]
    lines = (tmp_path / "w1" / "evaluations.jsonl").read_text().splitlines()
    order = [json.loads(line)["repetition"] for line in lines]
    assert order == [0, 0, 0, 1, 1, 1, 0, 1, 0, 1]  # both initial designs, then the repetitions take turns
    alone, _ = results(reference)
    assert [r for r in runs["1"] if r["repetition"] == 0] == alone


def corrupted_copy(reference: Path, tmp_path: Path, edit) -> Path:
    out = tmp_path / "edited"
    out.mkdir()
    for name in ("config.json", "evaluations.jsonl", "heldout.jsonl"):
        (out / name).write_bytes((reference / name).read_bytes())
    edit(out)
    return out


def edit_held_out(out: Path, **changes) -> None:
    """The first held-out line's first episode changed."""
    lines = (out / "heldout.jsonl").read_bytes().splitlines(keepends=True)
    edited = json.loads(lines[0])
    edited["episodes"][0] |= changes
    lines[0] = json.dumps(edited).encode() + b"\n"
    (out / "heldout.jsonl").write_bytes(b"".join(lines))


def record(out: Path, index: int) -> dict:
    return json.loads((out / "evaluations.jsonl").read_bytes().splitlines()[index])


def edit_record(out: Path, index: int, **changes) -> None:
    replace_line(out, index, json.dumps(record(out, index) | changes).encode() + b"\n")


def edit_episode(out: Path, index: int, **changes) -> None:
    """The record's first episode changed, the rest of the line as it was."""
    edited = record(out, index)
    edited["episodes"][0] |= changes
    replace_line(out, index, json.dumps(edited).encode() + b"\n")


def replace_line(out: Path, index: int, text: bytes) -> None:
    lines = (out / "evaluations.jsonl").read_bytes().splitlines(keepends=True)
    lines[index] = text
    (out / "evaluations.jsonl").write_bytes(b"".join(lines))


def edit_config(out: Path, **changes) -> None:
    config = json.loads((out / "config.json").read_text()) | changes
    (out / "config.json").write_text(json.dumps(config))


@pytest.mark.parametrize(
    ("edit", "fragment"),
    [
        (lambda out: replace_line(out, 1, b"\xff\xfe garbage\n"), "evaluations.jsonl: line 2: not UTF-8 text"),
        (lambda out: replace_line(out, 1, b"{}\n"), "evaluations.jsonl: line 2: repetition: missing"),
        (lambda out: replace_line(out, 1, b"[1, 2]\n"), "evaluations.jsonl: line 2: expected a JSON object"),
        (lambda out: replace_line(out, 1, b"garbage\n"), "evaluations.jsonl: line 2: not a JSON record"),
        (lambda out: replace_line(out, 2, (out / "evaluations.jsonl").read_bytes().splitlines(keepends=True)[1]),
         "evaluations.jsonl: line 3: repetition 0, iteration 1 a second time"),
        (lambda out: edit_config(out, optimizer="cma"), "config.json: optimizer: expected one of bo"),
        (lambda out: edit_config(out, iterations="4"), "config.json: iterations: expected an integer in [1, 1000000]"),
        (lambda out: edit_config(out, seed=2**64), "config.json: seed: expected an integer in [0, 922337203685477580"),
        (lambda out: edit_config(out, seed=2), "line 1: episodes[0].seed: expected"),
        (lambda out: edit_config(out, iterations=10**6, evals=10**6), "above the limit of 1,000,000"),
        (lambda out: edit_record(out, 0, successful=True, successes=0), "line 1: successes: expected"),
        (lambda out: edit_record(out, 1, successful=not record(out, 1)["successful"]), "line 2: successful: expected"),
        (lambda out: edit_episode(out, 1, seed=record(out, 1)["episodes"][0]["seed"] + 1),
         "line 2: episodes[0].seed: expected"),
        (lambda out: edit_episode(out, 1, insertion_reward=1.0), "line 2: insertion_reward: expected"),
        (lambda out: edit_episode(out, 1, success=not record(out, 1)["episodes"][0]["success"]),
         "line 2: successes: expected"),
        (lambda out: edit_record(out, 1, parameters=record(out, 1)["parameters"] | {"force": 25.0}),
         "line 2: parameters.force: expected a number in [0, 20] N, got 25.0"),
        (lambda out: edit_record(out, 1, parameters=record(out, 1)["parameters"] | {"search_tilt": 0.1}),
         "line 2: parameters.search_tilt: expected 0.0 (fixed in config.json)"),
        (lambda out: edit_record(out, 0, parameters=record(out, 0)["parameters"] | {"force": 9.0}),
         "line 1: parameters.force: expected 8.0 (the hand-set value in config.json)"),
        (lambda out: edit_record(out, 1, proposed_by="hand-set"), "line 2: proposed_by: expected not 'hand-set'"),
        (lambda out: replace_line(out, 1, b"[" * 5000 + b"]" * 5000 + b"\n"), "line 2: arrays or objects nested"),
        (lambda out: replace_line(out, 1, b'{"repetition": ' + b"9" * 5000 + b"}\n"), "line 2: not strict JSON"),
        (lambda out: edit_held_out(out, seed=0), "heldout.jsonl: line 1: episodes[0].seed: expected"),
        (lambda out: edit_held_out(out, parameters={}), "heldout.jsonl: line 1: episodes[0].parameters: expected"),
        (lambda out: ((out / "evaluations.jsonl").unlink(), (out / "evaluations.jsonl").mkdir()),
         "evaluations.jsonl: expected a checkpoint btmg wrote (one JSON record per line), found a directory"),
        (lambda out: edit_config(out, budget=3), "config.json: budget: unknown key"),
        (lambda out: edit_config(out, parameters={"force": 8.0}), "config.json: learnable: expected"),
        (lambda out: edit_config(out, scenario="static-recovery"), "of scenario static-recovery, not baseline"),
    ],
)  # fmt: skip
def test_a_damaged_run_folder_is_refused_in_one_line_and_left_as_it_was(reference_run, tmp_path, edit, fragment):
    _, reference = reference_run
    out = corrupted_copy(reference, tmp_path, edit)
    before = folder_bytes(out)
    refused = resume(out, "--iterations", "6")  # an extension would rewrite config.json: not before verifying
    assert refused.returncode == 2 and "Traceback" not in refused.stderr, refused.stderr
    assert fragment in refused.stderr and len(refused.stderr.strip().splitlines()) == 1, refused.stderr
    assert folder_bytes(out) == before


def folder_bytes(out: Path) -> dict[str, bytes | None]:
    return {path.name: None if path.is_dir() else path.read_bytes() for path in sorted(out.iterdir())}


def test_replaying_on_another_engine_warns_that_the_policy_was_learned_elsewhere(reference_run):
    scenarios, out = reference_run
    result = subprocess.run(
        [sys.executable, "-m", "btmg_cli", "run", "baseline", "--scenarios", str(scenarios),
         "--params", str(out / "pareto.json"), "--backend", "pybullet", "--json"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "was learned on backend mujoco, and is replayed on pybullet" in result.stderr
    assert json.loads(result.stdout)["backend"] == "pybullet"


def test_a_batch_of_proposals_fills_the_workers_and_resumes_exactly(reference_run, tmp_path):
    scenarios, reference = reference_run
    args = [sys.executable, "-m", "btmg_cli", "learn", "baseline", "--scenarios", str(scenarios), "--batch", "2"]
    args += ["--iterations", "7", "--initial", "3", "--evals", "2", "--seed", "1"]
    one, two = tmp_path / "one", tmp_path / "two"
    for out, workers in ((one, "1"), (two, "2")):
        done = subprocess.run([*args, "--out", str(out), "--workers", workers], cwd=ROOT, capture_output=True,
                              text=True, timeout=600)  # fmt: skip
        assert done.returncode == 0, done.stderr
    assert "2 at a time" in done.stdout
    records, _ = results(one)
    assert results(one) == results(two)
    assert [r["proposed_by"] for r in records] == ["hand-set"] + ["initial"] * 2 + ["bo"] * 4
    # a batch's first member sees the same history as a one-at-a-time run's: the same proposal
    assert records[3]["parameters"] == results(reference)[0][3]["parameters"]
    # killed after the first member of the last batch: the second is proposed as before
    lines = (one / "evaluations.jsonl").read_text().splitlines(keepends=True)
    (one / "evaluations.jsonl").write_text("".join(lines[:-1]))
    for name in ("pareto.json", "summary.json", "heldout.jsonl"):
        (one / name).unlink()
    resumed = resume(one)
    assert resumed.returncode == 0, resumed.stderr
    assert results(one) == results(two)


class CompletingOutOfOrder(Executor):
    """Runs the real jobs in this process, but hands their results back in a shuffled order,
    up to `in_flight` at a time: what a pool of unevenly loaded workers may do."""

    def __init__(self, scenario, backend: str, in_flight: int, seed: int) -> None:
        from btmg_cli.scenarios.episode import EpisodeRunner

        self.runner = EpisodeRunner(scenario, backend)
        self.in_flight, self.rng = in_flight, random.Random(seed)
        self.handed_back: list = []

    def steps(self, flow):
        running = []
        while True:
            while len(running) < self.in_flight and (item := flow.ready()) is not None:
                running.append(item)
            if not running:
                return
            tag, job = running.pop(self.rng.randrange(len(running)))
            self.handed_back.append(tag)
            flow.done(tag, job.run(self.runner))
            yield


def learned_records(chosen, scenarios: Path, out: Path, executor: Executor) -> list[dict]:
    """The evaluations of a 2-repetition bo run with batches of 2 (no race), learned on `executor`."""
    given = dict.fromkeys(("backend", "held_out", "common_seeds", "start_from_hand_set", "optimizer"))
    given |= {"iterations": 7, "initial": 3, "evals": 2, "repetitions": 2, "batch": 2, "seed": 4}
    config = new_learn_config(chosen, scenarios, given)
    folder = RunFolder(out)
    out.mkdir()
    folder.write_config(config)
    Learner(config, chosen, scenario_specs(chosen), folder, executor).learn_repetitions()
    lines = (out / "evaluations.jsonl").read_text().splitlines()
    return [{k: v for k, v in json.loads(line).items() if k not in TIMING_KEYS} for line in lines]


def test_records_do_not_depend_on_the_order_jobs_finish_in(reference_run, tmp_path):
    scenarios, _ = reference_run
    chosen = load_scenario(scenarios, "baseline", [])
    in_order = learned_records(chosen, scenarios, tmp_path / "serial", SerialExecutor(chosen, "mujoco"))
    scrambling = CompletingOutOfOrder(chosen, "mujoco", in_flight=6, seed=3)
    assert learned_records(chosen, scenarios, tmp_path / "scrambled", scrambling) == in_order
    # the shuffle did reorder: episodes came back out of the order they were handed out in
    episodes = [tag for tag in scrambling.handed_back if tag[0] == "episode"]
    assert episodes != sorted(episodes)
    # records are kept in (batch, repetition, iteration) order: both initial designs, then batches of 2 in turn
    keys = [(r["repetition"], r["iteration"]) for r in in_order]
    assert keys == [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2), (0, 3), (0, 4), (1, 3), (1, 4), (0, 5),
                    (0, 6), (1, 5), (1, 6)]  # fmt: skip
    assert [r["proposed_by"] for r in in_order if r["repetition"] == 0] == ["hand-set"] + ["initial"] * 2 + ["bo"] * 4


def test_a_run_with_no_successful_policy_races_nothing_and_writes_strict_json(tmp_path):
    """With nothing learned successful the hand-set parameters race alone: no held-out episode is run
    for them, and pareto.json says so with null (it was a mean over no episodes, NaN, and a traceback)."""
    scenarios = tmp_path / "scenarios.toml"
    scenarios.write_text(SCENARIOS_FILE.read_text().replace("episode_duration = 18.0", "episode_duration = 1.0"))
    args = [sys.executable, "-m", "btmg_cli", "learn", "baseline", "--scenarios", str(scenarios)]
    args += ["--iterations", "2", "--initial", "2", "--evals", "1", "--held-out", "5", "--out", str(tmp_path / "run")]
    done = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    pareto = json.loads((tmp_path / "run" / "pareto.json").read_text(), parse_constant=lambda name: 1 / 0)
    best = pareto["policies"][pareto["best"]]
    assert best["proposed_by"] == "hand-set" and best["held_out"] is None and not best["successful"]


def test_early_stop_skips_only_episodes_that_cannot_change_the_verdict(tmp_path):
    # every one of its episodes must insert: a parameter set is decided by its first failure
    text = short_scenarios(tmp_path).read_text().replace("min_inserts_for_success = 1", "min_inserts_for_success = 5")
    scenarios = tmp_path / "strict.toml"
    scenarios.write_text(text)
    runs = {}
    for name, extra in (("full", ()), ("early", ("--early-stop",)), ("early-2", ("--early-stop", "--workers", "2"))):
        done = learn(scenarios, tmp_path / name, "--evals", "3", "--held-out", "0", *extra)
        assert done.returncode == 0, done.stderr
        runs[name] = results(tmp_path / name)[0]
    assert json.loads((tmp_path / "early" / "config.json").read_text())["early_stop"] is True
    assert json.loads((tmp_path / "full" / "config.json").read_text())["early_stop"] is False
    assert all(len(r["episodes"]) == 3 for r in runs["full"])  # the paper's protocol: every episode runs
    assert runs["early"] == runs["early-2"]  # decided in episode order: the same on any number of workers
    first = runs["early"][0]  # the hand-set parameters meet the same first episodes either way
    assert first["episodes"] == runs["full"][0]["episodes"][: len(first["episodes"])]
    short = [r for r in runs["early"] if len(r["episodes"]) < 3]
    assert short, "no parameter set was stopped early: the test's scenario no longer tests it"
    for record in runs["early"]:
        successes = [e["success"] for e in record["episodes"]]
        if not all(successes):  # stopped at its first failure, and not successful
            assert successes.index(False) == len(successes) - 1 and not record["successful"]
    resumed = subprocess.run(
        [sys.executable, "-m", "btmg_cli", "learn", "baseline", "--out", str(tmp_path / "early"), "--resume"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # its shorter records verify as this run's checkpoint
    assert resumed.returncode == 0, resumed.stderr
    assert f"{len(runs['early'])} evaluations done" in resumed.stdout
