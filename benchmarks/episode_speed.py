"""Speed of the baseline episode: closed loop against the physics alone, in the same process and run.

Closed loop: the real episode (tree at 10 Hz, controller at 500 Hz, physics at 1 kHz).
Physics alone: the same backend replays the joint torques the closed loop recorded, period by
period, with no controller, no tree and no state refresh. The ratio of the two is what the
Python/compiled control path costs; 1.0 would mean it is free.

    python benchmarks/episode_speed.py [--backend all|dart|mujoco|pybullet] [--seeds 0 1 2] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from backends import BACKENDS, backend_info
from btmg_cli.catalog import load_catalogued_scenarios
from btmg_cli.episode import EpisodeRunner, draw_setup

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios.toml"


def record_torques(runner: EpisodeRunner) -> list[np.ndarray]:
    """Wrap the backend's advance to keep a copy of every torque command of the next episode."""
    torques: list[np.ndarray] = []
    advance = runner.robot.advance

    def recording_advance(joint_torques: np.ndarray, physics_steps: int) -> None:
        torques.append(joint_torques.copy())
        advance(joint_torques, physics_steps)

    runner.robot.advance = recording_advance  # type: ignore[method-assign]
    return torques


def measure(backend: str, seed: int) -> tuple[float, float, float]:
    scenario = load_catalogued_scenarios(SCENARIOS)["baseline"]
    runner = EpisodeRunner(scenario, backend)
    runner.run(seed)  # warm-up: compiled kernel loaded, caches warm
    torques = record_torques(runner)
    start = time.perf_counter()
    result = runner.run(seed)
    closed = time.perf_counter() - start
    del runner.robot.advance  # back to the class method

    robot, substeps = runner.robot, scenario.timing.physics_steps_per_control
    robot.reset(draw_setup(scenario, seed))
    start = time.perf_counter()
    for tau in torques:
        robot.replay(tau, substeps)
    physics = time.perf_counter() - start
    return result.simulated_time, closed, physics


def main() -> None:
    formatter = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=formatter)
    parser.add_argument(
        "--backend", default="all", choices=["all", *sorted(BACKENDS)], help="engine, or all of them"
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--repeats", type=int, default=3, help="runs per seed; the median is reported")
    args = parser.parse_args()
    backends = sorted(BACKENDS) if args.backend == "all" else [args.backend]
    print(f"baseline episode, seeds {args.seeds}, {args.repeats} repeats each")
    print("speeds in simulated seconds per wall second; ratio = closed loop / physics alone")
    print(f"{'engine':>8} {'seed':>4} {'sim s':>6} {'closed x':>9} {'physics x':>10} {'ratio':>6}")
    for backend in backends:
        info = backend_info(backend)
        if not info.available:
            print(f"{backend:>8} unavailable: {info.version}")
            continue
        ratios = []
        for seed in args.seeds:
            runs = [measure(backend, seed) for _ in range(args.repeats)]
            sim = runs[0][0]
            closed = statistics.median(r[1] for r in runs)
            physics = statistics.median(r[2] for r in runs)
            # the ratio is taken within each run (same machine load), then the median
            ratio = statistics.median(r[2] / r[1] for r in runs)
            ratios.append(ratio)
            speeds = f"{sim / closed:>9.1f} {sim / physics:>10.1f} {ratio:>6.2f}"
            print(f"{backend:>8} {seed:>4} {sim:>6.1f} {speeds}")
        print(f"{backend:>8} median ratio {statistics.median(ratios):.2f}")


if __name__ == "__main__":
    main()
