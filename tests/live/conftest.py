"""ROS 1 test fixtures: a roscore on a free port, processes in their own groups.

Where ROS 1 is not installed every test that needs it skips with the reason
(the install line); CI installs it (``.ci/run``).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from _procs import group_alive, stop_group
from gdil.live.ros_install import ros1_unavailable


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Ros:
    """A running roscore: its URI and the environment that points at it."""

    uri: str
    env: dict[str, str]
    log_dir: Path
    procs: list[subprocess.Popen] = field(default_factory=list)

    def start(self, *args: str, name: str) -> subprocess.Popen:
        """``gdil ARGS`` in its own process group, output to ``log_dir/name.{out,err}``."""
        out = open(self.log_dir / f"{name}.out", "w")  # noqa: SIM115 - closed with the process
        err = open(self.log_dir / f"{name}.err", "w")  # noqa: SIM115
        p = subprocess.Popen(
            [sys.executable, "-m", "gdil", *args],
            env=self.env,
            stdout=out,
            stderr=err,
            start_new_session=True,
        )
        p.log_name = name  # type: ignore[attr-defined]
        self.procs.append(p)
        return p

    def log(self, name: str) -> str:
        parts = []
        for ext in ("out", "err"):
            f = self.log_dir / f"{name}.{ext}"
            if f.exists():
                parts.append(f.read_text()[-4000:])
        return "\n".join(parts)


@pytest.fixture(scope="session")
def ros(tmp_path_factory) -> Iterator[Ros]:
    """A roscore on a free loopback port for the session, torn down with its processes."""
    reason = ros1_unavailable()
    if reason is not None:
        pytest.skip(reason)
    roscore = "/usr/bin/roscore"
    if not Path(roscore).exists():
        pytest.skip("roscore is not installed (apt-get install ros-core)")
    import rosgraph

    log_dir = tmp_path_factory.mktemp("ros")
    port = _free_port()
    uri = f"http://127.0.0.1:{port}"
    env = dict(os.environ)
    env.update(
        ROS_MASTER_URI=uri,
        ROS_IP="127.0.0.1",
        ROS_HOME=str(log_dir / "home"),
        ROS_LOG_DIR=str(log_dir / "log"),
        GDIL_CACHE_DIR=str(log_dir / "cache"),
        PYTHONUNBUFFERED="1",
    )
    os.environ.update({k: env[k] for k in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOME", "ROS_LOG_DIR")})
    core = subprocess.Popen(
        [roscore, "-p", str(port)],
        env=env,
        stdout=open(log_dir / "roscore.log", "w"),  # noqa: SIM115
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    t0 = time.monotonic()
    while not rosgraph.is_master_online(uri):
        if core.poll() is not None or time.monotonic() - t0 > 30:
            stop_group(core, signal.SIGKILL)
            pytest.fail("roscore did not start:\n" + (log_dir / "roscore.log").read_text())
        time.sleep(0.2)
    r = Ros(uri, env, log_dir)
    yield r
    for p in r.procs:
        stop_group(p)
    stop_group(core)
    left = [p.pid for p in [*r.procs, core] if group_alive(p.pid)]
    assert not left, f"processes left behind: {left}"


@pytest.fixture(scope="session")
def client(ros):
    """This process as a ROS node (rospy allows one per process)."""
    import gdil.live.ros1  # noqa: F401 - rospy on the path, messages generated
    import rospy

    rospy.init_node("gdil_test", anonymous=True, disable_signals=True)
    return rospy
