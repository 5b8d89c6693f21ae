"""Do learned policies beat the hand-set parameters on episodes they never saw, and how close does
bo come to a random search with five times its budget?

Per scenario, for each optimizer and learning seed, `btmg learn` runs with the scenario's default
protocol (resumed if its folder exists, so an interrupted benchmark continues). `random-5x` is
random search with five times the iterations (the same episodes per policy and the same held-out
race): the ceiling the optimizer should approach. Each run's picked best and the scenario's
hand-set parameters then run on the same fresh episodes, seeds of their own kind, checked to be
none of any run's learning or held-out seeds. Printed per scenario: the hand-set parameters, then
each run's best with its learning estimate, held-out race result, fresh inserts with a 95% Wilson
interval and mean measured contact-force integral; then, per optimizer, the median and spread
over seeds of fresh success and hypervolume, and a two-sided Mann-Whitney U test of bo against
random where both ran on two seeds or more.

    python benchmarks/generalization.py [--scenarios baseline tight-clearance uncertain-box
        static-recovery-behavior-change] [--seeds 0 1 2] [--optimizers bo random-5x] [--fresh 50]
        [--jobs 2] [--backend mujoco] [--out runs/generalization] [--fresh-seeds] [-- extra learn options]

Writes `results.json` and `runs.csv` in --out. Runs --jobs learning runs at once, one worker each
(a run's results do not depend on how many workers it had).
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from btmg_cli.execution.executors import EpisodeJob, make_executor  # noqa: E402
from btmg_cli.learning.config import fresh_seeds  # noqa: E402
from btmg_cli.learning.success_rates import format_rate, wilson_interval  # noqa: E402
from btmg_cli.scenarios.catalog import load_catalogued_scenarios  # noqa: E402

SCENARIOS = ROOT / "scenarios.toml"
DEFAULT_SCENARIOS = ("baseline", "tight-clearance", "uncertain-box", "static-recovery-behavior-change")
BUDGET_FACTORS = {"bo": 1, "parego": 1, "random": 1, "random-5x": 5}  # optimizer -> iterations x the scenario's


def learn(args: argparse.Namespace, scenario: str, optimizer: str, seed: int, iterations: int) -> Path:
    out = args.out / scenario / f"{optimizer}-seed{seed}"
    if (out / "pareto.json").exists():
        return out
    command = [sys.executable, "-m", "btmg_cli", "learn", scenario, "--backend", args.backend, "--seed", str(seed)]
    command += ["--optimizer", optimizer.removesuffix("-5x"), "--out", str(out), *args.learn_options]
    command += ["--iterations", str(iterations * BUDGET_FACTORS[optimizer])]
    command += ["--fresh-seeds"] if args.fresh_seeds else []
    command += ["--resume"] if (out / "config.json").exists() else []
    subprocess.run(command, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    return out


def seeds_used(out: Path) -> set[int]:
    used = set()
    for name in ("evaluations.jsonl", "heldout.jsonl"):
        for line in (out / name).read_text().splitlines() if (out / name).exists() else []:
            used |= {episode["seed"] for episode in json.loads(line)["episodes"]}
    return used


def fresh_summary(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    successes = sum(bool(e["success"]) for e in episodes)
    low, high = wilson_interval(successes, len(episodes))
    return {
        "successes": successes,
        "episodes": len(episodes),
        "low": low,
        "high": high,
        "contact_force_integral": statistics.fmean(e["contact_force_integral"] for e in episodes),
        "insertion_reward": statistics.fmean(e["insertion_reward"] for e in episodes),
    }


def spread(values: list[float]) -> str:
    if len(values) < 2:
        return f"{values[0]:.4g}" if values else "-"
    q = statistics.quantiles(values, n=4)
    return f"{statistics.median(values):.4g} (IQR {q[0]:.4g}-{q[2]:.4g})"


def describe(best: dict[str, Any] | None) -> str:
    if best is None:
        return "no successful policy"
    if best["proposed_by"] == "hand-set":
        return "the hand-set parameters (nothing learned beat them)"
    return ", ".join(f"{name} {value:.3g}" for name, value in best["parameters"].items())


def benchmark(args: argparse.Namespace, name: str, pool: ThreadPoolExecutor) -> dict[str, Any]:
    scenario = load_catalogued_scenarios(SCENARIOS)[name]
    runs = [(optimizer, seed) for optimizer in args.optimizers for seed in args.seeds]
    iterations = scenario.learning.iterations
    folders = dict(zip(runs, pool.map(lambda run: learn(args, name, *run, iterations), runs), strict=True))

    seeds = fresh_seeds(0, args.fresh)
    for out in folders.values():
        overlap = seeds_used(out) & set(seeds)
        assert not overlap, f"{out}: fresh seeds {sorted(overlap)} were used in learning"
    policies = {"hand-set": dict(scenario.parameters)}
    picked: dict[tuple[str, int], dict[str, Any]] = {}
    for run, out in folders.items():
        pareto = json.loads((out / "pareto.json").read_text())
        best = None if pareto["best"] is None else pareto["policies"][pareto["best"]]
        picked[run] = {"best": best, "hypervolume": sum(pareto["hypervolume_of_successful"].values())}
        if best is not None:
            policies[f"{run[0]}-seed{run[1]}"] = best["parameters"]
    executor = make_executor(scenario, args.backend, args.jobs)
    try:
        results = executor.map([EpisodeJob(p, s) for p in policies.values() for s in seeds])
        fresh = {policy: fresh_summary([next(results) for _ in seeds]) for policy in policies}
    finally:
        executor.close()

    hand_set = fresh["hand-set"]
    print(f"\n{name} on {args.backend}: {len(seeds)} fresh episodes per policy, the same for all")
    print(f"{'run':>18} {'learning':>9} {'held-out':>18} {'fresh':>18} {'F N s':>7} {'hypervolume':>11}  picked")
    print(f"{'hand-set':>18} {'':>9} {'':>18} {format_rate(hand_set['successes'], hand_set['episodes']):>18}"
          f" {hand_set['contact_force_integral']:>7.1f}")  # fmt: skip
    rows = []
    for (optimizer, seed), entry in picked.items():
        run_name = f"{optimizer}-seed{seed}"
        best = entry["best"]
        row = {"scenario": name, "run": run_name, "optimizer": optimizer, "seed": seed,
               "hypervolume": entry["hypervolume"], "picked": describe(best)}  # fmt: skip
        if best is None:
            row |= {"fresh_successes": 0, "fresh_episodes": len(seeds), "fresh_low": 0.0, "fresh_high": 1.0}
            print(f"{run_name:>18} {'-':>9} {'-':>18} {'no successful policy':>18}")
        else:
            held, f = best["held_out"], fresh[run_name]
            learning = "-" if best["successes"] is None else f"{best['successes']}/{best['evaluations']}"
            row |= {
                "learning": learning,
                "held_out_successes": None if held is None else held["successes"],
                "held_out_episodes": None if held is None else held["evaluations"],
                "fresh_successes": f["successes"],
                "fresh_episodes": f["episodes"],
                "fresh_low": f["low"],
                "fresh_high": f["high"],
                "fresh_contact_force_integral": f["contact_force_integral"],
                "parameters": json.dumps(best["parameters"]),
            }
            held_text = "-" if held is None else format_rate(held["successes"], held["evaluations"])
            print(
                f"{run_name:>18} {learning:>9} {held_text:>18} {format_rate(f['successes'], f['episodes']):>18}"
                f" {f['contact_force_integral']:>7.1f} {entry['hypervolume']:>11.4g}  {describe(best)}"
            )
        rows.append(row)

    comparison: dict[str, Any] = {}
    for optimizer in args.optimizers:
        mine = [r for r in rows if r["optimizer"] == optimizer]
        rates = [r["fresh_successes"] / r["fresh_episodes"] for r in mine]
        volumes = [r["hypervolume"] for r in mine]
        comparison[optimizer] = {"fresh_success": rates, "hypervolume": volumes}
        print(f"{optimizer:>18}: fresh success {spread(rates)}, hypervolume {spread(volumes)} over {len(mine)} seeds")
    for rival in ("random", "random-5x"):
        if {"bo", rival} <= set(args.optimizers) and len(args.seeds) > 1:
            from scipy.stats import mannwhitneyu

            for metric in ("fresh_success", "hypervolume"):
                test = mannwhitneyu(comparison["bo"][metric], comparison[rival][metric], alternative="two-sided")
                comparison[f"bo_against_{rival}_{metric}"] = {"U": float(test.statistic), "p": float(test.pvalue)}
                print(f"bo against {rival}, {metric}: Mann-Whitney U = {test.statistic:.1f}, p = {test.pvalue:.3g}")
    return {"scenario": name, "fresh_seeds": seeds, "hand_set": hand_set, "fresh": fresh, "runs": rows,
            "comparison": comparison}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS))
    parser.add_argument("--backend", default="mujoco")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--optimizers", nargs="+", default=["bo", "random-5x"], choices=sorted(BUDGET_FACTORS))
    parser.add_argument("--fresh", type=int, default=50, help="fresh episodes per policy")
    parser.add_argument("--jobs", type=int, default=2, help="learning runs at once")
    parser.add_argument("--fresh-seeds", action="store_true", help="learn on fresh boxes per evaluation")
    parser.add_argument("--out", type=Path, default=Path("runs/generalization"))
    parser.add_argument("learn_options", nargs="*", help="after --: more btmg learn options")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with ThreadPoolExecutor(args.jobs) as pool:
        scenarios = [benchmark(args, name, pool) for name in args.scenarios]
    rows = [row for entry in scenarios for row in entry["runs"]]
    (args.out / "results.json").write_text(
        json.dumps({"backend": args.backend, "scenarios": scenarios}, indent=2, allow_nan=False) + "\n"
    )
    with (args.out / "runs.csv").open("w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=sorted({key for row in rows for key in row}))
        writer.writeheader()
        writer.writerows(rows)
    print(f"\nwrote {args.out / 'results.json'} and runs.csv")


if __name__ == "__main__":
    main()
