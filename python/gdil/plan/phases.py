"""Where a task's time goes: the phases of the planning time CT (issue 23).

CT, the paper's planning-time metric (spec §6), is the wall time the planner
spends thinking. The loop splits each task's wall time into

- ``sensing``: getting the camera frame. In MuJoCo, rendering the depth (and
  the robot's segmentation) images; a robot's camera delivers its frame, so
  on the planner's side its capture costs nothing. It is **not** part of CT;
- ``detection``: perception (table removal, clustering) and the grasp
  detector (GMM by EM, Criteria 1–2, D of every candidate, the ranking);
- ``look_posture``: choosing the look-out configuration on its self-motion
  manifold (:meth:`gdil.plan.GDIL.look_posture`);
- ``tsril``: TS-RIL's two stages (DMP rollouts, pose optimisation) and the
  rest of building a pick's plan;
- ``time_scaling``: stretching each segment until the joint curve fits the
  limits at 1 kHz (:func:`gdil.plan.timing.time_scale`) and evaluating it.

CT is the sum of the four planning phases (:data:`PLANNING_PHASES`).

A :class:`~gdil.plan.environment.Frame` tells the loop its sensing time by an
optional ``sensing_s`` attribute (seconds of :meth:`Environment.observe
<gdil.plan.environment.Environment.observe>` spent capturing or rendering;
absent = 0, as for a frame a camera delivered): the rest of ``observe()`` is
perception and counts as detection.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager

__all__ = ["PHASES", "PHASE_LABELS", "PLANNING_PHASES", "PhaseTimer", "planning_time"]

#: Every phase the loop times, in the order a task meets them.
PHASES = ("sensing", "detection", "look_posture", "tsril", "time_scaling")
#: The phases whose sum is CT (sensing excluded).
PLANNING_PHASES = PHASES[1:]
#: Report headers of the phases.
PHASE_LABELS = {
    "sensing": "sensing (render)",
    "detection": "detection",
    "look_posture": "look posture",
    "tsril": "TS-RIL + pose opt.",
    "time_scaling": "time scaling",
}


def planning_time(phases: Mapping[str, float]) -> float:
    """CT of a ``{phase: seconds}`` breakdown: the sum of :data:`PLANNING_PHASES`."""
    return float(sum(phases.get(p, 0.0) for p in PLANNING_PHASES))


class PhaseTimer:
    """Wall time (s) accumulated per phase of :data:`PHASES`.

    Usage::

        timer = PhaseTimer()
        with timer.phase("detection"):
            ...
        timer.add("sensing", frame_capture_s)
        timer.seconds          # {"sensing": …, "detection": …, …}
        timer.planning         # CT: the planning phases' sum
    """

    def __init__(self) -> None:
        self.seconds: dict[str, float] = dict.fromkeys(PHASES, 0.0)

    def add(self, phase: str, seconds: float) -> None:
        """Add ``seconds`` to ``phase`` (one of :data:`PHASES`)."""
        if phase not in self.seconds:
            raise KeyError(f"phase: unknown {phase!r}; the phases are {PHASES}")
        self.seconds[phase] += float(seconds)

    @contextmanager
    def phase(self, phase: str) -> Iterator[None]:
        """Time the ``with`` block into ``phase`` (also when it raises)."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.add(phase, time.perf_counter() - t0)

    @property
    def planning(self) -> float:
        """CT so far (s): the planning phases' sum."""
        return planning_time(self.seconds)
