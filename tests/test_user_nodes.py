"""Node types from the user's own package: registered in code (`NodeRegistry.register`, the
`@register_node` decorator) or declared by an installed package's entry point (group
`btmg.nodes`), and then known to tree files, `btmg tree check`, a scenario's `tree = "FILE.xml"`
and the TreeNodesModel export.

The package test is real: a package written to tmp_path is installed by pip (into a folder of its
own, `--target`, so this environment is left as it was) and the commands run in subprocesses that
see it on their path; its node runs in an episode and writes what it was given.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from skills.behavior_tree import Action, BehaviorTree, InputPort, Integer, Sequence, Status, Text
from skills.node_types import BUILTIN, ENTRY_POINT_GROUP, NodeRegistry
from skills.tree_xml import TreeFileError, read_tree, tree_to_xml
from tests.conftest import SCENARIOS_FILE

ROOT = Path(__file__).resolve().parent.parent


class Countdown(Action):
    """RUNNING for `ticks` ticks, then SUCCESS."""

    @classmethod
    def provided_ports(cls):
        return (InputPort("ticks", Integer(1), 2, "ticks before it succeeds"),)

    def on_start(self) -> None:
        self.left = self.ports["ticks"]

    def on_tick(self) -> Status:
        self.left -= 1
        return Status.SUCCESS if self.left <= 0 else Status.RUNNING


def test_a_registered_node_type_is_read_written_and_modelled_and_unregistered_again():
    registry = NodeRegistry(BUILTIN)
    registry.register(Countdown)
    text = '<root BTCPP_format="4"><BehaviorTree ID="t"><Sequence><Countdown ticks="3"/></Sequence>' \
           "</BehaviorTree></root>"  # fmt: skip
    root = read_tree(text, "mine.xml", registry=registry).root
    assert isinstance(root, Sequence) and root.children[0].ports == {"ticks": 3}
    tree = BehaviorTree(root)
    assert [tree.tick() for _ in range(3)] == [Status.RUNNING, Status.RUNNING, Status.SUCCESS]
    written = tree_to_xml(root, "t", registry=registry)
    assert '<Countdown name="Countdown" ticks="3"/>' in written
    assert '<Action ID="Countdown">' in written and '<input_port name="ticks" type="int" default="2">' in written
    registry.unregister("Countdown")
    with pytest.raises(TreeFileError, match="unknown node type 'Countdown'"):
        read_tree(text, "mine.xml", registry=registry)


def test_registration_refuses_a_taken_name_a_reserved_one_and_what_is_not_a_node():
    registry = NodeRegistry(BUILTIN)
    registry.register(id="Wait")(Countdown)  # the decorator form, under another name
    assert registry.get("Wait").cls is Countdown
    registry.register(Countdown, id="Wait")  # the same class again: nothing to do
    with pytest.raises(ValueError, match="'Sequence' is already registered, by skills.behavior_tree.Sequence"):
        registry.register(Countdown, id="Sequence")
    with pytest.raises(ValueError, match="reserves"):
        registry.register(Countdown, id="SubTree")
    with pytest.raises(TypeError, match="not a Node class"):
        registry.register(dict, id="Dict")  # type: ignore[arg-type]


PACKAGE = {
    "pyproject.toml": """
        [build-system]
        requires = ["setuptools"]
        build-backend = "setuptools.build_meta"

        [project]
        name = "btmg-announce"
        version = "0.1"

        [project.entry-points."btmg.nodes"]
        Announce = "btmg_announce:Announce"
        """,
    "btmg_announce/__init__.py": '''
        """A node type of the user's own: writes its message to a file each time it runs."""
        from pathlib import Path

        from skills.behavior_tree import Action, InputPort, Integer, Status, Text


        class Announce(Action):
            @classmethod
            def provided_ports(cls):
                return (
                    InputPort("message", Text(), description="what to write"),
                    InputPort("path", Text(), description="the file it is appended to"),
                    InputPort("ticks", Integer(1), 1, "ticks it runs for"),
                )

            def on_start(self):
                self.left = self.ports["ticks"]

            def on_tick(self):
                self.left -= 1
                if self.left > 0:
                    return Status.RUNNING
                with Path(self.ports["path"]).open("a") as out:
                    out.write(self.ports["message"] + "\\n")
                return Status.SUCCESS
        ''',
}


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> dict[str, str]:
    """The package, pip-installed into a folder of its own; the environment that sees it."""
    work = tmp_path_factory.mktemp("package")
    for name, text in PACKAGE.items():
        (work / "src" / name).parent.mkdir(parents=True, exist_ok=True)
        (work / "src" / name).write_text(textwrap.dedent(text).lstrip())
    site = work / "site"
    result = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation", "--target",
         str(site), str(work / "src")],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert (site / "btmg_announce" / "__init__.py").exists()
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}


def btmg(env: dict[str, str], *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "btmg_cli", *args], capture_output=True, text=True,
                          timeout=600, cwd=ROOT, env=env)  # fmt: skip


def announcing_tree(log: Path) -> str:
    return textwrap.dedent(f"""\
        <root BTCPP_format="4">
          <BehaviorTree ID="announced">
            <Sequence name="Announced">
              <Announce name="Hello" message="hello from my package" path="{log}" ticks="2"/>
              <GoToLinear name="GoToApproach" arm="0" target="hole" offset="0;0;0.03"/>
            </Sequence>
          </BehaviorTree>
        </root>
        """)


def test_an_installed_packages_node_type_is_checked_run_and_exported(installed, tmp_path):
    log = tmp_path / "announced.txt"
    tree_file = tmp_path / "announced.xml"
    tree_file.write_text(announcing_tree(log))
    checked = btmg(installed, "tree", "check", str(tree_file), "--scenario", "baseline")
    assert checked.returncode == 0, checked.stderr
    assert "valid (main tree announced, 3 nodes, against scenario baseline's scene)" in checked.stdout
    assert "node type Announce: from package btmg-announce 0.1" in checked.stdout

    scenarios = tmp_path / "scenarios.toml"
    scenarios.write_text(SCENARIOS_FILE.read_text() + textwrap.dedent("""
        [announced]
        extends = "baseline"
        description = "baseline with a tree that announces itself first"
        tree = "announced.xml"
        episode_duration = 2.0
        """))
    ran = btmg(installed, "run", "announced", "--scenarios", str(scenarios), "--json")
    assert ran.returncode == 0, ran.stderr
    assert json.loads(ran.stdout)  # the episode's results
    assert log.read_text() == "hello from my package\n"  # the package's node ran, once, with its ports

    exported = btmg(installed, "tree", "export", "announced", "--scenarios", str(scenarios))
    assert exported.returncode == 0, exported.stderr
    assert '<Announce name="Hello" message="hello from my package"' in exported.stdout
    model = exported.stdout[exported.stdout.index("<TreeNodesModel>") :]
    assert '<Action ID="Announce">' in model and '<input_port name="message" type="std::string">' in model


def test_without_the_package_the_file_fails_in_one_line(tmp_path):
    tree_file = tmp_path / "announced.xml"
    tree_file.write_text(announcing_tree(tmp_path / "never.txt"))
    checked = btmg(dict(os.environ), "tree", "check", str(tree_file))
    assert checked.returncode == 2
    assert checked.stderr.splitlines() == [
        f"error: {tree_file}:4: node 'Hello' [Announce]: unknown node type 'Announce'; expected one of "
        + checked.stderr.split("expected one of ", 1)[1].strip()
    ]


def test_a_broken_package_is_named_where_its_node_type_is_missing(installed, tmp_path):
    broken = tmp_path / "broken-site"
    info = broken / "btmg_broken-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: btmg-broken\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\nBroken = btmg_broken_missing:Broken\n")
    env = {**installed, "PYTHONPATH": os.pathsep.join([str(broken), installed["PYTHONPATH"]])}
    tree_file = tmp_path / "broken.xml"
    tree_file.write_text('<root BTCPP_format="4"><BehaviorTree ID="t"><Broken/></BehaviorTree></root>')
    checked = btmg(env, "tree", "check", str(tree_file))
    assert checked.returncode == 2
    assert checked.stderr.splitlines()[0] == (
        f"error: {tree_file}: node types not loaded: entry point 'Broken' = 'btmg_broken_missing:Broken' of "
        "btmg.nodes (package btmg-broken 0.1): ModuleNotFoundError: No module named 'btmg_broken_missing'"
    )
    fine = tmp_path / "fine.xml"  # a file that does not use it is not stopped by it
    fine.write_text(announcing_tree(tmp_path / "never.txt"))
    assert btmg(env, "tree", "check", str(fine)).returncode == 0


def test_a_text_port_rejects_what_is_not_text():
    with pytest.raises(ValueError, match="message"):
        type("Bad", (Countdown,), {"provided_ports": classmethod(lambda cls: (InputPort("message", Text()),))})(
            "bad", message=3
        )
