"""The `btmg` command line: run scenarios (optionally logging every status change of the tree),
show what the registries hold, and trees as files (`btmg tree`, `tree_command.py`).

Bad input (scenario file, --param, --backend) ends with one line on stderr naming the file or
option, the key and what was expected, and exit code 2; tracebacks are for bugs only.
"""

from __future__ import annotations

import errno
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.table import Table
from typer.exceptions import TyperException

from backends import BACKENDS, DEFAULT_BACKEND, BackendUnavailable, backend_info
from backends.cameras import CAMERAS, DEFAULT_CAMERA
from backends.offscreen_gl import OffscreenGLUnavailable, choose_offscreen_gl
from backends.scene import SceneDescription
from btmg_cli.commands.common import (
    AddressOption,
    ExecutorOption,
    ScenariosOption,
    WorkersOption,
    at_most,
    check_backend,
    check_episode_seeds,
    check_executor,
    check_output_file,
    check_output_folder,
    console,
    errors,
    fail,
    load_scenario,
)
from btmg_cli.commands.experiment import experiment_command
from btmg_cli.commands.learn import learn_command, objectives_help, warning
from btmg_cli.commands.progress import ProgressDisplay, enabled
from btmg_cli.commands.tables import show_table
from btmg_cli.commands.tree import tree_app
from btmg_cli.commands.tree_display import render
from btmg_cli.execution.executors import EXECUTORS, ExecutorUnavailable
from btmg_cli.execution.progress import Step, episode_clock
from btmg_cli.files.limits import MAX_COUNT, MAX_SEED
from btmg_cli.files.output_files import (
    STANDARD_OUTPUT,
    OutputError,
    guard_stdout,
    inside,
    meaning,
    silence_stdout,
    write_json,
    write_stdout,
)
from btmg_cli.learning.learned import learned_elsewhere, read_learned_parameters, read_recovery_history
from btmg_cli.learning.success_rates import format_rate
from btmg_cli.observation.engine_comparison import Comparison, compare, held_results, write
from btmg_cli.observation.groot2 import (
    DEFAULT_ADDRESS,
    DEFAULT_PORT,
    MAX_PORT,
    WAIT_FOR_CLIENT,
    Groot2BindError,
    Groot2Publisher,
    Groot2Unavailable,
)
from btmg_cli.observation.tick_log import TickLog
from btmg_cli.observation.trace import FIGURE_SUFFIXES, trace_episode, write_trace
from btmg_cli.observation.video import FrameRecorder, VideoError, check_video_path, parse_size, video_paths
from btmg_cli.observation.viewer import EpisodeViewer, ViewerUnavailable, check_display
from btmg_cli.observation.watch import EpisodeWatch, check_camera, frame_renderer, write_comparison_videos
from btmg_cli.scenarios.catalog import (
    BUNDLED_SCENARIOS,
    load_catalogued_scenarios,
    scenario_specs,
    tree_file_problems,
    with_recoveries,
)
from btmg_cli.scenarios.checking import ScenarioError
from btmg_cli.scenarios.episode import EpisodeResult, EpisodeRunner, parameters_the_file_fixes
from btmg_cli.scenarios.loader import parse_param_overrides
from btmg_cli.scenarios.model import Scenario
from recovery import RECOVERIES
from skills.conditions import CONDITIONS
from skills.recovery_history import HistoryError
from skills.registry import SKILLS
from skills.task import Task

CameraOption = Annotated[
    str, typer.Option(help=f"The video's camera: {', '.join(CAMERAS)} (--viewer: its first view).")
]
FpsOption = Annotated[int, typer.Option(min=1, max=120, help="Video frames per simulated second.")]
SizeOption = Annotated[str, typer.Option(help="Video size in pixels, WIDTHxHEIGHT (per engine side by side).")]

if TYPE_CHECKING:  # it imports mujoco, which must wait for choose_offscreen_gl
    from backends.scene_renderer import FrameRenderer


def _flags_without_a_type() -> None:
    """typer 0.29 shows every flag with a value type (`--version <bool>`), as if it took a value;
    a flag (`--json`, `--version`, `--common-seeds/--fresh-seeds`) shows no type, as before."""
    from typer.core import TyperOption

    shown = TyperOption.display_type_rich
    if getattr(shown, "flag_aware", False):
        return

    def display_type_rich(self: TyperOption, ctx: Any) -> str | None:  # a click.Context (typer bundles click)
        return None if self.is_flag else shown(self, ctx)

    display_type_rich.flag_aware = True  # type: ignore[attr-defined]
    TyperOption.display_type_rich = display_type_rich  # type: ignore[method-assign]


