"""Processes in their own groups: stop a whole group, tell whether any of it is left."""

from __future__ import annotations

import os
import signal
import subprocess
import time


def group_alive(pgid: int) -> bool:
    """Some process of group ``pgid`` is still running (zombies excepted)."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    out = subprocess.run(["ps", "-o", "stat=", "-g", str(pgid)], capture_output=True, text=True)
    return any(not line.strip().startswith("Z") for line in out.stdout.splitlines())


def stop_group(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 15.0) -> float:
    """Signal ``proc``'s process group, wait for all of it; returns the seconds it took.

    Escalates to SIGKILL after ``timeout`` (then the test that needs a clean
    stop fails on the returned time).
    """
    t0 = time.monotonic()
    try:
        os.killpg(proc.pid, sig)
    except ProcessLookupError:
        return 0.0
    while time.monotonic() - t0 < timeout:
        proc.poll()
        if proc.returncode is not None and not group_alive(proc.pid):
            return time.monotonic() - t0
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(5)
    return float("inf")
