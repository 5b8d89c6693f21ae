"""Do learned policies beat the hand-set defaults on episodes they never saw? And bo random search?

For each optimizer and learning seed, `btmg learn` runs with the scenario's default protocol
(resumed if its folder exists, so an interrupted benchmark continues). Each run's picked best
and the scenario's hand-set defaults then run on the same fresh episodes: seeds of their own
kind, checked to be none of any run's learning or held-out seeds. Printed side by side, per
run: the best's learning estimate, its held-out race result, its fresh inserts with a 95%
Wilson interval and its mean measured contact-force integral; then the defaults on the same
episodes; then, per optimizer, the median and spread over seeds of fresh success and of
hypervolume, and a two-sided Mann-Whitney U test of bo against random.

    python benchmarks/generalization.py [--scenario baseline] [--backend mujoco] [--seeds 0 1 2 3 4]
        [--optimizers bo random] [--fresh 50] [--jobs 2] [--out runs/generalization] [--fresh-seeds]
        [-- extra btmg learn options]

Writes `results.json` and `runs.csv` in --out. Runs with --jobs learning runs at once, one
worker each (a run's results do not depend on how many workers it had).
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

from btmg_cli.catalog import load_catalogued_scenarios  # noqa: E402
from btmg_cli.executors import EpisodeJob, make_executor  # noqa: E402
from btmg_cli.learning import fresh_seeds  # noqa: E402
from btmg_cli.success_rates import format_rate, wilson_interval  # noqa: E402

SCENARIOS = ROOT / "scenarios.toml"


def learn(args: argparse.Namespace, optimizer: str, seed: int) -> Path:
    out = args.out / f"{optimizer}-seed{seed}"
    if (out / "pareto.json").exists():
        return out
    command = [sys.executable, "-m", "btmg_cli.main", "learn", args.scenario, "--backend", args.backend]
    command += ["--optimizer", optimizer, "--seed", str(seed), "--out", str(out), *args.learn_options]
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="baseline")
    parser.add_argument("--backend", default="mujoco")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--optimizers", nargs="+", default=["bo", "random"])
    parser.add_argument("--fresh", type=int, default=50, help="fresh episodes per policy")
    parser.add_argument("--jobs", type=int, default=2, help="learning runs at once")
    parser.add_argument("--fresh-seeds", action="store_true", help="learn on fresh boxes per evaluation")
    parser.add_argument("--out", type=Path, default=Path("runs/generalization"))
    parser.add_argument("learn_options", nargs="*", help="after --: more btmg learn options")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    scenario = load_catalogued_scenarios(SCENARIOS)[args.scenario]

    runs = [(optimizer, seed) for optimizer in args.optimizers for seed in args.seeds]
    with ThreadPoolExecutor(args.jobs) as pool:
        folders = dict(zip(runs, pool.map(lambda run: learn(args, *run), runs), strict=True))

    seeds = fresh_seeds(0, args.fresh)
    for out in folders.values():
        overlap = seeds_used(out) & set(seeds)
        assert not overlap, f"{out}: fresh seeds {sorted(overlap)} were used in learning"
    policies = {"defaults": dict(scenario.parameters)}
    picked: dict[tuple[str, int], dict[str, Any] | None] = {}
    for run, out in folders.items():
        pareto = json.loads((out / "pareto.json").read_text())
        best = None if pareto["best"] is None else pareto["policies"][pareto["best"]]
        picked[run] = {"best": best, "hypervolume": sum(pareto["hypervolume_of_successful"].values())}
        if best is not None:
            policies[f"{run[0]}-seed{run[1]}"] = best["parameters"]
    executor = make_executor(scenario, args.backend, args.jobs)
    try:
        results = executor.map([EpisodeJob(p, s) for p in policies.values() for s in seeds])
        fresh = {name: fresh_summary([next(results) for _ in seeds]) for name in policies}
    finally:
        executor.close()

    defaults = fresh["defaults"]
    print(f"{args.scenario} on {args.backend}: {len(seeds)} fresh episodes per policy, the same for all")
    header = f"{'run':>14} {'learning':>9} {'held-out':>18} {'fresh':>18} {'F N s':>7} {'hypervolume':>11}"
    print(header)
    rows = []
    for (optimizer, seed), entry in picked.items():
        name = f"{optimizer}-seed{seed}"
        best = entry["best"]
        row = {"run": name, "optimizer": optimizer, "seed": seed, "hypervolume": entry["hypervolume"]}
        if best is None:
            row |= {"fresh_successes": 0, "fresh_episodes": len(seeds), "fresh_low": 0.0, "fresh_high": 1.0}
            print(f"{name:>14} {'-':>9} {'-':>18} {'no successful policy':>18}")
        else:
            held = best["held_out"]
            f = fresh[name]
            row |= {
                "learning_successes": best["successes"],
                "learning_episodes": best["evaluations"],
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
                f"{name:>14} {best['successes']:>4}/{best['evaluations']:<4} {held_text:>18}"
                f" {format_rate(f['successes'], f['episodes']):>18} {f['contact_force_integral']:>7.1f}"
                f" {entry['hypervolume']:>11.4g}"
            )
        rows.append(row)
    print(
        f"{'defaults':>14} {'':>9} {'':>18} {format_rate(defaults['successes'], defaults['episodes']):>18}"
        f" {defaults['contact_force_integral']:>7.1f}"
    )

    by_optimizer = {o: [r for r in rows if r["optimizer"] == o] for o in args.optimizers}
    comparison: dict[str, Any] = {}
    for optimizer, mine in by_optimizer.items():
        rates = [r["fresh_successes"] / r["fresh_episodes"] for r in mine]
        volumes = [r["hypervolume"] for r in mine]
        comparison[optimizer] = {"fresh_success": rates, "hypervolume": volumes}
        print(f"{optimizer:>8}: fresh success {spread(rates)}, hypervolume {spread(volumes)} over {len(mine)} seeds")
    if {"bo", "random"} <= set(by_optimizer) and len(args.seeds) > 1:
        from scipy.stats import mannwhitneyu

        for metric in ("fresh_success", "hypervolume"):
            test = mannwhitneyu(comparison["bo"][metric], comparison["random"][metric], alternative="two-sided")
            comparison[f"mann_whitney_{metric}"] = {"U": float(test.statistic), "p": float(test.pvalue)}
            print(f"bo against random, {metric}: Mann-Whitney U = {test.statistic:.1f}, p = {test.pvalue:.3g}")

    (args.out / "results.json").write_text(
        json.dumps(
            {"scenario": args.scenario, "backend": args.backend, "fresh_seeds": seeds, "defaults": defaults,
             "fresh": fresh, "runs": rows, "comparison": comparison},
            indent=2, allow_nan=False,
        ) + "\n"
    )  # fmt: skip
    with (args.out / "runs.csv").open("w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=sorted({key for row in rows for key in row}))
        writer.writeheader()
        writer.writerows(rows)
    print(f"wrote {args.out / 'results.json'} and runs.csv")


if __name__ == "__main__":
    main()
