"""Where a learning run's time goes, and what a second worker buys on a multi-repetition run.

Runs `btmg learn` on the baseline with 1 and with 2 workers (same seed, so the same work; held-out
race off) for `--repetitions` repetitions, then prints, from the runs' own records: optimizer
seconds per BO iteration against evaluation seconds per iteration, the wall time of each run,
the 2-worker speed-up and whether both gave the same results. `--paper` runs the paper's
protocol instead (10 repetitions x 40 iterations x 5 episodes, 2000 episodes) with 2 workers only
and prints its wall time.

    python benchmarks/learn_speed.py [--repetitions 4] [--iterations 14] [--initial 4] [--evals 5]
    python benchmarks/learn_speed.py --paper [--keep FOLDER]
    python benchmarks/learn_speed.py --study [--scenarios baseline ...] [--keep FOLDER]
    python benchmarks/learn_speed.py --overhead [--scenarios baseline ...] [--workers 1]

`--keep FOLDER` keeps the runs' output folders there (FOLDER/one, FOLDER/two), e.g. for
`benchmarks/episode_speed.py --from-run FOLDER/two`, which measures the physics floor of its episodes.

`--study` times the paper's study on MuJoCo: its five scenarios (`STUDY`), each with the paper's
protocol (10 repetitions x 40 iterations, 10 of them the initial design, x 5 episodes), 2
workers, held-out race off, one `btmg learn` run after the other; it prints each scenario's wall
time, episodes per second and the load average before and after it, then the total. Its table
has one column per protocol variant (`STUDY_VARIANTS`: the default, the paper's protocol, and
`--early-stop`), each with the episodes it actually ran per second.

`--overhead` measures what a learning run spends beside its episodes' closed loops, per scenario:
two `btmg learn` runs of the same seed (all-random designs of `OVERHEAD_SIZES` iterations x 5
episodes, the smaller one's evaluations a prefix of the larger one's; `--workers`, default 1:
in the command's own process), timed in CPU seconds of the command and its workers; then the
larger run's episodes (same parameters, same seeds) in this process's closed loop, each timed
alone as `episode_speed.py` does. The difference of the two runs gives the run's CPU per extra
episode, against the closed loop of those same episodes: the per-episode overhead; the rest of a
run (start, imports, the scene, results and figures) is its fixed cost.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


# the paper's five scenarios (reference.md: baseline, the two recoveries, the two with behavior change)
STUDY = (
    "baseline", "static-recovery", "dynamic-recovery", "static-recovery-behavior-change",
    "dynamic-recovery-behavior-change",
)  # fmt: skip
# (column, extra `btmg learn` options): the paper's protocol; a variant that skips a parameter
# set's remaining episodes once it can no longer be successful goes here as a second column
# the paper's protocol, and `--early-stop` (a set that can no longer be successful skips its rest)
STUDY_VARIANTS: tuple[tuple[str, tuple[str, ...]], ...] = (("default", ()), ("early-stop", ("--early-stop",)))
OVERHEAD_SIZES = (2, 8)  # iterations of the two --overhead runs (x 5 episodes)


def learn(out: Path, workers: int, args: argparse.Namespace, scenario: str = "baseline",
          extra: tuple[str, ...] = ()) -> float:  # fmt: skip
    """Wall seconds of one `btmg learn` run (its output in `out`)."""
    command = [sys.executable, "-m", "btmg_cli", "learn", scenario, "--out", str(out), "--backend", "mujoco"]
    command += ["--iterations", str(args.iterations), "--initial", str(args.initial), "--evals", str(args.evals)]
    command += ["--repetitions", str(args.repetitions), "--held-out", "0", "--workers", str(workers)]
    command += ["--seed", str(args.seed), *extra]
    start = time.perf_counter()
    subprocess.run(command, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def children_cpu() -> float:
    """CPU seconds (user + system) of this process's finished children and theirs."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def study(args: argparse.Namespace, folder: Path) -> None:
    args.repetitions, args.iterations, args.initial, args.evals = 10, 40, 10, 5
    episodes = args.repetitions * args.iterations * args.evals
    names = [name for name, _ in STUDY_VARIANTS]
    print(f"the study on MuJoCo: {len(args.scenarios)} scenarios x {args.repetitions} repetitions x"
          f" {args.iterations} iterations ({args.initial} initial) x {args.evals} episodes = {episodes} episodes"
          f" each, 2 workers, no held-out race, seed {args.seed}; columns: {', '.join(names)}", flush=True)  # fmt: skip
    print(f"{'scenario':>34} " + " ".join(f"{name + ' s':>12} {'episodes/s':>10}" for name in names)
          + f" {'load before':>11} {'load after':>10}", flush=True)  # fmt: skip
    totals = dict.fromkeys(names, 0.0)
    for scenario in args.scenarios:
        load_before, cells = os.getloadavg()[0], []
        for name, extra in STUDY_VARIANTS:
            out = folder / f"{scenario}-{name}"
            wall = learn(out, 2, args, scenario, extra)
            totals[name] += wall
            ran = sum(len(json.loads(line)["episodes"]) for line in (out / "evaluations.jsonl").open())
            cells.append(f"{wall:>12.0f} {ran / wall:>10.2f}")
        print(f"{scenario:>34} {' '.join(cells)} {load_before:>11.2f} {os.getloadavg()[0]:>10.2f}", flush=True)
    print(f"{'total':>34} " + " ".join(f"{totals[name]:>12.0f} {'':>10}" for name in names)
          + f" ({' / '.join(f'{totals[name] / 60:.1f}' for name in names)} minutes)", flush=True)  # fmt: skip