_flags_without_a_type()

app = typer.Typer(
    help="Behavior Trees and Motion Generators: robot skills and recoveries on physics engines.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def print_version(value: bool) -> None:
    if value:
        from importlib.metadata import PackageNotFoundError, version

        try:
            installed = version("btmg")
        except PackageNotFoundError:  # run from a checkout that was never installed
            installed = "(not installed)"
        console.print(f"btmg {installed}", markup=False, highlight=False)
        raise typer.Exit()


@app.callback()
def options(
    show_version: Annotated[
        bool, typer.Option("--version", callback=print_version, is_eager=True, help="Print btmg's version and exit.")
    ] = False,
) -> None:
    """Behavior Trees and Motion Generators: robot skills and recoveries on physics engines."""


@app.command()
def run(
    context: typer.Context,
    scenario: Annotated[str, typer.Argument(help="Scenario name from the scenario file, e.g. baseline.")],
    backend: Annotated[str, typer.Option(help=f"Physics engine: {', '.join(sorted(BACKENDS))}.")] = DEFAULT_BACKEND,
    seed: Annotated[
        int, typer.Option(min=0, callback=at_most(MAX_SEED), help="Seed of the first episode; episode i uses seed + i.")
    ] = 0,
    episodes: Annotated[int, typer.Option(min=1, callback=at_most(MAX_COUNT), help="Number of episodes.")] = 1,
    param: Annotated[
        list[str] | None, typer.Option(help="Override a parameter: name=value (SI units). Repeatable.")
    ] = None,
    params: Annotated[
        Path | None, typer.Option(help="A learned pareto.json to take the parameters from.")
    ] = None,
    pick: Annotated[
        str | None, typer.Option(help="With --params: the candidate's index in the file, or best [default: best].")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the results as JSON only.")] = False,
    without_recovery: Annotated[
        bool, typer.Option("--without-recovery", help="Run the skill alone, without the recovery subtrees.")
    ] = False,
    recoveries: Annotated[
        str | None,
        typer.Option(
            help='The recoveries instead of the scenario\'s: "auto" (a planner picks among every one the scene can'
            " run) or names separated by commas."
        ),
    ] = None,
    recovery_history: Annotated[
        Path | None,
        typer.Option(
            help="A recovery_history.json the planner orders its choices by (read if it exists), updated after"
            " every episode."
        ),
    ] = None,
    trace: Annotated[
        Path | None,
        typer.Option(
            "--trace",
            help="Folder for each episode's per-tick time series: <scenario>-<backend>-seed<S>.csv and .json"
            " (columns' units, the episode's result).",
        ),
    ] = None,
    plot: Annotated[
        Path | None,
        typer.Option(
            "--plot",
            help="Figure of each episode against time, out.png or out.svg (several episodes: out-seed<S>.png).",
        ),
    ] = None,
    tick_log: Annotated[
        Path | None, typer.Option("--tick-log", help="Write every status change of every node, as JSON lines.")
    ] = None,
    btlog: Annotated[
        Path | None, typer.Option("--btlog", help="Write the same as BehaviorTree.CPP's FileLogger2 .btlog (Groot2).")
    ] = None,
    video: Annotated[
        Path | None,
        typer.Option(help="Write a video of the episode, .mp4 or .gif; with --episodes N, NAME-seed<S>.mp4 for each."),
    ] = None,
    camera: CameraOption = DEFAULT_CAMERA,
    fps: FpsOption = 30,
    size: SizeOption = "640x480",
    viewer: Annotated[
        bool, typer.Option("--viewer", help="Watch in MuJoCo's viewer (a display): live on mujoco, else replayed.")
    ] = False,
    speed: Annotated[
        float, typer.Option(min=0.01, max=100.0, help="With --viewer or --groot2: times real time.")
    ] = 1.0,
    groot2: Annotated[
        bool,
        typer.Option(
            "--groot2",
            help="Serve the running tree and its status changes to Groot2 and btview (BT.CPP's Groot2 protocol,"
            f" on 127.0.0.1), the episodes at --speed times real time, after up to {WAIT_FOR_CLIENT:g} s for a client.",
        ),
    ] = False,
    groot2_port: Annotated[
        int, typer.Option(min=1, max=MAX_PORT, help="With --groot2: its request port (PORT+1 publishes).")
    ] = DEFAULT_PORT,
    groot2_address: Annotated[
        str, typer.Option(help="With --groot2: the address it binds; 0.0.0.0 for every interface.")
    ] = DEFAULT_ADDRESS,
    scenarios: ScenariosOption = BUNDLED_SCENARIOS,
) -> None:
    """Run episodes of a scenario and show the tree's final statuses and the results."""
    shown = context.with_resource(ProgressDisplay(enabled(as_json), transient=True))
    shown(Step("episodes", 0, None, note=f"loading {scenario}"))
    logs = [(option, path) for option, path in (("--tick-log", tick_log), ("--btlog", btlog)) if path is not None]
    if logs and episodes > 1:
        fail(f"{logs[0][0]}: logs one episode; expected --episodes 1, got {episodes}")
    for option, path in logs:
        check_output_file(path, option, ".btlog" if option == "--btlog" else None)
    chosen = load_scenario(scenarios, scenario, [])
    if recoveries is not None:
        try:
            chosen = with_recoveries(chosen, recoveries)
        except ScenarioError as error:
            fail(str(error))
    history = None
    if recovery_history is not None:
        try:
            history = read_recovery_history(recovery_history)
        except HistoryError as error:
            fail(str(error))
        try:
            history.save(recovery_history)  # before any work: the file can be written
        except OSError as error:
            fail(f"--recovery-history {recovery_history}: cannot write it ({error.strerror or error}); expected a file")
    if pick is not None and params is None:
        fail(f"--pick {pick}: picks a candidate of a learned pareto.json; expected --params FILE with it")
    if params is not None:
        try:
            learned = read_learned_parameters(params, pick or "best", scenario_specs(chosen))
        except ScenarioError as error:
            fail(str(error))
        chosen = chosen.with_parameters(learned)
        for where in learned_elsewhere(params, chosen.name, backend):
            errors.print(f"warning: {params} was learned {where}", markup=False, highlight=False, soft_wrap=True)
    try:
        chosen = chosen.with_parameters(parse_param_overrides(param or [], scenario_specs(chosen)))
    except ScenarioError as error:
        fail(str(error))
    seeds = check_episode_seeds(seed, episodes)
    try:
        paths = video_paths(video, seeds) if video is not None else []
        width, height = parse_size(size, check_video_path(video)) if video is not None else (0, 0)
        check_camera(camera)
        if viewer:
            check_display()
        if video is not None:
            choose_offscreen_gl()  # before anything imports mujoco (check_backend imports the backend)
    except (VideoError, ViewerUnavailable, OffscreenGLUnavailable) as error:
        fail(str(error))
    if chosen.tree_file is not None:
        if without_recovery:
            fail(f"--without-recovery: scenario {chosen.name} runs the tree of {chosen.tree_file}, which has no "
                 "version without recovery")  # fmt: skip
        found = tree_file_problems(chosen, chosen.parameters)  # the parameters its references read may be new
        if found:
            fail(found[0])
        overridden = [item.partition("=")[0].strip() for item in param or []]
        fixed = parameters_the_file_fixes(chosen, overridden)
        if fixed:
            errors.print(f"warning: {chosen.tree_file} writes {', '.join(fixed)} as values (a port reads a parameter "
                         "as {name}): --param changes nothing its nodes do", markup=False, highlight=False,
                         soft_wrap=True)  # fmt: skip
    check_backend(backend)
    if trace is not None:
        check_output_folder(trace, "--trace")
    if plot is not None:
        check_plot_path(plot)
    duration = chosen.episode_duration
    shown(Step("episodes", 0, len(seeds) * duration, "sim s", f"building the {backend} model"))
    try:
        runner = EpisodeRunner(chosen, backend, with_recovery=not without_recovery, recovery_history=history)
    except BackendUnavailable as error:
        fail(str(error))
    renderer = renderer_or_fail(runner.scene, width, height) if video is not None else None
    watcher: EpisodeViewer | None = None
    if viewer:
        from backends.scene_renderer import SceneModel, read_poses

        try:
            watcher = EpisodeViewer(SceneModel(runner.scene), CAMERAS[camera], speed)
        except ViewerUnavailable as error:
            fail(str(error))
        watcher.show(read_poses(runner.robot))  # the nominal episode, until the first one starts
    notes = errors if as_json else console  # stdout holds the JSON alone
    if watcher is not None and backend != "mujoco":
        notes.print(f"the viewer replays each episode once it has run on {backend}", markup=False, highlight=False)
    log = TickLog(chosen.name) if logs else None
    on_tree = None if log is None else log.attach
    if groot2:
        try:
            publisher = Groot2Publisher(chosen.name, groot2_port, groot2_address, speed, WAIT_FOR_CLIENT)
        except (Groot2BindError, Groot2Unavailable) as error:
            fail(f"--groot2: {error}")
        context.call_on_close(publisher.close)  # also after an error or Ctrl-C
        notes.print(publisher.notice(), markup=False, highlight=False, soft_wrap=True)
        on_tree = publisher.watching(on_tree)
    results, written = [], []
    shown.compile_notice()
    for index, (episode_seed, video_path) in enumerate(zip(seeds, paths or [None] * len(seeds), strict=True)):
        watch = EpisodeWatch(runner, renderer, watcher, fps)
        what = f"episode {index + 1}/{len(seeds)}, seed {episode_seed}"
        clock = episode_clock(shown, "episodes", index, len(seeds), duration, what)
        shown(Step("episodes", index * duration, len(seeds) * duration, "sim s", what))  # before it ticks
        if trace is None and plot is None:
            result = runner.run(episode_seed, on_tree=on_tree, after_period=watch.hook, after_tick=clock)
        else:
            recorded = trace_episode(
                runner, episode_seed, on_tree=on_tree, after_period=watch.hook, after_tick=clock
            )
            assert recorded.result is not None
            result = recorded.result
            if trace is not None:
                written += write_trace(recorded, trace)
            if plot is not None:
                from btmg_cli.observation.trace_plot import plot_trace  # matplotlib only when a figure is asked for

                figure = plot if episodes == 1 else inside(plot.parent, f"{plot.stem}-seed{episode_seed}{plot.suffix}")
                plot_trace(recorded, figure)
                written.append(figure)
        results.append(result)
        shown(Step("episodes", (index + 1) * duration, len(seeds) * duration, "sim s", what))
        written += watch.finish(result, video_path, camera, lambda line: notes.print(line, markup=False), shown)
        if history is not None and recovery_history is not None:
            write_json(recovery_history, history.to_json())  # after every episode: a killed run keeps what it learned
    shown.stop()
    if groot2:
        publisher.finish()  # a watching client sees the final statuses first
    if log is not None:
        if tick_log is not None:
            log.write_jsonl(tick_log)
        if btlog is not None:
            log.write_btlog(btlog)
        written += [path for _, path in logs]
    if as_json:
        payload = {
            "scenario": chosen.name,
            "backend": backend,
            "engine_version": backend_info(backend).version,
            "parameters": chosen.parameters,
            "episodes": [result.to_json() for result in results],
        }
        write_stdout(json.dumps(payload, indent=2, allow_nan=False) + "\n")
    else:
        print_run(chosen, backend, runner, results)
        if log is not None:
            console.print(f"tick log: {len(log.transitions)} status changes", markup=False, highlight=False)
        for path in written:
            console.print(f"wrote {path}", markup=False, highlight=False, soft_wrap=True)
    if watcher is not None and watcher.is_open:
        notes.print("close the viewer's window to end", markup=False, highlight=False)
        watcher.wait_closed()


def renderer_or_fail(scene: SceneDescription, width: int, height: int) -> FrameRenderer:
    """The offscreen renderer of `scene`'s videos, or the one-line error of a missing OpenGL."""
    try:
        return frame_renderer(scene, width, height)
    except OffscreenGLUnavailable as error:
        fail(str(error))


def print_run(chosen: Scenario, backend: str, runner: EpisodeRunner, results: list[EpisodeResult]) -> None:
    console.print(f"[bold]{chosen.name}[/] on [bold]{backend}[/]: {chosen.description}")
    console.print(
        "parameters: " + ", ".join(f"{name} = {value:g}" for name, value in chosen.parameters.items())
    )
    if runner.tree is not None:
        last = results[-1].seed
        console.print(f"tree of the last episode (seed {last}):" if len(results) > 1 else f"tree (seed {last}):")
        console.print(render(runner.tree.root, show_ticks=True))
    print_results(results, runner.task)


def check_plot_path(path: Path) -> None:
    """Before any work: --plot names a .png or .svg file in a folder that is, or can be made, writable."""
    if path.is_dir():
        fail(f"--plot {path}: is a folder; expected a file name ending in .png or .svg")
    if path.suffix.lower() not in FIGURE_SUFFIXES:
        found = f"unknown suffix {path.suffix!r}" if path.suffix else "no suffix"
        fail(f"--plot {path}: {found}; expected a file name ending in .png or .svg")
    check_output_folder(path.parent, "--plot")


def results_table(results: list[EpisodeResult], task: Task) -> Table:
    verb = task.objectives.success_verb
    done = sum(r.success for r in results)
    table = Table(
        title="episodes", caption=f"{verb} in {format_rate(done, len(results))} (95% Wilson interval)"
    )
    for column in ("seed", verb, "t s", *(c.header for c in task.result_columns)):
        table.add_column(column, justify="right")
    for r in results:
        table.add_row(
            str(r.seed),
            "[green]yes[/]" if r.success else "[red]no[/]",
            "-" if r.time_to_success is None else f"{r.time_to_success:.1f}",
            *(column.show(r.measurements) for column in task.result_columns),
        )
    return table


def print_results(results: list[EpisodeResult], task: Task) -> None:
    show_table(console, results_table(results, task))
    verb = task.objectives.success_verb
    console.print(f"{verb}: the episode succeeded; t: when; {task.result_legend}", style="dim")
    for r in results:
        if r.decisions:
            console.print(f"seed {r.seed}, decisions:", markup=False, highlight=False)
            for decision in r.decisions:
                console.print(f"  {decision}", markup=False, highlight=False, soft_wrap=True)
        if r.failure_reason:
            console.print(f"seed {r.seed}: {r.failure_reason}", markup=False, highlight=False, soft_wrap=True)


app.command("learn", epilog=objectives_help())(learn_command)
app.command("experiment")(experiment_command)
app.add_typer(tree_app, name="tree")


@app.command("compare-backends")
def compare_backends(
    context: typer.Context,
    scenario: Annotated[str, typer.Argument(help="Scenario name from the scenario file, e.g. baseline.")],
    backends: Annotated[str, typer.Option(help="Comma-separated engines to compare.")] = ",".join(
        sorted(BACKENDS)
    ),
    episodes: Annotated[
        int, typer.Option(min=1, callback=at_most(MAX_COUNT), help="Episodes per engine (seeds seed .. seed+N-1).")
    ] = 10,
    seed: Annotated[int, typer.Option(min=0, callback=at_most(MAX_SEED), help="Seed of the first episode.")] = 0,
    param: Annotated[
        list[str] | None, typer.Option(help="Override a parameter: name=value (SI units). Repeatable.")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the comparison as JSON only.")] = False,
    out: Annotated[
        Path | None,
        typer.Option(help="Folder for episodes.csv, episodes.jsonl and summary.json (refused if it holds them)."),
    ] = None,
    replace: Annotated[
        bool, typer.Option("--replace", help="With --out: replace the results of an earlier comparison there.")
    ] = False,
    workers: WorkersOption = None,
    executor: ExecutorOption = "local",
    address: AddressOption = None,
    video: Annotated[
        Path | None,
        typer.Option(help="Folder for one video per seed, SCENARIO-seed<S>.mp4: the engines side by side."),
    ] = None,
    camera: CameraOption = DEFAULT_CAMERA,
    fps: FpsOption = 30,
    size: SizeOption = "640x480",
    scenarios: ScenariosOption = BUNDLED_SCENARIOS,
) -> None:
    """Run the same parameters and seeds on several engines and show how far they agree."""
    shown = context.with_resource(ProgressDisplay(enabled(as_json), transient=True))
    shown(Step("all engines", 0, None, note=f"loading {scenario}"))
    check_executor(executor, address)
    chosen = load_scenario(scenarios, scenario, param or [])
    names = [name.strip() for name in backends.split(",") if name.strip()]
    unknown = [name for name in names if name not in BACKENDS]
    if unknown or not names:
        fail(f"--backends {backends}: expected a comma-separated subset of {', '.join(sorted(BACKENDS))}")
    seeds = check_episode_seeds(seed, episodes)
    if replace and out is None:
        fail("--replace: replaces the results in --out; expected --out DIR with it")
    if out is not None:
        held = held_results(out) if out.is_dir() else []
        if held and not replace:
            fail(f"--out {out}: holds an earlier comparison ({', '.join(held)}); pass --replace to overwrite it"
                 " or choose another folder")  # fmt: skip
        check_output_folder(out, "--out")
    renderer = None
    if video is not None:
        if (workers or 1) > 1 or not EXECUTORS[executor].in_process:
            fail(
                f"--video {video}: the episodes are recorded in this process; use it with --workers 1 and"
                " --executor local"
            )
        try:
            width, height = parse_size(size)
            check_camera(camera)
            choose_offscreen_gl()
        except (VideoError, OffscreenGLUnavailable) as error:
            fail(str(error))
        check_output_folder(video, "--video")
        renderer = renderer_or_fail(chosen.scene_description, width, height)
    recorders: dict[tuple[str, int], FrameRecorder] = {}

    def record(runner: EpisodeRunner, episode_seed: int) -> FrameRecorder:
        recorders[runner.robot.name, episode_seed] = recorder = FrameRecorder(runner, fps)
        return recorder

    if not as_json:
        console.print(
            f"[bold]{chosen.name}[/]: {len(seeds)} episodes per engine, seeds {seeds[0]}..{seeds[-1]}"
        )
    watch = record if renderer is not None else None
    done: dict[str, float] = {}

    def on_progress(step: Step) -> None:  # each engine's line, and one for them all
        if step.task in names:
            done[step.task] = step.done
            shown(Step("all engines", sum(done.values()), len(names) * len(seeds), "episodes", step.task))
        shown(step)

    on_progress(Step(names[0], 0, len(seeds), "episodes", "starting"))
    shown.compile_notice()
    try:
        comparison = compare(
            chosen, names, seeds, workers, watch, executor, address, on_worker_lost=warning, on_progress=on_progress
        )
    except ExecutorUnavailable as error:
        fail(str(error))
    written = write(comparison, out) if out is not None else []
    if video is not None and renderer is not None and comparison.episodes:
        written += write_comparison_videos(comparison, recorders, renderer, video, camera, fps, shown)
    shown.stop()
    if as_json:
        write_stdout(json.dumps(comparison.to_json(), indent=2, allow_nan=False) + "\n")
        return
    for name, reason in comparison.unavailable.items():
        console.print(f"[yellow]{name} unavailable:[/] {reason}")
    if comparison.summaries:
        show_table(console, comparison_table(comparison))
    if len(comparison.summaries) > 1:
        show_table(console, differences_table(comparison))
    for path in written:
        console.print(f"wrote {path}")


def comparison_table(comparison: Comparison) -> Table:
    table = Table(
        title=f"{comparison.scenario} on each engine (same parameters, same seeds)",
        caption="success rate: successful episodes of all, with the 95% Wilson interval",
    )
    table.add_column("metric")
    for summary in comparison.summaries:
        table.add_column(f"{summary.backend} {summary.engine_version}", justify="right")
    for metric, label in comparison.metric_labels().items():
        cells = []
        for summary in comparison.summaries:
            value = summary.value(metric)
            if metric == "success_rate":
                cells.append(summary.success_text())
            else:
                cells.append("-" if value is None else comparison.show(metric, value))
        table.add_row(label, *cells)
    return table


def differences_table(comparison: Comparison) -> Table:
    table = Table(title="largest pairwise differences")
    for column in ("metric", "engines", "difference"):
        table.add_column(column, justify="right" if column == "difference" else "left")
    for difference in comparison.largest_differences():
        table.add_row(
            comparison.metric_labels()[difference.metric],
            f"{difference.first} vs {difference.second}",
            comparison.show(difference.metric, difference.difference),
        )
    return table


@app.command("list")
def list_registries(scenarios: ScenariosOption = BUNDLED_SCENARIOS) -> None:
    """Show the scenarios, backends and skills with their learnable parameters."""
    try:
        notes: list[str] = []
        loaded = load_catalogued_scenarios(scenarios, on_note=notes.append)
    except ScenarioError as error:
        fail(str(error))
    layered = "" if scenarios.resolve() == BUNDLED_SCENARIOS else f" over the bundled {BUNDLED_SCENARIOS}"
    table = Table(title=f"scenarios ({scenarios}{layered})", caption="; ".join(f"note: {n}" for n in notes) or None)
    table.add_column("name", no_wrap=True)
    for column in ("skill", "scene", "recoveries", "description"):
        table.add_column(column, overflow="fold")
    for s in loaded.values():
        named = ", ".join(s.recoveries) or "-"
        table.add_row(s.name, s.skill, s.scene, f"auto: {named}" if s.auto_recoveries else named, s.description)
    show_table(console, table)

    table = Table(title="backends")
    table.add_column("name", no_wrap=True)
    for column in ("available", "engine version / reason"):
        table.add_column(column, overflow="fold")
    for name in BACKENDS:
        info = backend_info(name)
        default = " (default)" if name == DEFAULT_BACKEND else ""
        table.add_row(name + default, "yes" if info.available else "no", info.version)
    show_table(console, table)

    table = Table(title="skills, recovery behaviors and their parameters")
    for column in ("skill / recovery", "parameter"):
        table.add_column(column, no_wrap=True)
    for column in ("unit", "range", "default", "learnable", "meaning"):
        table.add_column(column, overflow="fold")
    owners = [(skill.name, skill.parameters) for skill in SKILLS.values()]
    owners += [(recovery.name, recovery.parameters) for recovery in RECOVERIES.values()]
    for owner, specs in owners:
        for spec in specs:
            table.add_row(
                owner,
                spec.name,
                spec.unit,
                f"[{spec.low:g}, {spec.high:g}]",
                f"{spec.default:g}",
                "yes" if spec.learnable else "no",
                spec.description,
            )
    show_table(console, table)
    show_table(console, conditions_table())
    show_table(console, declarations_table())


def conditions_table() -> Table:
    table = Table(title="conditions (what skills and recoveries declare)")
    for column in ("name", "node"):
        table.add_column(column, no_wrap=True)
    table.add_column("meaning", overflow="fold")
    for spec in CONDITIONS.values():
        table.add_row(spec.name, spec.label, spec.description)
    return table


def declarations_table() -> Table:
    table = Table(title="what each skill and recovery needs and achieves")
    table.add_column("skill / recovery", no_wrap=True)
    for column in ("preconditions", "postconditions", "undoes", "arms", "cost"):
        table.add_column(column, overflow="fold")
    for skill in SKILLS.values():
        table.add_row(skill.name, ", ".join(skill.preconditions), ", ".join(skill.postconditions), "-", "0", "-")
    for recovery in RECOVERIES.values():
        table.add_row(
            recovery.name,
            ", ".join(recovery.preconditions),
            ", ".join(recovery.postconditions),
            ", ".join(recovery.undoes) or "-",
            ", ".join(str(arm) for arm in recovery.arms),
            f"{recovery.cost:g}",
        )
    table.caption = "arms: 0 the peg arm, 1 the free arm; cost: seconds + (N s commanded) / 10, an estimate"
    return table


WRITE_FAILURES = (errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EROFS, errno.EPIPE)  # nowhere to write to


def main() -> None:
    """The `btmg` entry point: command-line mistakes end in one line and exit code 2, like bad files."""
    guard_stdout()
    try:
        code = app(standalone_mode=False, prog_name="btmg")
    except TyperException as error:  # unknown command, missing argument, value out of an option's range
        context = getattr(error, "ctx", None)
        where = f"{context.command_path}: " if context is not None else ""
        message = error.format_message() if hasattr(error, "format_message") else str(error)
        if message:  # empty when the help was shown instead (no arguments at all)
            errors.print(f"error: {where}{message}", markup=False, highlight=False, soft_wrap=True)
        sys.exit(getattr(error, "exit_code", 2))
    except OutputError as error:  # a full disk, a file too large: what was complete before is intact
        errors.print(f"error: {error}", markup=False, highlight=False, soft_wrap=True)
        sys.exit(2)
    except OSError as error:  # one no writer of ours saw: standard output, a library's own file
        if error.errno not in WRITE_FAILURES:
            raise
        if error.filename == STANDARD_OUTPUT:
            silence_stdout()
        where = f"{error.filename}: " if error.filename else ""
        errors.print(f"error: {where}cannot write it: {meaning(error)}", markup=False, highlight=False,
                     soft_wrap=True)  # fmt: skip
        sys.exit(2)
    except (KeyboardInterrupt, typer.Abort):
        errors.print("interrupted", markup=False)
        sys.exit(130)
    sys.exit(code or 0)


if __name__ == "__main__":
    main()
