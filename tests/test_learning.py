"""Learning: the optimizer works with the installed scikit-learn, runs are reproducible, resumable
after SIGKILL, identical with 1 or 2 workers, and their results replay with `btmg run --params`."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from btmg_cli.learning import SEED_EPISODE, SEED_HELD_OUT, derived_seed
from btmg_cli.optimizers import (
    ExpectedHypervolumeImprovement,
    Observation,
    ParEgoGaussianProcess,
    RandomSearch,
    hypervolume_improvement,
    scalarize,
    tchebyshev,
)
from btmg_cli.pareto import hypervolume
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
        observations.append(Observation(values, reward, 60.0 * values["force"], max(0.0, 1 - values["force"] / 10)))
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
    nothing = Observation({}, 4100.0, 0.0, 1.0)
    inserting = [Observation({}, 5000.0 + 300 * i, 200.0 + 400 * i, 0.0) for i in range(5)]
    for w in np.linspace(0.0, 1.0, 11):
        scores = scalarize([nothing, *inserting], np.array([w, 1.0 - w]))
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


def test_held_out_seeds_are_never_learning_seeds():
    learning = {derived_seed(0, SEED_EPISODE, r, e) for r in range(10) for e in range(5)}
    held_out = {derived_seed(0, SEED_HELD_OUT, j) for j in range(20)}
    assert len(learning) == 50 and len(held_out) == 20 and not learning & held_out


def short_scenarios(tmp_path: Path) -> Path:
    text = SCENARIOS_FILE.read_text()
    text = text.replace("episode_duration = 18.0", "episode_duration = 4.0")
    text = text.replace("min_inserts_for_success = 3", "min_inserts_for_success = 1")
    text = text.replace("held_out_episodes = 20", "held_out_episodes = 2")
    path = tmp_path / "scenarios.toml"
    path.write_text(text)
    return path


def learn(scenarios: Path, out: Path, *extra: str, background: bool = False):
    args = [sys.executable, "-m", "btmg_cli.main", "learn", "baseline", "--scenarios", str(scenarios)]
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
    files = ("config.json", "evaluations.jsonl", "heldout.jsonl", "pareto.json", "pareto.png", "summary.json")
    for name in files:
        assert (out / name).exists(), name
    records, pareto = results(out)
    assert [r["iteration"] for r in records] == list(range(5))
    assert [r["proposed_by"] for r in records] == ["initial"] * 3 + ["bo"] * 2
    # every candidate of a repetition meets the same boxes and starts
    seeds = [[e["seed"] for e in r["episodes"]] for r in records]
    assert all(s == seeds[0] for s in seeds) and len(set(seeds[0])) == 2
    costs = [c["force_cost"] for c in pareto["candidates"]]
    assert costs == sorted(costs)
    assert all(c["held_out"]["evaluations"] == 2 for c in pareto["candidates"])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["versions"]["scikit-optimize"] == "0.10.2"
    assert summary["timings"]["mean_optimizer_seconds_per_iteration"] > 0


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
        [sys.executable, "-m", "btmg_cli.main", "learn", "baseline", "--out", str(out), "--resume"],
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
    index = pareto["best"] if pareto["best"] is not None else 0
    candidate = pareto["candidates"][index]
    records, _ = results(out)
    key = (candidate["repetition"], candidate["iteration"])
    learned = next(r for r in records if (r["repetition"], r["iteration"]) == key)
    episode = learned["episodes"][0]
    replay = subprocess.run(
        [sys.executable, "-m", "btmg_cli.main", "run", "baseline", "--scenarios", str(scenarios),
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
        [sys.executable, "-m", "btmg_cli.main", "run", "baseline", "--params", str(out / "pareto.json"),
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
