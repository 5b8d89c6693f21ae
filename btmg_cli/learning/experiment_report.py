"""A finished study's report: OUT/report.json, OUT/report.md and OUT/figures/, from its run folders alone.

Contract: `write_report(runner, sessions)` reads every run folder and transfer.jsonl of a
finished study (`experiment.py`) and writes
- per run, the Pareto figure in the paper's style (`plots.plot_pareto`: one colour per
  repetition, successful policies filled, each repetition's front a staircase, units on both
  axes), figures/pareto-<run>.png and .svg;
- the headline table: per scenario and engine, the repetitions that found at least one
  successful policy (the paper's "every repetition" claim, as x/R);
- per run, the picked best with its parameters, learning estimate, held-out success (95%
  Wilson interval) and measured cost, beside the hand-set parameters on the same held-out
  episodes;
- the transfer matrix: each best (and the hand-set parameters) on every engine's fresh
  episodes, with the points it loses against its own engine's held-out success;
- bo against random where both ran: hypervolume per repetition and the best's held-out success,
  with a two-sided Mann-Whitney U test over the repetitions' hypervolumes;
- the wall time of the sessions and the versions of every engine and library.
report.json holds every number of report.md; everything but its "timings" is a pure function
of the study's settings and seeds (a resumed study reports what an uninterrupted one does).
"""

from __future__ import annotations

import json
import platform
import statistics
from typing import Any

from btmg_cli.files.output_files import inside, write_text, writing
from btmg_cli.learning.checkpoint import RunFolder, write_json
from btmg_cli.learning.experiment import RunSpec, StudyRunner
from btmg_cli.learning.success_rates import format_rate, plural, wilson_interval
from btmg_cli.scenarios.catalog import scenario_task


def rate(successes: int, episodes: int) -> dict[str, Any]:
    low, high = wilson_interval(successes, episodes)
    return {"successes": successes, "episodes": episodes, "rate": successes / episodes, "low": low, "high": high}


def _rate_text(entry: dict[str, Any] | None) -> str:
    return "-" if entry is None else format_rate(entry["successes"], entry["episodes"])


def _measured_text(entry: dict[str, Any] | None) -> str:
    return "-" if entry is None else f"{entry['measured']:.1f}"


def run_summary(runner: StudyRunner, run: RunSpec) -> dict[str, Any]:
    folder = runner.run_folder(run)
    pareto = runner.read_pareto(run)
    records = RunFolder.read(folder.evaluations)
    objectives = scenario_task(runner.scenario(run.scenario)).objectives
    config = folder.read_config()
    found = {r["repetition"] for r in records if r["successful"]}
    best = None if pareto["best"] is None else pareto["policies"][pareto["best"]]
    hand_set = pareto["hand_set"]["held_out"]

    def held(entry: dict[str, Any] | None) -> dict[str, Any] | None:
        if entry is None:
            return None
        return rate(entry["successes"], entry["evaluations"]) | {"measured": entry[objectives.measured]}

    return {
        "run": run.name,
        "scenario": run.scenario,
        "backend": run.backend,
        "optimizer": run.optimizer,
        "folder": str(folder.path.relative_to(runner.out)),
        "repetitions": runner.study.repetitions,
        "repetitions_with_a_successful_policy": len(found),
        "successful_policies": sum(bool(p.get("successful", True)) for p in pareto["policies"]),
        "hypervolume_per_repetition": [
            pareto["hypervolume_of_successful"][str(r)] for r in range(runner.study.repetitions)
        ],
        "best": None if best is None else {
            "parameters": best["parameters"],
            "proposed_by": best["proposed_by"],
            "repetition": None if best["repetition"] is None else best["repetition"] + 1,
            "learning": None if best["successes"] is None else rate(best["successes"], best["evaluations"]),
            "held_out": held(best["held_out"]),
            "kept_hand_set": pareto["best_selection"].get("kept_hand_set"),
        },
        "hand_set_on_the_same_held_out_episodes": held(hand_set),
        "measured": objectives.measured,
        "measured_label": objectives.measured_label,
        "evals": config.evals,
        "held_out": config.held_out,
    }  # fmt: skip


