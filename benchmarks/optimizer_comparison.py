"""Does Bayesian optimization beat random search at the same budget? Hypervolume over seeds.

For each seed, `btmg learn` runs once with `--optimizer bo` and once with `--optimizer random`
(same budget, same initial design, same episode seeds), and the hypervolume of the successful
policies (against the run's explicit reference point) is read from its pareto.json.

    python benchmarks/optimizer_comparison.py [--seeds 0 1 2 3 4] [--iterations 40] [--evals 5]
        [--workers 2] [--out runs/optimizer-comparison]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="baseline")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--iterations", type=int, default=40)
    parser.add_argument("--evals", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("runs/optimizer-comparison"))
    args = parser.parse_args()
    volumes: dict[str, list[float]] = {"bo": [], "random": []}
    print(f"{args.scenario}: {args.iterations} iterations x {args.evals} episodes per run")
    print(f"{'seed':>4} {'optimizer':>9} {'hypervolume':>12} {'successful':>10}")
    for seed in args.seeds:
        for optimizer in volumes:
            out = args.out / f"{optimizer}-seed{seed}"
            command = [sys.executable, "-m", "btmg_cli.main", "learn", args.scenario, "--optimizer", optimizer]
            command += ["--seed", str(seed), "--iterations", str(args.iterations), "--evals", str(args.evals)]
            command += ["--workers", str(args.workers), "--held-out", "0", "--out", str(out)]
            command += ["--resume"] if (out / "config.json").exists() else []
            subprocess.run(command, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
            pareto = json.loads((out / "pareto.json").read_text())
            summary = json.loads((out / "summary.json").read_text())
            volume = sum(pareto["hypervolume_of_successful"].values())
            volumes[optimizer].append(volume)
            print(f"{seed:>4} {optimizer:>9} {volume:>12.4g} {summary['successful_policies']:>10}", flush=True)
    for optimizer, values in volumes.items():
        print(f"median hypervolume, {optimizer}: {statistics.median(values):.4g}")


if __name__ == "__main__":
    main()
