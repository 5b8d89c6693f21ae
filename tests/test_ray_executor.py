"""`--executor ray` as a user meets it, on real local Ray instances (loopback only): `btmg learn`
on a 2-CPU head started once for the module gives the local executor's results, also when one
of its workers is killed mid-run; `btmg compare-backends` on the private instance btmg starts
itself gives the local episodes and shuts it down; bad values fail in one line with exit code 2."""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from btmg_cli.execution.executors import ExecutorUnavailable
from btmg_cli.execution.ray_cluster import check_address
from tests.test_cli import assert_one_line_error, btmg
from tests.test_learning import ROOT, learn, results, short_scenarios

# a single-machine instance: Ray listens on the loopback interface only, and reports nothing
RAY_ENVIRONMENT = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}
# a small learning run, as test_learning's but shorter: 4 sets (2 of them guided) x 2 episodes, a race of 2
BUDGET = ("--iterations", "4", "--initial", "2", "--held-out", "2")


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def processes() -> Iterator[tuple[int, int, str]]:
    """(pid, parent pid, command line) of every process this test can see."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
            parent = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        yield int(entry.name), parent, command


@dataclass
class RayHead:
    """`ray start --head --block` with 2 CPUs, starting in the background while a test prepares."""

    process: subprocess.Popen
    port: int
    temp: Path  # its temp folder, in the command line of every process it starts

    @property
    def address(self) -> str:
        deadline = time.time() + 180
        while not (self.temp / "ray_current_cluster").exists():
            assert self.process.poll() is None, f"ray start failed: {self.process.stderr.read()}"
            assert time.time() < deadline, "ray start did not come up in 180 s"
            time.sleep(0.2)
        return f"127.0.0.1:{self.port}"


@pytest.fixture(scope="module")
def ray_cluster() -> Iterator[RayHead]:
    # Ray's socket paths must stay under 108 bytes: a short folder of our own, not pytest's
    temp = Path(tempfile.mkdtemp(prefix="btmg-ray-", dir="/tmp"))
    port = free_port()
    command = [sys.executable, "-m", "ray.scripts.scripts", "start", "--head", "--block", "--num-cpus", "2",
               "--include-dashboard", "false", "--disable-usage-stats", "--port", str(port),
               "--dashboard-port", str(free_port()), "--ray-client-server-port", str(free_port()),
               "--temp-dir", str(temp)]  # fmt: skip
    with pytest.MonkeyPatch.context() as patch:
        for name, value in RAY_ENVIRONMENT.items():
            patch.setenv(name, value)  # for the head and for every btmg driver the tests start
        # Ray's token authentication, on by default for `ray start --head` (2.61): the head refuses to
        # start without a token, and a driver without it cannot join (the token Ray would make itself)
        patch.setenv("RAY_AUTH_TOKEN", secrets.token_hex(32))
        head = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            yield RayHead(head, port, temp)
        finally:
            head.send_signal(signal.SIGTERM)  # --block: the head stops every process it started
            try:
                head.wait(timeout=60)
            except subprocess.TimeoutExpired:
                head.kill()
                head.wait()
            shutil.rmtree(temp, ignore_errors=True)


@pytest.fixture(scope="module")
def local_run(tmp_path_factory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("ray-learn")
    scenarios = short_scenarios(tmp)
    done = learn(scenarios, tmp / "local", *BUDGET)
    assert done.returncode == 0, done.stderr
    return scenarios, tmp / "local"


def test_learn_on_ray_gives_the_local_results(ray_cluster, local_run, tmp_path):
    scenarios, local = local_run
    done = learn(scenarios, tmp_path / "ray", *BUDGET, "--executor", "ray", "--address", ray_cluster.address)
    assert done.returncode == 0, done.stderr
    assert results(tmp_path / "ray") == results(local)
    assert (tmp_path / "ray" / "heldout.jsonl").read_text() == (local / "heldout.jsonl").read_text()


def raylets() -> set[int]:
    return {pid for pid, _, command in processes() if "/raylet " in command}


@pytest.mark.slow
def test_compare_backends_on_a_private_ray_instance_gives_the_local_episodes(tmp_path):
    scenarios = short_scenarios(tmp_path)
    common = ("compare-backends", "baseline", "--backends", "mujoco", "--episodes", "3", "--scenarios", str(scenarios))
    local = btmg(*common, "--out", str(tmp_path / "local"))
    assert local.returncode == 0, local.stderr
    before = raylets()
    on_ray = btmg(*common, "--out", str(tmp_path / "ray"), "--executor", "ray", "--workers", "2")  # no --address
    assert on_ray.returncode == 0, on_ray.stderr
    episodes = (tmp_path / "local" / "episodes.jsonl").read_text()
    assert len(episodes.splitlines()) == 3
    assert (tmp_path / "ray" / "episodes.jsonl").read_text() == episodes
    assert raylets() <= before, "the Ray instance btmg started is still running"


@pytest.mark.slow
def test_a_worker_killed_mid_run_is_replaced_and_the_run_ends_the_same(ray_cluster, local_run, tmp_path):
    scenarios, local = local_run
    out = tmp_path / "killed"
    run = learn(scenarios, out, *BUDGET, "--executor", "ray", "--address", ray_cluster.address, background=True)
    mark = str(ray_cluster.temp)
    head = [pid for pid in raylets() if mark in (Path("/proc") / str(pid) / "cmdline").read_text()]
    assert len(head) == 1, "the test's Ray head has no raylet"
    killed = None
    deadline = time.time() + 300
    while killed is None and time.time() < deadline and run.poll() is None:
        checkpoint = out / "evaluations.jsonl"
        if checkpoint.exists() and checkpoint.read_text().count("\n") >= 1:
            # an actor of this run in the middle of an episode (Ray titles its process with the method)
            running = [pid for pid, parent, command in processes()
                       if parent == head[0] and command.startswith("ray::EpisodeWorker.run")]  # fmt: skip
            if running:
                killed = running[0]
                os.kill(killed, signal.SIGKILL)
        time.sleep(0.05)
    assert killed is not None, "the run ended before a worker could be killed"
    _, stderr = run.communicate(timeout=600)
    assert run.returncode == 0, stderr
    assert f"a Ray worker died (pid {killed}" in stderr and "runs again" in stderr
    assert results(out) == results(local)


@pytest.mark.parametrize("address", ["auto", "127.0.0.1:6379", "head.example.org:6379", "ray://head:10001", "[::1]:1"])
def test_cluster_addresses_are_taken(address):
    check_address(address)


@pytest.mark.parametrize("address", ["head-node", "head:", ":6379", "head:0", "head:99999", "http://head:6379", ""])
def test_other_addresses_are_refused_naming_what_is_expected(address):
    with pytest.raises(ExecutorUnavailable, match="expected auto .*HOST:PORT"):
        check_address(address)


def test_bad_executor_values_fail_in_one_line(tmp_path):
    assert_one_line_error(btmg("learn", "baseline", "--executor", "spark"), "--executor spark", "local, ray")
    assert_one_line_error(btmg("experiment", "study.toml", "--executor", "spark"), "--executor spark")
    assert_one_line_error(
        btmg("compare-backends", "baseline", "--address", "auto"), "--address auto: only with --executor ray"
    )
    nobody = f"127.0.0.1:{free_port()}"
    assert_one_line_error(
        btmg("compare-backends", "baseline", "--executor", "ray", "--address", nobody, "--out", str(tmp_path / "c")),
        f"--address {nobody}: no Ray cluster answers there",
    )
    assert not (tmp_path / "c" / "episodes.jsonl").exists()


def test_without_ray_installed_the_error_says_how_to_install_it(tmp_path):
    # as if ray were not installed: an import of ray fails, as it does without the package
    script = "import sys; sys.modules['ray'] = None; from btmg_cli.commands.app import main; main()"
    for command in ("learn", "compare-backends"):
        result = subprocess.run(
            [sys.executable, "-c", script, command, "baseline", "--executor", "ray", "--out", str(tmp_path / command)],
            cwd=ROOT, capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        assert_one_line_error(result, "--executor ray: ray is not installed", "pip install 'btmg[ray]'")
        assert not (tmp_path / command).exists()
