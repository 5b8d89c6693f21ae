"""Speed of a scenario's episode per engine: closed loop against the physics alone, in the same process and run.

Closed loop: the real episode (tree at 10 Hz, controller at 500 Hz, physics at the scenario's
rate for the engine; MuJoCo runs the control periods compiled, `run_control_periods`).
Physics alone: the same backend replays the joint torques and gripper commands the closed loop
recorded, one `replay` call from Python per period, with no controller, no tree and no state
refresh (that call's own Python, ~2 us, is in it). The ratio of the
two is what the Python/compiled control path costs; 1.0 would mean it is free.

Printed per engine, scenario and seed: simulated seconds per wall second of the closed loop
and of the physics alone, microseconds of wall time per physics step (physics alone), and the
ratio. `--clock cpu` times with the process's CPU time instead of the wall clock: on a loaded
machine it leaves out the time spent waiting for a core.

    python benchmarks/episode_speed.py [--backend all|dart|mujoco|pybullet] [--scenarios baseline ...]
                                       [--seeds 0 1 2] [--repeats 3] [--clock wall|cpu] [--without-contacts]

`--without-contacts` adds the same replay with every collision pair of the world switched off
(`switch_off_contacts`; MuJoCo: every geom's contype and conaffinity 0; PyBullet: every link's
collision mask 0; DART: every pair of body nodes on the collision filter's blacklist): what the engine's dynamics of the
scene's bodies, its broadphase over the same shapes and the adapter's per-step work cost with no
contact at all, which no contact model or solver setting can go below. The grasped objects fall
out of the hands there; the arms replay the same torques.

`--from-run FOLDER` measures the episodes a `btmg learn` run really ran instead (its scenario,
engine, parameters and seeds, `--sample` of them spread evenly over its evaluations.jsonl) and
prints what all of the run's episodes cost at those rates: the closed loop, and the physics
alone, the floor no work outside the engine can go below, per worker for `--workers` workers.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from backends import BACKENDS, backend_info
from backends.robot_interface import RobotBackend
from btmg_cli.scenarios.catalog import load_catalogued_scenarios
from btmg_cli.scenarios.episode import EpisodeRunner, draw_setup

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios.toml"
DEFAULT_SCENARIOS = ("baseline", "static-recovery", "dynamic-recovery", "static-recovery-behavior-change")
CLOCKS: dict[str, Callable[[], float]] = {"wall": time.perf_counter, "cpu": time.process_time}

Period = tuple[np.ndarray, np.ndarray]  # the torques of all arms and the gripper force of each


def record_periods(runner: EpisodeRunner, seed: int, parameters: dict[str, float] | None) -> list[Period]:
    """Every control period's commands of one episode (an `after_period` hook: that episode takes
    the reference loop, so it is recorded apart from the timed one)."""
    periods: list[Period] = []
    def record(robot: RobotBackend) -> None:
        periods.append((runner.torques.copy(), robot.gripper_force.copy()))

    runner.run(seed, parameters, after_period=record)
    return periods


def measure(
    backend: str,
    scenario_name: str,
    seed: int,
    clock: Callable[[], float],
    parameters: dict[str, float] | None = None,
    scenarios: Path = SCENARIOS,
    without_contacts: bool = False,
) -> tuple[float, int, float, float, float | None]:
    """(simulated s, physics steps, closed-loop s, physics-alone s, physics alone without contacts s
    or None) of one episode."""
    scenario = load_catalogued_scenarios(scenarios)[scenario_name]
    runner = EpisodeRunner(scenario, backend)
    periods = record_periods(runner, seed, parameters)  # also the warm-up: compiled code loaded, caches warm
    runner.run(seed, parameters)  # the compiled control loop's warm-up (MuJoCo)
    start = clock()
    result = runner.run(seed, parameters)
    closed = clock() - start

    robot, substeps = runner.robot, runner.timing.physics_steps_per_control

    def replay(contacts: bool) -> float:
        robot.reset(draw_setup(scenario, seed))
        if not contacts:
            robot.switch_off_contacts()  # until the next reset
        start = clock()
        for torques, grip in periods:
            robot.gripper_force[:] = grip
            robot.replay(torques, substeps)
        return clock() - start

    physics = replay(contacts=True)
    free = replay(contacts=False) if without_contacts else None
    return result.simulated_time, len(periods) * substeps, closed, physics, free


def measure_run(folder: Path, sample: int, workers: int, clock: Callable[[], float]) -> None:
    """The episodes of a learning run, sampled: what the run's episodes cost in the closed loop and in physics."""
    config = json.loads((folder / "config.json").read_text())
    episodes = [e for line in (folder / "evaluations.jsonl").open() for e in json.loads(line)["episodes"]]
    chosen = [episodes[round(i * (len(episodes) - 1) / max(sample - 1, 1))] for i in range(min(sample, len(episodes)))]
    print(f"{folder}: {config['scenario']} on {config['backend']}, {len(episodes)} episodes, {len(chosen)} measured")
    print(f"{'seed':>10} {'success':>7} {'sim s':>6} {'closed s':>9} {'physics s':>10} {'us/step':>8} {'ratio':>6}")
    closed_total = physics_total = 0.0
    for episode in chosen:
        sim, steps, closed, physics, _ = measure(
            config["backend"], config["scenario"], episode["seed"], clock, episode["parameters"],
            Path(config["scenarios_file"]),
        )  # fmt: skip
        closed_total, physics_total = closed_total + closed, physics_total + physics
        print(f"{episode['seed']:>10} {episode['success']!s:>7} {sim:>6.1f} {closed:>9.3f} {physics:>10.3f}"
              f" {physics / steps * 1e6:>8.1f} {physics / closed:>6.2f}", flush=True)  # fmt: skip
    per_closed, per_physics = closed_total / len(chosen), physics_total / len(chosen)
    print(f"per episode: closed loop {per_closed:.3f} s, physics alone {per_physics:.3f} s")
    share = len(episodes) / workers
    print(f"all {len(episodes)} episodes on {workers} workers: closed loop {per_closed * share:.0f} s,"
          f" physics alone (the floor) {per_physics * share:.0f} s")  # fmt: skip