def overhead(args: argparse.Namespace, folder: Path) -> None:
    """The per-episode and fixed CPU of a learning run beside its episodes' closed loops."""
    from btmg_cli.scenarios.catalog import load_catalogued_scenarios
    from btmg_cli.scenarios.episode import EpisodeRunner

    small, large = OVERHEAD_SIZES
    args.repetitions, args.evals = 1, 5
    print(f"learning run against its episodes, CPU seconds; runs of {small} and {large} random parameter sets"
          f" x {args.evals} episodes, {args.workers} worker(s), seed {args.seed}")  # fmt: skip
    print(f"{'scenario':>34} {'run small':>9} {'run large':>9} {'per extra ep':>12} {'closed loop':>11}"
          f" {'overhead/ep':>11} {'fixed':>6} {'load':>5}")  # fmt: skip
    scenarios = load_catalogued_scenarios(ROOT / "scenarios.toml")
    for scenario in args.scenarios:
        cpu = {}
        for iterations in (small, large):
            args.iterations = args.initial = iterations
            before = children_cpu()
            learn(folder / f"overhead-{scenario}-{iterations}", args.workers, args, scenario)
            cpu[iterations] = children_cpu() - before
        lines = (folder / f"overhead-{scenario}-{large}" / "evaluations.jsonl").read_text().splitlines()
        episodes = [e for line in lines for e in json.loads(line)["episodes"]]
        runner = EpisodeRunner(scenarios[scenario], "mujoco")
        runner.run(episodes[0]["seed"], episodes[0]["parameters"])  # warm-up: compiled code loaded
        closed = []
        for episode in episodes:
            start = time.process_time()
            result = runner.run(episode["seed"], episode["parameters"]).to_json()
            closed.append(time.process_time() - start)
            assert result == episode, f"{scenario}: seed {episode['seed']} differs from the run's episode"
        extra = (large - small) * args.evals
        per_extra = (cpu[large] - cpu[small]) / extra
        per_closed = statistics.mean(closed[small * args.evals :])
        fixed = cpu[large] - sum(closed) - (per_extra - per_closed) * len(episodes)
        print(f"{scenario:>34} {cpu[small]:>9.2f} {cpu[large]:>9.2f} {per_extra:>12.3f} {per_closed:>11.3f}"
              f" {per_extra - per_closed:>11.3f} {fixed:>6.2f} {os.getloadavg()[0]:>5.2f}", flush=True)  # fmt: skip


def records(out: Path, timings: bool = False) -> list[dict]:
    """The run's evaluations by (repetition, iteration), without the timings unless asked."""
    lines = [json.loads(line) for line in (out / "evaluations.jsonl").open()]
    drop = () if timings else ("optimizer_seconds", "evaluation_seconds")
    rows = ({k: v for k, v in r.items() if k not in drop} for r in lines)
    return sorted(rows, key=lambda r: (r["repetition"], r["iteration"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repetitions", type=int, default=4)
    parser.add_argument("--iterations", type=int, default=14)
    parser.add_argument("--initial", type=int, default=4)
    parser.add_argument("--evals", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--paper", action="store_true", help="10 x 40 x 5 with 2 workers: the paper's protocol")
    parser.add_argument("--repeats", type=int, default=1, help="pairs of runs, alternating; the fastest of each")
    parser.add_argument("--keep", type=Path, help="keep the runs' folders here (else a temporary folder)")
    parser.add_argument("--study", action="store_true", help="the paper's five scenarios, each 10 x 40 x 5")
    parser.add_argument("--overhead", action="store_true", help="a learning run's CPU beside its episodes")
    parser.add_argument("--scenarios", nargs="+", default=list(STUDY), help="with --study or --overhead")
    parser.add_argument("--workers", type=int, default=1, help="with --overhead")
    args = parser.parse_args()
    if args.study or args.overhead:
        with tempfile.TemporaryDirectory() as tmp:
            (study if args.study else overhead)(args, Path(tmp) if args.keep is None else args.keep)
        return
    if args.paper:
        args.repetitions, args.iterations, args.initial, args.evals = 10, 40, 10, 5
    episodes = args.repetitions * args.iterations * args.evals
    print(f"baseline, {args.repetitions} x {args.iterations} iterations ({args.initial} initial) x {args.evals}"
          f" episodes = {episodes} episodes, seed {args.seed}")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) if args.keep is None else args.keep
        if args.paper:
            two = learn(folder / "two", 2, args)
            print(f"2 workers: {two:.0f} s wall ({episodes / two:.1f} episodes/s)")
            return
        runs: dict[int, list[tuple[float, float]]] = {1: [], 2: []}  # workers -> (whole run, learning) walls
        same = True
        for repeat in range(args.repeats):
            for workers, name in ((1, "one"), (2, "two")):
                out = folder / f"{name}{f'-{repeat}' if repeat else ''}"
                whole = learn(out, workers, args)
                timings = json.loads((out / "summary.json").read_text())["timings"]
                runs[workers].append((whole, timings["learning_wall_seconds_this_session"]))
                same &= records(out) == records(folder / "one")
        bo = [r for r in records(folder / "two", timings=True) if r["proposed_by"] == "bo"]
    optimizer = statistics.mean(r["optimizer_seconds"] for r in bo)
    print(f"optimizer per BO proposal: {optimizer:.3f} s (on the workers, as they free up)")
    for part, index in (("whole run", 0), ("learning alone", 1)):
        walls = ", ".join(f"{one[index]:.1f}/{two[index]:.1f}" for one, two in zip(runs[1], runs[2], strict=True))
        one, two = (min(run[index] for run in runs[workers]) for workers in (1, 2))
        print(f"{part} (1 worker/2 workers, s): {walls}; fastest {one:.1f}/{two:.1f}, speed-up {one / two:.2f}")
    print(f"1 and 2 workers gave identical evaluations: {same}")


if __name__ == "__main__":
    main()
