"""`btmg tree`: a scenario's tree written to a file (`export`), a tree file checked (`check`).

`export` writes the tree an episode of the scenario builds (its parameters with `--param`,
`--without-recovery` for the skill alone) as BehaviorTree.CPP v4 XML (`skills/tree_xml.py`, the
default), Graphviz DOT (`skills/tree_dot.py`) or SVG laid out to fit a page, in pure Python
(`btmg_cli/observation/tree_svg.py`: no Graphviz needed), to `--out` or standard output. A
scenario naming such a file (`tree = "FILE.xml"`) runs it instead of its skill's own tree.

`check` reads a tree file and lists every problem, one line each (file, line, node, what was
expected): the XML, the node types and ports; with `--scenario`, also the parameters its
references read and the arms and targets that scenario's scene lacks. Exit 0 if the file is
valid, 2 if not. A valid file's notes (an old name read as BT.CPP's) go to standard error, and
each node type it uses from an installed package (entry point group `btmg.nodes`) is named with
its package.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated

import typer

from btmg_cli.commands.common import ScenariosOption, console, errors, fail, load_scenario
from btmg_cli.files.output_files import write_stdout, write_text
from btmg_cli.observation.tree_svg import tree_to_svg
from btmg_cli.scenarios.catalog import BUNDLED_SCENARIOS, tree_file_problems
from btmg_cli.scenarios.episode import scenario_tree
from skills.behavior_tree import walk
from skills.conditions import provided_conditions
from skills.node_types import NODES
from skills.tree_dot import tree_to_dot
from skills.tree_xml import MAX_FILE_BYTES, ExportError, TreeFileError, read_tree, scene_problems, tree_to_xml

FORMATS = ("btcpp-xml", "dot", "svg")

tree_app = typer.Typer(
    help="Trees as files: export a scenario's tree as BehaviorTree.CPP XML, DOT or SVG; check a tree file.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

ParamOption = Annotated[
    list[str] | None, typer.Option(help="Override a parameter: name=value (SI units). Repeatable.")
]


@tree_app.command("export")
def export_tree(
    scenario: Annotated[str, typer.Argument(help="Scenario name from the scenario file, e.g. baseline.")],
    output_format: Annotated[
        str, typer.Option("--format", help=f"One of {', '.join(FORMATS)}.")
    ] = "btcpp-xml",
    out: Annotated[Path | None, typer.Option(help="The file to write; default: standard output.")] = None,
    without_recovery: Annotated[
        bool, typer.Option("--without-recovery", help="The skill's tree alone, without the recovery subtrees.")
    ] = False,
    param: ParamOption = None,
    scenarios: ScenariosOption = BUNDLED_SCENARIOS,
) -> None:
    """Write a scenario's tree as BehaviorTree.CPP v4 XML (Groot2 opens it), DOT or SVG."""
    if output_format not in FORMATS:
        fail(f"--format {output_format}: expected one of {', '.join(FORMATS)}")
    chosen = load_scenario(scenarios, scenario, param or [])
    try:
        root, _ = scenario_tree(chosen, chosen.parameters, not without_recovery)
    except TreeFileError as error:
        fail(f"--without-recovery: {error}" if without_recovery else str(error))
    tree_id = f"{chosen.name}-without-recovery" if without_recovery else chosen.name
    export = {"btcpp-xml": tree_to_xml, "dot": tree_to_dot, "svg": tree_to_svg}[output_format]
    try:
        text = export(root, tree_id)
    except ExportError as error:
        fail(f"scenario {chosen.name}: {error}")
    if out is None:
        write_stdout(text)
        return
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        fail(f"--out {out}: cannot write there ({error.strerror or error}); expected a writable file")
    write_text(out, text)  # replaced in one step; a full disk is one line (OutputError)
    console.print(f"wrote {out}", markup=False, highlight=False, soft_wrap=True)


@tree_app.command("check")
def check_tree(
    file: Annotated[Path, typer.Argument(help="A BehaviorTree.CPP v4 XML tree file.")],
    scenario: Annotated[
        str | None,
        typer.Option("--scenario", help="Also check it against this scenario: its parameters, scene and targets."),
    ] = None,
    param: ParamOption = None,
    scenarios: ScenariosOption = BUNDLED_SCENARIOS,
) -> None:
    """List every problem of a tree file, one line each; exit 0 if it is valid, 2 if not."""
    try:
        raw = file.read_bytes()
    except FileNotFoundError:
        fail(f"{file}: file not found")
    except IsADirectoryError:
        fail(f"{file}: expected a file, found a directory")
    except OSError as error:
        fail(f"{file}: cannot read file: {error.strerror or error}")
    if len(raw) > MAX_FILE_BYTES:
        fail(f"{file}: {len(raw)} bytes; expected a tree file of at most {MAX_FILE_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        fail(f"{file}: not valid UTF-8 text (byte offset {error.start})")
    if scenario is None:
        if param:
            fail("--param: reads a scenario's parameters; expected --scenario too")
        try:
            document = read_tree(text, str(file))
            found = scene_problems(document, str(file), provided_conditions())  # the conditions it ensures
        except TreeFileError as error:
            found, document = error.problems, None
    else:
        chosen = load_scenario(scenarios, scenario, param or [])
        with_file = dataclasses.replace(chosen, tree_file=str(file), tree_xml=text)
        found = tree_file_problems(with_file, chosen.parameters)
        document = None if found else read_tree(text, str(file), chosen.parameters)
    if found:
        for line in found:
            errors.print(f"error: {line}", markup=False, highlight=False, soft_wrap=True)
        raise typer.Exit(code=2)
    assert document is not None
    against = f", against scenario {scenario}'s scene" if scenario is not None else ""
    if document.root is not None:
        nodes = f"{sum(1 for _ in walk(document.root))} nodes"
    else:
        nodes = "its parameter references resolved only with --scenario"
    message = f"{file}: valid (main tree {document.main_tree}, {nodes}{against})"
    for note in document.notes:
        errors.print(f"note: {note}", markup=False, highlight=False, soft_wrap=True)
    console.print(message, markup=False, highlight=False, soft_wrap=True)
    nodes_read = walk(document.root) if document.root is not None else iter(())
    used = {entry.id for node in nodes_read if (entry := NODES.of(node)) is not None}
    for type_id in sorted(used & set(NODES.packages)):
        console.print(f"node type {type_id}: from package {NODES.packages[type_id]}", markup=False, highlight=False,
                      soft_wrap=True)  # fmt: skip