def transfer_matrix(runner: StudyRunner, runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    own = {(r["scenario"], r["optimizer"], r["backend"]): r for r in runs}
    rows = []
    for record in runner.transfer_records():
        scenario = runner.scenario(record["scenario"])
        measured = scenario_task(scenario).objectives.measured
        episodes = record["episodes"]
        entry = rate(sum(bool(e["success"]) for e in episodes), len(episodes))
        entry["measured"] = statistics.fmean(e[measured] for e in episodes)
        source = own.get((record["scenario"], record["optimizer"], record["learned_on"]))
        held = None if source is None or source["best"] is None else source["best"]["held_out"]
        rows.append(
            {
                "scenario": record["scenario"],
                "optimizer": record["optimizer"],
                "learned_on": record["learned_on"],
                "evaluated_on": record["evaluated_on"],
                "fresh": entry,
                # percentage points lost against the learned-on engine's own held-out success
                "points_lost": None if held is None else round(100 * (held["rate"] - entry["rate"]), 6),
            }
        )
    return rows


def bo_against_random(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    by_key = {(r["scenario"], r["backend"], r["optimizer"]): r for r in runs}
    rows = []
    for (scenario, backend, optimizer), bo in by_key.items():
        random = by_key.get((scenario, backend, "random"))
        if optimizer != "bo" or random is None:
            continue
        row: dict[str, Any] = {"scenario": scenario, "backend": backend}
        for name, entry in (("bo", bo), ("random", random)):
            volumes = entry["hypervolume_per_repetition"]
            held = None if entry["best"] is None else entry["best"]["held_out"]
            row[name] = {
                "hypervolumes": volumes, "median_hypervolume": statistics.median(volumes), "best_held_out": held,
            }  # fmt: skip
        if len(bo["hypervolume_per_repetition"]) > 1:
            from scipy.stats import mannwhitneyu

            test = mannwhitneyu(bo["hypervolume_per_repetition"], random["hypervolume_per_repetition"])
            row["mann_whitney_hypervolume"] = {"U": float(test.statistic), "p": float(test.pvalue)}
        rows.append(row)
    return rows


def versions(backends: tuple[str, ...]) -> dict[str, str]:
    """From the installed distributions, without importing them (scikit-learn and Ray take seconds)."""
    from importlib.metadata import PackageNotFoundError, version

    from backends import backend_info

    found = {"python": platform.python_version()}
    found |= {package: version(package) for package in ("numpy", "scikit-optimize", "scikit-learn", "matplotlib")}
    for name in backends:
        found[name] = backend_info(name).version
    try:
        found["ray"] = version("ray")
    except PackageNotFoundError:
        pass
    return found


def figures(runner: StudyRunner) -> dict[str, str]:
    from btmg_cli.observation.pareto_plot import plot_pareto

    with writing(runner.out / "figures"):
        (runner.out / "figures").mkdir(exist_ok=True)
    drawn = {}
    for run in runner.study.runs():
        folder = runner.run_folder(run)
        pareto = runner.read_pareto(run)
        objectives = scenario_task(runner.scenario(run.scenario)).objectives
        stem = inside(runner.out / "figures", f"pareto-{run.name}")
        config = folder.read_config()
        budget = f"{config.repetitions} x {config.iterations} x {config.evals}"
        title = f"{run.scenario} on {run.backend}: {run.optimizer}, {budget}"
        plot_pareto(RunFolder.read(folder.evaluations), pareto, objectives, stem, title)
        drawn[run.name] = f"figures/{stem.name}.png"
    return drawn


def build_report(runner: StudyRunner, sessions: list[dict[str, Any]]) -> dict[str, Any]:
    runs = [run_summary(runner, run) for run in runner.study.runs()]
    headline = {
        scenario: {
            r["backend"] + ("" if len(runner.study.optimizers) == 1 else f" ({r['optimizer']})"):
                f"{r['repetitions_with_a_successful_policy']}/{r['repetitions']}"
            for r in runs if r["scenario"] == scenario
        }
        for scenario in runner.study.scenarios
    }  # fmt: skip
    finished = [s for s in sessions if s.get("seconds") is not None]
    return {
        "study": runner.study.to_json(),
        "headline": headline,
        "runs": runs,
        "transfer": transfer_matrix(runner, runs),
        "transfer_seeds": runner.study.transfer_seeds(),
        "bo_against_random": bo_against_random(runs),
        "versions": versions(runner.study.backends),
        "timings": {
            "sessions": sessions,
            "wall_seconds_of_finished_sessions": sum(s["seconds"] for s in finished),
            "interrupted_sessions": len(sessions) - len(finished),
        },
    }


ENGINE_NAMES = {"mujoco": "MuJoCo", "pybullet": "PyBullet", "dart": "DART"}


def listed(names: list[str]) -> str:
    """`a`, `a and b`, `a, b and c`."""
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} and {names[-1]}"


def study_title(study: dict[str, Any]) -> str:
    """What ran, from the study as resolved (the file's settings narrowed by the command line), not
    the file's description, which names the study it was written for."""
    engines = listed([ENGINE_NAMES.get(name, name) for name in study["backends"]])
    return (f"{plural(len(study['scenarios']), 'scenario')}, {plural(study['repetitions'], 'repetition')} per run"
            f" on {engines}")  # fmt: skip


def seeds_note(report: dict[str, Any]) -> str | None:
    """Says, when the counts differ, that transfer and learning episodes are not the same episodes."""
    study = report["study"]
    transfer = study["transfer_episodes"]
    if not transfer or not report["runs"]:
        return None
    evals = sorted({run["evals"] for run in report["runs"] if run.get("evals") is not None})
    held = sorted({run["held_out"] for run in report["runs"] if run.get("held_out") is not None})
    if evals == [transfer] and held in ([transfer], []):
        return None
    counts = f"{plural(transfer, 'fresh episode')} per policy and engine"
    learning = f"{'/'.join(map(str, evals))} per parameter set" if evals else ""
    held_text = f", {'/'.join(map(str, held))} held-out per repetition" if held else ""
    return (f"The transfer matrix runs {counts}, on seeds of their own: never the seeds of the learning"
            f" episodes ({learning}{held_text}), so its success rates are of other episodes than the learning's.")


def markdown(report: dict[str, Any], drawn: dict[str, str]) -> str:
    study = report["study"]
    lines = [f"# Study: {study_title(study)}", ""]
    if study["description"]:
        lines += [f"Experiment file's description: {study['description']}", ""]
    lines += [
        f"Scenarios {', '.join(study['scenarios'])}; engines {', '.join(study['backends'])}; optimizers"
        f" {', '.join(study['optimizers'])}; {plural(study['repetitions'], 'repetition')} per run;"
        f" seed {study['seed']};"
        f" learning settings {json.dumps(study['learning']) if study['learning'] else 'each scenario own'}.",
        "",
        "## Repetitions that found a successful policy",
        "",
    ]
    columns = sorted({column for row in report["headline"].values() for column in row})
    lines += ["| scenario | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for scenario, row in report["headline"].items():
        lines.append(f"| {scenario} | " + " | ".join(row.get(c, "-") for c in columns) + " |")
    lines += ["", "## The picked best of each run, beside the hand-set parameters on the same held-out episodes", ""]
    labels = {r["measured_label"] for r in report["runs"]}
    measured = labels.pop() if len(labels) == 1 else "measured"  # the physical quantity, in its unit
    lines += [
        f"| run | best (repetition, parameters) | learning | held-out | {measured} | hand-set held-out"
        f" | hand-set {measured} |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in report["runs"]:
        best, hand = r["best"], r["hand_set_on_the_same_held_out_episodes"]
        if best is None:
            lines.append(f"| {r['run']} | no successful policy | - | - | - | - | - |")
            continue
        parameters = ", ".join(f"{k} {v:.4g}" for k, v in best["parameters"].items())
        held = best["held_out"]
        kept = ""
        if best["proposed_by"] == "hand-set":
            why = best.get("kept_hand_set")
            kept = " (hand-set: nothing learned beat them" + (f", {why})" if why else ")")
        repetition = "-" if best["repetition"] is None else best["repetition"]
        lines.append(
            f"| {r['run']} | {repetition}: {parameters}{kept} | {_rate_text(best['learning'])}"
            f" | {_rate_text(held)} | {_measured_text(held)} | {_rate_text(hand)} | {_measured_text(hand)} |"
        )
    if report["runs"]:
        what = "; ".join(sorted({f"{r['scenario']}: {r['measured_label']}" for r in report["runs"]}))
        lines += ["", f"{measured}: mean per held-out episode, the physical quantity ({what}); the learning"
                  " minimizes it times the scenario's weight (its weighted cost, in each run's pareto.json).", ""]
    note = seeds_note(report)
    if note:
        lines += [note, ""]
    if report["transfer"]:
        lines += ["## Transfer: each best on every engine's fresh episodes", ""]
        lines += [f"| scenario | policy | evaluated on | success | {measured} | points lost |", "|---" * 6 + "|"]
        for t in report["transfer"]:
            policy = "hand-set" if t["optimizer"] == "hand-set" else f"{t['optimizer']} on {t['learned_on']}"
            lost = "-" if t["points_lost"] is None else f"{t['points_lost']:+.1f}"
            lines.append(
                f"| {t['scenario']} | {policy} | {t['evaluated_on']} | {_rate_text(t['fresh'])}"
                f" | {_measured_text(t['fresh'])} | {lost} |"
            )
        lines += ["", "points lost: the learned-on engine's held-out success rate minus this one, in points.", ""]
    if report["bo_against_random"]:
        lines += ["## bo against random", ""]
        lines += ["| scenario | engine | median hypervolume bo | random | p (Mann-Whitney) |", "|---|---|---|---|---|"]
        for row in report["bo_against_random"]:
            p = row.get("mann_whitney_hypervolume", {}).get("p")
            p_text = "-" if p is None else f"{p:.3g}"
            lines.append(
                f"| {row['scenario']} | {row['backend']} | {row['bo']['median_hypervolume']:.4g}"
                f" | {row['random']['median_hypervolume']:.4g} | {p_text} |"
            )
        lines.append("")
    lines += ["## Pareto fronts", ""]
    lines += [f"![{name}]({path})" for name, path in drawn.items()]
    timings = report["timings"]
    lines += [
        "",
        "## Time and versions",
        "",
        f"Wall time of the finished sessions: {timings['wall_seconds_of_finished_sessions']:.0f} s"
        f" ({timings['interrupted_sessions']} interrupted sessions not counted).",
        "",
        ", ".join(f"{name} {version}" for name, version in report["versions"].items()),
        "",
    ]
    return "\n".join(lines)


def write_report(runner: StudyRunner, sessions: list[dict[str, Any]]) -> dict[str, Any]:
    report = build_report(runner, sessions)
    drawn = figures(runner)
    write_json(runner.out / "report.json", report)
    write_text(runner.out / "report.md", markdown(report, drawn))
    return report
