"""The live view off the loop's thread: what :class:`~gdil.live.task.LiveTask` shows.

The loop's observer only hands a :class:`ViewWorker` what it already has (a
detection, a plan, a pick) with the function that turns it into what the
link publishes (:mod:`gdil.live.markers`, a
:class:`~gdil.live.link.TrajectoryGoal`); the worker's thread builds it and
calls :meth:`RobotLink.publish <gdil.live.link.RobotLink.publish>`, in the
order given. The loop never waits on the view: a full queue drops the
newest item (a slow view, never a slow robot), and the builds wait while
the loop says it is busy (:meth:`ViewWorker.hold`: from a detection
through the planning and the pick's first goal until the controller has
accepted it, work they would otherwise slow down, since Python threads share
one interpreter) and run while the robot moves.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable

from .link import RobotLink

__all__ = ["ViewWorker"]


class ViewWorker:
    """Build and publish the live view on a thread of its own (module docstring).

    Args:
        link: where the view goes.
        maxsize: items waiting at most; more are dropped.
        hold_limit: a :meth:`hold` lasts this long at most (wall s): a view
            that is late, never one that is lost.
    """

    def __init__(self, link: RobotLink, maxsize: int = 64, hold_limit: float = 2.0) -> None:
        self.link = link
        self.hold_limit = float(hold_limit)
        self.dropped = 0
        self._queue: queue.Queue[tuple[str, Callable[[], object]] | None] = queue.Queue(maxsize)
        self._free = threading.Event()
        self._free.set()
        self._hold_until = 0.0
        self._done = threading.Condition()
        self._submitted = self._published = 0
        self._thread: threading.Thread | None = None

    def submit(self, what: str, build: Callable[[], object]) -> bool:
        """Publish ``build()`` as ``what`` on the worker's thread; False: dropped (queue full)."""
        if self._thread is None or not self._thread.is_alive():
            self._thread = threading.Thread(target=self._run, name="gdil-view", daemon=True)
            self._thread.start()
        with self._done:
            try:
                self._queue.put_nowait((what, build))
            except queue.Full:
                self.dropped += 1
                return False
            self._submitted += 1
        return True

    def hold(self) -> None:
        """The loop is busy (planning, dispatching): builds wait until :meth:`release`
        (or ``hold_limit`` after the hold began)."""
        if self._free.is_set():
            self._hold_until = time.monotonic() + self.hold_limit
            self._free.clear()

    def release(self) -> None:
        """The loop waits on the robot: builds may run."""
        self._free.set()

    def flush(self, timeout: float = 5.0) -> bool:
        """Release, and wait (wall s) until everything submitted so far is published."""
        self.release()
        deadline = time.monotonic() + timeout
        with self._done:
            while self._published < self._submitted:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._done.wait(left)
        return True

    def close(self) -> None:
        """Stop the worker after what it has (released: the builds only)."""
        if self._thread is not None and self._thread.is_alive():
            self.release()
            try:
                self._queue.put(None, timeout=5.0)
            except queue.Full:  # (a daemon thread: it ends with the process)
                return
            self._thread.join(timeout=5.0)

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            what, build = item
            left = self._hold_until - time.monotonic()
            if left > 0:
                self._free.wait(left)
            try:
                self.link.publish(what, build())
            except Exception:  # noqa: BLE001 - the view must never stop the robot
                pass
            finally:
                with self._done:
                    self._published += 1
                    self._done.notify_all()
