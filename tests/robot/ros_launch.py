"""A real ROS 1 graph for the live tests: a rosmaster on a free 127.0.0.1 port and node processes, each
with a bounded lifetime (``timeout``) and killed at the end; the test process joins it as a rospy node."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: The longest any process of a test graph may live (seconds), whatever happens to the test.
LIFETIME_S = 600


def ros1_missing() -> str | None:
    """Why the live ROS 1 tests cannot run here (None when they can)."""
    if shutil.which("rosmaster") is None:
        return (
            "rosmaster is not installed (make test-ros installs ROS 1: ros-core and the python3-* packages)"
        )
    if shutil.which("timeout") is None:
        return "coreutils' timeout is not available"
    from frontier4d.robot.ros import import_rospy

    try:
        import_rospy()
        import actionlib  # noqa: F401
        import move_base_msgs.msg  # noqa: F401
        import std_srvs.srv  # noqa: F401
        import tf2_ros  # noqa: F401
    except ImportError as exc:
        return f"a ROS 1 Python package is missing ({exc}); make test-ros installs them"
    return None


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class RosGraph:
    """A rosmaster and the node processes started in it; :meth:`close` ends them (by their ids)."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.port = free_port()
        self.env = {
            **os.environ,
            "ROS_MASTER_URI": f"http://127.0.0.1:{self.port}",
            "ROS_IP": "127.0.0.1",
            "ROS_HOME": str(self.log_dir),
            "ROS_LOG_DIR": str(self.log_dir / "log"),
            "PYTHONUNBUFFERED": "1",
        }
        self.env.pop("ROS_HOSTNAME", None)
        self.procs: list[tuple[str, subprocess.Popen]] = []
        self._start("rosmaster", ["rosmaster", "--core", "-p", str(self.port)])
        self._wait_master()

    def _start(self, name: str, argv: list[str]) -> subprocess.Popen:
        log = open(self.log_dir / f"{name}.log", "w")  # noqa: SIM115 (closed with the process)
        proc = subprocess.Popen(
            ["timeout", "-k", "5", str(LIFETIME_S), *argv],
            env=self.env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        log.close()
        self.procs.append((name, proc))
        return proc

    def _wait_master(self, timeout_s: float = 20.0) -> None:
        import xmlrpc.client

        uri = self.env["ROS_MASTER_URI"]
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                xmlrpc.client.ServerProxy(uri).getPid("/frontier4d_test")
                return
            except OSError:
                time.sleep(0.2)
        raise RuntimeError(f"rosmaster did not come up on {uri}: {self.log('rosmaster')}")

    def node(self, name: str, module: str, ns: str, params: dict[str, Any]) -> subprocess.Popen:
        """Start ``python -m module`` as a node in namespace ``ns`` with private ``params``."""
        args = [f"__ns:={ns}"] + [f"_{k}:={v}" for k, v in params.items()]
        return self._start(name, [sys.executable, "-m", module, *args])

    def log(self, name: str) -> str:
        path = self.log_dir / f"{name}.log"
        return path.read_text(errors="replace")[-4000:] if path.exists() else ""

    def alive(self, name: str) -> bool:
        return any(n == name and p.poll() is None for n, p in self.procs)

    def stop(self, name: str) -> None:
        for n, p in self.procs:
            if n == name:
                _end(p)

    def stop_nodes(self) -> None:
        """End every process but the rosmaster."""
        for n, p in reversed(self.procs):
            if n != "rosmaster":
                _end(p)

    def close(self) -> None:
        for _, p in reversed(self.procs):
            _end(p)


def _end(proc: subprocess.Popen) -> None:
    if proc.poll() is not None:
        return
    os.killpg(proc.pid, signal.SIGINT)  # the group of the one process this graph started
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)


class Latest:
    """The latest message of a topic (a ``std_msgs/String`` holding JSON is decoded), and every one."""

    def __init__(self, rospy: Any, topic: str, msg_type: Any, json_data: bool = False) -> None:
        self.msg: Any = None
        self.all: list[Any] = []
        self.times: list[float] = []  # time.monotonic() of each
        self._json = json_data
        self.sub = rospy.Subscriber(topic, msg_type, self._cb, queue_size=100)

    def _cb(self, msg: Any) -> None:
        value = json.loads(msg.data) if self._json else msg
        self.all.append(value)
        self.times.append(time.monotonic())
        self.msg = value


def wait_for(pred: Callable[[], bool], timeout_s: float, what: str, graph: RosGraph | None = None) -> None:
    """Poll ``pred`` until true; after ``timeout_s``, an AssertionError naming ``what``, with the logs."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return
        time.sleep(0.1)
    logs = ""
    if graph is not None:
        logs = "\n".join(f"--- {n}:\n{graph.log(n)}" for n, _ in graph.procs if n != "rosmaster")
    raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}\n{logs}")
