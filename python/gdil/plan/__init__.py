"""Planning: TS-RIL (spec §4) and the GD-IL task loop (spec §5) behind the environment seam.

The loop (:class:`GDIL`) knows the world only through the protocols of
:mod:`gdil.plan.environment` (:class:`Environment`, :class:`Judge`); nothing
here imports a simulator. :class:`BlindJudge` keeps a task's books from the robot's own
looks and gripper readings, as on a robot (no simulator truth).
"""

from __future__ import annotations

from .blind import BlindJudge, PickEvidence, Track
from .environment import (
    FAULTS,
    LOCATIONS,
    Environment,
    EnvironmentFault,
    ExecutionLog,
    Frame,
    GripperReading,
    Judge,
    Location,
    PlaceGuard,
)
from .loop import (
    ENDS_TASK,
    FAILURE_REASONS,
    GDIL,
    GDILConfig,
    ObjectOutcome,
    PickLog,
    TaskLog,
    TrialLog,
)
from .phases import PHASES, PhaseTimer
from .timing import JointCurve, TimingConfig
from .trajectory import GripperEvent, JointTrajectory, LimitReport
from .tsril import DEFAULT_SEGMENTS, TSRIL, GraspTarget, Segment, TSRILConfig, default_segments

__all__ = [
    "DEFAULT_SEGMENTS",
    "ENDS_TASK",
    "FAILURE_REASONS",
    "FAULTS",
    "GDIL",
    "LOCATIONS",
    "BlindJudge",
    "PHASES",
    "Environment",
    "EnvironmentFault",
    "ExecutionLog",
    "Frame",
    "GDILConfig",
    "GraspTarget",
    "GripperEvent",
    "GripperReading",
    "JointCurve",
    "JointTrajectory",
    "LimitReport",
    "Judge",
    "Location",
    "ObjectOutcome",
    "PhaseTimer",
    "PickEvidence",
    "PickLog",
    "PlaceGuard",
    "Segment",
    "TSRIL",
    "TSRILConfig",
    "TimingConfig",
    "TaskLog",
    "Track",
    "TrialLog",
    "default_segments",
]
