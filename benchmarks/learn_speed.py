"""Where a learning iteration's time goes, and what a second worker buys.

Runs `btmg learn` on the baseline with 1 and with 2 workers (same seed, so the same work),
then prints, from the runs' own records: optimizer seconds per BO iteration against
evaluation seconds per iteration, and the 2-worker speed-up of the whole run.

    python benchmarks/learn_speed.py [--iterations 14] [--initial 4] [--evals 5]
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
    command = [sys.executable, "-m", "btmg_cli.main", "learn", "baseline", "--out", str(out)]
    command += ["--iterations", str(args.iterations), "--initial", str(args.initial), "--evals", str(args.evals)]
    command += ["--held-out", "0", "--workers", str(workers), "--seed", str(args.seed)]
    start = time.perf_counter()
    subprocess.run(command, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=14)
    parser.add_argument("--initial", type=int, default=4)
    parser.add_argument("--evals", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        serial = learn(Path(tmp) / "one", 1, args)
        parallel = learn(Path(tmp) / "two", 2, args)
        records = [json.loads(line) for line in (Path(tmp) / "one" / "evaluations.jsonl").open()]
        same = (Path(tmp) / "one" / "pareto.json").read_text() == (Path(tmp) / "two" / "pareto.json").read_text()
    bo = [r for r in records if r["proposed_by"] == "bo"]
    optimizer = statistics.mean(r["optimizer_seconds"] for r in bo)
    evaluation = statistics.mean(r["evaluation_seconds"] for r in bo)
    print(f"baseline, {args.iterations} iterations ({args.initial} random) x {args.evals} episodes, seed {args.seed}")
    print(f"optimizer per BO iteration: {optimizer:.3f} s; evaluation per iteration: {evaluation:.2f} s;")
    print(f"optimizer / evaluation: {optimizer / evaluation:.1%} (goal < 10%)")
    print(f"whole run: 1 worker {serial:.1f} s, 2 workers {parallel:.1f} s, speed-up {serial / parallel:.2f}")
    print(f"1 and 2 workers gave identical Pareto sets: {same}")


if __name__ == "__main__":
    main()
