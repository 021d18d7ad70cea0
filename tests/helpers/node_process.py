"""The node as a process under test, for the ROS tests that run one (tests/ros/test_node_ros,
test_node_lifecycle, test_node_mesh, test_node_tf, test_node_stream, test_replay_ros).

Each of those modules runs one node process in its own random ROS_DOMAIN_ID and namespace,
with discovery kept on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), and talks to
it with :class:`o2o_afford_ros.demo.client.AffordanceClient`.  The shared parts live here:
the environment, the seeded untrained checkpoint, the process with its log file, the
client that fails the test with the node's log when the node does not come up, and
:func:`running_node`, which puts them together (process started with its parameters, client
connected, both torn down in order: the client closed, then the node killed if still up).
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
NODE_SCRIPT = ROOT / "scripts" / "affordance_node"


def node_env(domain: int) -> dict:
    """This process's environment for a node in ROS domain ``domain``, discovery on loopback only."""
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1",
                ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def node_command(namespace: str, *params: str, executable: str | None = None) -> list[str]:
    """The command of a node under ``namespace``: ``executable`` (default: the source tree's
    scripts/affordance_node under this Python) with ``-p NAME:=VALUE`` for each of ``params``."""
    cmd = [executable] if executable else [sys.executable, str(NODE_SCRIPT)]
    cmd += ["--ros-args", "-r", f"__ns:={namespace}"]
    for p in params:
        cmd += ["-p", p]
    return cmd


def seeded_checkpoint(out_dir: Path, task: str, seed: int = 0) -> str:
    """Weights path of a seeded, untrained ``ours`` (small preset) checkpoint for ``task``
    (the node's plumbing, not its predictions, is under test)."""
    import torch

    from o2o_core.models import build_model
    from o2o_core.models.checkpoint import save_checkpoint

    torch.manual_seed(seed)
    weights, _ = save_checkpoint(Path(out_dir) / task, build_model("ours", "small", task),
                                 {"note": "seeded, untrained (test)"})
    return str(weights)


@contextmanager
def node_process(cmd: list[str], log_path: Path, domain: int) -> Iterator[subprocess.Popen]:
    """The node process of ``cmd``, stdout and stderr to ``log_path``; killed on exit if still running."""
    with open(log_path, "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=node_env(domain))
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@contextmanager
def node_client(namespace: str, node_name: str, domain: int, log_path: Path,
                ready: Callable | None = None, timeout: float = 90.0):
    """A connected AffordanceClient; fails the test with the node log's tail when the node
    is not up within ``timeout`` s.  ``ready(client)`` says the node is up (default:
    ``client.wait_for_node``)."""
    from o2o_afford_ros.demo.client import AffordanceClient

    client = AffordanceClient(namespace, node_name=node_name, domain_id=domain)
    try:
        up = ready(client, timeout) if ready else client.wait_for_node(timeout)
        if not up:
            pytest.fail(f"node did not come up:\n{Path(log_path).read_text()[-3000:]}")
        yield client
    finally:
        client.close()


@dataclass
class RunningNode:
    """A node process under test: ``proc``, the file its stdout and stderr go to, and the
    client connected to it (None when it was started without one)."""

    proc: subprocess.Popen
    log_path: Path
    client: Any = None

    def log(self) -> str:
        """The node's output so far."""
        return Path(self.log_path).read_text()


@contextmanager
def running_node(namespace: str, domain: int, log_path: Path, *params: str, client_name: str | None = None,
                 ready: Callable | None = None, executable: str | None = None) -> Iterator[RunningNode]:
    """A node under ``namespace`` in ROS domain ``domain`` with ``-p`` ``params`` (see
    :func:`node_command`), its output to ``log_path``; with ``client_name``, connected to a
    client of that name (:func:`node_client`, ``ready`` as there) before it is yielded."""
    with node_process(node_command(namespace, *params, executable=executable), log_path, domain) as proc:
        if client_name is None:
            yield RunningNode(proc, Path(log_path))
            return
        with node_client(namespace, client_name, domain, log_path, ready=ready) as client:
            yield RunningNode(proc, Path(log_path), client)