def main() -> None:
    formatter = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=formatter)
    parser.add_argument("--backend", default="all", choices=["all", *sorted(BACKENDS)], help="engine, or all of them")
    parser.add_argument("--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS), help="scenario names")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--repeats", type=int, default=3, help="runs per seed; the median is reported")
    parser.add_argument("--clock", default="wall", choices=sorted(CLOCKS), help="wall clock or process CPU time")
    parser.add_argument(
        "--without-contacts", action="store_true", help="also replay with every collision pair switched off"
    )
    parser.add_argument("--from-run", type=Path, help="a `btmg learn` output folder: measure its episodes")
    parser.add_argument("--sample", type=int, default=20, help="with --from-run: episodes measured")
    parser.add_argument("--workers", type=int, default=2, help="with --from-run: workers the totals are shared by")
    args = parser.parse_args()
    clock = CLOCKS[args.clock]
    if args.from_run is not None:
        measure_run(args.from_run, args.sample, args.workers, clock)
        return
    backends = sorted(BACKENDS) if args.backend == "all" else [args.backend]
    print(f"scenarios {args.scenarios}, seeds {args.seeds}, {args.repeats} repeats each, {args.clock} clock")
    print("speeds in simulated seconds per second; us/step = physics alone, per step of 'dt ms' (the scenario's")
    print("step on that engine); us/ms = the same per simulated ms; ratio = closed loop / physics alone")
    if args.without_contacts:
        print("no contact x, its us/step = physics alone with every collision pair switched off")
    header = f"{'engine':>8} {'scenario':>32} {'seed':>4} {'sim s':>6} {'closed x':>9} {'physics x':>10}"
    free_header = f" {'no contact x':>12} {'us/step':>8}" if args.without_contacts else ""
    print(f"{header} {'dt ms':>5} {'us/step':>8} {'us/ms':>6} {'ratio':>6}{free_header}")
    for backend in backends:
        info = backend_info(backend)
        if not info.available:
            print(f"{backend:>8} unavailable: {info.version}")
            continue
        print(f"{backend:>8} release {info.version}")
        for scenario_name in args.scenarios:
            ratios = []
            for seed in args.seeds:
                runs = [
                    measure(backend, scenario_name, seed, clock, without_contacts=args.without_contacts)
                    for _ in range(args.repeats)
                ]
                sim, steps = runs[0][0], runs[0][1]
                closed = statistics.median(r[2] for r in runs)
                physics = statistics.median(r[3] for r in runs)
                # the ratio is taken within each run (same machine load), then the median
                ratio = statistics.median(r[3] / r[2] for r in runs)
                ratios.append(ratio)
                dt_ms = sim / steps * 1e3
                per_step = f"{dt_ms:>5.1f} {physics / steps * 1e6:>8.1f} {physics / sim * 1e3:>6.1f}"
                speeds = f"{sim / closed:>9.1f} {sim / physics:>10.1f} {per_step} {ratio:>6.2f}"
                free_columns = ""
                if args.without_contacts:
                    free = statistics.median(r[4] for r in runs)
                    free_columns = f" {sim / free:>12.1f} {free / steps * 1e6:>8.1f}"
                print(f"{backend:>8} {scenario_name:>32} {seed:>4} {sim:>6.1f} {speeds}{free_columns}", flush=True)
            print(f"{backend:>8} {scenario_name:>32} median ratio {statistics.median(ratios):.2f}", flush=True)


if __name__ == "__main__":
    main()
