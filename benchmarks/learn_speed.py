"""Where a learning run's time goes, and what a second worker buys on a multi-repetition run.

Runs `btmg learn` on the baseline with 1 and with 2 workers (same seed, so the same work; held-out
race off) for `--repetitions` repetitions, then prints, from the runs' own records: optimizer
seconds per BO iteration against evaluation seconds per iteration, the wall time of each run,
the 2-worker speed-up and whether both gave the same results. `--paper` runs the paper's
protocol instead (10 repetitions x 40 iterations x 5 episodes, 2000 episodes) with 2 workers only
and prints its wall time.

    python benchmarks/learn_speed.py [--repetitions 4] [--iterations 14] [--initial 4] [--evals 5]
    python benchmarks/learn_speed.py --paper [--keep FOLDER]

`--keep FOLDER` keeps the runs' output folders there (FOLDER/one, FOLDER/two), e.g. for
`benchmarks/episode_speed.py --from-run FOLDER/two`, which measures the physics floor of its episodes.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def learn(out: Path, workers: int, args: argparse.Namespace) -> float:
    command = [sys.executable, "-m", "btmg_cli", "learn", "baseline", "--out", str(out)]
    command += ["--iterations", str(args.iterations), "--initial", str(args.initial), "--evals", str(args.evals)]
    command += ["--repetitions", str(args.repetitions), "--held-out", "0", "--workers", str(workers)]
    command += ["--seed", str(args.seed)]
    start = time.perf_counter()
    subprocess.run(command, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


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
    args = parser.parse_args()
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
